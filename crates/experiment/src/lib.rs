//! The paper's comparative experiment (its sec. VI), the parts that do not run
//! anything: per-run records and their CSV, the one-way penalty `P = κ t_m`, the
//! Table I analysis, and the Fig. 4 bar chart written as SVG and PNG (the bitmap font and
//! the PNG encoder of `hrc-plot`). Pure: records in, text and bytes out.
//!
//! - [`record`]: [`RunRecord`], one run of the job; the penalty ([`apply_penalties`]), the
//!   per-run CSV ([`records_to_csv`]) and Table I ([`record::table_one`]);
//! - [`chart`]: [`chart::Chart`], the Fig. 4 layout, drawn as SVG and as PNG.

pub mod chart;
pub mod record;

pub use hrc_plot::PngError;
pub use record::{Mode, RunRecord, apply_penalties, mode_name, records_to_csv};
