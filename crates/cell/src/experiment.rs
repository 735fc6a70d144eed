//! The paper's comparative experiment on simulated time: one run of the job per
//! participant and mode, through the whole architecture — signed Alexa requests over
//! HTTP to the voice endpoint, the decision node, the twin's predictions and the live
//! controller on the simulated robot over LCM — with every node on the plant's clock, so
//! that a seed reproduces its run exactly and runs go faster than real time.
//!
//! The run is a composition of the harness: the controller and the twin on the states'
//! clock, the voice node's endpoint, and the simulated robot, whose step hook is the
//! conductor (`Conductor`): after each control period it waits for the controller's
//! status of that step, feeds the decision node (which it owns) with what arrived, waits
//! for the twin when a check is asked, performs the operator's scheduled actions (an HTTP
//! request each, answered before the plant steps again) and moves the TurtleBot when the
//! scenario says so (the job's [`ScenePlan`], with the participant's delay and offset).
//! What the run did is measured from the bus ([`BusObserver`]), as for any other cell. Modelling assumptions (stated in the report): speech takes
//! `words / 2.5` s (150 words per minute) for the robot and the operator; the operator
//! reacts after the robot has finished speaking; a check costs no simulated time.

use std::net::SocketAddr;
use std::sync::{Arc, Mutex, PoisonError, mpsc};
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_bus::auth::Signer;
use hrc_comms::EndpointConfig;
use hrc_comms::intents::names;
use hrc_comms::signer::LocalSigner;
use hrc_config::{CellConfig, Clock, Seeded, SolverChoice};
use hrc_decision::{Mode, Phase};
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeKind, Shutdown};
use hrc_sim::{Pace, ScenePlan};
use hrc_twin::{Plant, PlantConfig, RobotDynamics, Scene};

use crate::DecisionNode;
use crate::cell::{Parts, controller, parts};
use crate::harness::{CellError, Composition};
use crate::job::JobScenario;
use crate::nodes::{self, Sim, placement_words};
use crate::observer::BusObserver;
use crate::operator::{OperatorScript, Policy, Voice};

/// Words per second of speech (150 words per minute).
pub const WORDS_PER_S: f64 = 2.5;

/// What varies between participants, drawn from the seed.
#[derive(Debug, Clone, PartialEq)]
pub struct Participant {
    /// The seed.
    pub seed: u64,
    /// Reaction time after the robot stopped speaking, s (0.6–1.6).
    pub reaction_s: f64,
    /// One-way: how long the operator waits at a silent, stopped robot before giving
    /// the task up, s (4–10).
    pub patience_s: f64,
    /// Continues refused on one task before the operator gives it up (1–3).
    pub refusals_before_skip: u32,
    /// Delay of the TurtleBot's placement after its trigger, s (0.5–3).
    pub placement_delay_s: f64,
    /// Offset of the TurtleBot from the scenario's position, m (±0.03 in x and y).
    pub placement_offset_m: [f64; 2],
    /// The plant's mismatch: latency 0–4 ms, mass ×0.95–1.05, damping ×0.8–1.2.
    pub plant: PlantConfig,
}

impl Participant {
    /// The participant of `seed`.
    pub fn from_seed(seed: u64) -> Participant {
        let mut rng = Seeded::new(seed);
        let mut u = |lo: f64, hi: f64| rng.range(lo, hi);
        // Drawn in the order written: reordering the fields changes every seed's participant.
        Participant {
            seed,
            reaction_s: u(0.6, 1.6),
            patience_s: u(4.0, 10.0),
            placement_delay_s: u(0.5, 3.0),
            placement_offset_m: [u(-0.03, 0.03), u(-0.03, 0.03)],
            plant: PlantConfig {
                latency_s: u(0.0, 0.004),
                noise_q_rad: 0.0,
                noise_qd_radps: 0.0,
                mass_scale: u(0.95, 1.05),
                damping_scale: u(0.8, 1.2),
                servo_time_constant_s: 0.0,
                seed,
                period_s: hrc_twin::plant::UR_PERIOD_S,
            },
            refusals_before_skip: 1 + (u(0.0, 3.0) as u32).min(2),
        }
    }
}

impl Participant {
    /// How this participant talks, for a run bounded by `timeout_s`.
    pub fn script(&self, timeout_s: f64) -> OperatorScript {
        OperatorScript {
            reaction_s: self.reaction_s,
            accept: true,
            patience_s: self.patience_s,
            refusals_before_skip: self.refusals_before_skip,
            timeout_s,
        }
    }
}

/// What one run gave.
#[derive(Debug, Clone, PartialEq)]
pub struct RunOutcome {
    /// Simulated time from the start of the job to its end (or the timeout), s.
    pub job_s: f64,
    /// The job reached its end.
    pub ended: bool,
    /// Duration of each task that completed, s.
    pub task_times_s: Vec<Option<f64>>,
    /// Relaxations accepted.
    pub relaxations_accepted: u32,
    /// Smallest arm–obstacle distance the controller saw, m.
    pub min_clearance_m: f64,
    /// Time the robot and the operator spent speaking, s.
    pub dialog_s: f64,
    /// The dialog, (simulated time s, who, words).
    pub transcript: Vec<(f64, &'static str, String)>,
}

/// The spoken side of a run: the transcript, the time spent speaking, and when the
/// robot has finished speaking.
#[derive(Default)]
struct Speech {
    transcript: Vec<(f64, &'static str, String)>,
    dialog_s: f64,
    quiet_until: f64,
}

/// The robot says `u`, starting at `from` or when it has finished what it said before.
fn hear(s: &mut Speech, from: f64, u: hrc::RobotUtterance, log: bool) {
    let starts = s.quiet_until.max(from);
    let d = speech_s(&u.text);
    s.dialog_s += d;
    s.quiet_until = starts + d;
    if log {
        s.transcript.push((starts, "robot", u.text));
    }
}

fn speech_s(text: &str) -> f64 {
    text.split_whitespace().count() as f64 / WORDS_PER_S
}

/// Simulated time zero, fixed so that runs do not depend on the wall clock.
const T0: i64 = 1_700_000_000_000_000;

/// The conductor of a run: everything the plant's step hook needs and what it measured.
struct Conductor {
    lcm: Lcm,
    signer: Signer,
    decision: DecisionNode,
    statuses: hrc_bus::Subscription<hrc::ControlStatus>,
    results: hrc_bus::Subscription<hrc::PredictionResult>,
    requests: hrc_bus::Subscription<hrc::OperatorRequest>,
    states: hrc_bus::Subscription<hrc::Ur10eState>,
    mocap: hrc_bus::Subscription<hrc::MocapFrame>,
    observer: BusObserver,
    rt: tokio::runtime::Runtime,
    endpoint: SocketAddr,
    voice_signer: Arc<LocalSigner>,
    shutdown: Shutdown,
    script: OperatorScript,
    plan: ScenePlan,
    seq: i64,
    error: Option<CellError>,
    speech: Speech,
    next_action: Option<(f64, &'static str)>,
    policy: Policy,
    /// What the transcript last showed of the decision state.
    logged: Option<(Phase, String)>,
    /// The tool's distance to its goal, from the newest status.
    task_error_m: f64,
    task_started: Vec<Option<f64>>,
    task_times: Vec<Option<f64>>,
    job_started: Option<f64>,
    job_end: Option<f64>,
}

fn fail(what: &str) -> CellError {
    CellError::Failed(vec![(NodeKind::Voice, what.to_owned())])
}

impl Conductor {
    /// Publishes what the decision node produced; a check is answered by the twin at
    /// once (the plant waits) and what follows from it is published too. Returns what
    /// was said.
    fn flush(&mut self, mut out: Vec<crate::Outgoing>, now: i64) -> Result<Vec<hrc::RobotUtterance>, CellError> {
        let mut said = Vec::new();
        while !out.is_empty() {
            let batch = std::mem::take(&mut out);
            crate::decision_node::publish(&self.lcm, &self.signer, &batch).map_err(|x| CellError::setup("bus", x))?;
            for o in batch {
                match o {
                    crate::Outgoing::Prediction(req) => loop {
                        match self.results.recv_timeout(Duration::from_secs(30)) {
                            Ok(Some(Ok(r))) if r.msg.request_id == req.request_id => {
                                out.extend(self.decision.on_prediction(&r.msg, now));
                                break;
                            }
                            Ok(Some(_)) => {}
                            _ => return Err(fail("the twin did not answer a check")),
                        }
                    },
                    crate::Outgoing::Utterance(u) => said.push(u),
                    crate::Outgoing::Task(_) => {}
                }
            }
        }
        Ok(said)
    }

    /// One control period, after the plant stepped.
    fn step(&mut self, plant: &mut Plant) {
        if self.error.is_some() || self.job_end.is_some() {
            self.shutdown.set();
            return;
        }
        if let Err(e) = self.step_inner(plant) {
            self.error = Some(e);
            self.shutdown.set();
        }
    }

    fn step_inner(&mut self, plant: &mut Plant) -> Result<(), CellError> {
        self.seq += 1;
        let t = plant.time_s();
        let now = T0 + (t * 1e6).round() as i64;
        let mut out = Vec::new();
        // The controller's status for this step (it answered the state already).
        loop {
            match self.statuses.recv_timeout(Duration::from_secs(5)) {
                Ok(Some(Ok(s))) => {
                    self.task_error_m = s.msg.task_error_m;
                    let done = s.msg.state_seq >= self.seq;
                    out.extend(self.decision.on_status(&s.msg, now));
                    if done {
                        break;
                    }
                }
                Ok(Some(Err(_))) => {}
                _ => return Err(fail("the controller stopped answering")),
            }
        }
        // What the bus carried up to this step (published before the controller's
        // answer, so all of it is here).
        while let Some(m) = self.mocap.try_recv() {
            if let Ok(m) = m {
                self.observer.on_mocap(&m.msg);
            }
        }
        while let Some(s) = self.states.try_recv() {
            if let Ok(s) = s {
                self.observer.on_state(&s.msg);
            }
        }
        out.extend(self.decision.on_tick(now));
        // Publish, answering checks at once (a check costs no simulated time).
        for u in self.flush(out, now)? {
            let robot_initiated = u.reply_to == 0;
            hear(&mut self.speech, t, u, robot_initiated);
        }
        // Progress of the job.
        let v = self.decision.machine().view();
        if self.logged.as_ref().is_none_or(|(phase, detail)| *phase != v.phase || *detail != v.detail) {
            self.speech.transcript.push((
                t,
                "state",
                format!("{:?}: {} (tool {:.3} m from goal)", v.phase, v.detail, self.task_error_m),
            ));
            self.logged = Some((v.phase, v.detail));
        }
        if self.job_started.is_none() && v.phase != Phase::Start {
            self.job_started = Some(t);
        }
        if let Some(k) = v.task_index
            && self.task_started[k].is_none()
        {
            self.task_started[k] = Some(t);
        }
        for (k, d) in self.decision.machine().done().iter().enumerate() {
            if *d && self.task_times[k].is_none() {
                self.task_times[k] = self.task_started[k].map(|s| t - s);
            }
        }
        if v.phase == Phase::JobEnd {
            self.job_end = Some(t);
        }
        // The TurtleBot, placed when its task starts (plus the participant's delay).
        self.plan.observe(v.task_index, t);
        for pl in self.plan.due(t) {
            if plant.set_mocap_pose(&pl.body, pl.position_m, pl.quaternion_wxyz).is_ok() {
                self.speech.transcript.push((t, "scene", placement_words(&pl.body, pl.position_m)));
            }
        }
        // The operator.
        self.policy.observe(v.phase, v.pending_proposal_id, v.task_index, t);
        if self.next_action.is_none()
            && let Some(intent) = self.policy.decide(&self.script, t, self.speech.quiet_until)
        {
            self.next_action = Some((t, intent));
        }
        if let Some((at, intent)) = self.next_action
            && t >= at
        {
            self.next_action = None;
            self.operator_says(intent, t, now)?;
        }
        Ok(())
    }

    /// The operator says `intent` at `t`: an HTTP request to the endpoint, answered before
    /// the plant steps again.
    fn operator_says(&mut self, intent: &'static str, t: f64, now: i64) -> Result<(), CellError> {
        let words = crate::operator::spoken(intent, &[]);
        self.speech.transcript.push((t, "operator", words.clone()));
        self.speech.dialog_s += speech_s(&words);
        // The request reaches the endpoint when the operator has finished speaking; the
        // plant waits for the whole exchange.
        let (tx, rx) = mpsc::channel();
        let signer = self.voice_signer.clone();
        let endpoint = self.endpoint;
        self.rt.spawn(async move {
            let mut voice = Voice::new(endpoint, Some(signer));
            let _ = tx.send(voice.say(Some((intent, &[]))).await);
        });
        let req = loop {
            match self.requests.recv_timeout(Duration::from_secs(10)) {
                Ok(Some(Ok(r))) => break r.msg,
                Ok(Some(Err(_))) => {}
                _ => return Err(fail("the voice endpoint did not pass the request on")),
            }
        };
        let spoken_s = speech_s(&words);
        let now_spoken = now + (spoken_s * 1e6) as i64;
        let out = self.decision.on_request(&req, now_spoken);
        for u in self.flush(out, now_spoken)? {
            hear(&mut self.speech, t + spoken_s, u, true);
        }
        let v = self.decision.machine().view();
        self.policy.answered(v.phase, v.pending_proposal_id, v.task_index, t + spoken_s);
        match rx.recv_timeout(Duration::from_secs(10)) {
            Ok(Ok((200, _, _))) => Ok(()),
            Ok(Ok((status, text, _))) => Err(fail(&format!("the endpoint answered {status}: {text}"))),
            Ok(Err(x)) => Err(fail(&x.to_string())),
            Err(_) => Err(fail("no HTTP answer from the endpoint")),
        }
    }
}

/// Runs the job once for `p` in `mode` and returns what happened. `timeout_s` bounds the
/// simulated time.
pub fn run_once(
    scenario: &JobScenario,
    mode: Mode,
    p: &Participant,
    cfg: &CellConfig,
    scene: &Scene,
    timeout_s: f64,
) -> Result<RunOutcome, CellError> {
    let Parts { predictor, plant, decision } =
        parts(scenario, mode, cfg, scene, p.plant.clone(), (1, RobotDynamics::NOMINAL), T0)?;
    let lcm = Lcm::new(Some("memq://")).map_err(|x| CellError::setup("bus", x))?;
    let shutdown = Shutdown::new();
    // The conductor's subscriptions, before anything is published.
    let sub = |x: hrc_bus::BusError| CellError::setup("bus", x);
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 12).map_err(sub)?;
    let results = lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 64).map_err(sub)?;
    let requests = lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64).map_err(sub)?;
    let states = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 1 << 12).map_err(sub)?;
    let mocap = lcm.subscribe::<hrc::MocapFrame>(channels::MOCAP, 1 << 10).map_err(sub)?;
    // The voice endpoint, verifying every request against the operator's signer.
    let dir = std::env::temp_dir().join(format!("hrc-experiment-signer-{}-{}", std::process::id(), p.seed));
    let signer = LocalSigner::generate(&dir, "amzn1.ask.skill.hrc-experiment");
    let _ = std::fs::remove_dir_all(&dir);
    let signer = Arc::new(signer.map_err(|x| CellError::setup("the operator's signer", x))?);
    let verifier = Arc::new(signer.verifier().map_err(|x| CellError::setup("the endpoint's verifier", x))?);
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(|x| CellError::setup("endpoint", x))?;
    let endpoint = listener.local_addr().map_err(|x| CellError::setup("endpoint", x))?;
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|x| CellError::setup("runtime", x))?;
    let conductor = Arc::new(Mutex::new(Conductor {
        lcm: lcm.clone(),
        signer: Signer::new(hrc_node::random_id(), None),
        decision,
        statuses,
        results,
        requests,
        states,
        mocap,
        observer: BusObserver::new(cfg).map_err(|x| CellError::Setup { what: "observer".into(), source: x })?,
        rt,
        endpoint,
        voice_signer: signer,
        shutdown: shutdown.clone(),
        script: p.script(timeout_s),
        plan: scenario.scene_plan(Some(p.placement_delay_s), p.placement_offset_m),
        seq: 0,
        error: None,
        speech: Speech::default(),
        next_action: Some((0.5, names::START_JOB)),
        policy: Policy::new(),
        logged: None,
        task_error_m: 0.0,
        task_started: vec![None; scenario.tasks.len()],
        task_times: vec![None; scenario.tasks.len()],
        job_started: None,
        job_end: None,
    }));
    let mut c = Composition::new(None);
    c.add(controller(cfg, SolverChoice::ActiveSet, Clock::State, RobotDynamics::NOMINAL.latency_s)?);
    c.add(nodes::Twin { predictor, clock: Clock::State });
    c.add(nodes::Voice {
        decision: None,
        endpoint: EndpointConfig::new(Some(verifier)),
        listener,
        sink: None,
        panel: None,
    });
    let mut sim = Sim::new(plant, nodes::sim_config(Pace::Simulated { t0_utime: T0 }, Some(timeout_s)));
    let hook = conductor.clone();
    sim.hook = Some(Box::new(move |plant| hook.lock().unwrap_or_else(PoisonError::into_inner).step(plant)));
    c.add(sim);
    c.run(&lcm, &shutdown)?;
    let c = Arc::try_unwrap(conductor)
        .map_err(|_| fail("the conductor is still in use"))?
        .into_inner()
        .unwrap_or_else(PoisonError::into_inner);
    if let Some(x) = c.error {
        return Err(x);
    }
    let start = c.job_started.unwrap_or(0.0);
    let end = c.job_end.unwrap_or(timeout_s);
    let (objects, _) = c.observer.summary();
    Ok(RunOutcome {
        job_s: end - start,
        ended: c.job_end.is_some(),
        task_times_s: c.task_times,
        relaxations_accepted: c.decision.machine().stats().relaxations_accepted,
        min_clearance_m: objects.iter().map(|(_, d)| *d).fold(f64::INFINITY, f64::min),
        dialog_s: c.speech.dialog_s,
        transcript: {
            // Speech is scheduled when the speaker is free, so lines can be out of order.
            let mut t = c.speech.transcript;
            t.sort_by(|a, b| a.0.total_cmp(&b.0));
            t
        },
    })
}
