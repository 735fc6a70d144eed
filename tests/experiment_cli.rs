//! `hrc experiment` refuses input it cannot use, with the reason (a full run is in
//! crates/cell/tests/experiment.rs).

use std::process::Command;

fn hrc(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs");
    (out.status.success(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn bad_input_is_refused_before_anything_runs() {
    let (ok, err) = hrc(&["experiment", "--participants", "1"]);
    assert!(!ok && err.contains("--participants must be at least 2"), "{err}");
    let (ok, err) = hrc(&["experiment", "--kappa", "-1"]);
    assert!(!ok && err.contains("--kappa must be a number ≥ 0"), "{err}");
    let (ok, err) = hrc(&["experiment", "--timeout", "0"]);
    assert!(!ok && err.contains("--timeout"), "{err}");
    let (ok, err) = hrc(&["experiment", "--scenario", "/nonexistent/job.toml"]);
    assert!(!ok && err.contains("reading /nonexistent/job.toml"), "{err}");
}
