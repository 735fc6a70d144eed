//! The panel's security and bounds over real HTTP and a real (memq) bus: the token, the
//! same-origin rules, where it may listen, and fifty pages polling at once.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_comms::BusGateway;
use hrc_comms::client::request;
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeContext, NodeKind, Shutdown};
use hrc_panel::{Panel, PanelSetup, Token, check_address};
use http::Method;

const TOKEN: &str = "security-test-token-0123";

struct Running {
    lcm: Lcm,
    addr: SocketAddr,
    shutdown: Shutdown,
    panel: Option<Panel>,
    rt: tokio::runtime::Runtime,
    _dispatcher: hrc_bus::Dispatcher,
}

impl Running {
    fn start() -> Running {
        let lcm = Lcm::new(Some("memq://")).expect("memq");
        let dispatcher = lcm.spawn_dispatcher();
        let shutdown = Shutdown::new();
        let ctx = NodeContext::new(&lcm, NodeKind::Voice, &shutdown, None);
        let gateway = Arc::new(BusGateway::new(&lcm, ctx.signer.clone()).expect("gateway"));
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build().expect("rt");
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let mut setup = PanelSetup::new(listener, Token::new(TOKEN.into()).expect("token"), None);
        setup.reply_timeout = Duration::from_millis(200);
        let panel = hrc_panel::start(&ctx, &rt, gateway, setup).expect("the panel starts");
        Running { lcm, addr: panel.addr, shutdown, panel: Some(panel), rt, _dispatcher: dispatcher }
    }

    fn call(&self, method: Method, path: &str, headers: &[(&str, String)], body: &str) -> (u16, String) {
        let (status, body) = self
            .rt
            .block_on(request(method, self.addr, path, headers, body.as_bytes().to_vec(), Duration::from_secs(5)))
            .expect("the panel answers");
        (status, String::from_utf8_lossy(&body).into_owned())
    }

    fn bearer(token: &str) -> (&'static str, String) {
        ("Authorization", format!("Bearer {token}"))
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        self.shutdown.set();
        if let Some(p) = self.panel.take() {
            p.join(&self.rt).expect("the panel ends cleanly");
        }
    }
}

#[test]
fn a_wrong_or_missing_token_is_401_and_nothing_reaches_the_bus() {
    let p = Running::start();
    let heard = p.lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64).expect("sub");
    let yes = r#"{"text": "yes"}"#;
    for headers in [
        vec![],
        vec![Running::bearer("security-test-token-0124")],
        vec![Running::bearer(&format!("{TOKEN}x"))],
        vec![Running::bearer(&TOKEN[..TOKEN.len() - 1])],
        vec![("Authorization", TOKEN.to_owned())],
        vec![("Authorization", format!("Basic {TOKEN}"))],
    ] {
        let (status, body) = p.call(Method::POST, "/api/say", &headers, yes);
        assert_eq!(status, 401, "{headers:?}: {body}");
        assert_eq!(p.call(Method::GET, "/api/state", &headers, "").0, 401, "{headers:?}");
        assert_eq!(p.call(Method::GET, "/api/frame", &headers, "").0, 401, "{headers:?}");
    }
    std::thread::sleep(Duration::from_millis(300));
    assert!(heard.try_recv().is_none(), "a refused action reached the bus");
    assert_eq!(p.panel.as_ref().expect("panel").stats.unauthorized.load(std::sync::atomic::Ordering::Relaxed), 18);

    // The page itself holds nothing and is served to anyone; the state needs the token.
    let (status, page) = p.call(Method::GET, "/", &[], "");
    assert_eq!(status, 200);
    assert!(page.contains("hrc operator panel") && !page.contains(TOKEN));
    let (status, state) = p.call(Method::GET, "/api/state", &[Running::bearer(TOKEN)], "");
    assert_eq!(status, 200, "{state}");
    let v: serde_json::Value = serde_json::from_str(&state).expect("JSON");
    assert_eq!(v["live"]["status"], "off");

    // With the token the words go on the bus as the text channel's, named as the panel's;
    // a yes carries the proposal the page showed.
    let (status, body) =
        p.call(Method::POST, "/api/say", &[Running::bearer(TOKEN)], r#"{"text": "yes", "proposal_id": "42"}"#);
    assert_eq!(status, 202, "no decision layer here answers: {body}");
    let r = heard.recv_timeout(Duration::from_secs(2)).expect("bus").expect("a request").expect("decoded").msg;
    assert_eq!((r.channel.as_str(), r.intent.as_str(), r.text.as_str()), ("panel", "AMAZON.YesIntent", "yes"));
    assert!(r.slots.iter().any(|s| s.name == "proposal_id" && s.value == "42"), "{:?}", r.slots);
    let (status, _) = p.call(Method::POST, "/api/say", &[Running::bearer(TOKEN)], r#"{"text": "do task 2"}"#);
    assert_eq!(status, 202);
    let r = heard.recv_timeout(Duration::from_secs(2)).expect("bus").expect("a request").expect("decoded").msg;
    assert_eq!(r.intent, "DoTaskIntent");
    assert!(r.slots.iter().any(|s| s.name == "task" && s.value == "2"), "{:?}", r.slots);
}

#[test]
fn cross_origin_cross_site_foreign_hosts_and_forms_are_refused_before_the_bus() {
    let p = Running::start();
    let heard = p.lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64).expect("sub");
    let own = p.addr.to_string();
    let stop = r#"{"text": "stop"}"#;
    let cases: Vec<(Vec<(&str, String)>, u16)> = vec![
        (vec![Running::bearer(TOKEN), ("Origin", "http://evil.example".into())], 403),
        (vec![Running::bearer(TOKEN), ("Origin", "null".into())], 403),
        (vec![Running::bearer(TOKEN), ("Origin", format!("https://{own}"))], 403),
        (vec![Running::bearer(TOKEN), ("Sec-Fetch-Site", "cross-site".into())], 403),
        (vec![Running::bearer(TOKEN), ("Sec-Fetch-Site", "same-site".into())], 403),
        (vec![Running::bearer(TOKEN), ("Host", format!("evil.example:{}", p.addr.port()))], 403),
        (vec![Running::bearer(TOKEN), ("Content-Type", "text/plain".into())], 415),
        (vec![Running::bearer(TOKEN), ("Content-Type", "application/x-www-form-urlencoded".into())], 415),
    ];
    for (headers, want) in &cases {
        let (status, body) = p.call(Method::POST, "/api/say", headers, stop);
        assert_eq!(status, *want, "{headers:?}: {body}");
    }
    // A preflight is not answered with permission; reads refuse a foreign origin too.
    let preflight = [("Origin", "http://evil.example".to_owned()), ("Access-Control-Request-Method", "POST".into())];
    assert_eq!(p.call(Method::OPTIONS, "/api/say", &preflight, "").0, 403);
    let evil_read = [Running::bearer(TOKEN), ("Origin", "http://evil.example".to_owned())];
    assert_eq!(p.call(Method::GET, "/api/state", &evil_read, "").0, 403);
    // Bad bodies.
    for body in ["", "not json", r#"{"words": "stop"}"#, r#"{"text": ""}"#, r#"{"text": "yes", "proposal_id": 7}"#] {
        let (status, reply) = p.call(Method::POST, "/api/say", &[Running::bearer(TOKEN)], body);
        assert_eq!(status, 400, "{body:?}: {reply}");
    }
    let long = format!(r#"{{"text": "{}"}}"#, "a".repeat(5000));
    assert_eq!(p.call(Method::POST, "/api/say", &[Running::bearer(TOKEN)], &long).0, 413);
    std::thread::sleep(Duration::from_millis(300));
    assert!(heard.try_recv().is_none(), "a refused action reached the bus");
    // The page's own origin passes.
    let own_origin =
        [Running::bearer(TOKEN), ("Origin", format!("http://{own}")), ("Sec-Fetch-Site", "same-origin".into())];
    assert_eq!(p.call(Method::POST, "/api/say", &own_origin, stop).0, 202);
    assert!(heard.recv_timeout(Duration::from_secs(2)).expect("bus").is_some());
}

#[test]
fn off_loopback_the_panel_needs_a_token_the_operator_chose() {
    let public: SocketAddr = "0.0.0.0:8090".parse().expect("addr");
    let e = check_address(public, false).expect_err("a public address without a token");
    assert!(e.to_string().contains("--panel-token"), "{e}");
    assert!(check_address(public, true).is_ok());
    assert!(check_address("192.168.1.20:8090".parse().expect("addr"), false).is_err());
    assert!(check_address("127.0.0.1:8090".parse().expect("addr"), false).is_ok());
    assert!(check_address("[::1]:8090".parse().expect("addr"), false).is_ok());
    assert!(Token::new("short".into()).is_err());
    assert!(Token::new("sixteen chars ok".into()).is_err(), "a space cannot go in a header token");
    assert!(Token::new("sixteen-chars-ok".into()).is_ok());
    let (a, b) = (Token::generate(), Token::generate());
    assert_ne!(a.as_str(), b.as_str());
    assert!(a.as_str().len() >= 43 && Token::new(a.as_str().to_owned()).is_ok());
    assert!(!format!("{a:?}").contains(a.as_str()), "Debug does not show the token");
}

fn rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("proc");
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS")
}

#[test]
fn fifty_tabs_polling_are_all_served_and_what_the_panel_holds_stays_bounded() {
    let p = Running::start();
    // A long dialog: far more lines than the panel keeps.
    for k in 0..1000 {
        let u = hrc::RobotUtterance {
            utime: hrc_bus::now_utime(),
            utterance_id: k,
            kind: hrc::RobotUtterance::KIND_ANNOUNCEMENT,
            text: format!("announcement {k} {}", "x".repeat(600)),
            ..Default::default()
        };
        p.lcm.publish(channels::ROBOT_UTTERANCE, &u).expect("publish");
    }
    std::thread::sleep(Duration::from_millis(300));
    let before = rss_kib();
    // Fifty tabs, each on a connection of its own that it keeps (as a page does), polling
    // the state and the frame twenty times, all at once.
    let addr = p.addr;
    let results: Vec<(u16, usize)> = p.rt.block_on(async move {
        let mut tabs = tokio::task::JoinSet::new();
        for _ in 0..50 {
            tabs.spawn(async move {
                use http_body_util::BodyExt;
                let stream = tokio::net::TcpStream::connect(addr).await.expect("connect");
                let (mut tab, conn) = hyper::client::conn::http1::handshake(hyper_util::rt::TokioIo::new(stream))
                    .await
                    .expect("handshake");
                tokio::spawn(conn);
                let mut seen = Vec::new();
                for _ in 0..20 {
                    for path in ["/api/state", "/api/frame"] {
                        let req = http::Request::get(path)
                            .header("Host", addr.to_string())
                            .header("Authorization", format!("Bearer {TOKEN}"))
                            .body(http_body_util::Empty::<hyper::body::Bytes>::new())
                            .expect("request");
                        let resp = tab.send_request(req).await.expect("served on the tab's connection");
                        let status = resp.status().as_u16();
                        let body = resp.into_body().collect().await.expect("body").to_bytes();
                        seen.push((status, body.len()));
                    }
                }
                seen
            });
        }
        let mut all = Vec::new();
        while let Some(r) = tabs.join_next().await {
            all.extend(r.expect("a tab"));
        }
        all
    });
    let after = rss_kib();
    let closed = p.panel.as_ref().map_or(0, |p| p.stats.connections_closed.load(std::sync::atomic::Ordering::Relaxed));
    assert_eq!(closed, 0, "no tab lost its connection");
    assert_eq!(results.len(), 50 * 20 * 2);
    assert!(results.iter().all(|(s, _)| *s == 200 || *s == 204), "every poll served");
    let largest = results.iter().map(|(_, n)| *n).max().unwrap_or(0);
    let (_, state) = p.call(Method::GET, "/api/state", &[Running::bearer(TOKEN)], "");
    let v: serde_json::Value = serde_json::from_str(&state).expect("JSON");
    let dialog = v["dialog"].as_array().expect("dialog");
    eprintln!(
        "50 tabs × 20 polls: largest answer {largest} B, dialog {} lines, RSS {before} → {after} KiB",
        dialog.len()
    );
    assert_eq!(dialog.len(), hrc_panel::board::DIALOG_LINES, "only the newest lines are kept");
    assert!(dialog.last().is_some_and(|l| l["text"].as_str().is_some_and(|t| t.starts_with("announcement 999"))));
    assert!(
        dialog.iter().all(|l| l["text"].as_str().is_some_and(|t| t.chars().count() <= hrc_panel::board::LINE_CHARS))
    );
    assert!(largest < 64 * 1024, "an answer stays small ({largest} B)");
    assert!(after.saturating_sub(before) < 64 * 1024, "RSS grew {} KiB", after.saturating_sub(before));
}
