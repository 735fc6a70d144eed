//! `hrc up`: the whole cell in one process on one bus — the simulated UR10e and mocap,
//! the live controller, the twin, the decision layer, the voice endpoint and the speech
//! sinks — on the embedded default job (the paper's). With `--scripted` a simulated
//! operator runs the job by talking to the endpoint over HTTP; without it the operator
//! uses `hrc shell`, `hrc say` or a real Echo.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use hrc_bus::{Lcm, now_utime};
use hrc_cell::operator::{OperatorResult, OperatorScript, Transcript, Voice, Who};
use hrc_cell::{CheckSettings, DecisionNode, run_decision};
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::{ConsoleSink, EspeakSink, SpeechSink, is_robot_initiated};
use hrc_comms::{BusGateway, EndpointConfig, EndpointStats};
use hrc_control::{ControllerNode, HOME_Q_RAD, ur10e_model};
use hrc_decision::{Machine, Mode};
use hrc_msgs::{channels, hrc};
use hrc_twin::job::{JobScenario, ScenarioMode};
use hrc_twin::predictor::{Predictor, SolverKind};
use hrc_twin::sim_node::{Pace, SimNodeConfig, run_sim};
use hrc_twin::{Plant, PlantConfig};

use crate::nodes::{PaceArg, default_scene, load_config};

/// The job `hrc up` runs when no `--scenario` is given.
const DEFAULT_JOB: &str = include_str!("../scenarios/paper_job.toml");

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModeArg {
    /// Check, explain, propose (the paper's architecture).
    Bidirectional,
    /// Execute blindly; a blocked task stops the robot without a word.
    OneWay,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SpeechArg {
    /// Print robot-initiated speech on standard error.
    Console,
    /// Speak it with espeak-ng (or write WAV files with --speech-wav-dir).
    Espeak,
    /// Do not speak it.
    None,
}

#[derive(Debug, clap::Args)]
pub struct UpArgs {
    /// Job scenario (default: the embedded scenarios/paper_job.toml).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Decision mode (default: the scenario's).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Address of the Alexa skill endpoint (put a TLS-terminating tunnel in front of it
    /// for a real Echo).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    voice_listen: SocketAddr,
    /// Skill ids the endpoint accepts (comma-separated or repeated).
    #[arg(long = "skill-id", env = "HRC_SKILL_ID", value_delimiter = ',', value_name = "ID")]
    skill_ids: Vec<String>,
    /// PEM bundle of trusted roots for Alexa's certificate chains (default: the system's).
    #[arg(long, value_name = "FILE")]
    trust_roots: Option<PathBuf>,
    /// Accept unsigned requests. For local testing only: every request logs a warning.
    #[arg(long)]
    insecure_skip_verification: bool,
    /// Add a simulated operator that runs the job through the endpoint over HTTP. Its
    /// requests are signed by a throw-away local CA that only this run trusts.
    #[arg(long)]
    scripted: bool,
    /// The scripted operator answers proposals with no.
    #[arg(long, requires = "scripted")]
    reject: bool,
    /// The scripted operator's reaction time, s.
    #[arg(long, default_value_t = 1.0, requires = "scripted")]
    reaction: f64,
    /// Robot-initiated speech.
    #[arg(long, value_enum, default_value_t = SpeechArg::Console)]
    speech: SpeechArg,
    /// With --speech espeak: write one WAV file per utterance here instead of playing.
    #[arg(long, value_name = "DIR")]
    speech_wav_dir: Option<PathBuf>,
    /// Realtime paces the plant on the wall clock; lockstep runs as fast as the
    /// controller answers.
    #[arg(long, value_enum, default_value_t = PaceArg::Realtime)]
    pace: PaceArg,
    /// With --scripted: give up after this much wall time, s.
    #[arg(long, default_value_t = 300.0)]
    timeout: f64,
    /// Worker threads of the twin.
    #[arg(long, default_value_t = 2)]
    twin_threads: usize,
}

struct Verification {
    verifier: Option<Arc<hrc_alexa_verify::Verifier>>,
    signer: Option<Arc<LocalSigner>>,
    what: String,
}

fn verification(args: &UpArgs) -> anyhow::Result<Verification> {
    if args.insecure_skip_verification {
        return Ok(Verification { verifier: None, signer: None, what: "OFF (--insecure-skip-verification)".into() });
    }
    if args.scripted {
        let dir = std::env::temp_dir().join(format!("hrc-local-signer-{}", std::process::id()));
        let signer = LocalSigner::generate(&dir, "amzn1.ask.skill.hrc-scripted")
            .map_err(|e| anyhow::anyhow!("{e}"))
            .context("making the scripted operator's signing certificate")?;
        let _ = std::fs::remove_dir_all(&dir);
        let verifier = signer.verifier().map_err(|e| anyhow::anyhow!("{e}"))?;
        return Ok(Verification {
            verifier: Some(Arc::new(verifier)),
            signer: Some(Arc::new(signer)),
            what: "on; trusting only this run's local signer (scripted operator)".into(),
        });
    }
    if args.skill_ids.is_empty() {
        bail!(
            "request verification needs the skill id: pass --skill-id amzn1.ask.skill.… (or set HRC_SKILL_ID); \
             for local testing only, --insecure-skip-verification"
        );
    }
    let roots = match &args.trust_roots {
        Some(p) => hrc_alexa_verify::load_trust_roots_file(p)?,
        None => hrc_alexa_verify::load_system_trust_roots()?,
    };
    let fetcher = hrc_alexa_verify::HttpsFetcher::new(&roots)?;
    let cfg = hrc_alexa_verify::VerifierConfig::new(args.skill_ids.clone(), roots);
    let verifier = hrc_alexa_verify::Verifier::new(cfg, Arc::new(fetcher))?;
    Ok(Verification {
        verifier: Some(Arc::new(verifier)),
        signer: None,
        what: format!("on; skill id {}", args.skill_ids.join(", ")),
    })
}

fn sink(args: &UpArgs) -> anyhow::Result<Option<Box<dyn SpeechSink>>> {
    Ok(match args.speech {
        SpeechArg::None => None,
        SpeechArg::Console => Some(Box::new(ConsoleSink)),
        SpeechArg::Espeak => Some(Box::new(
            EspeakSink::new("espeak-ng".into(), args.speech_wav_dir.clone()).map_err(|e| anyhow::anyhow!("{e}"))?,
        )),
    })
}

pub fn run(lcm_url: Option<&str>, args: &UpArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    if !(args.reaction.is_finite() && args.reaction >= 0.0) {
        bail!("--reaction must be a non-negative number of seconds");
    }
    let (text, origin) = match &args.scenario {
        Some(p) => {
            (std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?, p.display().to_string())
        }
        None => (DEFAULT_JOB.to_owned(), "scenarios/paper_job.toml (embedded)".to_owned()),
    };
    let scenario = JobScenario::from_toml(&text, &origin)?;
    let mode = match args.mode {
        Some(ModeArg::OneWay) => Mode::OneWay,
        Some(ModeArg::Bidirectional) => Mode::Bidirectional,
        None => match scenario.mode().map_err(|e| anyhow::anyhow!("{origin}: {e}"))? {
            ScenarioMode::OneWay => Mode::OneWay,
            ScenarioMode::Bidirectional => Mode::Bidirectional,
        },
    };
    let cfg = load_config(None)?;
    let scene = default_scene();
    let predictor =
        Predictor::new(&scene, cfg.clone(), ur10e_model()?, args.twin_threads.max(1), SolverKind::ActiveSet)?;
    let job = scenario.job(&predictor)?;
    let mut plant = Plant::from_scene_file(&scene, PlantConfig::ideal(), HOME_Q_RAD)?;
    for b in &scenario.bodies {
        plant.set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz)?;
    }
    let home = plant.tcp_world();
    let machine = Machine::new(hrc_cell::settings(&cfg, mode, home), job, now_utime())?;
    let check = CheckSettings {
        horizon_s: scenario.prediction.horizon_s,
        max_alternatives: scenario.prediction.max_alternatives.min(i8::MAX as usize) as i8,
    };
    let mut decision = DecisionNode::new(machine, cfg.clone(), check);
    let verification = verification(args)?;
    let mut speech = sink(args)?;
    let listener = std::net::TcpListener::bind(args.voice_listen)
        .with_context(|| format!("cannot listen on {} (--voice-listen)", args.voice_listen))?;
    listener.set_nonblocking(true)?;
    let endpoint = listener.local_addr()?;

    let lcm = Lcm::new(Some(lcm_url.unwrap_or("memq://")))?;
    let stop = Arc::new(AtomicBool::new(false));
    let transcript = Arc::new(Transcript::new(true));
    eprintln!(
        "up: job {:?}, {} tasks, {} mode; voice endpoint http://{endpoint}/ (verification {}); bus {}",
        scenario.name,
        scenario.tasks.len(),
        if mode == Mode::OneWay { "one-way" } else { "bidirectional" },
        verification.what,
        lcm_url.unwrap_or("memq://")
    );
    let mut threads: Vec<(&str, std::thread::JoinHandle<anyhow::Result<()>>)> = Vec::new();
    let spawn = |name: &'static str, f: Box<dyn FnOnce() -> anyhow::Result<()> + Send>| {
        std::thread::Builder::new().name(name.into()).spawn(f).map(|h| (name, h))
    };
    {
        let (lcm, stop, cfg) = (lcm.clone(), stop.clone(), cfg.clone());
        threads.push(spawn(
            "controller",
            Box::new(move || {
                let mut node = ControllerNode::new(
                    cfg,
                    ur10e_model()?,
                    crate::nodes::solver(crate::nodes::SolverChoice::ActiveSet),
                )?;
                hrc_control::run(&lcm, &mut node, &stop)?;
                Ok(())
            }),
        )?);
    }
    {
        let (lcm, stop) = (lcm.clone(), stop.clone());
        threads.push(spawn(
            "twin",
            Box::new(move || {
                hrc_twin::twin_node::run_twin(&lcm, &predictor, &stop)?;
                Ok(())
            }),
        )?);
    }
    let final_stats = Arc::new(std::sync::Mutex::new(None));
    {
        let (lcm, stop, final_stats) = (lcm.clone(), stop.clone(), final_stats.clone());
        threads.push(spawn(
            "decision",
            Box::new(move || {
                run_decision(&lcm, &mut decision, &stop, |_, _| {})?;
                *final_stats.lock().unwrap_or_else(std::sync::PoisonError::into_inner) =
                    Some((decision.machine().stats(), decision.machine().done().to_vec()));
                Ok(())
            }),
        )?);
    }
    let gateway = Arc::new(BusGateway::new(&lcm)?);
    if let Some(mut s) = speech.take() {
        let rx = gateway.listen();
        let stop = stop.clone();
        threads.push(spawn(
            "speech",
            Box::new(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(u) = rx.recv_timeout(Duration::from_millis(100))
                        && is_robot_initiated(&u)
                        && let Err(e) = s.speak(&u)
                    {
                        eprintln!("speech ({}): {e}", s.name());
                    }
                }
                Ok(())
            }),
        )?);
    }
    // The endpoint and the scripted operator share one runtime.
    let operator_result: Arc<std::sync::Mutex<Option<Result<OperatorResult, String>>>> = Arc::default();
    let endpoint_stats = Arc::new(EndpointStats::default());
    {
        let (lcm, stop, gateway, transcript) = (lcm.clone(), stop.clone(), gateway.clone(), transcript.clone());
        let (operator_result, endpoint_stats) = (operator_result.clone(), endpoint_stats.clone());
        let verifier = verification.verifier.clone();
        let signer = verification.signer.clone();
        let script = OperatorScript {
            reaction_s: args.reaction,
            accept: !args.reject,
            patience_s: 5.0,
            timeout_s: args.timeout,
        };
        let scripted = args.scripted;
        threads.push(spawn(
            "voice",
            Box::new(move || {
                let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
                rt.block_on(async move {
                    let listener = tokio::net::TcpListener::from_std(listener)?;
                    let shutdown = {
                        let stop = stop.clone();
                        async move {
                            while !stop.load(Ordering::Relaxed) {
                                tokio::time::sleep(Duration::from_millis(20)).await;
                            }
                        }
                    };
                    let server = tokio::spawn(hrc_comms::serve(
                        listener,
                        EndpointConfig::new(verifier),
                        gateway,
                        endpoint_stats,
                        shutdown,
                    ));
                    if scripted {
                        // Every node subscribes as its thread starts; let them.
                        wait_for_decision(&lcm, &stop).await;
                        let mut voice = Voice::new(endpoint, signer);
                        let r = hrc_cell::operator::run_operator(&mut voice, &lcm, &script, &transcript, &stop).await;
                        *operator_result.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(r);
                        stop.store(true, Ordering::Relaxed);
                    } else {
                        eprintln!("up: waiting for the operator (hrc shell, hrc say, or an Echo); Ctrl-C ends the run");
                        tokio::select! {
                            _ = tokio::signal::ctrl_c() => {}
                            _ = async { while !stop.load(Ordering::Relaxed) { tokio::time::sleep(Duration::from_millis(50)).await } } => {}
                        }
                        stop.store(true, Ordering::Relaxed);
                    }
                    server.await??;
                    Ok::<(), anyhow::Error>(())
                })
            }),
        )?);
    }

    // The plant runs here; scene changes follow the job's progress.
    let states = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 1024)?;
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 16)?;
    let mut placed = vec![false; scenario.placements.len()];
    let mut triggered: Vec<Option<f64>> = vec![None; scenario.placements.len()];
    let mut min_clearance = f64::INFINITY;
    let mut contact_steps = 0u64;
    let started = Instant::now();
    let sim_cfg = SimNodeConfig {
        pace: if args.pace == PaceArg::Realtime { Pace::RealTime } else { Pace::Lockstep },
        mocap_hz: 120.0,
        duration_s: None,
        command_timeout: Duration::from_millis(100),
    };
    let sim = run_sim(&lcm, &mut plant, &sim_cfg, &stop, |p| {
        while let Some(Ok(s)) = states.try_recv() {
            for (k, pl) in scenario.placements.iter().enumerate() {
                if triggered[k].is_none()
                    && s.msg.task_index >= 0
                    && s.msg.task_index as usize + 1 >= pl.when_task_starts
                {
                    triggered[k] = Some(p.time_s() + pl.delay_s);
                }
            }
        }
        for (k, pl) in scenario.placements.iter().enumerate() {
            if !placed[k] && triggered[k].is_some_and(|t| p.time_s() >= t) {
                {
                    placed[k] = true;
                    if p.set_mocap_pose(&pl.body, pl.position_m, [1.0, 0.0, 0.0, 0.0]).is_ok() {
                        transcript.push(
                            Who::Scene,
                            &format!(
                                "the operator puts the {} at ({:.2}, {:.2}, {:.2}) m",
                                pl.body, pl.position_m[0], pl.position_m[1], pl.position_m[2]
                            ),
                        );
                    }
                }
            }
        }
        while let Some(Ok(s)) = statuses.try_recv() {
            if s.msg.qp_status == hrc::ControlStatus::QP_SOLVED {
                min_clearance = min_clearance.min(s.msg.min_clearance_m);
            }
        }
        if !p.arm_contacts().is_empty() {
            contact_steps += 1;
        }
    });
    stop.store(true, Ordering::Relaxed);
    let mut failed = Vec::new();
    for (name, h) in threads {
        match h.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => failed.push(format!("{name}: {e:#}")),
            Err(_) => failed.push(format!("{name}: panicked")),
        }
    }
    let sim = sim?;
    if !failed.is_empty() {
        bail!("nodes failed: {}", failed.join("; "));
    }
    let stats = final_stats.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
    println!("job summary");
    println!(
        "  job               {} ({})",
        scenario.name,
        if mode == Mode::OneWay { "one-way" } else { "bidirectional" }
    );
    if let Some((st, done)) = &stats {
        println!("  tasks done        {} of {}", done.iter().filter(|d| **d).count(), done.len());
        println!("  checks            {} in the twin, {} proposals", st.checks, st.proposals);
        println!("  relaxations       {} accepted, {} rejected", st.relaxations_accepted, st.proposals_rejected);
        println!("  failed motions    {}", st.failures);
    }
    println!("  time              {:.1} s wall, {:.1} s simulated", started.elapsed().as_secs_f64(), sim.sim_time_s);
    println!(
        "  min clearance     {:.3} m (TurtleBot nominal {} m, floor {} m; operator {} m)",
        min_clearance, cfg.obstacles[0].clearance_m, cfg.obstacles[0].min_clearance_m, cfg.operator.separation_m
    );
    println!("  arm contacts      {contact_steps} step(s)");
    println!(
        "  endpoint          {} answered, {} refused, {} reply timeouts",
        endpoint_stats.answered.load(Ordering::Relaxed),
        endpoint_stats.refused.load(Ordering::Relaxed),
        endpoint_stats.reply_timeouts.load(Ordering::Relaxed)
    );
    let op = operator_result.lock().unwrap_or_else(std::sync::PoisonError::into_inner).take();
    match op {
        None => Ok(()),
        Some(Err(e)) => bail!("the scripted operator failed: {e}"),
        Some(Ok(r)) => {
            let mut ms = r.http_ms.clone();
            ms.sort_by(f64::total_cmp);
            println!(
                "  operator          {} requests, median {:.1} ms, max {:.1} ms; {} accepted, {} rejected, {} given up",
                ms.len(),
                ms.get(ms.len() / 2).copied().unwrap_or(0.0),
                ms.last().copied().unwrap_or(0.0),
                r.accepted,
                r.rejected,
                r.given_up
            );
            if !r.job_ended {
                eprintln!("up: the job did not reach its end");
                std::process::exit(2);
            }
            Ok(())
        }
    }
}

/// Waits until the decision node publishes its state, then a little longer so that the
/// other nodes (started at the same time) have subscribed too.
async fn wait_for_decision(lcm: &Lcm, stop: &AtomicBool) {
    let Ok(states) = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 16) else { return };
    while !stop.load(Ordering::Relaxed) {
        if states.try_recv().is_some() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
}
