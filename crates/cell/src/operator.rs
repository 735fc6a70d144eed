//! A simulated operator that runs a job by talking to the voice endpoint over HTTP,
//! exactly as an Echo would (signed Alexa request envelopes), and answers the robot's
//! proposals. It hears the robot's own announcements on the bus (what the speech sinks
//! speak) and watches the decision state to know when it is its turn.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hrc_bus::Lcm;
use hrc_comms::alexa;
use hrc_comms::intents::names;
use hrc_comms::signer::LocalSigner;
use hrc_decision::Phase;
use hrc_msgs::{channels, hrc};
use serde_json::Value;

/// Why the scripted operator could not talk to the endpoint.
#[derive(Debug)]
#[non_exhaustive]
pub enum OperatorError {
    /// A request could not be signed.
    Sign(hrc_comms::signer::SignerError),
    /// A request got no answer.
    Http(hrc_comms::client::ClientError),
    /// The operator could not subscribe to the robot's speech or the decision state.
    Bus(hrc_bus::BusError),
    /// The endpoint refused the launch request.
    LaunchRefused {
        /// The HTTP status.
        status: u16,
        /// The answer's error text.
        text: String,
    },
    /// The endpoint answered a request with a status other than 200.
    Refused {
        /// The HTTP status.
        status: u16,
        /// The answer's error text.
        text: String,
    },
}

impl std::fmt::Display for OperatorError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            OperatorError::Sign(e) => write!(f, "{e}"),
            OperatorError::Http(e) => write!(f, "{e}"),
            OperatorError::Bus(e) => write!(f, "{e}"),
            OperatorError::LaunchRefused { status, text } => {
                write!(f, "the endpoint refused the launch request ({status}): {text}")
            }
            OperatorError::Refused { status, text } => write!(f, "the endpoint answered {status}: {text}"),
        }
    }
}

impl std::error::Error for OperatorError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            OperatorError::Sign(e) => Some(e),
            OperatorError::Http(e) => Some(e),
            OperatorError::Bus(e) => Some(e),
            OperatorError::LaunchRefused { .. } | OperatorError::Refused { .. } => None,
        }
    }
}

/// Who said something.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Who {
    /// The operator.
    Operator,
    /// The robot.
    Robot,
    /// A scene change.
    Scene,
}

/// One line of the dialog transcript.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Seconds since the run started (wall clock).
    pub t_s: f64,
    /// Speaker.
    pub who: Who,
    /// What was said.
    pub text: String,
}

/// The transcript, printed as it grows.
#[derive(Debug)]
pub struct Transcript {
    start: Instant,
    lines: Mutex<Vec<Line>>,
    echo: bool,
}

impl Transcript {
    /// An empty transcript; with `echo` every line is printed to standard error.
    pub fn new(echo: bool) -> Transcript {
        Transcript { start: Instant::now(), lines: Mutex::new(Vec::new()), echo }
    }

    /// Adds a line.
    pub fn push(&self, who: Who, text: &str) {
        let t_s = self.start.elapsed().as_secs_f64();
        if self.echo {
            let tag = match who {
                Who::Operator => "operator",
                Who::Robot => "robot   ",
                Who::Scene => "scene   ",
            };
            tracing::info!("[{t_s:6.1} s] {tag}: {text}");
        }
        self.lines.lock().unwrap_or_else(PoisonError::into_inner).push(Line { t_s, who, text: text.to_owned() });
    }

    /// The lines so far.
    pub fn lines(&self) -> Vec<Line> {
        self.lines.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }
}

/// How the simulated operator behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorScript {
    /// Time between hearing a question and answering, s.
    pub reaction_s: f64,
    /// Answer proposals with yes (else no).
    pub accept: bool,
    /// One-way mode: how long the operator waits at a robot that stopped before giving
    /// up on the task and asking for the next one, s.
    pub patience_s: f64,
    /// Continues that leave the robot waiting on the same task (refused, or a stop
    /// without motion) before the operator gives the task up.
    pub refusals_before_skip: u32,
    /// Give up after this long, s.
    pub timeout_s: f64,
}

/// What the operator saw.
#[derive(Debug, Clone, PartialEq)]
pub struct OperatorResult {
    /// The decision layer reached the job end.
    pub job_ended: bool,
    /// Proposals answered yes.
    pub accepted: u32,
    /// Proposals answered no.
    pub rejected: u32,
    /// Tasks given up (one-way).
    pub given_up: u32,
    /// Round-trip times of the HTTP requests, ms.
    pub http_ms: Vec<f64>,
    /// Wall time, s.
    pub elapsed_s: f64,
}

/// The operator's voice: signed requests to the endpoint.
#[derive(Debug)]
pub struct Voice {
    endpoint: SocketAddr,
    signer: Option<Arc<LocalSigner>>,
    skill_id: String,
    session: String,
    n: u64,
}

impl Voice {
    /// Talks to `endpoint`; requests are signed when a signer is given.
    pub fn new(endpoint: SocketAddr, signer: Option<Arc<LocalSigner>>) -> Voice {
        let skill_id =
            signer.as_ref().map_or_else(|| "amzn1.ask.skill.hrc-scripted".to_owned(), |s| s.skill_id().into());
        Voice { endpoint, signer, skill_id, session: "amzn1.echo-api.session.hrc-scripted".into(), n: 0 }
    }

    /// Sends one request (`None`: LaunchRequest) and returns the status, the spoken
    /// answer and whether the session stays open.
    pub async fn say(&mut self, intent: Option<(&str, &[(&str, &str)])>) -> Result<(u16, String, bool), OperatorError> {
        self.n += 1;
        let now = hrc_bus::now_utime() / 1_000_000;
        let env = alexa::request_envelope(
            &self.skill_id,
            &self.session,
            &format!("amzn1.echo-api.request.hrc-{}", self.n),
            &alexa::iso8601(now),
            intent,
        );
        let body = env.to_string().into_bytes();
        let headers = match &self.signer {
            Some(s) => s.headers(&body).map_err(OperatorError::Sign)?,
            None => Vec::new(),
        };
        let (status, bytes) = hrc_comms::client::post(self.endpoint, "/", &headers, body, Duration::from_secs(10))
            .await
            .map_err(OperatorError::Http)?;
        let v: Value = serde_json::from_slice(&bytes).unwrap_or(Value::Null);
        let text = v.pointer("/response/outputSpeech/text").and_then(Value::as_str).unwrap_or_default().to_owned();
        let open = v.pointer("/response/shouldEndSession").and_then(Value::as_bool) == Some(false);
        let text = if status == 200 { text } else { v.get("error").and_then(Value::as_str).unwrap_or("?").to_owned() };
        Ok((status, text, open))
    }
}

/// What the operator says for an intent (for transcripts and speech durations).
pub fn spoken(intent: &str, slots: &[(&str, &str)]) -> String {
    match intent {
        names::START_JOB => "start the job".into(),
        names::CONTINUE => "continue".into(),
        names::YES => "yes".into(),
        names::NO => "no".into(),
        names::DO_TASK => format!("do task {}", slots.first().map_or("?", |s| s.1)),
        names::SKIP => "skip this task".into(),
        other => other.to_owned(),
    }
}

/// What the simulated operator does when, shared by the real-time operator and the
/// experiment's conductor (which run on different clocks): it says continue when the
/// robot waits in Idle, answers a proposal, gives a task up ("skip this task") when the
/// robot stopped without a word for longer than its patience or refused the task
/// `refusals_before_skip` times, and otherwise waits. Times are seconds on the caller's
/// clock.
#[derive(Debug, Clone, Default)]
pub struct Policy {
    key: Option<(Phase, i64)>,
    since_s: f64,
    acted: bool,
    task: Option<usize>,
    continues_without_motion: u32,
}

impl Policy {
    /// A policy that has seen nothing yet.
    pub fn new() -> Policy {
        Policy::default()
    }

    /// The decision layer is in `phase` (with pending proposal `proposal_id`, 0 for none)
    /// on job task `task` at `t_s`.
    pub fn observe(&mut self, phase: Phase, proposal_id: i64, task: Option<usize>, t_s: f64) {
        if task != self.task {
            self.task = task;
            self.continues_without_motion = 0;
        }
        if phase == Phase::Execute {
            self.continues_without_motion = 0;
        }
        if self.key != Some((phase, proposal_id)) {
            self.key = Some((phase, proposal_id));
            self.since_s = t_s;
            self.acted = false;
        }
    }

    /// The robot answered what the operator said, at `t_s`; if nothing visible changed
    /// (a refused continue leaves the robot in Idle), the operator may speak again.
    pub fn answered(&mut self, phase: Phase, proposal_id: i64, task: Option<usize>, t_s: f64) {
        let unchanged = self.key == Some((phase, proposal_id)) && task == self.task;
        self.observe(phase, proposal_id, task, t_s);
        if unchanged {
            self.since_s = t_s;
            self.acted = false;
        }
    }

    /// What the operator says at `t_s`, if anything. It reacts `reaction_s` after the
    /// later of the phase's start and `quiet_since_s` (when the robot stopped speaking).
    pub fn decide(&mut self, script: &OperatorScript, t_s: f64, quiet_since_s: f64) -> Option<&'static str> {
        let (phase, _) = self.key?;
        if self.acted {
            return None;
        }
        let ready = t_s >= self.since_s.max(quiet_since_s) + script.reaction_s;
        let intent = match phase {
            Phase::Idle if ready && self.continues_without_motion >= script.refusals_before_skip => names::SKIP,
            Phase::Idle if ready => {
                self.continues_without_motion += 1;
                names::CONTINUE
            }
            Phase::Propose if ready && script.accept => names::YES,
            Phase::Propose if ready => names::NO,
            Phase::Blocked if t_s >= self.since_s + script.patience_s => names::SKIP,
            _ => return None,
        };
        self.acted = true;
        Some(intent)
    }
}

/// Runs the job: opens the skill, starts the job and then talks as [`Policy`] says.
/// Returns at the job end, at `stop`, or at the timeout.
pub async fn run_operator(
    voice: &mut Voice,
    lcm: &Lcm,
    script: &OperatorScript,
    transcript: &Transcript,
    stop: &AtomicBool,
) -> Result<OperatorResult, OperatorError> {
    let started = Instant::now();
    let utterances =
        lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 256).map_err(OperatorError::Bus)?;
    let states = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 256).map_err(OperatorError::Bus)?;
    let mut result =
        OperatorResult { job_ended: false, accepted: 0, rejected: 0, given_up: 0, http_ms: Vec::new(), elapsed_s: 0.0 };
    let talk = async |voice: &mut Voice, result: &mut OperatorResult, intent: &str, slots: &[(&str, &str)]| {
        transcript.push(Who::Operator, &spoken(intent, slots));
        let t0 = Instant::now();
        let (status, text, _open) = voice.say(Some((intent, slots))).await?;
        result.http_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if status != 200 {
            return Err(OperatorError::Refused { status, text });
        }
        transcript.push(Who::Robot, &text);
        Ok::<(), OperatorError>(())
    };
    let t0 = Instant::now();
    let (status, text, _) = voice.say(None).await?;
    result.http_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    if status != 200 {
        return Err(OperatorError::LaunchRefused { status, text });
    }
    transcript.push(Who::Operator, "open the robot");
    transcript.push(Who::Robot, &text);
    talk(voice, &mut result, names::START_JOB, &[]).await?;
    let mut policy = Policy::new();
    // The last decision state seen: phase, pending proposal, task.
    let mut seen: Option<(Phase, i64, Option<usize>)> = None;
    let deadline = started + Duration::from_secs_f64(script.timeout_s);
    let clock = || started.elapsed().as_secs_f64();
    // Every decision state that arrived, in order, to the policy; the newest kept.
    let drain = |policy: &mut Policy, seen: &mut Option<(Phase, i64, Option<usize>)>| {
        while let Some(Ok(s)) = states.try_recv() {
            if let Some(phase) = crate::decision_node::phase_from_code(s.msg.state) {
                let task = usize::try_from(s.msg.task_index).ok();
                *seen = Some((phase, s.msg.pending_proposal_id, task));
                policy.observe(phase, s.msg.pending_proposal_id, task, clock());
            }
        }
    };
    while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
        while let Some(Ok(u)) = utterances.try_recv() {
            if hrc_comms::sinks::is_robot_initiated(&u.msg) {
                transcript.push(Who::Robot, &u.msg.text);
            }
        }
        drain(&mut policy, &mut seen);
        if seen.is_some_and(|(p, _, _)| p == Phase::JobEnd) {
            result.job_ended = true;
            break;
        }
        if let Some(intent) = policy.decide(script, clock(), 0.0) {
            match intent {
                names::YES => result.accepted += 1,
                names::NO => result.rejected += 1,
                names::SKIP => result.given_up += 1,
                _ => {}
            }
            talk(voice, &mut result, intent, &[]).await?;
            // What the reply left behind (states published before the reply).
            drain(&mut policy, &mut seen);
            if let Some((phase, proposal, task)) = seen {
                policy.answered(phase, proposal, task, clock());
            }
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    result.elapsed_s = started.elapsed().as_secs_f64();
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::{OperatorError, Voice};
    use std::error::Error;

    #[test]
    fn an_endpoint_that_does_not_answer_is_an_http_error_with_its_source() {
        // A port bound and not listening, held for the whole test: a port freed at once can be taken
        // by another test's server before the connection is tried.
        let reserved = tokio::net::TcpSocket::new_v4().expect("socket");
        reserved.bind("127.0.0.1:0".parse().expect("addr")).expect("bind");
        let addr = reserved.local_addr().expect("addr");
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        let e = rt.block_on(Voice::new(addr, None).say(None)).expect_err("refused");
        assert!(matches!(e, OperatorError::Http(_)), "{e:?}");
        let http = e.source().expect("the client's error is the source");
        assert!(http.source().is_some_and(|os| os.downcast_ref::<std::io::Error>().is_some()), "{http:?}");
        assert!(e.to_string().starts_with(&format!("connect {addr}: ")), "{e}");
    }
}
