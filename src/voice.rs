//! `hrc voice` (the decision layer, the skill endpoint and speech as one node) and
//! `hrc operator` (the scripted operator as its own process), and the voice options
//! `hrc up` shares with `hrc voice`.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_cell::nodes::{NodeReport, Operator, Voice};
use hrc_cell::operator::{OperatorScript, Transcript};
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::{ConsoleSink, EspeakSink, HomeAssistantSink, SpeechSink};
use hrc_decision::Mode;
use hrc_node::NodeKind;
use hrc_twin::Scene;

use crate::bus::{Global, run_alone};
use crate::nodes::{load_config, load_job_scenario};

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

/// The skill endpoint, its request verification and the speech sink.
#[derive(Debug, Clone, clap::Args)]
pub struct VoiceOptions {
    /// Address of the Alexa skill endpoint (put a TLS-terminating tunnel in front of it
    /// for a real Echo).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub voice_listen: SocketAddr,
    /// Serve HTTPS with this PEM certificate chain (with --tls-key).
    #[arg(long, value_name = "FILE")]
    pub tls_cert: Option<PathBuf>,
    /// The PEM private key of --tls-cert.
    #[arg(long, value_name = "FILE")]
    pub tls_key: Option<PathBuf>,
    /// Skill ids the endpoint accepts (comma-separated or repeated).
    #[arg(long = "skill-id", env = "HRC_SKILL_ID", value_delimiter = ',', value_name = "ID")]
    pub skill_ids: Vec<String>,
    /// PEM bundle of trusted roots for Alexa's certificate chains (default: the system's).
    #[arg(long, value_name = "FILE")]
    pub trust_roots: Option<PathBuf>,
    /// Trust only the local signer in DIR (made by `hrc signer new DIR`), whose requests
    /// a scripted operator in another process sends (`hrc operator --signer DIR`).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["trust_roots", "insecure_skip_verification"])]
    pub local_signer: Option<PathBuf>,
    /// Accept unsigned requests. For local testing only: every request logs a warning.
    #[arg(long)]
    pub insecure_skip_verification: bool,
    /// Robot-initiated speech.
    #[arg(long, value_enum, default_value_t = SpeechArg::Console)]
    pub speech: SpeechArg,
    /// With --speech espeak: write one WAV file per utterance here instead of playing.
    #[arg(long, value_name = "DIR")]
    pub speech_wav_dir: Option<PathBuf>,
    /// With --speech home-assistant: Home Assistant's address.
    #[arg(long, value_name = "URL", default_value = "http://127.0.0.1:8123")]
    pub ha_url: String,
    /// With --speech home-assistant: the notify service.
    #[arg(long, value_name = "SERVICE", default_value = "alexa_media")]
    pub ha_service: String,
    /// With --speech home-assistant: the target entities (comma-separated).
    #[arg(long, value_name = "ENTITY", value_delimiter = ',')]
    pub ha_target: Vec<String>,
    /// With --speech home-assistant: the message type (announce or tts).
    #[arg(long, value_name = "TYPE", default_value = "announce")]
    pub ha_type: String,
    /// Serve the operator panel, a web page with a live view of the cell, the dialog,
    /// the proposal and its path, Yes/No/Stop, job progress and node health, at
    /// 127.0.0.1:8090 (or --panel-listen). The URL with its token is printed.
    #[arg(long)]
    pub panel: bool,
    /// Where the operator panel listens (implies --panel). An address that is not
    /// loopback needs --panel-token.
    #[arg(long, value_name = "ADDR")]
    pub panel_listen: Option<SocketAddr>,
    /// The panel's token, at least 16 of A-Z a-z 0-9 . _ - (default: a random one,
    /// printed with the panel's URL). Every action on the panel needs it.
    #[arg(long, env = "HRC_PANEL_TOKEN", hide_env_values = true, value_name = "TOKEN")]
    pub panel_token: Option<String>,
    /// Frames per second of the panel's live view, rendered by MuJoCo within a quarter
    /// of one core at the lowest priority (0: no live view).
    #[arg(long, value_name = "FPS", default_value_t = 2.0)]
    pub panel_fps: f64,
    /// The scene camera of the panel's live view (default: overview).
    #[arg(long, value_name = "NAME")]
    pub panel_camera: Option<String>,
}

/// Where the panel listens by default.
pub const PANEL_DEFAULT: &str = "127.0.0.1:8090";

/// The operator panel `opts` ask for, bound, and the line that tells the operator where
/// to open it.
pub fn panel_options(opts: &VoiceOptions) -> anyhow::Result<Option<(hrc_panel::PanelOptions, String)>> {
    let addr = match (opts.panel, opts.panel_listen) {
        (_, Some(a)) => a,
        (true, None) => PANEL_DEFAULT.parse()?,
        (false, None) => return Ok(None),
    };
    hrc_panel::check_address(addr, opts.panel_token.is_some())?;
    let (token, generated) = match &opts.panel_token {
        Some(t) => (hrc_panel::Token::new(t.clone()).context("--panel-token")?, false),
        None => (hrc_panel::Token::generate(), true),
    };
    if !(opts.panel_fps.is_finite() && (0.0..=10.0).contains(&opts.panel_fps)) {
        bail!("--panel-fps must be in [0, 10], got {}", opts.panel_fps);
    }
    let live = (opts.panel_fps > 0.0).then(|| hrc_panel::LiveSetup {
        camera: opts.panel_camera.clone(),
        period: Duration::from_secs_f64(1.0 / opts.panel_fps),
        ..hrc_panel::LiveSetup::default()
    });
    let listener =
        std::net::TcpListener::bind(addr).with_context(|| format!("cannot listen on {addr} (--panel-listen)"))?;
    let bound = listener.local_addr()?;
    let line = if generated {
        format!("panel: open http://{bound}/#token={}", token.as_str())
    } else {
        format!("panel: open http://{bound}/ with your --panel-token")
    };
    Ok(Some((hrc_panel::PanelOptions { listener, token, live }, line)))
}

/// How the endpoint verifies requests, and the signer a scripted operator in this
/// process uses.
pub struct Verification {
    /// The verifier (`None`: verification off).
    pub verifier: Option<Arc<hrc_alexa_verify::Verifier>>,
    /// This run's own signer (a scripted operator in this process).
    pub signer: Option<Arc<LocalSigner>>,
    /// In words, for the start-up line.
    pub what: String,
}

/// The verification `opts` ask for; with `scripted`, a throw-away signer that only this
/// run trusts.
pub fn verification(opts: &VoiceOptions, scripted: bool) -> anyhow::Result<Verification> {
    if opts.insecure_skip_verification {
        return Ok(Verification { verifier: None, signer: None, what: "OFF (--insecure-skip-verification)".into() });
    }
    if let Some(dir) = &opts.local_signer {
        let v =
            hrc_comms::signer::verifier_for_dir(dir).with_context(|| format!("--local-signer {}", dir.display()))?;
        return Ok(Verification {
            verifier: Some(Arc::new(v)),
            signer: None,
            what: format!("on; trusting only the local signer in {}", dir.display()),
        });
    }
    if scripted {
        let dir = std::env::temp_dir().join(format!("hrc-local-signer-{}", std::process::id()));
        let signer = LocalSigner::generate(&dir, "amzn1.ask.skill.hrc-scripted")
            .context("making the scripted operator's signing certificate")?;
        let _ = std::fs::remove_dir_all(&dir);
        let verifier = signer.verifier()?;
        return Ok(Verification {
            verifier: Some(Arc::new(verifier)),
            signer: Some(Arc::new(signer)),
            what: "on; trusting only this run's local signer (scripted operator)".into(),
        });
    }
    if opts.skill_ids.is_empty() {
        bail!(
            "request verification needs the skill id: pass --skill-id amzn1.ask.skill.… (or set HRC_SKILL_ID); \
             for a scripted operator in another process, --local-signer DIR; for local testing only, \
             --insecure-skip-verification"
        );
    }
    let roots = match &opts.trust_roots {
        Some(p) => hrc_alexa_verify::load_trust_roots_file(p)?,
        None => hrc_alexa_verify::load_system_trust_roots()?,
    };
    let fetcher = hrc_alexa_verify::HttpsFetcher::new(&roots)?;
    let cfg = hrc_alexa_verify::VerifierConfig::new(opts.skill_ids.clone(), roots);
    let verifier = hrc_alexa_verify::Verifier::new(cfg, Arc::new(fetcher))?;
    Ok(Verification {
        verifier: Some(Arc::new(verifier)),
        signer: None,
        what: format!("on; skill id {}", opts.skill_ids.join(", ")),
    })
}

/// The speech sink `opts` ask for.
pub fn sink(opts: &VoiceOptions) -> anyhow::Result<Option<Box<dyn SpeechSink>>> {
    Ok(match opts.speech {
        SpeechArg::None => None,
        SpeechArg::Console => Some(Box::new(ConsoleSink)),
        SpeechArg::Espeak => Some(Box::new(EspeakSink::new("espeak-ng".into(), opts.speech_wav_dir.clone())?)),
        SpeechArg::HomeAssistant => Some(Box::new(HomeAssistantSink::new(
            &opts.ha_url,
            &opts.ha_service,
            opts.ha_target.clone(),
            &opts.ha_type,
        )?)),
    })
}

/// The endpoint's configuration: verification and TLS.
pub fn endpoint_config(opts: &VoiceOptions, v: &Verification) -> anyhow::Result<hrc_comms::EndpointConfig> {
    let tls = match (&opts.tls_cert, &opts.tls_key) {
        (Some(c), Some(k)) => {
            Some(hrc_comms::tls_config(c, k).map_err(|e| anyhow::anyhow!("--tls-cert/--tls-key: {e}"))?)
        }
        (None, None) => None,
        _ => bail!("give both --tls-cert and --tls-key, or neither"),
    };
    let mut e = hrc_comms::EndpointConfig::new(v.verifier.clone());
    e.limits.tls = tls;
    Ok(e)
}

/// The decision mode: `--mode`, else the scenario's.
pub fn mode(arg: Option<ModeArg>, scenario: &hrc_cell::job::JobScenario) -> anyhow::Result<Mode> {
    use hrc_cell::job::ScenarioMode;
    Ok(match arg {
        Some(ModeArg::OneWay) => Mode::OneWay,
        Some(ModeArg::Bidirectional) => Mode::Bidirectional,
        None => match scenario.mode().map_err(|e| anyhow::anyhow!("{}: {e}", scenario.name))? {
            ScenarioMode::OneWay => Mode::OneWay,
            ScenarioMode::Bidirectional => Mode::Bidirectional,
        },
    })
}

/// The mode's name.
pub fn mode_name(m: Mode) -> &'static str {
    if m == Mode::OneWay { "one-way" } else { "bidirectional" }
}

#[derive(Debug, clap::Args)]
pub struct VoiceArgs {
    /// Job scenario (default: the embedded scenarios/paper_job.toml).
    #[arg(long, value_name = "JOB")]
    scenario: Option<PathBuf>,
    /// Decision mode (default: the scenario's).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Cell configuration (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(flatten)]
    voice: VoiceOptions,
}

pub fn run_voice(global: &Global, args: &VoiceArgs) -> anyhow::Result<()> {
    let scenario = load_job_scenario(args.scenario.as_ref())?;
    let mode = mode(args.mode, &scenario)?;
    let cfg = load_config(args.config.as_ref())?;
    let verification = verification(&args.voice, false)?;
    let endpoint = endpoint_config(&args.voice, &verification)?;
    let sink = sink(&args.voice)?;
    let listener = std::net::TcpListener::bind(args.voice.voice_listen)
        .with_context(|| format!("cannot listen on {} (--voice-listen)", args.voice.voice_listen))?;
    let addr = listener.local_addr()?;
    let panel = panel_options(&args.voice)?;
    let mut decision = hrc_cell::cell::parts(
        &scenario,
        mode,
        &cfg,
        &Scene::Shipped,
        hrc_twin::PlantConfig::ideal(),
        (1, hrc_twin::RobotDynamics::NOMINAL),
        hrc_bus::now_utime(),
    )?
    .decision;
    decision.require_nodes(true);
    let bus = global.open(None)?;
    eprintln!(
        "voice: job {:?}, {} tasks, {} mode; endpoint {}://{addr}/ (verification {}); bus {}",
        scenario.name,
        scenario.tasks.len(),
        mode_name(mode),
        if endpoint.limits.tls.is_some() { "https" } else { "http" },
        verification.what,
        bus.url
    );
    let panel = panel.map(|(p, line)| {
        eprintln!("{line}");
        p.with_twin(hrc_panel::TwinModel {
            scene: Scene::Shipped,
            cfg: cfg.clone(),
            dynamics: hrc_twin::RobotDynamics::NOMINAL,
        })
    });
    let node = Voice { decision: Some(decision), endpoint, listener, sink, panel };
    if let NodeReport::Voice(v) = run_alone(&bus, node)?
        && let Some((stats, done)) = v.decision
    {
        eprintln!("voice stopped: {} of {} tasks done; {stats:?}", done.iter().filter(|d| **d).count(), done.len());
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct OperatorArgs {
    /// The voice endpoint: http://HOST:PORT/ or HOST:PORT.
    #[arg(long, value_name = "URL")]
    endpoint: String,
    /// The job scenario the voice node runs (its mode decides which nodes the operator
    /// waits for; default: the embedded paper job).
    #[arg(long, value_name = "JOB")]
    scenario: Option<PathBuf>,
    /// Decision mode of the cell (default: the scenario's).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Sign requests with the local signer in DIR (`hrc signer new DIR`; the endpoint
    /// runs with --local-signer DIR). Without it requests go unsigned, which only an
    /// endpoint with --insecure-skip-verification accepts.
    #[arg(long, value_name = "DIR")]
    signer: Option<PathBuf>,
    /// Answer proposals with no.
    #[arg(long)]
    reject: bool,
    /// Reaction time, s.
    #[arg(long, default_value_t = 1.0)]
    reaction: f64,
    /// Give up after this much wall time, s.
    #[arg(long, default_value_t = 300.0)]
    timeout: f64,
    /// How long to wait for the voice node, the controller and the twin on the bus, s.
    #[arg(long, default_value_t = 60.0)]
    wait: f64,
    /// Cell configuration, for the clearances observed on the bus (default: the embedded
    /// config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Print the job summary as one JSON object on exit.
    #[arg(long)]
    json: bool,
}

/// `http://HOST:PORT/…` or `HOST:PORT` as a socket address.
fn endpoint_addr(s: &str) -> anyhow::Result<SocketAddr> {
    if s.starts_with("https://") {
        bail!("--endpoint {s}: the scripted operator speaks plain HTTP; run the endpoint without TLS for it");
    }
    let rest = s.strip_prefix("http://").unwrap_or(s);
    let hostport = rest.split('/').next().unwrap_or(rest);
    use std::net::ToSocketAddrs;
    hostport
        .to_socket_addrs()
        .with_context(|| format!("--endpoint {s}: expected http://HOST:PORT/"))?
        .next()
        .with_context(|| format!("--endpoint {s}: no address"))
}

/// Prints a job summary as text.
pub fn print_summary(s: &hrc_cell::observer::JobSummary) {
    println!("job summary (from the bus)");
    println!("  tasks done        {} of {}", s.tasks_done, s.tasks_total);
    println!("  relaxations       {} accepted, {} rejected", s.relaxations_accepted, s.relaxations_rejected);
    println!("  failed motions    {}", s.failed_motions);
    for (name, d) in &s.min_clearance_m {
        println!("  min clearance     {d:.3} m to the {}", name.replace('_', " "));
    }
    println!("  min separation    {:.3} m to the operator", s.min_operator_distance_m);
    println!("  wall time         {:.1} s", s.wall_time_s);
}

pub fn run_operator(global: &Global, args: &OperatorArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    if !(args.reaction.is_finite() && args.reaction >= 0.0) {
        bail!("--reaction must be a non-negative number of seconds");
    }
    if !(args.wait.is_finite() && args.wait > 0.0) {
        bail!("--wait must be a positive number of seconds");
    }
    let endpoint = endpoint_addr(&args.endpoint)?;
    let scenario = load_job_scenario(args.scenario.as_ref())?;
    let mode = mode(args.mode, &scenario)?;
    let cfg = load_config(args.config.as_ref())?;
    let signer = match &args.signer {
        None => {
            eprintln!("operator: no --signer: requests go unsigned (only an endpoint without verification takes them)");
            None
        }
        Some(dir) => Some(Arc::new(LocalSigner::load(dir).with_context(|| format!("--signer {}", dir.display()))?)),
    };
    let mut wait_for = vec![NodeKind::Voice, NodeKind::Controller];
    if mode == Mode::Bidirectional {
        wait_for.push(NodeKind::Twin);
    }
    let bus = global.open(None)?;
    eprintln!(
        "operator: talking to http://{endpoint}/ on job {:?} ({} mode), bus {}",
        scenario.name,
        mode_name(mode),
        bus.url
    );
    let node = Operator {
        endpoint,
        signer,
        script: OperatorScript {
            reaction_s: args.reaction,
            accept: !args.reject,
            patience_s: 5.0,
            refusals_before_skip: 2,
            timeout_s: args.timeout,
        },
        transcript: Arc::new(Transcript::new(true)),
        cfg,
        wait_for,
        wait_timeout: Duration::from_secs_f64(args.wait),
    };
    let NodeReport::Operator(r) = run_alone(&bus, node)? else { bail!("the operator did not report") };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r.summary.to_json())?);
    } else {
        print_summary(&r.summary);
    }
    if !r.result.job_ended {
        eprintln!("operator: the job did not reach its end");
        std::process::exit(2);
    }
    Ok(())
}
