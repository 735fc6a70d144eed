//! The panel's HTTP side: the page, its state, the live frame, and the operator's
//! actions, each checked before anything else happens.
//!
//! Every `/api/` request needs the panel's token (`Authorization: Bearer …`), and a
//! wrong or missing one is 401 before the body is read: nothing reaches the bus. The
//! `Host` must name the panel (a page of another site that rebinds its name to this
//! address is refused), an `Origin` must be the panel's own, and `Sec-Fetch-Site` must say
//! same-origin: so a request another site's page makes (CSRF) is refused, and no
//! cross-origin response headers are ever sent, so a preflight fails. An action is a
//! POST of JSON, which a plain form cannot send. Reads change nothing.
//!
//! An action is the text channel's: words parsed by `hrc_comms::intents::parse_text`,
//! sent through the [`BusGateway`] on channel `panel`, so the decision layer applies
//! every rule to it as to the shell, and the dialog names the panel as its source.
//! A yes or no carries the proposal the page showed, as a voice session does, so a
//! yes to a proposal that has since changed is not taken for the new one.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;

use hrc_comms::server::{Body, Service, read_body};
use hrc_comms::{Ask, BusGateway};
use http::{HeaderMap, HeaderValue, Method, Request, Response, StatusCode, header};
use http_body_util::Full;
use hyper::body::{Bytes, Incoming};
use serde_json::{Value, json};

use crate::Token;
use crate::board::Board;
use crate::live::{Live, LiveStatus};

const INDEX_HTML: &str = include_str!("../assets/index.html");
const PANEL_JS: &str = include_str!("../assets/panel.js");
const PANEL_CSS: &str = include_str!("../assets/panel.css");

/// Largest action body, bytes.
pub const MAX_ACTION_BYTES: usize = 4096;
/// Longest action text, characters.
pub const MAX_ACTION_CHARS: usize = 200;

/// Counters of the panel's server.
#[derive(Debug, Default)]
pub struct PanelStats {
    /// Requests answered with 2xx.
    pub served: AtomicU64,
    /// Requests without the token, or with a wrong one (401).
    pub unauthorized: AtomicU64,
    /// Requests refused as cross-origin or for a foreign `Host` (403).
    pub forbidden: AtomicU64,
    /// Other client errors (4xx).
    pub bad_requests: AtomicU64,
    /// Actions passed to the decision layer.
    pub actions: AtomicU64,
    /// Connections closed idle, or refused.
    pub connections_closed: AtomicU64,
}

pub(crate) struct PanelService {
    pub(crate) board: Arc<Mutex<Board>>,
    pub(crate) live: Arc<Live>,
    pub(crate) gateway: Arc<BusGateway>,
    pub(crate) token: Token,
    /// `Host` values that name the panel (empty: any, for an unspecified address).
    pub(crate) hosts: Vec<String>,
    pub(crate) stats: Arc<PanelStats>,
    pub(crate) reply_timeout: Duration,
    /// Deadline for an action's body (the server's header deadline).
    pub(crate) read_timeout: Duration,
}

/// The `Host` values that name a panel listening on `addr`.
pub(crate) fn hosts_for(addr: SocketAddr) -> Vec<String> {
    let port = addr.port();
    if addr.ip().is_unspecified() {
        return Vec::new();
    }
    let mut hosts = vec![addr.to_string()];
    if addr.ip().is_loopback() {
        hosts.extend([format!("localhost:{port}"), format!("127.0.0.1:{port}"), format!("[::1]:{port}")]);
    }
    hosts
}

fn respond(status: StatusCode, content_type: &'static str, body: impl Into<Bytes>) -> Response<Body> {
    let mut r = Response::new(Full::new(body.into()));
    *r.status_mut() = status;
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(content_type));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    h.insert(header::X_CONTENT_TYPE_OPTIONS, HeaderValue::from_static("nosniff"));
    h.insert(header::X_FRAME_OPTIONS, HeaderValue::from_static("DENY"));
    h.insert(header::REFERRER_POLICY, HeaderValue::from_static("no-referrer"));
    h.insert(
        header::CONTENT_SECURITY_POLICY,
        HeaderValue::from_static(
            "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' blob:; connect-src 'self'; frame-ancestors 'none'; base-uri 'none'; form-action 'none'",
        ),
    );
    r
}

fn json_response(status: StatusCode, v: &Value) -> Response<Body> {
    respond(status, "application/json;charset=UTF-8", v.to_string())
}

fn error(status: StatusCode, why: &str) -> Response<Body> {
    json_response(status, &json!({ "error": why }))
}

/// Whether the request names the panel and comes from its own page (or from no page).
fn same_origin(headers: &HeaderMap, hosts: &[String]) -> Result<(), &'static str> {
    let host = headers.get(header::HOST).and_then(|h| h.to_str().ok()).ok_or("no Host header")?;
    if !hosts.is_empty() && !hosts.iter().any(|h| h.eq_ignore_ascii_case(host)) {
        return Err("this Host does not name the panel");
    }
    if let Some(origin) = headers.get(header::ORIGIN) {
        let own = format!("http://{host}");
        if !origin.to_str().is_ok_and(|o| o.eq_ignore_ascii_case(&own)) {
            return Err("cross-origin requests are refused");
        }
    }
    if let Some(site) = headers.get("sec-fetch-site")
        && !matches!(site.to_str(), Ok("same-origin" | "none"))
    {
        return Err("cross-site requests are refused");
    }
    Ok(())
}

/// Whether the request carries the token.
fn authorized(headers: &HeaderMap, token: &Token) -> bool {
    let given = headers
        .get(header::AUTHORIZATION)
        .and_then(|h| h.to_str().ok())
        .and_then(|h| h.strip_prefix("Bearer "))
        .map(str::trim);
    given.is_some_and(|g| token.matches(g))
}

impl PanelService {
    async fn handle(self: Arc<Self>, req: Request<Incoming>) -> Response<Body> {
        let s = &self;
        let path = req.uri().path().to_owned();
        let response = match (req.method().clone(), path.as_str()) {
            (Method::GET | Method::HEAD, "/" | "/index.html") => {
                respond(StatusCode::OK, "text/html;charset=UTF-8", INDEX_HTML)
            }
            (Method::GET | Method::HEAD, "/panel.js") => {
                respond(StatusCode::OK, "text/javascript;charset=UTF-8", PANEL_JS)
            }
            (Method::GET | Method::HEAD, "/panel.css") => respond(StatusCode::OK, "text/css;charset=UTF-8", PANEL_CSS),
            (_, p) if p.starts_with("/api/") => return s.api(req).await,
            (Method::GET | Method::HEAD, _) => error(StatusCode::NOT_FOUND, "no such page"),
            _ => error(StatusCode::METHOD_NOT_ALLOWED, "the panel's pages are read with GET"),
        };
        if response.status().is_success() {
            s.stats.served.fetch_add(1, Ordering::Relaxed);
        } else {
            s.stats.bad_requests.fetch_add(1, Ordering::Relaxed);
        }
        response
    }

    async fn api(&self, req: Request<Incoming>) -> Response<Body> {
        if let Err(why) = same_origin(req.headers(), &self.hosts) {
            self.stats.forbidden.fetch_add(1, Ordering::Relaxed);
            tracing::warn!("panel: refused {} {}: {why}", req.method(), req.uri().path());
            return error(StatusCode::FORBIDDEN, why);
        }
        if !authorized(req.headers(), &self.token) {
            self.stats.unauthorized.fetch_add(1, Ordering::Relaxed);
            let mut r = error(StatusCode::UNAUTHORIZED, "the panel's token is missing or wrong");
            r.headers_mut().insert(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"hrc panel\""));
            return r;
        }
        let now = hrc_bus::now_utime();
        let response = match (req.method().clone(), req.uri().path()) {
            (Method::GET, "/api/state") => {
                self.live.watched(now);
                json_response(StatusCode::OK, &self.state(now))
            }
            (Method::GET, "/api/frame") => {
                self.live.watched(now);
                match self.live.frame() {
                    None => respond(StatusCode::NO_CONTENT, "image/png", Bytes::new()),
                    Some(f) => {
                        let mut r = respond(StatusCode::OK, "image/png", f.png.clone());
                        if let Ok(v) = HeaderValue::from_str(&f.seq.to_string()) {
                            r.headers_mut().insert("x-frame-seq", v);
                        }
                        r
                    }
                }
            }
            (Method::POST, "/api/say") => self.say(req).await,
            (_, "/api/state" | "/api/frame") => error(StatusCode::METHOD_NOT_ALLOWED, "read with GET"),
            (_, "/api/say") => error(StatusCode::METHOD_NOT_ALLOWED, "an action is a POST"),
            _ => error(StatusCode::NOT_FOUND, "no such resource"),
        };
        let counter = if response.status().is_success() { &self.stats.served } else { &self.stats.bad_requests };
        counter.fetch_add(1, Ordering::Relaxed);
        response
    }

    fn state(&self, now: i64) -> Value {
        let mut v = self.board.lock().unwrap_or_else(PoisonError::into_inner).to_json(now);
        let frame = self.live.frame();
        let status = match self.live.status() {
            LiveStatus::Off => "off".to_owned(),
            LiveStatus::Starting => "starting".to_owned(),
            LiveStatus::Running => "running".to_owned(),
            LiveStatus::Unavailable(why) => format!("unavailable: {why}"),
        };
        v["live"] = json!({
            "status": status,
            "frame": frame.as_ref().map(|f| f.seq),
            "render_ms": frame.as_ref().map(|f| (f.render_ms * 10.0).round() / 10.0),
            "encode_ms": frame.as_ref().map(|f| (f.encode_ms * 10.0).round() / 10.0),
            "age_s": frame.as_ref().map(|f| ((now - f.rendered_utime) as f64 * 1e-5).round() / 10.0),
            "frames": self.live.frames.load(Ordering::Relaxed),
            "busy_s": self.live.busy_us.load(Ordering::Relaxed) as f64 * 1e-6,
            "dropped": self.live.dropped.load(Ordering::Relaxed),
        });
        v
    }

    async fn say(&self, req: Request<Incoming>) -> Response<Body> {
        let json_body =
            req.headers().get(header::CONTENT_TYPE).and_then(|c| c.to_str().ok()).is_some_and(|c| {
                c.split(';').next().is_some_and(|t| t.trim().eq_ignore_ascii_case("application/json"))
            });
        if !json_body {
            return error(StatusCode::UNSUPPORTED_MEDIA_TYPE, "an action is JSON");
        }
        let body = match read_body(req.into_body(), MAX_ACTION_BYTES, self.read_timeout).await {
            Ok(b) => b,
            Err(e) => return error(e.status(), &e.reason("the action")),
        };
        let Ok(v) = serde_json::from_slice::<Value>(&body) else {
            return error(StatusCode::BAD_REQUEST, "the action is not JSON");
        };
        let Some(text) = v.get("text").and_then(Value::as_str).map(str::trim) else {
            return error(StatusCode::BAD_REQUEST, "an action needs \"text\"");
        };
        if text.is_empty() || text.chars().count() > MAX_ACTION_CHARS {
            return error(StatusCode::BAD_REQUEST, "the text is empty or too long");
        }
        let proposal = match v.get("proposal_id") {
            None | Some(Value::Null) => None,
            Some(Value::String(p)) => match p.parse::<i64>() {
                Ok(id) if id > 0 => Some(id),
                _ => return error(StatusCode::BAD_REQUEST, "proposal_id is not a proposal's id"),
            },
            Some(_) => return error(StatusCode::BAD_REQUEST, "proposal_id is a string"),
        };
        let ask = Ask::from_text("panel", text).answering(proposal);
        self.stats.actions.fetch_add(1, Ordering::Relaxed);
        match self.gateway.ask(&ask, self.reply_timeout).await {
            Ok(Some(u)) => json_response(
                StatusCode::OK,
                &json!({ "reply": u.text, "expects_answer": u.expects_answer, "proposal_id": u.proposal_id.to_string() }),
            ),
            Ok(None) => json_response(StatusCode::ACCEPTED, &json!({ "reply": null })),
            Err(e) => {
                tracing::error!("panel: cannot publish the request: {e}");
                error(StatusCode::SERVICE_UNAVAILABLE, "the bus is not reachable")
            }
        }
    }
}

impl Service for PanelService {
    fn call(self: &Arc<Self>, req: Request<Incoming>) -> impl std::future::Future<Output = Response<Body>> + Send {
        self.clone().handle(req)
    }
    fn refused_connection(&self) {
        self.stats.connections_closed.fetch_add(1, Ordering::Relaxed);
    }
    fn idle_closed(&self) {
        self.stats.connections_closed.fetch_add(1, Ordering::Relaxed);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn headers(pairs: &[(&'static str, &str)]) -> HeaderMap {
        let mut h = HeaderMap::new();
        for (k, v) in pairs {
            h.insert(*k, HeaderValue::from_str(v).expect("value"));
        }
        h
    }

    #[test]
    fn only_the_panels_own_host_and_origin_pass() {
        let hosts = hosts_for("127.0.0.1:8090".parse().expect("addr"));
        assert!(same_origin(&headers(&[("host", "127.0.0.1:8090")]), &hosts).is_ok());
        assert!(same_origin(&headers(&[("host", "localhost:8090")]), &hosts).is_ok());
        assert!(
            same_origin(&headers(&[("host", "localhost:8090"), ("origin", "http://localhost:8090")]), &hosts).is_ok()
        );
        assert!(same_origin(&headers(&[("host", "evil.example:8090")]), &hosts).is_err());
        assert!(same_origin(&headers(&[("host", "127.0.0.1:8091")]), &hosts).is_err());
        assert!(same_origin(&headers(&[]), &hosts).is_err());
        assert!(
            same_origin(&headers(&[("host", "127.0.0.1:8090"), ("origin", "http://evil.example")]), &hosts).is_err()
        );
        assert!(same_origin(&headers(&[("host", "127.0.0.1:8090"), ("origin", "null")]), &hosts).is_err());
        assert!(
            same_origin(&headers(&[("host", "127.0.0.1:8090"), ("sec-fetch-site", "cross-site")]), &hosts).is_err()
        );
        assert!(same_origin(&headers(&[("host", "127.0.0.1:8090"), ("sec-fetch-site", "same-site")]), &hosts).is_err());
        assert!(
            same_origin(&headers(&[("host", "127.0.0.1:8090"), ("sec-fetch-site", "same-origin")]), &hosts).is_ok()
        );
        // An unspecified address names no host: any Host, still only its own origin.
        let any = hosts_for("0.0.0.0:8090".parse().expect("addr"));
        assert!(same_origin(&headers(&[("host", "cell-pc:8090"), ("origin", "http://cell-pc:8090")]), &any).is_ok());
        assert!(same_origin(&headers(&[("host", "cell-pc:8090"), ("origin", "http://other:8090")]), &any).is_err());
    }

    #[test]
    fn the_token_is_a_bearer_token_compared_whole() {
        let t = Token::new("0123456789abcdef0123".into()).expect("token");
        assert!(authorized(&headers(&[("authorization", "Bearer 0123456789abcdef0123")]), &t));
        assert!(!authorized(&headers(&[("authorization", "Bearer 0123456789abcdef012")]), &t));
        assert!(!authorized(&headers(&[("authorization", "Bearer 0123456789abcdef01234")]), &t));
        assert!(!authorized(&headers(&[("authorization", "0123456789abcdef0123")]), &t));
        assert!(!authorized(&headers(&[("authorization", "Basic 0123456789abcdef0123")]), &t));
        assert!(!authorized(&headers(&[]), &t));
    }
}
