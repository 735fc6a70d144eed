//! The Alexa custom-skill web endpoint on hyper 1.x: raw body (size-capped, read with a
//! deadline), request verification on the raw bytes, the envelope turned into an
//! operator request on the bus, and the decision layer's reply spoken back within
//! Alexa's 8 s. Connections are [`crate::server`]'s: capped, the longest idle one
//! closed for a newcomer, graceful shutdown — the endpoint faces the internet, and
//! "Alexa, stop" is an ordinary request that no idle client may lock out.

use std::future::Future;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime};

use hrc_alexa_verify::Verifier;
use http::{Method, Request, Response, StatusCode};
use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use serde_json::Value;
use tokio::net::TcpListener;

use crate::alexa::{self, AlexaRequest, RequestKind};
use crate::gateway::{Ask, BusGateway};
use crate::intents;
use crate::server::{Body, Limits, Service, read_body};

/// How the endpoint behaves.
pub struct EndpointConfig {
    /// Request verification; `None` only with `--insecure-skip-verification`.
    pub verifier: Option<Arc<Verifier>>,
    /// The answer's deadline from the request's arrival: reading, verification and the
    /// decision layer's reply together (Alexa allows about 8 s).
    pub reply_timeout: Duration,
    /// Largest accepted body, bytes.
    pub max_body_bytes: usize,
    /// Its connections (the read deadline is also the body's); `limits.tls` serves HTTPS
    /// with a certificate and key (`None`: plain HTTP behind a TLS-terminating tunnel or
    /// proxy).
    pub limits: Limits,
}

impl std::fmt::Debug for EndpointConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EndpointConfig")
            .field("verification", &self.verifier.is_some())
            .field("reply_timeout", &self.reply_timeout)
            .field("max_body_bytes", &self.max_body_bytes)
            .field("limits", &self.limits)
            .finish()
    }
}

impl EndpointConfig {
    /// The defaults: 6 s for a reply, 64 KiB bodies, 10 s to read, 64 connections, 16
    /// from one address, 5 s idle.
    pub fn new(verifier: Option<Arc<Verifier>>) -> EndpointConfig {
        EndpointConfig {
            verifier,
            reply_timeout: Duration::from_secs(6),
            max_body_bytes: 64 * 1024,
            limits: Limits {
                read_timeout: Duration::from_secs(10),
                max_connections: 64,
                max_connections_per_client: 16,
                idle_timeout: Duration::from_secs(5),
                tls: None,
            },
        }
    }
}

/// Why [`tls_config`] could not make a TLS configuration. The error from below is the
/// [`source`](std::error::Error::source).
#[derive(Debug)]
#[non_exhaustive]
pub enum TlsConfigError {
    /// A PEM file could not be read or parsed.
    Pem {
        /// The file.
        path: std::path::PathBuf,
        /// The reader's error.
        source: rustls_pki_types::pem::Error,
    },
    /// The certificate file holds no certificate.
    NoCertificate {
        /// The file.
        path: std::path::PathBuf,
    },
    /// rustls has no protocol version for its provider.
    Protocol(tokio_rustls::rustls::Error),
    /// rustls refused the certificate chain with the key.
    KeyMismatch(tokio_rustls::rustls::Error),
}

impl std::fmt::Display for TlsConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TlsConfigError::Pem { path, source } => write!(f, "{}: {source}", path.display()),
            TlsConfigError::NoCertificate { path } => write!(f, "{}: no certificate", path.display()),
            TlsConfigError::Protocol(e) => write!(f, "{e}"),
            TlsConfigError::KeyMismatch(e) => write!(f, "certificate and key do not fit: {e}"),
        }
    }
}

impl std::error::Error for TlsConfigError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            TlsConfigError::Pem { source, .. } => Some(source),
            TlsConfigError::NoCertificate { .. } => None,
            TlsConfigError::Protocol(e) | TlsConfigError::KeyMismatch(e) => Some(e),
        }
    }
}

/// The TLS configuration of an HTTPS endpoint from a PEM certificate chain and a PEM
/// private key (HTTP/1.1 only).
pub fn tls_config(
    cert_pem: &std::path::Path,
    key_pem: &std::path::Path,
) -> Result<Arc<tokio_rustls::rustls::ServerConfig>, TlsConfigError> {
    use rustls_pki_types::pem::PemObject;
    use rustls_pki_types::{CertificateDer, PrivateKeyDer};
    fn pem(path: &std::path::Path) -> impl FnOnce(rustls_pki_types::pem::Error) -> TlsConfigError + '_ {
        move |source| TlsConfigError::Pem { path: path.to_path_buf(), source }
    }
    let certs: Vec<CertificateDer<'static>> =
        CertificateDer::pem_file_iter(cert_pem).and_then(|it| it.collect::<Result<_, _>>()).map_err(pem(cert_pem))?;
    if certs.is_empty() {
        return Err(TlsConfigError::NoCertificate { path: cert_pem.to_path_buf() });
    }
    let key = PrivateKeyDer::from_pem_file(key_pem).map_err(pem(key_pem))?;
    // rustls marks its ring provider deprecated (no post-quantum key exchange); the
    // project stays off aws-lc-rs on purpose.
    #[allow(deprecated)]
    let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
    let mut cfg = tokio_rustls::rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(TlsConfigError::Protocol)?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map_err(TlsConfigError::KeyMismatch)?;
    cfg.alpn_protocols = vec![b"http/1.1".to_vec()];
    Ok(Arc::new(cfg))
}

/// Counters of the endpoint.
#[derive(Debug, Default)]
pub struct EndpointStats {
    /// Requests answered with 200.
    pub answered: AtomicU64,
    /// Requests refused by verification (400).
    pub refused: AtomicU64,
    /// Other client errors (4xx).
    pub bad_requests: AtomicU64,
    /// Replies that did not come in time.
    pub reply_timeouts: AtomicU64,
    /// Idle connections closed to make room for a new one or after the idle timeout.
    pub idle_closed: AtomicU64,
}

/// What the robot says when the decision layer does not answer in time.
pub const NO_REPLY: &str = "I am still working on that. Ask me again in a moment.";
/// The reprompt of a proposal.
pub const PROPOSAL_REPROMPT: &str = "Shall I? Please say yes or no.";
/// The reprompt after the skill is opened.
pub const LAUNCH_REPROMPT: &str = "What should I do?";

fn reply(status: StatusCode, body: Value) -> Response<Body> {
    let mut r = Response::new(Full::new(Bytes::from(body.to_string())));
    *r.status_mut() = status;
    r.headers_mut()
        .insert(http::header::CONTENT_TYPE, http::HeaderValue::from_static("application/json;charset=UTF-8"));
    r
}

fn refuse(status: StatusCode, why: &str) -> Response<Body> {
    reply(status, serde_json::json!({ "error": why }))
}

struct Shared {
    cfg: EndpointConfig,
    gateway: Arc<BusGateway>,
    stats: Arc<EndpointStats>,
}
async fn handle(shared: Arc<Shared>, req: Request<Incoming>) -> Response<Body> {
    // One deadline from arrival: reading, verification (a cold chain download included)
    // and the robot's reply share Alexa's budget.
    let arrived = Instant::now();
    let s = &shared;
    if req.method() != Method::POST {
        s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
        let mut r = refuse(StatusCode::METHOD_NOT_ALLOWED, "the skill endpoint accepts POST only");
        r.headers_mut().insert(http::header::ALLOW, http::HeaderValue::from_static("POST"));
        return r;
    }
    let (parts, body) = req.into_parts();
    let body = match read_body(body, s.cfg.max_body_bytes, s.cfg.limits.read_timeout).await {
        Ok(b) => b,
        Err(e) => {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            return refuse(e.status(), &e.reason("the body"));
        }
    };
    let envelope = match &s.cfg.verifier {
        Some(v) => match v.verify(&parts.headers, &body, SystemTime::now()).await {
            Ok(ok) => ok.envelope,
            Err(e) => {
                s.stats.refused.fetch_add(1, Ordering::Relaxed);
                tracing::warn!("voice: refused a request: {e}");
                return refuse(StatusCode::BAD_REQUEST, e.reason());
            }
        },
        None => {
            tracing::warn!("voice: request verification is off (--insecure-skip-verification)");
            match serde_json::from_slice::<Value>(&body) {
                Ok(v) => v,
                Err(_) => {
                    s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
                    return refuse(StatusCode::BAD_REQUEST, "the body is not JSON");
                }
            }
        }
    };
    let request = match AlexaRequest::from_envelope(&envelope) {
        Ok(r) => r,
        Err(e) => {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            return refuse(StatusCode::BAD_REQUEST, e.0);
        }
    };
    let left = s.cfg.reply_timeout.saturating_sub(arrived.elapsed()).max(Duration::from_millis(100));
    let answer = answer(s, request, left).await;
    s.stats.answered.fetch_add(1, Ordering::Relaxed);
    reply(StatusCode::OK, answer)
}
async fn answer(s: &Shared, request: AlexaRequest, reply_within: Duration) -> Value {
    let (intent, slots, launch) = match request.kind {
        RequestKind::SessionEnded { reason, error } => {
            if !error.is_empty() {
                tracing::info!("voice: session ended ({reason}): {error}");
            }
            return alexa::empty();
        }
        RequestKind::Other(_) => return alexa::empty(),
        RequestKind::CanFulfill { name, slots } => {
            // No side effects: answered from the vocabulary alone.
            let known = intents::is_known(&name);
            let slots: Vec<(String, bool)> = slots.iter().map(|sl| (sl.name.clone(), known)).collect();
            return alexa::can_fulfill(known, &slots);
        }
        RequestKind::Launch => (intents::names::LAUNCH.to_owned(), Vec::new(), true),
        RequestKind::Intent { name, slots } => (name, slots, false),
    };
    let slots = slots.into_iter().map(|sl| (sl.name, sl.value, sl.resolved_id)).collect();
    let ask = Ask { channel: "alexa".into(), session_id: request.session_id, intent, slots, text: String::new() }
        .answering(request.proposal_id);
    match s.gateway.ask(&ask, reply_within).await {
        Ok(Some(u)) if u.expects_answer && u.proposal_id != 0 => {
            alexa::speak_proposal(&u.text, PROPOSAL_REPROMPT, u.proposal_id)
        }
        Ok(Some(u)) if u.expects_answer => alexa::speak(&u.text, Some(PROPOSAL_REPROMPT), false),
        Ok(Some(u)) if launch => alexa::speak(&u.text, Some(LAUNCH_REPROMPT), false),
        // A plain answer ends the session; the operator speaks again with the wake word.
        Ok(Some(u)) => alexa::speak(&u.text, None, false),
        Ok(None) => {
            s.stats.reply_timeouts.fetch_add(1, Ordering::Relaxed);
            alexa::speak(NO_REPLY, None, true)
        }
        Err(e) => {
            tracing::error!("voice: cannot publish the request: {e}");
            alexa::speak("I cannot reach the robot right now.", None, false)
        }
    }
}

impl Service for Shared {
    fn call(self: &Arc<Self>, req: Request<Incoming>) -> impl Future<Output = Response<Body>> + Send {
        handle(self.clone(), req)
    }
    fn refused_connection(&self) {
        self.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
    }
    fn idle_closed(&self) {
        self.stats.idle_closed.fetch_add(1, Ordering::Relaxed);
    }
}

/// Serves the endpoint on `listener` until `shutdown` completes, then lets the open
/// connections finish their request.
pub async fn serve(
    listener: TcpListener,
    cfg: EndpointConfig,
    gateway: Arc<BusGateway>,
    stats: Arc<EndpointStats>,
    shutdown: impl Future<Output = ()>,
) -> std::io::Result<()> {
    let limits = cfg.limits.clone();
    crate::server::serve(listener, limits, Arc::new(Shared { cfg, gateway, stats }), shutdown).await
}
