//! The commands that read recorded runs, on a run recorded by the official lcm-logger:
//! `hrc log export --mcap`, read back by independent readers (PyPI mcap for the file, the
//! official LCM EventLog and Python types for the log it came from, PyPI jsonschema for
//! every message against its channel's schema), and `hrc validate` (its JSON and CSV);
//! a damaged log, a log of another project, an existing output.

mod util;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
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
/// Each test records on a port of its own.
fn record_a_reach(dir: &Path, port: u16) -> PathBuf {
    let log = dir.join("reach.lcmlog");
    let url = &format!("udpm://239.255.76.67:{port}?ttl=0");
    let mut logger = util::start_logger(url, &log);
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
    let log = record_a_reach(&dir, 17694);
    // A real run: the plant's states, the controller's commands and statuses, the mocap
    // and the task. How many of each lcm-logger keeps of a run ten times faster than real
    // time depends on the CPU it gets (here about 1,140 states of the reach on an idle
    // machine, as few as 794 with both cores busy), not on the export, which must then
    // account for every event kept.
    let mut counts = std::collections::BTreeMap::new();
    for (_, channel) in events(&log) {
        *counts.entry(channel).or_insert(0usize) += 1;
    }
    for (channel, least) in [
        ("HRC_UR10E_STATE", 200),
        ("HRC_JOINT_VELOCITY_COMMAND", 200),
        ("HRC_CONTROL_STATUS", 200),
        ("HRC_MOCAP", 40),
        ("HRC_ACTIVE_TASK", 1),
    ] {
        assert!(counts.get(channel).is_some_and(|n| *n >= least), "at least {least} of {channel}: {counts:?}");
    }
    let project_events: usize = counts.iter().filter(|(c, _)| c.starts_with("HRC_")).map(|(_, n)| n).sum();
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

#[test]
fn validate_prints_the_episodes_as_json_and_writes_their_series() {
    let dir = util::tempdir("validate");
    let log = record_a_reach(&dir, 17695);
    let out_dir = dir.join("series");
    let out =
        hrc(&["validate", &log.display().to_string(), "--json", "--out", &out_dir.display().to_string(), "--render"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let episodes = v["episodes"].as_array().expect("episodes");
    assert_eq!(episodes.len(), 1, "{v}");
    let e = &episodes[0];
    assert_eq!(e["task_id"], 1);
    assert!(e["start_utime"].as_i64().is_some_and(|t| t > 1_700_000_000_000_000), "{e}");
    for side in ["predicted", "actual"] {
        assert_eq!(e[side]["reached"], true, "{e}");
        for field in ["time_to_goal_s", "min_clearance_m", "final_error_m"] {
            assert!(e[side][field].as_f64().is_some(), "{side}.{field}: {e}");
        }
    }
    // The simulated robot is the twin's own model here: the same motion.
    let (p, a) = (e["predicted"]["time_to_goal_s"].as_f64(), e["actual"]["time_to_goal_s"].as_f64());
    assert!((p.expect("predicted") - a.expect("actual")).abs() < 0.02, "{e}");
    assert!(e["tcp_rms_error_m"].as_f64().is_some_and(|r| r < 0.002), "{e}");
    assert_eq!(e["agree"], true);
    assert_eq!(v["agreement"], serde_json::json!({"matched": 1, "total": 1}));
    // The episode's figure, as SVG (the two series of both panels, the legend's dash) and
    // as PNG.
    let svg = std::fs::read_to_string(out_dir.join("episode-001-task-1.svg")).expect("the figure as SVG");
    assert_eq!(svg.matches("<polyline").count(), 5, "{svg}");
    assert!(svg.contains("task 1 reach: predicted reached in") && svg.contains("distance to the goal (m)"), "{svg}");
    let png = std::fs::read(out_dir.join("episode-001-task-1.png")).expect("the figure as PNG");
    assert!(png.starts_with(b"\x89PNG\r\n\x1a\n") && png.len() > 2000, "{} bytes", png.len());
    // The two paths in the cell, rendered: a 1280×720 PNG.
    let cell = std::fs::read(out_dir.join("episode-001-task-1-cell.png")).expect("the paths in the cell");
    assert!(cell.starts_with(b"\x89PNG\r\n\x1a\n") && &cell[12..16] == b"IHDR", "{} bytes", cell.len());
    assert_eq!((&cell[16..20], &cell[20..24]), (&1280u32.to_be_bytes()[..], &720u32.to_be_bytes()[..]));
    let csv = std::fs::read_to_string(out_dir.join("episode-001-task-1.csv")).expect("the episode's series");
    let mut lines = csv.lines();
    assert!(lines.next().is_some_and(|h| h.starts_with("t_s,predicted_goal_error_m,actual_goal_error_m")), "{csv}");
    // One row per recorded state of the 2.3 s motion (1,139 states). The run goes ten
    // times faster than real time and lcm-logger, another process, drops some of it: a
    // few to 8 % when it has a core, up to 40 % here when both cores were busy. So the
    // rows are the recorded states, less at most two outside the motion (one in every run
    // here), whatever the logger kept.
    let rows = lines.count();
    let states = events(&log).iter().filter(|(_, c)| c == "HRC_UR10E_STATE").count();
    assert!((200..=1139).contains(&rows) && rows <= states && states - rows <= 2, "{rows} rows of {states} states");

    // Another project's log: the message says what is missing and what is there.
    let other = dir.join("other.lcmlog");
    let mut bytes = Vec::new();
    bytes.extend_from_slice(&0xEDA1_DA01u32.to_be_bytes());
    bytes.extend_from_slice(&0i64.to_be_bytes());
    bytes.extend_from_slice(&1_798_000_000_000_000i64.to_be_bytes());
    bytes.extend_from_slice(&4i32.to_be_bytes());
    bytes.extend_from_slice(&4i32.to_be_bytes());
    bytes.extend_from_slice(b"POSEdata");
    std::fs::write(&other, bytes).expect("write");
    let out = hrc(&["validate", &other.display().to_string()]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert!(stderr.contains("has no robot state (HRC_UR10E_STATE), no mocap (HRC_MOCAP), no tasks"), "{stderr}");
    assert!(stderr.contains("1 × POSE"), "{stderr}");
    let out = hrc(&["validate", &log.display().to_string(), "--horizon", "90"]);
    assert_eq!(out.status.code(), Some(1));
    assert!(text(&out.stderr).contains("the horizon must be in (0, 60] s, got 90"), "{}", text(&out.stderr));
    let _ = std::fs::remove_dir_all(dir);
}

/// `tests/data/reach.lcmlog` guards the log format: recorded by the project's own tools
/// (`hrc log record --channel 'HRC_(UR10E_STATE|JOINT_VELOCITY_COMMAND|MOCAP|ACTIVE_TASK|NODE_STATUS)'`
/// during `hrc reach --goal=-0.493,-0.19,0.475`, a 2 cm move of the simulated UR10e), it
/// must keep decoding to the same counts, validating to the same motion and exporting.
#[test]
fn the_shipped_log_decodes_validates_and_exports_as_when_it_was_recorded() {
    let log = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/reach.lcmlog");
    let dump = hrc(&["log", "dump", &log.display().to_string()]);
    assert!(dump.status.success(), "{}", text(&dump.stderr));
    let counts: Vec<Vec<String>> =
        text(&dump.stdout).lines().skip(1).map(|l| l.split_whitespace().map(str::to_owned).collect()).collect();
    let want = [
        ["HRC_ACTIVE_TASK", "2", "0"],
        ["HRC_JOINT_VELOCITY_COMMAND", "338", "0"],
        ["HRC_MOCAP", "81", "0"],
        ["HRC_NODE_STATUS", "8", "0"],
        ["HRC_UR10E_STATE", "338", "0"],
        ["total", "767", "0"],
    ];
    assert_eq!(counts, want.map(|r| r.map(str::to_owned).to_vec()).to_vec());

    let out = hrc(&["validate", &log.display().to_string(), "--json"]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let e = &v["episodes"][0];
    assert_eq!(v["episodes"].as_array().map(Vec::len), Some(1));
    assert_eq!(e["actual"]["time_to_goal_s"], 0.672, "{e}");
    assert!((e["predicted"]["time_to_goal_s"].as_f64().expect("predicted") - 0.672).abs() < 0.01, "{e}");
    assert_eq!(v["agreement"], serde_json::json!({"matched": 1, "total": 1}));

    let dir = util::tempdir("shipped");
    let mcap = dir.join("reach.mcap");
    let out = hrc(&["log", "export", &log.display().to_string(), "--mcap", &mcap.display().to_string()]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let verdict =
        python_peer(LcmPaths::get(), &["mcap", &log.display().to_string(), &mcap.display().to_string()], None);
    assert_eq!(verdict.trim(), "ok 767");
    let _ = std::fs::remove_dir_all(dir);
}
