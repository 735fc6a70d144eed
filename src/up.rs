//! `hrc up`: the whole cell in one process on one bus — the simulated UR10e and mocap,
//! the live controller, the twin, the decision layer, the voice endpoint and the speech
//! sinks — on the embedded default job (the paper's). With `--scripted` a simulated
//! operator runs the job by talking to the endpoint over HTTP; without it the operator
//! uses `hrc shell`, `hrc say` or a real Echo.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_bus::Lcm;
use hrc_cell::cell::{CellOptions, run_cell};
use hrc_cell::operator::{OperatorScript, Transcript};
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::{ConsoleSink, EspeakSink, HomeAssistantSink, SpeechSink};
use hrc_decision::Mode;
use hrc_twin::job::ScenarioMode;
use hrc_twin::sim_node::Pace;

use crate::nodes::{PaceArg, default_scene, load_config, load_job_scenario};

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
    /// Send it to Home Assistant's notify service (an Echo through Alexa Media Player);
    /// the access token comes from HRC_HA_TOKEN.
    HomeAssistant,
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
    /// Also serve the simulated robot's state over RTDE here (e.g. 127.0.0.1:30004, as a
    /// UR10e controller does), read-only: ur_rtde's RTDEReceiveInterface or any RTDE
    /// client can watch the cell's arm.
    #[arg(long, value_name = "ADDR")]
    rtde_listen: Option<String>,
    /// Serve HTTPS with this PEM certificate chain (with --tls-key).
    #[arg(long, value_name = "FILE")]
    tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE")]
    tls_key: Option<PathBuf>,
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
    /// With --speech home-assistant: Home Assistant's address.
    #[arg(long, value_name = "URL", default_value = "http://127.0.0.1:8123")]
    ha_url: String,
    /// With --speech home-assistant: the notify service.
    #[arg(long, value_name = "SERVICE", default_value = "alexa_media")]
    ha_service: String,
    /// With --speech home-assistant: the target entities (comma-separated).
    #[arg(long, value_name = "ENTITY", value_delimiter = ',')]
    ha_target: Vec<String>,
    /// With --speech home-assistant: the message type (announce or tts).
    #[arg(long, value_name = "TYPE", default_value = "announce")]
    ha_type: String,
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
        SpeechArg::HomeAssistant => Some(Box::new(
            HomeAssistantSink::new(&args.ha_url, &args.ha_service, args.ha_target.clone(), &args.ha_type)
                .map_err(|e| anyhow::anyhow!("{e}"))?,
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
    let scenario = load_job_scenario(args.scenario.as_ref())?;
    let mode = match args.mode {
        Some(ModeArg::OneWay) => Mode::OneWay,
        Some(ModeArg::Bidirectional) => Mode::Bidirectional,
        None => match scenario.mode().map_err(|e| anyhow::anyhow!("{}: {e}", scenario.name))? {
            ScenarioMode::OneWay => Mode::OneWay,
            ScenarioMode::Bidirectional => Mode::Bidirectional,
        },
    };
    let cfg = load_config(None)?;
    let verification = verification(args)?;
    let sink = sink(args)?;
    let tls = match (&args.tls_cert, &args.tls_key) {
        (Some(c), Some(k)) => {
            Some(hrc_comms::tls_config(c, k).map_err(|e| anyhow::anyhow!("--tls-cert/--tls-key: {e}"))?)
        }
        (None, None) => None,
        _ => bail!("give both --tls-cert and --tls-key, or neither"),
    };
    let listener = std::net::TcpListener::bind(args.voice_listen)
        .with_context(|| format!("cannot listen on {} (--voice-listen)", args.voice_listen))?;
    let endpoint = listener.local_addr()?;
    // Scripted, nothing needs to leave the process; otherwise the shell, lcm-spy and the
    // other tools reach the cell on liblcm's default bus.
    let lcm_url = lcm_url.or(args.scripted.then_some("memq://"));
    let lcm = Lcm::new(lcm_url)?;
    let stop = Arc::new(AtomicBool::new(false));
    let transcript = Arc::new(Transcript::new(true));
    eprintln!(
        "up: job {:?}, {} tasks, {} mode; voice endpoint {}://{endpoint}/ (verification {}); bus {}",
        scenario.name,
        scenario.tasks.len(),
        if mode == Mode::OneWay { "one-way" } else { "bidirectional" },
        if tls.is_some() { "https" } else { "http" },
        verification.what,
        lcm_url.unwrap_or("liblcm's default (udpm)")
    );
    let scripted = args.scripted.then(|| {
        let script = OperatorScript {
            reaction_s: args.reaction,
            accept: !args.reject,
            patience_s: 5.0,
            refusals_before_skip: 2,
            timeout_s: args.timeout,
        };
        (script, verification.signer.clone())
    });
    if !args.scripted {
        eprintln!("up: waiting for the operator (hrc shell, hrc say, or an Echo); Ctrl-C ends the run");
        let stop = stop.clone();
        std::thread::Builder::new().name("ctrl-c".into()).spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread().enable_all().build();
            if let Ok(rt) = rt {
                rt.block_on(async {
                    tokio::select! {
                        _ = tokio::signal::ctrl_c() => {}
                        _ = async { while !stop.load(Ordering::Relaxed) { tokio::time::sleep(Duration::from_millis(50)).await } } => {}
                    }
                });
            }
            stop.store(true, Ordering::Relaxed);
        })?;
    }
    let endpoint_cfg = {
        let mut e = hrc_comms::EndpointConfig::new(verification.verifier.clone());
        e.tls = tls;
        e
    };
    let mut opts = CellOptions::new(scenario, mode, endpoint_cfg, listener)?;
    opts.scene = default_scene();
    opts.cfg = cfg.clone();
    opts.pace = if args.pace == PaceArg::Realtime { Pace::RealTime } else { Pace::Lockstep };
    opts.twin_threads = args.twin_threads;
    opts.sink = sink;
    opts.scripted = scripted;
    if let Some(addr) = &args.rtde_listen {
        let r = hrc_bridge::sim_robot::SimRtdeRobot::bind(addr, None, false)?;
        eprintln!("simulated UR10e: RTDE on {} (read-only)", r.rtde_addr());
        opts.rtde = Some(r);
    }
    let name = opts.scenario.name.clone();
    let report = run_cell(opts, &lcm, &stop, &transcript)?;
    let (st, done) = (&report.stats, &report.done);
    println!("job summary");
    println!("  job               {name} ({})", if mode == Mode::OneWay { "one-way" } else { "bidirectional" });
    println!(
        "  tasks done        {} of {} ({} skipped)",
        done.iter().filter(|d| **d).count(),
        done.len(),
        st.tasks_skipped
    );
    println!("  twin checks       {}, proposals {}", st.checks, st.proposals);
    println!("  relaxations       {} accepted, {} rejected", st.relaxations_accepted, st.proposals_rejected);
    println!("  failed motions    {}", st.failures);
    println!("  time              {:.1} s wall, {:.1} s simulated", report.wall_s, report.sim.sim_time_s);
    println!(
        "  min clearance     {:.3} m (TurtleBot nominal {} m, floor {} m; operator {} m)",
        report.min_clearance_m,
        cfg.obstacles[0].clearance_m,
        cfg.obstacles[0].min_clearance_m,
        cfg.operator.separation_m
    );
    println!("  arm contacts      {} step(s)", report.contact_steps);
    println!(
        "  endpoint          {} answered, {} refused, {} reply timeouts",
        report.endpoint.answered.load(Ordering::Relaxed),
        report.endpoint.refused.load(Ordering::Relaxed),
        report.endpoint.reply_timeouts.load(Ordering::Relaxed)
    );
    match report.operator {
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
