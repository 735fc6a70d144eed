//! The endpoint's HTTP behaviour with a stand-in decision layer on a private memq bus:
//! HTTPS, request types without side effects, proposals keep the session open, the
//! reply deadline, slow and wrong requests, the connection cap, idle connections closed
//! to make room (a flood of them does not lock the operator out) and graceful shutdown.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_comms::{BusGateway, EndpointConfig, EndpointStats, alexa, client, serve};
use hrc_msgs::{channels, hrc};
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// Answers every operator request like the decision layer would: "heard X", a
/// proposal for "ProposeIntent", after 400 ms for "SlowIntent", never for "SilentIntent".
fn responder(lcm: &Lcm, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<u32> {
    let requests = lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 256).expect("sub");
    let lcm = lcm.clone();
    std::thread::spawn(move || {
        let mut n = 0;
        while !stop.load(Ordering::Relaxed) {
            let Ok(Some(Ok(r))) = requests.recv_timeout(Duration::from_millis(20)) else { continue };
            n += 1;
            let r = r.msg;
            if r.intent == "SilentIntent" {
                continue;
            }
            if r.intent == "SlowIntent" {
                std::thread::sleep(Duration::from_millis(400));
            }
            if r.intent == "LateIntent" {
                std::thread::sleep(Duration::from_millis(700));
            }
            let propose = r.intent == "ProposeIntent";
            let u = hrc::RobotUtterance {
                reply_to: r.request_id,
                kind: if propose { hrc::RobotUtterance::KIND_PROPOSAL } else { hrc::RobotUtterance::KIND_REPLY },
                text: format!("heard {} {:?}", r.intent, r.slots.iter().map(|s| &s.value).collect::<Vec<_>>()),
                expects_answer: propose,
                proposal_id: if propose { 9 } else { 0 },
                ..Default::default()
            };
            lcm.publish(channels::ROBOT_UTTERANCE, &u).expect("publish");
        }
        n
    })
}

struct Endpoint {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    stats: Arc<EndpointStats>,
    gateway: Arc<BusGateway>,
    server: Option<tokio::task::JoinHandle<std::io::Result<()>>>,
    responder: Option<std::thread::JoinHandle<u32>>,
}

async fn start(cfg: EndpointConfig) -> Endpoint {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let stop = Arc::new(AtomicBool::new(false));
    let responder = responder(&lcm, stop.clone());
    let signer = Arc::new(hrc_bus::auth::Signer::new(7, None));
    let gateway = Arc::new(BusGateway::new(&lcm, signer).expect("gateway"));
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.expect("bind");
    let addr = listener.local_addr().expect("addr");
    let stats = Arc::new(EndpointStats::default());
    let shutdown = {
        let stop = stop.clone();
        async move {
            while !stop.load(Ordering::Relaxed) {
                tokio::time::sleep(Duration::from_millis(5)).await;
            }
        }
    };
    let server = tokio::spawn(serve(listener, cfg, gateway.clone(), stats.clone(), shutdown));
    Endpoint { addr, stop, stats, gateway, server: Some(server), responder: Some(responder) }
}

impl Endpoint {
    async fn stop(mut self) -> u32 {
        self.stop.store(true, Ordering::Relaxed);
        self.server.take().expect("server").await.expect("joined").expect("served");
        self.responder.take().expect("responder").join().expect("responder")
    }
}

fn envelope(intent: Option<(&str, &[(&str, &str)])>) -> Vec<u8> {
    let now = hrc_bus::now_utime() / 1_000_000;
    alexa::request_envelope("amzn1.ask.skill.t", "s1", "r1", &alexa::iso8601(now), intent).to_string().into_bytes()
}

async fn post_json(addr: SocketAddr, body: Vec<u8>) -> (u16, Value) {
    let (status, bytes) = client::post(addr, "/", &[], body, Duration::from_secs(10)).await.expect("answer");
    (status, serde_json::from_slice(&bytes).expect("JSON"))
}

fn insecure() -> EndpointConfig {
    EndpointConfig::new(None)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn intents_become_requests_and_proposals_keep_the_session_open() {
    let e = start(insecure()).await;
    let (status, v) = post_json(e.addr, envelope(Some(("DoTaskIntent", &[("task", "2")])))).await;
    assert_eq!(status, 200);
    assert_eq!(v["response"]["outputSpeech"]["text"], "heard DoTaskIntent [\"2\"]");
    assert_eq!(v["response"]["shouldEndSession"], true);
    let (_, v) = post_json(e.addr, envelope(Some(("ProposeIntent", &[])))).await;
    assert_eq!(v["response"]["shouldEndSession"], false);
    assert_eq!(v["sessionAttributes"]["proposalId"], 9, "the session remembers which question it heard");
    assert_eq!(v["response"]["reprompt"]["outputSpeech"]["text"], hrc_comms::endpoint::PROPOSAL_REPROMPT);
    let (_, v) = post_json(e.addr, envelope(None)).await;
    assert_eq!(v["response"]["outputSpeech"]["text"], "heard LaunchRequest []");
    assert_eq!(v["response"]["shouldEndSession"], false, "opening the skill waits for a command");
    assert_eq!(e.stop().await, 3);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn session_end_unknown_types_and_can_fulfill_have_no_side_effects() {
    let e = start(insecure()).await;
    let ended =
        br#"{"version":"1.0","session":{"sessionId":"s"},"request":{"type":"SessionEndedRequest","requestId":"r",
        "timestamp":"2026-12-14T06:00:00Z","reason":"ERROR","error":{"type":"INVALID_RESPONSE","message":"bad"}}}"#;
    let (status, v) = post_json(e.addr, ended.to_vec()).await;
    assert_eq!((status, v["response"].clone()), (200, serde_json::json!({})));
    let other = br#"{"version":"1.0","request":{"type":"AudioPlayer.PlaybackStarted","requestId":"r"}}"#;
    let (status, v) = post_json(e.addr, other.to_vec()).await;
    assert_eq!((status, v["response"].clone()), (200, serde_json::json!({})));
    let cfi = |name: &str| {
        format!(
            r#"{{"version":"1.0","request":{{"type":"CanFulfillIntentRequest","requestId":"r","locale":"en-US",
            "intent":{{"name":"{name}","slots":{{"task":{{"name":"task","value":"2"}}}}}}}}}}"#
        )
        .into_bytes()
    };
    let (_, v) = post_json(e.addr, cfi("DoTaskIntent")).await;
    assert_eq!(v["response"]["canFulfillIntent"]["canFulfill"], "YES");
    assert_eq!(v["response"]["canFulfillIntent"]["slots"]["task"]["canUnderstand"], "YES");
    let (_, v) = post_json(e.addr, cfi("OrderPizzaIntent")).await;
    assert_eq!(v["response"]["canFulfillIntent"]["canFulfill"], "NO");
    assert_eq!(e.stop().await, 0, "none of these reached the bus");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_missing_reply_is_answered_in_time_and_wrong_requests_get_http_errors() {
    let mut cfg = insecure();
    cfg.reply_timeout = Duration::from_millis(300);
    cfg.limits.read_timeout = Duration::from_millis(300);
    let e = start(cfg).await;
    let (status, v) = post_json(e.addr, envelope(Some(("SilentIntent", &[])))).await;
    assert_eq!(status, 200);
    assert_eq!(v["response"]["outputSpeech"]["text"], hrc_comms::endpoint::NO_REPLY);
    assert_eq!(e.stats.reply_timeouts.load(Ordering::Relaxed), 1);
    // A reply that comes after the deadline is not lost: it is passed on as robot speech.
    let heard = e.gateway.listen();
    let (_, v) = post_json(e.addr, envelope(Some(("LateIntent", &[])))).await;
    assert_eq!(v["response"]["outputSpeech"]["text"], hrc_comms::endpoint::NO_REPLY);
    let late = tokio::task::spawn_blocking(move || heard.recv_timeout(Duration::from_secs(3))).await.expect("join");
    let late = late.expect("the late reply reaches the listeners");
    assert_eq!((late.reply_to, late.kind), (0, hrc::RobotUtterance::KIND_ANNOUNCEMENT));
    assert!(hrc_comms::sinks::is_robot_initiated(&late) && late.text.starts_with("heard LateIntent"));
    assert_eq!(e.gateway.waiting(), 0, "no waiter left behind");
    for (body, want) in [
        (b"{}".to_vec(), "no request object"),
        (b"[1,2]".to_vec(), "no request object"),
        (br#"{"request":{"type":"IntentRequest"}}"#.to_vec(), "no intent"),
        (b"\xff\xfe".to_vec(), "the body is not JSON"),
    ] {
        let (status, v) = post_json(e.addr, body).await;
        assert_eq!((status, v["error"].as_str()), (400, Some(want)));
    }
    // GET: 405 with Allow.
    let mut s = tokio::net::TcpStream::connect(e.addr).await.expect("connect");
    s.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n").await.expect("write");
    let mut out = String::new();
    s.read_to_string(&mut out).await.expect("read");
    assert!(out.starts_with("HTTP/1.1 405") && out.to_ascii_lowercase().contains("allow: post"), "{out}");
    // A body that never arrives: 408 after the read deadline, not a hung task.
    let mut s = tokio::net::TcpStream::connect(e.addr).await.expect("connect");
    s.write_all(b"POST / HTTP/1.1\r\nHost: x\r\nContent-Length: 100\r\n\r\n{\"a\":").await.expect("write");
    let mut buf = vec![0; 4096];
    let n = tokio::time::timeout(Duration::from_secs(5), s.read(&mut buf)).await.expect("answered").expect("read");
    assert!(String::from_utf8_lossy(&buf[..n]).starts_with("HTTP/1.1 408"), "{}", String::from_utf8_lossy(&buf[..n]));
    e.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_connection_at_a_time_and_shutdown_finishes_the_request_in_flight() {
    let mut cfg = insecure();
    cfg.limits.max_connections = 1;
    let e = start(cfg).await;
    let addr = e.addr;
    let slow = tokio::spawn(async move { post_json(addr, envelope(Some(("SlowIntent", &[])))).await });
    tokio::time::sleep(Duration::from_millis(100)).await;
    let second = tokio::spawn(async move { post_json(addr, envelope(Some(("StatusIntent", &[])))).await });
    // The second connection is only accepted after the first is done.
    let (status, v) = slow.await.expect("slow");
    assert_eq!((status, v["response"]["outputSpeech"]["text"].as_str()), (200, Some("heard SlowIntent []")));
    let done_after_slow = !second.is_finished();
    let (status, _) = second.await.expect("second");
    assert_eq!(status, 200);
    assert!(done_after_slow || e.stats.answered.load(Ordering::Relaxed) == 2);
    // Shutdown while a slow request is in flight: it is still answered.
    let slow = tokio::spawn(async move { post_json(addr, envelope(Some(("SlowIntent", &[])))).await });
    tokio::time::sleep(Duration::from_millis(100)).await;
    e.stop.store(true, Ordering::Relaxed);
    let (status, _) = slow.await.expect("slow");
    assert_eq!(status, 200, "the request in flight finished");
    e.stop().await;
    assert!(client::post(addr, "/", &[], envelope(None), Duration::from_secs(2)).await.is_err(), "no longer listening");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn https_with_a_configured_certificate() {
    let dir = std::env::temp_dir().join(format!("hrc-endpoint-tls-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    // A CA and a leaf for localhost and 127.0.0.1 (ECDSA P-256 keys), valid for two days.
    let write = |name: &str, pem: String| std::fs::write(dir.join(name), pem).expect(name);
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).expect("clock");
    let valid = |params: &mut rcgen::CertificateParams, cn: &str| {
        params.distinguished_name = rcgen::DistinguishedName::new();
        params.distinguished_name.push(rcgen::DnType::CommonName, cn);
        params.not_before = rcgen::date_time_ymd(1970, 1, 1) + Duration::from_secs(now.as_secs());
        params.not_after = params.not_before + Duration::from_secs(2 * 86_400);
    };
    let ca_key = rcgen::KeyPair::generate().expect("CA key");
    let mut ca = rcgen::CertificateParams::default();
    valid(&mut ca, "test ca");
    ca.is_ca = rcgen::IsCa::Ca(rcgen::BasicConstraints::Unconstrained);
    write("ca.pem", ca.self_signed(&ca_key).expect("CA").pem());
    let key = rcgen::KeyPair::generate().expect("key");
    let mut leaf = rcgen::CertificateParams::new(["localhost".to_owned(), "127.0.0.1".to_owned()]).expect("SAN");
    valid(&mut leaf, "localhost");
    leaf.is_ca = rcgen::IsCa::ExplicitNoCa;
    write("cert.pem", leaf.signed_by(&key, &rcgen::Issuer::from_params(&ca, &ca_key)).expect("leaf").pem());
    write("key.pem", key.serialize_pem());
    let mut cfg = insecure();
    cfg.limits.tls = Some(hrc_comms::tls_config(&dir.join("cert.pem"), &dir.join("key.pem")).expect("tls"));
    let missing = hrc_comms::tls_config(&dir.join("cert.pem"), &dir.join("missing.pem")).expect_err("no key file");
    assert!(matches!(&missing, hrc_comms::TlsConfigError::Pem { path, .. } if path.ends_with("missing.pem")));
    assert!(std::error::Error::source(&missing).is_some(), "{missing:?}");
    // The CA's certificate with the leaf's key: rustls' refusal is the source.
    let mismatch = hrc_comms::tls_config(&dir.join("ca.pem"), &dir.join("key.pem")).expect_err("another key");
    assert!(matches!(mismatch, hrc_comms::TlsConfigError::KeyMismatch(_)), "{mismatch:?}");
    assert!(
        std::error::Error::source(&mismatch).is_some_and(|s| s.is::<tokio_rustls::rustls::Error>()),
        "{mismatch:?}"
    );
    assert!(mismatch.to_string().starts_with("certificate and key do not fit: "), "{mismatch}");
    let e = start(cfg).await;
    // A client that trusts exactly this certificate.
    use rustls_pki_types::CertificateDer;
    use rustls_pki_types::pem::PemObject;
    let mut roots = tokio_rustls::rustls::RootCertStore::empty();
    for c in CertificateDer::pem_file_iter(dir.join("ca.pem")).expect("pem") {
        roots.add(c.expect("cert")).expect("root");
    }
    #[allow(deprecated)]
    let provider = Arc::new(tokio_rustls::rustls::crypto::ring::default_provider());
    let tls = tokio_rustls::rustls::ClientConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .expect("versions")
        .with_root_certificates(roots)
        .with_no_client_auth();
    let connector = tokio_rustls::TlsConnector::from(Arc::new(tls));
    let tcp = tokio::net::TcpStream::connect(e.addr).await.expect("connect");
    let name = rustls_pki_types::ServerName::try_from("localhost").expect("name");
    let mut s = connector.connect(name, tcp).await.expect("TLS handshake");
    let body = envelope(Some(("StatusIntent", &[])));
    let head = format!(
        "POST / HTTP/1.1\r\nHost: localhost\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    s.write_all(head.as_bytes()).await.expect("write");
    s.write_all(&body).await.expect("write");
    let mut out = Vec::new();
    let _ = s.read_to_end(&mut out).await;
    let out = String::from_utf8_lossy(&out);
    assert!(out.starts_with("HTTP/1.1 200"), "{out}");
    assert!(out.contains("heard StatusIntent"), "{out}");
    // Plain HTTP to the HTTPS port is not served.
    assert!(client::post(e.addr, "/", &[], envelope(None), Duration::from_secs(2)).await.is_err());
    e.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// Opens `n` connections to `addr` that send nothing.
async fn idle_connections(addr: SocketAddr, n: usize) -> Vec<tokio::net::TcpStream> {
    let mut idle = Vec::with_capacity(n);
    for _ in 0..n {
        idle.push(tokio::net::TcpStream::connect(addr).await.expect("connect"));
    }
    idle
}

/// Whether the endpoint closed `s` (end of stream or reset).
async fn closed_by_endpoint(s: &mut tokio::net::TcpStream) -> bool {
    let mut b = [0u8; 1];
    matches!(tokio::time::timeout(Duration::from_millis(200), s.read(&mut b)).await, Ok(Ok(0) | Err(_)))
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_hundred_idle_connections_do_not_lock_the_operator_out() {
    // The idle timeout and the read deadline far beyond the test: only making room by
    // closing the longest idle connections can let the request through.
    let mut cfg = insecure();
    cfg.limits.idle_timeout = Duration::from_secs(120);
    cfg.limits.read_timeout = Duration::from_secs(120);
    let (cap, per_client) = (cfg.limits.max_connections, cfg.limits.max_connections_per_client);
    let e = start(cfg).await;
    let mut flood = idle_connections(e.addr, 200).await;
    tokio::time::sleep(Duration::from_millis(200)).await;
    // "Alexa, stop" from the same address as the flood (the loopback).
    let asked = std::time::Instant::now();
    let (status, v) = post_json(e.addr, envelope(Some(("AMAZON.StopIntent", &[])))).await;
    let took = asked.elapsed();
    assert_eq!(status, 200, "{v}");
    assert_eq!(v["response"]["outputSpeech"]["text"].as_str(), Some("heard AMAZON.StopIntent []"));
    println!("with 200 idle connections open, a request was answered in {:.1} ms", took.as_secs_f64() * 1e3);
    // The oldest ones were closed, the newest kept: never more open than the cap.
    let mut open = 0;
    for s in flood.iter_mut() {
        if !closed_by_endpoint(s).await {
            open += 1;
        }
    }
    assert!(open <= per_client.min(cap), "{open} idle connections still open (caps {per_client}, {cap})");
    assert!(e.stats.idle_closed.load(Ordering::Relaxed) >= (200 - per_client) as u64);
    assert!(!closed_by_endpoint(flood.last_mut().expect("one")).await, "the newest idle connection is kept");
    e.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_keep_alive_connection_is_closed_after_the_idle_timeout_and_a_busy_one_is_not_cut() {
    let mut cfg = insecure();
    cfg.limits.idle_timeout = Duration::from_millis(300);
    cfg.limits.max_connections = 2;
    let e = start(cfg).await;
    // Idle from the start: closed after the timeout, not before.
    let mut idle = idle_connections(e.addr, 1).await;
    assert!(!closed_by_endpoint(&mut idle[0]).await, "closed before the idle timeout");
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(closed_by_endpoint(&mut idle[0]).await, "open after the idle timeout");
    // A request slower than the idle timeout (400 ms) on a full endpoint: new
    // connections close the idle one, never the busy one.
    let addr = e.addr;
    let slow = tokio::spawn(async move { post_json(addr, envelope(Some(("SlowIntent", &[])))).await });
    tokio::time::sleep(Duration::from_millis(50)).await;
    let _more = idle_connections(e.addr, 3).await;
    let (status, v) = slow.await.expect("slow");
    assert_eq!((status, v["response"]["outputSpeech"]["text"].as_str()), (200, Some("heard SlowIntent []")));
    e.stop().await;
}
