//! The transition function.

use std::collections::VecDeque;

use crate::words;
use crate::{
    Action, Alternative, Command, ControlFeedback, Event, Fault, Job, Mode, Motion, Phase, PredictionOutcome, Settings,
    SetupError, Stats, Summary, Timer, Utterance, UtteranceKind, View,
};

/// A step of the job: task index and step index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Cursor {
    task: usize,
    step: usize,
}

/// What a motion in force is for.
#[derive(Debug, Clone, PartialEq)]
enum Goal {
    Home,
    Step(Cursor),
}

#[derive(Debug, Clone, PartialEq)]
struct Active {
    task_id: i64,
    goal: Goal,
    motion: Motion,
    /// The motion carries a relaxation the operator agreed to; its speed may not rise.
    agreed: bool,
}

#[derive(Debug, Clone, PartialEq)]
struct PendingCheck {
    check_id: i64,
    cursor: Cursor,
    motion: Motion,
    reply_to: Option<i64>,
    /// The check follows a stall of the motion in force.
    after_stall: bool,
}

#[derive(Debug, Clone, PartialEq)]
struct Proposal {
    proposal_id: i64,
    cursor: Cursor,
    motion: Motion,
    /// What was said.
    text: String,
}

/// Where a resume goes.
#[derive(Debug, Clone, PartialEq)]
enum Resume {
    /// Re-issue this motion.
    Motion(Active),
    /// Check (or, one-way, execute) this step again.
    Step(Cursor),
}

/// The decision layer's state. See the crate documentation.
#[derive(Debug, Clone)]
pub struct Machine {
    settings: Settings,
    job: Job,
    phase: Phase,
    next_id: i64,
    done: Vec<bool>,
    skipped: Vec<bool>,
    /// The step to retry on "continue" after a failure or a rejected proposal.
    retry: Option<Cursor>,
    active: Option<Active>,
    check: Option<PendingCheck>,
    proposal: Option<Proposal>,
    resume: Option<Resume>,
    queue: VecDeque<(i64, Command)>,
    speed: f64,
    last_said: String,
    last_reason: String,
    controller_task_id: i64,
    /// The controller's task in force carries an agreed relaxation.
    controller_relaxed: bool,
    stats: Stats,
}

impl Machine {
    /// A machine for `job`; ids start above `id_base` (so that ids of a restarted node do
    /// not collide with old messages).
    pub fn new(settings: Settings, job: Job, id_base: i64) -> Result<Machine, SetupError> {
        settings.validate()?;
        job.validate()?;
        Ok(Machine {
            done: vec![false; job.tasks.len()],
            skipped: vec![false; job.tasks.len()],
            settings,
            job,
            phase: Phase::Start,
            next_id: id_base,
            retry: None,
            active: None,
            check: None,
            proposal: None,
            resume: None,
            queue: VecDeque::new(),
            speed: 1.0,
            last_said: String::new(),
            last_reason: String::new(),
            controller_task_id: 0,
            controller_relaxed: false,
            stats: Stats::default(),
        })
    }

    /// The phase.
    pub fn phase(&self) -> Phase {
        self.phase
    }

    /// The settings.
    pub fn settings(&self) -> &Settings {
        &self.settings
    }

    /// The job.
    pub fn job(&self) -> &Job {
        &self.job
    }

    /// Counters.
    pub fn stats(&self) -> Stats {
        self.stats
    }

    /// The operator's speed preference.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Which tasks are done.
    pub fn done(&self) -> &[bool] {
        &self.done
    }

    /// The pending proposal's id.
    pub fn pending_proposal(&self) -> Option<i64> {
        self.proposal.as_ref().map(|p| p.proposal_id)
    }

    /// What changes the decision state message, without its text (cheap enough to look
    /// at after every event).
    pub fn summary(&self) -> Summary {
        Summary {
            phase: self.phase,
            task_index: self.current_cursor().map(|c| c.task),
            queued: self.queue.len(),
            active_task_id: self.controller_task_id,
            pending_proposal_id: self.pending_proposal().unwrap_or(0),
        }
    }

    /// The state as shown on the bus.
    pub fn view(&self) -> View {
        let s = self.summary();
        View {
            phase: s.phase,
            mode: self.settings.mode,
            job: self.job.name.clone(),
            task_index: s.task_index,
            num_tasks: self.job.tasks.len(),
            queued: s.queued,
            active_task_id: s.active_task_id,
            pending_proposal_id: s.pending_proposal_id,
            detail: self.describe(),
        }
    }

    /// Handles one event and returns what follows, in order.
    pub fn handle(&mut self, event: Event) -> Vec<Action> {
        let mut out = Vec::new();
        match event {
            Event::Request { id, command } => self.on_request(id, command, &mut out),
            Event::Predicted(p) => self.on_prediction(p, &mut out),
            Event::Control(c) => self.on_control(c, &mut out),
            Event::Timeout(t) => self.on_timeout(t, &mut out),
        }
        for a in &out {
            if let Action::Say(u) = a {
                self.last_said.clone_from(&u.text);
            }
        }
        out
    }

    fn id(&mut self) -> i64 {
        self.next_id += 1;
        self.next_id
    }

    fn current_cursor(&self) -> Option<Cursor> {
        if let Some(c) = &self.check {
            return Some(c.cursor);
        }
        if let Some(p) = &self.proposal {
            return Some(p.cursor);
        }
        match &self.active {
            Some(Active { goal: Goal::Step(c), .. }) => Some(*c),
            _ => match &self.resume {
                Some(Resume::Step(c)) => Some(*c),
                Some(Resume::Motion(Active { goal: Goal::Step(c), .. })) => Some(*c),
                _ => self.retry,
            },
        }
    }

    fn step_label(&self, c: Cursor) -> &str {
        &self.job.tasks[c.task].steps[c.step].label
    }

    fn describe(&self) -> String {
        match self.phase {
            Phase::Start => words::NOT_STARTED.into(),
            Phase::Home => "I am moving to the home position.".into(),
            Phase::Idle => match self.retry {
                Some(c) => format!("I am waiting; {} is not done yet.", self.step_label(c)),
                None => "I am waiting for your request.".into(),
            },
            Phase::Check => match &self.check {
                Some(c) => format!("I am checking how to {} in the simulation.", c.motion.label),
                None => "I am checking.".into(),
            },
            Phase::Propose => match &self.proposal {
                Some(p) => format!("I am waiting for your answer: {}", p.text),
                None => "I am waiting for your answer to my proposal.".into(),
            },
            Phase::Execute => match &self.active {
                Some(a) => {
                    format!("I am going to {} at {:.0} percent speed.", a.motion.label, a.motion.speed_scale * 100.0)
                }
                None => "I am moving.".into(),
            },
            Phase::Paused => "I am paused; say resume to go on.".into(),
            Phase::Stopped => "I am stopped; say resume to go on.".into(),
            Phase::Blocked => "I am waiting.".into(),
            Phase::JobEnd => {
                format!("The job is finished: {} of {} tasks done.", self.tasks_done(), self.job.tasks.len())
            }
        }
    }

    fn tasks_done(&self) -> usize {
        self.done.iter().filter(|d| **d).count()
    }

    fn say(&self, out: &mut Vec<Action>, reply_to: Option<i64>, text: String) {
        let kind = if reply_to.is_some() { UtteranceKind::Reply } else { UtteranceKind::Announcement };
        out.push(Action::Say(Utterance { reply_to, kind, text, proposal_id: None }));
    }

    fn motion_for(&self, c: Cursor) -> Motion {
        let s = &self.job.tasks[c.task].steps[c.step];
        Motion {
            label: s.label.clone(),
            goal_world_m: s.goal_world_m,
            tolerance_m: self.settings.tolerance_m,
            speed_scale: self.speed,
            relaxed: Vec::new(),
            home: false,
        }
    }

    fn home_motion(&self) -> Motion {
        Motion {
            label: "go home".into(),
            goal_world_m: self.settings.home_world_m,
            tolerance_m: self.settings.tolerance_m,
            speed_scale: self.speed,
            relaxed: Vec::new(),
            home: true,
        }
    }

    /// Makes `motion` the controller's task and enters Execute (or Home).
    fn execute(&mut self, goal: Goal, mut motion: Motion, agreed: bool, out: &mut Vec<Action>) {
        // The operator's newest speed; an agreed alternative never faster than agreed.
        motion.speed_scale = if agreed { motion.speed_scale.min(self.speed) } else { self.speed };
        let task_id = self.id();
        self.controller_task_id = task_id;
        self.controller_relaxed = agreed && !motion.relaxed.is_empty();
        self.phase = if goal == Goal::Home { Phase::Home } else { Phase::Execute };
        out.push(Action::Move { task_id, motion: motion.clone() });
        out.push(Action::StartTimer { timer: Timer::Motion(task_id), after_s: self.settings.motion_timeout_s });
        self.active = Some(Active { task_id, goal, motion, agreed });
    }

    fn hold(&mut self, out: &mut Vec<Action>) {
        let task_id = self.id();
        self.controller_task_id = task_id;
        self.controller_relaxed = false;
        out.push(Action::Hold { task_id });
    }

    fn stop_motion(&mut self, out: &mut Vec<Action>) {
        let task_id = self.id();
        self.controller_task_id = task_id;
        self.controller_relaxed = false;
        out.push(Action::Stop { task_id });
    }

    /// Starts a step: a check (bidirectional) or the motion itself (one-way).
    fn start_step(&mut self, c: Cursor, reply_to: Option<i64>, out: &mut Vec<Action>) {
        self.retry = None;
        self.resume = None;
        let motion = self.motion_for(c);
        match self.settings.mode {
            Mode::Bidirectional => self.start_check(c, motion, reply_to, false, out),
            Mode::OneWay => {
                if let Some(id) = reply_to {
                    self.say(out, Some(id), words::doing(&motion.label));
                }
                self.execute(Goal::Step(c), motion, false, out);
            }
        }
    }

    fn start_check(
        &mut self,
        c: Cursor,
        motion: Motion,
        reply_to: Option<i64>,
        after_stall: bool,
        out: &mut Vec<Action>,
    ) {
        // A relaxation holds for its motion only: nominal limits while the next is checked.
        if self.controller_relaxed {
            self.active = None;
            self.hold(out);
        }
        let check_id = self.id();
        self.stats.checks += 1;
        out.push(Action::Check { check_id, motion: motion.clone(), allow_relaxation: true });
        out.push(Action::StartTimer { timer: Timer::Check(check_id), after_s: self.settings.check_timeout_s });
        self.check = Some(PendingCheck { check_id, cursor: c, motion, reply_to, after_stall });
        self.phase = Phase::Check;
    }

    /// The next task neither done nor given up, from the start of the job.
    fn next_task(&self) -> Option<usize> {
        self.done.iter().zip(&self.skipped).position(|(d, s)| !d && !s)
    }

    /// Which tasks the operator gave up.
    pub fn skipped(&self) -> &[bool] {
        &self.skipped
    }

    /// The job step that could not be done and waits (what "skip" gives up).
    fn waiting_step(&self) -> Option<Cursor> {
        match self.phase {
            Phase::Idle => self.retry,
            Phase::Propose => self.proposal.as_ref().map(|p| p.cursor),
            Phase::Paused | Phase::Stopped => match &self.resume {
                Some(Resume::Step(c)) | Some(Resume::Motion(Active { goal: Goal::Step(c), .. })) => Some(*c),
                _ => None,
            },
            Phase::Blocked => match &self.active {
                Some(Active { goal: Goal::Step(c), .. }) => Some(*c),
                _ => None,
            },
            _ => None,
        }
    }

    /// Drops a check in flight, answering its request if it had one. A motion still in
    /// force (the check followed its stall) is dropped too; callers hold or stop.
    fn drop_check(&mut self, why: &str, out: &mut Vec<Action>) -> Option<Cursor> {
        let c = self.check.take()?;
        self.active = None;
        if let Some(id) = c.reply_to {
            self.say(out, Some(id), why.to_owned());
        }
        Some(c.cursor)
    }

    fn go_home(&mut self, reply_to: Option<i64>, out: &mut Vec<Action>) {
        if let Some(id) = reply_to {
            self.say(out, Some(id), words::GOING_HOME.into());
        }
        self.retry = None;
        self.resume = None;
        let m = self.home_motion();
        self.execute(Goal::Home, m, false, out);
    }

    /// After a motion or the home move: the queue first, then the job.
    fn after_motion(&mut self, out: &mut Vec<Action>) {
        if let Some((_, cmd)) = self.queue.pop_front() {
            match cmd {
                Command::DoTask(t) => return self.start_step(Cursor { task: t, step: 0 }, None, out),
                Command::GoHome => return self.go_home(None, out),
                _ => {}
            }
        }
        match self.next_task() {
            Some(t) => self.start_step(Cursor { task: t, step: 0 }, None, out),
            None => self.finish_job(out),
        }
    }

    fn finish_job(&mut self, out: &mut Vec<Action>) {
        self.phase = Phase::JobEnd;
        self.active = None;
        self.hold(out);
        let skipped = self.skipped.iter().filter(|s| **s).count();
        let text = words::job_done_skipped(self.tasks_done(), self.job.tasks.len(), skipped);
        self.say(out, None, text);
    }

    // --- requests -------------------------------------------------------------------

    fn on_request(&mut self, id: i64, command: Command, out: &mut Vec<Action>) {
        let reply = Some(id);
        match command {
            Command::StartJob => match self.phase {
                Phase::Start | Phase::JobEnd => {
                    self.done.iter_mut().for_each(|d| *d = false);
                    self.skipped.iter_mut().for_each(|d| *d = false);
                    self.queue.clear();
                    self.say(out, reply, words::starting(&self.job.name, self.job.tasks.len()));
                    self.retry = None;
                    self.resume = None;
                    let m = self.home_motion();
                    self.execute(Goal::Home, m, false, out);
                }
                _ => self.say(out, reply, words::ALREADY_RUNNING.into()),
            },
            Command::DoTask(t) => {
                if t >= self.job.tasks.len() {
                    return self.say(out, reply, words::no_such_task(t, self.job.tasks.len()));
                }
                match self.phase {
                    Phase::Start => self.say(out, reply, words::NOT_STARTED.into()),
                    Phase::Idle | Phase::Stopped | Phase::Blocked | Phase::JobEnd => {
                        if self.phase != Phase::Idle {
                            self.active = None;
                        }
                        self.start_step(Cursor { task: t, step: 0 }, reply, out)
                    }
                    Phase::Check | Phase::Propose | Phase::Execute | Phase::Paused
                        if self.current_cursor().is_some_and(|c| c.task == t) =>
                    {
                        let name = self.job.tasks[t].name.clone();
                        self.say(out, reply, words::already_on(&name));
                    }
                    Phase::Home | Phase::Check | Phase::Propose | Phase::Execute | Phase::Paused => {
                        self.queue.push_back((id, Command::DoTask(t)));
                        let name = self.job.tasks[t].name.clone();
                        self.say(out, reply, words::queued(&name, self.queue.len()));
                    }
                }
            }
            Command::Continue => match self.phase {
                Phase::Start => self.say(out, reply, words::NOT_STARTED.into()),
                Phase::Idle => match self.retry.or_else(|| self.next_task().map(|t| Cursor { task: t, step: 0 })) {
                    Some(c) => self.start_step(c, reply, out),
                    None => {
                        self.say(out, reply, words::job_done(self.tasks_done(), self.job.tasks.len()));
                        self.phase = Phase::JobEnd;
                    }
                },
                Phase::Paused | Phase::Stopped | Phase::Blocked => self.resume(id, out),
                Phase::Propose => self.say(out, reply, words::ANSWER_FIRST.into()),
                Phase::Home | Phase::Check | Phase::Execute => self.say(out, reply, words::ALREADY_WORKING.into()),
                Phase::JobEnd => self.say(out, reply, words::job_over(&self.job.name)),
            },
            Command::GoHome => match self.phase {
                Phase::Start | Phase::Idle | Phase::Stopped | Phase::Blocked | Phase::JobEnd => {
                    self.go_home(reply, out)
                }
                Phase::Home => self.say(out, reply, words::ON_THE_WAY_HOME.into()),
                Phase::Check | Phase::Propose | Phase::Execute | Phase::Paused => {
                    self.queue.push_back((id, Command::GoHome));
                    self.say(out, reply, words::queued("going home", self.queue.len()));
                }
            },
            Command::Slower => {
                let s = (self.speed - self.settings.speed_step).max(self.settings.speed_min);
                self.set_speed(id, s, out)
            }
            Command::Faster => {
                let s = (self.speed + self.settings.speed_step).min(1.0);
                self.set_speed(id, s, out)
            }
            Command::SetSpeed(s) => {
                if s.is_finite() && s >= self.settings.speed_min && s <= 1.0 {
                    self.set_speed(id, s, out)
                } else {
                    self.say(out, reply, words::speed_range(self.settings.speed_min))
                }
            }
            Command::Stop => self.stop(id, out),
            Command::Cancel => match self.phase {
                Phase::Propose => self.reject(id, out),
                Phase::Check => {
                    let c = self.drop_check(words::CANCELLED, out);
                    self.retry = c;
                    self.phase = Phase::Idle;
                    self.hold(out);
                    self.say(out, reply, words::CANCELLED.into());
                }
                _ => self.stop(id, out),
            },
            Command::Pause => match self.phase {
                Phase::Home | Phase::Execute => {
                    self.resume = self.active.take().map(Resume::Motion);
                    self.phase = Phase::Paused;
                    self.hold(out);
                    self.say(out, reply, words::PAUSED.into());
                }
                Phase::Check => {
                    let c = self.drop_check(words::PAUSED, out);
                    self.resume = c.map(Resume::Step);
                    self.phase = Phase::Paused;
                    self.hold(out);
                    self.say(out, reply, words::PAUSED.into());
                }
                Phase::Propose => {
                    self.resume = self.proposal.take().map(|p| Resume::Step(p.cursor));
                    self.phase = Phase::Paused;
                    self.hold(out);
                    self.say(out, reply, words::PAUSED_PROPOSAL.into());
                }
                Phase::Paused => self.say(out, reply, words::ALREADY_PAUSED.into()),
                Phase::Start | Phase::Idle | Phase::Stopped | Phase::Blocked | Phase::JobEnd => {
                    self.say(out, reply, words::NOT_MOVING.into())
                }
            },
            Command::Resume => match self.phase {
                Phase::Paused | Phase::Stopped | Phase::Blocked => self.resume(id, out),
                Phase::Idle => self.on_request(id, Command::Continue, out),
                Phase::Start => self.say(out, reply, words::NOT_STARTED.into()),
                Phase::Propose => self.say(out, reply, words::ANSWER_FIRST.into()),
                Phase::Home | Phase::Check | Phase::Execute => self.say(out, reply, words::ALREADY_WORKING.into()),
                Phase::JobEnd => self.say(out, reply, words::job_over(&self.job.name)),
            },
            Command::Skip => match self.phase {
                Phase::Start => self.say(out, reply, words::NOT_STARTED.into()),
                Phase::Home | Phase::Check | Phase::Execute => self.say(out, reply, words::SKIP_WHILE_WORKING.into()),
                _ => match self.waiting_step() {
                    None => self.say(out, reply, words::NOTHING_TO_SKIP.into()),
                    Some(c) => {
                        self.skipped[c.task] = true;
                        self.stats.tasks_skipped += 1;
                        self.proposal = None;
                        self.resume = None;
                        self.retry = None;
                        self.active = None;
                        let name = self.job.tasks[c.task].name.clone();
                        self.say(out, reply, words::skipping(&name));
                        match self.next_task() {
                            Some(t) => self.start_step(Cursor { task: t, step: 0 }, None, out),
                            None => self.finish_job(out),
                        }
                    }
                },
            },
            Command::Repeat => {
                let text =
                    if self.last_said.is_empty() { words::NOTHING_SAID.to_owned() } else { self.last_said.clone() };
                self.say(out, reply, text);
            }
            Command::Status => {
                let text = self.describe();
                self.say(out, reply, text);
            }
            Command::Why => {
                let text = if self.settings.mode == Mode::OneWay {
                    words::NO_WHY_ONE_WAY.to_owned()
                } else if self.last_reason.is_empty() {
                    words::NOTHING_WRONG.to_owned()
                } else {
                    self.last_reason.clone()
                };
                self.say(out, reply, text);
            }
            Command::Yes(heard) | Command::No(heard)
                if self.phase == Phase::Propose && heard.is_some() && heard != self.pending_proposal() =>
            {
                // The operator answers a question that is no longer open.
                let text = words::answer_stale(self.proposal.as_ref().map_or("", |p| p.text.as_str()));
                out.push(Action::Say(Utterance {
                    reply_to: reply,
                    kind: UtteranceKind::Proposal,
                    text,
                    proposal_id: self.pending_proposal(),
                }));
            }
            Command::Yes(_) => match self.phase {
                Phase::Propose => self.accept(id, out),
                _ => self.say(out, reply, words::NOTHING_TO_ANSWER.into()),
            },
            Command::No(_) => match self.phase {
                Phase::Propose => self.reject(id, out),
                _ => self.say(out, reply, words::NOTHING_TO_ANSWER.into()),
            },
            Command::Help => self.say(out, reply, words::help(self.job.tasks.len())),
            Command::NotUnderstood(text) => self.say(out, reply, words::not_understood(&text)),
        }
    }

    fn set_speed(&mut self, id: i64, speed: f64, out: &mut Vec<Action>) {
        let old = self.speed;
        self.speed = speed;
        let mut text = words::speed_now(speed, old);
        if let Some(a) = &self.active
            && matches!(self.phase, Phase::Execute | Phase::Home)
        {
            if a.agreed && speed > a.motion.speed_scale {
                text = words::keep_agreed_speed(speed, a.motion.speed_scale);
            } else if (a.motion.speed_scale - speed).abs() > 1e-9 {
                // Re-issued at the new speed; every barrier stays as it is.
                let (goal, mut motion, agreed) = (a.goal.clone(), a.motion.clone(), a.agreed);
                motion.speed_scale = speed;
                self.execute(goal, motion, agreed, out);
            }
        }
        self.say(out, Some(id), text);
    }

    fn stop(&mut self, id: i64, out: &mut Vec<Action>) {
        let resume = match self.phase {
            Phase::Home | Phase::Execute => self.active.take().map(Resume::Motion),
            Phase::Check => self.drop_check(words::STOPPED, out).map(Resume::Step),
            Phase::Propose => self.proposal.take().map(|p| Resume::Step(p.cursor)),
            Phase::Paused | Phase::Stopped => self.resume.take(),
            Phase::Blocked => self.active.take().map(Resume::Motion),
            Phase::Idle => self.retry.map(Resume::Step),
            Phase::Start | Phase::JobEnd => None,
        };
        self.stop_motion(out);
        self.queue.clear();
        self.active = None;
        if !matches!(self.phase, Phase::Start | Phase::JobEnd) {
            self.phase = Phase::Stopped;
            self.resume = resume;
        }
        self.say(out, Some(id), words::STOPPED.into());
    }

    fn resume(&mut self, id: i64, out: &mut Vec<Action>) {
        let resume = match self.phase {
            Phase::Blocked => self.active.take().map(Resume::Motion).or(self.resume.take()),
            _ => self.resume.take(),
        };
        match resume {
            Some(Resume::Motion(a)) => {
                self.say(out, Some(id), words::resuming(&a.motion.label));
                match (self.settings.mode, &a.goal) {
                    // After a stop or a failure the scene may have changed: check again,
                    // and a relaxation needs a new yes. A pause keeps the motion as agreed.
                    (Mode::Bidirectional, Goal::Step(c)) if self.phase != Phase::Paused => {
                        let (c, m) = (*c, self.motion_for(*c));
                        self.start_check(c, m, None, false, out)
                    }
                    _ => self.execute(a.goal, a.motion, a.agreed, out),
                }
            }
            Some(Resume::Step(c)) => self.start_step(c, Some(id), out),
            None => {
                self.phase = Phase::Idle;
                self.hold(out);
                self.say(out, Some(id), words::RESUMED_IDLE.into());
            }
        }
    }

    fn accept(&mut self, id: i64, out: &mut Vec<Action>) {
        let Some(p) = self.proposal.take() else { return };
        self.stats.relaxations_accepted += 1;
        self.say(out, Some(id), words::accepted(&p.motion.label));
        self.execute(Goal::Step(p.cursor), p.motion, true, out);
    }

    fn reject(&mut self, id: i64, out: &mut Vec<Action>) {
        let Some(p) = self.proposal.take() else { return };
        self.stats.proposals_rejected += 1;
        self.retry = Some(p.cursor);
        self.phase = Phase::Idle;
        self.hold(out);
        self.say(out, Some(id), words::REJECTED.into());
    }

    // --- twin and controller --------------------------------------------------------

    fn on_prediction(&mut self, p: PredictionOutcome, out: &mut Vec<Action>) {
        let Some(check) = self.check.take_if(|c| c.check_id == p.check_id) else { return };
        if p.feasible {
            if let Some(id) = check.reply_to {
                self.say(out, Some(id), words::doing(&check.motion.label));
            }
            self.last_reason.clear();
            return self.execute(Goal::Step(check.cursor), check.motion, false, out);
        }
        self.last_reason.clone_from(&p.reason);
        let best: Option<&Alternative> = p.alternatives.first();
        match best {
            Some(alt) => {
                let proposal_id = self.id();
                self.stats.proposals += 1;
                let motion = Motion { speed_scale: alt.speed_scale, relaxed: alt.relaxed.clone(), ..check.motion };
                let text = words::proposal(&p.reason, &alt.explanation, check.after_stall);
                out.push(Action::Say(Utterance {
                    reply_to: check.reply_to,
                    kind: UtteranceKind::Proposal,
                    text: text.clone(),
                    proposal_id: Some(proposal_id),
                }));
                out.push(Action::StartTimer {
                    timer: Timer::Proposal(proposal_id),
                    after_s: self.settings.proposal_timeout_s,
                });
                if check.after_stall {
                    self.active = None;
                    self.hold(out);
                }
                self.proposal = Some(Proposal { proposal_id, cursor: check.cursor, motion, text });
                self.phase = Phase::Propose;
            }
            None => {
                self.stats.failures += 1;
                self.retry = Some(check.cursor);
                self.active = None;
                self.phase = Phase::Idle;
                self.hold(out);
                let text = words::cannot(&p.reason);
                self.say(out, check.reply_to, text);
            }
        }
    }

    fn on_control(&mut self, c: ControlFeedback, out: &mut Vec<Action>) {
        let Some(a) = self.active.as_ref().filter(|a| a.task_id == c.task_id) else { return };
        if !matches!(self.phase, Phase::Execute | Phase::Home) {
            return;
        }
        if let Some(why) = c.rejected {
            return self.motion_refused(&words::refused(&why), out);
        }
        match c.fault {
            Some(Fault::Interrupted(why)) => return self.motion_interrupted(&why, out),
            Some(Fault::Contact(why)) => return self.motion_contact(&why, out),
            None => {}
        }
        if c.reached {
            let goal = a.goal.clone();
            self.active = None;
            match goal {
                Goal::Home => {
                    let started = self.done.iter().chain(&self.skipped).any(|d| *d);
                    if !self.queue.is_empty() {
                        self.after_motion(out);
                    } else if started && self.next_task().is_none() {
                        self.finish_job(out);
                    } else {
                        self.phase = Phase::Idle;
                        self.hold(out);
                        self.say(out, None, words::HOME_READY.into());
                    }
                }
                Goal::Step(cur) => {
                    if cur.step + 1 < self.job.tasks[cur.task].steps.len() {
                        self.start_step(Cursor { task: cur.task, step: cur.step + 1 }, None, out);
                    } else {
                        if !self.done[cur.task] {
                            self.done[cur.task] = true;
                            self.skipped[cur.task] = false;
                            self.stats.tasks_done += 1;
                        }
                        self.after_motion(out);
                    }
                }
            }
            return;
        }
        if c.stalled {
            self.motion_failed(words::STALLED, out);
        }
    }

    /// The controller no longer executes the motion (it or the robot restarted): hold,
    /// then the motion again — after a new check of the step in bidirectional mode (a
    /// relaxation that was agreed needs a new yes), issued anew otherwise.
    fn motion_interrupted(&mut self, reason: &str, out: &mut Vec<Action>) {
        let Some(a) = self.active.take() else { return };
        self.last_reason = reason.to_owned();
        self.hold(out);
        match (self.settings.mode, &a.goal) {
            (Mode::Bidirectional, Goal::Step(c)) => {
                let (c, m) = (*c, self.motion_for(*c));
                self.say(out, None, words::interrupted(reason, &m.label));
                self.start_check(c, m, None, false, out);
            }
            _ => self.execute(a.goal, a.motion, a.agreed, out),
        }
    }

    /// The arm touched something: the motion failed, the task is not done, the robot
    /// waits (in both modes: a contact is never silent).
    fn motion_contact(&mut self, reason: &str, out: &mut Vec<Action>) {
        let Some(a) = self.active.clone() else { return };
        self.stats.failures += 1;
        self.last_reason = reason.to_owned();
        self.phase = Phase::Blocked;
        self.hold(out);
        self.say(out, None, words::contact(reason, &a.motion.label));
    }

    /// The controller refused the motion: checking it again would not help.
    fn motion_refused(&mut self, reason: &str, out: &mut Vec<Action>) {
        let Some(a) = self.active.take() else { return };
        self.stats.failures += 1;
        self.last_reason = reason.to_owned();
        match (self.settings.mode, &a.goal) {
            (Mode::Bidirectional, Goal::Step(c)) => {
                self.retry = Some(*c);
                self.phase = Phase::Idle;
                self.hold(out);
                self.say(out, None, words::cannot(reason));
            }
            (Mode::Bidirectional, Goal::Home) => {
                self.active = Some(a);
                self.phase = Phase::Blocked;
                self.hold(out);
                self.say(out, None, words::blocked(reason));
            }
            (Mode::OneWay, _) => {
                self.active = Some(a);
                self.phase = Phase::Blocked;
                self.hold(out);
            }
        }
    }

    /// The motion in force failed (stalled or timed out).
    fn motion_failed(&mut self, reason: &str, out: &mut Vec<Action>) {
        let Some(a) = self.active.clone() else { return };
        self.stats.failures += 1;
        match (self.settings.mode, &a.goal) {
            (Mode::Bidirectional, Goal::Step(c)) if !a.agreed => {
                // Ask the twin from where the arm is now; a proposal follows if it can help.
                let (c, m) = (*c, a.motion.clone());
                self.last_reason = reason.to_owned();
                self.start_check(c, m, None, true, out);
            }
            (Mode::Bidirectional, _) => {
                self.last_reason = reason.to_owned();
                self.phase = Phase::Blocked;
                self.hold(out);
                self.say(out, None, words::blocked(reason));
            }
            // One-way: the robot stops and says nothing.
            (Mode::OneWay, _) => {
                self.phase = Phase::Blocked;
                self.hold(out);
            }
        }
    }

    fn on_timeout(&mut self, t: Timer, out: &mut Vec<Action>) {
        match t {
            Timer::Check(id) => {
                if self.phase == Phase::Check && self.check.as_ref().is_some_and(|c| c.check_id == id) {
                    let text = words::CHECK_TIMEOUT;
                    let c = self.check.take();
                    self.last_reason = text.to_owned();
                    self.stats.failures += 1;
                    self.retry = c.as_ref().map(|c| c.cursor);
                    self.active = None;
                    self.phase = Phase::Idle;
                    self.hold(out);
                    self.say(out, c.and_then(|c| c.reply_to), text.to_owned());
                }
            }
            Timer::Proposal(id) => {
                if self.phase == Phase::Propose && self.pending_proposal() == Some(id) {
                    let p = self.proposal.take();
                    self.retry = p.map(|p| p.cursor);
                    self.phase = Phase::Idle;
                    self.hold(out);
                    self.say(out, None, words::WITHDRAWN.into());
                }
            }
            Timer::Motion(id) => {
                if matches!(self.phase, Phase::Execute | Phase::Home)
                    && self.active.as_ref().is_some_and(|a| a.task_id == id)
                {
                    self.motion_failed(words::TOO_LONG, out);
                }
            }
        }
    }
}
