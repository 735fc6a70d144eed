//! The twin node over a real LCM bus: in sync → a verdict; stale → refused with the
//! reason; a bad task → refused, never predicted.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hrc_bus::{Lcm, now_utime};
use hrc_config::{CellConfig, Clock, HOME_Q_RAD, SolverChoice, ur10e_model};
use hrc_control::position_task;
use hrc_msgs::{channels, hrc};
use hrc_twin::Scene;
use hrc_twin::predictor::Predictor;
use hrc_twin::twin_node::{TwinSync, run_twin};

fn frame(turtlebot: [f64; 3]) -> hrc::MocapFrame {
    hrc_control::mocap_frame(&[("turtlebot", turtlebot), ("operator_hand", [-1.35, 0.9, 0.3])])
}

fn request(id: i64, goal: [f64; 3]) -> hrc::PredictionRequest {
    hrc::PredictionRequest {
        request_id: id,
        task: position_task(id, goal, 0.01, 1.0),
        horizon_s: 5.0,
        allow_relaxation: true,
        max_alternatives: 4,
        ..Default::default()
    }
}

#[test]
fn the_twin_answers_requests_on_the_bus() {
    let predictor = Predictor::new(
        &Scene::Shipped,
        CellConfig::default_cell().expect("cfg"),
        ur10e_model().expect("urdf"),
        2,
        SolverChoice::ActiveSet,
    )
    .expect("predictor");
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let results = lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 16).expect("subscribe");
    let stop = Arc::new(AtomicBool::new(false));
    let node = {
        let shutdown = hrc_node::Shutdown::from_flag(stop.clone());
        let ctx = hrc_node::NodeContext::new(&lcm, hrc_node::NodeKind::Twin, &shutdown, None);
        std::thread::spawn(move || run_twin(&ctx, &predictor, Clock::Wall).expect("twin runs"))
    };
    let wait = |id: i64| loop {
        if let Some(Ok(r)) = results.recv_timeout(Duration::from_secs(10)).expect("bus") {
            if r.msg.request_id == id {
                return r.msg;
            }
        } else {
            panic!("no answer to request {id}");
        }
    };
    // Nothing synced yet: refused as stale. (Sent until the node has subscribed.)
    let r = loop {
        lcm.publish(channels::PREDICTION_REQUEST, &request(1, [-0.6, -0.4, 0.1])).expect("publish");
        if let Some(Ok(r)) = results.recv_timeout(Duration::from_millis(100)).expect("bus") {
            break r.msg;
        }
    };
    while results.recv_timeout(Duration::from_millis(100)).expect("bus").is_some() {}
    assert!(!r.feasible);
    assert_eq!(r.reason_code, hrc::PredictionResult::REASON_STALE_TWIN);
    assert!(r.reason.contains("no robot state"), "{}", r.reason);
    // Synced: the paper's blocked place gets alternatives. (A state is stamped when sent.)
    let state = || hrc::Ur10eState { q_rad: HOME_Q_RAD, utime: now_utime(), ..Default::default() };
    lcm.publish(channels::UR10E_STATE, &state()).expect("publish");
    lcm.publish(channels::MOCAP, &frame([-0.55, 0.22, 0.096])).expect("publish");
    std::thread::sleep(Duration::from_millis(10));
    lcm.publish(channels::UR10E_STATE, &state()).expect("publish");
    lcm.publish(channels::MOCAP, &frame([-0.55, 0.22, 0.096])).expect("publish");
    lcm.publish(channels::PREDICTION_REQUEST, &request(2, [-0.55, 0.45, 0.10])).expect("publish");
    let r = wait(2);
    assert!(!r.feasible, "{}", r.reason);
    assert_eq!(r.reason_code, hrc::PredictionResult::REASON_TASK_NOT_CONVERGED);
    assert!(r.num_alternatives >= 1 && r.alternatives.len() == r.num_alternatives as usize);
    let a = &r.alternatives[0];
    assert!(a.feasible && a.d_min_m < 0.2 && a.explanation.contains("turtlebot"), "{a:?}");
    assert!(a.limits.iter().any(|l| l.name == "clearance:turtlebot" && l.relaxed));
    // Where the answer's time went, on the wire.
    let w = &r.work;
    assert_eq!((w.nominal.rollouts, w.relaxed_search.rollouts, w.physics_steps_per_period), (1, 1, 2), "{w:?}");
    assert!(w.nominal.periods > 0 && w.verification.rollouts >= i32::from(r.num_alternatives), "{w:?}");
    assert!(w.nominal.busy_ms > 0.0 && w.threads >= 1, "{w:?}");
    // A bad task is refused with the controller's reason.
    lcm.publish(channels::UR10E_STATE, &state()).expect("publish");
    lcm.publish(channels::MOCAP, &frame([-0.55, 0.22, 0.096])).expect("publish");
    lcm.publish(channels::PREDICTION_REQUEST, &request(3, [-3.0, 0.0, 0.1])).expect("publish");
    let r = wait(3);
    assert_eq!(r.reason_code, hrc::PredictionResult::REASON_INVALID_REQUEST);
    assert!(r.reason.contains("outside the workspace"), "{}", r.reason);
    stop.store(true, Ordering::Relaxed);
    let stats = node.join().expect("thread");
    assert!(stats.requests >= 3);
    assert_eq!(stats.refused, stats.requests - 1, "only the synced, valid request was predicted");
}

#[test]
fn sync_ages_and_velocity_estimates() {
    let cfg = CellConfig::default_cell().expect("cfg");
    let mut sync = TwinSync::new(&cfg);
    assert!(sync.staleness(0).is_some());
    // Samples are stamped when sent and arrive at once.
    let state = |t: i64| hrc::Ur10eState { q_rad: HOME_Q_RAD, utime: t, ..Default::default() };
    let frame_at = |p: [f64; 3], t: i64| hrc::MocapFrame { utime: t, ..frame(p) };
    sync.on_state(&state(0), 0);
    assert!(sync.staleness(1000).expect("mocap missing").contains("not been tracked"));
    for k in 0..20 {
        // The TurtleBot moves at 0.2 m/s along x, frames every 10 ms.
        sync.on_mocap(&frame_at([-1.0 + 0.002 * k as f64, 0.5, 0.096], k * 10_000), k * 10_000);
    }
    sync.on_state(&state(190_000), 190_000);
    // A state read late is as old as its stamp.
    let mut late = sync.clone();
    late.on_state(&state(120_000), 190_000);
    assert_eq!(late.staleness(190_000), None, "the newer state stays in force");
    assert_eq!(sync.staleness(190_000), None);
    let snap = sync.snapshot();
    let tb = snap.bodies.iter().find(|b| b.name == "turtlebot").expect("tracked");
    assert!((tb.velocity_mps[0] - 0.2).abs() < 0.01, "{:?}", tb.velocity_mps);
    assert!((sync.body_age_s("turtlebot", 200_000) - 0.01).abs() < 1e-9);
    assert!(sync.staleness(190_000 + 100_000).expect("stale").contains("ms old"));
    // Non-finite input does not enter the snapshot.
    let mut bad = state(300_000);
    bad.q_rad[0] = f64::NAN;
    sync.on_state(&bad, 300_000);
    // A bad mocap sample among good ones: the last valid pose stays, and only its age
    // makes the twin stale (the controller does the same).
    let mut bad = frame_at([f64::NAN, 0.5, 0.096], 195_000);
    bad.bodies[0].position_m[0] = f64::NAN;
    sync.on_mocap(&bad, 195_000);
    let tb = sync.snapshot().bodies.into_iter().find(|b| b.name == "turtlebot").expect("tracked");
    assert!(tb.position_m[0].is_finite() && tb.velocity_mps.iter().all(|v| v.is_finite()));
    assert_eq!(sync.snapshot().q_rad, HOME_Q_RAD);
}
