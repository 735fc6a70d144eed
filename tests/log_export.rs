//! `hrc log export --mcap`: a run recorded by the official lcm-logger, exported, and read
//! back by independent readers (PyPI mcap for the file, the official LCM EventLog and
//! Python types for the log it came from, PyPI jsonschema for every message against its
//! channel's schema); a damaged log, a log of another project and an existing output.

mod util;

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use util::{LcmPaths, python_peer};

fn hrc(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

/// A real run on its own bus, recorded by lcm-logger: the simulated UR10e, the live
/// controller and the mocap (`hrc reach`).
fn record_a_reach(dir: &Path) -> PathBuf {
    let paths = LcmPaths::get();
    let log = dir.join("reach.lcmlog");
    let url = "udpm://239.255.76.67:17694?ttl=0";
    let mut logger = Command::new(paths.install.lcm_logger())
        .arg(format!("--lcm-url={url}"))
        .arg("--flush-interval=10")
        .arg("--force")
        .arg(&log)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start lcm-logger");
    std::thread::sleep(Duration::from_millis(500));
    let reach = hrc(&["--lcm-url", url, "-q", "reach", "--goal=-0.5,-0.3,0.3"]);
    assert!(reach.status.success(), "{}", text(&reach.stderr));
    std::thread::sleep(Duration::from_millis(300));
    util::interrupt(&mut logger);
    log
}

/// Byte offsets and channels of every event of a well-formed log.
fn events(log: &Path) -> Vec<(usize, String)> {
    let bytes = std::fs::read(log).expect("log");
    let mut out = Vec::new();
    let mut at = 0;
    while at + 28 <= bytes.len() {
        let len = |i: usize| u32::from_be_bytes(bytes[at + i..at + i + 4].try_into().expect("4 bytes")) as usize;
        let (channel_len, data_len) = (len(20), len(24));
        out.push((at, text(&bytes[at + 28..at + 28 + channel_len])));
        at += 28 + channel_len + data_len;
    }
    assert_eq!(at, bytes.len(), "the recorded log is well formed");
    out
}

fn total_line(stdout: &str) -> u64 {
    stdout
        .lines()
        .find_map(|l| l.strip_prefix("total").map(|n| n.trim().parse().expect("a count")))
        .unwrap_or_else(|| panic!("no total in {stdout}"))
}

#[test]
fn a_recorded_run_exports_to_mcap_that_independent_readers_read_field_for_field() {
    let dir = util::tempdir("export");
    let log = record_a_reach(&dir);
    let project_events = events(&log).iter().filter(|(_, c)| c.starts_with("HRC_")).count();
    assert!(project_events > 3000, "a 2 s reach at 500 Hz: {project_events} events");
    let mcap = dir.join("reach.mcap");
    let out = hrc(&["log", "export", &log.display().to_string(), "--mcap", &mcap.display().to_string()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert_eq!(total_line(&stdout), project_events as u64, "{stdout}");
    // lcm-logger's own self-test message is of no project type: counted, left out.
    assert!(stdout.contains("left out: 1 events of LCM_SELF_TEST"), "{stdout}");
    for channel in ["HRC_UR10E_STATE", "HRC_JOINT_VELOCITY_COMMAND", "HRC_MOCAP", "HRC_ACTIVE_TASK"] {
        assert!(stdout.lines().any(|l| l.starts_with(channel)), "{channel} exported: {stdout}");
    }

    let paths = LcmPaths::get();
    let verdict = python_peer(paths, &["mcap", &log.display().to_string(), &mcap.display().to_string()], None);
    assert_eq!(verdict.trim(), format!("ok {project_events}"), "PyPI mcap and the official decoding disagree");

    // An existing output is not overwritten without --force.
    let again = hrc(&["log", "export", &log.display().to_string(), "--mcap", &mcap.display().to_string()]);
    assert_eq!(again.status.code(), Some(1));
    assert!(text(&again.stderr).contains("give --force"), "{}", text(&again.stderr));
    let forced = hrc(&["log", "export", &log.display().to_string(), "--mcap", &mcap.display().to_string(), "--force"]);
    assert!(forced.status.success(), "{}", text(&forced.stderr));

    // A damaged log: an event's header wiped in the middle, the last event cut short.
    // Every other event is exported; the two damaged stretches are reported.
    let mut bytes = std::fs::read(&log).expect("log");
    let all = events(&log);
    let (wiped_at, wiped_channel) = all[all.len() / 2].clone();
    bytes[wiped_at..wiped_at + 28].fill(0);
    let (last_at, last_channel) = all.last().cloned().expect("events");
    bytes.truncate(last_at + 30);
    let damaged = dir.join("damaged.lcmlog");
    std::fs::write(&damaged, &bytes).expect("write");
    let out_mcap = dir.join("damaged.mcap");
    let out = hrc(&["log", "export", &damaged.display().to_string(), "--mcap", &out_mcap.display().to_string()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let lost = [&wiped_channel, &last_channel].iter().filter(|c| c.starts_with("HRC_")).count();
    assert_eq!(total_line(&stdout), (project_events - lost) as u64, "{stdout}");
    assert!(stdout.contains("damaged: 2 stretches of the log"), "{stdout}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_log_of_another_project_is_refused_with_the_channels_it_has() {
    let dir = util::tempdir("foreign");
    let log = dir.join("other.lcmlog");
    let mut bytes = Vec::new();
    for (i, channel) in ["POSE", "IMU", "POSE"].iter().enumerate() {
        bytes.extend_from_slice(&0xEDA1_DA01u32.to_be_bytes());
        bytes.extend_from_slice(&(i as i64).to_be_bytes());
        bytes.extend_from_slice(&1_798_000_000_000_000i64.to_be_bytes());
        bytes.extend_from_slice(&(channel.len() as i32).to_be_bytes());
        bytes.extend_from_slice(&4i32.to_be_bytes());
        bytes.extend_from_slice(channel.as_bytes());
        bytes.extend_from_slice(b"data");
    }
    std::fs::write(&log, bytes).expect("write");
    let mcap = dir.join("other.mcap");
    let out = hrc(&["log", "export", &log.display().to_string(), "--mcap", &mcap.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert!(stderr.contains("holds no message of this project's channels (channels found: IMU, POSE)"), "{stderr}");
    assert!(!mcap.exists() && !dir.join("other.mcap.partial").exists(), "nothing that looks like an export is left");
    let missing = hrc(&["log", "export", &dir.join("none.lcmlog").display().to_string(), "--mcap", "x.mcap"]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(text(&missing.stderr).contains("does not exist"), "{}", text(&missing.stderr));
    let _ = std::fs::remove_dir_all(dir);
}
