//! `hrc reach`: the simulated robot and the controller in one composition, one position
//! task; exit 0 when reached, 2 when not, and a bad goal refused before anything runs.

use std::process::Command;

fn reach(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).arg("reach").args(args).output().expect("hrc runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn the_arm_reaches_the_pick_location_and_stops_short_of_a_blocked_one() {
    let (rc, out, err) = reach(&[]);
    assert_eq!(rc, 0, "{out}\n{err}");
    assert!(out.contains("reached           after"), "{out}");
    assert!(out.contains("arm contacts      0 step(s)"), "{out}");
    let mm: f64 = out
        .lines()
        .find(|l| l.starts_with("final TCP"))
        .and_then(|l| l.split(", ").nth(3))
        .and_then(|v| v.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("a final distance in {out}"));
    assert!(mm <= 10.0, "{mm} mm from the goal");
    assert!(err.lines().filter(|l| l.starts_with("  t ") && l.contains("error")).count() >= 2, "progress: {err}");
    // The TurtleBot on the goal: the arm stops at its clearance, exit 2.
    let (rc, out, _) = reach(&["--turtlebot", "-0.60,-0.40", "--timeout", "4"]);
    assert_eq!(rc, 2, "{out}");
    assert!(out.contains("not reached       within 4.0 s"), "{out}");
    assert!(out.contains("arm contacts      0 step(s)"), "{out}");
}

#[test]
fn a_bad_goal_is_refused_before_anything_runs() {
    let (rc, _, err) = reach(&["--goal", "5,5,5"]);
    assert_eq!(rc, 1);
    assert!(err.contains("outside the workspace"), "{err}");
    let (rc, _, err) = reach(&["--speed", "2"]);
    assert_eq!(rc, 1);
    assert!(err.contains("speed scale"), "{err}");
}
