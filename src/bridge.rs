//! `hrc bridge ur` and `hrc bridge natnet`: the hardware bridges onto the bus.

use std::net::Ipv4Addr;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_bridge::Calibration;
use hrc_bridge::natnet::NatNetBridgeConfig;
use hrc_bridge::ur::UrBridgeConfig;
use hrc_cell::nodes::{NatNetBridge, NodeReport, UrBridge};
use hrc_natnet::client::{ClientConfig, Transport};

use crate::bus::{Global, run_alone};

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
    /// `[transform]` rotation_wxyz, translation_m and `[bodies]` "Motive name" = "scene name");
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

/// The UR bridge's settings: the robot at `host` (RTDE on `port`, the program uploaded
/// to `script_port` unless `upload` is false).
pub fn ur_config(
    host: &str,
    port: u16,
    script_port: u16,
    upload: bool,
    timeout: f64,
    retry: f64,
) -> anyhow::Result<UrBridgeConfig> {
    for (name, v) in [("timeout", timeout), ("retry", retry)] {
        if !(v.is_finite() && v > 0.0 && v <= 60.0) {
            bail!("--{name} must be in (0, 60] s, got {v}");
        }
    }
    if host.is_empty() || host.contains(':') && !host.starts_with('[') {
        bail!("--host takes the address only (the port is --port), got {host:?}");
    }
    Ok(UrBridgeConfig {
        rtde_addr: format!("{host}:{port}"),
        script_addr: upload.then(|| format!("{host}:{script_port}")),
        script: hrc_bridge::ur::script_config(),
        timeout: Duration::from_secs_f64(timeout),
        retry: Duration::from_secs_f64(retry),
    })
}

/// Where Motive is and how its stream arrives.
#[derive(Debug, Clone)]
pub struct NatNetTarget {
    /// Motive's address.
    pub server: Ipv4Addr,
    /// This machine's address facing it.
    pub local: Ipv4Addr,
    /// Motive's command port.
    pub command_port: u16,
    /// The data port.
    pub data_port: u16,
    /// Unicast, multicast, or as Motive says.
    pub transport: TransportArg,
    /// The multicast group.
    pub multicast_group: Ipv4Addr,
    /// Capture frame to world, names.
    pub calibration: Option<PathBuf>,
    /// NatNet bitstream to ask for (MAJOR.MINOR).
    pub bitstream: Option<String>,
    /// Wait between connection attempts, s.
    pub retry: f64,
}

impl NatNetTarget {
    /// Motive at `server`, seen from `local`, with the defaults of `hrc bridge natnet`.
    pub fn new(server: Ipv4Addr, local: Ipv4Addr) -> NatNetTarget {
        NatNetTarget {
            server,
            local,
            command_port: hrc_natnet::DEFAULT_COMMAND_PORT,
            data_port: hrc_natnet::DEFAULT_DATA_PORT,
            transport: TransportArg::Follow,
            multicast_group: hrc_natnet::DEFAULT_MULTICAST_GROUP,
            calibration: None,
            bitstream: None,
            retry: 1.0,
        }
    }

    /// The NatNet bridge's settings.
    pub fn config(&self) -> anyhow::Result<NatNetBridgeConfig> {
        if !(self.retry.is_finite() && self.retry > 0.0 && self.retry <= 60.0) {
            bail!("--retry must be in (0, 60] s, got {}", self.retry);
        }
        if self.transport == TransportArg::Multicast && !self.multicast_group.is_multicast() {
            bail!("the multicast group {} is not a multicast address", self.multicast_group);
        }
        let calibration = match &self.calibration {
            None => Calibration::identity(),
            Some(p) => {
                let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
                Calibration::from_toml(&text).with_context(|| format!("in {}", p.display()))?
            }
        };
        let mut client = ClientConfig::new(self.server, self.local);
        client.command_port = self.command_port;
        client.data_port = self.data_port;
        client.transport = match self.transport {
            TransportArg::Follow => Transport::FollowServer,
            TransportArg::Unicast => Transport::Unicast,
            TransportArg::Multicast => Transport::Multicast { group: self.multicast_group },
        };
        if let Some(v) = &self.bitstream {
            let (major, minor) = v
                .split_once('.')
                .and_then(|(a, b)| Some((a.parse::<u8>().ok()?, b.parse::<u8>().ok()?)))
                .with_context(|| format!("--bitstream {v}: expected MAJOR.MINOR, e.g. 4.1"))?;
            client.bitstream_version = Some(hrc_natnet::Version::new(major, minor));
        }
        Ok(NatNetBridgeConfig { client, calibration, retry: Duration::from_secs_f64(self.retry) })
    }
}

pub fn run(global: &Global, cmd: &BridgeCommand) -> anyhow::Result<()> {
    match cmd {
        BridgeCommand::Natnet(args) => run_natnet(global, args),
        BridgeCommand::Ur(args) => run_ur(global, args),
    }
}

fn run_ur(global: &Global, args: &UrArgs) -> anyhow::Result<()> {
    if args.print_program {
        print!("{}", hrc_rtde::script::program(&hrc_bridge::ur::script_config())?);
        return Ok(());
    }
    let cfg = ur_config(&args.host, args.port, args.script_port, !args.no_upload, args.timeout, args.retry)?;
    let bus = global.open(None)?;
    eprintln!(
        "ur bridge: RTDE at {}, states to {}, commands from {} (one controller at a time), status on {} (Ctrl-C stops)",
        cfg.rtde_addr,
        hrc_msgs::channels::UR10E_STATE,
        hrc_msgs::channels::JOINT_VELOCITY_COMMAND,
        hrc_msgs::channels::BRIDGE_STATUS
    );
    if let NodeReport::BridgeUr(stats) = run_alone(&bus, UrBridge { cfg })? {
        eprintln!("ur bridge stopped: {stats:?}");
    }
    Ok(())
}

fn run_natnet(global: &Global, args: &NatNetArgs) -> anyhow::Result<()> {
    let target = NatNetTarget {
        server: args.server,
        local: args.local,
        command_port: args.command_port,
        data_port: args.data_port,
        transport: args.transport,
        multicast_group: args.multicast_group,
        calibration: args.calibration.clone(),
        bitstream: args.bitstream.clone(),
        retry: args.retry,
    };
    let cfg = target.config()?;
    let bus = global.open(None)?;
    eprintln!(
        "natnet bridge: Motive at {}:{} ({:?}), frames to {}, status on {} (Ctrl-C stops)",
        args.server,
        args.command_port,
        args.transport,
        hrc_msgs::channels::MOCAP,
        hrc_msgs::channels::BRIDGE_STATUS
    );
    if let NodeReport::BridgeNatnet(stats) = run_alone(&bus, NatNetBridge { cfg })? {
        eprintln!("natnet bridge stopped: {stats:?}");
    }
    Ok(())
}
