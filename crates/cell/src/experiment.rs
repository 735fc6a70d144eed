//! The paper's comparative experiment on simulated time: one run of the job per
//! participant and mode, through the whole architecture — signed Alexa requests over
//! HTTP to the voice endpoint, the decision node, the twin's predictions and the live
//! controller on the simulated robot over LCM — with every node on the plant's clock, so
//! that a seed reproduces its run exactly and runs go faster than real time.
//!
//! The plant's thread conducts: after each physics step it waits for the controller's
//! status of that step, feeds the decision node (which it owns) with what arrived, waits
//! for the twin when a check is asked, performs the operator's scheduled actions (an HTTP
//! request each, answered before the plant steps again) and moves the TurtleBot when the
//! scenario says so. Modelling assumptions (stated in the report): speech takes
//! `words / 2.5` s (150 words per minute) for the robot and the operator; the operator
//! reacts after the robot has finished speaking; a check costs no simulated time.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, mpsc};
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_comms::intents::names;
use hrc_comms::signer::LocalSigner;
use hrc_comms::{BusGateway, EndpointConfig, EndpointStats};
use hrc_control::{CellConfig, Clock, ControllerNode, ur10e_model};
use hrc_decision::{Mode, Phase};
use hrc_msgs::{channels, hrc};
use hrc_twin::PlantConfig;
use hrc_twin::job::JobScenario;
use hrc_twin::sim_node::{Pace, SimNodeConfig, run_sim};

use crate::DecisionNode;
use crate::cell::{Assembled, CellError, assemble};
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

fn xorshift(state: &mut u64) -> f64 {
    *state ^= *state << 13;
    *state ^= *state >> 7;
    *state ^= *state << 17;
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

impl Participant {
    /// The participant of `seed`.
    pub fn from_seed(seed: u64) -> Participant {
        let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        for _ in 0..4 {
            xorshift(&mut s);
        }
        let mut u = |lo: f64, hi: f64| lo + (hi - lo) * xorshift(&mut s);
        let mut p = Participant {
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
                seed,
                period_s: hrc_twin::plant::UR_PERIOD_S,
            },
            refusals_before_skip: 1,
        };
        // Drawn last, so that the draws before it stay those of earlier versions.
        p.refusals_before_skip = 1 + (u(0.0, 3.0) as u32).min(2);
        p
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

/// Publishes what the decision node produced; a check is answered by the twin at once
/// (the plant waits) and what follows from it is published too. Returns what was said.
fn flush(
    lcm: &Lcm,
    decision: &mut DecisionNode,
    results: &hrc_bus::Subscription<hrc::PredictionResult>,
    mut out: Vec<crate::Outgoing>,
    now: i64,
) -> Result<Vec<hrc::RobotUtterance>, CellError> {
    let mut said = Vec::new();
    while !out.is_empty() {
        let batch = std::mem::take(&mut out);
        crate::decision_node::publish(lcm, &batch).map_err(|x| CellError(format!("bus: {x}")))?;
        for o in batch {
            match o {
                crate::Outgoing::Prediction(req) => loop {
                    match results.recv_timeout(Duration::from_secs(30)) {
                        Ok(Some(Ok(r))) if r.msg.request_id == req.request_id => {
                            out.extend(decision.on_prediction(&r.msg, now));
                            break;
                        }
                        Ok(Some(_)) => {}
                        _ => return Err(CellError("the twin did not answer a check".into())),
                    }
                },
                crate::Outgoing::Utterance(u) => said.push(u),
                crate::Outgoing::Task(_) => {}
            }
        }
    }
    Ok(said)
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

/// Runs the job once for `p` in `mode` and returns what happened. `timeout_s` bounds the
/// simulated time.
pub fn run_once(
    scenario: &JobScenario,
    mode: Mode,
    p: &Participant,
    cfg: &CellConfig,
    scene: &std::path::Path,
    timeout_s: f64,
) -> Result<RunOutcome, CellError> {
    let e = |what: &'static str| move |x: &dyn std::fmt::Display| CellError(format!("{what}: {x}"));
    // Simulated time zero, fixed so that runs do not depend on the wall clock.
    const T0: i64 = 1_700_000_000_000_000;
    let Assembled { predictor, mut plant, mut decision } =
        assemble(scenario, mode, cfg, scene, p.plant.clone(), 1, T0)?;
    let lcm = Lcm::new(Some("memq://")).map_err(|x| e("bus")(&x))?;
    let stop = Arc::new(AtomicBool::new(false));
    let bus = |x: hrc_bus::BusError| CellError(format!("bus: {x}"));
    // Subscriptions of the conductor, before anything is published.
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 12).map_err(bus)?;
    let results = lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 64).map_err(bus)?;
    let requests = lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64).map_err(bus)?;

    let controller = {
        let (lcm, stop, cfg) = (lcm.clone(), stop.clone(), cfg.clone());
        std::thread::spawn(move || -> Result<(), CellError> {
            let model = ur10e_model().map_err(|x| CellError(x.to_string()))?;
            let mut node = ControllerNode::new(cfg, model, Box::new(hrc_cbf::ActiveSetSolver::new(32, 256)))
                .map_err(|x| CellError(x.to_string()))?;
            hrc_control::run_clocked(&lcm, &mut node, &stop, Clock::State).map_err(|x| CellError(x.to_string()))?;
            Ok(())
        })
    };
    let twin = {
        let (lcm, stop) = (lcm.clone(), stop.clone());
        std::thread::spawn(move || -> Result<(), CellError> {
            hrc_twin::twin_node::run_twin_clocked(&lcm, &predictor, &stop, Clock::State)
                .map_err(|x| CellError(x.to_string()))?;
            Ok(())
        })
    };
    // The voice endpoint, verifying every request against the operator's signer.
    let dir = std::env::temp_dir().join(format!("hrc-experiment-signer-{}-{}", std::process::id(), p.seed));
    let signer = Arc::new(LocalSigner::generate(&dir, "amzn1.ask.skill.hrc-experiment").map_err(CellError)?);
    let _ = std::fs::remove_dir_all(&dir);
    let verifier = Arc::new(signer.verifier().map_err(CellError)?);
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .map_err(|x| e("runtime")(&x))?;
    let gateway = Arc::new(BusGateway::new(&lcm).map_err(|x| e("gateway")(&x))?);
    let listener = std::net::TcpListener::bind("127.0.0.1:0").map_err(|x| e("endpoint")(&x))?;
    listener.set_nonblocking(true).map_err(|x| e("endpoint")(&x))?;
    let endpoint: SocketAddr = listener.local_addr().map_err(|x| e("endpoint")(&x))?;
    let server = {
        let stop = stop.clone();
        let gateway = gateway.clone();
        rt.spawn(async move {
            let listener = tokio::net::TcpListener::from_std(listener)?;
            let shutdown = async move {
                while !stop.load(Ordering::Relaxed) {
                    tokio::time::sleep(Duration::from_millis(5)).await;
                }
            };
            hrc_comms::serve(
                listener,
                EndpointConfig::new(Some(verifier)),
                gateway,
                Arc::new(EndpointStats::default()),
                shutdown,
            )
            .await
        })
    };

    // The conductor's state.
    let mut seq = 0i64;
    let mut out_err: Option<CellError> = None;
    let mut speech = Speech::default();
    let mut next_action: Option<(f64, &'static str)> = Some((0.5, names::START_JOB));
    let mut policy = Policy::new();
    // What the transcript last showed of the decision state, and the tool's distance to its goal.
    let mut logged: Option<(Phase, String)> = None;
    let mut task_error_m = 0.0;
    let script = p.script(timeout_s);
    let mut task_started: Vec<Option<f64>> = vec![None; scenario.tasks.len()];
    let mut task_times: Vec<Option<f64>> = vec![None; scenario.tasks.len()];
    let mut job_started: Option<f64> = None;
    let mut job_end: Option<f64> = None;
    let mut placed = vec![false; scenario.placements.len()];
    let mut triggered: Vec<Option<f64>> = vec![None; scenario.placements.len()];
    let mut min_clearance = f64::INFINITY;
    let sim_cfg = SimNodeConfig {
        pace: Pace::Simulated { t0_utime: T0 },
        mocap_hz: 120.0,
        robot_on_bus: true,
        duration_s: Some(timeout_s),
        command_timeout: Duration::from_secs(5),
    };
    let voice_signer = signer.clone();
    let stop_sim = stop.clone();
    let result = run_sim(&lcm, &mut plant, &sim_cfg, &stop_sim, |plant| {
        if out_err.is_some() || job_end.is_some() {
            stop.store(true, Ordering::Relaxed);
            return;
        }
        seq += 1;
        let t = plant.time_s();
        let now = T0 + (t * 1e6).round() as i64;
        let mut out = Vec::new();
        // The controller's status for this step (it answered the state already).
        loop {
            match statuses.recv_timeout(Duration::from_secs(5)) {
                Ok(Some(Ok(s))) => {
                    if s.msg.qp_status == hrc::ControlStatus::QP_SOLVED {
                        min_clearance = min_clearance.min(s.msg.min_clearance_m);
                    }
                    task_error_m = s.msg.task_error_m;
                    let done = s.msg.state_seq >= seq;
                    out.extend(decision.on_status(&s.msg, now));
                    if done {
                        break;
                    }
                }
                Ok(Some(Err(_))) => {}
                _ => {
                    out_err = Some(CellError("the controller stopped answering".into()));
                    return;
                }
            }
        }
        out.extend(decision.on_tick(now));
        // Publish, answering checks at once (a check costs no simulated time).
        let said = match flush(&lcm, &mut decision, &results, out, now) {
            Ok(said) => said,
            Err(x) => {
                out_err = Some(x);
                return;
            }
        };
        for u in said {
            let robot_initiated = u.reply_to == 0;
            hear(&mut speech, t, u, robot_initiated);
        }
        // Progress of the job.
        let v = decision.machine().view();
        if logged.as_ref().is_none_or(|(phase, detail)| *phase != v.phase || *detail != v.detail) {
            logged = Some((v.phase, v.detail.clone()));
            speech.transcript.push((
                t,
                "state",
                format!("{:?}: {} (tool {task_error_m:.3} m from goal)", v.phase, v.detail),
            ));
        }
        if job_started.is_none() && v.phase != Phase::Start {
            job_started = Some(t);
        }
        if let Some(k) = v.task_index
            && task_started[k].is_none()
        {
            task_started[k] = Some(t);
        }
        for (k, d) in decision.machine().done().iter().enumerate() {
            if *d && task_times[k].is_none() {
                task_times[k] = task_started[k].map(|s| t - s);
            }
        }
        if v.phase == Phase::JobEnd {
            job_end = Some(t);
        }
        // The TurtleBot, placed when its task starts (plus the participant's delay).
        for (k, pl) in scenario.placements.iter().enumerate() {
            if triggered[k].is_none() && v.task_index.is_some_and(|i| i + 1 >= pl.when_task_starts) {
                triggered[k] = Some(t + p.placement_delay_s);
            }
            if !placed[k] && triggered[k].is_some_and(|at| t >= at) {
                placed[k] = true;
                let pos = [
                    pl.position_m[0] + p.placement_offset_m[0],
                    pl.position_m[1] + p.placement_offset_m[1],
                    pl.position_m[2],
                ];
                let _ = plant.set_mocap_pose(&pl.body, pos, [1.0, 0.0, 0.0, 0.0]);
                speech.transcript.push((
                    t,
                    "scene",
                    format!("the operator puts the {} at ({:.2}, {:.2})", pl.body, pos[0], pos[1]),
                ));
            }
        }
        // The operator.
        policy.observe(v.phase, v.pending_proposal_id, v.task_index, t);
        if next_action.is_none()
            && let Some(intent) = policy.decide(&script, t, speech.quiet_until)
        {
            next_action = Some((t, intent));
        }
        if let Some((at, intent)) = next_action
            && t >= at
        {
            next_action = None;
            let words = crate::operator::spoken(intent, &[]);
            let words = words.as_str();
            speech.transcript.push((t, "operator", words.to_owned()));
            speech.dialog_s += speech_s(words);
            // The request reaches the endpoint when the operator has finished speaking;
            // the plant waits for the whole exchange.
            let (tx, rx) = mpsc::channel();
            let signer = voice_signer.clone();
            let intent_owned = intent.to_owned();
            rt.spawn(async move {
                let mut voice = Voice::new(endpoint, Some(signer));
                let _ = tx.send(voice.say(Some((intent_owned.as_str(), &[]))).await);
            });
            let req = loop {
                match requests.recv_timeout(Duration::from_secs(10)) {
                    Ok(Some(Ok(r))) => break r.msg,
                    Ok(Some(Err(_))) => {}
                    _ => {
                        out_err = Some(CellError("the voice endpoint did not pass the request on".into()));
                        return;
                    }
                }
            };
            let now_spoken = now + (speech_s(words) * 1e6) as i64;
            let out = decision.on_request(&req, now_spoken);
            match flush(&lcm, &mut decision, &results, out, now_spoken) {
                Ok(said) => {
                    for u in said {
                        hear(&mut speech, t + speech_s(words), u, true);
                    }
                }
                Err(x) => {
                    out_err = Some(x);
                    return;
                }
            }
            let v = decision.machine().view();
            policy.answered(v.phase, v.pending_proposal_id, v.task_index, t + speech_s(words));
            match rx.recv_timeout(Duration::from_secs(10)) {
                Ok(Ok((200, _, _))) => {}
                Ok(Ok((status, text, _))) => {
                    out_err = Some(CellError(format!("the endpoint answered {status}: {text}")))
                }
                Ok(Err(x)) => out_err = Some(CellError(x)),
                Err(_) => out_err = Some(CellError("no HTTP answer from the endpoint".into())),
            }
        }
    });
    stop.store(true, Ordering::Relaxed);
    let _ = controller.join();
    let _ = twin.join();
    let _ = rt.block_on(server);
    result.map_err(|x| e("plant")(&x))?;
    if let Some(x) = out_err {
        return Err(x);
    }
    let start = job_started.unwrap_or(0.0);
    let end = job_end.unwrap_or(timeout_s);
    Ok(RunOutcome {
        job_s: end - start,
        ended: job_end.is_some(),
        task_times_s: task_times,
        relaxations_accepted: decision.machine().stats().relaxations_accepted,
        min_clearance_m: min_clearance,
        dialog_s: speech.dialog_s,
        transcript: {
            // Speech is scheduled when the speaker is free, so lines can be out of order.
            let mut t = speech.transcript;
            t.sort_by(|a, b| a.0.total_cmp(&b.0));
            t
        },
    })
}
