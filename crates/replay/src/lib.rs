//! Offline work on recorded runs: the cell's LCM logs (what `hrc log record` or any
//! `lcm-logger` writes) read back after the fact.
//!
//! - [`validate`]: every motion episode of a log predicted again in the twin from the
//!   logged snapshot at its start, and compared with what the log shows happened;
//! - [`plot`]: an episode's predicted and recorded distance to the goal and clearance
//!   over time, as SVG and PNG (`hrc-plot`);
//! - [`calibrate`]: the twin's model of the robot (command latency, joint damping) fitted
//!   to a log by replaying its commands through the plant model;
//! - [`export`]: a log as an MCAP file with a JSON Schema per channel, for Foxglove and
//!   any MCAP reader.
//!
//! Logs are streamed event by event through `hrc_bus::log::LogReader` in its salvaging
//! mode, never loaded whole: a damaged or cut log gives every event that can be read, and
//! what was skipped is counted in the report.

pub mod calibrate;
pub mod export;
pub mod plot;
pub mod validate;
