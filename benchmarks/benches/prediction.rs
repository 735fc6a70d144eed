//! "Prediction on 2 cores": the twin's answer on the paper's blocked place, and tables of
//! how its cost grows with the horizon, the number of tracked objects, the number of
//! alternatives asked for and the worker threads. Contacts on (the scene's full MuJoCo
//! collision detection), the live controller's own QP.
//!
//! Workloads: the blocked place (the paper's scenario: the nominal rollout runs until it
//! stalls, alternatives are searched and verified) and the same scene with the TurtleBot
//! parked (the rollout runs until the goal is reached or the horizon ends). Every row
//! prints the median and the largest wall time of its runs and the control periods the
//! answer simulated (`hrc_twin::predictor::Work`); criterion then measures the four
//! headline workloads. "The floor" times the two halves of the nominal verdict's work
//! each alone (MuJoCo's steps, the controller's ticks): what simulating every period of a
//! rollout costs before anything is shared or skipped.
//!
//! Run: `cargo bench -p hrc-benchmarks --bench prediction`.

use std::time::Instant;

use criterion::Criterion;
use hrc_benchmarks::crowd::crowd;
use hrc_config::{CellConfig, HOME_Q_RAD, SolverChoice, ur10e_model};
use hrc_twin::Scene;
use hrc_twin::predictor::{MAX_ALTERNATIVES, MAX_HORIZON_S, Prediction, PredictionSpec, Predictor, Snapshot};
use hrc_twin::scenario::Scenario;

/// Median and largest wall time (ms) of `runs` calls of `f`, and what the last one gave.
fn timed<T>(runs: usize, mut f: impl FnMut() -> T) -> (f64, f64, T) {
    let mut times = Vec::with_capacity(runs);
    let mut last = None;
    for _ in 0..runs {
        let t = Instant::now();
        last = Some(f());
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    times.sort_by(f64::total_cmp);
    (times[runs / 2], times[runs - 1], last.expect("at least one run"))
}

/// Median and largest wall time (ms) of `runs` answers, and the last answer.
fn measure(predictor: &Predictor, snap: &Snapshot, spec: &PredictionSpec, runs: usize) -> (f64, f64, Prediction) {
    timed(runs, || predictor.predict(snap, spec).expect("prediction"))
}

fn row(label: &str, threads: usize, (median, max, p): &(f64, f64, Prediction)) {
    println!("{label:<44} {threads:>7} {median:>9.1} {max:>9.1} {:>8} {:>5}", p.work.periods(), p.alternatives.len());
}

fn header(title: &str) {
    println!("\n{title}");
    println!("{:<44} {:>7} {:>9} {:>9} {:>8} {:>5}", "workload", "threads", "median", "max", "periods", "alts");
}

fn predictor(scene: &Scene, cfg: CellConfig, threads: usize, solver: SolverChoice) -> Predictor {
    Predictor::new(scene, cfg, ur10e_model().expect("urdf"), threads, solver).expect("predictor")
}

fn load(name: &str) -> Scenario {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios").join(name);
    let text = std::fs::read_to_string(path).expect("scenario");
    Scenario::from_toml(&text, name).expect("valid scenario")
}

fn verdict_only(spec: &PredictionSpec) -> PredictionSpec {
    PredictionSpec { allow_relaxation: false, ..spec.clone() }
}

/// The two halves of the nominal verdict's work, each alone, on 1 thread: MuJoCo stepping
/// the cell as many times as the rollout does (from rest, collisions every step, so an
/// upper estimate of the rollout's physics, which detects them once per period), and the
/// live controller's ticks along the rollout's own path (assembly and QP, no physics).
/// Their sum is what a rollout of every period costs before anything is shared or
/// skipped.
fn floor(scene: &Scene, blocked: &Scenario, runs: usize) {
    use hrc_cbf::{Relaxation, TaskSpec};
    use hrc_config::{cbf_controller, fill_obstacles, solver_for};
    use nalgebra::{Point3, Vector6};

    let p = predictor(scene, CellConfig::default_cell().expect("cfg"), 1, SolverChoice::ActiveSet);
    let (snap, spec) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
    let traced = p.trace(&snap, &verdict_only(&spec)).expect("trace");
    let periods = traced.points.len();
    let steps = p.predict(&snap, &verdict_only(&spec)).expect("prediction").work.nominal.physics_steps;
    let mjcf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/mjcf/scene.xml");
    let model = hrc_twin::Model::from_xml_file(&mjcf).expect("scene");
    let (physics_ms, _, _) = timed(runs, || std::hint::black_box(model.simulate_from_rest(steps)));
    let cfg = p.config().clone();
    let mut ctl = cbf_controller(&cfg, p.robot_model().clone()).expect("controller");
    let mut solver = solver_for(SolverChoice::ActiveSet, &ctl);
    let mut obstacles = Vec::new();
    let task = TaskSpec { goal_world_m: Some(Point3::from(spec.goal_m)), speed_scale: spec.speed_scale };
    let bodies: Vec<_> =
        cfg.tracked_bodies().map(|n| snap.bodies.iter().find(|b| b.name == n).expect("tracked body").clone()).collect();
    let (controller_ms, _, _) = timed(runs, || {
        ctl.set_previous_command(&Vector6::from_row_slice(&snap.qd_radps));
        solver.reset();
        for point in &traced.points {
            fill_obstacles(&cfg, &spec.clearance_m, |i| bodies[i].pose_at(point.t_s), &mut obstacles);
            let q = Vector6::from_row_slice(&point.q_rad);
            std::hint::black_box(ctl.step(&q, &task, &obstacles, Relaxation::Off, solver.as_mut()));
        }
    });
    println!("\nthe floor: the nominal verdict's {periods} periods, each half alone, 1 thread (median of {runs}, ms)");
    println!(
        "{:<60} {:>9.1} {:>7.2} us/step",
        format!("MuJoCo alone: {steps} steps from rest"),
        physics_ms,
        physics_ms * 1e3 / steps as f64
    );
    println!(
        "{:<60} {:>9.1} {:>7.2} us/tick",
        format!("the live controller alone: {periods} ticks on the rollout's path"),
        controller_ms,
        controller_ms * 1e3 / periods as f64
    );
    println!("{:<60} {:>9.1}", "sum", physics_ms + controller_ms);
}

fn main() {
    let scene = Scene::Shipped;
    let blocked = load("paper_turtlebot_blocks_place.toml");
    let free = load("free_path.toml");
    let cfg = || CellConfig::default_cell().expect("cfg");
    let runs = 7;
    println!("prediction wall time (ms), median and max of {runs} runs; periods simulated by the last answer");

    header("the paper's blocked place (T = 5 s), active-set solver");
    for threads in [1, 2] {
        let p = predictor(&scene, cfg(), threads, SolverChoice::ActiveSet);
        let (snap_b, spec_b) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
        let (snap_f, spec_f) = free.to_request(&p, HOME_Q_RAD).expect("request");
        row("verdict, nominal blocked", threads, &measure(&p, &snap_b, &verdict_only(&spec_b), runs));
        row("verdict, free path", threads, &measure(&p, &snap_f, &verdict_only(&spec_f), runs));
        row("answer: verdict + verified alternatives", threads, &measure(&p, &snap_b, &spec_b, runs));
        row("answer, free path (search allowed)", threads, &measure(&p, &snap_f, &spec_f, runs));
    }

    floor(&scene, &blocked, runs);

    header("growth with the horizon");
    for threads in [1, 2] {
        let p = predictor(&scene, cfg(), threads, SolverChoice::ActiveSet);
        let (snap_b, spec_b) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
        let (snap_f, spec_f) = free.to_request(&p, HOME_Q_RAD).expect("request");
        for horizon_s in [1.0, 2.0, 5.0, 10.0, 20.0, MAX_HORIZON_S] {
            let at = |s: &PredictionSpec| PredictionSpec { horizon_s, ..s.clone() };
            row(
                &format!("verdict, free path, T = {horizon_s} s"),
                threads,
                &measure(&p, &snap_f, &verdict_only(&at(&spec_f)), 5),
            );
            row(
                &format!("verdict, blocked, T = {horizon_s} s"),
                threads,
                &measure(&p, &snap_b, &verdict_only(&at(&spec_b)), 5),
            );
            row(&format!("answer, blocked, T = {horizon_s} s"), threads, &measure(&p, &snap_b, &at(&spec_b), 5));
        }
    }

    header("growth with the tracked objects (mixed shapes, every third moving)");
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("prediction-crowd");
    for objects in [1, 4, 16] {
        let c = crowd(objects, &dir).expect("crowded cell");
        for threads in [1, 2] {
            let p = predictor(&c.scene, c.config.clone(), threads, SolverChoice::ActiveSet);
            let (mut snap, spec) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
            snap.bodies.clone_from(&c.bodies);
            let spec =
                PredictionSpec { clearance_m: c.config.obstacles.iter().map(|o| o.clearance_m).collect(), ..spec };
            row(&format!("verdict, blocked, {objects} objects"), threads, &measure(&p, &snap, &verdict_only(&spec), 5));
            row(&format!("answer, blocked, {objects} objects"), threads, &measure(&p, &snap, &spec, 5));
        }
    }

    header("growth with the alternatives asked for (at most the candidates the search derives)");
    for threads in [1, 2] {
        let p = predictor(&scene, cfg(), threads, SolverChoice::ActiveSet);
        let (snap, spec) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
        for max_alternatives in [1, 4, MAX_ALTERNATIVES] {
            let spec = PredictionSpec { max_alternatives, ..spec.clone() };
            row(&format!("answer, blocked, {max_alternatives} asked"), threads, &measure(&p, &snap, &spec, 5));
        }
    }

    header("the other solver (Clarabel, interior point), blocked place");
    for threads in [1, 2] {
        let p = predictor(&scene, cfg(), threads, SolverChoice::Clarabel);
        let (snap, spec) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
        row("verdict, nominal blocked", threads, &measure(&p, &snap, &verdict_only(&spec), 3));
        row("answer: verdict + verified alternatives", threads, &measure(&p, &snap, &spec, 3));
    }

    let mut c = Criterion::default().sample_size(10).configure_from_args();
    let mut group = c.benchmark_group("prediction");
    for threads in [1, 2] {
        let p = predictor(&scene, cfg(), threads, SolverChoice::ActiveSet);
        let (snap, spec) = blocked.to_request(&p, HOME_Q_RAD).expect("request");
        let verdict = verdict_only(&spec);
        group.bench_function(format!("verdict_blocked/{threads}_threads"), |b| {
            b.iter(|| std::hint::black_box(p.predict(&snap, &verdict).expect("prediction").feasible))
        });
        group.bench_function(format!("answer_blocked/{threads}_threads"), |b| {
            b.iter(|| std::hint::black_box(p.predict(&snap, &spec).expect("prediction").alternatives.len()))
        });
    }
    group.finish();
    c.final_summary();
}
