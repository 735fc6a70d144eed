//! The active-set solver and clarabel agree on random CBF-QPs assembled by the real
//! controller from random arm configurations, goals and obstacles: same status,
//! solutions within 1e-6, and both solutions feasible to [`Qp::feasibility_tolerance`].
//! Five seeds of 10,000 problems each run as separate tests; [`agree_on_many_seeds`]
//! (ignored) runs any number of seeds and prints every disagreement, classified:
//!
//! ```text
//! HRC_SOLVER_SEEDS=1..=80 cargo test -p hrc-cbf --test solvers_agree -- --ignored --nocapture
//! ```
//!
//! **What the disagreements were.** With the xoshiro generator the first seed failed
//! (case 8807), and no seed was safe: this test run against the solvers as they were
//! (commit 647412c) on seeds 1–80 (800,000 problems) finds 99 disagreements, 0–5 per
//! seed (24 seeds had none). Each was one solver being wrong, not an ambiguous problem:
//!
//! 1. *Active set `NumericalFailure`, clarabel `Infeasible`* (63; Clarabel
//!    `PrimalInfeasible` in 11–30 iterations). Every one ran the NNLS to its cap of
//!    3 m + 10 outer iterations. In the four traced, the NNLS had reached Lawson and
//!    Hanson's certificate of inconsistency (residual 1e-13 to 1e-15) and kept going on
//!    gradients of rounding size; the least-squares problem on the columns so taken was
//!    singular, the multipliers reached 1e15, the residual jumped back to O(1) and the
//!    iteration cycled. Neither a larger cap nor a more accurate QR would help: the state
//!    was garbage from the first noise column on. Fix: the NNLS stops once its residual
//!    is below the certificate's bound (`active_set`'s module doc).
//! 2. *Active set `Solved`, clarabel `NumericalFailure`* (10; and once active set
//!    `Infeasible`, clarabel `NumericalFailure`). Clarabel's own status
//!    `InsufficientProgress` after 12–15 iterations at the tight tolerances (gap 1e-13
//!    relative), on ordinary problems (objective 0.33–58; in the five traced, 5–8
//!    active rows with smallest scaled singular value 0.013 or more, and at Clarabel's
//!    default tolerances a solution in 16–19 iterations that matches the active set to
//!    4e-14). The other one reached Clarabel's 200-iteration cap. Fix: `ClarabelSolver`
//!    re-solves at Clarabel's default tolerances (so `--solver clarabel` keeps these
//!    ticks too).
//! 3. *Both `Solved`, clarabel's point wrong* (24). Large task slack (objective 2e4 to
//!    1e6); the difference is mostly in the wrist-3 joint or a relaxation slack, which
//!    barely change the cost. 16 times Clarabel ended `AlmostSolved` (after 13–15
//!    iterations, or after 27–200): 9 of those points were outside a row beyond the
//!    feasibility tolerance (by up to 3e-4, and with an objective below the optimum),
//!    the other 7 up to 0.35 from the active set's point; fixed by the re-solve of
//!    kind 2. 8 times Clarabel ended `Solved` with a point 2.4e-6 to 5.8e-4 away: its
//!    polish had been refused (in the four traced, a weakly active row, slack and dual
//!    ~1e-4, got a negative multiplier, or more than n rows looked active), so its
//!    interior point, exact only to the gap, was compared. Fix: the polish refines its
//!    active set (drops a negative multiplier, adds a violated row, and skips a
//!    dependent row: a velocity and an acceleration bound of one joint are the same
//!    row, and at the default tolerances both can look active).
//! 4. *Both `Solved`, the active set's point 5e-5 off* (1: seed 64 case 5503). Genuinely
//!    ill-conditioned: an obstacle row depends on the one joint the acceleration bounds
//!    leave free with a coefficient of 0.0043, the multipliers reach 1.2e8 and the KKT
//!    system's condition number is 2e14. Both points were feasible to tolerance, the
//!    active set's outside a bound by 1.1e-8, which, times a multiplier of 1.2e8, made
//!    its objective 1.5 lower. The polish's elimination had left the row at that
//!    residual. Fix: iterative refinement in both polishes (one step in the active
//!    set's, two in the reference's); the active rows then hold to rounding, and the two
//!    points agree to 1.5e-10.
//!
//! After the fixes the same 800,000 problems give no disagreement (about 29 % solved,
//! 71 % infeasible; Clarabel re-solved 32 of them at its default tolerances), and the
//! largest solution difference is 1.5e-10, in that case 5503 (it was 4.3e-7 among the
//! problems the old solvers agreed on). So 1e-6 on x needs no loosening; it is kept rather than tightened
//! so that the test does not depend on both polishes succeeding to rounding. An
//! objective comparison would be the weaker test here, not the stronger: with
//! multipliers up to 1e8 a violation of 1e-8, well within tolerance, moves the cost by 1.

use hrc_cbf::{
    ActiveSetSolver, CbfController, CbfParams, ClarabelSolver, Obstacle, ObstacleKind, Plane, Qp, QpSolver, QpStatus,
    Relaxation, Shape, TaskSpec,
};
use hrc_kinematics::RobotModel;
use nalgebra::{Point3, UnitQuaternion, Vector3, Vector6};
use rand::{RngExt, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// Problems per seed.
const PROBLEMS: usize = 10_000;
/// Largest difference between the two solutions, per coordinate.
const X_TOLERANCE: f64 = 1e-6;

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

/// Random CBF-QPs from one seed.
struct Problems {
    /// With and without the table plane: random configurations often put the arm under
    /// the table, which makes the plane rows infeasible.
    with_plane: CbfController,
    without_plane: CbfController,
    rng: Xoshiro256PlusPlus,
}

impl Problems {
    fn new(seed: u64) -> Self {
        Problems {
            with_plane: CbfController::new(model(), params(), 4).expect("valid params"),
            without_plane: CbfController::new(model(), CbfParams { planes: vec![], ..params() }, 4)
                .expect("valid params"),
            rng: Xoshiro256PlusPlus::seed_from_u64(seed),
        }
    }

    /// Problem number `case` (they must be drawn in order).
    fn next(&mut self, case: usize) -> &Qp {
        let rng = &mut self.rng;
        let ctl = if case.is_multiple_of(3) { &mut self.with_plane } else { &mut self.without_plane };
        let q = Vector6::from_fn(|_, _| rng.random_range(-3.0..3.0));
        let goal = Point3::new(rng.random_range(-1.1..0.3), rng.random_range(-0.8..0.8), rng.random_range(0.05..1.0));
        let speed = rng.random_range(0.05..1.0);
        ctl.set_previous_command(&Vector6::from_fn(|_, _| rng.random_range(-1.0..1.0)));
        // Obstacles near the arm's TCP so that many rows bind; large clearances make some
        // problems infeasible.
        ctl.assemble(&q, &TaskSpec { goal_world_m: None, speed_scale: 1.0 }, &[], Relaxation::Off);
        let tcp = ctl.kinematics().tcp_world;
        let mut obstacles = Vec::new();
        for k in 0..(case % 4) {
            let center = tcp
                + Vector3::new(rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4), rng.random_range(-0.4..0.4));
            let shape = match k % 3 {
                0 => Shape::Sphere { center, radius_m: rng.random_range(0.03..0.15) },
                1 => Shape::Box {
                    center,
                    rotation: UnitQuaternion::from_euler_angles(
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-1.0..1.0),
                        rng.random_range(-3.0..3.0),
                    ),
                    half_extents_m: Vector3::new(
                        rng.random_range(0.03..0.1),
                        rng.random_range(0.03..0.1),
                        rng.random_range(0.03..0.1),
                    ),
                },
                _ => Shape::Cylinder {
                    center,
                    rotation: UnitQuaternion::identity(),
                    radius_m: rng.random_range(0.05..0.12),
                    half_height_m: rng.random_range(0.05..0.12),
                },
            };
            obstacles.push(Obstacle {
                id: k as i16,
                kind: if k == 3 { ObstacleKind::Operator } else { ObstacleKind::Object },
                shape,
                velocity_mps: Vector3::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3), 0.0),
                clearance_m: rng.random_range(0.0..0.25),
                relaxable: rng.random_bool(0.5),
            });
        }
        let relax = if rng.random_bool(0.3) { Relaxation::On } else { Relaxation::Off };
        let task = TaskSpec { goal_world_m: rng.random_bool(0.9).then_some(goal), speed_scale: speed };
        assert!(ctl.assemble(&q, &task, &obstacles, relax), "case {case}: valid input assembles");
        ctl.qp()
    }
}

/// How the two answers differ.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// Different statuses.
    Status,
    /// Both `Solved`, solutions more than [`X_TOLERANCE`] apart.
    Solution,
    /// Both `Solved`, but a solution violates a row beyond the feasibility tolerance.
    Violation,
    /// Both `NumericalFailure`.
    BothFailed,
}

/// One problem the solvers disagree on, with what is needed to tell which one is wrong.
#[derive(Debug, Clone)]
struct Disagreement {
    case: usize,
    kind: Kind,
    fast: QpStatus,
    fast_iterations: usize,
    reference: QpStatus,
    /// Clarabel's own status at the tight tolerances, and of the re-solve if any.
    clarabel: String,
    clarabel_iterations: u32,
    n: usize,
    m: usize,
    /// Largest violation of each point (NaN: no point written).
    violation: (f64, f64),
    /// The bound both solvers must meet.
    tolerance: f64,
    objective: (f64, f64),
    /// Largest coordinate difference of the two points.
    diff: f64,
    /// Smallest and largest row norm of C, and the largest |b_i|.
    row_norms: (f64, f64),
    max_b: f64,
    /// Rows active at a solved point (the active set's if it solved, else clarabel's),
    /// and the smallest and largest singular value of their rows scaled by `g^{-1/2}`.
    active: (usize, f64, f64),
}

impl std::fmt::Display for Disagreement {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "case {} {:?}: active set {:?} ({} it), clarabel {:?} ({}, {} it); n {} m {}; \
             violation {:.2e} / {:.2e} (tolerance {:.2e}); objective {:.10e} / {:.10e}; |Δx| {:.2e}; \
             row norms [{:.2e}, {:.2e}], max |b| {:.2e}; {} active rows, scaled singular values [{:.2e}, {:.2e}]",
            self.case,
            self.kind,
            self.fast,
            self.fast_iterations,
            self.reference,
            self.clarabel,
            self.clarabel_iterations,
            self.n,
            self.m,
            self.violation.0,
            self.violation.1,
            self.tolerance,
            self.objective.0,
            self.objective.1,
            self.diff,
            self.row_norms.0,
            self.row_norms.1,
            self.max_b,
            self.active.0,
            self.active.1,
            self.active.2,
        )
    }
}

/// The outcome of one seed.
#[derive(Debug, Clone)]
struct SeedReport {
    seed: u64,
    solved: usize,
    infeasible: usize,
    /// Largest solution difference among the problems both solved.
    max_diff: f64,
    /// Problems clarabel re-solved at its default tolerances.
    clarabel_retries: usize,
    /// Most outer iterations of the active-set solver on one problem.
    max_fast_iterations: usize,
    disagreements: Vec<Disagreement>,
}

impl std::fmt::Display for SeedReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "seed {:#x}: solved {}, infeasible {}, max |x_fast − x_clarabel| {:.2e}, clarabel re-solved {}, \
             active set ≤ {} iterations, {} disagreements",
            self.seed,
            self.solved,
            self.infeasible,
            self.max_diff,
            self.clarabel_retries,
            self.max_fast_iterations,
            self.disagreements.len()
        )?;
        for d in &self.disagreements {
            write!(f, "\n  {d}")?;
        }
        Ok(())
    }
}

/// `v ≤ bound`, false for NaN (a point that was not written).
fn within(v: f64, bound: f64) -> bool {
    v <= bound
}

fn value_or_nan(qp: &Qp, x: &[f64], f: impl Fn(&Qp, &[f64]) -> f64) -> f64 {
    if x[..qp.n()].iter().all(|v| v.is_finite()) { f(qp, x) } else { f64::NAN }
}

/// The rows within the feasibility tolerance of equality at `x`, and the extreme
/// singular values of those rows scaled by `g^{-1/2}` (the conditioning of the active set).
fn active_rows(qp: &Qp, x: &[f64]) -> (usize, f64, f64) {
    let (n, tolerance) = (qp.n(), qp.feasibility_tolerance());
    let rows: Vec<usize> = (0..qp.m())
        .filter(|&i| (qp.row(i).iter().zip(x).map(|(c, v)| c * v).sum::<f64>() - qp.b[i]).abs() <= tolerance)
        .collect();
    if rows.is_empty() {
        return (0, f64::NAN, f64::NAN);
    }
    let scaled = nalgebra::DMatrix::from_fn(rows.len(), n, |r, j| qp.row(rows[r])[j] / qp.g[j].sqrt());
    let sv = scaled.singular_values();
    (rows.len(), sv.min(), sv.max())
}

/// Solves `count` problems of `seed` with both solvers and classifies every disagreement.
fn run_seed(seed: u64, count: usize) -> SeedReport {
    let mut problems = Problems::new(seed);
    // One solver of each kind for the whole sequence: the active set's warm start then
    // comes from an unrelated problem, which exercises it harder than a smooth motion.
    let mut fast = ActiveSetSolver::new(16, 128);
    let mut reference = ClarabelSolver::new();
    let mut report = SeedReport {
        seed,
        solved: 0,
        infeasible: 0,
        max_diff: 0.0,
        clarabel_retries: 0,
        max_fast_iterations: 0,
        disagreements: Vec::new(),
    };
    let mut x_fast = vec![0.0; 16];
    let mut x_ref = vec![0.0; 16];
    for case in 0..count {
        let qp = problems.next(case);
        let n = qp.n();
        x_fast.fill(f64::NAN);
        x_ref.fill(f64::NAN);
        let s_fast = fast.solve(qp, &mut x_fast);
        let s_ref = reference.solve(qp, &mut x_ref);
        report.max_fast_iterations = report.max_fast_iterations.max(fast.iterations);
        report.clarabel_retries += usize::from(reference.fallback_status.is_some());
        let tolerance = qp.feasibility_tolerance();
        let violation = (value_or_nan(qp, &x_fast, Qp::max_violation), value_or_nan(qp, &x_ref, Qp::max_violation));
        let diff = (0..n).map(|j| (x_fast[j] - x_ref[j]).abs()).fold(0.0, f64::max);
        let kind = match (s_fast, s_ref) {
            (a, b) if a != b => Some(Kind::Status),
            (QpStatus::Solved, _) if !(within(violation.0, tolerance) && within(violation.1, tolerance)) => {
                Some(Kind::Violation)
            }
            (QpStatus::Solved, _) if !within(diff, X_TOLERANCE) => Some(Kind::Solution),
            (QpStatus::NumericalFailure, _) => Some(Kind::BothFailed),
            _ => None,
        };
        match (kind, s_fast) {
            (None, QpStatus::Solved) => {
                report.solved += 1;
                report.max_diff = report.max_diff.max(diff);
            }
            (None, _) => report.infeasible += 1,
            (Some(kind), _) => {
                let norms = (0..qp.m()).map(|i| qp.row(i).iter().map(|v| v * v).sum::<f64>().sqrt());
                report.disagreements.push(Disagreement {
                    case,
                    kind,
                    fast: s_fast,
                    fast_iterations: fast.iterations,
                    reference: s_ref,
                    clarabel: match reference.fallback_status {
                        Some(retry) => format!("{:?}, then {retry:?} at default tolerances", reference.status),
                        None => format!("{:?}", reference.status),
                    },
                    clarabel_iterations: reference.iterations,
                    n,
                    m: qp.m(),
                    violation,
                    tolerance,
                    objective: (value_or_nan(qp, &x_fast, Qp::objective), value_or_nan(qp, &x_ref, Qp::objective)),
                    diff,
                    row_norms: norms.fold((f64::INFINITY, 0.0), |(lo, hi), v| (lo.min(v), hi.max(v))),
                    max_b: qp.b[..qp.m()].iter().fold(0.0f64, |a, v| a.max(v.abs())),
                    active: match (s_fast, s_ref) {
                        (QpStatus::Solved, _) => active_rows(qp, &x_fast),
                        (_, QpStatus::Solved) => active_rows(qp, &x_ref),
                        _ => (0, f64::NAN, f64::NAN),
                    },
                });
            }
        }
    }
    report
}

/// Runs one seed of [`PROBLEMS`] problems and fails on any disagreement.
fn agree(seed: u64) {
    let report = run_seed(seed, PROBLEMS);
    println!("{report}");
    assert!(
        report.disagreements.is_empty(),
        "seed {seed:#x}: {} disagreements (listed above)",
        report.disagreements.len()
    );
    // Both kinds are exercised (about 28 % solved, 72 % infeasible).
    assert!(
        report.solved > PROBLEMS / 10 && report.infeasible > PROBLEMS / 10,
        "both kinds are exercised: {} solved, {} infeasible",
        report.solved,
        report.infeasible
    );
}

// The generator's first seed, and four that had disagreements of every kind above
// (1: kinds 1, 2, 3; 8: kinds 1, 3 with `AlmostSolved`; 0x1e: kinds 1, 3; 0x40: kinds 1, 4).

#[test]
fn agree_on_10000_random_cbf_qps_seed_5eed1234abcdef01() {
    agree(0x5eed_1234_abcd_ef01);
}

#[test]
fn agree_on_10000_random_cbf_qps_seed_1() {
    agree(1);
}

#[test]
fn agree_on_10000_random_cbf_qps_seed_8() {
    agree(8);
}

#[test]
fn agree_on_10000_random_cbf_qps_seed_1e() {
    agree(0x1e);
}

#[test]
fn agree_on_10000_random_cbf_qps_seed_40() {
    agree(0x40);
}

/// Parses `HRC_SOLVER_SEEDS`: `a..=b`, `a..b` or a comma-separated list (decimal or
/// `0x` hex).
fn seeds_from_env() -> Vec<u64> {
    let parse = |s: &str| -> u64 {
        let s = s.trim();
        match s.strip_prefix("0x") {
            Some(hex) => u64::from_str_radix(hex, 16).expect("hex seed"),
            None => s.parse().expect("decimal seed"),
        }
    };
    let spec = std::env::var("HRC_SOLVER_SEEDS").unwrap_or_else(|_| "1..=80".to_string());
    if let Some((a, b)) = spec.split_once("..=") {
        (parse(a)..=parse(b)).collect()
    } else if let Some((a, b)) = spec.split_once("..") {
        (parse(a)..parse(b)).collect()
    } else {
        spec.split(',').map(parse).collect()
    }
}

/// Many seeds (`HRC_SOLVER_SEEDS`, default 1..=80), a report per seed and a tally of
/// the disagreements by kind. About 5 s per seed.
#[test]
#[ignore = "minutes; run by hand when a solver or the generator changes"]
fn agree_on_many_seeds() {
    let seeds = seeds_from_env();
    let (mut problems, mut all) = (0usize, Vec::new());
    let mut max_diff = 0.0f64;
    for &seed in &seeds {
        let report = run_seed(seed, PROBLEMS);
        println!("{report}");
        problems += PROBLEMS;
        max_diff = max_diff.max(report.max_diff);
        all.extend(report.disagreements.into_iter().map(|d| (seed, d)));
    }
    let count = |k: Kind| all.iter().filter(|(_, d)| d.kind == k).count();
    println!(
        "{} seeds, {problems} problems: {} disagreements ({} status, {} solution, {} infeasible point, {} both failed); \
         max |x_fast − x_clarabel| {max_diff:.2e}",
        seeds.len(),
        all.len(),
        count(Kind::Status),
        count(Kind::Solution),
        count(Kind::Violation),
        count(Kind::BothFailed)
    );
    assert!(
        all.is_empty(),
        "disagreements: {:#?}",
        all.iter().map(|(s, d)| format!("seed {s:#x} {d}")).collect::<Vec<_>>()
    );
}
