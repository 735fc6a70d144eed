//! `hrc log export`: an LCM log as MCAP, the container Foxglove (and the MCAP tools of
//! other languages) open.
//!
//! Every project channel becomes an MCAP channel of the same name with message encoding
//! `json` and a `jsonschema` schema named by its LCM type (`hrc.ur10e_state_t`): the JSON
//! form and schema of `hrc_msgs::json`, so every field can be plotted by name. A
//! message's log time is when the logger recorded it; its publish time is the message's
//! own `utime`, the stamp the cell judges ages by. Channels of other projects and
//! messages that do not decode as their channel's type are counted and left out: without
//! their types there is nothing to describe them with.
//!
//! The output is written to `OUT.partial` and renamed when complete, so a failed export
//! never leaves a file that looks finished. Chunks are zstd-compressed.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use hrc_bus::log::LogError;
use hrc_msgs::{AnyMessage, ChannelError};

/// Why a log could not be exported.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ExportError {
    /// The log could not be opened or read.
    #[error("cannot read the log: {0}")]
    Log(#[from] LogError),
    /// The output file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The MCAP writer refused a record.
    #[error("cannot write MCAP: {0}")]
    Mcap(#[from] mcap::McapError),
    /// Not one message of the log is of a project channel.
    #[error("{} holds no message of this project's channels (channels found: {})", log.display(), if found.is_empty() { "none".to_owned() } else { found.join(", ") })]
    NoProjectChannels {
        /// The log.
        log: PathBuf,
        /// The channels it has.
        found: Vec<String>,
    },
}

/// What an export read and wrote.
#[derive(Debug, Default, Clone, PartialEq, Eq)]
pub struct ExportReport {
    /// Events read from the log.
    pub events: u64,
    /// Messages written, per channel.
    pub exported: BTreeMap<String, u64>,
    /// Events of channels this project has no type for, per channel.
    pub unknown_channels: BTreeMap<String, u64>,
    /// Events of project channels that did not decode as their type, per channel.
    pub undecodable: BTreeMap<String, u64>,
    /// Damaged stretches of the log that were skipped.
    pub damaged_regions: u64,
    /// Bytes of the log skipped in them.
    pub bytes_skipped: u64,
    /// Bytes of the log.
    pub log_bytes: u64,
    /// Bytes of the MCAP file.
    pub mcap_bytes: u64,
}

impl ExportReport {
    /// Messages written in all.
    pub fn exported_total(&self) -> u64 {
        self.exported.values().sum()
    }
}

/// Writes the log at `log` as MCAP to `out`, overwriting it; `progress` is called now and
/// then with (bytes of the log read, bytes in all).
pub fn export_mcap(log: &Path, out: &Path, progress: &mut dyn FnMut(u64, u64)) -> Result<ExportReport, ExportError> {
    let partial = partial_path(out);
    let output = |source| ExportError::Output { path: partial.clone(), source };
    let file = File::create(&partial).map_err(output)?;
    let options = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("hrc ", env!("CARGO_PKG_VERSION")));
    let result = (|| {
        let mut writer = options.create(BufWriter::new(file))?;
        let mut report = ExportReport::default();
        // Channel name → MCAP channel id, added when first seen.
        let mut ids: BTreeMap<String, u16> = BTreeMap::new();
        let mut json = String::new();
        let streamed = crate::stream(log, progress, |event| {
            let message = match AnyMessage::decode(&event.channel, &event.data) {
                Ok(m) => m,
                Err(ChannelError::UnknownChannel(_)) => {
                    *report.unknown_channels.entry(event.channel).or_default() += 1;
                    return Ok(());
                }
                Err(_) => {
                    *report.undecodable.entry(event.channel).or_default() += 1;
                    return Ok(());
                }
            };
            let id = match ids.get(&event.channel) {
                Some(id) => *id,
                None => {
                    let id = add_channel(&mut writer, &event.channel, message.type_json_schema())?;
                    ids.insert(event.channel.clone(), id);
                    id
                }
            };
            json.clear();
            message.write_json(&mut json);
            let header = mcap::records::MessageHeader {
                channel_id: id,
                // MCAP's sequence is 32 bits; lcm-logger's event number wraps into it.
                sequence: event.event_number as u32,
                log_time: nanoseconds(event.utime),
                publish_time: nanoseconds(message.utime()),
            };
            writer.write_to_known_channel(&header, json.as_bytes())?;
            *report.exported.entry(event.channel).or_default() += 1;
            Ok::<(), ExportError>(())
        })?;
        writer.finish()?;
        report.events = streamed.events;
        report.damaged_regions = streamed.damaged_regions;
        report.bytes_skipped = streamed.bytes_skipped;
        report.log_bytes = streamed.log_bytes;
        Ok(report)
    })();
    let mut report = match result {
        Ok(r) if r.exported.is_empty() => {
            let _ = std::fs::remove_file(&partial);
            let found = r.unknown_channels.keys().chain(r.undecodable.keys()).cloned().collect();
            return Err(ExportError::NoProjectChannels { log: log.to_owned(), found });
        }
        Ok(r) => r,
        Err(e) => {
            let _ = std::fs::remove_file(&partial);
            return Err(e);
        }
    };
    std::fs::rename(&partial, out).map_err(|source| ExportError::Output { path: out.to_owned(), source })?;
    report.mcap_bytes = std::fs::metadata(out).map(|m| m.len()).unwrap_or(0);
    Ok(report)
}

/// The schema and channel of a project channel.
fn add_channel<W: std::io::Write + std::io::Seek>(
    writer: &mut mcap::Writer<W>,
    channel: &str,
    (type_name, schema): (&str, &str),
) -> Result<u16, mcap::McapError> {
    let schema_id = writer.add_schema(type_name, "jsonschema", schema.as_bytes())?;
    let metadata = BTreeMap::from([("lcm_type".to_owned(), type_name.to_owned())]);
    writer.add_channel(schema_id, channel, "json", &metadata)
}

/// µs since the epoch as MCAP's ns; a negative stamp (never written by this project) as 0.
fn nanoseconds(utime: i64) -> u64 {
    u64::try_from(utime).unwrap_or(0).saturating_mul(1000)
}

fn partial_path(out: &Path) -> PathBuf {
    let mut name = out.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    name.push(".partial");
    out.with_file_name(name)
}
