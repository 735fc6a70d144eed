//! The decision layer on the bus: wire messages in, [`hrc_decision::Machine`] events,
//! actions out as wire messages. Timers run on an explicit clock (`now_utime`).
//!
//! The node also keeps a [`Directory`] of the nodes on the bus. With
//! [`DecisionNode::require_nodes`], a check is never sent while the twin or the
//! controller is not running: it waits up to 2 s for them (a restarted node is back
//! within that), then the machine hears that it could not be done, and why ("I cannot
//! check that right now: the twin is not running"). A motion sent while no controller
//! runs fails the same way when none comes within 2 s. So in bidirectional mode nothing
//! moves that was not checked.
//!
//! A controller that reported the task in force and then reports another one without
//! having refused it has lost it (it restarted, or dropped it when the robot did): the
//! machine hears that the motion was interrupted, holds, and checks again.

use std::time::Duration;

use hrc_bus::auth::Signer;
use hrc_bus::{BusError, Lcm, now_utime};
use hrc_config::CellConfig;
use hrc_decision::{
    Action, Alternative, ControlFeedback, Event, Fault, Limit, Machine, Mode, Motion, Phase, PredictionOutcome, Timer,
    UtteranceKind,
};
use hrc_msgs::{channels, hrc};
use hrc_node::{Direction, Directory, NodeContext, NodeKind};

use hrc_comms::intents;

/// Prediction settings of every check.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CheckSettings {
    /// Simulated window, s.
    pub horizon_s: f64,
    /// Alternatives asked for.
    pub max_alternatives: i8,
}

/// A message the node wants published.
#[derive(Debug, Clone, PartialEq)]
pub enum Outgoing {
    /// On `HRC_ACTIVE_TASK`.
    Task(hrc::ActiveTask),
    /// On `HRC_PREDICTION_REQUEST`.
    Prediction(hrc::PredictionRequest),
    /// On `HRC_ROBOT_UTTERANCE`.
    Utterance(hrc::RobotUtterance),
}

/// The decision node: the machine, its timers, and the conversion at the edge.
#[derive(Debug)]
pub struct DecisionNode {
    machine: Machine,
    cfg: CellConfig,
    check: CheckSettings,
    timers: Vec<(i64, Timer)>,
    utterance_id: i64,
    state_seq: i64,
    /// The last (task id, reached, stalled) passed on, so 500 Hz statuses become events
    /// only on change.
    last_feedback: (i64, bool, bool),
    /// Statuses in a row that report a rejected task while another id is in force.
    rejected_for: u32,
    /// The newest task sent (re-sent until the controller reports it).
    last_task: Option<hrc::ActiveTask>,
    task_seen: bool,
    /// The nodes on the bus.
    directory: Directory,
    /// Checks and motions need a running twin and controller.
    require_nodes: bool,
    /// Checks waiting for the twin or the controller, with their deadline, µs.
    waiting_checks: Vec<(i64, hrc::PredictionRequest)>,
    /// Motions sent while no controller was seen, with their deadline, µs.
    waiting_moves: Vec<(i64, i64)>,
    /// The task whose fault (a robot stop, a tracking fault) was passed on.
    fault_for: i64,
    /// The controller whose statuses are followed (its sender id; 0: none yet).
    status_sender: i64,
}

/// What a check needs on the bus.
const CHECK_NEEDS: &[NodeKind] = &[NodeKind::Twin, NodeKind::Controller];

/// How long a check waits for the twin or the controller before it fails, µs (within
/// the machine's check timeout, and well within Alexa's 8 s).
const NODE_WAIT_US: i64 = 2_000_000;

impl DecisionNode {
    fn sent_utime(&self) -> i64 {
        self.last_task.as_ref().map_or(0, |t| t.utime)
    }
}

impl DecisionNode {
    /// A node around `machine`.
    pub fn new(machine: Machine, cfg: CellConfig, check: CheckSettings) -> DecisionNode {
        DecisionNode {
            machine,
            cfg,
            check,
            timers: Vec::new(),
            utterance_id: now_utime() * 10,
            state_seq: 0,
            last_feedback: (0, false, false),
            rejected_for: 0,
            last_task: None,
            task_seen: false,
            directory: Directory::new(),
            require_nodes: false,
            waiting_checks: Vec::new(),
            waiting_moves: Vec::new(),
            fault_for: 0,
            status_sender: 0,
        }
    }

    /// With `on`, checks go out only while the twin and the controller run and motions
    /// only while the controller runs (as the node statuses on the bus say); otherwise
    /// the machine hears at once why not. Off for a cell whose nodes are stepped by one
    /// conductor on simulated time (the experiment), where the bus's 2 Hz statuses on
    /// the wall clock say nothing.
    pub fn require_nodes(&mut self, on: bool) {
        self.require_nodes = on;
    }

    /// A node status from the bus.
    pub fn on_node_status(&mut self, msg: &hrc::NodeStatus, now: i64) {
        self.directory.on_status(msg, now);
    }

    /// The nodes heard on the bus.
    pub fn directory(&self) -> &Directory {
        &self.directory
    }

    /// Why `kinds` cannot be relied on at `now` (the first one missing), if any.
    fn missing(&self, kinds: &[NodeKind], now: i64) -> Option<String> {
        if !self.require_nodes {
            return None;
        }
        kinds.iter().find_map(|k| self.directory.running(*k, now).err().map(|why| format!("the {k} {why}")))
    }

    /// The machine.
    pub fn machine(&self) -> &Machine {
        &self.machine
    }

    /// An operator request.
    pub fn on_request(&mut self, msg: &hrc::OperatorRequest, now: i64) -> Vec<Outgoing> {
        let command = intents::command(msg);
        self.feed(Event::Request { id: msg.request_id, command }, now)
    }

    /// A prediction result.
    pub fn on_prediction(&mut self, msg: &hrc::PredictionResult, now: i64) -> Vec<Outgoing> {
        let alternatives = msg
            .alternatives
            .iter()
            .filter(|a| a.feasible)
            .map(|a| Alternative {
                speed_scale: a.speed_scale,
                relaxed: a
                    .limits
                    .iter()
                    .filter(|l| l.relaxed && l.name.starts_with("clearance:"))
                    .map(|l| Limit { name: l.name.clone(), value: l.value })
                    .collect(),
                time_to_goal_s: (a.time_to_goal_s >= 0.0).then_some(a.time_to_goal_s),
                explanation: a.explanation.clone(),
            })
            .collect();
        let outcome = PredictionOutcome {
            check_id: msg.request_id,
            feasible: msg.feasible,
            reason: msg.reason.clone(),
            time_to_goal_s: (msg.time_to_goal_s >= 0.0).then_some(msg.time_to_goal_s),
            alternatives,
        };
        self.feed(Event::Predicted(outcome), now)
    }

    /// A control status (500 Hz): passed on when something changed for the task in force.
    pub fn on_status(&mut self, msg: &hrc::ControlStatus, now: i64) -> Vec<Outgoing> {
        let expected = self.last_task.as_ref().map_or(0, |t| t.task_id);
        let failing = hrc::ControlStatus::FLAG_TRACKING_FAULT | hrc::ControlStatus::FLAG_ROBOT_STOPPED;
        let moving = self
            .last_task
            .as_ref()
            .is_some_and(|t| t.kind == hrc::ActiveTask::KIND_POSITION || t.kind == hrc::ActiveTask::KIND_HOME);
        let sender = msg.auth.sender_id;
        let switched = self.status_sender != 0 && sender != self.status_sender;
        self.status_sender = sender;
        if switched && moving && self.task_seen && msg.utime > self.sent_utime() {
            // Another controller took over (the first one died): what it did with the
            // motion so far is not known here, so the motion is held and issued again.
            self.task_seen = false;
            let fb =
                ControlFeedback::fault(expected, Fault::Interrupted("Another controller took over my move.".into()));
            return self.feed(Event::Control(fb), now);
        }
        if moving && msg.task_id == expected && msg.flags & failing != 0 && self.fault_for != expected {
            // The robot stopped itself (a contact) or the arm did not follow: the task
            // failed, whatever the arm's position says.
            self.fault_for = expected;
            self.task_seen = true;
            let fb = ControlFeedback::fault(expected, Fault::Contact(sentence(&msg.message)));
            return self.feed(Event::Control(fb), now);
        }
        if msg.task_id == expected && self.fault_for == expected && expected != 0 {
            // Its fault was told; nothing else of it counts (not a reach).
            return Vec::new();
        }
        if msg.task_id == expected {
            self.task_seen = true;
            self.rejected_for = 0;
            let key = (msg.task_id, msg.task_reached, msg.stalled);
            if key != self.last_feedback && (msg.task_reached || msg.stalled) {
                self.last_feedback = key;
                let fb = ControlFeedback {
                    task_id: msg.task_id,
                    reached: msg.task_reached,
                    stalled: msg.stalled,
                    rejected: None,
                    fault: None,
                };
                return self.feed(Event::Control(fb), now);
            }
            if !msg.task_reached && !msg.stalled {
                self.last_feedback = key;
            }
        } else if self.task_seen
            && expected != 0
            && msg.flags & hrc::ControlStatus::FLAG_TASK_REJECTED == 0
            && msg.utime > self.sent_utime()
        {
            // The controller reported the task and now executes another one without
            // having refused it: it restarted (a new controller starts holding), or it
            // dropped the task when the robot restarted. The motion goes on only when it
            // is issued again.
            self.task_seen = false;
            let fb = ControlFeedback::fault(
                expected,
                Fault::Interrupted("The controller stopped executing my move: it or the robot restarted.".into()),
            );
            return self.feed(Event::Control(fb), now);
        } else if msg.flags & hrc::ControlStatus::FLAG_TASK_REJECTED != 0
            && expected != 0
            && msg.utime > self.sent_utime()
        {
            // The controller keeps its old task when it refuses a new one; statuses from
            // before the new task was sent still carry an older refusal and do not count.
            self.rejected_for += 1;
            if self.rejected_for == 3 {
                let fb = ControlFeedback::rejected(expected, msg.message.clone());
                return self.feed(Event::Control(fb), now);
            }
        }
        Vec::new()
    }

    /// Fires due timers; re-sends the newest task until the controller has it; sends
    /// the checks that waited for the twin and the controller, or fails them.
    pub fn on_tick(&mut self, now: i64) -> Vec<Outgoing> {
        let mut out = Vec::new();
        if !self.waiting_moves.is_empty() {
            let missing = self.missing(&[NodeKind::Controller], now);
            for (deadline, task_id) in std::mem::take(&mut self.waiting_moves) {
                match &missing {
                    None => {}
                    Some(why) if now >= deadline => {
                        let fb = ControlFeedback::rejected(task_id, why.clone());
                        out.extend(self.feed(Event::Control(fb), now));
                    }
                    Some(_) => self.waiting_moves.push((deadline, task_id)),
                }
            }
        }
        if !self.waiting_checks.is_empty() {
            let missing = self.missing(CHECK_NEEDS, now);
            for (deadline, req) in std::mem::take(&mut self.waiting_checks) {
                match &missing {
                    None => out.push(Outgoing::Prediction(req)),
                    Some(why) if now >= deadline => {
                        let outcome = PredictionOutcome {
                            check_id: req.request_id,
                            feasible: false,
                            reason: format!("I cannot check that right now: {why}."),
                            time_to_goal_s: None,
                            alternatives: Vec::new(),
                        };
                        out.extend(self.feed(Event::Predicted(outcome), now));
                    }
                    Some(_) => self.waiting_checks.push((deadline, req)),
                }
            }
        }
        if !self.task_seen
            && let Some(t) = &self.last_task
        {
            out.push(Outgoing::Task(t.clone()));
        }
        let due: Vec<Timer> = self.timers.iter().filter(|(t, _)| *t <= now).map(|(_, timer)| *timer).collect();
        self.timers.retain(|(t, _)| *t > now);
        for timer in due {
            out.extend(self.feed(Event::Timeout(timer), now));
        }
        out
    }

    /// The decision state message.
    pub fn state_msg(&mut self, now: i64) -> hrc::DecisionState {
        let v = self.machine.view();
        self.state_seq += 1;
        hrc::DecisionState {
            utime: now,
            seq: self.state_seq,
            state: phase_code(v.phase),
            mode: if v.mode == Mode::OneWay {
                hrc::DecisionState::MODE_ONE_WAY
            } else {
                hrc::DecisionState::MODE_BIDIRECTIONAL
            },
            job: v.job,
            task_index: v.task_index.map_or(-1, |i| i as i16),
            num_tasks: v.num_tasks as i16,
            queued: v.queued as i16,
            active_task_id: v.active_task_id,
            pending_proposal_id: v.pending_proposal_id,
            detail: v.detail,
            tasks_done: self.machine.done().iter().filter(|d| **d).count() as i16,
            tasks_skipped: self.machine.skipped().iter().filter(|d| **d).count() as i16,
            relaxations_accepted: clamp16(self.machine.stats().relaxations_accepted),
            relaxations_rejected: clamp16(self.machine.stats().proposals_rejected),
            failed_motions: clamp16(self.machine.stats().failures),
        }
    }

    fn feed(&mut self, event: Event, now: i64) -> Vec<Outgoing> {
        let actions = self.machine.handle(event);
        let mut out = Vec::with_capacity(actions.len());
        for a in actions {
            match a {
                Action::Say(u) => {
                    self.utterance_id += 1;
                    out.push(Outgoing::Utterance(hrc::RobotUtterance {
                        utime: now,
                        utterance_id: self.utterance_id,
                        reply_to: u.reply_to.unwrap_or(0),
                        kind: match u.kind {
                            UtteranceKind::Reply => hrc::RobotUtterance::KIND_REPLY,
                            UtteranceKind::Proposal => hrc::RobotUtterance::KIND_PROPOSAL,
                            UtteranceKind::Announcement => hrc::RobotUtterance::KIND_ANNOUNCEMENT,
                        },
                        text: u.text,
                        expects_answer: u.kind == UtteranceKind::Proposal,
                        proposal_id: u.proposal_id.unwrap_or(0),
                    }));
                }
                Action::Move { task_id, motion } => {
                    out.push(self.task(self.active_task(task_id, &motion, now)));
                    if self.missing(&[NodeKind::Controller], now).is_some() {
                        // The task goes out (and is re-sent until the controller has it);
                        // a controller that does not come in time refuses it.
                        self.waiting_moves.push((now + NODE_WAIT_US, task_id));
                    }
                }
                Action::Hold { task_id } => {
                    out.push(self.task(still(task_id, hrc::ActiveTask::KIND_HOLD, "hold", now)));
                }
                Action::Stop { task_id } => {
                    out.push(self.task(still(task_id, hrc::ActiveTask::KIND_NONE, "stop", now)));
                }
                Action::Check { check_id, motion, allow_relaxation } => {
                    let req = hrc::PredictionRequest {
                        utime: now,
                        request_id: check_id,
                        task: self.active_task(check_id, &motion, now),
                        horizon_s: self.check.horizon_s,
                        allow_relaxation,
                        max_alternatives: self.check.max_alternatives,
                    };
                    if self.missing(CHECK_NEEDS, now).is_some() {
                        // A node restarting is back within a second or two: the check
                        // waits for it (on_tick), and fails only when it does not come.
                        self.waiting_checks.push((now + NODE_WAIT_US, req));
                    } else {
                        out.push(Outgoing::Prediction(req));
                    }
                }
                Action::StartTimer { timer, after_s } => {
                    self.timers.push((now + (after_s * 1e6) as i64, timer));
                }
            }
        }
        out
    }

    fn task(&mut self, t: hrc::ActiveTask) -> Outgoing {
        self.last_task = Some(t.clone());
        self.task_seen = false;
        self.rejected_for = 0;
        self.fault_for = 0;
        Outgoing::Task(t)
    }

    /// The wire form of a motion: every limit with its value in force.
    fn active_task(&self, task_id: i64, m: &Motion, now: i64) -> hrc::ActiveTask {
        let mut limits: Vec<hrc::LimitSetting> = self
            .cfg
            .obstacles
            .iter()
            .map(|o| {
                let name = format!("clearance:{}", o.body);
                let value = m.relaxed.iter().find(|l| l.name == name).map_or(o.clearance_m, |l| l.value);
                hrc::LimitSetting {
                    name,
                    relaxable: o.relaxable,
                    relaxed: value < o.clearance_m,
                    nominal: o.clearance_m,
                    value,
                }
            })
            .collect();
        limits.push(hrc::LimitSetting {
            name: "speed_scale".into(),
            relaxable: true,
            relaxed: m.speed_scale < 1.0,
            nominal: 1.0,
            value: m.speed_scale,
        });
        hrc::ActiveTask {
            utime: now,
            task_id,
            kind: if m.home { hrc::ActiveTask::KIND_HOME } else { hrc::ActiveTask::KIND_POSITION },
            label: m.label.clone(),
            frame: "world".into(),
            goal_m: m.goal_world_m,
            goal_tolerance_m: m.tolerance_m,
            speed_scale: m.speed_scale,
            d_min_m: 0.0,
            num_limits: limits.len() as i16,
            limits,
            // Stamped when published.
            auth: hrc::Auth::default(),
        }
    }
}

fn clamp16(v: u32) -> i16 {
    i16::try_from(v).unwrap_or(i16::MAX)
}

/// A task without a goal: hold (barriers active) or stop (zero at once).
fn still(task_id: i64, kind: i8, label: &str, now: i64) -> hrc::ActiveTask {
    hrc::ActiveTask {
        utime: now,
        task_id,
        kind,
        label: label.into(),
        frame: "world".into(),
        speed_scale: 1.0,
        ..Default::default()
    }
}

/// The wire code of a phase.
pub fn phase_code(p: Phase) -> i8 {
    match p {
        Phase::Start => hrc::DecisionState::STATE_START,
        Phase::Home => hrc::DecisionState::STATE_HOME,
        Phase::Idle => hrc::DecisionState::STATE_IDLE,
        Phase::Check => hrc::DecisionState::STATE_CHECK,
        Phase::Propose => hrc::DecisionState::STATE_PROPOSE,
        Phase::Execute => hrc::DecisionState::STATE_EXECUTE,
        Phase::Paused => hrc::DecisionState::STATE_PAUSED,
        Phase::Stopped => hrc::DecisionState::STATE_STOPPED,
        Phase::Blocked => hrc::DecisionState::STATE_BLOCKED,
        Phase::JobEnd => hrc::DecisionState::STATE_JOB_END,
    }
}

/// The phase of a wire code, `None` for a code this build does not know.
pub fn phase_from_code(code: i8) -> Option<Phase> {
    Phase::ALL.into_iter().find(|&p| phase_code(p) == code)
}

/// Publishes what the node produced; tasks are stamped by `signer`.
pub fn publish(lcm: &Lcm, signer: &Signer, out: &[Outgoing]) -> Result<(), BusError> {
    for o in out {
        match o {
            Outgoing::Task(t) => lcm.publish_signed(channels::ACTIVE_TASK, t, signer)?,
            Outgoing::Prediction(p) => lcm.publish(channels::PREDICTION_REQUEST, p)?,
            Outgoing::Utterance(u) => lcm.publish(channels::ROBOT_UTTERANCE, u)?,
        }
    }
    Ok(())
}

/// Runs the decision node until the context's shutdown; the state is published on
/// every change and at 2 Hz. `on_state` sees every published state (progress output,
/// tests).
pub fn run_decision(
    ctx: &NodeContext,
    node: &mut DecisionNode,
    mut on_state: impl FnMut(&hrc::DecisionState, &DecisionNode),
) -> Result<(), BusError> {
    let lcm = &ctx.lcm;
    let requests = lcm.subscribe_guarded::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 256, ctx.guard())?;
    // Requests come from every operator channel (the skill, the text channel); the
    // answers of one twin and the statuses of one controller are followed.
    let results = ctx.subscribe_one_source::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 64)?;
    let statuses = ctx.subscribe_one_source::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1024)?;
    let nodes = lcm.subscribe::<hrc::NodeStatus>(channels::NODE_STATUS, 256)?;
    let h = &ctx.health;
    let (in_req, in_result, in_status) = (
        h.stream(channels::OPERATOR_REQUEST, Direction::In),
        h.stream(channels::PREDICTION_RESULT, Direction::In),
        h.stream(channels::CONTROL_STATUS, Direction::In),
    );
    let (out_task, out_utt, out_state) = (
        h.stream(channels::ACTIVE_TASK, Direction::Out),
        h.stream(channels::ROBOT_UTTERANCE, Direction::Out),
        h.stream(channels::DECISION_STATE, Direction::Out),
    );
    let publish_failed = h.counter("publish_failed");
    let mut last_state: Option<hrc_decision::Summary> = None;
    let mut last_publish = 0i64;
    h.ready();
    while !ctx.shutdown.is_set() {
        // Wake at least every 10 ms for the timers and the task re-send.
        let first = requests.recv_timeout(Duration::from_millis(10))?;
        let now = now_utime();
        h.beat(now);
        h.guarded(in_req, requests.guard_stats());
        h.guarded(in_result, results.guard_stats());
        h.guarded(in_status, statuses.guard_stats());
        while let Some(Ok(s)) = nodes.try_recv() {
            node.on_node_status(&s.msg, now);
        }
        let mut out = Vec::new();
        if let Some(Ok(r)) = first {
            h.count(in_req);
            out.extend(node.on_request(&r.msg, now));
        }
        while let Some(r) = requests.try_recv() {
            if let Ok(r) = r {
                h.count(in_req);
                out.extend(node.on_request(&r.msg, now));
            }
        }
        while let Some(r) = results.try_recv() {
            if let Ok(r) = r {
                h.count(in_result);
                out.extend(node.on_prediction(&r.msg, now));
            }
        }
        while let Some(s) = statuses.try_recv() {
            if let Ok(s) = s {
                h.count(in_status);
                out.extend(node.on_status(&s.msg, now));
            }
        }
        out.extend(node.on_tick(now));
        for o in &out {
            match o {
                Outgoing::Task(_) => h.count(out_task),
                Outgoing::Utterance(_) => h.count(out_utt),
                Outgoing::Prediction(_) => {}
            }
        }
        if publish(lcm, &ctx.signer, &out).is_err() {
            // Lost messages are re-sent (tasks) or answered by timers (checks, replies).
            h.add(publish_failed, 1);
        }
        // The message (and its text) is made only when the state changed or is due.
        let key = node.machine().summary();
        if last_state != Some(key) || now - last_publish >= 500_000 {
            let msg = node.state_msg(now);
            if lcm.publish(channels::DECISION_STATE, &msg).is_err() {
                h.add(publish_failed, 1);
            }
            h.count(out_state);
            on_state(&msg, node);
            last_state = Some(key);
            last_publish = now;
        }
    }
    Ok(())
}

/// A controller's message as a sentence: capitalised, with a full stop.
fn sentence(message: &str) -> String {
    let m = message.trim();
    let mut out = String::with_capacity(m.len() + 1);
    let mut chars = m.chars();
    if let Some(c) = chars.next() {
        out.extend(c.to_uppercase());
        out.push_str(chars.as_str());
    } else {
        out.push_str("The robot stopped");
    }
    if !out.ends_with('.') {
        out.push('.');
    }
    out
}
