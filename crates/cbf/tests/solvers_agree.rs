//! The active-set solver and clarabel agree on random CBF-QPs assembled by the real
//! controller from random arm configurations, goals and obstacles: same status, and
//! solutions within 1e-6.

use hrc_cbf::{
    ActiveSetSolver, CbfController, CbfParams, ClarabelSolver, Obstacle, ObstacleKind, Plane, QpSolver, QpStatus,
    Relaxation, Shape, TaskSpec,
};
use hrc_kinematics::RobotModel;
use nalgebra::{Point3, UnitQuaternion, Vector3, Vector6};

fn model() -> RobotModel {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/urdf/ur10e.urdf");
    RobotModel::from_urdf_file(&path, "tcp").expect("URDF")
}

fn params() -> CbfParams {
    CbfParams {
        rho_task: 5.0,
        rho_joint: 1.0,
        rho_obstacle: 10.0,
        gamma_task: 1.0,
        gamma_joint: 1.0,
        gamma_obstacle: 1.0,
        gamma_workspace: 1.0,
        slack_weight: 1000.0,
        dt_s: 0.002,
        accel_max_radps2: 40.0,
        planes: vec![Plane { normal: Vector3::z(), offset_m: 0.0 }],
        object_capsules: hrc_cbf::CapsuleGuard::All,
    }
}

/// xorshift64*, deterministic.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

#[test]
fn active_set_and_clarabel_agree_on_10000_random_cbf_qps() {
    // With and without the table plane: random configurations often put the arm under
    // the table, which makes the plane rows infeasible.
    let mut with_plane = CbfController::new(model(), params(), 4).expect("valid params");
    let mut without_plane =
        CbfController::new(model(), CbfParams { planes: vec![], ..params() }, 4).expect("valid params");
    let mut fast = ActiveSetSolver::new(16, 128);
    let mut reference = ClarabelSolver::new();
    let mut rng = Rng(0x5eed_1234_abcd_ef01);
    let (mut solved, mut infeasible, mut max_diff) = (0usize, 0usize, 0.0f64);
    let mut disagreements = Vec::new();
    let mut x_fast = vec![0.0; 16];
    let mut x_ref = vec![0.0; 16];
    for case in 0..10_000 {
        let ctl = if case % 3 == 0 { &mut with_plane } else { &mut without_plane };
        let q = Vector6::from_fn(|_, _| rng.range(-3.0, 3.0));
        let goal = Point3::new(rng.range(-1.1, 0.3), rng.range(-0.8, 0.8), rng.range(0.05, 1.0));
        let speed = rng.range(0.05, 1.0);
        ctl.set_previous_command(&Vector6::from_fn(|_, _| rng.range(-1.0, 1.0)));
        // Obstacles near the arm's TCP so that many rows bind; large clearances make some
        // problems infeasible.
        ctl.assemble(&q, &TaskSpec { goal_world_m: None, speed_scale: 1.0 }, &[], Relaxation::Off);
        let tcp = ctl.kinematics().tcp_world;
        let mut obstacles = Vec::new();
        for k in 0..(case % 4) {
            let center = tcp + Vector3::new(rng.range(-0.4, 0.4), rng.range(-0.4, 0.4), rng.range(-0.4, 0.4));
            let shape = match k % 3 {
                0 => Shape::Sphere { center, radius_m: rng.range(0.03, 0.15) },
                1 => Shape::Box {
                    center,
                    rotation: UnitQuaternion::from_euler_angles(
                        rng.range(-1.0, 1.0),
                        rng.range(-1.0, 1.0),
                        rng.range(-3.0, 3.0),
                    ),
                    half_extents_m: Vector3::new(rng.range(0.03, 0.1), rng.range(0.03, 0.1), rng.range(0.03, 0.1)),
                },
                _ => Shape::Cylinder {
                    center,
                    rotation: UnitQuaternion::identity(),
                    radius_m: rng.range(0.05, 0.12),
                    half_height_m: rng.range(0.05, 0.12),
                },
            };
            obstacles.push(Obstacle {
                id: k as i16,
                kind: if k == 3 { ObstacleKind::Operator } else { ObstacleKind::Object },
                shape,
                velocity_mps: Vector3::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3), 0.0),
                clearance_m: rng.range(0.0, 0.25),
                relaxable: rng.next() < 0.5,
            });
        }
        let relax = if rng.next() < 0.3 { Relaxation::On } else { Relaxation::Off };
        let task = TaskSpec { goal_world_m: (rng.next() < 0.9).then_some(goal), speed_scale: speed };
        assert!(ctl.assemble(&q, &task, &obstacles, relax), "case {case}: valid input assembles");
        let qp = ctl.qp();
        let s_fast = fast.solve(qp, &mut x_fast);
        let s_ref = reference.solve(qp, &mut x_ref);
        if s_fast != s_ref {
            disagreements.push((case, s_fast, s_ref, qp.max_violation(&x_ref)));
            continue;
        }
        match s_fast {
            QpStatus::Solved => {
                solved += 1;
                let diff = (0..qp.n()).map(|j| (x_fast[j] - x_ref[j]).abs()).fold(0.0, f64::max);
                max_diff = max_diff.max(diff);
                assert!(
                    diff < 1e-6,
                    "case {case}: solutions differ by {diff}: obj {} vs {}, viol {} vs {}, n {} m {}, x {:?} vs {:?}",
                    qp.objective(&x_fast),
                    qp.objective(&x_ref),
                    qp.max_violation(&x_fast),
                    qp.max_violation(&x_ref),
                    qp.n(),
                    qp.m(),
                    &x_fast[..qp.n()],
                    &x_ref[..qp.n()]
                );
                assert!(
                    qp.max_violation(&x_fast)
                        < 1e-7 * (1.0 + qp.b.iter().take(qp.m()).fold(0.0f64, |a, v| a.max(v.abs())))
                );
            }
            QpStatus::Infeasible => infeasible += 1,
            QpStatus::NumericalFailure => panic!("case {case}: both solvers failed"),
        }
    }
    println!("solved {solved}, infeasible {infeasible}, max |x_fast - x_clarabel| = {max_diff:.2e}");
    assert!(disagreements.is_empty(), "status disagreements: {disagreements:?}");
    assert!(solved > 1000 && infeasible > 1000, "both kinds are exercised: {solved} solved, {infeasible} infeasible");
}
