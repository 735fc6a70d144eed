//! The HTTP/1.1 server under the skill endpoint and the operator panel: connections
//! accepted on a tokio listener, optionally over TLS, each served by hyper until it
//! closes, with caps and graceful shutdown as in mini-redis.
//!
//! Both servers face clients that may misbehave, and "stop" is an ordinary request on
//! either: a client that opens connections and sends nothing must not lock the operator
//! out. So the cap is not a queue. Every connection is accepted; when the cap (or the
//! per-client cap) is reached, the connection that has been idle longest (no request in
//! flight) is closed to make room, and an idle connection is closed after
//! [`Limits::idle_timeout`] anyway. A request in flight is never cut: only when every
//! connection is busy does a new one wait for a free place.

use std::collections::HashMap;
use std::convert::Infallible;
use std::future::Future;
use std::net::{IpAddr, SocketAddr};
use std::sync::atomic::{AtomicBool, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use http::{Request, Response};
use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use hyper::service::service_fn;
use hyper_util::rt::{TokioIo, TokioTimer};
use tokio::net::TcpListener;
use tokio::sync::{Notify, Semaphore, watch};

/// A response with its whole body.
pub type Body = Full<Bytes>;

/// What a server answers, and what it counts.
pub trait Service: Send + Sync + 'static {
    /// The response to `req`.
    fn call(self: &Arc<Self>, req: Request<Incoming>) -> impl Future<Output = Response<Body>> + Send;
    /// A connection was refused: its client had every connection busy, or its TLS
    /// handshake failed.
    fn refused_connection(&self) {}
    /// An idle connection was closed, to make room or after the idle timeout.
    fn idle_closed(&self) {}
}

/// A server's connection limits.
#[derive(Clone)]
pub struct Limits {
    /// Deadline for reading the headers (and for a TLS handshake).
    pub read_timeout: Duration,
    /// Connections open at once; at the cap the longest idle one is closed for a new one.
    pub max_connections: usize,
    /// Connections open at once from one address, the same way.
    pub max_connections_per_client: usize,
    /// A connection without a request in flight for this long is closed.
    pub idle_timeout: Duration,
    /// Serve HTTPS with this configuration (`None`: plain HTTP).
    pub tls: Option<Arc<tokio_rustls::rustls::ServerConfig>>,
}

impl std::fmt::Debug for Limits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Limits")
            .field("read_timeout", &self.read_timeout)
            .field("max_connections", &self.max_connections)
            .field("max_connections_per_client", &self.max_connections_per_client)
            .field("idle_timeout", &self.idle_timeout)
            .field("tls", &self.tls.is_some())
            .finish()
    }
}

/// Completes once `stopped()` is true, looked at every 20 ms: the stop signal of a server
/// started from a thread whose shutdown is a flag (a node's).
pub async fn until(stopped: impl Fn() -> bool) {
    while !stopped() {
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// Why a request's body was not read ([`read_body`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyError {
    /// It is longer than allowed.
    TooLarge,
    /// The connection failed while it was read.
    Unreadable,
    /// It did not arrive within the deadline.
    TimedOut,
}

impl BodyError {
    /// The status that answers it: 413, 400 or 408.
    pub fn status(self) -> http::StatusCode {
        match self {
            BodyError::TooLarge => http::StatusCode::PAYLOAD_TOO_LARGE,
            BodyError::Unreadable => http::StatusCode::BAD_REQUEST,
            BodyError::TimedOut => http::StatusCode::REQUEST_TIMEOUT,
        }
    }

    /// The sentence that answers it, about `what` ("the body", "the action").
    pub fn reason(self, what: &str) -> String {
        match self {
            BodyError::TooLarge => format!("{what} is too large"),
            BodyError::Unreadable => format!("{what} could not be read"),
            BodyError::TimedOut => format!("{what} was not received in time"),
        }
    }
}

/// A request's whole body: at most `max_bytes`, read within `timeout` (the headers have a
/// deadline of their own, [`Limits::read_timeout`]; a body needs one too, or a client
/// that sends it slowly holds a connection for ever).
pub async fn read_body(body: Incoming, max_bytes: usize, timeout: Duration) -> Result<Bytes, BodyError> {
    use http_body_util::{BodyExt, LengthLimitError, Limited};
    match tokio::time::timeout(timeout, Limited::new(body, max_bytes).collect()).await {
        Err(_) => Err(BodyError::TimedOut),
        Ok(Err(e)) if e.downcast_ref::<LengthLimitError>().is_some() => Err(BodyError::TooLarge),
        Ok(Err(_)) => Err(BodyError::Unreadable),
        Ok(Ok(b)) => Ok(b.to_bytes()),
    }
}

/// What a connection's task needs.
struct Place<S> {
    service: Arc<S>,
    limits: Arc<Limits>,
    conn: Arc<Conn>,
    epoch: Instant,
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

/// One connection, HTTP/1.1, until it closes, is closed for being idle, or the endpoint
/// shuts down (then the request in flight is finished).
async fn serve_io<I, S>(io: I, at: Place<S>, mut closing: watch::Receiver<bool>)
where
    I: tokio::io::AsyncRead + tokio::io::AsyncWrite + Unpin + Send + 'static,
    S: Service,
{
    let Place { service, limits, conn, epoch } = at;
    let (read_timeout, idle_timeout) = (limits.read_timeout, limits.idle_timeout);
    let svc_conn = conn.clone();
    let handler = service.clone();
    let service_fn = service_fn(move |req| {
        let (handler, conn) = (handler.clone(), svc_conn.clone());
        async move {
            let _in_flight = InFlight::new(&conn, epoch);
            Ok::<_, Infallible>(handler.call(req).await)
        }
    });
    let http = hyper::server::conn::http1::Builder::new()
        .timer(TokioTimer::new())
        .header_read_timeout(read_timeout)
        .serve_connection(TokioIo::new(io), service_fn);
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
        _ = idle(&conn, epoch, idle_timeout) => service.idle_closed(),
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

/// Serves `service` on `listener` until `shutdown` completes, then lets the open
/// connections finish their request (for up to 10 s).
pub async fn serve<S: Service>(
    listener: TcpListener,
    limits: Limits,
    service: Arc<S>,
    shutdown: impl Future<Output = ()>,
) -> std::io::Result<()> {
    let limit = Arc::new(Semaphore::new(limits.max_connections.max(1)));
    let per_client = limits.max_connections_per_client.max(1);
    let read_timeout = limits.read_timeout;
    let tls = limits.tls.clone().map(tokio_rustls::TlsAcceptor::from);
    let limits = Arc::new(limits);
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
                    tracing::warn!("http: accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(50)).await;
                    continue;
                }
            },
        };
        while tasks.try_join_next().is_some() {}
        let _ = stream.set_nodelay(true);
        // Room for it: one of this client's idle connections goes when the client is at
        // its cap, the longest idle of all when the server is.
        if registry.count_of(peer.ip()) >= per_client && !registry.close_longest_idle(Some(peer.ip())) {
            // Every connection of this client has a request in flight.
            service.refused_connection();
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
        let at = Place { service: service.clone(), limits: limits.clone(), conn, epoch };
        let (closing, tls, limit, registry) = (closing_rx.clone(), tls.clone(), limit.clone(), registry.clone());
        tasks.spawn(async move {
            // The place of a closed idle connection, or of one that finishes; a
            // connection that gets none within the read deadline is dropped.
            let permit = match permit {
                Some(p) => Some(p),
                None => tokio::time::timeout(read_timeout, limit.acquire_owned()).await.ok().and_then(Result::ok),
            };
            if let Some(_permit) = permit {
                match tls {
                    None => serve_io(stream, at, closing).await,
                    Some(acceptor) => {
                        let handshake = tokio::time::timeout(read_timeout, acceptor.accept(stream));
                        let (conn, idle_timeout, service) =
                            (at.conn.clone(), at.limits.idle_timeout, at.service.clone());
                        tokio::select! {
                            h = handshake => match h {
                                Ok(Ok(s)) => serve_io(s, at, closing).await,
                                Ok(Err(_)) | Err(_) => service.refused_connection(),
                            },
                            _ = idle(&conn, epoch, idle_timeout) => service.idle_closed(),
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
