//! The cell: every node as a unit of one harness, and the compositions that run them.
//!
//! - [`harness`]: [`harness::Node`], [`harness::Composition`] (any set of nodes in one
//!   process, started stage by stage, each stage once the previous announced itself on
//!   the bus), [`harness::CellError`];
//! - [`nodes`]: the nodes — [`nodes::Sim`], [`nodes::Controller`], [`nodes::Twin`],
//!   [`nodes::Voice`] (decision layer, skill endpoint, speech), [`nodes::Operator`],
//!   [`nodes::UrBridge`], [`nodes::NatNetBridge`];
//! - [`cell`]: the parts built from a job and the configuration, and the composition
//!   `hrc up`, the end-to-end tests and the endpoint benchmark run ([`cell::run_cell`]);
//! - [`cellfile`]: the cell file of `hrc up --cell FILE` (which nodes, addresses, bus,
//!   voice), every error naming its field;
//! - [`decision_node`]: [`DecisionNode`] (wire messages ⇄ machine events and actions,
//!   timers on an explicit clock, the nodes it needs on the bus) and [`run_decision`];
//! - [`job`]: job scenarios (`scenarios/*job*.toml`);
//! - [`operator`]: the scripted operator (signed Alexa requests over HTTP, [`operator::Policy`]);
//! - [`observer`]: what an observer of the bus can tell about a run (clearances, the
//!   job summary);
//! - [`experiment`]: the paper's comparison on simulated time;
//! - [`fidelity`]: the twin measured against the simulated robot.

pub mod cell;
pub mod cellfile;
pub mod decision_node;
pub mod experiment;
pub mod fidelity;
pub mod harness;
pub mod job;
pub mod nodes;
pub mod observer;
pub mod operator;

pub use decision_node::{CheckSettings, DecisionNode, Outgoing, run_decision};

/// The machine's settings for a cell configuration: tolerance, slowest speed, timeouts.
pub fn settings(
    cfg: &hrc_config::CellConfig,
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
