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
        tracing::info!("{tag}: {}", u.text);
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

/// Home Assistant's REST API: `POST {base}/api/services/notify/{service}` with a
/// long-lived access token, e.g. the Alexa Media Player integration's
/// `notify.alexa_media` speaking on an Echo (`data.type = "announce"` or `"tts"`).
#[derive(Debug)]
pub struct HomeAssistantSink {
    addr: std::net::SocketAddr,
    host: String,
    service: String,
    targets: Vec<String>,
    kind: String,
    token: String,
    rt: tokio::runtime::Runtime,
}

/// The environment variable that holds Home Assistant's access token.
pub const HA_TOKEN_ENV: &str = "HRC_HA_TOKEN";

impl HomeAssistantSink {
    /// A sink for Home Assistant at `base_url` (`http://host:port`), notify service
    /// `service` (e.g. `alexa_media`), `targets` (e.g. `media_player.echo_lab`) and
    /// message type `kind` (`announce` or `tts`). The token comes from
    /// [`HA_TOKEN_ENV`].
    pub fn new(
        base_url: &str,
        service: &str,
        targets: Vec<String>,
        kind: &str,
    ) -> Result<HomeAssistantSink, SinkError> {
        let token = std::env::var(HA_TOKEN_ENV)
            .ok()
            .filter(|t| !t.trim().is_empty())
            .ok_or_else(|| SinkError(format!("set {HA_TOKEN_ENV} to a Home Assistant long-lived access token")))?;
        Self::with_token(base_url, service, targets, kind, token)
    }

    /// [`HomeAssistantSink::new`] with the token given.
    pub fn with_token(
        base_url: &str,
        service: &str,
        targets: Vec<String>,
        kind: &str,
        token: String,
    ) -> Result<HomeAssistantSink, SinkError> {
        let rest = base_url.strip_prefix("http://").ok_or_else(|| {
            SinkError(format!(
                "Home Assistant URL {base_url:?}: only http://host:port is supported (use a local address)"
            ))
        })?;
        let host = rest.trim_end_matches('/').to_owned();
        if host.contains('/') || host.is_empty() {
            return Err(SinkError(format!("Home Assistant URL {base_url:?}: give only http://host:port")));
        }
        let with_port = if host.contains(':') { host.clone() } else { format!("{host}:8123") };
        let addr = std::net::ToSocketAddrs::to_socket_addrs(&with_port)
            .map_err(|e| SinkError(format!("Home Assistant at {with_port}: {e}")))?
            .next()
            .ok_or_else(|| SinkError(format!("Home Assistant at {with_port}: no address")))?;
        if service.is_empty() || !service.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(SinkError(format!("notify service {service:?} is not a Home Assistant service name")));
        }
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .map_err(|e| SinkError(format!("runtime: {e}")))?;
        Ok(HomeAssistantSink {
            addr,
            host: with_port,
            service: service.to_owned(),
            targets,
            kind: kind.to_owned(),
            token,
            rt,
        })
    }
}

impl SpeechSink for HomeAssistantSink {
    fn speak(&mut self, u: &hrc::RobotUtterance) -> Result<(), SinkError> {
        let mut body = serde_json::json!({ "message": u.text, "data": { "type": self.kind } });
        if !self.targets.is_empty() {
            body["target"] = serde_json::json!(self.targets);
        }
        let path = format!("/api/services/notify/{}", self.service);
        let headers = [("Authorization", format!("Bearer {}", self.token)), ("Host", self.host.clone())];
        // Home Assistant answers once the service ran, or after 10 s.
        let (status, reply) = self
            .rt
            .block_on(crate::client::post(
                self.addr,
                &path,
                &headers,
                body.to_string().into_bytes(),
                std::time::Duration::from_secs(12),
            ))
            .map_err(SinkError)?;
        if status != 200 {
            return Err(SinkError(format!(
                "Home Assistant answered {status} to {path}: {}",
                String::from_utf8_lossy(&reply).chars().take(200).collect::<String>()
            )));
        }
        Ok(())
    }
    fn name(&self) -> &str {
        "home-assistant"
    }
}
