//! Safety of the CBF-QP as properties over thousands of random scenes, with the
//! configuration shipped for the cell and an ideal plant (`q += u Δt`).
//!
//! - joint limits are never crossed;
//! - the clearance to every object (hard in the live controller) never drops below its
//!   value minus 1 mm, and the operator separation never below its value minus 1 mm;
//! - the table plane is never crossed by a moving capsule (minus 1 mm);
//! - goals in the reachable region are reached (1 cm) within 20 s from home when no
//!   obstacle is in the way.
//!
//! Obstacles are static here: a moving obstacle can run into a stopped arm, which no
//! controller can prevent. Each test prints the smallest margin it saw.

use std::sync::Mutex;

use hrc_cbf::{ActiveSetSolver, CbfController, Obstacle, ObstacleKind, Relaxation, Shape, TaskSpec};
use hrc_config::{CellConfig, HOME_Q_RAD, ur10e_model};
use nalgebra::{Point3, UnitQuaternion, Vector3, Vector6};
use proptest::prelude::*;

const TOL_M: f64 = 1e-3;

#[derive(Debug, Clone, Copy)]
struct Margins {
    joint_rad: f64,
    object_m: f64,
    operator_m: f64,
    plane_m: f64,
}

static WORST: Mutex<Margins> = Mutex::new(Margins {
    joint_rad: f64::INFINITY,
    object_m: f64::INFINITY,
    operator_m: f64::INFINITY,
    plane_m: f64::INFINITY,
});

fn controller() -> (CbfController, CellConfig) {
    let cfg = CellConfig::default_cell().expect("valid");
    (CbfController::new(ur10e_model().expect("urdf"), cfg.cbf_params(), 4).expect("params"), cfg)
}

/// Margins of the current configuration: joint limits, each obstacle (surface distance
/// minus clearance), table plane.
fn margins(ctl: &CbfController, cfg: &CellConfig, obstacles: &[Obstacle]) -> Margins {
    let m = ctl.model();
    let k = ctl.kinematics();
    let q = k.q_rad;
    let joint = (0..6).map(|i| (q[i] - m.q_min_rad[i]).min(m.q_max_rad[i] - q[i])).fold(f64::INFINITY, f64::min);
    let (mut object, mut operator) = (f64::INFINITY, f64::INFINITY);
    for o in obstacles {
        for cap in &k.capsules_world {
            let p = hrc_cbf::segment_proximity(&cap.a, &cap.b, &o.shape);
            let margin = p.distance_m - cap.radius_m - o.clearance_m;
            match o.kind {
                ObstacleKind::Object => object = object.min(margin),
                ObstacleKind::Operator => operator = operator.min(margin),
            }
        }
    }
    let mut plane = f64::INFINITY;
    for pl in &cfg.cbf_params().planes {
        for (c, cap) in k.capsules_world.iter().enumerate() {
            if m.capsules[c].frame >= m.joint_frame[1] {
                let d = pl.normal.dot(&cap.a.coords).min(pl.normal.dot(&cap.b.coords)) - cap.radius_m - pl.offset_m;
                plane = plane.min(d);
            }
        }
    }
    Margins { joint_rad: joint, object_m: object, operator_m: operator, plane_m: plane }
}

fn shape(kind: u8, center: Point3<f64>, size: f64, yaw: f64) -> Shape {
    match kind % 3 {
        0 => Shape::Sphere { center, radius_m: size },
        1 => Shape::Box {
            center,
            rotation: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
            half_extents_m: Vector3::new(size, 0.7 * size, 0.9 * size),
        },
        _ => Shape::Cylinder { center, rotation: UnitQuaternion::identity(), radius_m: size, half_height_m: 0.096 },
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, max_global_rejects: 1_000_000, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn hard_limits_hold_in_random_scenes(
        dq in proptest::array::uniform6(-0.8f64..0.8),
        goal in (-1.2f64..0.4, -0.9f64..0.9, 0.02f64..1.2),
        obj in (-1.1f64..0.1, -0.8f64..0.8, 0.0f64..0.7, 0.05f64..0.15, 0u8..3, -3.0f64..3.0),
        hand in (-1.2f64..0.2, -0.9f64..0.9, 0.1f64..1.0),
        clearance in 0.0f64..0.25,
        speed in 0.1f64..1.0,
    ) {
        let (mut ctl, cfg) = controller();
        let mut solver = ActiveSetSolver::new(16, 128);
        let q0 = Vector6::from_fn(|i, _| HOME_Q_RAD[i] + dq[i]);
        let obstacles = vec![
            Obstacle { id: 1, kind: ObstacleKind::Object, shape: shape(obj.4, Point3::new(obj.0, obj.1, obj.2), obj.3, obj.5),
                velocity_mps: Vector3::zeros(), clearance_m: clearance, relaxable: true },
            Obstacle { id: 0, kind: ObstacleKind::Operator, shape: Shape::Sphere { center: Point3::new(hand.0, hand.1, hand.2), radius_m: cfg.operator.radius_m },
                velocity_mps: Vector3::zeros(), clearance_m: cfg.operator.separation_m, relaxable: false },
        ];
        // Only scenes that start safe say something about the controller.
        let mut kin = hrc_kinematics::KinematicsData::new(ctl.model());
        ctl.model().forward(&q0, &mut kin);
        ctl.assemble(&q0, &TaskSpec { goal_world_m: None, speed_scale: 1.0 }, &obstacles, Relaxation::Off);
        let start = margins(&ctl, &cfg, &obstacles);
        prop_assume!(start.joint_rad > 0.0 && start.object_m > 0.0 && start.operator_m > 0.0 && start.plane_m > 0.0);
        let task = TaskSpec { goal_world_m: Some(Point3::new(goal.0, goal.1, goal.2)), speed_scale: speed };
        let dt = cfg.cbf.dt_s;
        let mut q = q0;
        let mut worst = start;
        for _ in 0..1000 {
            let out = ctl.step(&q, &task, &obstacles, Relaxation::Off, &mut solver);
            q += out.qd_radps * dt;
            ctl.assemble(&q, &task, &obstacles, Relaxation::Off);
            let m = margins(&ctl, &cfg, &obstacles);
            worst = Margins {
                joint_rad: worst.joint_rad.min(m.joint_rad),
                object_m: worst.object_m.min(m.object_m),
                operator_m: worst.operator_m.min(m.operator_m),
                plane_m: worst.plane_m.min(m.plane_m),
            };
        }
        prop_assert!(worst.joint_rad >= 0.0, "joint limit crossed by {}", -worst.joint_rad);
        prop_assert!(worst.object_m >= -TOL_M, "object clearance violated by {} m", -worst.object_m);
        prop_assert!(worst.operator_m >= -TOL_M, "operator separation violated by {} m", -worst.operator_m);
        prop_assert!(worst.plane_m >= -TOL_M, "table crossed by {} m", -worst.plane_m);
        let mut w = WORST.lock().unwrap_or_else(|p| p.into_inner());
        *w = Margins {
            joint_rad: w.joint_rad.min(worst.joint_rad),
            object_m: w.object_m.min(worst.object_m),
            operator_m: w.operator_m.min(worst.operator_m),
            plane_m: w.plane_m.min(worst.plane_m),
        };
        eprintln!("smallest margins so far: {:?}", *w);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, failure_persistence: None, ..ProptestConfig::default() })]

    /// Goals 0.45–0.95 m from the shoulder axis, 0.1–0.6 m above the table, in front of
    /// the robot, with the TurtleBot parked off the table and the operator away.
    #[test]
    fn reachable_goals_are_reached(r in 0.45f64..0.95, azimuth in 2.0f64..4.3, z in 0.1f64..0.6) {
        let (mut ctl, cfg) = controller();
        let mut solver = ActiveSetSolver::new(16, 128);
        let goal = Point3::new(r * azimuth.cos(), r * azimuth.sin(), z);
        let obstacles = vec![
            Obstacle { id: 1, kind: ObstacleKind::Object, shape: shape(2, Point3::new(-1.05, 0.55, 0.096), 0.1, 0.0),
                velocity_mps: Vector3::zeros(), clearance_m: 0.2, relaxable: true },
            Obstacle { id: 0, kind: ObstacleKind::Operator, shape: Shape::Sphere { center: Point3::new(-1.35, 0.9, 0.3), radius_m: 0.06 },
                velocity_mps: Vector3::zeros(), clearance_m: cfg.operator.separation_m, relaxable: false },
        ];
        prop_assume!(cfg.goal_in_workspace(&goal));
        // Not within reach of the parked TurtleBot's clearance (that goal is blocked).
        prop_assume!((goal.xy() - Point3::new(-1.05, 0.55, 0.0).xy()).norm() > 0.1 + 0.2 + 0.1);
        let task = TaskSpec { goal_world_m: Some(goal), speed_scale: 1.0 };
        let mut q = Vector6::from_row_slice(&HOME_Q_RAD);
        let mut reached = None;
        for k in 0..10_000 {
            let out = ctl.step(&q, &task, &obstacles, Relaxation::Off, &mut solver);
            if out.task_error_m < 0.01 {
                reached = Some(k as f64 * cfg.cbf.dt_s);
                break;
            }
            q += out.qd_radps * cfg.cbf.dt_s;
        }
        prop_assert!(reached.is_some(), "goal {:?} not reached in 20 s", goal);
    }
}

/// More obstacles than the decision vector holds: refused when the controller is built,
/// with the numbers, never a zero command in the middle of a job.
#[test]
fn too_many_obstacles_are_refused_at_start_up() {
    let cfg = CellConfig::default_cell().expect("valid");
    let most = hrc_cbf::MAX_VARIABLES - 7;
    assert!(CbfController::new(ur10e_model().expect("urdf"), cfg.cbf_params(), most).is_ok());
    let e = CbfController::new(ur10e_model().expect("urdf"), cfg.cbf_params(), most + 1).expect_err("refused");
    assert!(
        matches!(e, hrc_cbf::BuildError::Capacity { obstacles, variables, .. } if obstacles == most + 1 && variables == hrc_cbf::MAX_VARIABLES + 1)
    );
    assert!(
        e.to_string().contains(&format!("{} obstacles need {} QP variables", most + 1, hrc_cbf::MAX_VARIABLES + 1)),
        "{e}"
    );
}
