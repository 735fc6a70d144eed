//! The live control layer: the controller node around the CBF-QP, and its loop on the
//! bus. The configuration and everything the controller shares with the twin (the
//! obstacles, the CBF-QP and its solver, the body trackers) are in `hrc-config`.
//!
//! - [`node`]: [`ControllerNode`], message in, command and status out, explicit clock;
//! - [`run`]: the loop on the bus: one QP per UR10e state (500 Hz); in a period without
//!   a state only the watchdog acts.

pub mod node;

use hrc_bus::{BusError, now_utime};
use hrc_config::{Clock, ConfigError};
use hrc_msgs::{channels, hrc};
use hrc_node::{Direction, NodeContext};

pub use node::{ControlTask, ControllerNode, TaskRejection, body_sample, capture_latency_us, task_from_msg};

/// Errors of the control layer.
#[derive(Debug)]
#[non_exhaustive]
pub enum Error {
    /// The configuration is unusable.
    Config(ConfigError),
    /// The CBF controller could not be built.
    Cbf(hrc_cbf::controller::BuildError),
    /// The robot description is unusable.
    Kinematics(hrc_kinematics::KinematicsError),
    /// The bus failed.
    Bus(BusError),
}

impl std::fmt::Display for Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Error::Config(e) => write!(f, "configuration: {e}"),
            Error::Cbf(e) => write!(f, "CBF-QP: {e}"),
            Error::Kinematics(e) => write!(f, "robot model: {e}"),
            Error::Bus(e) => write!(f, "bus: {e}"),
        }
    }
}

impl std::error::Error for Error {}

impl From<ConfigError> for Error {
    fn from(e: ConfigError) -> Self {
        Error::Config(e)
    }
}
impl From<hrc_cbf::controller::BuildError> for Error {
    fn from(e: hrc_cbf::controller::BuildError) -> Self {
        Error::Cbf(e)
    }
}
impl From<hrc_kinematics::KinematicsError> for Error {
    fn from(e: hrc_kinematics::KinematicsError) -> Self {
        Error::Kinematics(e)
    }
}
impl From<BusError> for Error {
    fn from(e: BusError) -> Self {
        Error::Bus(e)
    }
}

/// A position task as the decision layer sends it: tool centre point to `goal_m`
/// (world frame) within `tolerance_m`, at `speed_scale` of the joint speed limits, with
/// the configured clearances.
pub fn position_task(task_id: i64, goal_m: [f64; 3], tolerance_m: f64, speed_scale: f64) -> hrc::ActiveTask {
    hrc::ActiveTask {
        utime: now_utime(),
        task_id,
        kind: hrc::ActiveTask::KIND_POSITION,
        frame: "world".into(),
        goal_m,
        goal_tolerance_m: tolerance_m,
        speed_scale,
        ..Default::default()
    }
}

/// A mocap frame of tracked bodies at rest, each `(name, position in the world frame m)`,
/// unrotated and tracked (scenarios, tests, the simulated mocap).
pub fn mocap_frame(bodies: &[(&str, [f64; 3])]) -> hrc::MocapFrame {
    let bodies: Vec<hrc::RigidBody> = bodies
        .iter()
        .enumerate()
        .map(|(i, (name, p))| hrc::RigidBody {
            id: i as i32 + 1,
            name: (*name).to_owned(),
            position_m: *p,
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            tracking_valid: true,
            mean_error_m: 0.0,
        })
        .collect();
    hrc::MocapFrame { utime: now_utime(), num_bodies: bodies.len() as i16, bodies, ..Default::default() }
}

/// Counters of a controller run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RunStats {
    /// Ticks computed.
    pub ticks: u64,
    /// Ticks that commanded zero because of the watchdog or invalid input.
    pub watchdog_ticks: u64,
    /// Tasks rejected.
    pub rejected_tasks: u64,
}

/// Runs the controller on the bus until the context's shutdown: one QP per UR10e
/// state (the newest, when several queued up), its command and status published at
/// once. With [`Clock::Wall`], a period without a state runs only the watchdog, which
/// commands zero once the newest state is too old; with [`Clock::State`] (a plant on
/// simulated time) nothing happens between states.
pub fn run(ctx: &NodeContext, node: &mut ControllerNode, clock: Clock) -> Result<RunStats, Error> {
    let lcm = &ctx.lcm;
    // One source each: a second robot, mocap or decision source is refused and counted.
    let states = ctx.subscribe_one_source::<hrc::Ur10eState>(channels::UR10E_STATE, 64)?;
    let mocap = ctx.subscribe_one_source::<hrc::MocapFrame>(channels::MOCAP, 64)?;
    let tasks = ctx.subscribe_one_source::<hrc::ActiveTask>(channels::ACTIVE_TASK, 64)?;
    let bridges = lcm.subscribe::<hrc::BridgeStatus>(channels::BRIDGE_STATUS, 64)?;
    let h = &ctx.health;
    let (in_state, in_mocap, in_task, in_bridge) = (
        h.stream(channels::UR10E_STATE, Direction::In),
        h.stream(channels::MOCAP, Direction::In),
        h.stream(channels::ACTIVE_TASK, Direction::In),
        h.stream(channels::BRIDGE_STATUS, Direction::In),
    );
    let (out_cmd, out_status) = (
        h.stream(channels::JOINT_VELOCITY_COMMAND, Direction::Out),
        h.stream(channels::CONTROL_STATUS, Direction::Out),
    );
    let rejected = h.counter("tasks_rejected");
    let period = std::time::Duration::from_secs_f64(node.config().cbf.dt_s);
    let mut stats = RunStats::default();
    let mut last_hold: Option<i64> = None;
    h.ready();
    while !ctx.shutdown.is_set() {
        let first = states.recv_timeout(period)?;
        let wall = now_utime();
        h.beat(wall);
        h.guarded(in_state, states.guard_stats());
        h.guarded(in_mocap, mocap.guard_stats());
        h.guarded(in_task, tasks.guard_stats());
        // The newest state; undecodable or refused ones are counted by the subscription.
        let mut newest = first.and_then(Result::ok).map(|s| s.msg);
        while let Some(s) = states.try_recv() {
            if let Ok(s) = s {
                newest = Some(s.msg);
            }
        }
        if newest.is_some() {
            h.count(in_state);
        }
        let now = match (clock, &newest) {
            (Clock::State, Some(s)) => s.utime,
            (Clock::State, None) => continue,
            (Clock::Wall, _) => wall,
        };
        while let Some(m) = mocap.try_recv() {
            if let Ok(m) = m {
                h.count(in_mocap);
                node.on_mocap(&m.msg, now);
            }
        }
        while let Some(b) = bridges.try_recv() {
            if let Ok(b) = b {
                h.count(in_bridge);
                node.on_bridge_status(&b.msg, now);
            }
        }
        while let Some(t) = tasks.try_recv() {
            if let Ok(t) = t {
                h.count(in_task);
                if node.on_task(&t.msg).is_err() {
                    stats.rejected_tasks += 1;
                    h.add(rejected, 1);
                }
            }
        }
        let out = match newest {
            Some(s) => {
                node.on_state(&s, now);
                stats.ticks += 1;
                Some(node.tick(now))
            }
            None => node.watchdog(now),
        };
        let Some((cmd, status)) = out else { continue };
        // The node reports holding at once, and normal again only after a quarter of a
        // second without: a stream with a gap now and then does not make it flap.
        if status.flags & HOLD_FLAGS != 0 {
            stats.watchdog_ticks += 1;
            h.degraded(hold_reason(status.flags));
            last_hold = Some(wall);
        } else if last_hold.is_some_and(|t| wall - t > RECOVER_AFTER_US) {
            last_hold = None;
            h.recovered();
        }
        ctx.publish(channels::JOINT_VELOCITY_COMMAND, cmd)?;
        ctx.publish(channels::CONTROL_STATUS, status)?;
        h.count(out_cmd);
        h.count(out_status);
    }
    Ok(stats)
}

/// The controller reports normal again this long after it last held zero, µs.
const RECOVER_AFTER_US: i64 = 250_000;

/// Flags that make the controller command zero.
const HOLD_FLAGS: i32 = hrc::ControlStatus::FLAG_STATE_STALE
    | hrc::ControlStatus::FLAG_MOCAP_STALE
    | hrc::ControlStatus::FLAG_NONFINITE_INPUT
    | hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY;

/// Why the controller holds zero, for its node status.
fn hold_reason(flags: i32) -> &'static str {
    if flags & hrc::ControlStatus::FLAG_STATE_STALE != 0 {
        "holding zero: no fresh robot state"
    } else if flags & hrc::ControlStatus::FLAG_NONFINITE_INPUT != 0 {
        "holding zero: an input is not finite"
    } else if flags & hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY != 0 {
        "holding zero: a hardware bridge is unhealthy"
    } else {
        "holding zero: mocap is stale"
    }
}
