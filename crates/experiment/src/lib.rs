//! The paper's comparative experiment (its sec. VI), the parts that do not run
//! anything: per-run records and their CSV, the one-way penalty `P = κ t_m`, the
//! Table I analysis, and the Fig. 4 bar chart written as SVG and PNG (a bitmap font of
//! its own, the `png` crate's encoder). Pure: records in, text and bytes out.
//!
//! - [`record`]: [`RunRecord`], one run of the job; the penalty ([`apply_penalties`]), the
//!   per-run CSV ([`records_to_csv`]) and Table I ([`record::table_one`]);
//! - [`chart`]: [`chart::Chart`], the Fig. 4 layout, drawn as SVG and as PNG;
//! - `font`: the 5 × 7 bitmap font of the PNG chart's labels;
//! - `raster`: the chart's RGB raster encoded as PNG by the `png` crate ([`PngError`]).

pub mod chart;
mod font;
mod raster;
pub mod record;

pub use raster::PngError;
pub use record::{Mode, RunRecord, apply_penalties, mode_name, records_to_csv};
