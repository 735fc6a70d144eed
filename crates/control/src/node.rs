//! The controller node's logic, driven by messages and an explicit clock.
//!
//! [`ControllerNode`] takes UR10e states, mocap frames and active tasks (LCM types,
//! converted here at the edge), and on each [`ControllerNode::tick`] produces one
//! joint-velocity command and one control status. It never reads a clock itself: every
//! call carries `now_utime`, so the watchdog is tested with exact times.
//!
//! Zero velocity is commanded, with a flag in the status, when the newest state is older
//! than `state_timeout_periods` periods, when a configured body's mocap is older than its
//! `max_age_s` (or was never seen), when any input is not finite, and when the QP has no
//! solution. A task with out-of-range parameters is rejected with a reason in the status
//! and the previous task stays in force.
//!
//! Ages come from the samples' own stamps ([`SourceClock`]: the source's clock offset
//! estimated and bounded), so a controller that was not scheduled for a while never
//! computes a command from the old states it then reads. A new state or mocap source,
//! a state sequence or robot controller time that goes back (the robot restarted), or
//! states missing for over a second, drop the task: the arm holds until the decision
//! layer issues one again. A tracked pose that jumps faster
//! than its body can move holds the arm until the poses agree again. Two faults fail the
//! task in force and hold zero until the next task: a joint that does not follow the
//! commands (measured velocity outside what was commanded over the last 20 ms, beyond
//! `tracking_error_radps` for `tracking_error_time_s`: a forged command, a failing
//! servo, a blocked joint), and the robot stopping itself (a protective, safeguard or
//! emergency stop in the state's safety mode: on the UR10e, a contact).

use std::time::Instant;

use nalgebra::{Point3, Vector6};

use hrc_cbf::{CbfController, CbfStatus, Obstacle, QpSolver, Relaxation, TaskSpec};
use hrc_config::{
    BodySample, BodyTracker, CellConfig, ClockOffsetError, SolverChoice, SourceClock, cbf_controller, fill_obstacles,
    solver_for,
};
use hrc_kinematics::RobotModel;
use hrc_msgs::hrc;

/// A task as the controller executes it.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlTask {
    /// Task id from the decision layer (0: none).
    pub task_id: i64,
    /// TCP goal, world frame (`None`: hold or stop).
    pub goal_world_m: Option<Point3<f64>>,
    /// `KIND_NONE`: a stop. The command is zero from the first tick, without the QP and
    /// without the acceleration bound; the robot ramps down with the command's
    /// acceleration. `KIND_HOLD` instead keeps every barrier active (the arm still gives
    /// way to a moving obstacle).
    pub stop: bool,
    /// Reached when the TCP is this close, m.
    pub tolerance_m: f64,
    /// Joint speed scale, (0, 1].
    pub speed_scale: f64,
    /// Clearance in force per configured obstacle (same order as the configuration), m.
    pub clearance_m: Vec<f64>,
}

/// The capture-to-publish latency a frame reports, µs (0 when unknown or absurd).
pub fn capture_latency_us(msg: &hrc::MocapFrame) -> i64 {
    let ms = f64::from(msg.latency_ms);
    if ms.is_finite() && (0.0..=1000.0).contains(&ms) { (ms * 1e3) as i64 } else { 0 }
}

/// A wire rigid body as a tracker sample.
pub fn body_sample(b: &hrc::RigidBody) -> BodySample {
    BodySample { position_m: b.position_m, quaternion_wxyz: b.quaternion_wxyz, tracking_valid: b.tracking_valid }
}

/// Why a task was refused.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskRejection {
    /// The task's id.
    pub task_id: i64,
    /// One sentence.
    pub reason: String,
}

impl std::fmt::Display for TaskRejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "task {} rejected: {}", self.task_id, self.reason)
    }
}

impl std::error::Error for TaskRejection {}

/// Converts and checks an `active_task_t` against the configuration.
pub fn task_from_msg(cfg: &CellConfig, msg: &hrc::ActiveTask) -> Result<ControlTask, TaskRejection> {
    let reject = |reason: String| TaskRejection { task_id: msg.task_id, reason };
    if msg.kind == hrc::ActiveTask::KIND_NONE {
        // A stop is always taken, whatever else the message says.
        return Ok(ControlTask {
            task_id: msg.task_id,
            goal_world_m: None,
            stop: true,
            tolerance_m: 0.0,
            speed_scale: 1.0,
            clearance_m: cfg.obstacles.iter().map(|o| o.clearance_m).collect(),
        });
    }
    let goal = match msg.kind {
        hrc::ActiveTask::KIND_HOLD => None,
        hrc::ActiveTask::KIND_POSITION | hrc::ActiveTask::KIND_HOME => {
            if msg.frame != "world" {
                return Err(reject(format!("unknown frame {:?}; goals are given in \"world\"", msg.frame)));
            }
            let g = Point3::from(msg.goal_m);
            if !g.coords.iter().all(|v| v.is_finite()) {
                return Err(reject("the goal is not a finite position".into()));
            }
            if !cfg.goal_in_workspace(&g) {
                return Err(reject(format!(
                    "the goal ({:.3}, {:.3}, {:.3}) m is outside the workspace",
                    g.x, g.y, g.z
                )));
            }
            Some(g)
        }
        k => return Err(reject(format!("unknown task kind {k}"))),
    };
    if goal.is_some()
        && !(msg.goal_tolerance_m.is_finite() && msg.goal_tolerance_m > 0.0 && msg.goal_tolerance_m <= 0.1)
    {
        return Err(reject(format!("goal tolerance {} m is not in (0, 0.1]", msg.goal_tolerance_m)));
    }
    let s = msg.speed_scale;
    if !(s.is_finite() && s > 0.0 && s <= 1.0) {
        return Err(reject(format!("speed scale {s} is not in (0, 1]")));
    }
    if s < cfg.limits.speed_scale_min {
        return Err(reject(format!("speed scale {s} is below the configured minimum {}", cfg.limits.speed_scale_min)));
    }
    if !(msg.d_min_m.is_finite() && msg.d_min_m >= 0.0) {
        return Err(reject(format!("clearance {} m is negative or not finite", msg.d_min_m)));
    }
    // Per-obstacle clearance: a "clearance:<body>" limit, else d_min_m when set, else the
    // configured value. Going below the configured value needs a relaxable obstacle and
    // never goes below its floor.
    let mut clearance = Vec::with_capacity(cfg.obstacles.len());
    for o in &cfg.obstacles {
        let name = format!("clearance:{}", o.body);
        let asked = msg.limits.iter().find(|l| l.name == name).map(|l| l.value).unwrap_or(if msg.d_min_m > 0.0 {
            msg.d_min_m
        } else {
            o.clearance_m
        });
        if !(asked.is_finite() && asked >= 0.0) {
            return Err(reject(format!("clearance to {} of {asked} m is invalid", o.body)));
        }
        if asked < o.clearance_m && !o.relaxable {
            return Err(reject(format!(
                "the clearance to {} is not relaxable ({asked} m < {} m)",
                o.body, o.clearance_m
            )));
        }
        if asked < o.min_clearance_m {
            return Err(reject(format!(
                "the clearance to {} may not go below {} m (asked {asked} m)",
                o.body, o.min_clearance_m
            )));
        }
        clearance.push(asked);
    }
    for l in &msg.limits {
        let known = l.name == "speed_scale" || cfg.obstacles.iter().any(|o| l.name == format!("clearance:{}", o.body));
        if !known {
            return Err(reject(format!("unknown or non-relaxable limit {:?}", l.name)));
        }
    }
    Ok(ControlTask {
        task_id: msg.task_id,
        goal_world_m: goal,
        stop: false,
        tolerance_m: if goal.is_some() { msg.goal_tolerance_m } else { 0.0 },
        speed_scale: s,
        clearance_m: clearance,
    })
}

/// The controller node: configuration, CBF-QP, inputs, and the messages it publishes.
pub struct ControllerNode {
    cfg: CellConfig,
    ctl: CbfController,
    solver: Box<dyn QpSolver + Send>,
    solver_code: i8,
    state: Option<(i64, i64, Vector6<f64>, Vector6<f64>)>,
    nonfinite_state: bool,
    /// The operator, then every configured object ([`CellConfig::tracked_bodies`]).
    bodies: Vec<BodyTracker>,
    obstacles: Vec<Obstacle>,
    task: ControlTask,
    rejection: Option<TaskRejection>,
    progress: Option<(i64, f64)>,
    stalled: bool,
    command: hrc::JointVelocityCommand,
    status: hrc::ControlStatus,
    bridges: Vec<BridgeHealth>,
    /// Zero was commanded for stale or invalid input since the last QP.
    held_zero: bool,
    /// The clocks of the state and the mocap sources.
    state_clock: SourceClock,
    mocap_clock: SourceClock,
    /// The state source (sender id, newest seq) and the mocap source (sender id, seq).
    state_source: Option<(i64, i64)>,
    /// The robot controller's time of the newest state, s.
    controller_time_s: f64,
    mocap_source: Option<(i64, i64)>,
    /// A source whose clock is too far off: which one, and by how much (written into the
    /// status message as it is, without a string made per sample).
    clock_fault: Option<(&'static str, ClockOffsetError)>,
    /// The robot's safety mode says it stopped itself.
    robot_stopped: Option<i8>,
    /// Why the task was dropped (a restart), until the next task.
    dropped: Option<String>,
    /// A fault that holds zero until the next task: its flag and why.
    fault: Option<(i32, String)>,
    /// The latest commands, for the tracking check (a ring long enough for the grace
    /// window after the latency, sized when the latency is set).
    recent: Vec<RecentCommand>,
    recent_next: usize,
    /// The robot's command latency, µs: a command shows in the measured velocity this
    /// long after it was computed ([`ControllerNode::set_command_latency`]).
    command_latency_us: i64,
    /// Since when a joint has been outside what was commanded, µs.
    tracking_off_since: Option<i64>,
}

/// A command as the tracking check remembers it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct RecentCommand {
    utime: i64,
    qd_radps: [f64; 6],
    /// Computed by the QP for a task (not a zero for stale input, a stop or a fault).
    tracking: bool,
}

/// States missing for longer than this drop the task, µs.
const STATE_GAP_DROP_US: i64 = 1_000_000;

/// Commands the tracking check remembers at a control period of `dt_s` and a command
/// latency of `latency_us`: the latency and the grace window after it, with 30 % to
/// spare for states that come faster than the period (a ring that spans less than that
/// would never let the check run).
fn recent_commands(dt_s: f64, latency_us: i64) -> usize {
    let span_s = (latency_us + TRACKING_GRACE_US) as f64 * 1e-6;
    (1.3 * span_s / dt_s).ceil() as usize + 2
}

/// The measured velocity is compared with the commands of this window (after the
/// command latency), µs.
const TRACKING_WINDOW_US: i64 = 20_000;

/// The tracking check runs only when every command of this window after the command
/// latency, and of the latency itself, tracked a task (after a zero or a stop the robot
/// ramps down at its own rate), µs.
const TRACKING_GRACE_US: i64 = 100_000;

/// Safety modes in which the robot has stopped itself (UR RTDE `safety_mode`).
const STOPPED_SAFETY_MODES: [i8; 7] = [
    hrc::Ur10eState::SAFETY_MODE_PROTECTIVE_STOP,
    hrc::Ur10eState::SAFETY_MODE_RECOVERY,
    hrc::Ur10eState::SAFETY_MODE_SAFEGUARD_STOP,
    hrc::Ur10eState::SAFETY_MODE_SYSTEM_EMERGENCY_STOP,
    hrc::Ur10eState::SAFETY_MODE_ROBOT_EMERGENCY_STOP,
    hrc::Ur10eState::SAFETY_MODE_VIOLATION,
    hrc::Ur10eState::SAFETY_MODE_FAULT,
];

fn safety_mode_words(mode: i8) -> &'static str {
    match mode {
        hrc::Ur10eState::SAFETY_MODE_PROTECTIVE_STOP => "a protective stop (it detected a contact or a force)",
        hrc::Ur10eState::SAFETY_MODE_RECOVERY => "recovery mode (a joint is outside its limits)",
        hrc::Ur10eState::SAFETY_MODE_SAFEGUARD_STOP => "a safeguard stop",
        hrc::Ur10eState::SAFETY_MODE_SYSTEM_EMERGENCY_STOP | hrc::Ur10eState::SAFETY_MODE_ROBOT_EMERGENCY_STOP => {
            "an emergency stop"
        }
        hrc::Ur10eState::SAFETY_MODE_VIOLATION => "a safety violation",
        _ => "a safety fault",
    }
}

/// A hardware bridge's health as its last status showed it.
#[derive(Debug, Clone, PartialEq)]
struct BridgeHealth {
    name: String,
    healthy: bool,
    /// When its last status arrived, on the controller's clock, µs.
    received_utime: i64,
}

/// A bridge whose status has not arrived for this long counts as unhealthy (it reports
/// at 2 Hz), s.
pub const BRIDGE_STATUS_TIMEOUT_S: f64 = 1.5;

/// A bridge whose newest sample was older than this when it reported counts as
/// unhealthy, s (the state and mocap watchdogs catch shorter gaps).
pub const BRIDGE_SAMPLE_MAX_AGE_S: f64 = 0.25;

/// Bridges the controller tracks at most (a status from a further name is ignored).
const MAX_BRIDGES: usize = 8;

impl std::fmt::Debug for ControllerNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ControllerNode").field("task", &self.task).field("solver", &self.solver.name()).finish()
    }
}

impl ControllerNode {
    /// A node for this configuration and robot with the chosen solver (sized by
    /// [`solver_for`]), holding position until a task arrives.
    pub fn new(cfg: CellConfig, model: RobotModel, solver: SolverChoice) -> Result<Self, crate::Error> {
        cfg.validate()?;
        let dt_s = cfg.cbf.dt_s;
        let ctl = cbf_controller(&cfg, model)?;
        let solver_code = match solver {
            SolverChoice::Clarabel => hrc::ControlStatus::SOLVER_CLARABEL,
            SolverChoice::ActiveSet => hrc::ControlStatus::SOLVER_ACTIVE_SET,
        };
        let solver = solver_for(solver, &ctl);
        let ncaps = ctl.model().capsules.len();
        // Up to three rows per capsule and obstacle (closest point and both axis ends).
        let rows = 1 + 6 + ncaps * (3 * (cfg.obstacles.len() + 1) + cfg.workspace.planes.len());
        let status =
            hrc::ControlStatus { solver: solver_code, constraints: Vec::with_capacity(rows + 6), ..Default::default() };
        Ok(ControllerNode {
            bodies: BodyTracker::for_cell(&cfg),
            obstacles: Vec::with_capacity(cfg.obstacles.len() + 1),
            task: ControlTask {
                task_id: 0,
                goal_world_m: None,
                stop: false,
                tolerance_m: 0.0,
                speed_scale: 1.0,
                clearance_m: cfg.obstacles.iter().map(|o| o.clearance_m).collect(),
            },
            cfg,
            ctl,
            solver,
            solver_code,
            state: None,
            nonfinite_state: false,
            rejection: None,
            progress: None,
            stalled: false,
            command: hrc::JointVelocityCommand::default(),
            status,
            bridges: Vec::with_capacity(MAX_BRIDGES),
            held_zero: false,
            state_clock: SourceClock::new(),
            mocap_clock: SourceClock::new(),
            state_source: None,
            controller_time_s: f64::NEG_INFINITY,
            mocap_source: None,
            clock_fault: None,
            robot_stopped: None,
            dropped: None,
            fault: None,
            recent: vec![RecentCommand::default(); recent_commands(dt_s, 0)],
            recent_next: 0,
            command_latency_us: 0,
            tracking_off_since: None,
        })
    }

    /// Sets the robot's command latency (a calibration's `latency_s`, in `[0,
    /// MAX_LATENCY_S]`), 0 until set. The tracking check then compares a measured
    /// velocity with the commands computed from this long before it back to 20 ms
    /// earlier, and waits for its grace window after the latency:
    /// on a link that delays commands by 40 ms, a state shows what was commanded 40 ms
    /// before it, and a check that ignored the delay took an arm following every
    /// command for one that does not while it accelerated (it stopped a quarter of the
    /// motions of `hrc fidelity --plant-latency-ms 40`). The bound and the time it may
    /// be exceeded stay the configuration's.
    pub fn set_command_latency(&mut self, latency_s: f64) -> Result<(), crate::Error> {
        hrc_config::calibration::check_latency_s(latency_s)?;
        self.command_latency_us = (latency_s * 1e6).round() as i64;
        self.recent = vec![RecentCommand::default(); recent_commands(self.cfg.cbf.dt_s, self.command_latency_us)];
        self.recent_next = 0;
        self.tracking_off_since = None;
        Ok(())
    }

    /// The task in force.
    pub fn task(&self) -> &ControlTask {
        &self.task
    }

    /// The configuration.
    pub fn config(&self) -> &CellConfig {
        &self.cfg
    }

    /// Takes a new robot state that arrived at `now_utime`. Its time is its own stamp on
    /// this clock; a new source or a sequence that went back drops the task.
    pub fn on_state(&mut self, msg: &hrc::Ur10eState, now_utime: i64) {
        let sender = msg.auth.sender_id;
        match self.state_source {
            Some((s, seq)) if s != sender || msg.seq < seq => {
                self.state_clock.reset();
                self.drop_task("the robot restarted or another robot source took over");
            }
            // A bridge keeps its own sequence when the robot behind it restarts; the
            // robot's controller time then starts again.
            _ if msg.controller_time_s < self.controller_time_s - 1e-3 => {
                self.drop_task("the robot restarted (its controller time went back)");
            }
            _ => {}
        }
        self.state_source = Some((sender, msg.seq));
        if msg.controller_time_s.is_finite() {
            self.controller_time_s = msg.controller_time_s;
        }
        let sampled = match self.state_clock.local(msg.utime, now_utime) {
            Ok(t) => {
                self.clock_fault = None;
                t
            }
            Err(e) => {
                self.clock_fault = Some(("the robot state source", e));
                return;
            }
        };
        // States missing for a while (the robot gone, this process not scheduled): the
        // cell may have changed meanwhile, so the motion is checked and issued again.
        if let Some((_, before, _, _)) = self.state
            && sampled - before > STATE_GAP_DROP_US
        {
            self.drop_task(&format!("the robot state was missing for {:.1} s", (sampled - before) as f64 * 1e-6));
        }
        self.robot_stopped = STOPPED_SAFETY_MODES.contains(&msg.safety_mode).then_some(msg.safety_mode);
        let q = Vector6::from_row_slice(&msg.q_rad);
        let qd = Vector6::from_row_slice(&msg.qd_radps);
        self.nonfinite_state = !(q.iter().chain(qd.iter()).all(|v| v.is_finite()));
        if self.state.is_none() {
            self.ctl.set_previous_command(&if self.nonfinite_state { Vector6::zeros() } else { qd });
        }
        self.state = Some((msg.seq, sampled, q, qd));
    }

    /// Drops the task in force for a hold (task 0) until the decision layer issues one
    /// again; `why` goes into the statuses.
    fn drop_task(&mut self, why: &str) {
        if self.task.task_id != 0 || self.task.goal_world_m.is_some() {
            self.task = ControlTask {
                task_id: 0,
                goal_world_m: None,
                stop: false,
                tolerance_m: 0.0,
                speed_scale: 1.0,
                clearance_m: self.cfg.obstacles.iter().map(|o| o.clearance_m).collect(),
            };
            self.progress = None;
            self.stalled = false;
            self.dropped = Some(why.to_owned());
        }
    }

    /// Takes a hardware bridge's status. Once a bridge has reported, the controller
    /// commands zero (as for stale input) while that bridge is not connected, has no fresh
    /// sample, does not forward commands, or has not reported for
    /// [`BRIDGE_STATUS_TIMEOUT_S`]. A cell without bridges (the simulator) is unaffected.
    pub fn on_bridge_status(&mut self, msg: &hrc::BridgeStatus, now_utime: i64) {
        let fresh = msg.last_sample_age_us >= 0 && msg.last_sample_age_us <= (BRIDGE_SAMPLE_MAX_AGE_S * 1e6) as i64;
        let healthy = msg.connection == hrc::BridgeStatus::CONNECTION_CONNECTED && fresh && msg.forwarding;
        if let Some(b) = self.bridges.iter_mut().find(|b| b.name == msg.bridge) {
            b.healthy = healthy;
            b.received_utime = now_utime;
        } else if self.bridges.len() < MAX_BRIDGES {
            self.bridges.push(BridgeHealth { name: msg.bridge.clone(), healthy, received_utime: now_utime });
        }
    }

    /// Takes a mocap frame that arrived at `now_utime`; bodies are matched by name. Its
    /// time is its own stamp on this clock, less the capture latency it reports; a new
    /// source or a sequence that went back drops the task.
    pub fn on_mocap(&mut self, msg: &hrc::MocapFrame, now_utime: i64) {
        let sender = msg.auth.sender_id;
        match self.mocap_source {
            Some((s, seq)) if s != sender || msg.seq < seq => {
                self.mocap_clock.reset();
                self.drop_task("the motion capture restarted or another source took over");
            }
            _ => {}
        }
        self.mocap_source = Some((sender, msg.seq));
        let sampled = match self.mocap_clock.local(msg.utime, now_utime) {
            Ok(t) => t - capture_latency_us(msg),
            Err(e) => {
                self.clock_fault = Some(("the motion capture source", e));
                return;
            }
        };
        for b in &msg.bodies {
            if let Some(t) = self.bodies.iter_mut().find(|t| t.name == b.name) {
                t.update(sampled, &body_sample(b));
            }
        }
    }

    /// Whether the newest state is older than the watchdog allows at `now_utime` (or
    /// none came yet).
    pub fn state_stale(&self, now_utime: i64) -> bool {
        let period_us = (self.cfg.cbf.dt_s * 1e6) as i64;
        self.state
            .is_none_or(|(_, t, _, _)| now_utime - t > i64::from(self.cfg.watchdog.state_timeout_periods) * period_us)
    }

    /// The watchdog, for a period without a new state: zero velocity (flagged stale) when
    /// the newest state is too old, otherwise nothing (the last command stays in force
    /// until it expires). The QP never runs on an old state.
    pub fn watchdog(&mut self, now_utime: i64) -> Option<(&hrc::JointVelocityCommand, &hrc::ControlStatus)> {
        if self.state_stale(now_utime) { Some(self.tick(now_utime)) } else { None }
    }

    /// Takes a task; on rejection the previous task stays in force and the reason is
    /// reported in the next statuses.
    pub fn on_task(&mut self, msg: &hrc::ActiveTask) -> Result<(), TaskRejection> {
        match task_from_msg(&self.cfg, msg) {
            Ok(t) => {
                self.task = t;
                self.rejection = None;
                self.progress = None;
                self.stalled = false;
                // A task issued after a restart or a fault: the controller moves again,
                // and the tracking check waits for the commands of this task.
                self.dropped = None;
                self.fault = None;
                self.tracking_off_since = None;
                self.recent.fill(RecentCommand::default());
                Ok(())
            }
            Err(e) => {
                self.rejection = Some(e.clone());
                Err(e)
            }
        }
    }

    /// One control period: computes the command and the status for time `now_utime`.
    pub fn tick(&mut self, now_utime: i64) -> (&hrc::JointVelocityCommand, &hrc::ControlStatus) {
        let mut flags = 0;
        if self.rejection.is_some() {
            flags |= hrc::ControlStatus::FLAG_TASK_REJECTED;
        }
        if self.dropped.is_some() {
            flags |= hrc::ControlStatus::FLAG_TASK_DROPPED;
        }
        if self.clock_fault.is_some() {
            flags |= hrc::ControlStatus::FLAG_SOURCE_CLOCK;
        }
        let Some((state_seq, sampled, q, qd)) = self.state else {
            self.set_message();
            flags |= hrc::ControlStatus::FLAG_STATE_STALE;
            return self.finish(
                now_utime,
                0,
                Vector6::zeros(),
                flags,
                None,
                hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO,
            );
        };
        if self.state_stale(now_utime) {
            flags |= hrc::ControlStatus::FLAG_STATE_STALE;
        }
        if self.nonfinite_state {
            flags |= hrc::ControlStatus::FLAG_NONFINITE_INPUT;
        }
        // Faults that fail the task in force: the robot stopped itself, or a joint does
        // not follow the commands.
        if let Some(mode) = self.robot_stopped {
            flags |= hrc::ControlStatus::FLAG_ROBOT_STOPPED;
            // A motion in force fails; a hold or a stop only holds zero meanwhile.
            if self.fault.is_none() && self.task.goal_world_m.is_some() {
                self.fault = Some((
                    hrc::ControlStatus::FLAG_ROBOT_STOPPED,
                    format!("the robot stopped itself: {}", safety_mode_words(mode)),
                ));
            }
        }
        if self.fault.is_none() && flags & hrc::ControlStatus::FLAG_STATE_STALE == 0 && !self.nonfinite_state {
            self.check_tracking(sampled, &qd);
        }
        if let Some((flag, _)) = &self.fault {
            flags |= flag;
        }
        if self.bodies.iter().any(|b| !b.settled(now_utime)) {
            flags |= hrc::ControlStatus::FLAG_MOCAP_IMPLAUSIBLE;
        }
        self.set_message();
        let status_timeout_us = (BRIDGE_STATUS_TIMEOUT_S * 1e6) as i64;
        if self.bridges.iter().any(|b| !b.healthy || now_utime - b.received_utime > status_timeout_us) {
            flags |= hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY;
        }
        // Obstacles from mocap, with staleness.
        for (k, t) in self.bodies.iter().enumerate() {
            if t.age_s(now_utime) > self.cfg.max_body_age_s(k) {
                flags |= hrc::ControlStatus::FLAG_MOCAP_STALE;
            }
        }
        let bodies = &self.bodies;
        fill_obstacles(&self.cfg, &self.task.clearance_m, |k| bodies[k].pose(), &mut self.obstacles);
        let stop = hrc::ControlStatus::FLAG_STATE_STALE
            | hrc::ControlStatus::FLAG_MOCAP_STALE
            | hrc::ControlStatus::FLAG_NONFINITE_INPUT
            | hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY
            | hrc::ControlStatus::FLAG_SOURCE_CLOCK
            | hrc::ControlStatus::FLAG_MOCAP_IMPLAUSIBLE
            | hrc::ControlStatus::FLAG_ROBOT_STOPPED
            | hrc::ControlStatus::FLAG_TRACKING_FAULT;
        if flags & stop != 0 {
            let reason = if flags & hrc::ControlStatus::FLAG_NONFINITE_INPUT != 0 {
                hrc::JointVelocityCommand::REASON_INVALID_INPUT_ZERO
            } else if flags & (hrc::ControlStatus::FLAG_ROBOT_STOPPED | hrc::ControlStatus::FLAG_TRACKING_FAULT) != 0 {
                hrc::JointVelocityCommand::REASON_FAULT_ZERO
            } else {
                hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO
            };
            // Zero was commanded: when the inputs return, the acceleration bound starts
            // from the velocity the robot then reports, not from the last command.
            self.held_zero = true;
            return self.finish(now_utime, state_seq, Vector6::zeros(), flags, None, reason);
        }
        if self.task.stop {
            // A stop: zero now, and the acceleration bound starts again from rest.
            self.ctl.set_previous_command(&Vector6::zeros());
            return self.finish(
                now_utime,
                state_seq,
                Vector6::zeros(),
                flags,
                None,
                hrc::JointVelocityCommand::REASON_STOPPED,
            );
        }
        if std::mem::take(&mut self.held_zero) {
            self.ctl.set_previous_command(&qd);
        }
        let spec = TaskSpec { goal_world_m: self.task.goal_world_m, speed_scale: self.task.speed_scale };
        let start = Instant::now();
        let out = self.ctl.step(&q, &spec, &self.obstacles, Relaxation::Off, self.solver.as_mut());
        let solve_us = start.elapsed().as_secs_f64() * 1e6;
        let reason = match out.status {
            CbfStatus::Solved | CbfStatus::SolvedWithoutAccelLimits => hrc::JointVelocityCommand::REASON_TRACKING,
            CbfStatus::InvalidInput => {
                flags |= hrc::ControlStatus::FLAG_NONFINITE_INPUT;
                hrc::JointVelocityCommand::REASON_INVALID_INPUT_ZERO
            }
            _ => hrc::JointVelocityCommand::REASON_QP_FALLBACK_ZERO,
        };
        self.finish(now_utime, state_seq, out.qd_radps, flags, Some((out, solve_us)), reason)
    }

    /// The status message: why the task was rejected, else what holds the arm.
    fn set_message(&mut self) {
        let why = self.rejection.as_ref().map(|r| r.reason.as_str()).or(self.fault.as_ref().map(|(_, m)| m.as_str()));
        let why = match (why, self.clock_fault) {
            (Some(why), _) => why,
            (None, Some((source, e))) => {
                use std::fmt::Write as _;
                self.status.message.clear();
                let _ = write!(self.status.message, "{source}: {e}");
                return;
            }
            (None, None) => self.dropped.as_deref().unwrap_or(""),
        };
        if self.status.message != why {
            self.status.message.clear();
            self.status.message.push_str(why);
        }
    }

    /// The tracking check for a state measured at `sampled` (local µs): each joint's
    /// velocity against the commands computed from the command latency to
    /// [`TRACKING_WINDOW_US`] more before it; outside them by more than the bound for
    /// longer than allowed, a fault.
    fn check_tracking(&mut self, sampled: i64, qd: &Vector6<f64>) {
        let w = &self.cfg.watchdog;
        let latency = self.command_latency_us;
        let mut lo = [f64::INFINITY; 6];
        let mut hi = [f64::NEG_INFINITY; 6];
        let mut in_window = 0;
        let mut grace_ok = true;
        let mut oldest = i64::MAX;
        for c in self.recent.iter().filter(|c| c.utime != 0) {
            oldest = oldest.min(c.utime);
            let age = sampled - c.utime;
            if (0..=latency + TRACKING_GRACE_US).contains(&age) && !c.tracking {
                grace_ok = false;
            }
            if (latency..=latency + TRACKING_WINDOW_US).contains(&age) {
                in_window += 1;
                for i in 0..6 {
                    lo[i] = lo[i].min(c.qd_radps[i]);
                    hi[i] = hi[i].max(c.qd_radps[i]);
                }
            }
        }
        // A whole grace window of tracking commands is needed to judge.
        if !grace_ok || in_window == 0 || sampled - oldest < latency + TRACKING_GRACE_US {
            self.tracking_off_since = None;
            return;
        }
        let (joint, off) = (0..6)
            .map(|i| (i, (lo[i] - qd[i]).max(qd[i] - hi[i]).max(0.0)))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        if off <= w.tracking_error_radps {
            self.tracking_off_since = None;
            return;
        }
        let since = *self.tracking_off_since.get_or_insert(sampled);
        if (sampled - since) as f64 * 1e-6 >= w.tracking_error_time_s {
            self.fault = Some((
                hrc::ControlStatus::FLAG_TRACKING_FAULT,
                format!(
                    "joint {} moved at {:.2} rad/s while {:.2} to {:.2} rad/s was commanded: the arm does not follow \
                     its commands",
                    joint + 1,
                    qd[joint],
                    lo[joint],
                    hi[joint]
                ),
            ));
        }
    }

    fn finish(
        &mut self,
        now: i64,
        state_seq: i64,
        qd: Vector6<f64>,
        mut flags: i32,
        solved: Option<(hrc_cbf::CbfOutput, f64)>,
        reason: i8,
    ) -> (&hrc::JointVelocityCommand, &hrc::ControlStatus) {
        if qd.iter().all(|v| *v == 0.0) {
            flags |= hrc::ControlStatus::FLAG_ZERO_COMMAND;
        }
        self.recent[self.recent_next] = RecentCommand {
            utime: now,
            qd_radps: qd.into(),
            tracking: reason == hrc::JointVelocityCommand::REASON_TRACKING,
        };
        self.recent_next = (self.recent_next + 1) % self.recent.len();
        let c = &mut self.command;
        c.utime = now;
        c.seq += 1;
        c.valid_until_utime = now + (self.cfg.watchdog.command_validity_s * 1e6) as i64;
        c.state_seq = state_seq;
        c.task_id = self.task.task_id;
        c.qd_radps.copy_from_slice(qd.as_slice());
        c.accel_radps2 = self.cfg.limits.accel_max_radps2;
        c.reason = reason;

        let s = &mut self.status;
        s.utime = now;
        s.seq += 1;
        s.task_id = self.task.task_id;
        s.state_seq = state_seq;
        s.solver = self.solver_code;
        s.flags = flags;
        s.constraints.clear();
        match solved {
            None => {
                s.qp_status = hrc::ControlStatus::QP_NOT_RUN;
                s.solve_time_us = 0.0;
                s.iterations = 0;
                s.task_reached = false;
                // No progress can be judged while the command is held at zero: the stall
                // window starts again when the QP runs, and the flag is this task's own.
                self.progress = None;
                s.stalled = self.stalled;
            }
            Some((out, us)) => {
                s.qp_status = match out.status {
                    CbfStatus::Solved | CbfStatus::SolvedWithoutAccelLimits => hrc::ControlStatus::QP_SOLVED,
                    CbfStatus::Infeasible => hrc::ControlStatus::QP_INFEASIBLE,
                    CbfStatus::SolverFailure => hrc::ControlStatus::QP_NUMERICAL_FAILURE,
                    CbfStatus::InvalidInput => hrc::ControlStatus::QP_NOT_RUN,
                };
                s.solve_time_us = us as f32;
                s.task_error_m = out.task_error_m;
                s.min_clearance_m = out.min_clearance_m;
                s.task_reached = self.task.goal_world_m.is_some() && out.task_error_m <= self.task.tolerance_m;
                for r in self.ctl.rows() {
                    s.constraints.push(hrc::ConstraintStatus {
                        kind: r.kind as i8,
                        link: r.link,
                        body: r.body,
                        h: r.h,
                        slack: r.slack,
                        active: r.active,
                    });
                }
                // Stall: no progress over the window while not reached.
                let w = &self.cfg.watchdog;
                if self.task.goal_world_m.is_some() && !s.task_reached {
                    match self.progress {
                        None => self.progress = Some((now, out.task_error_m)),
                        Some((t0, e0)) => {
                            if (now - t0) as f64 * 1e-6 >= w.stall_time_s {
                                self.stalled = e0 - out.task_error_m < w.stall_progress_m;
                                self.progress = Some((now, out.task_error_m));
                            }
                        }
                    }
                } else {
                    self.progress = None;
                    self.stalled = false;
                }
                s.stalled = self.stalled;
            }
        }
        s.num_constraints = s.constraints.len() as i16;
        (&self.command, &self.status)
    }
}
