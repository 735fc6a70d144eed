//! The simulated robot's RTDE server read by an independent client: PyPI ur-rtde's
//! RTDEReceiveInterface (installed by .ci/run) on 127.0.0.1:30004, the port it insists
//! on, against the MuJoCo plant in real time. The only test of this binary, so nothing
//! else here takes the port.

use std::io::Read;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use hrc_sim::{SimRtdeRobot, serve_rtde};
use hrc_twin::{Plant, PlantConfig, Scene};

fn numbers(json: &str, key: &str) -> Vec<f64> {
    let pat = format!("\"{key}\": [");
    let at = json.find(&pat).unwrap_or_else(|| panic!("no {key} in {json}")) + pat.len();
    let end = json[at..].find(']').expect("list end") + at;
    json[at..end].split(',').map(|s| s.trim().parse().expect("number")).collect()
}

fn number(json: &str, key: &str) -> f64 {
    let pat = format!("\"{key}\": ");
    let at = json.find(&pat).unwrap_or_else(|| panic!("no {key} in {json}")) + pat.len();
    let end = json[at..].find([',', '}']).expect("value end") + at;
    json[at..end].trim().parse().expect("number")
}

/// Controller time s, q rad, TCP pose.
type Measured = (f64, [f64; 6], [f64; 6]);

#[test]
fn ur_rtde_reads_the_simulated_robot() {
    let py = std::env::var("HRC_PYTHON").unwrap_or_else(|_| "python3".into());
    let stop = Arc::new(AtomicBool::new(false));
    // What the plant measured at rest: (controller time, q, tcp pose) of every period.
    let log: Arc<Mutex<Vec<Measured>>> = Arc::new(Mutex::new(Vec::new()));
    let (tx, rx) = std::sync::mpsc::channel();
    let robot = {
        let (stop, log) = (stop.clone(), log.clone());
        thread::spawn(move || {
            let mut plant =
                Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), hrc_config::HOME_Q_RAD).expect("plant");
            let mut r = match SimRtdeRobot::bind("127.0.0.1:30004", None, false) {
                Ok(r) => {
                    tx.send(Ok(())).expect("send");
                    r
                }
                Err(e) => {
                    tx.send(Err(e.to_string())).expect("send");
                    return;
                }
            };
            let start = Instant::now();
            let mut k = 0u64;
            while !stop.load(Ordering::Relaxed) {
                let s = plant.measured_state();
                log.lock().expect("lock").push((s.time_s, s.q_rad, s.tcp_pose_base));
                serve_rtde(&mut r, &mut plant, false);
                plant.step();
                k += 1;
                let next = start + Duration::from_secs_f64(k as f64 * plant.timestep_s());
                thread::sleep(next.saturating_duration_since(Instant::now()));
            }
        })
    };
    rx.recv().expect("robot thread").unwrap_or_else(|e| panic!("ur_rtde needs 127.0.0.1:30004: {e}"));

    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/crates/rtde/tests/py/ur_rtde_receive.py");
    let mut child = Command::new(&py)
        .args([script, "127.0.0.1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {py}: {e}"));
    let deadline = Instant::now() + Duration::from_secs(60);
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            break child.wait().expect("wait");
        }
        thread::sleep(Duration::from_millis(20));
    };
    let (mut out, mut err) = (String::new(), String::new());
    child.stdout.take().map(|mut s| s.read_to_string(&mut out));
    child.stderr.take().map(|mut s| s.read_to_string(&mut err));
    stop.store(true, Ordering::Relaxed);
    robot.join().expect("robot thread");
    assert_ne!(
        status.code(),
        Some(3),
        "PyPI ur-rtde is not importable by {py}: run `pip install ur-rtde==1.6.5` ({err})"
    );
    assert!(status.success(), "ur-rtde client failed ({status}): {err}\n{out}");

    let log = log.lock().expect("lock");
    let stamps = numbers(&out, "timestamps");
    let first = log.first().map_or(0.0, |l| l.0);
    let last = log.last().map_or(0.0, |l| l.0);
    for w in stamps.windows(2) {
        assert!(w[1] >= w[0], "timestamps go back: {stamps:?}");
    }
    for t in &stamps {
        assert!(*t >= first && *t <= last, "timestamp {t} outside the plant's run [{first}, {last}]");
        let periods = t / 0.002;
        assert!((periods - periods.round()).abs() < 1e-6, "timestamp {t} is not a control period");
    }
    assert!(stamps.last() > stamps.first(), "the stream advanced: {stamps:?}");
    // The arm rests: what ur-rtde read is what the plant measured.
    let q = numbers(&out, "actual_q");
    let pose = numbers(&out, "actual_TCP_pose");
    let (_, q_plant, pose_plant) = log.last().copied().expect("logged");
    for i in 0..6 {
        assert!((q[i] - q_plant[i]).abs() < 1e-6, "q[{i}] {} vs plant {}", q[i], q_plant[i]);
        assert!((pose[i] - pose_plant[i]).abs() < 1e-6, "pose[{i}] {} vs plant {}", pose[i], pose_plant[i]);
    }
    assert_eq!(number(&out, "robot_mode"), 7.0, "running");
    assert_eq!(number(&out, "safety_mode"), 1.0, "normal");
    eprintln!("ur-rtde read the simulated robot: q {q:?}, TCP {pose:?}, timestamps {stamps:?}");
}
