//! The controller node with an explicit clock: watchdog, invalid input, task validation.

use hrc_config::{CellConfig, SolverChoice, ur10e_model};
use hrc_control::ControllerNode;
use hrc_msgs::hrc;

const HOME: [f64; 6] = hrc_config::HOME_Q_RAD;
const MS: i64 = 1000;

fn node() -> ControllerNode {
    ControllerNode::new(
        CellConfig::default_cell().expect("valid"),
        ur10e_model().expect("urdf"),
        SolverChoice::ActiveSet,
    )
    .expect("node")
}

fn state(seq: i64, q: [f64; 6]) -> hrc::Ur10eState {
    hrc::Ur10eState { seq, q_rad: q, ..Default::default() }
}

/// A state or frame as its source stamps it when it is sent at `t` (µs; delivery takes
/// no time in these tests).
fn stamped<M: Stamped>(mut m: M, t: i64) -> M {
    m.stamp(t);
    m
}

trait Stamped: Clone {
    fn stamp(&mut self, t: i64);
}

impl Stamped for hrc::Ur10eState {
    fn stamp(&mut self, t: i64) {
        self.utime = t;
    }
}

impl Stamped for hrc::MocapFrame {
    fn stamp(&mut self, t: i64) {
        self.utime = t;
    }
}

fn mocap() -> hrc::MocapFrame {
    hrc_control::mocap_frame(&[("turtlebot", [-1.05, 0.55, 0.096]), ("operator_hand", [-1.35, 0.9, 0.3])])
}

fn task(id: i64, goal: [f64; 3]) -> hrc::ActiveTask {
    hrc_control::position_task(id, goal, 0.01, 1.0)
}

const STOP: i32 = hrc::ControlStatus::FLAG_STATE_STALE
    | hrc::ControlStatus::FLAG_MOCAP_STALE
    | hrc::ControlStatus::FLAG_NONFINITE_INPUT;

#[test]
fn tracks_a_goal_when_inputs_are_fresh() {
    let mut n = node();
    n.on_task(&task(7, [-0.6, -0.4, 0.1])).expect("valid task");
    n.on_state(&stamped(state(1, HOME), 0), 0);
    n.on_mocap(&stamped(mocap(), 0), 0);
    let (cmd, status) = n.tick(MS);
    assert_eq!(status.flags & STOP, 0, "flags {:#x}", status.flags);
    assert_eq!(status.qp_status, hrc::ControlStatus::QP_SOLVED);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_TRACKING);
    assert!(cmd.qd_radps.iter().any(|v| v.abs() > 1e-3), "moves towards the goal: {:?}", cmd.qd_radps);
    assert_eq!(cmd.task_id, 7);
    assert_eq!(cmd.state_seq, 1);
    assert_eq!(cmd.valid_until_utime, MS + 10 * MS);
    assert!(status.num_constraints as usize == status.constraints.len() && status.num_constraints > 20);
    assert!(status.task_error_m > 0.1);
}

#[test]
fn stale_state_and_stale_mocap_command_zero() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    // Nothing received yet.
    let (cmd, status) = n.tick(0);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_STATE_STALE, 0);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
    // State but never any mocap of the configured bodies.
    n.on_state(&stamped(state(1, HOME), 0), 0);
    let (cmd, status) = n.tick(MS);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_MOCAP_STALE, 0);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO);
    // Fresh: moves. 6 ms later (3 periods): still fresh. 6.001 ms: stale.
    n.on_mocap(&stamped(mocap(), MS), MS);
    assert_eq!(n.tick(2 * MS).1.flags & STOP, 0);
    assert_eq!(n.tick(6 * MS).1.flags & STOP, 0);
    let (cmd, status) = n.tick(6 * MS + 1);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_STATE_STALE, 0);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
    // Mocap older than max_age_s = 50 ms.
    n.on_state(&stamped(state(2, HOME), 50 * MS), 50 * MS);
    assert_eq!(n.tick(51 * MS).1.flags & STOP, 0);
    n.on_state(&stamped(state(3, HOME), 52 * MS), 52 * MS);
    let status = n.tick(52 * MS).1;
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_MOCAP_STALE, 0, "mocap from t = 1 ms is 51 ms old");
    // A body whose tracking is lost does not refresh its age.
    let mut lost = mocap();
    lost.bodies[0].tracking_valid = false;
    n.on_mocap(&stamped(lost.clone(), 53 * MS), 53 * MS);
    n.on_state(&stamped(state(4, HOME), 53 * MS), 53 * MS);
    assert_ne!(n.tick(53 * MS).1.flags & hrc::ControlStatus::FLAG_MOCAP_STALE, 0);
}

#[test]
fn nan_anywhere_commands_zero() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    n.on_mocap(&stamped(mocap(), 0), 0);
    let mut q = HOME;
    q[3] = f64::NAN;
    n.on_state(&stamped(state(1, q), 0), 0);
    let (cmd, status) = n.tick(MS);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_NONFINITE_INPUT, 0);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_INVALID_INPUT_ZERO);
    let mut qd = state(2, HOME);
    qd.qd_radps[0] = f64::INFINITY;
    n.on_state(&stamped(qd, MS), MS);
    assert_eq!(n.tick(MS).0.qd_radps, [0.0; 6]);
    // A NaN obstacle pose is ignored (the body then goes stale), never used.
    n.on_state(&stamped(state(3, HOME), 2 * MS), 2 * MS);
    let mut bad = mocap();
    bad.bodies[0].position_m[1] = f64::NAN;
    n.on_mocap(&stamped(bad, 2 * MS), 2 * MS);
    let (_, status) = n.tick(2 * MS);
    assert_eq!(status.flags & STOP, 0, "the last good pose is 2 ms old");
    assert!(status.min_clearance_m.is_finite());
}

#[test]
fn bad_tasks_are_rejected_and_the_previous_task_stays() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let mut cases: Vec<(hrc::ActiveTask, &str)> = Vec::new();
    cases.push((task(2, [-3.0, 0.0, 0.3]), "outside the workspace"));
    cases.push((task(3, [-0.6, -0.4, f64::NAN]), "not a finite position"));
    let mut t = task(4, [-0.6, -0.4, 0.1]);
    t.d_min_m = -0.1;
    cases.push((t, "negative"));
    for s in [0.0, -0.5, 1.5, f64::NAN] {
        let mut t = task(5, [-0.6, -0.4, 0.1]);
        t.speed_scale = s;
        cases.push((t, "speed scale"));
    }
    let mut t = task(6, [-0.6, -0.4, 0.1]);
    t.frame = "tool0".into();
    cases.push((t, "unknown frame"));
    let mut t = task(7, [-0.6, -0.4, 0.1]);
    t.num_limits = 1;
    t.limits = vec![hrc::LimitSetting {
        name: "clearance:turtlebot".into(),
        relaxable: true,
        relaxed: true,
        nominal: 0.2,
        value: 0.01,
    }];
    cases.push((t, "may not go below"));
    let mut t = task(8, [-0.6, -0.4, 0.1]);
    t.num_limits = 1;
    t.limits = vec![hrc::LimitSetting {
        name: "separation:operator_hand".into(),
        relaxable: false,
        relaxed: true,
        nominal: 0.25,
        value: 0.1,
    }];
    cases.push((t, "non-relaxable"));
    let mut t = task(9, [-0.6, -0.4, 0.1]);
    t.kind = 42;
    cases.push((t, "unknown task kind"));
    for (t, want) in cases {
        let e = n.on_task(&t).expect_err(want);
        assert!(e.reason.contains(want), "{}: {}", t.task_id, e.reason);
        assert_eq!(n.task().task_id, 1, "the previous task stays in force");
        n.on_state(&stamped(state(1, HOME), 0), 0);
        n.on_mocap(&stamped(mocap(), 0), 0);
        let (cmd, status) = n.tick(MS);
        assert_ne!(status.flags & hrc::ControlStatus::FLAG_TASK_REJECTED, 0);
        assert_eq!(status.message, e.reason);
        assert_eq!(cmd.task_id, 1);
    }
    // An accepted relaxation within the floor.
    let mut t = task(10, [-0.6, -0.4, 0.1]);
    t.num_limits = 1;
    t.limits = vec![hrc::LimitSetting {
        name: "clearance:turtlebot".into(),
        relaxable: true,
        relaxed: true,
        nominal: 0.2,
        value: 0.08,
    }];
    n.on_task(&t).expect("0.08 m is above the 0.05 m floor");
    assert_eq!(n.task().clearance_m, vec![0.08]);
    let (_, status) = n.tick(MS);
    assert_eq!(status.flags & hrc::ControlStatus::FLAG_TASK_REJECTED, 0);
    assert!(status.message.is_empty());
}

#[test]
fn a_stop_task_commands_zero_at_once_and_hold_decelerates() {
    // Accelerate for a while so the acceleration bound would matter.
    let moving = |n: &mut ControllerNode| {
        n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid task");
        let mut t = 0;
        for i in 0..50 {
            t = i * 2 * MS;
            n.on_state(&stamped(state(i, HOME), t), t);
            n.on_mocap(&stamped(mocap(), t), t);
            n.tick(t);
        }
        t
    };
    let mut n = node();
    let t = moving(&mut n);
    let stop = hrc::ActiveTask { task_id: 2, kind: hrc::ActiveTask::KIND_NONE, ..Default::default() };
    n.on_task(&stop).expect("a stop is always accepted");
    n.on_state(&stamped(state(60, HOME), t + 2 * MS), t + 2 * MS);
    n.on_mocap(&stamped(mocap(), t + 2 * MS), t + 2 * MS);
    let (cmd, status) = n.tick(t + 2 * MS);
    assert_eq!(cmd.qd_radps, [0.0; 6], "zero on the first tick after the stop");
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_STOPPED, "flags {:#x} {}", status.flags, status.message);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_ZERO_COMMAND, 0);
    assert_eq!(status.task_id, 2);

    // A hold instead keeps the barriers and the acceleration bound: it slows down.
    let mut n = node();
    let t = moving(&mut n);
    let hold = hrc::ActiveTask { task_id: 3, kind: hrc::ActiveTask::KIND_HOLD, speed_scale: 1.0, ..Default::default() };
    n.on_task(&hold).expect("valid");
    n.on_state(&stamped(state(60, HOME), t + 2 * MS), t + 2 * MS);
    n.on_mocap(&stamped(mocap(), t + 2 * MS), t + 2 * MS);
    let (cmd, _) = n.tick(t + 2 * MS);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_TRACKING);
    assert!(cmd.qd_radps.iter().any(|v| v.abs() > 1e-3), "a hold ramps down: {:?}", cmd.qd_radps);
}

#[test]
fn a_new_task_does_not_inherit_the_stall_flag_while_the_qp_is_not_run() {
    let mut n = node();
    // A goal behind the TurtleBot: the task stalls.
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let blocker = hrc_control::mocap_frame(&[("turtlebot", [-0.6, -0.4, 0.1]), ("operator_hand", [-1.35, 0.9, 0.3])]);
    let mut stalled = false;
    let mut t = 0;
    // The joints report the velocity commanded (the tracking check is content), the
    // position stays: the task makes no progress.
    let mut qd = [0.0; 6];
    for i in 0..2000 {
        t = i * 2 * MS;
        n.on_state(&stamped(hrc::Ur10eState { qd_radps: qd, ..state(i, HOME) }, t), t);
        n.on_mocap(&stamped(blocker.clone(), t), t);
        let (cmd, status) = n.tick(t);
        assert_eq!(status.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT, 0, "{}", status.message);
        qd = cmd.qd_radps;
        stalled |= status.stalled;
    }
    assert!(stalled, "the blocked task stalls (the arm does not move in this test)");
    // New task while mocap is stale: the QP does not run, and the new task is not stalled.
    n.on_task(&task(2, [-0.75, 0.15, 0.1])).expect("valid");
    n.on_state(&stamped(state(3000, HOME), t + 200 * MS), t + 200 * MS);
    let (_, s) = n.tick(t + 200 * MS);
    assert_ne!(s.flags & hrc::ControlStatus::FLAG_MOCAP_STALE, 0);
    assert_eq!(s.task_id, 2);
    assert!(!s.stalled, "the stall belonged to task 1");
}

fn bridge(name: &str, connection: i8, age_us: i64, forwarding: bool) -> hrc::BridgeStatus {
    hrc::BridgeStatus { bridge: name.into(), connection, last_sample_age_us: age_us, forwarding, ..Default::default() }
}

#[test]
fn an_unhealthy_or_silent_bridge_is_stale_input() {
    const UNHEALTHY: i32 = hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY;
    const CONNECTED: i8 = hrc::BridgeStatus::CONNECTION_CONNECTED;
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let fresh = |n: &mut ControllerNode, t: i64| {
        n.on_state(&stamped(state(t, HOME), t), t);
        n.on_mocap(&stamped(mocap(), t), t);
        let (cmd, status) = n.tick(t);
        (cmd.qd_radps, cmd.reason, status.flags)
    };
    // No bridge has ever reported (the simulator): nothing to judge.
    let (qd, _, flags) = fresh(&mut n, MS);
    assert_eq!(flags & UNHEALTHY, 0);
    assert!(qd.iter().any(|v| v.abs() > 1e-3));
    // A healthy RTDE bridge: still moves.
    n.on_bridge_status(&bridge("ur-rtde", CONNECTED, 2000, true), 2 * MS);
    let (qd, _, flags) = fresh(&mut n, 3 * MS);
    assert_eq!(flags & UNHEALTHY, 0);
    assert!(qd.iter().any(|v| v.abs() > 1e-3));
    // Each way of being unhealthy commands zero and says why.
    for (what, b) in [
        ("disconnected", bridge("ur-rtde", hrc::BridgeStatus::CONNECTION_DISCONNECTED, 2000, true)),
        ("connecting", bridge("ur-rtde", hrc::BridgeStatus::CONNECTION_CONNECTING, -1, false)),
        ("old sample", bridge("ur-rtde", CONNECTED, 300_000, true)),
        ("no sample yet", bridge("ur-rtde", CONNECTED, -1, true)),
        ("not forwarding", bridge("ur-rtde", CONNECTED, 2000, false)),
    ] {
        n.on_bridge_status(&b, 4 * MS);
        let (qd, reason, flags) = fresh(&mut n, 5 * MS);
        assert_ne!(flags & UNHEALTHY, 0, "{what}");
        assert_eq!(qd, [0.0; 6], "{what}");
        assert_eq!(reason, hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO, "{what}");
    }
    // Healthy again, then a second bridge that is not: zero.
    n.on_bridge_status(&bridge("ur-rtde", CONNECTED, 2000, true), 6 * MS);
    assert_eq!(fresh(&mut n, 7 * MS).2 & UNHEALTHY, 0);
    n.on_bridge_status(&bridge("natnet", hrc::BridgeStatus::CONNECTION_DISCONNECTED, -1, true), 8 * MS);
    assert_ne!(fresh(&mut n, 9 * MS).2 & UNHEALTHY, 0);
    n.on_bridge_status(&bridge("natnet", CONNECTED, 8000, true), 10 * MS);
    assert_eq!(fresh(&mut n, 11 * MS).2 & UNHEALTHY, 0);
    // A bridge that falls silent: unhealthy after 1.5 s without a status.
    n.on_bridge_status(&bridge("natnet", CONNECTED, 8000, true), 1500 * MS);
    n.on_bridge_status(&bridge("ur-rtde", CONNECTED, 2000, true), 1500 * MS);
    assert_eq!(fresh(&mut n, 3000 * MS).2 & UNHEALTHY, 0, "both statuses are 1.5 s old");
    n.on_bridge_status(&bridge("ur-rtde", CONNECTED, 2000, true), 3001 * MS);
    let (qd, _, flags) = fresh(&mut n, 3001 * MS);
    assert_ne!(flags & UNHEALTHY, 0, "natnet silent for 1.501 s");
    assert_eq!(qd, [0.0; 6]);
}

/// Runs `n` on fresh states for `ticks` periods from `t0`, the joints following the
/// commands; returns the time of the last tick and the last command.
fn follow(n: &mut ControllerNode, t0: i64, first_seq: i64, ticks: i64) -> (i64, [f64; 6]) {
    let mut qd = [0.0; 6];
    let mut t = t0;
    for i in 0..ticks {
        t = t0 + i * 2 * MS;
        n.on_state(&stamped(hrc::Ur10eState { qd_radps: qd, ..state(first_seq + i, HOME) }, t), t);
        n.on_mocap(&stamped(mocap(), t), t);
        qd = n.tick(t).0.qd_radps;
    }
    (t, qd)
}

#[test]
fn states_read_late_are_as_old_as_their_stamps_and_never_tracked() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let (t, _) = follow(&mut n, 0, 1, 50);
    assert_eq!(n.tick(t).0.reason, hrc::JointVelocityCommand::REASON_TRACKING);
    // The controller was not scheduled for a second: the states of that second (those
    // that fit in the socket) are read at once when it wakes.
    let woke = t + 1_000_000;
    for k in 0..100 {
        let sent = t + 2 * MS * (k + 1);
        n.on_state(&stamped(state(100 + k, HOME), sent), woke);
        let (cmd, status) = n.tick(woke);
        assert_ne!(status.flags & hrc::ControlStatus::FLAG_STATE_STALE, 0, "state {k} counted as fresh");
        assert_eq!(cmd.qd_radps, [0.0; 6]);
        assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO);
    }
    // The first fresh state: tracking again.
    n.on_state(&stamped(state(1000, HOME), woke + MS), woke + MS);
    n.on_mocap(&stamped(mocap(), woke + MS), woke + MS);
    let (cmd, status) = n.tick(woke + MS);
    assert_eq!(status.flags & STOP, 0, "flags {:#x}", status.flags);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_TRACKING);
}

#[test]
fn a_robot_or_mocap_that_restarts_or_changes_source_drops_the_task_until_it_is_issued_again() {
    type Restart = fn(&mut ControllerNode, i64);
    let restarts: [(&str, Restart); 5] = [
        ("the robot's controller time went back", |n, t| {
            n.on_state(&stamped(hrc::Ur10eState { controller_time_s: -5.0, ..state(10_000, HOME) }, t), t)
        }),
        ("states missing for 1.2 s", |n, t| n.on_state(&stamped(state(10_000, HOME), t + 1_200_000), t + 1_200_000)),
        ("the state sequence went back", |n, t| n.on_state(&stamped(state(1, HOME), t), t)),
        ("another robot source", |n, t| {
            let mut s = stamped(state(10_000, HOME), t);
            s.auth.sender_id = 99;
            n.on_state(&s, t)
        }),
        ("another mocap source", |n, t| {
            let mut m = stamped(mocap(), t);
            m.auth.sender_id = 99;
            n.on_mocap(&m, t)
        }),
    ];
    for (what, restart) in restarts {
        let mut n = node();
        n.on_task(&task(5, [-0.6, -0.4, 0.1])).expect("valid");
        let (t, _) = follow(&mut n, 0, 1, 20);
        restart(&mut n, t + 2 * MS);
        n.on_state(&stamped(state(20_000, HOME), t + 2 * MS), t + 2 * MS);
        let (cmd, status) = n.tick(t + 2 * MS);
        assert_eq!(status.task_id, 0, "{what}: the task is dropped");
        assert_ne!(status.flags & hrc::ControlStatus::FLAG_TASK_DROPPED, 0, "{what}");
        assert!(
            status.message.contains("restarted") || status.message.contains("missing"),
            "{what}: {}",
            status.message
        );
        assert_eq!(cmd.task_id, 0);
        assert!(n.task().goal_world_m.is_none(), "{what}: it holds");
        // Issued again: it moves.
        n.on_task(&task(6, [-0.6, -0.4, 0.1])).expect("valid");
        let (_, status) = n.tick(t + 2 * MS);
        assert_eq!(status.flags & hrc::ControlStatus::FLAG_TASK_DROPPED, 0, "{what}");
        assert_eq!(status.task_id, 6);
    }
}

#[test]
fn a_joint_that_does_not_follow_its_commands_stops_the_arm_until_the_next_task() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let (mut t, mut qd) = follow(&mut n, 0, 1, 100);
    // A forged command moves joint 1 at 1 rad/s faster than the controller wants.
    let mut fault_at = None;
    for k in 0..100 {
        t += 2 * MS;
        let mut measured = qd;
        measured[0] += 1.0;
        n.on_state(&stamped(hrc::Ur10eState { qd_radps: measured, ..state(200 + k, HOME) }, t), t);
        n.on_mocap(&stamped(mocap(), t), t);
        let (cmd, status) = n.tick(t);
        qd = cmd.qd_radps;
        if status.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT != 0 {
            assert_eq!(cmd.qd_radps, [0.0; 6]);
            assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_FAULT_ZERO);
            assert!(
                status.message.contains("joint 1") && status.message.contains("does not follow"),
                "{}",
                status.message
            );
            fault_at.get_or_insert(k);
        } else {
            assert!(fault_at.is_none(), "the fault is latched");
        }
    }
    let k = fault_at.expect("a fault");
    // The bound is 0.05 s: 25 periods, and at most two more.
    assert!((24..=27).contains(&k), "fault after {k} periods");
    // Joint 1 behaves again: still held, until a new task.
    let (t, _) = follow(&mut n, t + 2 * MS, 400, 10);
    assert_ne!(n.tick(t).1.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT, 0);
    n.on_task(&task(2, [-0.6, -0.4, 0.1])).expect("valid");
    assert_eq!(n.tick(t).1.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT, 0);
    assert_eq!(n.tick(t).0.reason, hrc::JointVelocityCommand::REASON_TRACKING);
}

/// An arm that moves at the velocity commanded `delay` periods before (plus `forged`
/// rad/s on joint 1): a link with that command latency. The first period at which the
/// tracking check stopped the arm, if it did.
/// Where the TurtleBot stands in the latency test: between the arm and its goal.
const TB_AT: [f64; 3] = [-0.65, -0.2, 0.1];
fn follow_late(n: &mut ControllerNode, delay: usize, forged: f64, ticks: i64) -> Option<i64> {
    let mut sent = std::collections::VecDeque::from(vec![[0.0; 6]; delay + 1]);
    let mut q = HOME;
    for k in 0..ticks {
        let t = k * 2 * MS;
        let mut measured = sent.pop_front().expect("delay + 1 commands");
        measured[0] += forged;
        for (q, qd) in q.iter_mut().zip(measured) {
            *q += qd * 0.002;
        }
        n.on_state(&stamped(hrc::Ur10eState { qd_radps: measured, ..state(1 + k, q) }, t), t);
        // The TurtleBot stands between the arm and its goal: the barrier brakes it.
        n.on_mocap(
            &stamped(hrc_control::mocap_frame(&[("turtlebot", TB_AT), ("operator_hand", [-1.35, 0.9, 0.3])]), t),
            t,
        );
        let (cmd, status) = n.tick(t);
        if status.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT != 0 {
            return Some(k);
        }
        sent.push_back(cmd.qd_radps);
    }
    None
}

#[test]
fn the_tracking_check_allows_for_the_command_latency_it_is_given_and_no_more() {
    // 40 ms late (20 periods): while the arm accelerates at the 40 rad/s² bound, the
    // measured velocity trails the newest commands by up to 1.6 rad/s, and the barrier
    // of the TurtleBot, braking an arm that answers 40 ms late, swings its joints.
    let moving = |latency_s: Option<f64>, forged: f64| {
        let mut n = node();
        if let Some(l) = latency_s {
            n.set_command_latency(l).expect("in range");
        }
        n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
        follow_late(&mut n, 20, forged, 400)
    };
    assert!(moving(None, 0.0).is_some(), "a check that ignores the latency stops an arm that follows every command");
    assert_eq!(moving(Some(0.04), 0.0), None, "the latency allowed for: no fault");
    // Told 40 ms, an arm 1 rad/s off is still stopped: not before the grace window of
    // latency + 100 ms (70 periods) has filled, and within 0.4 s.
    let k = moving(Some(0.04), 1.0).expect("a forged joint still faults");
    assert!((70..=200).contains(&k), "fault after {k} periods");
    // Told a latency beyond what a calibration may state: refused, naming the field.
    let mut n = node();
    let e = n.set_command_latency(0.3).expect_err("out of range").to_string();
    assert!(e.contains("calibration.latency_s"), "{e}");
    assert!(n.set_command_latency(f64::NAN).is_err());
}

#[test]
fn a_following_arm_ramping_down_after_a_stop_is_no_fault() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let (mut t, qd) = follow(&mut n, 0, 1, 300);
    assert!(qd.iter().any(|v| v.abs() > 0.1), "moving: {qd:?}");
    // A stop: zero at once, the robot ramps down at 10 rad/s² over 100 ms and more.
    n.on_task(&hrc::ActiveTask { task_id: 2, kind: hrc::ActiveTask::KIND_NONE, ..Default::default() }).expect("stop");
    let mut measured = qd;
    for k in 0..200 {
        t += 2 * MS;
        for v in &mut measured {
            *v -= v.signum() * v.abs().min(10.0 * 0.002);
        }
        n.on_state(&stamped(hrc::Ur10eState { qd_radps: measured, ..state(1000 + k, HOME) }, t), t);
        n.on_mocap(&stamped(mocap(), t), t);
        let (_, status) = n.tick(t);
        assert_eq!(status.flags & hrc::ControlStatus::FLAG_TRACKING_FAULT, 0, "after {k} periods: {}", status.message);
    }
}

#[test]
fn a_protective_stop_fails_the_motion_and_holds_until_the_next_task() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let (t, _) = follow(&mut n, 0, 1, 20);
    let stopped = hrc::Ur10eState { safety_mode: hrc::Ur10eState::SAFETY_MODE_PROTECTIVE_STOP, ..state(100, HOME) };
    n.on_state(&stamped(stopped, t + 2 * MS), t + 2 * MS);
    let (cmd, status) = n.tick(t + 2 * MS);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_ROBOT_STOPPED, 0);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_FAULT_ZERO);
    assert!(status.message.contains("protective stop"), "{}", status.message);
    // Normal again: the failed motion stays failed.
    let normal = hrc::Ur10eState { safety_mode: hrc::Ur10eState::SAFETY_MODE_NORMAL, ..state(101, HOME) };
    n.on_state(&stamped(normal, t + 4 * MS), t + 4 * MS);
    assert_ne!(n.tick(t + 4 * MS).1.flags & hrc::ControlStatus::FLAG_ROBOT_STOPPED, 0);
    // A hold while stopped is flagged, not failed; after the stop it holds with the QP.
    n.on_task(&hrc::ActiveTask {
        task_id: 2,
        kind: hrc::ActiveTask::KIND_HOLD,
        speed_scale: 1.0,
        ..Default::default()
    })
    .expect("hold");
    let (t, _) = follow(&mut n, t + 6 * MS, 200, 3);
    let (cmd, status) = n.tick(t);
    assert_eq!(status.flags & hrc::ControlStatus::FLAG_ROBOT_STOPPED, 0, "{}", status.message);
    assert_eq!(cmd.reason, hrc::JointVelocityCommand::REASON_TRACKING);
}

#[test]
fn a_jumping_pose_and_a_source_clock_far_off_hold_the_arm() {
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    let (mut t, _) = follow(&mut n, 0, 1, 20);
    // A second source says the TurtleBot is parked a metre away, every other frame.
    let parked = hrc_control::mocap_frame(&[("turtlebot", [-1.05, 1.55, 0.096]), ("operator_hand", [-1.35, 0.9, 0.3])]);
    for k in 0..20 {
        t += 2 * MS;
        n.on_state(&stamped(state(100 + k, HOME), t), t);
        n.on_mocap(&stamped(if k % 2 == 0 { parked.clone() } else { mocap() }, t), t);
        let (cmd, status) = n.tick(t);
        assert_ne!(status.flags & hrc::ControlStatus::FLAG_MOCAP_IMPLAUSIBLE, 0, "frame {k}");
        assert_eq!(cmd.qd_radps, [0.0; 6]);
    }
    // One source again: moving after the poses agree for 100 ms.
    let (t, _) = follow(&mut n, t + 2 * MS, 200, 60);
    assert_eq!(n.tick(t).1.flags & hrc::ControlStatus::FLAG_MOCAP_IMPLAUSIBLE, 0);
    // States stamped by a clock a second behind this one.
    let mut n = node();
    n.on_task(&task(1, [-0.6, -0.4, 0.1])).expect("valid");
    n.on_state(&stamped(state(1, HOME), 0), 1_000_000);
    n.on_mocap(&stamped(mocap(), 1_000_000), 1_000_000);
    let (cmd, status) = n.tick(1_000_000);
    assert_ne!(status.flags & hrc::ControlStatus::FLAG_SOURCE_CLOCK, 0);
    assert!(status.message.contains("synchronise"), "{}", status.message);
    assert_eq!(cmd.qd_radps, [0.0; 6]);
}
