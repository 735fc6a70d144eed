//! The cell's configuration, and everything the live controller and the twin build from
//! it — in one place, because the twin predicts what the controller will do only if
//! both build the same thing.
//!
//! - [`config`]: [`CellConfig`] (`config/cell.toml`): every safety value required,
//!   range-checked, the bad field named;
//! - [`calibration`]: [`RobotCalibration`], the twin's robot model fitted to a log
//!   (`hrc calibrate`), only what the log identified;
//! - [`files`]: [`FileKind`], the five kinds of TOML file the project reads, told apart by
//!   their top-level keys, so that a file given to the wrong command is named for what it is;
//! - [`robot`]: the shipped UR10e model and its home configuration;
//! - [`tracker`]: [`BodyTracker`], a tracked rigid body (pose, estimated velocity, age);
//! - [`obstacles`]: [`fill_obstacles`], the barrier obstacles from the tracked bodies
//!   and the clearances in force;
//! - [`solver`]: [`cbf_controller`] and [`solver_for`], the CBF-QP and its solver, sized
//!   from what the configuration can make;
//! - [`clearance`]: [`Clearances`], the arm's distance to every tracked body as an
//!   observer of the bus sees it;
//! - [`timing`]: [`SourceClock`], a sample's time from its own stamp, with the source's
//!   clock offset estimated and bounded;
//! - [`seeded`]: [`Seeded`], the seeded generator of every random draw of a run;
//! - [`Clock`]: where a node takes the time from.
//!
//! No I/O beyond parsing text, no clock, no entropy (every random draw is seeded), no wire
//! types: the nodes convert at their edges.

pub mod calibration;
pub mod clearance;
pub mod config;
pub mod files;
pub mod obstacles;
pub mod robot;
pub mod seeded;
pub mod solver;
pub mod timing;
pub mod tracker;

pub use calibration::RobotCalibration;
pub use clearance::Clearances;
pub use config::{CellConfig, ConfigError, DEFAULT_CELL_TOML};
pub use files::FileKind;
pub use obstacles::{BodyPose, fill_obstacles};
pub use robot::{HOME_Q_RAD, UR10E_URDF, ur10e_model};
pub use seeded::Seeded;
pub use solver::{SolverChoice, cbf_controller, solver_for};
pub use timing::{ClockOffsetError, SourceClock};
pub use tracker::{BodySample, BodyTracker};

/// Where a node takes the time from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// The wall clock (a real robot, a real-time plant): the watchdog acts when states
    /// stop.
    Wall,
    /// The newest UR10e state's `utime` (a plant on simulated time): nothing happens
    /// between states (the plant is paused, not lost).
    State,
}
