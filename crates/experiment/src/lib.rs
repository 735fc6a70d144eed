//! The paper's comparative experiment (its sec. VI), the parts that do not run
//! anything: per-run records and their CSV, the one-way penalty `P = κ t_m`, the
//! Table I analysis, and the Fig. 4 bar chart written as SVG and PNG (a bitmap font of
//! its own, the `png` crate's encoder). Pure: records in, text and bytes out.

pub mod chart;
mod font;
mod raster;
pub mod record;

pub use raster::PngError;
pub use record::{Mode, RunRecord, apply_penalties, mode_name, records_to_csv};
