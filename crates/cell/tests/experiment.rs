//! The experiment's runs on simulated time: the paper's job in both modes, and a seed
//! that reproduces its run exactly.

use std::path::PathBuf;

use hrc_cell::experiment::{Participant, run_once};
use hrc_cell::job::JobScenario;
use hrc_config::CellConfig;
use hrc_decision::Mode;
use hrc_twin::Scene;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn paper() -> JobScenario {
    let text = std::fs::read_to_string(root().join("scenarios/paper_job.toml")).expect("scenario");
    JobScenario::from_toml(&text, "paper_job.toml").expect("valid")
}

#[test]
fn runs_go_through_the_whole_cell_on_simulated_time_and_a_seed_reproduces_its_run() {
    let cfg = CellConfig::default_cell().expect("config");
    let scene = Scene::Shipped;
    let p = Participant::from_seed(7);
    let t0 = std::time::Instant::now();
    let bidi = run_once(&paper(), Mode::Bidirectional, &p, &cfg, &scene, 90.0).expect("bidirectional run");
    let wall = t0.elapsed().as_secs_f64();
    for (t, who, text) in &bidi.transcript {
        eprintln!("[{t:6.2}] {who}: {text}");
    }
    eprintln!(
        "bidirectional: {:.1} s simulated in {wall:.1} s wall, ended {}, tasks {:?}, dialog {:.1} s",
        bidi.job_s, bidi.ended, bidi.task_times_s, bidi.dialog_s
    );
    // The blocked place was explained, proposed, accepted and done.
    assert!(bidi.transcript.iter().any(|(_, who, t)| *who == "robot" && t.ends_with("Shall I?")));
    assert!(bidi.transcript.iter().any(|(_, who, t)| *who == "operator" && t == "yes"));
    assert_eq!(bidi.relaxations_accepted, 1);
    assert!(bidi.task_times_s[0].is_some() && bidi.task_times_s[1].is_some(), "{:?}", bidi.task_times_s);
    assert!(bidi.min_clearance_m >= 0.05 - 1e-3, "{}", bidi.min_clearance_m);
    assert!(bidi.dialog_s > 0.0);
    // One-way: no check, no proposal; the blocked task fails and is given up.
    let one = run_once(&paper(), Mode::OneWay, &p, &cfg, &scene, 90.0).expect("one-way run");
    eprintln!("one-way: {:.1} s, ended {}, tasks {:?}", one.job_s, one.ended, one.task_times_s);
    assert!(!one.transcript.iter().any(|(_, _, t)| t.ends_with("Shall I?")));
    assert!(one.transcript.iter().any(|(_, who, t)| *who == "operator" && t == "skip this task"));
    assert!(one.task_times_s[1].is_none(), "the blocked place fails");
    assert_eq!(one.relaxations_accepted, 0);
    // The same seed, the same run, to the last step (all nodes on the plant's clock).
    let again = run_once(&paper(), Mode::Bidirectional, &p, &cfg, &scene, 90.0).expect("again");
    assert_eq!(again, bidi, "the same seed gives the same run");
    // Another seed varies the run.
    let other =
        run_once(&paper(), Mode::Bidirectional, &Participant::from_seed(8), &cfg, &scene, 90.0).expect("seed 8");
    assert_ne!(other.transcript, bidi.transcript);
}
