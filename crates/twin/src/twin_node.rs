//! The twin on the bus: kept in sync from UR10e states and mocap frames, it answers
//! prediction requests with prediction results.
//!
//! [`TwinSync`] holds the newest joint state and, per configured rigid body (mapped to
//! scene bodies by name), the newest pose and a velocity estimated from the stream, with
//! their ages. A request is answered from a copy of that state ([`TwinSync::snapshot`]):
//! the synchronised state itself is never stepped. A request while the state is stale is
//! answered "infeasible: stale twin", never predicted from old data.

use std::time::Duration;

use hrc_bus::now_utime;
use hrc_config::{BodyTracker, CellConfig, Clock, ClockOffsetError, SourceClock};
use hrc_control::{body_sample, capture_latency_us, task_from_msg};
use hrc_msgs::{channels, hrc};
use hrc_node::{Direction, NodeContext};

use crate::TwinError;
use crate::predictor::{
    BodyState, PhaseWork, PredictError, Prediction, PredictionSpec, Predictor, Reason, Snapshot, Work,
};

/// The twin's synchronised view of the cell.
#[derive(Debug, Clone)]
pub struct TwinSync {
    state_utime: Option<i64>,
    /// The clocks of the state and mocap sources, with the sender each follows.
    state_clock: (SourceClock, i64),
    mocap_clock: (SourceClock, i64),
    /// A source whose clock is too far off (put into words only when staleness is asked).
    clock_fault: Option<ClockOffsetError>,
    q_rad: [f64; 6],
    qd_radps: [f64; 6],
    bodies: Vec<BodyTracker>,
    max_state_age_s: f64,
    max_body_age_s: Vec<f64>,
}

impl TwinSync {
    /// Tracks the operator and every configured object of `cfg`.
    pub fn new(cfg: &CellConfig) -> Self {
        let ages = (0..cfg.tracked_bodies().count()).map(|k| cfg.max_body_age_s(k)).collect();
        TwinSync {
            state_utime: None,
            state_clock: (SourceClock::new(), 0),
            mocap_clock: (SourceClock::new(), 0),
            clock_fault: None,
            q_rad: [0.0; 6],
            qd_radps: [0.0; 6],
            bodies: BodyTracker::for_cell(cfg),
            max_state_age_s: f64::from(cfg.watchdog.state_timeout_periods) * cfg.cbf.dt_s * 10.0,
            max_body_age_s: ages,
        }
    }

    /// Takes a UR10e state that arrived at `now_utime` (ignored if not finite or older
    /// than the newest); its time is its own stamp on this clock, as the controller
    /// takes it.
    pub fn on_state(&mut self, s: &hrc::Ur10eState, now_utime: i64) {
        let Some(sampled) =
            Self::sampled(&mut self.state_clock, &mut self.clock_fault, s.utime, s.auth.sender_id, now_utime)
        else {
            return;
        };
        // Only a newer state is taken.
        if self.state_utime.is_some_and(|t| sampled < t) {
            return;
        }
        if s.q_rad.iter().chain(s.qd_radps.iter()).all(|v| v.is_finite()) {
            self.q_rad = s.q_rad;
            self.qd_radps = s.qd_radps;
            self.state_utime = Some(sampled);
        }
    }

    /// Takes a mocap frame that arrived at `now_utime`: bodies by name, velocity from
    /// successive positions ([`BodyTracker`], the controller's own tracker). Lost,
    /// non-finite or out-of-bounds bodies are not updated: the last valid pose stays and
    /// ages.
    pub fn on_mocap(&mut self, f: &hrc::MocapFrame, now_utime: i64) {
        let Some(sampled) =
            Self::sampled(&mut self.mocap_clock, &mut self.clock_fault, f.utime, f.auth.sender_id, now_utime)
        else {
            return;
        };
        let sampled = sampled - capture_latency_us(f);
        for b in &f.bodies {
            if let Some(t) = self.bodies.iter_mut().find(|t| t.name == b.name) {
                t.update(sampled, &body_sample(b));
            }
        }
    }

    /// A sample's time on this clock from its stamp (the clock restarts with a new
    /// sender); `None` when the source's clock is too far off.
    fn sampled(
        clock: &mut (SourceClock, i64),
        fault: &mut Option<ClockOffsetError>,
        stamp: i64,
        sender: i64,
        now_utime: i64,
    ) -> Option<i64> {
        if clock.1 != sender {
            *clock = (SourceClock::new(), sender);
        }
        match clock.0.local(stamp, now_utime) {
            Ok(t) => {
                *fault = None;
                Some(t)
            }
            Err(e) => {
                *fault = Some(e);
                None
            }
        }
    }

    /// Age of the newest state, s (∞ before the first).
    pub fn state_age_s(&self, now_utime: i64) -> f64 {
        self.state_utime.map_or(f64::INFINITY, |t| (now_utime - t) as f64 * 1e-6)
    }

    /// Age of a tracked body's newest pose, s (∞ if never seen or unknown).
    pub fn body_age_s(&self, name: &str, now_utime: i64) -> f64 {
        self.bodies.iter().find(|b| b.name == name).map_or(f64::INFINITY, |b| b.age_s(now_utime))
    }

    /// What is stale now, or `None` if the twin is in sync.
    pub fn staleness(&self, now_utime: i64) -> Option<String> {
        if let Some(e) = &self.clock_fault {
            return Some(format!("a source's clock is off: {e}"));
        }
        if let Some(b) = self.bodies.iter().find(|b| !b.settled(now_utime)) {
            return Some(format!("the position of the {} jumps faster than it can move", b.name.replace('_', " ")));
        }
        let age = self.state_age_s(now_utime);
        if age > self.max_state_age_s {
            return Some(if age.is_finite() {
                format!("the robot state is {:.0} ms old", age * 1e3)
            } else {
                "no robot state has arrived".to_owned()
            });
        }
        for (b, max) in self.bodies.iter().zip(&self.max_body_age_s) {
            let age = self.body_age_s(&b.name, now_utime);
            if age > *max {
                return Some(if age.is_finite() {
                    format!("the position of the {} is {:.0} ms old", b.name.replace('_', " "), age * 1e3)
                } else {
                    format!("the {} has not been tracked yet", b.name.replace('_', " "))
                });
            }
        }
        None
    }

    /// The tracked bodies (the operator first, then the configured objects).
    pub fn bodies(&self) -> &[BodyTracker] {
        &self.bodies
    }

    /// A copy of the synchronised state to predict from.
    pub fn snapshot(&self) -> Snapshot {
        Snapshot {
            q_rad: self.q_rad,
            qd_radps: self.qd_radps,
            bodies: self
                .bodies
                .iter()
                .map(|b| BodyState {
                    name: b.name.clone(),
                    position_m: b.position.into(),
                    quaternion_wxyz: b.quaternion_wxyz,
                    velocity_mps: b.velocity.into(),
                })
                .collect(),
        }
    }
}

fn reason_code(r: Reason) -> i8 {
    match r {
        Reason::None => hrc::PredictionResult::REASON_NONE,
        Reason::NotConverged => hrc::PredictionResult::REASON_TASK_NOT_CONVERGED,
        Reason::LimitViolated => hrc::PredictionResult::REASON_LIMIT_VIOLATED,
        Reason::Contact => hrc::PredictionResult::REASON_CONTACT,
        Reason::QpInfeasible => hrc::PredictionResult::REASON_QP_INFEASIBLE,
    }
}

/// The wire form of a prediction.
pub fn result_msg(request_id: i64, p: &Prediction, cfg: &CellConfig) -> hrc::PredictionResult {
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let limits = |clearance: &[f64], speed: f64| -> Vec<hrc::LimitSetting> {
        cfg.obstacles
            .iter()
            .zip(clearance)
            .map(|(o, c)| hrc::LimitSetting {
                name: format!("clearance:{}", o.body),
                relaxable: o.relaxable,
                relaxed: *c < o.clearance_m,
                nominal: o.clearance_m,
                value: *c,
            })
            .chain(std::iter::once(hrc::LimitSetting {
                name: "speed_scale".into(),
                relaxable: true,
                relaxed: speed < 1.0,
                nominal: 1.0,
                value: speed,
            }))
            .collect()
    };
    let alternatives: Vec<hrc::Alternative> = p
        .alternatives
        .iter()
        .take(i8::MAX as usize)
        .map(|a| {
            let l = limits(&a.clearance_m, a.speed_scale);
            hrc::Alternative {
                d_min_m: a.clearance_m.iter().copied().fold(f64::INFINITY, f64::min).min(1e3),
                speed_scale: a.speed_scale,
                feasible: a.feasible,
                time_to_goal_s: a.rollout.time_to_goal_s.unwrap_or(-1.0),
                min_clearance_m: min(&a.rollout.min_distance_m).min(1e3),
                explanation: a.explanation.clone(),
                num_limits: l.len() as i16,
                limits: l,
            }
        })
        .collect();
    let contacts: Vec<String> =
        p.rollout.contacts.iter().take(i16::MAX as usize).map(|(a, o, _)| format!("{a}|{o}")).collect();
    hrc::PredictionResult {
        utime: now_utime(),
        request_id,
        feasible: p.feasible,
        reason_code: reason_code(p.reason),
        reason: p.reason_text.clone(),
        time_to_goal_s: p.rollout.time_to_goal_s.unwrap_or(-1.0),
        min_clearance_m: min(&p.rollout.min_distance_m).min(1e3),
        num_contacts: contacts.len() as i16,
        contacts,
        num_alternatives: alternatives.len() as i8,
        alternatives,
        wall_time_ms: p.wall_time_ms,
        work: work_msg(&p.work),
        // Stamped when published.
        auth: hrc::Auth::default(),
    }
}

/// The phase breakdown on the wire.
fn work_msg(w: &Work) -> hrc::PredictionWork {
    let phase = |p: &PhaseWork| hrc::PredictionPhase {
        rollouts: i32::try_from(p.rollouts).unwrap_or(i32::MAX),
        periods: i64::try_from(p.periods).unwrap_or(i64::MAX),
        physics_steps: i64::try_from(p.physics_steps).unwrap_or(i64::MAX),
        busy_ms: p.busy_ms,
    };
    hrc::PredictionWork {
        nominal: phase(&w.nominal),
        relaxed_search: phase(&w.relaxed_search),
        verification: phase(&w.verification),
        cancelled: phase(&w.cancelled),
        physics_steps_per_period: i8::try_from(w.physics_steps_per_period).unwrap_or(i8::MAX),
        threads: i8::try_from(w.threads).unwrap_or(i8::MAX),
    }
}

fn refusal(request_id: i64, code: i8, reason: String) -> hrc::PredictionResult {
    hrc::PredictionResult {
        utime: now_utime(),
        request_id,
        feasible: false,
        reason_code: code,
        reason,
        time_to_goal_s: -1.0,
        min_clearance_m: -1.0,
        ..Default::default()
    }
}

/// Why a prediction request has nothing to predict.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum RequestRefusal {
    /// The task breaks the task rules ([`task_from_msg`]).
    Task(hrc_control::TaskRejection),
    /// The task has no goal (a stop or a hold).
    NoGoal,
}

/// What a prediction request asks the predictor, under the task rules the controller
/// applies too.
pub fn request_spec(cfg: &CellConfig, req: &hrc::PredictionRequest) -> Result<PredictionSpec, RequestRefusal> {
    let task = task_from_msg(cfg, &req.task).map_err(RequestRefusal::Task)?;
    let goal = task.goal_world_m.ok_or(RequestRefusal::NoGoal)?;
    Ok(PredictionSpec {
        goal_m: goal.into(),
        tolerance_m: task.tolerance_m,
        speed_scale: task.speed_scale,
        clearance_m: task.clearance_m.clone(),
        horizon_s: req.horizon_s,
        allow_relaxation: req.allow_relaxation,
        max_alternatives: usize::try_from(req.max_alternatives).unwrap_or(0),
    })
}

/// What the robot would run if `alt`, an alternative of the result for `request`, were
/// accepted: the request's task with the alternative's limits and speed (as the decision
/// layer issues it) under the same task rules, and no search. [`Predictor::trace`] of it
/// gives the path that alternative verified (as [`crate::predictor::Alternative::spec`]
/// does for one in memory).
pub fn alternative_spec(
    cfg: &CellConfig,
    request: &hrc::PredictionRequest,
    alt: &hrc::Alternative,
) -> Result<PredictionSpec, RequestRefusal> {
    let mut accepted = request.clone();
    accepted.task.limits.clone_from(&alt.limits);
    accepted.task.num_limits = alt.num_limits;
    accepted.task.speed_scale = alt.speed_scale;
    accepted.allow_relaxation = false;
    request_spec(cfg, &accepted)
}

/// Answers one request from the synchronised state.
pub fn answer(
    predictor: &Predictor,
    sync: &TwinSync,
    req: &hrc::PredictionRequest,
    now_utime: i64,
) -> hrc::PredictionResult {
    let cfg = predictor.config();
    if let Some(why) = sync.staleness(now_utime) {
        return refusal(
            req.request_id,
            hrc::PredictionResult::REASON_STALE_TWIN,
            format!("I cannot check that now: {why}."),
        );
    }
    let spec = match request_spec(cfg, req) {
        Ok(s) => s,
        Err(e) => {
            return refusal(
                req.request_id,
                hrc::PredictionResult::REASON_INVALID_REQUEST,
                match e {
                    RequestRefusal::Task(t) => format!("I cannot do that: {}.", t.reason),
                    RequestRefusal::NoGoal => "There is no goal to check.".into(),
                },
            );
        }
    };
    match predictor.predict(&sync.snapshot(), &spec) {
        Ok(p) => result_msg(req.request_id, &p, cfg),
        Err(e @ PredictError::NonFinite(_)) => {
            refusal(req.request_id, hrc::PredictionResult::REASON_STALE_TWIN, format!("I cannot check that: {e}."))
        }
        Err(e) => {
            refusal(req.request_id, hrc::PredictionResult::REASON_INVALID_REQUEST, format!("I cannot check that: {e}."))
        }
    }
}

/// Counters of a twin node run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TwinStats {
    /// Requests answered.
    pub requests: u64,
    /// Of which refused (stale twin or invalid request).
    pub refused: u64,
}

/// Runs the twin node until the context's shutdown. With [`Clock::State`] the twin's
/// time is the newest UR10e state's (a plant on simulated time) and every state and
/// frame is taken in order.
pub fn run_twin(ctx: &NodeContext, predictor: &Predictor, clock: Clock) -> Result<TwinStats, TwinError> {
    let lcm = &ctx.lcm;
    let bus = TwinError::Bus;
    // On simulated time the plant may run far ahead of this loop's wake-ups; nothing may
    // be dropped, or the tracked velocities would depend on thread timing.
    let depth = if clock == Clock::State { 1 << 16 } else { 64 };
    // One source each, as the controller takes them.
    let states = ctx.subscribe_one_source::<hrc::Ur10eState>(channels::UR10E_STATE, depth).map_err(bus)?;
    let mocap = ctx.subscribe_one_source::<hrc::MocapFrame>(channels::MOCAP, depth).map_err(bus)?;
    let requests = lcm.subscribe::<hrc::PredictionRequest>(channels::PREDICTION_REQUEST, 64).map_err(bus)?;
    let h = &ctx.health;
    let (in_state, in_mocap, in_req, out_result) = (
        h.stream(channels::UR10E_STATE, Direction::In),
        h.stream(channels::MOCAP, Direction::In),
        h.stream(channels::PREDICTION_REQUEST, Direction::In),
        h.stream(channels::PREDICTION_RESULT, Direction::Out),
    );
    let refused = h.counter("checks_refused");
    let mut sync = TwinSync::new(predictor.config());
    let mut stats = TwinStats::default();
    let mut last_state_utime = 0i64;
    // Reused between wake-ups.
    let mut pending_states: Vec<hrc::Ur10eState> = Vec::new();
    let mut pending_mocap: Vec<hrc::MocapFrame> = Vec::new();
    h.ready();
    while !ctx.shutdown.is_set() {
        let req = requests.recv_timeout(Duration::from_millis(20)).map_err(bus)?;
        // Both queues in bus order by time stamp, so that simulated time advances as the
        // messages were published.
        let mut now = now_utime();
        h.beat(now);
        h.guarded(in_state, states.guard_stats());
        h.guarded(in_mocap, mocap.guard_stats());
        pending_states.clear();
        while let Some(s) = states.try_recv() {
            if let Ok(s) = s {
                pending_states.push(s.msg);
            }
        }
        pending_mocap.clear();
        while let Some(m) = mocap.try_recv() {
            if let Ok(m) = m {
                pending_mocap.push(m.msg);
            }
        }
        h.count_n(in_state, pending_states.len() as u64);
        h.count_n(in_mocap, pending_mocap.len() as u64);
        if clock == Clock::State {
            if let Some(s) = pending_states.last() {
                last_state_utime = s.utime;
            }
            now = last_state_utime;
        }
        for s in &pending_states {
            sync.on_state(s, if clock == Clock::State { s.utime } else { now });
        }
        for m in &pending_mocap {
            sync.on_mocap(m, if clock == Clock::State { m.utime } else { now });
        }
        if clock == Clock::Wall {
            match sync.staleness(now) {
                Some(_) => h.degraded("its view of the cell is stale; checks are refused"),
                None => h.recovered(),
            }
        }
        if let Some(Ok(r)) = req {
            h.count(in_req);
            let result = answer(predictor, &sync, &r.msg, now);
            stats.requests += 1;
            if matches!(
                result.reason_code,
                hrc::PredictionResult::REASON_STALE_TWIN | hrc::PredictionResult::REASON_INVALID_REQUEST
            ) {
                stats.refused += 1;
                h.add(refused, 1);
            }
            ctx.publish(channels::PREDICTION_RESULT, &result).map_err(bus)?;
            h.count(out_result);
        }
    }
    Ok(stats)
}
