//! Robot-initiated speech: announcements and proposals that answer no request are
//! spoken by pluggable sinks. Replies to a request are spoken by the channel that asked
//! (Alexa in its HTTP answer, the shell on its terminal) and are not repeated here.

use std::path::PathBuf;
use std::process::{Command, Stdio};

use hrc_msgs::hrc;

/// Something that can speak a sentence.
pub trait SpeechSink: Send {
    /// Speaks (or shows) `text`; errors are reported, never fatal.
    fn speak(&mut self, u: &hrc::RobotUtterance) -> Result<(), SinkError>;
    /// Name for logs.
    fn name(&self) -> &str;
}

/// A sink failed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SinkError(pub String);

impl std::fmt::Display for SinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SinkError {}

/// Whether a sink speaks this utterance: robot-initiated speech only.
pub fn is_robot_initiated(u: &hrc::RobotUtterance) -> bool {
    u.reply_to == 0
        && (u.kind == hrc::RobotUtterance::KIND_ANNOUNCEMENT || u.kind == hrc::RobotUtterance::KIND_PROPOSAL)
}

/// Prints to standard error.
#[derive(Debug, Default)]
pub struct ConsoleSink;

impl SpeechSink for ConsoleSink {
    fn speak(&mut self, u: &hrc::RobotUtterance) -> Result<(), SinkError> {
        let tag = if u.kind == hrc::RobotUtterance::KIND_PROPOSAL { "robot asks" } else { "robot says" };
        eprintln!("{tag}: {}", u.text);
        Ok(())
    }
    fn name(&self) -> &str {
        "console"
    }
}

/// espeak-ng, to the speaker or to one WAV file per utterance.
#[derive(Debug, Clone)]
pub struct EspeakSink {
    program: PathBuf,
    wav_dir: Option<PathBuf>,
    voice: String,
    words_per_minute: u32,
    count: u64,
}

impl EspeakSink {
    /// Speaks through `program` (normally `espeak-ng`); with `wav_dir`, writes
    /// `utterance-<id>.wav` files there instead of playing.
    pub fn new(program: PathBuf, wav_dir: Option<PathBuf>) -> Result<EspeakSink, SinkError> {
        let ok = Command::new(&program)
            .arg("--version")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        if !ok {
            return Err(SinkError(format!(
                "{} does not run; install espeak-ng or choose another speech sink",
                program.display()
            )));
        }
        if let Some(d) = &wav_dir {
            std::fs::create_dir_all(d).map_err(|e| SinkError(format!("{}: {e}", d.display())))?;
        }
        Ok(EspeakSink { program, wav_dir, voice: "en-us".into(), words_per_minute: 165, count: 0 })
    }

    /// Files written so far.
    pub fn count(&self) -> u64 {
        self.count
    }
}

impl SpeechSink for EspeakSink {
    fn speak(&mut self, u: &hrc::RobotUtterance) -> Result<(), SinkError> {
        let mut c = Command::new(&self.program);
        c.arg("-v").arg(&self.voice).arg("-s").arg(self.words_per_minute.to_string());
        if let Some(d) = &self.wav_dir {
            c.arg("-w").arg(d.join(format!("utterance-{}.wav", u.utterance_id)));
        }
        // The text goes through stdin, never through a shell.
        c.arg("--stdin").stdin(Stdio::piped()).stdout(Stdio::null()).stderr(Stdio::piped());
        let mut child = c.spawn().map_err(|e| SinkError(format!("espeak-ng: {e}")))?;
        if let Some(mut stdin) = child.stdin.take() {
            use std::io::Write;
            stdin.write_all(u.text.as_bytes()).map_err(|e| SinkError(format!("espeak-ng: {e}")))?;
        }
        let out = child.wait_with_output().map_err(|e| SinkError(format!("espeak-ng: {e}")))?;
        if !out.status.success() {
            return Err(SinkError(format!("espeak-ng failed: {}", String::from_utf8_lossy(&out.stderr).trim())));
        }
        self.count += 1;
        Ok(())
    }
    fn name(&self) -> &str {
        "espeak-ng"
    }
}
