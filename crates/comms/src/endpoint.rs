//! The Alexa custom-skill web endpoint on hyper 1.x: raw body (size-capped, read with a
//! deadline), request verification on the raw bytes, the envelope turned into an
//! operator request on the bus, and the decision layer's reply spoken back within
//! Alexa's 8 s. A connection cap and graceful shutdown as in mini-redis.

use std::convert::Infallible;
use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant, SystemTime};

use hrc_alexa_verify::Verifier;
use http::{Method, Request, Response, StatusCode};
use http_body_util::{BodyExt, Full, Limited};
use hyper::body::{Bytes, Incoming};
use hyper::service::service_fn;
use hyper_util::rt::{TokioIo, TokioTimer};
use serde_json::Value;
use tokio::net::TcpListener;
use tokio::sync::{Semaphore, watch};

use crate::alexa::{self, AlexaRequest, RequestKind};
use crate::gateway::{Ask, BusGateway};
use crate::intents;

/// How the endpoint behaves.
pub struct EndpointConfig {
    /// Request verification; `None` only with `--insecure-skip-verification`.
    pub verifier: Option<Arc<Verifier>>,
    /// The answer's deadline from the request's arrival: reading, verification and the
    /// decision layer's reply together (Alexa allows about 8 s).
    pub reply_timeout: Duration,
    /// Largest accepted body, bytes.
    pub max_body_bytes: usize,
    /// Deadline for reading the headers and the body.
    pub read_timeout: Duration,
    /// Connections served at once; more wait to be accepted.
    pub max_connections: usize,
    /// Serve HTTPS with this certificate and key (`None`: plain HTTP behind a
    /// TLS-terminating tunnel or proxy).
    pub tls: Option<Arc<tokio_rustls::rustls::ServerConfig>>,
}

impl std::fmt::Debug for EndpointConfig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EndpointConfig")
            .field("verification", &self.verifier.is_some())
            .field("reply_timeout", &self.reply_timeout)
            .field("max_body_bytes", &self.max_body_bytes)
            .field("read_timeout", &self.read_timeout)
            .field("max_connections", &self.max_connections)
            .field("tls", &self.tls.is_some())
            .finish()
    }
}

impl EndpointConfig {
    /// The defaults: 6 s for a reply, 64 KiB bodies, 10 s to read, 64 connections.
    pub fn new(verifier: Option<Arc<Verifier>>) -> EndpointConfig {
        EndpointConfig {
            verifier,
            reply_timeout: Duration::from_secs(6),
            max_body_bytes: 64 * 1024,
            read_timeout: Duration::from_secs(10),
            max_connections: 64,
            tls: None,
        }
    }
}

/// The TLS configuration of an HTTPS endpoint from a PEM certificate chain and a PEM
/// private key (HTTP/1.1 only).
pub fn tls_config(
    cert_pem: &std::path::Path,
    key_pem: &std::path::Path,
) -> Result<Arc<tokio_rustls::rustls::ServerConfig>, String> {
    use rustls_pki_types::pem::PemObject;
    use rustls_pki_types::{CertificateDer, PrivateKeyDer};
    let certs: Vec<CertificateDer<'static>> = CertificateDer::pem_file_iter(cert_pem)
        .and_then(|it| it.collect::<Result<_, _>>())
        .map_err(|e| format!("{}: {e}", cert_pem.display()))?;
    if certs.is_empty() {
        return Err(format!("{}: no certificate", cert_pem.display()));
    }
    let key = PrivateKeyDer::from_pem_file(key_pem).map_err(|e| format!("{}: {e}", key_pem.display()))?;
    // rustls marks its ring provider deprecated (no post-quantum key exchange); the
    // project stays off aws-lc-rs on purpose.
    #[allow(deprecated)]
    let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
    let mut cfg = tokio_rustls::rustls::ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .map_err(|e| e.to_string())?
        .with_no_client_auth()
        .with_single_cert(certs, key)
        .map_err(|e| format!("certificate and key do not fit: {e}"))?;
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
}

/// What the robot says when the decision layer does not answer in time.
pub const NO_REPLY: &str = "I am still working on that. Ask me again in a moment.";
/// The reprompt of a proposal.
pub const PROPOSAL_REPROMPT: &str = "Shall I? Please say yes or no.";
/// The reprompt after the skill is opened.
pub const LAUNCH_REPROMPT: &str = "What should I do?";

type Body = Full<Bytes>;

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

async fn handle(shared: Arc<Shared>, req: Request<Incoming>) -> Result<Response<Body>, Infallible> {
    // One deadline from arrival: reading, verification (a cold chain download included)
    // and the robot's reply share Alexa's budget.
    let arrived = Instant::now();
    let s = &shared;
    if req.method() != Method::POST {
        s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
        let mut r = refuse(StatusCode::METHOD_NOT_ALLOWED, "the skill endpoint accepts POST only");
        r.headers_mut().insert(http::header::ALLOW, http::HeaderValue::from_static("POST"));
        return Ok(r);
    }
    let (parts, body) = req.into_parts();
    let body = match tokio::time::timeout(s.cfg.read_timeout, Limited::new(body, s.cfg.max_body_bytes).collect()).await
    {
        Err(_) => {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            return Ok(refuse(StatusCode::REQUEST_TIMEOUT, "the body was not received in time"));
        }
        Ok(Err(e)) => {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            let too_big = e.downcast_ref::<http_body_util::LengthLimitError>().is_some();
            return Ok(if too_big {
                refuse(StatusCode::PAYLOAD_TOO_LARGE, "the body is too large")
            } else {
                refuse(StatusCode::BAD_REQUEST, "the body could not be read")
            });
        }
        Ok(Ok(b)) => b.to_bytes(),
    };
    let envelope = match &s.cfg.verifier {
        Some(v) => match v.verify(&parts.headers, &body, SystemTime::now()).await {
            Ok(ok) => ok.envelope,
            Err(e) => {
                s.stats.refused.fetch_add(1, Ordering::Relaxed);
                eprintln!("voice: refused a request: {e}");
                return Ok(refuse(StatusCode::BAD_REQUEST, e.reason()));
            }
        },
        None => {
            eprintln!("voice: WARNING: request verification is off (--insecure-skip-verification)");
            match serde_json::from_slice::<Value>(&body) {
                Ok(v) => v,
                Err(_) => {
                    s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
                    return Ok(refuse(StatusCode::BAD_REQUEST, "the body is not JSON"));
                }
            }
        }
    };
    let request = match AlexaRequest::from_envelope(&envelope) {
        Ok(r) => r,
        Err(e) => {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            return Ok(refuse(StatusCode::BAD_REQUEST, e.0));
        }
    };
    let left = s.cfg.reply_timeout.saturating_sub(arrived.elapsed()).max(Duration::from_millis(100));
    let answer = answer(s, request, left).await;
    s.stats.answered.fetch_add(1, Ordering::Relaxed);
    Ok(reply(StatusCode::OK, answer))
}

async fn answer(s: &Shared, request: AlexaRequest, reply_within: Duration) -> Value {
    let (intent, slots, launch) = match request.kind {
        RequestKind::SessionEnded { reason, error } => {
            if !error.is_empty() {
                eprintln!("voice: session ended ({reason}): {error}");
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
    let mut slots: Vec<(String, String, String)> =
        slots.into_iter().map(|sl| (sl.name, sl.value, sl.resolved_id)).collect();
    if let Some(id) = request.proposal_id
        && (intent == intents::names::YES || intent == intents::names::NO)
    {
        slots.push((intents::names::SLOT_PROPOSAL.into(), id.to_string(), String::new()));
    }
    let ask = Ask { channel: "alexa".into(), session_id: request.session_id, intent, slots, text: String::new() };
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
            eprintln!("voice: cannot publish the request: {e}");
            alexa::speak("I cannot reach the robot right now.", None, false)
        }
    }
}

/// One connection, HTTP/1.1, until it closes or the endpoint shuts down (then the
/// request in flight is finished).
async fn serve_io<I>(io: I, shared: Arc<Shared>, mut closing: watch::Receiver<bool>, read_timeout: Duration)
where
    I: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let service = service_fn(move |req| handle(shared.clone(), req));
    let conn = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(read_timeout)
        .serve_connection(TokioIo::new(io), service);
    tokio::pin!(conn);
    let closed = async move {
        loop {
            let now_closing = *closing.borrow();
            if now_closing || closing.changed().await.is_err() {
                break;
            }
        }
    };
    tokio::select! {
        _ = conn.as_mut() => {}
        _ = closed => {
            conn.as_mut().graceful_shutdown();
            let _ = conn.await;
        }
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
    let limit = Arc::new(Semaphore::new(cfg.max_connections.max(1)));
    let read_timeout = cfg.read_timeout;
    let tls = cfg.tls.clone().map(tokio_rustls::TlsAcceptor::from);
    let shared = Arc::new(Shared { cfg, gateway, stats });
    let (closing_tx, closing_rx) = watch::channel(false);
    let mut tasks = tokio::task::JoinSet::new();
    tokio::pin!(shutdown);
    loop {
        let permit = tokio::select! {
            _ = &mut shutdown => break,
            p = limit.clone().acquire_owned() => match p { Ok(p) => p, Err(_) => break },
        };
        let (stream, _peer): (_, SocketAddr) = tokio::select! {
            _ = &mut shutdown => break,
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors and the like: back off instead of spinning.
                    eprintln!("voice: accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        let _ = stream.set_nodelay(true);
        let shared = shared.clone();
        let closing = closing_rx.clone();
        let tls = tls.clone();
        tasks.spawn(async move {
            let _permit = permit;
            match tls {
                None => serve_io(stream, shared, closing, read_timeout).await,
                Some(acceptor) => match tokio::time::timeout(read_timeout, acceptor.accept(stream)).await {
                    Ok(Ok(s)) => serve_io(s, shared, closing, read_timeout).await,
                    Ok(Err(_)) | Err(_) => {
                        shared.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
                    }
                },
            }
        });
        while tasks.try_join_next().is_some() {}
    }
    let _ = closing_tx.send(true);
    let deadline = Instant::now() + Duration::from_secs(10);
    while !tasks.is_empty() {
        let left = deadline.saturating_duration_since(Instant::now());
        if tokio::time::timeout(left, tasks.join_next()).await.is_err() {
            tasks.abort_all();
            break;
        }
    }
    Ok(())
}
