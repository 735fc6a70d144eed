//! The paper's comparative experiment (sec. VI, DESIGN.md §6), the parts that do not
//! run anything: per-run records and their CSV, the one-way penalty `P = κ t_m`, the
//! Table I analysis, and the Fig. 4 bar chart written as SVG and PNG (a small PNG
//! encoder and bitmap font of its own). Pure: records in, text and bytes out.

pub mod chart;
mod font;
mod png;
pub mod record;

pub use record::{Mode, RunRecord, apply_penalties, mode_name, records_to_csv};
