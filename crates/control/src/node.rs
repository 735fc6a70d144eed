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

use std::time::Instant;

use nalgebra::{Point3, Vector6};

use hrc_cbf::{CbfController, CbfStatus, Obstacle, QpSolver, Relaxation, TaskSpec};
use hrc_config::{
    BodyPose, BodySample, BodyTracker, CellConfig, SolverChoice, cbf_controller, fill_obstacles, solver_for,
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
            bodies: cfg.tracked_bodies().map(BodyTracker::new).collect(),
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
        })
    }

    /// The task in force.
    pub fn task(&self) -> &ControlTask {
        &self.task
    }

    /// The configuration.
    pub fn config(&self) -> &CellConfig {
        &self.cfg
    }

    /// Takes a new robot state.
    pub fn on_state(&mut self, msg: &hrc::Ur10eState, now_utime: i64) {
        let q = Vector6::from_row_slice(&msg.q_rad);
        let qd = Vector6::from_row_slice(&msg.qd_radps);
        self.nonfinite_state = !(q.iter().chain(qd.iter()).all(|v| v.is_finite()));
        if self.state.is_none() {
            self.ctl.set_previous_command(&if self.nonfinite_state { Vector6::zeros() } else { qd });
        }
        self.state = Some((msg.seq, now_utime, q, qd));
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

    /// Takes a mocap frame; bodies are matched by name.
    pub fn on_mocap(&mut self, msg: &hrc::MocapFrame, now_utime: i64) {
        for b in &msg.bodies {
            if let Some(t) = self.bodies.iter_mut().find(|t| t.name == b.name) {
                t.update(now_utime, &body_sample(b));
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
        if let Some(r) = &self.rejection {
            flags |= hrc::ControlStatus::FLAG_TASK_REJECTED;
            if self.status.message != r.reason {
                self.status.message.clear();
                self.status.message.push_str(&r.reason);
            }
        } else if !self.status.message.is_empty() {
            self.status.message.clear();
        }
        let Some((state_seq, _, q, qd)) = self.state else {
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
        fill_obstacles(
            &self.cfg,
            &self.task.clearance_m,
            |k| BodyPose { position: bodies[k].position, rotation: bodies[k].rotation(), velocity: bodies[k].velocity },
            &mut self.obstacles,
        );
        let stop = hrc::ControlStatus::FLAG_STATE_STALE
            | hrc::ControlStatus::FLAG_MOCAP_STALE
            | hrc::ControlStatus::FLAG_NONFINITE_INPUT
            | hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY;
        if flags & stop != 0 {
            let reason = if flags & hrc::ControlStatus::FLAG_NONFINITE_INPUT != 0 {
                hrc::JointVelocityCommand::REASON_INVALID_INPUT_ZERO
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
