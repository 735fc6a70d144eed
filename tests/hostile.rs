//! Hostile input, as an attacker or a fault would give it, one test per case of the
//! safety issue that can be shown at a process's edge: a crafted log read by every way
//! the project reads logs, and configurations with values of the right type outside
//! their physical range (or naming a body no scene has). Each asserts the outcome: an
//! error that names what is wrong, never a crash and never a cell that starts.
//!
//! The cases that need a running cell (forged requests and commands, a second mocap
//! source, a stopped controller, a restarted robot) are in `cell_processes.rs` and the
//! crates' tests; the connection flood is in `crates/comms/tests/endpoint.rs`.

mod util;

use std::process::{Command, Output};

fn hrc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs")
}

/// An exit with an error of its own (rc 1 and a message), not a signal or a panic.
fn refused(out: &Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "{what}: {:?}, stderr:\n{stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{what} panicked:\n{stderr}");
    stderr
}

/// The log of the report: 142 bytes, one event whose data length claims 0x7fffffff
/// bytes. liblcm 1.5.3's reader (and the official Python EventLog) crashed on it.
fn crafted_log() -> Vec<u8> {
    let channel = b"HRC_UR10E_STATE";
    let mut e = Vec::new();
    e.extend_from_slice(&0xEDA1_DA01u32.to_be_bytes());
    e.extend_from_slice(&0i64.to_be_bytes());
    e.extend_from_slice(&1_700_000_000_000_000i64.to_be_bytes());
    e.extend_from_slice(&(channel.len() as i32).to_be_bytes());
    e.extend_from_slice(&0x7fff_ffffi32.to_be_bytes());
    e.extend_from_slice(channel);
    e.resize(142, 0xAB);
    e
}

#[test]
fn a_crafted_log_is_an_error_for_dump_play_and_the_file_provider() {
    let dir = util::tempdir("hostile-log");
    let log = dir.join("crafted.lcmlog");
    std::fs::write(&log, crafted_log()).expect("write");
    let path = log.to_str().expect("utf-8 path");
    let dump = refused(&hrc(&["log", "dump", path]), "log dump");
    assert!(dump.contains("claims 2147483647 bytes of data") && dump.contains("at byte 0"), "{dump}");
    let play = refused(&hrc(&["log", "play", path]), "log play");
    assert!(play.contains("2147483647"), "{play}");
    // Any command on a file:// bus that reads it.
    let url = format!("file://{path}?mode=r&speed=0");
    let status = refused(&hrc(&["--lcm-url", &url, "status", "--seconds", "0.2"]), "status on the log");
    assert!(status.contains("the log cannot be read") && status.contains("2147483647"), "{status}");
    // And through LCM_DEFAULT_URL, the way liblcm picks its default.
    let out = Command::new(env!("CARGO_BIN_EXE_hrc"))
        .args(["status", "--seconds", "0.2"])
        .env("LCM_DEFAULT_URL", &url)
        .output()
        .expect("hrc runs");
    let status = refused(&out, "status on LCM_DEFAULT_URL");
    assert!(status.contains("2147483647"), "{status}");
}

#[test]
fn out_of_range_safety_values_and_unknown_bodies_stop_start_up_with_the_field() {
    let dir = util::tempdir("hostile-config");
    let shipped = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/config/cell.toml")).expect("config");
    for (from, to, field, command) in [
        ("command_validity_s = 0.01", "command_validity_s = 3600.0", "watchdog.command_validity_s", "controller"),
        ("dt_s = 0.002", "dt_s = 1e308", "cbf.dt_s", "controller"),
        ("max_age_s = 0.05", "max_age_s = 1e9", "operator.max_age_s", "controller"),
        ("body = \"operator_hand\"", "body = \"ghost\"", "operator.body", "twin"),
    ] {
        let text = shipped.replacen(from, to, 1);
        assert_ne!(text, shipped, "{from}");
        let file = dir.join(format!("{}.toml", field.replace(['.', '[', ']'], "_")));
        std::fs::write(&file, text).expect("write");
        let out = hrc(&["--lcm-url", "memq://", command, "--config", file.to_str().expect("utf-8")]);
        let stderr = refused(&out, to);
        assert!(stderr.contains(field), "{to}: the error does not name {field}:\n{stderr}");
    }
}
