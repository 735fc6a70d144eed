//! The decision layer on the bus, and the cell in one process.
//!
//! - [`decision_node`]: [`DecisionNode`] (wire messages ⇄ machine events and actions,
//!   timers on an explicit clock) and [`run_decision`], its loop;
//! - [`cell`]: [`cell::run_cell`], every node of the cell in one process (`hrc up`,
//!   the end-to-end tests);
//! - [`operator`]: a simulated operator that runs a job through the voice endpoint over
//!   HTTP and answers proposals, with a transcript.

pub mod cell;
pub mod decision_node;
pub mod experiment;
pub mod operator;

pub use decision_node::{CheckSettings, DecisionNode, Outgoing, run_decision};

/// The machine's settings for a cell configuration: tolerance, slowest speed, timeouts.
pub fn settings(
    cfg: &hrc_control::CellConfig,
    mode: hrc_decision::Mode,
    home_world_m: [f64; 3],
) -> hrc_decision::Settings {
    hrc_decision::Settings {
        mode,
        home_world_m,
        tolerance_m: 0.01,
        speed_min: cfg.limits.speed_scale_min,
        speed_step: 0.2,
        // Alexa waits 8 s for an answer; a check normally takes well under 1 s.
        check_timeout_s: 5.0,
        proposal_timeout_s: 300.0,
        motion_timeout_s: 30.0,
    }
}
