//! The fidelity study (`hrc fidelity`) through the harness: the twin's verdicts against
//! the controller executing on a mismatched plant, reproducible by seed whatever the
//! threads' timing.

use hrc_cell::fidelity::{FidelitySettings, run_fidelity, summarize};
use hrc_config::CellConfig;
use hrc_twin::Scene;

#[test]
fn the_twin_agrees_with_the_mismatched_plant_and_a_seed_reproduces_the_study() {
    let cfg = CellConfig::default_cell().expect("config");
    let scene = Scene::Shipped;
    let settings = FidelitySettings {
        scenes: 10,
        seed: 2026,
        horizon_s: 5.0,
        plant: None,
        twin: hrc_twin::RobotDynamics::NOMINAL,
    };
    let mut calls = 0;
    let results = run_fidelity(&cfg, &scene, &settings, |done, r| {
        calls += 1;
        assert_eq!(done, r.len());
    })
    .expect("the study runs");
    assert_eq!((calls, results.len()), (10, 10));
    let s = summarize(&results);
    eprintln!("{s:?}");
    assert!(s.matched >= 9, "{} of 10 verdicts matched: {results:#?}", s.matched);
    assert_eq!(s.confusion.iter().sum::<usize>(), 10);
    // Scenes that the plant executed: reached within the horizon, clearance seen.
    for r in results.iter().filter(|r| r.executed) {
        assert!(r.executed_time_s.is_some_and(|t| t > 0.0 && t <= 5.0), "{r:?}");
        assert!(r.executed_clearance_m.is_finite(), "{r:?}");
    }
    // Some of each kind, or the study says nothing.
    assert!(results.iter().any(|r| r.predicted) && results.iter().any(|r| !r.predicted), "{results:#?}");
    // Again, with the threads' timing disturbed by a thread that keeps a core busy: the
    // controller and the plant run as two nodes over the bus, and what the study counts
    // must not depend on which of them the scheduler runs first (a status that arrived
    // after the plant's last step once decided a clearance that was still shrinking).
    let busy = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let spinner = {
        let busy = busy.clone();
        std::thread::spawn(move || {
            let mut x = 0u64;
            while busy.load(std::sync::atomic::Ordering::Relaxed) {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
        })
    };
    let again = run_fidelity(&cfg, &scene, &settings, |_, _| {}).expect("again");
    busy.store(false, std::sync::atomic::Ordering::Relaxed);
    spinner.join().expect("spinner");
    assert_eq!(again, results, "the same seed gives the same scenes and the same runs, bit for bit");
}
