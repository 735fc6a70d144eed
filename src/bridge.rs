//! `hrc bridge ur` and `hrc bridge natnet`: the hardware bridges onto the bus.

use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_bridge::Calibration;
use hrc_bridge::natnet::NatNetBridgeConfig;
use hrc_bus::Lcm;
use hrc_natnet::client::{ClientConfig, Transport};

/// Which bridge.
#[derive(Debug, clap::Subcommand)]
pub enum BridgeCommand {
    /// A UR10e (or `hrc sim --rtde-listen`) over RTDE: state at 500 Hz → `HRC_UR10E_STATE`,
    /// `HRC_JOINT_VELOCITY_COMMAND` → the robot through an uploaded speedj program with the
    /// robot's watchdog (50 Hz); forwards only while the robot runs in normal safety mode
    /// and never a command past its validity; health on `HRC_BRIDGE_STATUS`; reconnects.
    Ur(UrArgs),
    /// OptiTrack Motive over NatNet 3.x/4.x → `HRC_MOCAP` (world frame, scene names),
    /// health on `HRC_BRIDGE_STATUS`; reconnects when the stream falls silent.
    Natnet(NatNetArgs),
}

#[derive(Debug, clap::Args)]
pub struct UrArgs {
    /// The robot's address.
    #[arg(long)]
    host: String,
    /// Its RTDE port.
    #[arg(long, default_value_t = hrc_rtde::client::RTDE_PORT)]
    port: u16,
    /// The port the program is uploaded to (the robot's realtime interface).
    #[arg(long, default_value_t = hrc_rtde::script::REALTIME_PORT)]
    script_port: u16,
    /// Do not upload the program (it is started on the teach pendant instead); commands
    /// are forwarded only while it reports ready.
    #[arg(long)]
    no_upload: bool,
    /// Connect and reply timeout, s.
    #[arg(long, default_value_t = 1.0)]
    timeout: f64,
    /// Wait between connection attempts, s.
    #[arg(long, default_value_t = 1.0)]
    retry: f64,
    /// Print the program that would be uploaded and exit.
    #[arg(long)]
    print_program: bool,
}

/// How frames arrive.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum TransportArg {
    /// As Motive's SERVERINFO says (its multicast group, or unicast).
    Follow,
    /// Unicast: frames on the command socket, keep-alives sent every second.
    Unicast,
    /// Multicast to --multicast-group on --data-port, whatever Motive says.
    Multicast,
}

#[derive(Debug, clap::Args)]
pub struct NatNetArgs {
    /// Motive's address.
    #[arg(long, default_value_t = Ipv4Addr::LOCALHOST)]
    server: Ipv4Addr,
    /// This machine's address on the interface facing Motive (binds, joins multicast).
    #[arg(long, default_value_t = Ipv4Addr::LOCALHOST)]
    local: Ipv4Addr,
    /// Motive's command port.
    #[arg(long, default_value_t = hrc_natnet::DEFAULT_COMMAND_PORT)]
    command_port: u16,
    /// The multicast data port.
    #[arg(long, default_value_t = hrc_natnet::DEFAULT_DATA_PORT)]
    data_port: u16,
    /// Unicast or multicast.
    #[arg(long, value_enum, default_value_t = TransportArg::Follow)]
    transport: TransportArg,
    /// Multicast group (with --transport multicast).
    #[arg(long, default_value_t = hrc_natnet::DEFAULT_MULTICAST_GROUP)]
    multicast_group: Ipv4Addr,
    /// Capture frame to world frame and Motive names to scene names (TOML with
    /// [transform] rotation_wxyz, translation_m and [bodies] "Motive name" = "scene name");
    /// default: identity, names as streamed.
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Ask for this NatNet bitstream version in CONNECT (4.x servers), e.g. 4.1.
    #[arg(long, value_name = "MAJOR.MINOR")]
    bitstream: Option<String>,
    /// Wait between connection attempts, s.
    #[arg(long, default_value_t = 1.0)]
    retry: f64,
}

/// A flag that Ctrl-C (SIGINT) sets, so that a bridge ends with a final status (the
/// controller learns at once instead of after its timeout) and its counters.
fn stop_on_ctrl_c() -> anyhow::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    std::thread::spawn(move || {
        if rt.block_on(tokio::signal::ctrl_c()).is_ok() {
            flag.store(true, Ordering::Relaxed);
        }
    });
    Ok(stop)
}

pub fn run(lcm_url: Option<&str>, cmd: &BridgeCommand) -> anyhow::Result<()> {
    match cmd {
        BridgeCommand::Natnet(args) => run_natnet(lcm_url, args),
        BridgeCommand::Ur(args) => run_ur(lcm_url, args),
    }
}

fn run_ur(lcm_url: Option<&str>, args: &UrArgs) -> anyhow::Result<()> {
    let script = hrc_bridge::ur::script_config();
    if args.print_program {
        print!("{}", hrc_rtde::script::program(&script)?);
        return Ok(());
    }
    for (name, v) in [("--timeout", args.timeout), ("--retry", args.retry)] {
        if !(v.is_finite() && v > 0.0 && v <= 60.0) {
            bail!("{name} must be in (0, 60] s, got {v}");
        }
    }
    if args.host.is_empty() || args.host.contains(':') && !args.host.starts_with('[') {
        bail!("--host takes the address only (the port is --port), got {:?}", args.host);
    }
    let cfg = hrc_bridge::ur::UrBridgeConfig {
        rtde_addr: format!("{}:{}", args.host, args.port),
        script_addr: (!args.no_upload).then(|| format!("{}:{}", args.host, args.script_port)),
        script,
        timeout: Duration::from_secs_f64(args.timeout),
        retry: Duration::from_secs_f64(args.retry),
    };
    let lcm = Lcm::new(lcm_url)?;
    eprintln!(
        "ur bridge: RTDE at {}, states to {}, commands from {}, status on {} (Ctrl-C stops)",
        cfg.rtde_addr,
        hrc_msgs::channels::UR10E_STATE,
        hrc_msgs::channels::JOINT_VELOCITY_COMMAND,
        hrc_msgs::channels::BRIDGE_STATUS
    );
    let stop = stop_on_ctrl_c()?;
    let stats = hrc_bridge::ur::run(&lcm, &cfg, &stop)?;
    eprintln!("ur bridge stopped: {stats:?}");
    Ok(())
}

fn run_natnet(lcm_url: Option<&str>, args: &NatNetArgs) -> anyhow::Result<()> {
    if !(args.retry.is_finite() && args.retry > 0.0 && args.retry <= 60.0) {
        bail!("--retry must be in (0, 60] s, got {}", args.retry);
    }
    if args.transport == TransportArg::Multicast && !args.multicast_group.is_multicast() {
        bail!("--multicast-group {} is not a multicast address", args.multicast_group);
    }
    let calibration = match &args.calibration {
        None => Calibration::identity(),
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            Calibration::from_toml(&text).with_context(|| format!("in {}", p.display()))?
        }
    };
    let mut client = ClientConfig::new(args.server, args.local);
    client.command_port = args.command_port;
    client.data_port = args.data_port;
    client.transport = match args.transport {
        TransportArg::Follow => Transport::FollowServer,
        TransportArg::Unicast => Transport::Unicast,
        TransportArg::Multicast => Transport::Multicast { group: args.multicast_group },
    };
    if let Some(v) = &args.bitstream {
        let (major, minor) = v
            .split_once('.')
            .and_then(|(a, b)| Some((a.parse::<u8>().ok()?, b.parse::<u8>().ok()?)))
            .with_context(|| format!("--bitstream {v}: expected MAJOR.MINOR, e.g. 4.1"))?;
        client.bitstream_version = Some(hrc_natnet::Version::new(major, minor));
    }
    let cfg = NatNetBridgeConfig { client, calibration, retry: Duration::from_secs_f64(args.retry) };
    let lcm = Lcm::new(lcm_url)?;
    eprintln!(
        "natnet bridge: Motive at {}:{} ({:?}), frames to {}, status on {} (Ctrl-C stops)",
        args.server,
        args.command_port,
        args.transport,
        hrc_msgs::channels::MOCAP,
        hrc_msgs::channels::BRIDGE_STATUS
    );
    let stop = stop_on_ctrl_c()?;
    let stats = hrc_bridge::natnet::run(&lcm, &cfg, &stop)?;
    eprintln!("natnet bridge stopped: {stats:?}");
    Ok(())
}
