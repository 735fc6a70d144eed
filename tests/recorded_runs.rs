//! `hrc validate` on runs this test records itself: the live controller drives a MuJoCo
//! plant with a known mismatch (command latency, heavier links, more joint damping)
//! through a set of position tasks on a udpm bus while the official `lcm-logger`
//! records; the validator must read back from the log what the plant did (checked
//! against the plant's own tool position, which the log never sees), and the ideal twin
//! must be seen to stray from the mismatched motions, not from the ideal ones.

mod util;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_cell::harness::Composition;
use hrc_cell::nodes::{Sim, sim_config};
use hrc_config::{CellConfig, Clock, HOME_Q_RAD, ur10e_model};
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeContext, NodeKind, Shutdown};
use hrc_replay::validate::{Episode, Settings, validate_log};
use hrc_sim::Pace;
use hrc_twin::predictor::Predictor;
use hrc_twin::{Plant, PlantConfig, Scene};

const GOALS: [[f64; 3]; 3] = [[-0.5, -0.3, 0.3], [-0.6, -0.4, 0.15], [-0.49, -0.2, 0.46]];
const TOLERANCE_M: f64 = 0.01;

/// What the plant did for each task: when its tool came within tolerance, s after the
/// task was published (simulated time).
#[derive(Debug, Default)]
struct Truth {
    reached_s: Vec<f64>,
}

/// Runs the tasks of `GOALS` one after the other on `plant` (each published once the
/// previous one is reached and held for 0.2 s) while lcm-logger records `port`.
fn record(dir: &Path, port: u16, plant_cfg: PlantConfig) -> (PathBuf, Truth) {
    record_goals(dir, port, plant_cfg, &GOALS)
}

/// The same with any goals.
///
/// The plant runs in lockstep with the controller (every command answers its state, so
/// the run does not depend on how busy the machine is), held to at most twice real time:
/// as fast as the controller answers (about ten times real time) lcm-logger dropped
/// datagrams on two busy cores, and the log missed the first messages of a task or the
/// states around a reach. For the same reason recordings run one at a time.
fn record_goals(dir: &Path, port: u16, plant_cfg: PlantConfig, goals: &[[f64; 3]]) -> (PathBuf, Truth) {
    static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
    let _turn = ONE_AT_A_TIME.lock().unwrap_or_else(PoisonError::into_inner);
    let goals = goals.to_vec();
    let url = format!("udpm://239.255.76.67:{port}?ttl=0");
    let log = dir.join("run.lcmlog");
    let mut logger = util::start_logger(&url, &log);

    let cfg = CellConfig::default_cell().expect("the shipped cell");
    let lcm = Lcm::new(Some(&url)).expect("udpm");
    let shutdown = Shutdown::new();
    let publisher = NodeContext::new(&lcm, NodeKind::Voice, &shutdown, None);
    let plant = Plant::from_scene(&Scene::Shipped, plant_cfg, HOME_Q_RAD).expect("plant");
    let truth = Arc::new(Mutex::new(Truth::default()));
    let mut sim = Sim::new(plant, sim_config(Pace::Lockstep, Some(300.0)));
    let n_goals = goals.len();
    let (seen, stop) = (truth.clone(), shutdown.clone());
    // (task index, simulated time it was published, time it was reached)
    let mut at: (usize, f64, Option<f64>) = (0, 0.0, None);
    let tasks: Vec<hrc::ActiveTask> = goals
        .iter()
        .enumerate()
        .map(|(i, g)| hrc::ActiveTask {
            label: format!("goal {}", i + 1),
            ..hrc_control::position_task(i as i64 + 1, *g, TOLERANCE_M, 1.0)
        })
        .collect();
    sim.hook = Some(Box::new(move |p: &mut Plant| {
        std::thread::sleep(Duration::from_micros(1000));
        let (i, started, reached) = &mut at;
        if *i >= tasks.len() {
            return;
        }
        // Published every period until the next: a lost datagram cannot lose a task.
        let _ = publisher.publish(channels::ACTIVE_TASK, &tasks[*i]);
        let tcp = p.tcp_world();
        let g = goals[*i];
        let err = ((tcp[0] - g[0]).powi(2) + (tcp[1] - g[1]).powi(2) + (tcp[2] - g[2]).powi(2)).sqrt();
        if reached.is_none() && err <= TOLERANCE_M {
            *reached = Some(p.time_s());
            seen.lock().unwrap_or_else(PoisonError::into_inner).reached_s.push(p.time_s() - *started);
        }
        if reached.is_some_and(|r| p.time_s() > r + 0.2) {
            *i += 1;
            *started = p.time_s();
            *reached = None;
            if *i == tasks.len() {
                stop.set();
            }
        }
    }));
    let mut c = Composition::new(None);
    // The cell before its calibration: the controller knows no latency.
    let ctl = hrc_cell::cell::controller(&cfg, hrc_config::SolverChoice::ActiveSet, Clock::Wall, 0.0);
    c.add(ctl.expect("controller"));
    c.add(sim);
    c.run(&lcm, &shutdown).expect("the run");
    std::thread::sleep(Duration::from_millis(400));
    util::interrupt(&mut logger);
    let truth = std::mem::take(&mut *truth.lock().unwrap_or_else(PoisonError::into_inner));
    assert_eq!(truth.reached_s.len(), n_goals, "the plant reached every goal: {truth:?}");
    (log, truth)
}

fn twin() -> Predictor {
    let cfg = CellConfig::default_cell().expect("the shipped cell");
    Predictor::new(&Scene::Shipped, cfg, ur10e_model().expect("urdf"), 1, hrc_config::SolverChoice::ActiveSet)
        .expect("predictor")
}

#[test]
fn validation_reads_back_what_a_mismatched_plant_did_and_sees_the_twin_stray_from_it() {
    let dir = util::tempdir("mismatch");
    let (log, truth) = record(&dir, 17711, mismatch());
    let twin = twin();
    let mut seen: Vec<Episode> = Vec::new();
    let report = validate_log(&log, &twin, Settings { horizon_s: 10.0 }, &mut |e| seen.push(e.clone()), &mut |_, _| {})
        .expect("validates");
    assert_eq!(report.episodes.len(), GOALS.len(), "{report:#?}");
    assert_eq!(report.damaged_regions, 0);
    assert_eq!(report.agreement(), (GOALS.len(), GOALS.len()), "every goal reached, as predicted");
    for ((e, truth_s), goal) in seen.iter().zip(&truth.reached_s).zip(GOALS) {
        assert_eq!(e.goal_m, goal);
        let predicted = e.predicted.as_ref().expect("the twin predicts every episode");
        let actual_s = e.actual.time_to_goal_s.expect("reached");
        // What the log shows is what the plant did: the validator's reach time, from the
        // logged joint positions, is the plant's own within a few control periods.
        assert!((actual_s - truth_s).abs() <= 0.012, "task {}: log {actual_s:.3} s, plant {truth_s:.3} s", e.task_id);
        assert!(e.actual.final_error_m <= TOLERANCE_M);
        assert!(e.actual.min_operator_distance_m > 0.25 && e.actual.min_clearance_m > 0.2, "{e:?}");
        assert!(predicted.reached);
        let rms = e.tcp_rms_error_m.expect("paths compared");
        assert!(rms < 0.1, "task {}: tool-path RMS {rms} m", e.task_id);
        assert!(e.actual_path.len() > 100 && !e.predicted_path.is_empty());
    }
    let mean_rms = |v: &[Episode]| v.iter().filter_map(|e| e.tcp_rms_error_m).sum::<f64>() / v.len() as f64;
    // The paths are handed out and not kept in the report.
    assert!(report.episodes.iter().all(|e| e.actual_path.is_empty() && e.predicted_path.is_empty()));

    // The same run on an ideal plant: the twin's timing is the plant's.
    let (ideal_log, ideal_truth) = record(&dir, 17712, PlantConfig::ideal());
    let mut ideal = Vec::new();
    validate_log(&ideal_log, &twin, Settings { horizon_s: 10.0 }, &mut |e| ideal.push(e.clone()), &mut |_, _| {})
        .expect("validates");
    assert_eq!(ideal.len(), GOALS.len());
    for (e, truth_s) in ideal.iter().zip(&ideal_truth.reached_s) {
        let p_s = e.predicted.as_ref().expect("predicted").time_to_goal_s.expect("reached");
        let a_s = e.actual.time_to_goal_s.expect("reached");
        assert!((a_s - truth_s).abs() <= 0.012, "ideal plant: log {a_s} s, plant {truth_s} s");
        assert!((p_s - a_s).abs() <= 0.02, "ideal plant: predicted {p_s} s, recorded {a_s} s");
        assert!(e.tcp_rms_error_m.expect("compared") < 0.002, "{e:?}");
    }
    // The ideal twin does not know the latency, the masses and the damping: its tool path
    // strays from the mismatched plant's by several times what it does from the ideal one.
    let (mismatched, matched) = (mean_rms(&seen), mean_rms(&ideal));
    eprintln!("tool-path RMS: mismatched plant {mismatched:.4} m, ideal plant {matched:.4} m");
    assert!(mismatched > 3.0 * matched, "mismatched plant {mismatched} m, ideal plant {matched} m");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_log_without_mocap_or_tasks_names_what_is_missing_and_a_cut_log_is_salvaged() {
    let dir = util::tempdir("missing");
    let (log, _) = record(&dir, 17713, PlantConfig::ideal());
    let twin = twin();
    // Only the states: copy the log's state events into a new file.
    let bytes = std::fs::read(&log).expect("log");
    let (mut only_states, mut at) = (Vec::new(), 0);
    let mut last_event_at = 0;
    while at + 28 <= bytes.len() {
        let len = |i: usize| u32::from_be_bytes(bytes[at + i..at + i + 4].try_into().expect("4 bytes")) as usize;
        let end = at + 28 + len(20) + len(24);
        if &bytes[at + 28..at + 28 + len(20)] == channels::UR10E_STATE.as_bytes() {
            only_states.extend_from_slice(&bytes[at..end]);
        }
        last_event_at = at;
        at = end;
    }
    let states_log = dir.join("states.lcmlog");
    std::fs::write(&states_log, &only_states).expect("write");
    let err = validate_log(&states_log, &twin, Settings { horizon_s: 10.0 }, &mut |_| {}, &mut |_, _| {})
        .expect_err("nothing to validate");
    let text = err.to_string();
    assert!(text.contains("has no mocap (HRC_MOCAP), no tasks (HRC_ACTIVE_TASK)"), "{text}");
    assert!(text.contains("× HRC_UR10E_STATE"), "{text}");

    // The log cut in its last event: every episode is still there.
    let cut = dir.join("cut.lcmlog");
    std::fs::write(&cut, &bytes[..last_event_at + 31]).expect("write");
    let report =
        validate_log(&cut, &twin, Settings { horizon_s: 10.0 }, &mut |_| {}, &mut |_, _| {}).expect("salvaged");
    assert_eq!(report.episodes.len(), GOALS.len());
    assert_eq!(report.damaged_regions, 1);
    assert_eq!(report.agreement(), (GOALS.len(), GOALS.len()));
    // A horizon the predictor does not take is refused before anything is read.
    let err = validate_log(&cut, &twin, Settings { horizon_s: 0.0 }, &mut |_| {}, &mut |_, _| {}).expect_err("horizon");
    assert!(err.to_string().contains("the horizon must be in (0, 60] s, got 0"), "{err}");
    let _ = std::fs::remove_dir_all(dir);
}

/// The mismatch the tests give the plant: 40 ms of latency, a joint servo of 20 ms, masses
/// ×1.3, damping ×3.
fn mismatch() -> PlantConfig {
    PlantConfig {
        latency_s: 0.04,
        servo_time_constant_s: 0.02,
        mass_scale: 1.3,
        damping_scale: 3.0,
        seed: 7,
        ..PlantConfig::ideal()
    }
}

fn hrc(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_hrc")).args(args).output().expect("hrc runs")
}

#[test]
fn calibration_recovers_the_latency_and_servo_response_it_was_given_and_lowers_the_held_out_error() {
    let dir = util::tempdir("calibrate");
    let (log, _) = record(&dir, 17714, mismatch());
    let w = hrc_replay::calibrate::windows(&log, &mut |_, _| {}).expect("windows");
    // Up to six windows per motion; a window never spans a state the logger dropped.
    let (fit_windows, held_windows) = w.counts();
    assert!(fit_windows >= 4 && held_windows >= 1, "{:?}", w.counts());
    assert_eq!(w.held_out_tasks, [3], "the third motion is held out");
    let fit = hrc_replay::calibrate::fit(&Scene::Shipped, &w).expect("fit");
    assert!(fit.latency_s.identified && (fit.latency_s.value - 0.04).abs() <= 0.003, "{fit:#?}");
    let tau = fit.servo_time_constant_s;
    assert!(tau.identified && (tau.value - 0.02).abs() <= 0.004, "{fit:#?}");
    // A velocity servo hides the joint damping, and its integral action the masses: the
    // log cannot tell them, and the fit says so.
    assert!(!fit.damping_scale.identified && fit.damping_scale.value == 1.0, "{fit:#?}");
    assert!(!fit.mass_scale.identified && fit.mass_scale.value == 1.0 && fit.mass_scale.sensitivity.is_none());
    let (before, after) = fit.held_out_error;
    assert!(after.joint_rms_rad < 0.2 * before.joint_rms_rad, "held-out replay error {before:?} → {after:?}");

    // The command line: the file, its JSON, and the file taken by validate and predict.
    let file = dir.join("twin.toml");
    let out = hrc(&["-q", "calibrate", &log.display().to_string(), "--out", &file.display().to_string(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let latency = &v["parameters"]["latency_s"];
    assert_eq!(latency["identified"], true, "{v}");
    assert!((latency["value"].as_f64().expect("a value") - fit.latency_s.value).abs() <= 0.002, "{v}");
    assert_eq!(v["parameters"]["servo_time_constant_s"]["identified"], true, "{v}");
    assert_eq!(v["parameters"]["damping_scale"]["identified"], false, "{v}");
    assert_eq!(v["parameters"]["mass_scale"]["identified"], false, "{v}");
    let (b, a) = (v["before"]["tcp_rms_error_m"].as_f64(), v["after"]["tcp_rms_error_m"].as_f64());
    assert!(a.expect("after") < b.expect("before"), "the held-out tool-path error falls: {v}");
    assert_eq!(v["after"]["agreement"], serde_json::json!({"matched": 1, "total": 1}), "{v}");
    let text = std::fs::read_to_string(&file).expect("the calibration file");
    let cal = hrc_config::RobotCalibration::from_toml(&text, "twin.toml").expect("reads back");
    assert!((cal.latency_s - 0.04).abs() <= 0.003 && cal.damping_scale.is_none() && cal.mass_scale.is_none(), "{text}");
    assert!(cal.servo_time_constant_s.is_some_and(|t| (t - 0.02).abs() <= 0.004), "{text}");
    let again = hrc(&["-q", "calibrate", &log.display().to_string(), "--out", &file.display().to_string()]);
    assert_eq!(again.status.code(), Some(1), "an existing file is not overwritten");
    let out = hrc(&["validate", &log.display().to_string(), "--calibration", &file.display().to_string(), "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let calibrated: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let out = hrc(&["validate", &log.display().to_string(), "--json"]);
    let nominal: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let rms = |v: &serde_json::Value| -> f64 {
        v["episodes"].as_array().expect("episodes").iter().filter_map(|e| e["tcp_rms_error_m"].as_f64()).sum()
    };
    assert!(rms(&calibrated) < rms(&nominal), "calibrated {calibrated} against nominal {nominal}");
    let out = hrc(&["predict", "--scenario", "free_path", "--calibration", &file.display().to_string()]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    // A calibration file with an unknown field or a value out of range is refused by name.
    let bad = dir.join("bad.toml");
    for (text, want) in [
        ("[calibration]\nlatency_s = 0.01\nservo_gain = 3\n", "unknown field `servo_gain`"),
        ("[calibration]\nlatency_s = 2.0\n", "calibration.latency_s: must be in [0, 0.25] s, is 2"),
    ] {
        std::fs::write(&bad, text).expect("write");
        let out = hrc(&["predict", "--scenario", "free_path", "--calibration", &bad.display().to_string()]);
        assert_eq!(out.status.code(), Some(1));
        assert!(String::from_utf8_lossy(&out.stderr).contains(want), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Records a minute of a mismatched plant through 26 goals (about 62 s of motion) into `HRC_RECORD_OUT`
/// (default: a temporary file), for the measurements of the calibration's closing note:
/// `HRC_RECORD_OUT=minute.lcmlog cargo test --release --test recorded_runs -- --ignored`.
/// `HRC_RECORD_PLANT=latency_ms,mass_scale,damping_scale[,servo_ms]` gives another plant
/// than the tests'.
#[test]
#[ignore = "a minute of simulated motion; run by hand to measure"]
fn record_a_minute_of_a_mismatched_plant() {
    let dir = util::tempdir("minute");
    let goals: Vec<[f64; 3]> = (0..26).map(|i| GOALS[i % GOALS.len()]).collect();
    let plant = match std::env::var("HRC_RECORD_PLANT") {
        Ok(v) => {
            let x: Vec<f64> = v.split(',').map(|x| x.trim().parse().expect("a number")).collect();
            assert!((3..=4).contains(&x.len()), "HRC_RECORD_PLANT=latency_ms,mass_scale,damping_scale[,servo_ms]");
            PlantConfig {
                latency_s: x[0] * 1e-3,
                mass_scale: x[1],
                damping_scale: x[2],
                servo_time_constant_s: x.get(3).copied().unwrap_or(0.0) * 1e-3,
                ..mismatch()
            }
        }
        Err(_) => mismatch(),
    };
    let (log, truth) = record_goals(&dir, 17715, plant, &goals);
    assert_eq!(truth.reached_s.len(), goals.len());
    if let Ok(out) = std::env::var("HRC_RECORD_OUT") {
        std::fs::copy(&log, &out).expect("copy the log");
        eprintln!("recorded {} goals into {out}", goals.len());
    }
    let _ = std::fs::remove_dir_all(dir);
}
