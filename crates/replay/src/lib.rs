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
//! Logs are streamed event by event ([`stream`], through `hrc_bus::log::LogReader` in its
//! salvaging mode), never loaded whole: a damaged or cut log gives every event that can
//! be read, and what was skipped is counted in the report.

pub mod calibrate;
pub mod export;
pub mod plot;
pub mod validate;

use std::path::Path;

use hrc_bus::log::{LogError, LogEvent, LogReader};

/// How a log streamed: the events read, what was skipped, the file's size.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Streamed {
    /// Events read.
    pub events: u64,
    /// Damaged stretches of the log skipped.
    pub damaged_regions: u64,
    /// Bytes skipped in them.
    pub bytes_skipped: u64,
    /// Bytes of the log.
    pub log_bytes: u64,
}

/// Hands every readable event of the log at `path` to `each`, in order. Damaged
/// stretches are skipped, counted and logged as warnings; `progress` hears (bytes read,
/// bytes in all) every MiB and at the end. The first error of `each` ends the stream.
pub fn stream<E: From<LogError>>(
    path: &Path,
    progress: &mut dyn FnMut(u64, u64),
    mut each: impl FnMut(LogEvent) -> Result<(), E>,
) -> Result<Streamed, E> {
    let mut reader = LogReader::salvaging(path)?;
    let (mut events, mut last_progress) = (0, 0);
    while let Some(event) = reader.next_event()? {
        events += 1;
        each(event)?;
        let (at, total) = reader.progress();
        if at - last_progress >= 1 << 20 {
            last_progress = at;
            progress(at, total);
        }
    }
    let damage = reader.damage();
    for (offset, e) in &damage.regions {
        tracing::warn!(offset, "skipped a damaged stretch of the log: {e}");
    }
    let log_bytes = reader.progress().1;
    progress(log_bytes, log_bytes);
    Ok(Streamed {
        events,
        damaged_regions: damage.regions.len() as u64,
        bytes_skipped: damage.bytes_skipped,
        log_bytes,
    })
}
