//! The UR10e bridge: RTDE state → `HRC_UR10E_STATE`; `HRC_JOINT_VELOCITY_COMMAND` → the
//! robot, through the uploaded URScript program that drives `speedj` from input registers
//! (`hrc_rtde::script`), with the robot's own watchdog; health on `HRC_BRIDGE_STATUS`.
//!
//! Per connection: protocol v2, the controller's version (500 Hz from e-Series on, 125 Hz
//! before), the output recipe [`OUTPUTS`], the input recipe of the program, start, HOLD
//! streamed at once (the program's watchdog is fed before it runs), then the program is
//! uploaded. After that every data package is answered by one input package: SPEEDJ with
//! the newest bus command if [`forwarding`] allows it and the command has not expired
//! (its `valid_until_utime`), HOLD otherwise. A lost connection is reported and retried;
//! `NOT_FOUND`/`IN_USE` answers are reported with the field's name.

use std::time::{Duration, Instant};

use hrc_bus::now_utime;
use hrc_msgs::{channels, hrc};
use hrc_node::{Direction, NodeContext};
use hrc_rtde::Value;
use hrc_rtde::client::{ClientError, DataPackage, Received, RtdeClient};
use hrc_rtde::script::{self, ScriptConfig, command, status};

use crate::health::{Connection, Health};
use crate::natnet::BridgeError;

/// The bridge's name on `HRC_BRIDGE_STATUS`.
pub const NAME: &str = "ur-rtde";

/// The outputs the bridge asks for, in this order.
pub const OUTPUTS: [&str; 10] = [
    "timestamp",
    "actual_q",
    "actual_qd",
    "actual_TCP_pose",
    "actual_TCP_speed",
    "robot_mode",
    "safety_mode",
    "runtime_state",
    "output_int_register_24",
    "output_int_register_25",
];

/// The program's parameters the bridge uploads and the simulated robot emulates: a
/// watchdog of 50 Hz (the arm stops 20 ms after the last command), `speedj` with t =
/// 2 ms, the UR10e's wrist speed limit and ur_rtde's acceleration bound.
pub fn script_config() -> ScriptConfig {
    ScriptConfig {
        watchdog_min_hz: 50.0,
        speedj_periods: 1,
        max_joint_speed: std::f64::consts::PI,
        max_joint_acceleration: 40.0,
        hold_deceleration: 10.0,
    }
}

/// Settings of the UR bridge.
#[derive(Debug, Clone)]
pub struct UrBridgeConfig {
    /// The controller's RTDE address (port 30004).
    pub rtde_addr: String,
    /// Where the program is uploaded (the realtime port 30003); `None`: the program is
    /// started otherwise (on the teach pendant) and only checked.
    pub script_addr: Option<String>,
    /// The program's parameters.
    pub script: ScriptConfig,
    /// Connect and reply timeout.
    pub timeout: Duration,
    /// Wait between connection attempts.
    pub retry: Duration,
}

/// Counters of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UrBridgeStats {
    /// States published.
    pub states: u64,
    /// Input packages with SPEEDJ sent.
    pub speedj_sent: u64,
    /// Input packages with HOLD sent.
    pub hold_sent: u64,
    /// Bus commands that had expired when a package was answered.
    pub expired_commands: u64,
    /// Connections made.
    pub connects: u64,
    /// Text messages from the controller.
    pub text_messages: u64,
    /// Output packages skipped because a newer one had already arrived (a backlog after
    /// a stall is never published as fresh state).
    pub stale_skipped: u64,
    /// Bus commands refused: a non-finite velocity, a validity window longer than
    /// [`MAX_VALIDITY_S`], or sent before this connection existed.
    pub refused_commands: u64,
    /// Program uploads (the first of each connection, and again after the program
    /// stopped while the robot ran normally).
    pub uploads: u64,
    /// Bus commands refused because another controller was followed.
    pub second_controller_commands: u64,
}

/// A bus command valid for longer than this is refused, s: the controller's are valid
/// for 10 ms, and a long window would outlive a lost link or a clock step.
pub const MAX_VALIDITY_S: f64 = 0.1;

/// The UR10e's joint speed limits, base to wrist 3, rad/s (120 °/s for base and
/// shoulder, 180 °/s for the elbow and wrists); the bridge clamps every command to them.
pub const UR10E_MAX_SPEED_RADPS: [f64; 6] = [BASE_SPEED, BASE_SPEED, PI, PI, PI, PI];
const BASE_SPEED: f64 = 2.0 * PI / 3.0;
const PI: f64 = std::f64::consts::PI;

/// The program's heartbeat must advance within this many output packages (40 ms at
/// 500 Hz), or commands stop: a status register keeps its last value after a program ends.
pub const HEARTBEAT_PACKAGES: u32 = 20;

/// A bridge that has forwarded commands and gets none for this long reports it, s.
pub const CONTROLLER_SILENCE_S: f64 = 0.5;

/// Wait between uploads of a program that stopped while the robot ran normally, s.
pub const REUPLOAD_INTERVAL_S: f64 = 2.0;

/// Why commands do not go to the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Blocked {
    /// The robot mode is not RUNNING.
    RobotMode(i32),
    /// The safety mode is not NORMAL.
    SafetyMode(i32),
    /// The program stopped on a fault.
    ProgramFault,
    /// No program runs (the runtime state).
    NotRunning(u32),
    /// The program has not seen its first HOLD.
    Waiting,
    /// The program reports another status.
    Status(i32),
    /// The program's heartbeat did not advance for [`HEARTBEAT_PACKAGES`].
    Heartbeat,
}

impl std::fmt::Display for Blocked {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Blocked::RobotMode(m) => write!(f, "robot mode {m} ({})", robot_mode_name(m)),
            Blocked::SafetyMode(m) => write!(f, "safety mode {m} ({})", safety_mode_name(m)),
            Blocked::ProgramFault => {
                f.write_str("the program stopped on a fault (a bad command); it is uploaded again")
            }
            Blocked::NotRunning(r) => write!(
                f,
                "program not running (runtime state {r}); the bridge uploads it again, or start it on the teach \
                 pendant with --no-upload; the robot must be in remote control"
            ),
            Blocked::Waiting => f.write_str("the program waits for its first HOLD"),
            Blocked::Status(s) => write!(f, "the program reports status {s}"),
            Blocked::Heartbeat => {
                write!(f, "the program's heartbeat stopped (unchanged for more than {HEARTBEAT_PACKAGES} packages)")
            }
        }
    }
}

/// Whether commands may go to the robot: running, safety normal, the program playing
/// and ready or moving. `Err` says why not.
pub fn forwarding(robot_mode: i32, safety_mode: i32, runtime_state: u32, program_status: i32) -> Result<(), Blocked> {
    if robot_mode != i32::from(hrc::Ur10eState::ROBOT_MODE_RUNNING) {
        return Err(Blocked::RobotMode(robot_mode));
    }
    if safety_mode != i32::from(hrc::Ur10eState::SAFETY_MODE_NORMAL) {
        return Err(Blocked::SafetyMode(safety_mode));
    }
    if program_status == status::FAULT {
        return Err(Blocked::ProgramFault);
    }
    if runtime_state != hrc::Ur10eState::RUNTIME_PLAYING as u32 {
        return Err(Blocked::NotRunning(runtime_state));
    }
    match program_status {
        status::READY | status::MOVING => Ok(()),
        status::WAITING => Err(Blocked::Waiting),
        s => Err(Blocked::Status(s)),
    }
}

fn robot_mode_name(m: i32) -> &'static str {
    match m {
        -1 => "no controller",
        0 => "disconnected",
        1 => "confirm safety",
        2 => "booting",
        3 => "power off",
        4 => "power on",
        5 => "idle",
        6 => "backdrive",
        7 => "running",
        8 => "updating firmware",
        _ => "unknown",
    }
}

fn safety_mode_name(m: i32) -> &'static str {
    match m {
        1 => "normal",
        2 => "reduced",
        3 => "protective stop",
        4 => "recovery",
        5 => "safeguard stop",
        6 => "system emergency stop",
        7 => "robot emergency stop",
        8 => "violation",
        9 => "fault",
        _ => "other",
    }
}

/// One output package as the bus's robot state, with the program's status.
struct Sample {
    state: hrc::Ur10eState,
    robot_mode: i32,
    safety_mode: i32,
    runtime_state: u32,
    program_status: i32,
    heartbeat: i32,
}

/// One output package of the recipe [`OUTPUTS`] (values in that order: the recipe was
/// set up with exactly those names).
fn decode(pkg: &DataPackage) -> Result<Sample, String> {
    let at = |i: usize| pkg.values.get(i);
    let v6 = |i: usize| match at(i) {
        Some(Value::Vector6d(v)) => Ok(*v),
        other => Err(format!("{}: expected VECTOR6D, got {other:?}", OUTPUTS[i])),
    };
    let i32v = |i: usize| match at(i) {
        Some(Value::Int32(v)) => Ok(*v),
        other => Err(format!("{}: expected INT32, got {other:?}", OUTPUTS[i])),
    };
    let timestamp = match at(0) {
        Some(Value::Double(t)) => *t,
        other => return Err(format!("timestamp: expected DOUBLE, got {other:?}")),
    };
    let runtime_state = match at(7) {
        Some(Value::Uint32(v)) => *v,
        other => return Err(format!("runtime_state: expected UINT32, got {other:?}")),
    };
    let (robot_mode, safety_mode) = (i32v(5)?, i32v(6)?);
    let state = hrc::Ur10eState {
        q_rad: v6(1)?,
        qd_radps: v6(2)?,
        tcp_pose_base: v6(3)?,
        tcp_speed_base: v6(4)?,
        controller_time_s: timestamp,
        robot_mode: robot_mode.clamp(-128, 127) as i8,
        safety_mode: safety_mode.clamp(-128, 127) as i8,
        runtime_state: runtime_state.min(127) as i8,
        source: hrc::Ur10eState::SOURCE_RTDE,
        ..Default::default()
    };
    Ok(Sample { state, robot_mode, safety_mode, runtime_state, program_status: i32v(8)?, heartbeat: i32v(9)? })
}

fn inputs(code: i32, qd: [f64; 6], acceleration: f64) -> [Value; 8] {
    [
        Value::Int32(code),
        Value::Double(qd[0]),
        Value::Double(qd[1]),
        Value::Double(qd[2]),
        Value::Double(qd[3]),
        Value::Double(qd[4]),
        Value::Double(qd[5]),
        Value::Double(acceleration),
    ]
}

/// The bus side of a session: where states go and commands come from, and the node's
/// health.
struct Bus<'a> {
    ctx: &'a NodeContext,
    commands: hrc_bus::Subscription<hrc::JointVelocityCommand>,
    out_state: hrc_node::Stream,
    in_cmd: hrc_node::Stream,
    second: hrc_node::Counter,
}

/// Runs the bridge until the context's shutdown. Commands are followed from one
/// controller at a time (a second one's are refused and reported); another is followed
/// after the first has been silent for [`hrc_node::SOURCE_SWITCH_US`].
pub fn run(ctx: &NodeContext, cfg: &UrBridgeConfig) -> Result<UrBridgeStats, BridgeError> {
    let lcm = &ctx.lcm;
    let bus = BridgeError::Bus;
    let commands =
        ctx.subscribe_one_source::<hrc::JointVelocityCommand>(channels::JOINT_VELOCITY_COMMAND, 64).map_err(bus)?;
    let h = &ctx.health;
    let io = Bus {
        ctx,
        commands,
        out_state: h.stream(channels::UR10E_STATE, Direction::Out),
        in_cmd: h.stream(channels::JOINT_VELOCITY_COMMAND, Direction::In),
        second: h.counter("commands_of_a_second_controller"),
    };
    let commands = &io.commands;
    h.ready();
    // Commands are dispatched on a thread of their own: the RTDE loop must answer every
    // package within the program's watchdog and never waits for the bus.
    let _dispatcher = lcm.spawn_dispatcher();
    let program = script::program(&cfg.script).map_err(BridgeError::Program)?;
    let mut health = Health::new(NAME);
    let mut stats = UrBridgeStats::default();
    let mut seq = 0i64;
    let mut newest: Option<hrc::JointVelocityCommand> = None;
    let publish_status = |health: &mut Health, force: bool| health.publish_status(lcm, force).map_err(bus);
    while !ctx.shutdown.is_set() {
        health.set_connection(Connection::Connecting, "");
        publish_status(&mut health, true)?;
        let result = session(&io, cfg, &program, &mut health, &mut stats, &mut seq, &mut newest);
        let why = match result {
            Ok(()) => "stopped".to_owned(),
            Err(SessionEnd::Bus(e)) => return Err(e),
            Err(SessionEnd::Device(why)) => why,
        };
        health.set_connection(Connection::Disconnected, &why);
        publish_status(&mut health, true)?;
        if !ctx.shutdown.is_set() {
            ctx.health.degraded(&format!("the robot is not connected: {why}"));
        }
        let until = Instant::now() + cfg.retry;
        while !ctx.shutdown.is_set() && Instant::now() < until {
            std::thread::sleep(Duration::from_millis(10));
            ctx.health.beat(now_utime());
            // Commands that arrive while disconnected are dropped, never replayed.
            while commands.try_recv().is_some() {}
            publish_status(&mut health, false)?;
        }
        newest = None;
    }
    Ok(stats)
}

enum SessionEnd {
    Bus(BridgeError),
    Device(String),
}

impl From<ClientError> for SessionEnd {
    fn from(e: ClientError) -> Self {
        SessionEnd::Device(match e {
            ClientError::NotFound(name) => format!("the controller does not know the field {name} (NOT_FOUND)"),
            ClientError::InUse(name) => {
                format!("the field {name} is in use by another client or a fieldbus (IN_USE)")
            }
            e => e.to_string(),
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn session(
    io: &Bus<'_>,
    cfg: &UrBridgeConfig,
    program: &str,
    health: &mut Health,
    stats: &mut UrBridgeStats,
    seq: &mut i64,
    newest: &mut Option<hrc::JointVelocityCommand>,
) -> Result<(), SessionEnd> {
    let (lcm, commands, node) = (&io.ctx.lcm, &io.commands, &io.ctx.health);
    let mut reported_second = 0u64;
    // When the newest bus command arrived, and whether its absence is reported.
    let mut last_command: Option<Instant> = None;
    let mut silent = false;
    let mut client = RtdeClient::connect(cfg.rtde_addr.as_str(), cfg.timeout)?;
    let version = client.controller_version()?;
    let hz = if version.major >= 5 { 500.0 } else { 125.0 };
    client.setup_outputs(hz, &OUTPUTS)?;
    let input = client.setup_inputs(&script::INPUT_RECIPE)?;
    client.start()?;
    let accel = cfg.script.max_joint_acceleration;
    client.send(&input, &inputs(command::HOLD, [0.0; 6], accel))?;
    let mut last_upload: Option<Instant> = None;
    if let Some(addr) = &cfg.script_addr {
        upload(addr, program, cfg.timeout)?;
        last_upload = Some(Instant::now());
        stats.uploads += 1;
    }
    stats.connects += 1;
    // Nothing sent before this connection existed is ever forwarded.
    let connected_utime = now_utime();
    while commands.try_recv().is_some() {}
    *newest = None;
    health.set_connection(Connection::Connected, "");
    node.recovered();
    tracing::info!(
        "{NAME}: controller {}.{}.{}, RTDE v2 at {hz} Hz{}",
        version.major,
        version.minor,
        version.bugfix,
        if cfg.script_addr.is_some() { ", program sent to the robot" } else { "" }
    );
    let bus = |e: hrc_bus::BusError| SessionEnd::Bus(BridgeError::Bus(e));
    let log_text = |stats: &mut UrBridgeStats, t: hrc_rtde::TextMessage| {
        stats.text_messages += 1;
        tracing::info!("{NAME}: controller says ({:?}, {}): {}", t.level, t.source, t.message);
    };
    let mut heartbeat: Option<(i32, u32)> = None;
    let mut last_allowed: Option<Result<(), Blocked>> = None;
    while !io.ctx.shutdown.is_set() {
        node.beat(now_utime());
        health.publish_status(lcm, false).map_err(bus)?;
        let mut pkg = match client.recv(cfg.timeout)? {
            Received::Data(pkg) => pkg,
            Received::Text(t) => {
                log_text(stats, t);
                continue;
            }
        };
        // Catch up with a backlog: only the newest package is the robot's state now.
        while let Some(r) = client.try_recv()? {
            match r {
                Received::Data(p) => {
                    stats.stale_skipped += 1;
                    pkg = p;
                }
                Received::Text(t) => log_text(stats, t),
            }
        }
        let at = Instant::now();
        let sample = match decode(&pkg) {
            Ok(s) => s,
            Err(e) => {
                health.decode_error("unexpected value type", &e);
                continue;
            }
        };
        let mut state = sample.state;
        *seq += 1;
        state.seq = *seq;
        state.utime = now_utime();
        io.ctx.publish(channels::UR10E_STATE, &state).map_err(bus)?;
        node.count(io.out_state);
        health.sample(at);
        stats.states += 1;
        // The program's heartbeat must advance.
        let beats = match heartbeat {
            Some((h, n)) if h == sample.heartbeat => n + 1,
            _ => 0,
        };
        heartbeat = Some((sample.heartbeat, beats));
        let mut allowed =
            forwarding(sample.robot_mode, sample.safety_mode, sample.runtime_state, sample.program_status);
        if allowed.is_ok() && beats > HEARTBEAT_PACKAGES {
            allowed = Err(Blocked::Heartbeat);
        }
        // The reason is written out only when it changes, not for every package.
        if last_allowed != Some(allowed) {
            last_allowed = Some(allowed);
            match allowed {
                Ok(()) => health.set_forwarding(true, ""),
                Err(why) => health.set_forwarding(false, &why.to_string()),
            }
        }
        // A program that stopped while the robot runs normally is sent again.
        let robot_ok = sample.robot_mode == i32::from(hrc::Ur10eState::ROBOT_MODE_RUNNING)
            && sample.safety_mode == i32::from(hrc::Ur10eState::SAFETY_MODE_NORMAL);
        if let Some(addr) = &cfg.script_addr
            && robot_ok
            && sample.runtime_state != hrc::Ur10eState::RUNTIME_PLAYING as u32
            && last_upload.is_none_or(|t| t.elapsed().as_secs_f64() >= REUPLOAD_INTERVAL_S)
        {
            client.send(&input, &inputs(command::HOLD, [0.0; 6], accel))?;
            upload(addr, program, cfg.timeout)?;
            last_upload = Some(Instant::now());
            stats.uploads += 1;
            tracing::warn!("{NAME}: the program had stopped; sent it again");
        }
        while let Some(c) = commands.try_recv() {
            if let Ok(c) = c {
                node.count(io.in_cmd);
                last_command = Some(Instant::now());
                let c = c.msg;
                let window_s = (c.valid_until_utime - c.utime) as f64 * 1e-6;
                if c.utime < connected_utime || window_s > MAX_VALIDITY_S || !c.qd_radps.iter().all(|v| v.is_finite()) {
                    stats.refused_commands += 1;
                    *newest = None;
                } else {
                    *newest = Some(c);
                }
            }
        }
        let now_silent = last_command.is_some_and(|t| t.elapsed().as_secs_f64() > CONTROLLER_SILENCE_S);
        if now_silent != silent {
            silent = now_silent;
            if silent {
                node.degraded("no command from a controller for 0.5 s: the robot holds");
            } else {
                node.recovered();
            }
        }
        node.guarded(io.in_cmd, commands.guard_stats());
        if let Some(g) = commands.guard_stats()
            && g.second_source > reported_second
        {
            node.add(io.second, g.second_source - reported_second);
            reported_second = g.second_source;
            stats.second_controller_commands = g.second_source;
            node.degraded(&format!(
                "refusing the commands of a second controller ({:x}); following {:x}",
                g.last_second_source, g.followed
            ));
        }
        let now = now_utime();
        let cmd = match newest {
            Some(c) if allowed.is_ok() && c.valid_until_utime >= now => Some(c),
            Some(c) if c.valid_until_utime < now => {
                stats.expired_commands += 1;
                *newest = None;
                None
            }
            _ => None,
        };
        match cmd {
            Some(c) => {
                let a =
                    if c.accel_radps2.is_finite() && c.accel_radps2 > 0.0 { c.accel_radps2.min(accel) } else { accel };
                let qd: [f64; 6] =
                    std::array::from_fn(|i| c.qd_radps[i].clamp(-UR10E_MAX_SPEED_RADPS[i], UR10E_MAX_SPEED_RADPS[i]));
                client.send(&input, &inputs(command::SPEEDJ, qd, a))?;
                stats.speedj_sent += 1;
            }
            None => {
                client.send(&input, &inputs(command::HOLD, [0.0; 6], accel))?;
                stats.hold_sent += 1;
            }
        }
    }
    Ok(())
}

fn upload(addr: &str, program: &str, timeout: Duration) -> Result<(), SessionEnd> {
    script::upload_script(addr, program, timeout)
        .map_err(|e| SessionEnd::Device(format!("uploading the program to {addr}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_a_running_robot_in_normal_safety_with_the_program_ready_gets_commands() {
        let (running, normal, playing) = (7, 1, 2);
        assert_eq!(forwarding(running, normal, playing, status::READY), Ok(()));
        assert_eq!(forwarding(running, normal, playing, status::MOVING), Ok(()));
        for (mode, word) in [(5, "idle"), (3, "power off"), (6, "backdrive"), (-1, "no controller")] {
            let e = forwarding(mode, normal, playing, status::READY).expect_err("not running");
            assert!(e.to_string().contains(word), "{e}");
        }
        for (mode, word) in [(2, "reduced"), (3, "protective stop"), (5, "safeguard stop"), (7, "robot emergency stop")]
        {
            let e = forwarding(running, mode, playing, status::READY).expect_err("not normal");
            assert!(e.to_string().contains(word), "{e}");
        }
        for state in [0, 1, 3, 4, 5] {
            assert!(forwarding(running, normal, state, status::READY).is_err(), "runtime state {state}");
        }
        for (st, word) in [(status::WAITING, "first HOLD"), (status::FAULT, "fault"), (status::NOT_RUNNING, "status 0")]
        {
            let e = forwarding(running, normal, playing, st).expect_err("program not ready");
            assert!(e.to_string().contains(word), "{e}");
        }
    }
}
