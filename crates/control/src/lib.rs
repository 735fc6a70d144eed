//! The live control layer (DESIGN.md §2): the cell configuration, the controller node
//! around the CBF-QP, and its loop on the bus.
//!
//! - [`config`]: `config/cell.toml`, every safety value required and range-checked;
//! - [`node`]: [`ControllerNode`], message in, command and status out, explicit clock;
//! - [`run`]: the loop on an [`hrc_bus::Lcm`]: one tick per UR10e state (500 Hz), and a
//!   watchdog tick every period without one.

pub mod config;
pub mod node;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hrc_bus::{BusError, Lcm, now_utime};
use hrc_msgs::{channels, hrc};

pub use config::{CellConfig, ConfigError};
pub use node::{BodyTracker, ControlTask, ControllerNode, TaskRejection, task_from_msg};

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

/// The home configuration of the cell (tool above the pick area, pointing down), rad.
pub const HOME_Q_RAD: [f64; 6] = [0.0, -1.9, 1.9, -std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];

/// The shipped UR10e description.
pub const UR10E_URDF: &str = include_str!("../../../models/urdf/ur10e.urdf");

/// The UR10e model from the shipped URDF, TCP at the gripper tip.
pub fn ur10e_model() -> Result<hrc_kinematics::RobotModel, Error> {
    Ok(hrc_kinematics::RobotModel::from_urdf_str(UR10E_URDF, "tcp")?)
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

/// Where the controller's loop takes the time from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// The wall clock (a real robot, a real-time plant): the watchdog ticks when states
    /// stop.
    Wall,
    /// The newest UR10e state's `utime` (a plant on simulated time): a tick per state,
    /// none without one (the plant is paused, not lost).
    State,
}

/// Runs the controller on `lcm` until `stop` is set, on the wall clock.
pub fn run(lcm: &Lcm, node: &mut ControllerNode, stop: &AtomicBool) -> Result<RunStats, Error> {
    run_clocked(lcm, node, stop, Clock::Wall)
}

/// [`run`] with the clock chosen.
pub fn run_clocked(lcm: &Lcm, node: &mut ControllerNode, stop: &AtomicBool, clock: Clock) -> Result<RunStats, Error> {
    let states = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 64)?;
    let mocap = lcm.subscribe::<hrc::MocapFrame>(channels::MOCAP, 64)?;
    let tasks = lcm.subscribe::<hrc::ActiveTask>(channels::ACTIVE_TASK, 64)?;
    let bridges = lcm.subscribe::<hrc::BridgeStatus>(channels::BRIDGE_STATUS, 64)?;
    let period = Duration::from_secs_f64(node.config().cbf.dt_s);
    let mut stats = RunStats::default();
    while !stop.load(Ordering::Relaxed) {
        let first = states.recv_timeout(period)?;
        if clock == Clock::State && first.is_none() {
            continue;
        }
        // Use the newest state; undecodable ones are counted by the subscription.
        let mut newest = first.and_then(Result::ok);
        while let Some(s) = states.try_recv() {
            if let Ok(s) = s {
                newest = Some(s);
            }
        }
        let now = match (clock, &newest) {
            (Clock::State, Some(s)) => s.msg.utime,
            _ => now_utime(),
        };
        while let Some(m) = mocap.try_recv() {
            if let Ok(m) = m {
                node.on_mocap(&m.msg, now);
            }
        }
        while let Some(b) = bridges.try_recv() {
            if let Ok(b) = b {
                node.on_bridge_status(&b.msg, now);
            }
        }
        while let Some(t) = tasks.try_recv() {
            if let Ok(t) = t
                && node.on_task(&t.msg).is_err()
            {
                stats.rejected_tasks += 1;
            }
        }
        if let Some(s) = newest {
            node.on_state(&s.msg, now);
        }
        let (cmd, status) = node.tick(if clock == Clock::State { now } else { now_utime() });
        stats.ticks += 1;
        if status.flags
            & (hrc::ControlStatus::FLAG_STATE_STALE
                | hrc::ControlStatus::FLAG_MOCAP_STALE
                | hrc::ControlStatus::FLAG_NONFINITE_INPUT
                | hrc::ControlStatus::FLAG_BRIDGE_UNHEALTHY)
            != 0
        {
            stats.watchdog_ticks += 1;
        }
        lcm.publish(channels::JOINT_VELOCITY_COMMAND, cmd)?;
        lcm.publish(channels::CONTROL_STATUS, status)?;
    }
    Ok(stats)
}
