//! "Prediction horizons on 2 cores": the twin's verdict for horizons of 1, 2, 5 and 10 s,
//! and the full answer with verified alternatives, with 1 and 2 worker threads and both
//! QP solvers, contacts on (the scene's full MuJoCo collision detection).
//!
//! Two workloads: a blocked place (the paper's scenario: the nominal rollout runs until
//! it stalls, alternatives are searched and verified) and the same scene with the
//! TurtleBot parked (the rollout runs until the goal is reached or the horizon ends).
//! Run: `cargo bench -p hrc-benchmarks --bench prediction` (prints a table).

use std::path::Path;
use std::time::Instant;

use hrc_config::SolverChoice;
use hrc_config::{CellConfig, HOME_Q_RAD, ur10e_model};
use hrc_twin::Scene;
use hrc_twin::predictor::Predictor;
use hrc_twin::scenario::Scenario;

fn median_ms(mut f: impl FnMut() -> f64, runs: usize) -> (f64, f64) {
    let mut v: Vec<f64> = (0..runs).map(|_| f()).collect();
    v.sort_by(f64::total_cmp);
    (v[runs / 2], v[runs - 1])
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let scene = Scene::Shipped;
    let load = |name: &str| {
        let text = std::fs::read_to_string(root.join("scenarios").join(name)).expect("scenario");
        Scenario::from_toml(&text, name).expect("valid scenario")
    };
    let blocked = load("paper_turtlebot_blocks_place.toml");
    let free = load("free_path.toml");
    let runs = 7;
    println!("prediction wall time, median (max) of {runs} runs, ms");
    println!("{:<34} {:>9} {:>8} {:>16} {:>16}", "workload", "solver", "threads", "median", "max");
    for (solver, sname) in [(SolverChoice::ActiveSet, "active-set"), (SolverChoice::Clarabel, "clarabel")] {
        for threads in [1usize, 2] {
            let predictor = Predictor::new(
                &scene,
                CellConfig::default_cell().expect("cfg"),
                ur10e_model().expect("urdf"),
                threads,
                solver,
            )
            .expect("predictor");
            for horizon in [1.0, 2.0, 5.0, 10.0] {
                for (label, sc) in [("verdict, free path", &free), ("verdict, blocked", &blocked)] {
                    let (snap, mut spec) = sc.to_request(&predictor, HOME_Q_RAD).expect("request");
                    spec.horizon_s = horizon;
                    spec.allow_relaxation = false;
                    let (med, max) = median_ms(
                        || {
                            let t = Instant::now();
                            let p = predictor.predict(&snap, &spec).expect("prediction");
                            std::hint::black_box(p.feasible);
                            t.elapsed().as_secs_f64() * 1e3
                        },
                        if solver == SolverChoice::Clarabel { 3 } else { runs },
                    );
                    println!(
                        "{:<34} {sname:>9} {threads:>8} {med:>16.1} {max:>16.1}",
                        format!("{label}, T = {horizon} s")
                    );
                }
            }
            let (snap, spec) = blocked.to_request(&predictor, HOME_Q_RAD).expect("request");
            let mut alternatives = 0;
            let (med, max) = median_ms(
                || {
                    let t = Instant::now();
                    let p = predictor.predict(&snap, &spec).expect("prediction");
                    alternatives = p.alternatives.len();
                    t.elapsed().as_secs_f64() * 1e3
                },
                if solver == SolverChoice::Clarabel { 3 } else { runs },
            );
            println!(
                "{:<34} {sname:>9} {threads:>8} {med:>16.1} {max:>16.1}",
                format!("answer + {alternatives} verified alts, T = 5 s")
            );
        }
    }
}
