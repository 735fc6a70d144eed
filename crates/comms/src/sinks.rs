//! Robot-initiated speech: announcements and proposals that answer no request are
//! spoken by pluggable sinks. Replies to a request are spoken by the channel that asked
//! (Alexa in its HTTP answer, the shell on its terminal) and are not repeated here.

use std::path::PathBuf;
use std::process::{Command, ExitStatus, Stdio};

use hrc_msgs::hrc;

/// Something that can speak a sentence.
pub trait SpeechSink: Send {
    /// Speaks (or shows) `text`; errors are reported, never fatal.
    fn speak(&mut self, u: &hrc::RobotUtterance) -> Result<(), SinkError>;
    /// Name for logs.
    fn name(&self) -> &str;
}

/// A sink could not be set up, or failed to speak.
#[derive(Debug)]
#[non_exhaustive]
pub enum SinkError {
    /// The speech program does not run (`<program> --version` failed).
    NotInstalled {
        /// The program.
        program: PathBuf,
    },
    /// The directory for WAV files could not be created.
    WavDir {
        /// The directory.
        dir: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// Starting espeak-ng, writing its input or waiting for it failed.
    Espeak(std::io::Error),
    /// espeak-ng ran and failed.
    EspeakFailed {
        /// How it exited.
        status: ExitStatus,
        /// What it wrote to standard error.
        stderr: String,
    },
    /// [`HA_TOKEN_ENV`] is not set, or empty.
    NoToken,
    /// The Home Assistant URL is not `http://…`.
    NotHttp {
        /// The URL given.
        url: String,
    },
    /// The Home Assistant URL has a path, or no host.
    NotHostPort {
        /// The URL given.
        url: String,
    },
    /// Home Assistant's host name could not be resolved.
    Resolve {
        /// `host:port`.
        host: String,
        /// The resolver's error.
        source: std::io::Error,
    },
    /// Home Assistant's host name resolved to no address.
    NoAddress {
        /// `host:port`.
        host: String,
    },
    /// The notify service is not a Home Assistant service name.
    ServiceName {
        /// The service given.
        service: String,
    },
    /// The sink's tokio runtime could not be built.
    Runtime(std::io::Error),
    /// The request to Home Assistant got no answer.
    Http(crate::client::ClientError),
    /// Home Assistant answered with a status other than 200.
    Status {
        /// The status.
        status: u16,
        /// The path posted to.
        path: String,
        /// The start of the answer's body.
        body: String,
    },
}

impl std::fmt::Display for SinkError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SinkError::NotInstalled { program } => {
                write!(f, "{} does not run; install espeak-ng or choose another speech sink", program.display())
            }
            SinkError::WavDir { dir, source } => write!(f, "{}: {source}", dir.display()),
            SinkError::Espeak(e) => write!(f, "espeak-ng: {e}"),
            SinkError::EspeakFailed { stderr, .. } => write!(f, "espeak-ng failed: {stderr}"),
            SinkError::NoToken => write!(f, "set {HA_TOKEN_ENV} to a Home Assistant long-lived access token"),
            SinkError::NotHttp { url } => {
                write!(f, "Home Assistant URL {url:?}: only http://host:port is supported (use a local address)")
            }
            SinkError::NotHostPort { url } => write!(f, "Home Assistant URL {url:?}: give only http://host:port"),
            SinkError::Resolve { host, source } => write!(f, "Home Assistant at {host}: {source}"),
            SinkError::NoAddress { host } => write!(f, "Home Assistant at {host}: no address"),
            SinkError::ServiceName { service } => {
                write!(f, "notify service {service:?} is not a Home Assistant service name")
            }
            SinkError::Runtime(e) => write!(f, "runtime: {e}"),
            SinkError::Http(e) => write!(f, "{e}"),
            SinkError::Status { status, path, body } => write!(f, "Home Assistant answered {status} to {path}: {body}"),
        }
    }
}

impl std::error::Error for SinkError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            SinkError::WavDir { source, .. } | SinkError::Resolve { source, .. } => Some(source),
            SinkError::Espeak(e) | SinkError::Runtime(e) => Some(e),
            SinkError::Http(e) => Some(e),
            _ => None,
        }
    }
}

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
            return Err(SinkError::NotInstalled { program });
        }
        if let Some(d) = &wav_dir {
            std::fs::create_dir_all(d).map_err(|source| SinkError::WavDir { dir: d.clone(), source })?;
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
        let mut child = c.spawn().map_err(SinkError::Espeak)?;
        if let Some(mut stdin) = child.stdin.take() {
            use std::io::Write;
            stdin.write_all(u.text.as_bytes()).map_err(SinkError::Espeak)?;
        }
        let out = child.wait_with_output().map_err(SinkError::Espeak)?;
        if !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr).trim().to_owned();
            return Err(SinkError::EspeakFailed { status: out.status, stderr });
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
        let token = std::env::var(HA_TOKEN_ENV).ok().filter(|t| !t.trim().is_empty()).ok_or(SinkError::NoToken)?;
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
        let rest = base_url.strip_prefix("http://").ok_or_else(|| SinkError::NotHttp { url: base_url.to_owned() })?;
        let host = rest.trim_end_matches('/').to_owned();
        if host.contains('/') || host.is_empty() {
            return Err(SinkError::NotHostPort { url: base_url.to_owned() });
        }
        let with_port = if host.contains(':') { host.clone() } else { format!("{host}:8123") };
        let addr = std::net::ToSocketAddrs::to_socket_addrs(&with_port)
            .map_err(|source| SinkError::Resolve { host: with_port.clone(), source })?
            .next()
            .ok_or_else(|| SinkError::NoAddress { host: with_port.clone() })?;
        if service.is_empty() || !service.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(SinkError::ServiceName { service: service.to_owned() });
        }
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(SinkError::Runtime)?;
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
            .map_err(SinkError::Http)?;
        if status != 200 {
            let body = String::from_utf8_lossy(&reply).chars().take(200).collect::<String>();
            return Err(SinkError::Status { status, path, body });
        }
        Ok(())
    }
    fn name(&self) -> &str {
        "home-assistant"
    }
}
