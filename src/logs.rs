//! `hrc log record|play|dump|export`: lcm-logger and lcm-logplayer of LCM 1.5.3, a
//! decoding summary of a log read by the project's own reader (`hrc_bus::log`, which
//! checks every length; a log is also checked before lcm-logplayer reads it), and the
//! log as MCAP (`hrc_replay::export`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{Context, bail};
use hrc_bus::{AnyOnChannel, Decodable, RecvError};
use hrc_native::LcmInstall;

#[derive(Debug, clap::Subcommand)]
pub enum LogCommand {
    /// Record every channel (or those matching --channel) to FILE until Ctrl-C.
    Record {
        /// The log file to write.
        file: PathBuf,
        /// Only channels matching this regular expression.
        #[arg(long, default_value = ".*")]
        channel: String,
        /// Overwrite FILE if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Replay FILE onto the bus.
    Play {
        /// The log file to read.
        file: PathBuf,
        /// Playback speed multiplier.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Only channels matching this regular expression.
        #[arg(long)]
        channel: Option<String>,
    },
    /// Decode every message of FILE with the project's types and summarise per channel.
    Dump {
        /// The log file to read.
        file: PathBuf,
    },
    /// Write FILE as an MCAP file that Foxglove opens: every project channel as JSON with
    /// its JSON Schema, so that any field can be plotted by name.
    ///
    /// Streams the log (any length); a damaged or cut log gives every readable event, and
    /// the damage is reported. Channels of other projects are counted and left out.
    Export {
        /// The log file to read.
        file: PathBuf,
        /// The MCAP file to write.
        #[arg(long, value_name = "OUT.mcap")]
        mcap: PathBuf,
        /// Overwrite the MCAP file if it exists.
        #[arg(long)]
        force: bool,
    },
}

pub fn run(lcm_url: Option<&str>, cmd: &LogCommand, quiet: bool) -> anyhow::Result<()> {
    match cmd {
        LogCommand::Record { file, channel, force } => {
            let lcm = LcmInstall::locate()?;
            let mut c = Command::new(lcm.lcm_logger());
            c.arg(format!("--channel={channel}"));
            if let Some(url) = lcm_url {
                c.arg(format!("--lcm-url={url}"));
            }
            if *force {
                c.arg("--force");
            }
            c.arg(file);
            eprintln!("recording to {} (Ctrl-C to stop)", file.display());
            let status = c.status().context("cannot start lcm-logger")?;
            // lcm-logger exits through SIGINT on Ctrl-C; that is the normal end.
            if !status.success() && status.code().is_some() {
                bail!("lcm-logger exited with {status}");
            }
            Ok(())
        }
        LogCommand::Play { file, speed, channel } => {
            if !(speed.is_finite() && *speed > 0.0) {
                bail!("--speed must be a positive number, got {speed}");
            }
            if !file.is_file() {
                bail!("{} does not exist", file.display());
            }
            let events = hrc_bus::log::validate(file)
                .with_context(|| format!("{} is not a readable LCM log", file.display()))?;
            eprintln!("{}: {events} events", file.display());
            let lcm = LcmInstall::locate()?;
            let mut c = Command::new(lcm.lcm_logplayer());
            c.arg(format!("--speed={speed}"));
            if let Some(url) = lcm_url {
                c.arg(format!("--lcm-url={url}"));
            }
            if let Some(ch) = channel {
                c.arg(format!("--regexp={ch}"));
            }
            c.arg(file);
            let status = c.status().context("cannot start lcm-logplayer")?;
            if !status.success() {
                bail!("lcm-logplayer exited with {status}");
            }
            Ok(())
        }
        LogCommand::Dump { file } => {
            let summary = dump(file)?;
            print!("{summary}");
            Ok(())
        }
        LogCommand::Export { file, mcap, force } => export(file, mcap, *force, quiet),
    }
}

/// `hrc log export`: the log as MCAP, with a summary of what was written and skipped.
fn export(file: &Path, out: &Path, force: bool, quiet: bool) -> anyhow::Result<()> {
    if !file.is_file() {
        bail!("{} does not exist", file.display());
    }
    if out.exists() && !force {
        bail!("{} exists; give --force to overwrite it", out.display());
    }
    let started = std::time::Instant::now();
    let size = std::fs::metadata(file).map(|m| m.len()).unwrap_or(0);
    let mut bar = crate::progress::Progress::new(size.div_ceil(1 << 20).max(1), "MB", quiet);
    let report = hrc_replay::export::export_mcap(file, out, &mut |done, _| bar.set(done >> 20, ""))
        .with_context(|| format!("cannot export {}", file.display()))?;
    bar.finish("exported");
    let seconds = started.elapsed().as_secs_f64();
    println!("{:<32} {:>10}", "channel", "messages");
    for (channel, n) in &report.exported {
        println!("{channel:<32} {n:>10}");
    }
    println!("{:<32} {:>10}", "total", report.exported_total());
    for (channel, n) in &report.unknown_channels {
        println!("left out: {n} events of {channel}, a channel of no project type");
    }
    for (channel, n) in &report.undecodable {
        println!("left out: {n} events of {channel} that do not decode as its type");
    }
    if report.damaged_regions > 0 {
        println!(
            "damaged: {} stretches of the log, {} bytes, skipped; every readable event around them was used",
            report.damaged_regions, report.bytes_skipped
        );
    }
    println!(
        "wrote {} ({:.1} MB from {:.1} MB of log, {} of {} events) in {seconds:.2} s, {:.1} MB/s",
        out.display(),
        report.mcap_bytes as f64 / 1e6,
        report.log_bytes as f64 / 1e6,
        report.exported_total(),
        report.events,
        report.log_bytes as f64 / 1e6 / seconds.max(1e-9),
    );
    Ok(())
}

/// Per-channel counts of a log, decoded with the project's types.
#[derive(Debug, Default)]
pub struct LogSummary {
    channels: BTreeMap<String, (u64, u64)>,
}

impl std::fmt::Display for LogSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "{:<32} {:>10} {:>12}", "channel", "decoded", "undecodable")?;
        let (mut ok, mut bad) = (0, 0);
        for (ch, (d, u)) in &self.channels {
            writeln!(f, "{ch:<32} {d:>10} {u:>12}")?;
            ok += d;
            bad += u;
        }
        writeln!(f, "{:<32} {ok:>10} {bad:>12}", "total")
    }
}

/// Reads `file` with the project's log reader and decodes every message; a log that is
/// not well formed is an error that names the byte where it goes wrong.
pub fn dump(file: &std::path::Path) -> anyhow::Result<LogSummary> {
    if !file.is_file() {
        bail!("{} does not exist", file.display());
    }
    let mut summary = LogSummary::default();
    for event in hrc_bus::log::LogReader::open(file)? {
        let event = event.with_context(|| format!("{} is not a readable LCM log", file.display()))?;
        let counts = summary.channels.entry(event.channel.clone()).or_default();
        match AnyOnChannel::decode_from(&event.channel, &event.data) {
            Ok(_) => counts.0 += 1,
            Err(RecvError::Decode { .. } | RecvError::UnknownChannel(_)) => counts.1 += 1,
            Err(e) => bail!("{e}"),
        }
    }
    Ok(summary)
}
