//! An independent client: PyPI `ur-rtde`'s `RTDEReceiveInterface` (C++ ur_rtde behind
//! Python bindings) reads the server on 127.0.0.1:30004, a port ur_rtde hard-codes.
//!
//! Every use of port 30004 is in the one test function below, so parallel tests cannot
//! collide on it. Needs `pip install ur-rtde==1.6.5` (the test fails, naming that
//! command, when `rtde_receive` is not importable). `HRC_PYTHON` overrides `python3`.

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use hrc_rtde::server::{OutputSample, RtdeServer, SetupKind, codes};

const UR_RTDE_PIP: &str = "pip install ur-rtde==1.6.5";
const Q: [f64; 6] = [0.1, -std::f64::consts::FRAC_PI_2, 1.2, -0.7, 1.5, 1.0 / 3.0];
const QD: [f64; 6] = [0.01, -0.02, 0.03, -0.04, 0.05, -0.06];
const POSE: [f64; 6] = [0.45, -0.175, 0.6, 2.2214, -2.2214, 0.0001];
const T0: f64 = 1000.0;

fn python() -> String {
    std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".to_owned())
}

/// The number following `"key": ` in the flat JSON object the script prints.
fn json_number(json: &str, key: &str) -> f64 {
    let rest = after_key(json, key);
    let end = rest.find([',', '}']).unwrap_or(rest.len());
    rest[..end].trim().parse().unwrap_or_else(|e| panic!("{key}: {e} in {json}"))
}

/// The array of numbers following `"key": `.
fn json_array(json: &str, key: &str) -> Vec<f64> {
    let rest = after_key(json, key);
    let open = rest.find('[').unwrap_or_else(|| panic!("{key} is not an array in {json}"));
    let close = rest.find(']').unwrap_or_else(|| panic!("{key} unterminated in {json}"));
    rest[open + 1..close]
        .split(',')
        .map(|s| s.trim().parse().unwrap_or_else(|e| panic!("{key}: {e} in {json}")))
        .collect()
}

fn after_key<'a>(json: &'a str, key: &str) -> &'a str {
    let pat = format!("\"{key}\":");
    let at = json.find(&pat).unwrap_or_else(|| panic!("no {key} in {json}"));
    &json[at + pat.len()..]
}

#[test]
fn ur_rtde_receive_interface_reads_what_was_fed() {
    let py = python();
    let import = Command::new(&py)
        .args(["-c", "import rtde_receive"])
        .output()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}; install Python 3.11 and `{UR_RTDE_PIP}`"));
    assert!(
        import.status.success(),
        "PyPI ur-rtde is not importable by {py} ({}); run `{UR_RTDE_PIP}`",
        String::from_utf8_lossy(&import.stderr).trim()
    );

    let server = Arc::new(
        RtdeServer::bind("127.0.0.1:30004")
            .unwrap_or_else(|e| panic!("ur_rtde needs 127.0.0.1:30004, which is taken: {e}")),
    );

    // Feed samples at 500 Hz: constant values, timestamps T0 + k · 2 ms.
    let stop = Arc::new(AtomicBool::new(false));
    let published = Arc::new(AtomicU64::new(0));
    let feeder = {
        let (server, stop, published) = (Arc::clone(&server), Arc::clone(&stop), Arc::clone(&published));
        thread::spawn(move || {
            let start = Instant::now();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let sample = OutputSample {
                    timestamp: T0 + k as f64 * 0.002,
                    actual_q: Q,
                    actual_qd: QD,
                    actual_tcp_pose: POSE,
                    robot_mode: codes::ROBOT_MODE_RUNNING,
                    safety_mode: codes::SAFETY_MODE_NORMAL,
                    runtime_state: codes::RUNTIME_STATE_PLAYING,
                    ..OutputSample::default()
                };
                server.publish(&sample);
                k += 1;
                published.store(k, Ordering::Relaxed);
                let next = start + Duration::from_micros(2000 * k);
                thread::sleep(next.saturating_duration_since(Instant::now()));
            }
        })
    };

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/ur_rtde_receive.py");
    let mut child = Command::new(&py)
        .args([script, "127.0.0.1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {py} {script}: {e}"));
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            break child.wait().expect("wait after kill");
        }
        thread::sleep(Duration::from_millis(20));
    };
    let mut stdout = String::new();
    let mut stderr = String::new();
    child.stdout.take().map(|mut s| s.read_to_string(&mut stdout));
    child.stderr.take().map(|mut s| s.read_to_string(&mut stderr));
    stop.store(true, Ordering::Relaxed);
    feeder.join().expect("feeder");

    let log = server.setup_log();
    for record in &log {
        eprintln!(
            "ur_rtde asked {:?} for {} -> id {} {:?}",
            record.kind,
            record.names.join(","),
            record.recipe_id,
            record.slots.iter().map(|s| s.name()).collect::<Vec<_>>()
        );
    }
    assert!(status.success(), "ur_rtde script failed ({status}):\nstdout: {stdout}\nstderr: {stderr}");
    let json = stdout.lines().last().unwrap_or_default();
    eprintln!("ur_rtde printed: {json}");

    // What it asked for: one output recipe at 500 Hz with our variables (and whatever
    // else it wanted, all of it answered with types: no NOT_FOUND).
    let outputs = log.iter().find(|r| matches!(r.kind, SetupKind::Outputs { .. })).expect("an output setup");
    assert_eq!(outputs.kind, SetupKind::Outputs { frequency: Some(500.0) });
    for name in ["timestamp", "actual_q", "actual_qd", "actual_TCP_pose", "robot_mode", "safety_mode"] {
        assert!(outputs.names.iter().any(|n| n == name), "{name} not requested: {:?}", outputs.names);
    }
    assert!(log.iter().all(|r| r.recipe_id != 0), "a setup was refused: {log:?}");

    assert_eq!(json_array(json, "actual_q"), Q);
    assert_eq!(json_array(json, "actual_qd"), QD);
    assert_eq!(json_array(json, "actual_TCP_pose"), POSE);
    assert_eq!(json_number(json, "robot_mode"), f64::from(codes::ROBOT_MODE_RUNNING));
    assert_eq!(json_number(json, "safety_mode"), f64::from(codes::SAFETY_MODE_NORMAL));
    let timestamps = json_array(json, "timestamps");
    let fed = published.load(Ordering::Relaxed);
    let mut last = 0.0;
    for t in &timestamps {
        let k = ((t - T0) / 0.002).round();
        assert!(k >= 0.0 && (k as u64) < fed, "timestamp {t} was never fed");
        assert_eq!(*t, T0 + k * 0.002, "timestamp {t} is not a fed value");
        assert!(*t >= last, "timestamps go back: {timestamps:?}");
        last = *t;
    }
    assert!(timestamps.last() > timestamps.first(), "the stream did not advance: {timestamps:?}");
    drop(server);
}
