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
use hrc_msgs::{channels, hrc};
use serde_json::Value;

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
            eprintln!("[{t_s:6.1} s] {tag}: {text}");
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
    pub async fn say(&mut self, intent: Option<(&str, &[(&str, &str)])>) -> Result<(u16, String, bool), String> {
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
            Some(s) => s.headers(&body)?,
            None => Vec::new(),
        };
        let (status, bytes) =
            hrc_comms::client::post(self.endpoint, "/", &headers, body, Duration::from_secs(10)).await?;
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

/// Runs the job: opens the skill, starts the job, says continue whenever the robot waits
/// in Idle, answers proposals, and in one-way mode gives up the task ("skip this task")
/// when the robot stopped without a word for longer than its patience. Returns at the job end, at `stop`, or at the
/// timeout.
pub async fn run_operator(
    voice: &mut Voice,
    lcm: &Lcm,
    script: &OperatorScript,
    transcript: &Transcript,
    stop: &AtomicBool,
) -> Result<OperatorResult, String> {
    let started = Instant::now();
    let utterances = lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 256).map_err(|e| e.to_string())?;
    let states = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 256).map_err(|e| e.to_string())?;
    let mut result =
        OperatorResult { job_ended: false, accepted: 0, rejected: 0, given_up: 0, http_ms: Vec::new(), elapsed_s: 0.0 };
    let talk = async |voice: &mut Voice, result: &mut OperatorResult, intent: &str, slots: &[(&str, &str)]| {
        transcript.push(Who::Operator, &spoken(intent, slots));
        let t0 = Instant::now();
        let (status, text, _open) = voice.say(Some((intent, slots))).await?;
        result.http_ms.push(t0.elapsed().as_secs_f64() * 1e3);
        if status != 200 {
            return Err(format!("the endpoint answered {status}: {text}"));
        }
        transcript.push(Who::Robot, &text);
        Ok::<(), String>(())
    };
    let t0 = Instant::now();
    let (status, text, _) = voice.say(None).await?;
    result.http_ms.push(t0.elapsed().as_secs_f64() * 1e3);
    if status != 200 {
        return Err(format!("the endpoint refused the launch request ({status}): {text}"));
    }
    transcript.push(Who::Operator, "open the robot");
    transcript.push(Who::Robot, &text);
    talk(voice, &mut result, names::START_JOB, &[]).await?;
    let reaction = Duration::from_secs_f64(script.reaction_s.max(0.0));
    let mut phase = -1i8;
    let mut since = Instant::now();
    let mut acted_in_phase = false;
    let mut proposal = 0i64;

    let deadline = started + Duration::from_secs_f64(script.timeout_s);
    while !stop.load(Ordering::Relaxed) && Instant::now() < deadline {
        while let Some(Ok(u)) = utterances.try_recv() {
            if hrc_comms::sinks::is_robot_initiated(&u.msg) {
                transcript.push(Who::Robot, &u.msg.text);
            }
        }
        while let Some(Ok(s)) = states.try_recv() {
            let s = s.msg;
            if s.state != phase || s.pending_proposal_id != proposal {
                phase = s.state;
                proposal = s.pending_proposal_id;
                since = Instant::now();
                acted_in_phase = false;
            }
        }
        let waited = since.elapsed();
        match phase {
            hrc::DecisionState::STATE_JOB_END => {
                result.job_ended = true;
                break;
            }
            hrc::DecisionState::STATE_IDLE if !acted_in_phase && waited >= reaction => {
                acted_in_phase = true;
                talk(voice, &mut result, names::CONTINUE, &[]).await?;
            }
            hrc::DecisionState::STATE_PROPOSE if !acted_in_phase && waited >= reaction => {
                acted_in_phase = true;
                if script.accept {
                    result.accepted += 1;
                    talk(voice, &mut result, names::YES, &[]).await?;
                } else {
                    result.rejected += 1;
                    talk(voice, &mut result, names::NO, &[]).await?;
                }
            }
            hrc::DecisionState::STATE_BLOCKED
                if !acted_in_phase && waited >= Duration::from_secs_f64(script.patience_s) =>
            {
                acted_in_phase = true;
                result.given_up += 1;
                talk(voice, &mut result, names::SKIP, &[]).await?;
            }
            _ => {}
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    result.elapsed_s = started.elapsed().as_secs_f64();
    Ok(result)
}
