//! Kinematics of a six-joint serial arm (the UR10e) loaded from its URDF.
//!
//! - [`RobotModel`]: immutable, built once from `models/urdf/ur10e.urdf` with urdf-rs —
//!   the chain of fixed transforms and revolute joints from the base link to the tool
//!   centre point, joint limits, and the collision capsules of every link;
//! - [`KinematicsData`]: preallocated results of [`RobotModel::forward`] — every frame in
//!   the base (= world) frame, joint axes, the TCP, the TCP's positional Jacobian and the
//!   capsules in world coordinates;
//! - [`RobotModel::point_jacobian`]: the positional Jacobian of any point rigidly
//!   attached to a frame (used for the closest point of a capsule).
//!
//! Pure: no I/O after loading, no clock, no allocation in `forward` or the Jacobians.
//!
//! Frames and units: positions in metres in the robot's base frame (which is the cell's
//! world frame), angles in radians. For a revolute joint with axis `z_j` through `o_j`, the
//! Jacobian column of a point `p` is `z_j × (p − o_j)`.

use std::path::Path;

use nalgebra::{Isometry3, Matrix3x6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

/// Number of joints.
pub const DOF: usize = 6;

/// A capsule: the points within `radius_m` of the segment `a`–`b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// One end of the axis segment, m.
    pub a: Point3<f64>,
    /// The other end, m.
    pub b: Point3<f64>,
    /// Radius, m.
    pub radius_m: f64,
}

impl Capsule {
    /// The point of the axis segment closest to `p`, and its parameter in [0, 1] (0 at `a`).
    pub fn closest_axis_point(&self, p: &Point3<f64>) -> (Point3<f64>, f64) {
        let ab = self.b - self.a;
        let len2 = ab.norm_squared();
        let t = if len2 > 0.0 { ((p - self.a).dot(&ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
        (self.a + ab * t, t)
    }
}

/// A collision capsule of the model, fixed to one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct CapsuleSpec {
    /// The URDF collision name ("upper_arm", "tool", ...).
    pub name: String,
    /// Index of the frame it is fixed to (see [`RobotModel::frame_names`]).
    pub frame: usize,
    /// Axis end in the frame, m.
    pub a_local: Point3<f64>,
    /// Other axis end in the frame, m.
    pub b_local: Point3<f64>,
    /// Radius, m.
    pub radius_m: f64,
}

#[derive(Debug, Clone)]
struct FrameSpec {
    /// Transform from the parent frame to this frame's joint frame (URDF joint origin).
    origin: Isometry3<f64>,
    /// Revolute joint index and axis (in the joint frame), or `None` for a fixed joint.
    joint: Option<(usize, Vector3<f64>)>,
}

/// Why a URDF cannot be used as this crate's arm.
#[derive(Debug)]
#[non_exhaustive]
pub enum KinematicsError {
    /// The URDF file could not be read.
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// urdf-rs could not parse the document.
    Urdf {
        /// urdf-rs' error.
        source: urdf_rs::UrdfError,
    },
    /// The tip link is not in the file, or not connected to the root.
    NoChain {
        /// The link asked for.
        tip: String,
    },
    /// The chain does not have exactly [`DOF`] revolute joints.
    WrongDof {
        /// Revolute joints found.
        found: usize,
    },
    /// A joint type other than revolute or fixed.
    UnsupportedJoint {
        /// The joint.
        joint: String,
        /// Its type.
        kind: String,
    },
    /// A joint limit that is missing, not finite or inconsistent.
    BadLimit {
        /// The joint.
        joint: String,
        /// The field (`lower`/`upper`, `velocity`, `effort`).
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A collision shape that is not a capsule, or a capsule with a bad size.
    BadCapsule {
        /// The link.
        link: String,
        /// What is wrong.
        reason: String,
    },
}

impl std::fmt::Display for KinematicsError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Read { path, source } => write!(f, "cannot read the URDF: {}: {source}", path.display()),
            Self::Urdf { source } => write!(f, "cannot read the URDF: {source}"),
            Self::NoChain { tip } => write!(f, "no chain of joints from the root link to {tip:?}"),
            Self::WrongDof { found } => write!(f, "the chain has {found} revolute joints, expected {DOF}"),
            Self::UnsupportedJoint { joint, kind } => {
                write!(f, "joint {joint:?} is {kind}; only revolute and fixed joints are supported")
            }
            Self::BadLimit { joint, field, value } => write!(f, "joint {joint:?}: limit {field} = {value} is invalid"),
            Self::BadCapsule { link, reason } => write!(f, "link {link:?}: {reason}"),
        }
    }
}

impl std::error::Error for KinematicsError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Read { source, .. } => Some(source),
            Self::Urdf { source } => Some(source),
            _ => None,
        }
    }
}

/// The arm: kinematic chain, limits and capsules. Immutable once built.
#[derive(Debug, Clone)]
pub struct RobotModel {
    /// Robot name from the URDF.
    pub name: String,
    /// Joint names, base to wrist.
    pub joint_names: [String; DOF],
    /// Names of the chain's frames: the root link, then each child link in order.
    pub frame_names: Vec<String>,
    /// Lower joint position limits, rad.
    pub q_min_rad: Vector6<f64>,
    /// Upper joint position limits, rad.
    pub q_max_rad: Vector6<f64>,
    /// Joint speed limits, rad/s.
    pub qd_max_radps: Vector6<f64>,
    /// Joint torque limits, N m.
    pub effort_max_nm: Vector6<f64>,
    /// Collision capsules, in chain order.
    pub capsules: Vec<CapsuleSpec>,
    /// For each joint, the index of the frame it moves.
    pub joint_frame: [usize; DOF],
    /// Index of the tip (TCP) frame.
    pub tip_frame: usize,
    frames: Vec<FrameSpec>,
}

/// Results of [`RobotModel::forward`], preallocated by [`KinematicsData::new`].
#[derive(Debug, Clone)]
pub struct KinematicsData {
    /// Joint positions the data was computed for, rad.
    pub q_rad: Vector6<f64>,
    /// Every frame's pose in the world frame (indexed like `RobotModel::frame_names`).
    pub frames_world: Vec<Isometry3<f64>>,
    /// Each joint's axis in the world frame (unit).
    pub joint_axis_world: [Vector3<f64>; DOF],
    /// A point on each joint's axis (the joint frame origin) in the world frame, m.
    pub joint_origin_world: [Point3<f64>; DOF],
    /// Tool centre point in the world frame, m.
    pub tcp_world: Point3<f64>,
    /// Positional Jacobian of the TCP, m/rad (d tcp_world / d q).
    pub jac_tcp: Matrix3x6<f64>,
    /// The capsules in the world frame (indexed like `RobotModel::capsules`).
    pub capsules_world: Vec<Capsule>,
}

impl KinematicsData {
    /// Storage for `model`'s results (all frames at identity until `forward` runs).
    pub fn new(model: &RobotModel) -> Self {
        let zero = Capsule { a: Point3::origin(), b: Point3::origin(), radius_m: 0.0 };
        KinematicsData {
            q_rad: Vector6::zeros(),
            frames_world: vec![Isometry3::identity(); model.frames.len()],
            joint_axis_world: [Vector3::z(); DOF],
            joint_origin_world: [Point3::origin(); DOF],
            tcp_world: Point3::origin(),
            jac_tcp: Matrix3x6::zeros(),
            capsules_world: vec![zero; model.capsules.len()],
        }
    }
}

fn pose_to_isometry(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let rot = UnitQuaternion::from_euler_angles(p.rpy[0], p.rpy[1], p.rpy[2]);
    Isometry3::from_parts(Translation3::new(p.xyz[0], p.xyz[1], p.xyz[2]), rot)
}

impl RobotModel {
    /// Reads a URDF file; `tip` names the TCP link (the end of the chain).
    pub fn from_urdf_file(path: &Path, tip: &str) -> Result<Self, KinematicsError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| KinematicsError::Read { path: path.to_path_buf(), source })?;
        Self::from_urdf_str(&text, tip)
    }

    /// Parses a URDF document; `tip` names the TCP link.
    pub fn from_urdf_str(urdf: &str, tip: &str) -> Result<Self, KinematicsError> {
        let robot = urdf_rs::read_from_string(urdf).map_err(|source| KinematicsError::Urdf { source })?;
        // Walk from the tip to the root through parent joints.
        let mut chain = Vec::new();
        let mut link = tip.to_owned();
        if !robot.links.iter().any(|l| l.name == tip) {
            return Err(KinematicsError::NoChain { tip: tip.to_owned() });
        }
        while let Some(j) = robot.joints.iter().find(|j| j.child.link == link) {
            if chain.len() > robot.joints.len() {
                return Err(KinematicsError::NoChain { tip: tip.to_owned() });
            }
            chain.push(j);
            link = j.parent.link.clone();
        }
        chain.reverse();
        let root = link;

        let mut frames = vec![FrameSpec { origin: Isometry3::identity(), joint: None }];
        let mut frame_names = vec![root];
        let mut joint_names: Vec<String> = Vec::new();
        let mut joint_frame = [0usize; DOF];
        let mut limits: Vec<(f64, f64, f64, f64)> = Vec::new();
        for j in &chain {
            let joint = match j.joint_type {
                urdf_rs::JointType::Fixed => None,
                urdf_rs::JointType::Revolute => {
                    let axis = Vector3::new(j.axis.xyz[0], j.axis.xyz[1], j.axis.xyz[2]);
                    let n = axis.norm();
                    if !(n.is_finite() && n > 0.0) {
                        return Err(KinematicsError::UnsupportedJoint {
                            joint: j.name.clone(),
                            kind: "a zero axis".into(),
                        });
                    }
                    let idx = joint_names.len();
                    if idx < DOF {
                        joint_frame[idx] = frames.len();
                    }
                    joint_names.push(j.name.clone());
                    let l = &j.limit;
                    for (field, value) in
                        [("lower", l.lower), ("upper", l.upper), ("velocity", l.velocity), ("effort", l.effort)]
                    {
                        if !value.is_finite() {
                            return Err(KinematicsError::BadLimit { joint: j.name.clone(), field, value });
                        }
                    }
                    if l.lower >= l.upper {
                        return Err(KinematicsError::BadLimit {
                            joint: j.name.clone(),
                            field: "lower",
                            value: l.lower,
                        });
                    }
                    if l.velocity <= 0.0 {
                        return Err(KinematicsError::BadLimit {
                            joint: j.name.clone(),
                            field: "velocity",
                            value: l.velocity,
                        });
                    }
                    if l.effort <= 0.0 {
                        return Err(KinematicsError::BadLimit {
                            joint: j.name.clone(),
                            field: "effort",
                            value: l.effort,
                        });
                    }
                    limits.push((l.lower, l.upper, l.velocity, l.effort));
                    Some((idx, axis / n))
                }
                ref other => {
                    return Err(KinematicsError::UnsupportedJoint {
                        joint: j.name.clone(),
                        kind: format!("{other:?}"),
                    });
                }
            };
            frames.push(FrameSpec { origin: pose_to_isometry(&j.origin), joint });
            frame_names.push(j.child.link.clone());
        }
        if joint_names.len() != DOF {
            return Err(KinematicsError::WrongDof { found: joint_names.len() });
        }

        let mut capsules = Vec::new();
        for (frame, name) in frame_names.iter().enumerate() {
            let Some(link) = robot.links.iter().find(|l| &l.name == name) else { continue };
            for c in &link.collision {
                let urdf_rs::Geometry::Capsule { radius, length } = c.geometry else {
                    return Err(KinematicsError::BadCapsule {
                        link: name.clone(),
                        reason: format!("collision shape {:?} is not a capsule", c.geometry),
                    });
                };
                if !(radius.is_finite() && radius > 0.0 && length.is_finite() && length >= 0.0) {
                    return Err(KinematicsError::BadCapsule {
                        link: name.clone(),
                        reason: format!("capsule radius {radius}, length {length}"),
                    });
                }
                let o = pose_to_isometry(&c.origin);
                capsules.push(CapsuleSpec {
                    name: c.name.clone().unwrap_or_else(|| name.clone()),
                    frame,
                    a_local: o * Point3::new(0.0, 0.0, -length / 2.0),
                    b_local: o * Point3::new(0.0, 0.0, length / 2.0),
                    radius_m: radius,
                });
            }
        }

        let col = |k: usize| Vector6::from_fn(|i, _| [limits[i].0, limits[i].1, limits[i].2, limits[i].3][k]);
        Ok(RobotModel {
            name: robot.name.clone(),
            joint_names: std::array::from_fn(|i| joint_names[i].clone()),
            tip_frame: frames.len() - 1,
            frame_names,
            q_min_rad: col(0),
            q_max_rad: col(1),
            qd_max_radps: col(2),
            effort_max_nm: col(3),
            capsules,
            joint_frame,
            frames,
        })
    }

    /// Index of the frame of a link, by name.
    pub fn frame_index(&self, link: &str) -> Option<usize> {
        self.frame_names.iter().position(|n| n == link)
    }

    /// Computes every frame, the TCP, its Jacobian and the capsules for `q_rad`.
    pub fn forward(&self, q_rad: &Vector6<f64>, data: &mut KinematicsData) {
        data.q_rad = *q_rad;
        let mut current = Isometry3::identity();
        for (k, f) in self.frames.iter().enumerate() {
            if k > 0 {
                current *= f.origin;
            }
            if let Some((j, axis)) = f.joint {
                data.joint_origin_world[j] = Point3::from(current.translation.vector);
                data.joint_axis_world[j] = current.rotation * axis;
                current *= UnitQuaternion::from_scaled_axis(axis * q_rad[j]);
            }
            data.frames_world[k] = current;
        }
        data.tcp_world = Point3::from(data.frames_world[self.tip_frame].translation.vector);
        let tcp = data.tcp_world;
        let mut jac = Matrix3x6::zeros();
        self.point_jacobian(data, self.tip_frame, &tcp, &mut jac);
        data.jac_tcp = jac;
        for (spec, out) in self.capsules.iter().zip(data.capsules_world.iter_mut()) {
            let t = &data.frames_world[spec.frame];
            *out = Capsule { a: t * spec.a_local, b: t * spec.b_local, radius_m: spec.radius_m };
        }
    }

    /// Positional Jacobian (m/rad) of the point `p_world`, rigidly attached to `frame`,
    /// from `data` computed by [`RobotModel::forward`]. Joints downstream of the frame
    /// give zero columns.
    pub fn point_jacobian(&self, data: &KinematicsData, frame: usize, p_world: &Point3<f64>, out: &mut Matrix3x6<f64>) {
        for j in 0..DOF {
            let col = if self.joint_frame[j] <= frame {
                data.joint_axis_world[j].cross(&(p_world - data.joint_origin_world[j]))
            } else {
                Vector3::zeros()
            };
            out.set_column(j, &col);
        }
    }

    /// Whether every joint is within its position limits.
    pub fn within_limits(&self, q_rad: &Vector6<f64>) -> bool {
        (0..DOF).all(|i| q_rad[i] >= self.q_min_rad[i] && q_rad[i] <= self.q_max_rad[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model() -> RobotModel {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/urdf/ur10e.urdf");
        RobotModel::from_urdf_file(&path, "tool0").expect("the shipped URDF loads")
    }

    /// The DH check values of the UR10e (tool0, zero TCP offset, controller base frame).
    #[test]
    fn matches_universal_robots_dh_check_values() {
        let m = model();
        let mut d = KinematicsData::new(&m);
        use std::f64::consts::FRAC_PI_2 as H;
        for (q, want) in [
            ([0.0; 6], [-1.18425, -0.29070, 0.06085]),
            ([0.0, -H, 0.0, -H, 0.0, 0.0], [0.0, -0.29070, 1.48480]),
            ([0.0, -H, H, -H, -H, 0.0], [-0.69140, -0.17415, 0.67685]),
        ] {
            m.forward(&Vector6::from_row_slice(&q), &mut d);
            for i in 0..3 {
                assert!((d.tcp_world[i] - want[i]).abs() < 5e-6, "{q:?}: {:?} vs {want:?}", d.tcp_world);
            }
        }
    }

    #[test]
    fn limits_names_and_capsules_come_from_the_urdf() {
        let m = model();
        assert_eq!(m.joint_names[0], "shoulder_pan_joint");
        assert_eq!(m.joint_names[5], "wrist_3_joint");
        assert!((m.qd_max_radps[0] - 2.0944).abs() < 1e-12);
        assert!((m.q_max_rad[2] - std::f64::consts::PI).abs() < 1e-12);
        let names: Vec<&str> = m.capsules.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["shoulder", "upper_arm", "forearm", "wrist_1", "wrist_2", "wrist_3", "tool"]);
    }

    #[test]
    fn bad_urdfs_are_typed_errors() {
        let ok = std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/urdf/ur10e.urdf"))
            .expect("read");
        assert!(matches!(RobotModel::from_urdf_str(&ok, "nope"), Err(KinematicsError::NoChain { .. })));
        let e = RobotModel::from_urdf_str("<robot", "tcp").expect_err("not a URDF");
        assert!(matches!(e, KinematicsError::Urdf { .. }), "{e:?}");
        assert!(std::error::Error::source(&e).is_some(), "urdf-rs' error is the source: {e:?}");
        let e = RobotModel::from_urdf_file(Path::new("/nonexistent/robot.urdf"), "tcp").expect_err("no file");
        assert!(matches!(&e, KinematicsError::Read { path, .. } if path == Path::new("/nonexistent/robot.urdf")));
        assert!(std::error::Error::source(&e).is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()), "{e:?}");
        assert!(e.to_string().starts_with("cannot read the URDF: /nonexistent/robot.urdf: "), "{e}");
        let bad = ok.replacen("velocity=\"2.0944\"", "velocity=\"-1\"", 1);
        assert!(matches!(
            RobotModel::from_urdf_str(&bad, "tcp"),
            Err(KinematicsError::BadLimit { field: "velocity", .. })
        ));
        let bad = ok.replacen("<capsule radius=\"0.08\" length=\"0.1\"/>", "<sphere radius=\"0.1\"/>", 1);
        assert!(matches!(RobotModel::from_urdf_str(&bad, "tcp"), Err(KinematicsError::BadCapsule { .. })));
        let bad = ok.replacen("type=\"revolute\"", "type=\"prismatic\"", 1);
        assert!(matches!(RobotModel::from_urdf_str(&bad, "tcp"), Err(KinematicsError::UnsupportedJoint { .. })));
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(500))]
        /// Central differences of the TCP and of a capsule point agree with the Jacobians.
        #[test]
        fn jacobians_match_finite_differences(q in proptest::array::uniform6(-3.0f64..3.0), t in 0.0f64..1.0, c in 0usize..7) {
            let m = RobotModel::from_urdf_file(
                &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/urdf/ur10e.urdf"), "tcp").expect("loads");
            let q = Vector6::from_row_slice(&q);
            let mut d = KinematicsData::new(&m);
            m.forward(&q, &mut d);
            let spec = m.capsules[c].clone();
            let local = spec.a_local + (spec.b_local - spec.a_local) * t;
            let p = d.frames_world[spec.frame] * local;
            let mut jp = Matrix3x6::zeros();
            m.point_jacobian(&d, spec.frame, &p, &mut jp);
            let jt = d.jac_tcp;
            let h = 1e-6;
            let mut dp = KinematicsData::new(&m);
            let mut dm = KinematicsData::new(&m);
            for j in 0..DOF {
                let mut qp = q; qp[j] += h;
                let mut qm = q; qm[j] -= h;
                m.forward(&qp, &mut dp);
                m.forward(&qm, &mut dm);
                let fd_tcp = (dp.tcp_world - dm.tcp_world) / (2.0 * h);
                let fd_p = (dp.frames_world[spec.frame] * local - dm.frames_world[spec.frame] * local) / (2.0 * h);
                proptest::prop_assert!((fd_tcp - jt.column(j)).norm() < 1e-7, "tcp column {}", j);
                proptest::prop_assert!((fd_p - jp.column(j)).norm() < 1e-7, "capsule {} column {}", c, j);
            }
        }
    }
}
