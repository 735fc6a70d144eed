//! Fixtures shared by the benchmarks in `benches/`.

use hrc_msgs::hrc;

/// A control status as the controller publishes it at 500 Hz: one row per constraint
/// of a UR10e CBF-QP with two obstacles (7 capsules each), joint limits and the task.
pub fn control_status() -> hrc::ControlStatus {
    let constraints: Vec<hrc::ConstraintStatus> = (0..27)
        .map(|i| hrc::ConstraintStatus {
            kind: (i % 6 + 1) as i8,
            link: (i % 7) as i16,
            body: (i / 7) as i16,
            h: 0.1 * i as f64,
            slack: 0.0,
            active: i % 5 == 0,
        })
        .collect();
    hrc::ControlStatus { num_constraints: constraints.len() as i16, constraints, seq: 1, ..Default::default() }
}

/// A mocap frame with the scenario's two bodies.
pub fn mocap_frame() -> hrc::MocapFrame {
    let bodies = ["turtlebot", "operator_hand"]
        .iter()
        .enumerate()
        .map(|(i, n)| hrc::RigidBody {
            id: i as i32 + 1,
            name: (*n).into(),
            tracking_valid: true,
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .collect::<Vec<_>>();
    hrc::MocapFrame { num_bodies: bodies.len() as i16, bodies, ..Default::default() }
}

/// A controller scenario: the cell's configuration, the TurtleBot standing between the
/// home pose and the goal, and the arm's joint positions along the way (from an ideal
/// closed-loop run), so that benchmarks see the rows a real approach produces.
pub mod scenario {
    use hrc_cbf::{Obstacle, ObstacleKind, Relaxation, Shape, TaskSpec};
    use hrc_config::{CellConfig, HOME_Q_RAD, ur10e_model};
    use hrc_config::{SolverChoice, cbf_controller, solver_for};
    use hrc_msgs::hrc;
    use nalgebra::{Point3, UnitQuaternion, Vector3, Vector6};

    /// The TCP goal, world frame.
    pub const GOAL: [f64; 3] = [-0.60, -0.40, 0.10];
    /// Where the TurtleBot stands.
    pub const TURTLEBOT: [f64; 3] = [-0.55, -0.20, 0.096];

    /// Obstacles as the controller sees them (operator first).
    pub fn obstacles(cfg: &CellConfig) -> Vec<Obstacle> {
        vec![
            Obstacle {
                id: 0,
                kind: ObstacleKind::Operator,
                shape: Shape::Sphere { center: Point3::new(-1.35, 0.9, 0.3), radius_m: cfg.operator.radius_m },
                velocity_mps: Vector3::zeros(),
                clearance_m: cfg.operator.separation_m,
                relaxable: false,
            },
            Obstacle {
                id: 1,
                kind: ObstacleKind::Object,
                shape: Shape::Cylinder {
                    center: Point3::from(TURTLEBOT),
                    rotation: UnitQuaternion::identity(),
                    radius_m: 0.1,
                    half_height_m: 0.096,
                },
                velocity_mps: Vector3::new(0.0, 0.05, 0.0),
                clearance_m: 0.2,
                relaxable: true,
            },
        ]
    }

    /// Joint positions along `n` ticks of an ideal closed-loop run towards [`GOAL`].
    pub fn trajectory(n: usize) -> Vec<Vector6<f64>> {
        motion(n).into_iter().map(|(q, _)| q).collect()
    }

    /// Joint positions and the velocities that reached them along `n` ticks of an ideal
    /// closed-loop run towards [`GOAL`].
    fn motion(n: usize) -> Vec<(Vector6<f64>, Vector6<f64>)> {
        let cfg = CellConfig::default_cell().expect("shipped configuration");
        let mut ctl = cbf_controller(&cfg, ur10e_model().expect("urdf")).expect("params");
        let mut solver = solver_for(SolverChoice::ActiveSet, &ctl);
        let obstacles = obstacles(&cfg);
        let task = TaskSpec { goal_world_m: Some(Point3::from(GOAL)), speed_scale: 1.0 };
        let mut q = Vector6::from_row_slice(&HOME_Q_RAD);
        (0..n)
            .map(|_| {
                let out = ctl.step(&q, &task, &obstacles, Relaxation::Off, solver.as_mut());
                q += out.qd_radps * cfg.cbf.dt_s;
                (q, out.qd_radps)
            })
            .collect()
    }

    /// States of the trajectory as the robot would publish them: positions and the
    /// velocities that reached them (an arm that follows its commands).
    pub fn states(n: usize) -> Vec<hrc::Ur10eState> {
        motion(n)
            .iter()
            .enumerate()
            .map(|(i, (q, qd))| hrc::Ur10eState {
                seq: i as i64 + 1,
                q_rad: std::array::from_fn(|j| q[j]),
                qd_radps: std::array::from_fn(|j| qd[j]),
                ..Default::default()
            })
            .collect()
    }

    /// Makes `state` the robot's `k`-th state (0-based), sent at `now_utime`: the pose of
    /// `from` with a sequence number, a timestamp and a controller clock that move on as
    /// a live stream's do (a controller judges ages and restarts from them, so a stream
    /// replayed with its stamps as recorded would measure the stale-input path).
    pub fn restamp(state: &mut hrc::Ur10eState, from: &hrc::Ur10eState, k: usize, now_utime: i64) {
        state.q_rad = from.q_rad;
        state.qd_radps = from.qd_radps;
        state.seq = k as i64 + 1;
        state.utime = now_utime;
        state.controller_time_s = k as f64 * 0.002;
    }

    /// Makes `frame` the `k`-th mocap frame (0-based), sent at `now_utime`.
    pub fn restamp_mocap(frame: &mut hrc::MocapFrame, k: usize, now_utime: i64) {
        frame.seq = k as i64 + 1;
        frame.utime = now_utime;
    }

    /// A mocap frame with the TurtleBot and the operator's hand.
    pub fn mocap() -> hrc::MocapFrame {
        hrc_control::mocap_frame(&[("turtlebot", TURTLEBOT), ("operator_hand", [-1.35, 0.9, 0.3])])
    }

    /// The task message of the scenario.
    pub fn task() -> hrc::ActiveTask {
        hrc_control::position_task(1, GOAL, 0.01, 1.0)
    }
}

/// A crowded cell for the prediction benchmark's growth table: the paper's scene with
/// the TurtleBot next to `place_2` and more tracked objects of mixed shapes (spheres,
/// boxes, cylinders; every third one moving away at 5 cm/s) on an arc behind the robot,
/// where their rows are assembled and solved every period without blocking the task.
pub mod crowd {
    use std::path::Path;

    use hrc_config::{CellConfig, DEFAULT_CELL_TOML};
    use hrc_twin::Scene;
    use hrc_twin::predictor::BodyState;

    /// The cell's configuration, scene and the snapshot's bodies.
    pub struct Crowd {
        /// The shipped configuration with the extra objects.
        pub config: CellConfig,
        /// The shipped scene with a mocap body for each extra object.
        pub scene: Scene,
        /// Every tracked body at the snapshot: operator, TurtleBot, the extra objects.
        pub bodies: Vec<BodyState>,
    }

    /// A cell with `objects` tracked objects (≥ 1: the TurtleBot first), its scene
    /// written into `dir`.
    pub fn crowd(objects: usize, dir: &Path) -> std::io::Result<Crowd> {
        let mut toml = DEFAULT_CELL_TOML.to_owned();
        let mut mocap = String::new();
        let mut bodies = vec![
            body("turtlebot", [-0.55, 0.22, 0.096], [0.0; 3]),
            body("operator_hand", [-1.35, 0.9, 0.30], [0.0; 3]),
        ];
        for k in 1..objects {
            let name = format!("object_{k}");
            let angle = -1.0 + 2.0 * (k as f64) / (objects as f64);
            let z = [0.3, 0.6, 0.9][k % 3];
            let position = [1.05 * angle.cos(), 1.05 * angle.sin(), z];
            let velocity = if k % 3 == 0 { [0.05 * angle.cos(), 0.05 * angle.sin(), 0.0] } else { [0.0; 3] };
            let (config_shape, geom) = match k % 3 {
                0 => ("{ type = \"sphere\", radius_m = 0.06 }", "type=\"sphere\" size=\"0.06\""),
                1 => {
                    ("{ type = \"box\", half_extents_m = [0.08, 0.06, 0.05] }", "type=\"box\" size=\"0.08 0.06 0.05\"")
                }
                _ => (
                    "{ type = \"cylinder\", radius_m = 0.07, half_height_m = 0.1 }",
                    "type=\"cylinder\" size=\"0.07 0.1\"",
                ),
            };
            toml.push_str(&format!(
                "\n[[obstacles]]\nbody = \"{name}\"\nshape = {config_shape}\nclearance_m = 0.1\n\
                 min_clearance_m = 0.05\nrelaxable = false\nmax_age_s = 0.05\nmax_speed_mps = 1.0\n"
            ));
            mocap.push_str(&format!(
                "    <body name=\"{name}\" mocap=\"true\" pos=\"{} {} {}\">\n      \
                 <geom name=\"{name}\" {geom} contype=\"2\" conaffinity=\"1\"/>\n    </body>\n",
                position[0], position[1], position[2]
            ));
            bodies.push(body(&name, position, velocity));
        }
        let config = CellConfig::from_toml(&toml, "crowded cell")
            .map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e.to_string()))?;
        // The shipped scene, less its keyframe (sized for two mocap bodies), plus the objects.
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/mjcf");
        let shipped = std::fs::read_to_string(root.join("scene.xml"))?;
        let without_key = match (shipped.find("<keyframe>"), shipped.find("</keyframe>")) {
            (Some(a), Some(b)) => format!("{}{}", &shipped[..a], &shipped[b + "</keyframe>".len()..]),
            _ => shipped,
        };
        let scene_xml = without_key.replacen("  </worldbody>", &format!("{mocap}  </worldbody>"), 1);
        std::fs::create_dir_all(dir)?;
        std::fs::copy(root.join("ur10e.xml"), dir.join("ur10e.xml"))?;
        let path = dir.join(format!("crowd_{objects}.xml"));
        std::fs::write(&path, scene_xml)?;
        Ok(Crowd { config, scene: Scene::File(path), bodies })
    }

    fn body(name: &str, position_m: [f64; 3], velocity_mps: [f64; 3]) -> BodyState {
        BodyState { name: name.into(), position_m, quaternion_wxyz: [1.0, 0.0, 0.0, 0.0], velocity_mps }
    }
}
