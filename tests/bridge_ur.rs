//! The UR bridge end to end against the simulated robot's RTDE server (the MuJoCo plant
//! behind `SimRtdeRobot`, real time, loopback TCP): states reach the bus, commands from the
//! bus move the arm through the uploaded program, expired commands and a protective stop
//! do not, and a connection cut for 1 s is reported, the arm stops, and the bridge
//! connects again and resumes. Prints the RTDE-to-bus latency (median, p99).

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use hrc_bridge::ur::UrBridgeConfig;
use hrc_bus::{Lcm, now_utime};
use hrc_cell::harness::Composition;
use hrc_cell::nodes::{NodeReport, UrBridge};
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeKind, Shutdown};
use hrc_sim::{SimRtdeRobot, serve_rtde};
use hrc_twin::{Plant, PlantConfig};

const HOME: [f64; 6] = hrc_config::HOME_Q_RAD;
const PROTECTIVE_STOP: i32 = 3;

struct Shared {
    /// (controller time s, when the sample was handed to the RTDE server).
    published: Mutex<Vec<(f64, Instant)>>,
    q: Mutex<[f64; 6]>,
    /// Cut the RTDE connection for this long, once (ms; 0: no cut pending).
    cut_ms: AtomicI32,
    safety_mode: AtomicI32,
    /// The command code the bridge last wrote (input_int_register_24).
    command_code: AtomicI32,
    /// Stop the program once (as on the teach pendant).
    stop_program: AtomicBool,
    stop: AtomicBool,
}

/// The plant in real time behind the simulated controller on `rtde`/`script` ports.
fn spawn_robot(shared: Arc<Shared>) -> (thread::JoinHandle<()>, String, String) {
    let (tx, rx) = std::sync::mpsc::channel();
    let handle = thread::spawn(move || {
        let mut plant = Plant::from_scene(&hrc_twin::Scene::Shipped, PlantConfig::ideal(), HOME).expect("plant");
        let bind = |rtde: &str, script: &str| SimRtdeRobot::bind(rtde, Some(script), true).expect("sim robot");
        let mut robot = Some(bind("127.0.0.1:0", "127.0.0.1:0"));
        let rtde = robot.as_ref().map(|r| r.rtde_addr().to_string()).expect("addr");
        let script = robot.as_ref().and_then(|r| r.script_addr()).map(|a| a.to_string()).expect("addr");
        tx.send((rtde.clone(), script.clone())).expect("send");
        let start = Instant::now();
        let mut steps = 0u64;
        let mut back_at: Option<Instant> = None;
        while !shared.stop.load(Ordering::Relaxed) {
            let cut = shared.cut_ms.swap(0, Ordering::Relaxed);
            if cut > 0 {
                robot = None; // closes the connection and both ports
                back_at = Some(Instant::now() + Duration::from_millis(cut as u64));
            }
            if back_at.is_some_and(|t| Instant::now() >= t) {
                back_at = None;
                robot = Some(bind(&rtde, &script));
            }
            let s = plant.measured_state();
            *shared.q.lock().expect("lock") = s.q_rad;
            if let Some(r) = robot.as_mut() {
                r.set_safety_mode(shared.safety_mode.load(Ordering::Relaxed));
                if shared.stop_program.swap(false, Ordering::Relaxed) {
                    r.stop_program();
                }
                let code = r.server().inputs().int_registers[usize::from(hrc_rtde::script::COMMAND_REGISTER)];
                shared.command_code.store(code, Ordering::Relaxed);
                shared.published.lock().expect("lock").push((s.time_s, Instant::now()));
                serve_rtde(r, &mut plant, true);
            }
            plant.step();
            steps += 1;
            let target = start + Duration::from_secs_f64(steps as f64 * plant.timestep_s());
            if let Some(wait) = target.checked_duration_since(Instant::now()) {
                thread::sleep(wait);
            }
        }
    });
    let (rtde, script) = rx.recv().expect("addresses");
    (handle, rtde, script)
}

fn command(qd0: f64, valid_for_us: i64) -> hrc::JointVelocityCommand {
    let now = now_utime();
    hrc::JointVelocityCommand {
        utime: now,
        valid_until_utime: now + valid_for_us,
        qd_radps: [qd0, 0.0, 0.0, 0.0, 0.0, 0.0],
        accel_radps2: 40.0,
        ..Default::default()
    }
}

/// Publishes `cmd()` at 500 Hz for `d`; returns the shoulder pan's travel, rad.
fn drive(lcm: &Lcm, shared: &Shared, d: Duration, cmd: impl Fn() -> hrc::JointVelocityCommand) -> f64 {
    let q0 = shared.q.lock().expect("lock")[0];
    let until = Instant::now() + d;
    while Instant::now() < until {
        lcm.publish(channels::JOINT_VELOCITY_COMMAND, &cmd()).expect("publish");
        thread::sleep(Duration::from_millis(2));
    }
    thread::sleep(Duration::from_millis(50));
    shared.q.lock().expect("lock")[0] - q0
}

fn wait_status(
    sub: &hrc_bus::Subscription<hrc::BridgeStatus>,
    within: Duration,
    ok: impl Fn(&hrc::BridgeStatus) -> bool,
) -> Option<hrc::BridgeStatus> {
    let deadline = Instant::now() + within;
    while Instant::now() < deadline {
        if let Some(Ok(s)) = sub.recv_timeout(Duration::from_millis(50)).expect("recv")
            && ok(&s.msg)
        {
            return Some(s.msg);
        }
    }
    None
}

#[test]
fn the_bridge_drives_the_simulated_robot_over_rtde() {
    let shared = Arc::new(Shared {
        published: Mutex::new(Vec::with_capacity(1 << 16)),
        q: Mutex::new(HOME),
        cut_ms: AtomicI32::new(0),
        safety_mode: AtomicI32::new(1),
        command_code: AtomicI32::new(-1),
        stop_program: AtomicBool::new(false),
        stop: AtomicBool::new(false),
    });
    let (robot, rtde, script) = spawn_robot(shared.clone());
    let lcm = Lcm::new(Some("memq://")).expect("lcm");
    let states = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 1 << 14).expect("sub");
    let statuses = lcm.subscribe::<hrc::BridgeStatus>(channels::BRIDGE_STATUS, 256).expect("sub");
    let cfg = UrBridgeConfig {
        rtde_addr: rtde,
        script_addr: Some(script),
        script: hrc_bridge::ur::script_config(),
        timeout: Duration::from_secs(1),
        retry: Duration::from_millis(200),
    };
    let stop = Shutdown::new();
    let mut c = Composition::new(None);
    c.add(UrBridge { cfg });
    let bridge = c.start(&lcm, &stop).expect("the bridge starts");

    // Connected, program running, forwarding.
    let s = wait_status(&statuses, Duration::from_secs(10), |s| s.forwarding).expect("forwarding within 10 s");
    assert_eq!(s.bridge, "ur-rtde");
    assert_eq!(s.connection, hrc::BridgeStatus::CONNECTION_CONNECTED);

    // States: 500 Hz, in order, the plant's values; latency from the robot to the bus
    // (those from before the program ran are dropped first).
    while states.try_recv().is_some() {}
    let mut latencies_us = Vec::new();
    let mut last: Option<hrc::Ur10eState> = None;
    let t_end = Instant::now() + Duration::from_secs(2);
    while Instant::now() < t_end {
        if let Some(Ok(m)) = states.recv_timeout(Duration::from_millis(50)).expect("recv") {
            let arrived = Instant::now();
            let st = m.msg;
            assert_eq!(st.source, hrc::Ur10eState::SOURCE_RTDE);
            assert_eq!(st.robot_mode, hrc::Ur10eState::ROBOT_MODE_RUNNING);
            assert_eq!(st.safety_mode, hrc::Ur10eState::SAFETY_MODE_NORMAL);
            assert_eq!(st.runtime_state, hrc::Ur10eState::RUNTIME_PLAYING);
            if let Some(p) = &last {
                assert_eq!(st.seq, p.seq + 1);
                assert!(st.controller_time_s > p.controller_time_s);
            }
            let published = shared.published.lock().expect("lock");
            if let Some((_, at)) = published.iter().rev().find(|(t, _)| *t == st.controller_time_s) {
                latencies_us.push(arrived.duration_since(*at).as_secs_f64() * 1e6);
            }
            drop(published);
            last = Some(st);
        }
    }
    assert!(latencies_us.len() > 800, "{} states matched in 2 s (500 Hz expected)", latencies_us.len());
    latencies_us.sort_by(f64::total_cmp);
    let pct = |p: f64| latencies_us[((latencies_us.len() - 1) as f64 * p) as usize];
    eprintln!(
        "RTDE output → bus state: {} samples, median {:.0} µs, p99 {:.0} µs, max {:.0} µs",
        latencies_us.len(),
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    let st = last.expect("a state");
    let q = *shared.q.lock().expect("lock");
    assert!((st.q_rad[1] - q[1]).abs() < 1e-3, "bus {:?} plant {:?}", st.q_rad, q);

    // A valid command moves the arm: 0.2 rad/s for 0.5 s.
    let moved = drive(&lcm, &shared, Duration::from_millis(500), || command(0.2, 10_000));
    assert!(moved > 0.06 && moved < 0.14, "the shoulder pan moved {moved} rad (0.1 expected)");
    // Expired commands are never forwarded.
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(0.2, -1));
    assert!(moved.abs() < 0.005, "expired commands moved the arm by {moved} rad");
    // Nor a command valid for longer than 0.1 s, nor one that is not a number; the
    // program keeps running (a NaN would have made it fault).
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(0.2, 5_000_000));
    assert!(moved.abs() < 0.005, "a 5 s validity window moved the arm by {moved} rad");
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(f64::NAN, 10_000));
    assert!(moved.abs() < 0.005, "NaN moved the arm by {moved} rad");
    assert_eq!(shared.command_code.load(Ordering::Relaxed), hrc_rtde::script::command::HOLD);
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(0.2, 10_000));
    assert!(moved > 0.03, "the program still runs: moved {moved} rad");
    // A protective stop stops forwarding, says why, and the arm does not move.
    shared.safety_mode.store(PROTECTIVE_STOP, Ordering::Relaxed);
    let s = wait_status(&statuses, Duration::from_secs(5), |s| !s.forwarding).expect("not forwarding");
    assert!(s.detail.contains("protective stop"), "{}", s.detail);
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(0.2, 10_000));
    assert!(moved.abs() < 0.005, "moved {moved} rad in a protective stop");
    // The bridge itself holds (not only the robot's safety system).
    assert_eq!(shared.command_code.load(Ordering::Relaxed), hrc_rtde::script::command::HOLD);
    shared.safety_mode.store(1, Ordering::Relaxed);
    wait_status(&statuses, Duration::from_secs(5), |s| s.forwarding).expect("forwarding again");

    // The program is stopped on the robot: the bridge stops forwarding, says so, sends the
    // program again (the robot runs normally) and forwards again, on the same connection.
    shared.stop_program.store(true, Ordering::Relaxed);
    let s = wait_status(&statuses, Duration::from_secs(5), |s| !s.forwarding).expect("not forwarding");
    assert!(s.detail.contains("program not running"), "{}", s.detail);
    assert_eq!(s.connection, hrc::BridgeStatus::CONNECTION_CONNECTED);
    wait_status(&statuses, Duration::from_secs(10), |s| s.forwarding).expect("forwarding after the re-upload");
    let moved = drive(&lcm, &shared, Duration::from_millis(300), || command(0.2, 10_000));
    assert!(moved > 0.03, "after the re-upload the arm moved {moved} rad");

    // The connection is cut for 1 s while the arm moves under commands at 500 Hz: the arm
    // stops (the plant holds a command 4 ms), the bridge reports it, connects again,
    // uploads the program again and moves the arm again.
    let q_at = |shared: &Shared| shared.q.lock().expect("lock")[0];
    let start = Instant::now();
    let mut cut_at = None;
    let (mut q_cut, mut q_cut_50ms) = (0.0, None);
    while start.elapsed() < Duration::from_millis(1100) {
        lcm.publish(channels::JOINT_VELOCITY_COMMAND, &command(0.2, 10_000)).expect("publish");
        if cut_at.is_none() && start.elapsed() >= Duration::from_millis(300) {
            q_cut = q_at(&shared);
            shared.cut_ms.store(1000, Ordering::Relaxed);
            cut_at = Some(Instant::now());
        }
        if q_cut_50ms.is_none() && cut_at.is_some_and(|t| t.elapsed() >= Duration::from_millis(50)) {
            q_cut_50ms = Some(q_at(&shared));
        }
        thread::sleep(Duration::from_millis(2));
    }
    let cut_at = cut_at.expect("cut");
    let moved_before = q_cut - HOME[0];
    let coast = q_cut_50ms.expect("sampled") - q_cut;
    let during = q_at(&shared) - q_cut;
    assert!(moved_before > 0.1, "the arm was moving before the cut ({moved_before} rad since home)");
    let s = wait_status(&statuses, Duration::from_secs(5), |s| s.connection != hrc::BridgeStatus::CONNECTION_CONNECTED)
        .expect("a status that is not connected");
    assert!(!s.forwarding);
    // Commands sent while cut off (long-lived ones too) are not replayed afterwards.
    for _ in 0..50 {
        lcm.publish(channels::JOINT_VELOCITY_COMMAND, &command(0.2, 5_000_000)).expect("publish");
        thread::sleep(Duration::from_millis(2));
    }
    let back = wait_status(&statuses, Duration::from_secs(10), |s| s.forwarding).expect("forwarding after the cut");
    let resumed_after = cut_at.elapsed();
    let q_back = q_at(&shared);
    thread::sleep(Duration::from_millis(300));
    let replayed = q_at(&shared) - q_back;
    assert!(replayed.abs() < 0.005, "after reconnecting the arm moved {replayed} rad without a new command");
    assert!(during.abs() < 0.01, "the arm moved {during} rad while cut off (it must stop at once)");
    let moved = drive(&lcm, &shared, Duration::from_millis(500), || command(0.2, 10_000));
    assert!(moved > 0.06, "after reconnecting the arm moved {moved} rad");
    eprintln!(
        "cut 1 s at 0.2 rad/s: the arm coasted {:.5} rad in the first 50 ms and {:.5} rad in all; the bridge \
         reported '{}' ({}) and was forwarding again {:.2} s after the cut",
        coast,
        during,
        s.detail,
        match s.connection {
            0 => "disconnected",
            _ => "connecting",
        },
        resumed_after.as_secs_f64(),
    );
    assert_eq!(back.decode_errors, 0);

    stop.set();
    let Some(NodeReport::BridgeUr(stats)) = bridge.join().expect("bridge ran").take(NodeKind::BridgeUr) else {
        panic!("the bridge reports")
    };
    shared.stop.store(true, Ordering::Relaxed);
    robot.join().expect("robot thread");
    assert!(stats.connects >= 2, "{stats:?}");
    assert!(stats.speedj_sent > 500 && stats.hold_sent > 100, "{stats:?}");
    assert!(stats.expired_commands > 0, "{stats:?}");
    assert!(stats.refused_commands > 100, "5 s windows and NaN refused: {stats:?}");
    assert!(stats.uploads >= 3, "one per connection and one after the stop: {stats:?}");
    assert_eq!(stats.connects, 2, "the re-upload needed no reconnection: {stats:?}");
}
