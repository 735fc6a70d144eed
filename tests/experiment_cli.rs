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

#[test]
fn progress_off_a_terminal_is_plain_lines_and_quiet_turns_it_off() {
    let run = |extra: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
            .args(extra)
            .args(["fidelity", "--scenes", "2", "--horizon", "1"])
            .output()
            .expect("hrc runs");
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&[]);
    let lines: Vec<&str> = err.lines().collect();
    assert!(lines.iter().any(|l| l.starts_with("     1/2 scenes, ") && l.contains(" s: ")), "{err}");
    let last = lines.iter().rev().find(|l| l.contains("scenes done in")).expect("a closing line");
    assert!(last.starts_with("  2/2 scenes done in ") && last.contains(" verdicts matched"), "{err}");
    assert!(!err.contains('\r') && !err.contains('\u{1b}'), "no bar drawing off a terminal: {err:?}");
    assert!(!run(&["-q"]).contains("scenes"), "-q shows no progress");
}
