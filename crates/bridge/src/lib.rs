//! Hardware bridges: they put a real UR10e (RTDE) and a real OptiTrack system (NatNet)
//! onto the bus in the same messages the simulator publishes, and report their own
//! health on `HRC_BRIDGE_STATUS`, which the controller treats as an input (a stale or
//! unhealthy bridge is stale input: zero command).
//!
//! - [`health`]: [`Health`], the counters every bridge keeps (connection, sample rate,
//!   age of the newest sample, decode errors per kind, logged once per kind) and the
//!   status message made from them.
//! - [`calibration`]: [`Calibration`], the capture-to-world transform and name map of
//!   the NatNet bridge.
//! - [`natnet`]: the NatNet bridge (`hrc bridge natnet`): Motive's frames to
//!   `HRC_MOCAP`, reconnecting when the stream falls silent.
//! - [`ur`]: the UR10e bridge (`hrc bridge ur`): RTDE state to `HRC_UR10E_STATE`, bus
//!   commands to the robot through an uploaded `speedj` program with the robot's
//!   watchdog; commands go only while the robot runs normally and never after they expire.
//!
//! The simulated robot's RTDE face, which runs this bridge's program in an emulator, is
//! in `hrc-sim`.
//!
//! The protocols themselves live in `hrc-rtde` and `hrc-natnet`, which know nothing of
//! the bus; the bridges convert at this edge.

pub mod calibration;
pub mod health;
pub mod natnet;
pub mod ur;

pub use calibration::Calibration;
pub use health::{Connection, Health};
