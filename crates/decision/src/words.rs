//! What the robot says. Short sentences: they are spoken, and a spoken turn costs the
//! operator time.

pub const ALREADY_RUNNING: &str = "The job is already running.";
pub const NOT_STARTED: &str = "The job has not started yet. Say: start the job.";
pub const ALREADY_WORKING: &str = "I am already working on it.";
pub const ANSWER_FIRST: &str = "Please answer my question first: yes or no?";
pub const GOING_HOME: &str = "Going home.";
pub const ON_THE_WAY_HOME: &str = "I am on my way home.";
pub const CANCELLED: &str = "Cancelled.";
pub const STOPPED: &str = "Stopped.";
pub const PAUSED: &str = "Paused. Say resume to go on.";
pub const PAUSED_PROPOSAL: &str = "Paused. I will check again when you say resume.";
pub const ALREADY_PAUSED: &str = "I am already paused. Say resume to go on.";
pub const NOT_MOVING: &str = "I am not moving.";
pub const NOTHING_SAID: &str = "I have not said anything yet.";
pub const NO_WHY_ONE_WAY: &str = "I cannot tell: in one-way mode I do not check what I am asked to do.";
pub const NOTHING_WRONG: &str = "Nothing is wrong.";
pub const NOTHING_TO_ANSWER: &str = "I have not asked you anything, so there is nothing to agree to.";
pub const REJECTED: &str = "All right, I will not do it. Say continue when you want me to try again.";
pub const HOME_READY: &str = "I am home and ready. Say continue to begin.";
pub const RESUMED_IDLE: &str = "There was nothing to resume. I am waiting for your request.";
pub const STALLED: &str = "I am stuck: I make no progress towards the goal.";
pub const TOO_LONG: &str = "This move takes far longer than it should.";
pub const CHECK_TIMEOUT: &str = "I could not check that in time, so I will not do it. Say continue to try again.";
pub const SKIP_WHILE_WORKING: &str = "I am working on it; say stop first if you want me to skip it.";
pub const NOTHING_TO_SKIP: &str = "There is nothing waiting that I could skip.";
pub const WITHDRAWN: &str = "I had no answer, so I will not do it. Say continue to try again.";

pub fn doing(label: &str) -> String {
    format!("OK, I will {label}.")
}

pub fn starting(job: &str, tasks: usize) -> String {
    format!("Starting {job}: {tasks} tasks. First I go home.")
}

pub fn no_such_task(index: usize, tasks: usize) -> String {
    format!("There is no task {}; the job has {tasks}.", index + 1)
}

pub fn queued(what: &str, position: usize) -> String {
    if position == 1 {
        format!("I will do {what} after the current move.")
    } else {
        format!("I will do {what} later; it is number {position} in the queue.")
    }
}

pub fn job_done(done: usize, tasks: usize) -> String {
    format!("The job is finished: {done} of {tasks} tasks done.")
}

pub fn job_done_skipped(done: usize, tasks: usize, skipped: usize) -> String {
    match skipped {
        0 => job_done(done, tasks),
        1 => format!("The job is finished: {done} of {tasks} tasks done, 1 skipped."),
        n => format!("The job is finished: {done} of {tasks} tasks done, {n} skipped."),
    }
}

pub fn already_on(name: &str) -> String {
    format!("I am already on {name}.")
}

pub fn answer_stale(current: &str) -> String {
    if current.is_empty() {
        "That question is no longer open.".into()
    } else {
        format!("That question is no longer open. {current}")
    }
}

pub fn skipping(name: &str) -> String {
    format!("Skipping {name}.")
}

pub fn job_over(job: &str) -> String {
    format!("{job} is finished. Say start the job to run it again.")
}

pub fn speed_range(min: f64) -> String {
    format!("I can move between {:.0} and 100 percent speed.", min * 100.0)
}

pub fn speed_now(speed: f64, old: f64) -> String {
    if (speed - old).abs() < 1e-9 {
        if speed >= 1.0 {
            "I am already at full speed.".into()
        } else {
            format!("I stay at {:.0} percent speed.", speed * 100.0)
        }
    } else {
        format!("Speed {:.0} percent.", speed * 100.0)
    }
}

pub fn keep_agreed_speed(asked: f64, agreed: f64) -> String {
    format!(
        "For this move I keep {:.0} percent, as we agreed; after it I go {:.0} percent.",
        agreed * 100.0,
        asked * 100.0
    )
}

pub fn resuming(label: &str) -> String {
    format!("Resuming: {label}.")
}

pub fn accepted(label: &str) -> String {
    format!("OK, I will {label} that way.")
}

pub fn proposal(reason: &str, explanation: &str, after_stall: bool) -> String {
    let head = if after_stall { "I had to stop. " } else { "" };
    if reason.is_empty() { format!("{head}{explanation}") } else { format!("{head}{reason} {explanation}") }
}

pub fn cannot(reason: &str) -> String {
    let reason = if reason.is_empty() { "I cannot do that." } else { reason };
    format!("{reason} I will wait; say continue when the way is clear.")
}

pub fn refused(why: &str) -> String {
    format!("The controller refused the move: {why}.")
}

pub fn blocked(reason: &str) -> String {
    format!("{reason} I stopped and I am waiting; say resume to try again.")
}

pub fn help(tasks: usize) -> String {
    format!(
        "You can say: start the job, continue, do task one to {tasks}, go home, slower, faster, \
         stop, pause, resume, skip, repeat, what are you doing, or why. When I propose something, answer yes or no."
    )
}

pub fn not_understood(text: &str) -> String {
    if text.trim().is_empty() {
        "I did not understand that. Say help to hear what I can do.".into()
    } else {
        format!("I did not understand \"{}\". Say help to hear what I can do.", text.trim())
    }
}

pub fn interrupted(reason: &str, label: &str) -> String {
    format!("{reason} I am holding, and I will check how to {label} again before I move.")
}

pub fn contact(reason: &str, label: &str) -> String {
    format!("{reason} I stopped; {label} is not done. Say resume to try again, or skip to give it up.")
}
