//! The Alexa custom-skill web endpoint on hyper 1.x: raw body (size-capped, read with a
//! deadline), request verification on the raw bytes, the envelope turned into an
//! operator request on the bus, and the decision layer's reply spoken back within
//! Alexa's 8 s. A connection cap and graceful shutdown as in mini-redis.
//!
//! The endpoint faces the internet, and "Alexa, stop" is an ordinary request: a client
//! that opens connections and sends nothing must not lock the operator out. So the cap
//! is not a queue. Every connection is accepted; when the cap (or the per-client cap)
//! is reached, the connection that has been idle longest (no request in flight) is
//! closed to make room, and an idle connection is closed after `idle_timeout` anyway.
//! A request in flight is never cut: only when every connection is busy does a new one
//! wait for a free place.

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant, SystemTime};

use hrc_alexa_verify::Verifier;
use http::{Method, Request, Response, StatusCode};
use http_body_util::{BodyExt, Full, Limited};
use hyper::body::{Bytes, Incoming};
use hyper::service::service_fn;
use hyper_util::rt::{TokioIo, TokioTimer};
use serde_json::Value;
use tokio::net::TcpListener;
use tokio::sync::{Notify, Semaphore, watch};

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
    /// Connections open at once; at the cap the longest idle one is closed for a new one.
    pub max_connections: usize,
    /// Connections open at once from one address, the same way.
    pub max_connections_per_client: usize,
    /// A connection without a request in flight for this long is closed.
    pub idle_timeout: Duration,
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
            .field("max_connections_per_client", &self.max_connections_per_client)
            .field("idle_timeout", &self.idle_timeout)
            .field("tls", &self.tls.is_some())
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
            read_timeout: Duration::from_secs(10),
            max_connections: 64,
            max_connections_per_client: 16,
            idle_timeout: Duration::from_secs(5),
            tls: None,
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

/// One open connection as the registry sees it.
struct Conn {
    peer: IpAddr,
    /// Requests in flight on it.
    busy: AtomicUsize,
    /// When it last began or finished a request, ms since the endpoint started.
    last_active_ms: AtomicU64,
    /// Closes it (an idle connection, to make room).
    close: Notify,
    /// Told to close: no longer counted.
    closing: AtomicBool,
}

/// Marks a request in flight on its connection for as long as it lives.
struct InFlight<'a> {
    conn: &'a Conn,
    epoch: Instant,
}

impl<'a> InFlight<'a> {
    fn new(conn: &'a Conn, epoch: Instant) -> Self {
        conn.busy.fetch_add(1, Ordering::AcqRel);
        conn.last_active_ms.store(ms_since(epoch), Ordering::Release);
        InFlight { conn, epoch }
    }
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.conn.last_active_ms.store(ms_since(self.epoch), Ordering::Release);
        self.conn.busy.fetch_sub(1, Ordering::AcqRel);
    }
}

fn ms_since(epoch: Instant) -> u64 {
    u64::try_from(epoch.elapsed().as_millis()).unwrap_or(u64::MAX)
}

/// The open connections, to find the one to close when there is no room.
#[derive(Default)]
struct Registry {
    conns: Mutex<HashMap<u64, Arc<Conn>>>,
}

impl Registry {
    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<u64, Arc<Conn>>> {
        self.conns.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Closes the longest idle connection (of `peer` only, if given); false if every
    /// one has a request in flight. Activity is kept to the millisecond, so a burst of
    /// connections shares one time: among those the oldest (the lowest id, ids being
    /// given in accept order) goes, never one picked by the map's order.
    fn close_longest_idle(&self, peer: Option<IpAddr>) -> bool {
        let conns = self.lock();
        let idle = conns
            .iter()
            .filter(|(_, c)| {
                peer.is_none_or(|p| c.peer == p)
                    && c.busy.load(Ordering::Acquire) == 0
                    && !c.closing.load(Ordering::Acquire)
            })
            .min_by_key(|(id, c)| (c.last_active_ms.load(Ordering::Acquire), **id));
        match idle.map(|(_, c)| c) {
            Some(c) => {
                c.closing.store(true, Ordering::Release);
                c.close.notify_one();
                true
            }
            None => false,
        }
    }

    fn count_of(&self, peer: IpAddr) -> usize {
        self.lock().values().filter(|c| c.peer == peer && !c.closing.load(Ordering::Acquire)).count()
    }
}

async fn handle(
    shared: Arc<Shared>,
    conn: Arc<Conn>,
    epoch: Instant,
    req: Request<Incoming>,
) -> Result<Response<Body>, Infallible> {
    let _in_flight = InFlight::new(&conn, epoch);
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
                tracing::warn!("voice: refused a request: {e}");
                return Ok(refuse(StatusCode::BAD_REQUEST, e.reason()));
            }
        },
        None => {
            tracing::warn!("voice: request verification is off (--insecure-skip-verification)");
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
            tracing::error!("voice: cannot publish the request: {e}");
            alexa::speak("I cannot reach the robot right now.", None, false)
        }
    }
}

/// One connection, HTTP/1.1, until it closes, is closed for being idle, or the endpoint
/// shuts down (then the request in flight is finished).
async fn serve_io<I>(io: I, shared: Arc<Shared>, conn: Arc<Conn>, epoch: Instant, mut closing: watch::Receiver<bool>)
where
    I: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
{
    let read_timeout = shared.cfg.read_timeout;
    let idle_timeout = shared.cfg.idle_timeout;
    let (svc_shared, svc_conn) = (shared.clone(), conn.clone());
    let service = service_fn(move |req| handle(svc_shared.clone(), svc_conn.clone(), epoch, req));
    let http = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(read_timeout)
        .serve_connection(TokioIo::new(io), service);
    tokio::pin!(http);
    let closed = async move {
        loop {
            let now_closing = *closing.borrow();
            if now_closing || closing.changed().await.is_err() {
                break;
            }
        }
    };
    tokio::select! {
        _ = http.as_mut() => {}
        _ = idle(&conn, epoch, idle_timeout) => {
            shared.stats.idle_closed.fetch_add(1, Ordering::Relaxed);
        }
        _ = closed => {
            http.as_mut().graceful_shutdown();
            let _ = http.await;
        }
    }
}

/// Completes when `conn` is to be closed for idleness: told to make room while it has
/// no request in flight, or without one for `timeout`.
async fn idle(conn: &Conn, epoch: Instant, timeout: Duration) {
    let timeout_ms = u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX);
    loop {
        let since = ms_since(epoch).saturating_sub(conn.last_active_ms.load(Ordering::Acquire));
        let wait = Duration::from_millis(timeout_ms.saturating_sub(since).max(1));
        tokio::select! {
            _ = conn.close.notified() => {}
            _ = tokio::time::sleep(wait) => {
                let since = ms_since(epoch).saturating_sub(conn.last_active_ms.load(Ordering::Acquire));
                if since < timeout_ms {
                    continue;
                }
            }
        }
        if conn.busy.load(Ordering::Acquire) == 0 {
            return;
        }
        // A request began meanwhile: it is not cut, and the connection counts again.
        conn.closing.store(false, Ordering::Release);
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
    let per_client = cfg.max_connections_per_client.max(1);
    let read_timeout = cfg.read_timeout;
    let tls = cfg.tls.clone().map(tokio_rustls::TlsAcceptor::from);
    let shared = Arc::new(Shared { cfg, gateway, stats });
    let registry = Arc::new(Registry::default());
    let epoch = Instant::now();
    let (closing_tx, closing_rx) = watch::channel(false);
    let mut tasks = tokio::task::JoinSet::new();
    let mut next_id = 0u64;
    tokio::pin!(shutdown);
    loop {
        let (stream, peer): (_, SocketAddr) = tokio::select! {
            _ = &mut shutdown => break,
            a = listener.accept() => match a {
                Ok(a) => a,
                Err(e) => {
                    // Out of descriptors and the like: back off instead of spinning.
                    tracing::warn!("voice: accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        while tasks.try_join_next().is_some() {}
        let _ = stream.set_nodelay(true);
        // Room for it: one of this client's idle connections goes when the client is at
        // its cap, the longest idle of all when the endpoint is.
        if registry.count_of(peer.ip()) >= per_client && !registry.close_longest_idle(Some(peer.ip())) {
            // Every connection of this client has a request in flight.
            shared.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
            continue;
        }
        let permit = match limit.clone().try_acquire_owned() {
            Ok(p) => Some(p),
            Err(_) => {
                registry.close_longest_idle(None);
                None
            }
        };
        next_id += 1;
        let id = next_id;
        let conn = Arc::new(Conn {
            peer: peer.ip(),
            busy: AtomicUsize::new(0),
            last_active_ms: AtomicU64::new(ms_since(epoch)),
            close: Notify::new(),
            closing: AtomicBool::new(false),
        });
        registry.lock().insert(id, conn.clone());
        let (shared, closing, tls, limit, registry) =
            (shared.clone(), closing_rx.clone(), tls.clone(), limit.clone(), registry.clone());
        tasks.spawn(async move {
            // The place of a closed idle connection, or of one that finishes; a
            // connection that gets none within the read deadline is dropped.
            let permit = match permit {
                Some(p) => Some(p),
                None => tokio::time::timeout(read_timeout, limit.acquire_owned()).await.ok().and_then(Result::ok),
            };
            if let Some(_permit) = permit {
                match tls {
                    None => serve_io(stream, shared, conn, epoch, closing).await,
                    Some(acceptor) => {
                        let handshake = tokio::time::timeout(read_timeout, acceptor.accept(stream));
                        tokio::select! {
                            h = handshake => match h {
                                Ok(Ok(s)) => serve_io(s, shared, conn, epoch, closing).await,
                                Ok(Err(_)) | Err(_) => {
                                    shared.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
                                }
                            },
                            _ = idle(&conn, epoch, shared.cfg.idle_timeout) => {
                                shared.stats.idle_closed.fetch_add(1, Ordering::Relaxed);
                            }
                        }
                    }
                }
            }
            registry.lock().remove(&id);
        });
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
