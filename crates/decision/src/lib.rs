//! The decision layer of the paper (sec. V): a pure state machine.
//!
//! [`Machine::handle`] takes one [`Event`] — an operator request, a prediction outcome,
//! control feedback or a timer — and returns the [`Action`]s that follow: words to say,
//! motions for the controller, checks for the twin, timers to start. The machine owns
//! the job's progress, the queue of operator requests, the pending proposal and the
//! operator's speed preference; it knows nothing of LCM, JSON, clocks or threads. The
//! node at its edge (`hrc-cell`) converts wire messages into events and actions into
//! messages, and runs the timers.
//!
//! ```text
//! Start ─start job─▶ Home ─reached─▶ Idle ─continue / do task─▶ Check ─feasible─▶ Execute
//!                                     ▲                           │ infeasible        │ reached:
//!                                     │                           ▼                   │ queue, next
//!                                     └──────── no ─────────── Propose ─yes─▶ Execute │ task, or
//!                                                                                     ▼ Job end
//! Stop, pause and resume are accepted in every phase; one-way mode skips Check and
//! Propose: a blocked task leaves the robot in Blocked without a word.
//! ```
//!
//! Every operator request gets exactly one reply ([`Utterance::reply_to`]); a request
//! that starts a check is answered when the check ends.
//!
//! Modules: `machine` (the transition function, [`Machine`]) and `words` (what the robot
//! says, short sentences because they are spoken); the events, actions and settings are
//! defined here.

mod machine;
mod words;

pub use machine::Machine;

/// How the robot treats a request (the paper's comparison).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Mode {
    /// Execute blindly; on failure stop and say nothing.
    OneWay,
    /// Check every motion in the twin first; explain and propose when it cannot be done.
    Bidirectional,
}

/// The phase of the job (the states of the paper's flowchart).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Phase {
    /// Nothing has happened yet.
    Start,
    /// Moving to the home position.
    Home,
    /// Waiting for a request.
    Idle,
    /// A motion is being simulated in the twin.
    Check,
    /// An alternative was proposed; waiting for yes or no.
    Propose,
    /// A motion is being executed.
    Execute,
    /// Holding position until resume.
    Paused,
    /// Stopped by the operator (zero velocity).
    Stopped,
    /// A motion failed and the robot waits (one-way mode, or home blocked).
    Blocked,
    /// Every task of the job is done.
    JobEnd,
}

impl Phase {
    /// Every phase, in declaration order.
    pub const ALL: [Phase; 10] = [
        Phase::Start,
        Phase::Home,
        Phase::Idle,
        Phase::Check,
        Phase::Propose,
        Phase::Execute,
        Phase::Paused,
        Phase::Stopped,
        Phase::Blocked,
        Phase::JobEnd,
    ];
}

/// What the operator asked, after the communication layer understood it.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Start (or restart) the job: go home, then wait.
    StartJob,
    /// Do the job's task with this index (0-based).
    DoTask(usize),
    /// Go on with the job: the next task, or retry the one that could not be done.
    Continue,
    /// Move to the home position.
    GoHome,
    /// Move slower.
    Slower,
    /// Move faster.
    Faster,
    /// Move at this fraction of the joint speed limits.
    SetSpeed(f64),
    /// Stop now (zero velocity).
    Stop,
    /// Hold position until resume.
    Pause,
    /// Go on after pause, stop or a blocked motion.
    Resume,
    /// Give up the task that could not be done and go on with the next one.
    Skip,
    /// Say the last sentence again.
    Repeat,
    /// What are you doing?
    Status,
    /// Why (did the last thing fail)?
    Why,
    /// Yes (accepts a proposal). With the id of the proposal the operator heard, a yes
    /// to a question that is no longer open is refused.
    Yes(Option<i64>),
    /// No (rejects a proposal), with the proposal's id when known.
    No(Option<i64>),
    /// Cancel: rejects a proposal or a check in flight, otherwise stops.
    Cancel,
    /// What can I say?
    Help,
    /// Something the communication layer could not map; the text is echoed back.
    NotUnderstood(String),
}

/// A named limit with the value in force (`"clearance:turtlebot"`, m).
#[derive(Debug, Clone, PartialEq)]
pub struct Limit {
    /// The limit's name as the controller knows it.
    pub name: String,
    /// Value, in the limit's unit.
    pub value: f64,
}

/// A motion of the tool to a goal, as sent to the controller and to the twin.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Short description ("place part 2 at P2").
    pub label: String,
    /// Tool goal, world frame, m.
    pub goal_world_m: [f64; 3],
    /// Reached within this distance, m.
    pub tolerance_m: f64,
    /// Fraction of the joint speed limits, (0, 1].
    pub speed_scale: f64,
    /// Relaxed limits the operator agreed to (empty: every limit nominal).
    pub relaxed: Vec<Limit>,
    /// The home motion (sent with the home task kind).
    pub home: bool,
}

/// A verified alternative from the twin.
#[derive(Debug, Clone, PartialEq)]
pub struct Alternative {
    /// Speed scale of the alternative.
    pub speed_scale: f64,
    /// The relaxed limits (only the ones that differ from nominal).
    pub relaxed: Vec<Limit>,
    /// Predicted time to the goal, s.
    pub time_to_goal_s: Option<f64>,
    /// One sentence that proposes it ("I can do it if … Shall I?").
    pub explanation: String,
}

/// The twin's verdict on a check.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionOutcome {
    /// The check answered.
    pub check_id: i64,
    /// The motion can be done as asked.
    pub feasible: bool,
    /// Why not, one sentence (empty when feasible).
    pub reason: String,
    /// Predicted time to the goal, s.
    pub time_to_goal_s: Option<f64>,
    /// Verified alternatives, best first (only feasible ones).
    pub alternatives: Vec<Alternative>,
}

/// What the controller reports about the task in force.
#[derive(Debug, Clone, PartialEq)]
pub struct ControlFeedback {
    /// The task the report is about.
    pub task_id: i64,
    /// The tool is within tolerance of the goal.
    pub reached: bool,
    /// No progress for the configured stall time.
    pub stalled: bool,
    /// The controller refused the task, with its reason.
    pub rejected: Option<String>,
    /// The motion ended without reaching its goal for a reason outside the task.
    pub fault: Option<Fault>,
}

impl ControlFeedback {
    /// The motion of `task_id` ended by `fault`.
    pub fn fault(task_id: i64, fault: Fault) -> ControlFeedback {
        ControlFeedback { task_id, reached: false, stalled: false, rejected: None, fault: Some(fault) }
    }

    /// The controller refused the task `task_id`, for `why`.
    pub fn rejected(task_id: i64, why: String) -> ControlFeedback {
        ControlFeedback { task_id, reached: false, stalled: false, rejected: Some(why), fault: None }
    }
}

/// Why a motion in force ended without reaching its goal, beyond a stall or a refusal.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The controller no longer executes the task (it restarted, or the robot did), and
    /// holds: the motion goes on only when it is issued again, after a new check in
    /// bidirectional mode. The sentence says what happened.
    Interrupted(String),
    /// The arm touched something and stopped (the simulated robot's contact, or a real
    /// robot's protective stop): the task is not done. The sentence says what.
    Contact(String),
}

/// A timer the machine asked for; it comes back as [`Event::Timeout`]. Timers carry the
/// id they guard, so a late one is recognised and ignored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Timer {
    /// The check with this id took too long.
    Check(i64),
    /// The proposal with this id was not answered.
    Proposal(i64),
    /// The motion (task id) took too long.
    Motion(i64),
}

/// One input of the machine (a closed set).
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    /// An operator request with its id (the reply carries it).
    Request {
        /// Request id.
        id: i64,
        /// What was asked.
        command: Command,
    },
    /// A check ended.
    Predicted(PredictionOutcome),
    /// The controller's view of the task in force.
    Control(ControlFeedback),
    /// A timer ran out.
    Timeout(Timer),
}

/// What kind of speech an utterance is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum UtteranceKind {
    /// The answer to a request.
    Reply,
    /// A proposal: the robot waits for yes or no.
    Proposal,
    /// Robot-initiated speech.
    Announcement,
}

/// Words the robot says.
#[derive(Debug, Clone, PartialEq)]
pub struct Utterance {
    /// The request answered (`None`: robot-initiated).
    pub reply_to: Option<i64>,
    /// Reply, proposal or announcement.
    pub kind: UtteranceKind,
    /// The sentence(s).
    pub text: String,
    /// The proposal a yes or no resolves.
    pub proposal_id: Option<i64>,
}

/// One output of the machine.
#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Say something.
    Say(Utterance),
    /// Make this the controller's task.
    Move {
        /// Unique task id.
        task_id: i64,
        /// The motion.
        motion: Motion,
    },
    /// Hold position with every barrier active.
    Hold {
        /// Unique task id.
        task_id: i64,
    },
    /// Stop: zero velocity now.
    Stop {
        /// Unique task id.
        task_id: i64,
    },
    /// Simulate the motion in the twin.
    Check {
        /// Echoed in the outcome.
        check_id: i64,
        /// The motion as asked.
        motion: Motion,
        /// Search relaxed alternatives when infeasible.
        allow_relaxation: bool,
    },
    /// Start a timer.
    StartTimer {
        /// Which.
        timer: Timer,
        /// After this long, s.
        after_s: f64,
    },
}

/// One motion of a job task.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Short description ("pick part 1").
    pub label: String,
    /// Tool goal, world frame, m.
    pub goal_world_m: [f64; 3],
}

/// One task of a job (a pick and a place).
#[derive(Debug, Clone, PartialEq)]
pub struct JobTask {
    /// Name used in speech ("part 1").
    pub name: String,
    /// Its motions, in order.
    pub steps: Vec<Step>,
}

/// An ordered list of tasks.
#[derive(Debug, Clone, PartialEq)]
pub struct Job {
    /// The job's name.
    pub name: String,
    /// The tasks, in order.
    pub tasks: Vec<JobTask>,
}

/// How the machine behaves; every value is given by the caller.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// One-way or bidirectional.
    pub mode: Mode,
    /// Tool position of the home configuration, world frame, m.
    pub home_world_m: [f64; 3],
    /// Goal tolerance of every motion, m.
    pub tolerance_m: f64,
    /// The slowest speed scale the controller accepts.
    pub speed_min: f64,
    /// Change of the speed scale per "slower" or "faster".
    pub speed_step: f64,
    /// A check not answered within this time counts as failed, s.
    pub check_timeout_s: f64,
    /// A proposal not answered within this time is withdrawn, s.
    pub proposal_timeout_s: f64,
    /// A motion not finished within this time counts as stalled, s.
    pub motion_timeout_s: f64,
}

/// A job or settings the machine cannot run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SetupError {
    /// A setting that must be a positive number is not.
    #[error("{setting} must be positive, got {value}")]
    NotPositive {
        /// The setting (`tolerance_m`, `speed_step`, a timeout).
        setting: &'static str,
        /// Its value.
        value: f64,
    },
    /// `speed_min` is not in (0, 1].
    #[error("speed_min must be in (0, 1], got {value}")]
    SpeedMin {
        /// Its value.
        value: f64,
    },
    /// A coordinate of the home position is NaN or infinite.
    #[error("the home position is not finite")]
    HomeNotFinite {
        /// The home position, world frame, m.
        home_world_m: [f64; 3],
    },
    /// The job has no tasks.
    #[error("job {job:?} has no tasks")]
    NoTasks {
        /// The job.
        job: String,
    },
    /// A task has no steps.
    #[error("task {task:?} has no steps")]
    NoSteps {
        /// The task.
        task: String,
    },
    /// A step's goal has a NaN or infinite coordinate.
    #[error("step {step:?} of task {task:?} has a non-finite goal")]
    GoalNotFinite {
        /// The task.
        task: String,
        /// The step's label.
        step: String,
        /// The goal, world frame, m.
        goal_world_m: [f64; 3],
    },
}

impl Settings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), SetupError> {
        let pos = |setting: &'static str, value: f64| {
            if value.is_finite() && value > 0.0 { Ok(()) } else { Err(SetupError::NotPositive { setting, value }) }
        };
        pos("tolerance_m", self.tolerance_m)?;
        pos("speed_step", self.speed_step)?;
        pos("check_timeout_s", self.check_timeout_s)?;
        pos("proposal_timeout_s", self.proposal_timeout_s)?;
        pos("motion_timeout_s", self.motion_timeout_s)?;
        if !(self.speed_min.is_finite() && self.speed_min > 0.0 && self.speed_min <= 1.0) {
            return Err(SetupError::SpeedMin { value: self.speed_min });
        }
        if !self.home_world_m.iter().all(|v| v.is_finite()) {
            return Err(SetupError::HomeNotFinite { home_world_m: self.home_world_m });
        }
        Ok(())
    }
}

impl Job {
    /// Checks that the job has tasks, every task has steps and every goal is finite.
    pub fn validate(&self) -> Result<(), SetupError> {
        if self.tasks.is_empty() {
            return Err(SetupError::NoTasks { job: self.name.clone() });
        }
        for t in &self.tasks {
            if t.steps.is_empty() {
                return Err(SetupError::NoSteps { task: t.name.clone() });
            }
            for s in &t.steps {
                if !s.goal_world_m.iter().all(|v| v.is_finite()) {
                    return Err(SetupError::GoalNotFinite {
                        task: t.name.clone(),
                        step: s.label.clone(),
                        goal_world_m: s.goal_world_m,
                    });
                }
            }
        }
        Ok(())
    }
}

/// Counters of a run, for the job summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Stats {
    /// Job tasks completed.
    pub tasks_done: u32,
    /// Checks sent to the twin.
    pub checks: u32,
    /// Proposals made.
    pub proposals: u32,
    /// Proposals accepted (relaxations agreed).
    pub relaxations_accepted: u32,
    /// Proposals rejected.
    pub proposals_rejected: u32,
    /// Motions that failed (stalled, timed out or refused).
    pub failures: u32,
    /// Tasks the operator gave up.
    pub tasks_skipped: u32,
}

/// The parts of [`View`] that are numbers: a change in them is a change of state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// The phase.
    pub phase: Phase,
    /// Index of the current task (None: none).
    pub task_index: Option<usize>,
    /// Requests queued.
    pub queued: usize,
    /// The controller's task in force (0: none).
    pub active_task_id: i64,
    /// The proposal waiting for an answer (0: none).
    pub pending_proposal_id: i64,
}

/// What the machine shows of itself (the decision state message).
#[derive(Debug, Clone, PartialEq)]
pub struct View {
    /// The phase.
    pub phase: Phase,
    /// The mode.
    pub mode: Mode,
    /// The job's name.
    pub job: String,
    /// Index of the current task (None: none).
    pub task_index: Option<usize>,
    /// Tasks in the job.
    pub num_tasks: usize,
    /// Requests queued.
    pub queued: usize,
    /// The controller's task in force (0: none).
    pub active_task_id: i64,
    /// The proposal waiting for an answer (0: none).
    pub pending_proposal_id: i64,
    /// One sentence.
    pub detail: String,
}
