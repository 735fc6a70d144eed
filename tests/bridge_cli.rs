//! `hrc bridge` refuses configuration it cannot use, with the reason, before connecting
//! (the bridges themselves are tested in crates/bridge/tests and tests/bridge_ur.rs).

use std::process::Command;

fn hrc(args: &[&str]) -> (bool, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_configuration_is_refused() {
    let (ok, _, err) = hrc(&["bridge", "ur", "--host", "10.0.0.2:30004"]);
    assert!(!ok && err.contains("--host takes the address only"), "{err}");
    let (ok, _, err) = hrc(&["bridge", "ur", "--host", "10.0.0.2", "--timeout", "0"]);
    assert!(!ok && err.contains("--timeout must be in (0, 60]"), "{err}");
    let (ok, _, err) = hrc(&["bridge", "natnet", "--transport", "multicast", "--multicast-group", "10.1.2.3"]);
    assert!(!ok && err.contains("not a multicast address"), "{err}");
    let (ok, _, err) = hrc(&["bridge", "natnet", "--calibration", "/nonexistent/cal.toml"]);
    assert!(!ok && err.contains("reading /nonexistent/cal.toml"), "{err}");
    let dir = std::env::temp_dir().join(format!("hrc-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let cal = dir.join("cal.toml");
    std::fs::write(&cal, "[transform]\nrotation_wxyz = [2.0, 0.0, 0.0, 0.0]\ntranslation_m = [0.0, 0.0, 0.0]\n")
        .expect("write");
    let (ok, _, err) = hrc(&["bridge", "natnet", "--calibration", cal.to_str().expect("utf-8")]);
    assert!(!ok && err.contains("unit quaternion"), "{err}");
    let (ok, _, err) = hrc(&["bridge", "natnet", "--bitstream", "four"]);
    assert!(!ok && err.contains("expected MAJOR.MINOR"), "{err}");
    let (ok, _, err) = hrc(&["sim", "--rtde-only"]);
    assert!(!ok && err.contains("--rtde-listen"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_uploaded_program_can_be_read_first() {
    let (ok, out, err) = hrc(&["bridge", "ur", "--host", "10.0.0.2", "--print-program"]);
    assert!(ok, "{err}");
    assert!(out.contains("rtde_set_watchdog(\"input_int_register_24\""), "{out}");
    assert!(out.contains("speedj("), "{out}");
}
