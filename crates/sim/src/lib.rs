//! The simulated UR10e and mocap: the MuJoCo plant (`hrc_twin::Plant`, deliberately not
//! the twin's own instance) on the bus, with the faces a real cell's hardware has.
//!
//! - [`sim_node`]: [`run_sim`], the plant's loop — UR10e state at 500 Hz, mocap at
//!   120 Hz, joint-velocity commands from one controller; real time, lockstep, or
//!   simulated time;
//! - [`rtde_face`]: [`SimRtdeRobot`], the robot's RTDE interface and program upload as a
//!   UR10e controller serves them ([`serve_rtde`] once per period);
//! - [`natnet_face`]: [`NatNetFace`], the mocap bodies as Motive streams them (unicast);
//! - [`scene`]: [`ScenePlan`], scene changes that follow the job's progress.

pub mod natnet_face;
pub mod rtde_face;
pub mod scene;
pub mod sim_node;

pub use natnet_face::NatNetFace;
pub use rtde_face::{ArmCommand, RobotSample, SimRtdeRobot, serve_rtde};
pub use scene::{ScenePlacement, ScenePlan};
pub use sim_node::{Pace, SimNodeConfig, SimStats, run_sim};
