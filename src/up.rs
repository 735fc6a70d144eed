//! `hrc up`: the whole cell in one process on one bus — the robot (the simulated UR10e
//! and its mocap, or a UR10e over RTDE and Motive over NatNet), the live controller,
//! the twin, the decision layer, the voice endpoint and the speech sinks — on the
//! embedded default job (the paper's). With `--scripted` a simulated operator runs the
//! job by talking to the endpoint over HTTP; without it the operator uses `hrc shell`,
//! `hrc say` or a real Echo. A cell file (`--cell FILE`) says the same as the flags for
//! a real cell, and which of the nodes run in this process.

use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::Ordering;

use anyhow::{Context, bail};
use hrc_bus::auth::CellKey;
use hrc_cell::cell::{CellOptions, Mocap, Robot, run_cell};
use hrc_cell::cellfile::CellFile;
use hrc_cell::operator::{OperatorScript, Transcript};
use hrc_node::{NodeKind, Shutdown};
use hrc_sim::SimRtdeRobot;

use crate::bridge::{NatNetTarget, TransportArg, ur_config};
use crate::bus::{Global, stop_on_ctrl_c};
use crate::nodes::{PaceArg, load_config, load_job_scenario};
use crate::voice::{
    ModeArg, SpeechArg, VoiceOptions, endpoint_config, mode, mode_name, panel_options, print_summary, sink,
    verification,
};

#[derive(Debug, clap::Args)]
pub struct UpArgs {
    /// Job scenario (default: the embedded scenarios/paper_job.toml).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Decision mode (default: the scenario's).
    #[arg(long, value_enum)]
    mode: Option<ModeArg>,
    /// Cell configuration (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The robot's calibration fitted to a log (`hrc calibrate --out FILE`; default: the
    /// scene's nominal model): the twin's model of the robot, and the command latency the
    /// controller's tracking check allows for. A cell file gives it as `[cell]
    /// calibration`. (`--calibration` is the mocap's.)
    #[arg(long, value_name = "FILE")]
    twin_calibration: Option<PathBuf>,
    /// A cell file (see config/cell-ur10e.toml): which nodes run here, the robot's and
    /// Motive's addresses, the bus, the calibration and the voice settings, instead of
    /// the flags.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["robot", "mocap", "scenario", "mode", "config", "twin_calibration"])]
    cell: Option<PathBuf>,
    /// The robot: `sim` (the simulated UR10e) or `ur:HOST[:PORT]` (a UR10e over RTDE,
    /// port 30004 by default; the program goes to port 30003).
    #[arg(long, value_name = "sim|ur:HOST[:PORT]", default_value = "sim")]
    robot: String,
    /// The mocap: `sim` (the simulated robot's) or `natnet:SERVER[,LOCAL]` (Motive at
    /// SERVER, seen from this machine's LOCAL address; multicast or unicast as Motive
    /// says).
    #[arg(long, value_name = "sim|natnet:SERVER[,LOCAL]", default_value = "sim")]
    mocap: String,
    /// With --mocap natnet: the calibration (capture frame to world, Motive names to
    /// scene names; see `hrc bridge natnet --help`).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Also serve the simulated robot's state over RTDE here (e.g. 127.0.0.1:30004, as a
    /// UR10e controller does), read-only: ur_rtde's RTDEReceiveInterface or any RTDE
    /// client can watch the cell's arm.
    #[arg(long, value_name = "ADDR")]
    rtde_listen: Option<String>,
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
    /// With --scripted: print the job summary as one JSON object (from the bus, as
    /// `hrc operator --json` does).
    #[arg(long, requires = "scripted")]
    json: bool,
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
    #[command(flatten)]
    voice: VoiceOptions,
}

/// `ur:HOST[:PORT]` as the bridge's settings (`None` for `sim`).
fn robot_arg(s: &str) -> anyhow::Result<Option<hrc_bridge::ur::UrBridgeConfig>> {
    if s == "sim" {
        return Ok(None);
    }
    let Some(rest) = s.strip_prefix("ur:") else { bail!("--robot {s:?}: expected sim or ur:HOST[:PORT]") };
    let (host, port) = match rest.rsplit_once(':') {
        Some((h, p)) if !h.is_empty() => {
            (h, p.parse::<u16>().ok().filter(|p| *p > 0).with_context(|| format!("--robot {s:?}: bad port {p:?}"))?)
        }
        _ => (rest, hrc_rtde::client::RTDE_PORT),
    };
    Ok(Some(ur_config(host, port, hrc_rtde::script::REALTIME_PORT, true, 1.0, 1.0)?))
}

/// `natnet:SERVER[,LOCAL]` as the bridge's target (`None` for `sim`).
fn mocap_arg(s: &str) -> anyhow::Result<Option<NatNetTarget>> {
    if s == "sim" {
        return Ok(None);
    }
    let Some(rest) = s.strip_prefix("natnet:") else { bail!("--mocap {s:?}: expected sim or natnet:SERVER[,LOCAL]") };
    let (server, local) = rest.split_once(',').unwrap_or((rest, "0.0.0.0"));
    let ip = |v: &str, what: &str| {
        v.parse::<Ipv4Addr>().with_context(|| format!("--mocap {s:?}: {what} {v:?} is not an IPv4 address"))
    };
    Ok(Some(NatNetTarget::new(ip(server, "server")?, ip(local, "local address")?)))
}

/// The speech option of a cell file.
fn speech_of(name: &str) -> SpeechArg {
    match name {
        "espeak" => SpeechArg::Espeak,
        "home-assistant" => SpeechArg::HomeAssistant,
        "none" => SpeechArg::None,
        _ => SpeechArg::Console,
    }
}

pub fn run(global: &Global, args: &UpArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    if !(args.reaction.is_finite() && args.reaction >= 0.0) {
        bail!("--reaction must be a non-negative number of seconds");
    }
    let file = args.cell.as_ref().map(|p| CellFile::read(p)).transpose()?;
    // What the cell file says, else the flags.
    let (scenario_path, config_path, mode_arg) = match &file {
        Some(f) => (
            f.cell.job.clone(),
            f.cell.config.clone(),
            f.cell.mode.as_deref().map(|m| if m == "one-way" { ModeArg::OneWay } else { ModeArg::Bidirectional }),
        ),
        None => (args.scenario.clone(), args.config.clone(), args.mode),
    };
    let mut voice = args.voice.clone();
    if let Some(v) = file.as_ref().and_then(|f| f.voice.as_ref()) {
        voice.voice_listen = v.listen;
        voice.skill_ids.clone_from(&v.skill_id);
        voice.trust_roots.clone_from(&v.trust_roots);
        voice.tls_cert.clone_from(&v.tls_cert);
        voice.tls_key.clone_from(&v.tls_key);
        voice.speech = speech_of(&v.speech);
        if let Some(u) = &v.ha_url {
            voice.ha_url.clone_from(u);
        }
        if let Some(svc) = &v.ha_service {
            voice.ha_service.clone_from(svc);
        }
        voice.ha_target.clone_from(&v.ha_target);
    }
    let (ur, natnet) = match &file {
        Some(f) => (
            f.robot.as_ref().map(|r| ur_config(&r.host, r.rtde_port, r.script_port, r.upload, 1.0, 1.0)).transpose()?,
            f.mocap
                .as_ref()
                .map(|m| NatNetTarget {
                    command_port: m.command_port,
                    data_port: m.data_port,
                    transport: match m.transport.as_str() {
                        "unicast" => TransportArg::Unicast,
                        "multicast" => TransportArg::Multicast,
                        _ => TransportArg::Follow,
                    },
                    multicast_group: m.multicast_group,
                    calibration: m.calibration.clone(),
                    ..NatNetTarget::new(m.server, m.local)
                })
                .map(|t| t.config())
                .transpose()?,
        ),
        None => (
            robot_arg(&args.robot)?,
            mocap_arg(&args.mocap)?
                .map(|mut t| {
                    t.calibration.clone_from(&args.calibration);
                    t.config()
                })
                .transpose()?,
        ),
    };
    if ur.is_some() && natnet.is_none() {
        bail!("a real robot needs a real capture system: add --mocap natnet:SERVER[,LOCAL]");
    }
    if ur.is_some() && args.rtde_listen.is_some() {
        bail!("--rtde-listen serves the simulated robot's RTDE; with --robot ur the robot serves its own");
    }
    let scenario = load_job_scenario(scenario_path.as_ref())?;
    let mode = mode(mode_arg, &scenario)?;
    let cfg = load_config(config_path.as_ref())?;
    let verification = verification(&voice, args.scripted)?;
    let endpoint_cfg = endpoint_config(&voice, &verification)?;
    let sink = sink(&voice)?;
    let listener = std::net::TcpListener::bind(voice.voice_listen)
        .with_context(|| format!("cannot listen on {} (--voice-listen)", voice.voice_listen))?;
    let endpoint = listener.local_addr()?;
    let panel = panel_options(&voice)?;
    // Scripted, nothing needs to leave the process; otherwise the shell, lcm-spy and the
    // other tools reach the cell on the bus.
    let file_global;
    let global = match &file {
        Some(f) => {
            file_global = Global {
                lcm_url: global.lcm_url.clone().or_else(|| f.bus.url.clone()),
                key: global.key.clone().or_else(|| f.bus.key.clone()),
                ..global.clone()
            };
            &file_global
        }
        None => global,
    };
    let default_url = args.scripted.then_some("memq://");
    let url = global.url(default_url);
    // A scripted run on memq is this process alone: it signs with a key of its own.
    let (lcm, key) = if url.starts_with("memq") && global.key.is_none() {
        (hrc_bus::Lcm::new(Some(&url))?, Some(Arc::new(CellKey::generate()?.0)))
    } else {
        let b = global.open(default_url)?;
        (b.lcm, b.key)
    };
    let shutdown = Shutdown::new();
    let transcript = Arc::new(Transcript::new(true));
    eprintln!(
        "up: job {:?}, {} tasks, {} mode; voice endpoint {}://{endpoint}/ (verification {}); bus {url}{}",
        scenario.name,
        scenario.tasks.len(),
        mode_name(mode),
        if endpoint_cfg.limits.tls.is_some() { "https" } else { "http" },
        verification.what,
        match &key {
            Some(k) => format!(", cell key {}", k.fingerprint()),
            None => String::new(),
        }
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
    let panel = panel.map(|(p, line)| {
        eprintln!("{line}");
        p
    });
    if !args.scripted {
        eprintln!("up: waiting for the operator (hrc shell, hrc say, or an Echo); Ctrl-C ends the run");
    }
    stop_on_ctrl_c(&shutdown)?;
    let mut opts = CellOptions::new(scenario, mode, endpoint_cfg, listener)?;
    opts.cfg = cfg.clone();
    opts.scene = hrc_twin::Scene::file_or_shipped(file.as_ref().and_then(|f| f.cell.scene.clone()));
    opts.twin_threads = args.twin_threads;
    let calibration = match &file {
        Some(f) => f.cell.calibration.clone(),
        None => args.twin_calibration.clone(),
    };
    opts.robot_dynamics = crate::nodes::load_dynamics(calibration.as_ref())?;
    opts.sink = sink;
    opts.scripted = scripted;
    opts.transcript = transcript;
    opts.key = key;
    opts.panel = panel;
    match ur {
        Some(ur) => {
            opts.robot = Robot::Ur(ur);
            opts.nodes = vec![NodeKind::BridgeUr, NodeKind::Controller, NodeKind::Twin, NodeKind::Voice];
        }
        None => {
            let rtde = match &args.rtde_listen {
                Some(addr) => {
                    let r = SimRtdeRobot::bind(addr, None, false)?;
                    eprintln!("simulated UR10e: RTDE on {} (read-only)", r.rtde_addr());
                    Some(Box::new(r))
                }
                None => None,
            };
            opts.robot = Robot::Sim { plant: hrc_twin::PlantConfig::ideal(), pace: args.pace.pace(), rtde };
        }
    }
    if let Some(n) = natnet {
        opts.mocap = Mocap::NatNet(Box::new(n));
        opts.nodes.push(NodeKind::BridgeNatnet);
    }
    if let Some(f) = &file {
        opts.nodes.clone_from(&f.nodes);
    }
    let name = opts.scenario.name.clone();
    let report = run_cell(opts, &lcm, &shutdown)?;
    if args.json {
        if let Some(op) = &report.operator {
            println!("{}", serde_json::to_string_pretty(&op.summary.to_json())?);
        }
    } else {
        println!("job summary");
        println!("  job               {name} ({})", mode_name(mode));
        if let Some(d) = &report.decision {
            let st = &d.stats;
            println!(
                "  tasks done        {} of {} ({} skipped)",
                d.done.iter().filter(|x| **x).count(),
                d.done.len(),
                st.tasks_skipped
            );
            println!("  twin checks       {}, proposals {}", st.checks, st.proposals);
            println!("  relaxations       {} accepted, {} rejected", st.relaxations_accepted, st.proposals_rejected);
            println!("  failed motions    {}", st.failures);
        }
        match &report.sim {
            Some(sim) => println!("  time              {:.1} s wall, {:.1} s simulated", report.wall_s, sim.sim_time_s),
            None => println!("  time              {:.1} s wall", report.wall_s),
        }
        println!(
            "  min clearance     {:.3} m seen on the bus (TurtleBot nominal {} m, floor {} m); operator {:.3} m (at least {} m)",
            report.min_clearance_m,
            cfg.obstacles[0].clearance_m,
            cfg.obstacles[0].min_clearance_m,
            report.min_operator_distance_m,
            cfg.operator.separation_m
        );
        if report.sim.is_some() {
            println!("  arm contacts      {} step(s)", report.contact_steps);
        }
        println!(
            "  endpoint          {} answered, {} refused, {} reply timeouts",
            report.endpoint.answered.load(Ordering::Relaxed),
            report.endpoint.refused.load(Ordering::Relaxed),
            report.endpoint.reply_timeouts.load(Ordering::Relaxed)
        );
        if let Some(op) = &report.operator {
            let r = &op.result;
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
            print_summary(&op.summary);
        }
    }
    if let Some(op) = &report.operator
        && !op.result.job_ended
    {
        eprintln!("up: the job did not reach its end");
        std::process::exit(2);
    }
    Ok(())
}
