//! `hrc log record|play|dump`: lcm-logger and lcm-logplayer of LCM 1.5.3, and a
//! decoding summary of a log read by the project's own reader (`hrc_bus::log`, which
//! checks every length; a log is also checked before lcm-logplayer reads it).

use std::collections::BTreeMap;
use std::path::PathBuf;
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
}

pub fn run(lcm_url: Option<&str>, cmd: &LogCommand) -> anyhow::Result<()> {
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
    }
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
