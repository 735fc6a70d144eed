//! `HttpsFetcher` against a local TLS server (tokio-rustls on 127.0.0.1) whose
//! certificate for `s3.amazonaws.com` comes from the test CA.

#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions unwrap too")]

mod common;

use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use hrc_alexa_verify::{CertUrl, CertificateDer, ChainFetcher, ConfigError, FetchError, HttpsFetcher, Verifier};
use rustls_pki_types::PrivateKeyDer;
use rustls_pki_types::pem::PemObject;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpListener;
use tokio::task::JoinHandle;
use tokio_rustls::TlsAcceptor;
use tokio_rustls::rustls::{self, ServerConfig};

/// What the test server answers.
#[derive(Clone)]
enum Reply {
    /// `/echo.api/<file>` from the PKI directory with a Content-Length, 404 otherwise.
    Files,
    /// 200 with this body and a Content-Length.
    Body(Vec<u8>),
    /// 200 with this body, chunked, without a Content-Length.
    Chunked(Vec<u8>),
    /// This status, with a short body.
    Status(u16),
    /// Nothing, for a long time.
    Hang,
}

struct Seen {
    sni: Option<String>,
    head: String,
}

struct Server {
    addr: SocketAddr,
    seen: Arc<Mutex<Vec<Seen>>>,
    task: JoinHandle<()>,
}

impl Drop for Server {
    fn drop(&mut self) {
        self.task.abort();
    }
}

fn response(status: u16, headers: &str, body: &[u8]) -> Vec<u8> {
    let mut out = format!("HTTP/1.1 {status} Test\r\n{headers}Connection: close\r\n\r\n").into_bytes();
    out.extend_from_slice(body);
    out
}

fn answer(reply: &Reply, head: &str) -> Vec<u8> {
    match reply {
        Reply::Files => {
            let path = head.split(' ').nth(1).unwrap_or("");
            let file = path.strip_prefix("/echo.api/").filter(|f| !f.contains('/'));
            match file.and_then(|f| std::fs::read(pki().path(f)).ok()) {
                Some(body) => response(200, &format!("Content-Length: {}\r\n", body.len()), &body),
                None => response(404, "Content-Length: 9\r\n", b"not found"),
            }
        }
        Reply::Body(body) => response(200, &format!("Content-Length: {}\r\n", body.len()), body),
        Reply::Chunked(body) => {
            let mut chunked = Vec::new();
            for chunk in body.chunks(4096) {
                chunked.extend(format!("{:x}\r\n", chunk.len()).into_bytes());
                chunked.extend_from_slice(chunk);
                chunked.extend(b"\r\n");
            }
            chunked.extend(b"0\r\n\r\n");
            response(200, "Transfer-Encoding: chunked\r\n", &chunked)
        }
        Reply::Status(status) => {
            response(*status, "Content-Length: 4\r\nLocation: https://s3.amazonaws.com/echo.api/valid.pem\r\n", b"nope")
        }
        Reply::Hang => Vec::new(),
    }
}

/// A TLS server on 127.0.0.1 presenting `chain_file` with `key_file`.
async fn serve(chain_file: &str, key_file: &str, reply: Reply) -> Server {
    let pki = pki();
    let chain: Vec<CertificateDer<'static>> =
        CertificateDer::pem_file_iter(pki.path(chain_file)).unwrap().collect::<Result<_, _>>().unwrap();
    let key = PrivateKeyDer::from_pem_file(pki.path(key_file)).unwrap();
    #[allow(deprecated)]
    let provider = Arc::new(rustls::crypto::ring::default_provider());
    let config = ServerConfig::builder_with_provider(provider)
        .with_safe_default_protocol_versions()
        .unwrap()
        .with_no_client_auth()
        .with_single_cert(chain, key)
        .unwrap();
    let acceptor = TlsAcceptor::from(Arc::new(config));
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let seen_by_server = Arc::clone(&seen);
    let task = tokio::spawn(async move {
        while let Ok((tcp, _)) = listener.accept().await {
            let (acceptor, reply, seen) = (acceptor.clone(), reply.clone(), Arc::clone(&seen_by_server));
            tokio::spawn(async move {
                let Ok(mut tls) = acceptor.accept(tcp).await else { return };
                let sni = tls.get_ref().1.server_name().map(str::to_owned);
                let mut head = Vec::new();
                let mut buf = [0u8; 2048];
                while !head.windows(4).any(|w| w == b"\r\n\r\n") && head.len() < 16 * 1024 {
                    match tls.read(&mut buf).await {
                        Ok(0) | Err(_) => return,
                        Ok(n) => head.extend_from_slice(&buf[..n]),
                    }
                }
                let head = String::from_utf8_lossy(&head).into_owned();
                let out = answer(&reply, &head);
                seen.lock().unwrap().push(Seen { sni, head });
                if matches!(reply, Reply::Hang) {
                    tokio::time::sleep(Duration::from_secs(30)).await;
                    return;
                }
                let _ = tls.write_all(&out).await;
                let _ = tls.shutdown().await;
            });
        }
    });
    Server { addr, seen, task }
}

fn fetcher(server: &Server) -> HttpsFetcher {
    HttpsFetcher::new(std::slice::from_ref(&pki().root)).unwrap().with_connect_override(server.addr)
}

fn url(file: &str) -> CertUrl {
    CertUrl::parse(&cert_url(file)).unwrap()
}

#[tokio::test]
async fn fetches_the_body_with_sni_and_host_of_s3() {
    let server = serve("server-chain.pem", "server.key", Reply::Files).await;
    let fetcher = fetcher(&server);
    let url = CertUrl::parse("https://S3.AmazonAWS.com:443/echo.api/../echo.api/valid.pem").unwrap();
    let body = fetcher.fetch(&url).await.unwrap();
    assert_eq!(body, pki().read("valid.pem"));
    let seen = server.seen.lock().unwrap();
    assert_eq!(seen.len(), 1);
    assert_eq!(seen[0].sni.as_deref(), Some("s3.amazonaws.com"));
    assert!(seen[0].head.starts_with("GET /echo.api/valid.pem HTTP/1.1\r\n"), "{}", seen[0].head);
    assert!(seen[0].head.to_ascii_lowercase().contains("\r\nhost: s3.amazonaws.com\r\n"), "{}", seen[0].head);
}

#[tokio::test]
async fn chunked_body_is_read() {
    let body = pki().read("valid-with-root.pem");
    let server = serve("server-chain.pem", "server.key", Reply::Chunked(body.clone())).await;
    assert_eq!(fetcher(&server).fetch(&url("x.pem")).await.unwrap(), body);
}

#[tokio::test]
async fn status_other_than_200_is_refused() {
    for status in [404, 403, 301, 500] {
        let server = serve("server-chain.pem", "server.key", Reply::Status(status)).await;
        assert_eq!(fetcher(&server).fetch(&url("valid.pem")).await, Err(FetchError::Status(status)), "{status}");
    }
    let server = serve("server-chain.pem", "server.key", Reply::Files).await;
    assert_eq!(fetcher(&server).fetch(&url("no-such.pem")).await, Err(FetchError::Status(404)));
}

#[tokio::test]
async fn body_over_the_cap_is_refused() {
    let cap = HttpsFetcher::DEFAULT_MAX_BODY;
    let too_large = FetchError::TooLarge { limit: cap };
    let server = serve("server-chain.pem", "server.key", Reply::Body(vec![b'a'; cap + 1])).await;
    assert_eq!(fetcher(&server).fetch(&url("x.pem")).await, Err(too_large.clone()));
    let server = serve("server-chain.pem", "server.key", Reply::Chunked(vec![b'a'; cap + 1])).await;
    assert_eq!(fetcher(&server).fetch(&url("x.pem")).await, Err(too_large));
    // Exactly at the cap is accepted, both ways.
    let server = serve("server-chain.pem", "server.key", Reply::Body(vec![b'a'; cap])).await;
    assert_eq!(fetcher(&server).fetch(&url("x.pem")).await.map(|b| b.len()), Ok(cap));
    let server = serve("server-chain.pem", "server.key", Reply::Chunked(vec![b'a'; cap])).await;
    assert_eq!(fetcher(&server).fetch(&url("x.pem")).await.map(|b| b.len()), Ok(cap));
    // A smaller configured cap.
    let server = serve("server-chain.pem", "server.key", Reply::Files).await;
    let small = fetcher(&server).with_max_body(100);
    assert_eq!(small.fetch(&url("valid.pem")).await, Err(FetchError::TooLarge { limit: 100 }));
}

#[tokio::test]
async fn server_certificate_from_an_untrusted_ca_is_refused() {
    let server = serve("server-rogue-chain.pem", "server.key", Reply::Files).await;
    let result = fetcher(&server).fetch(&url("valid.pem")).await;
    assert!(matches!(&result, Err(FetchError::Tls(_))), "{result:?}");
    assert!(server.seen.lock().unwrap().is_empty(), "no request was sent");
    // The handshake's I/O error is the source, rustls' own error inside it.
    let error = result.unwrap_err();
    let source = std::error::Error::source(&error).expect("the TLS error is the source");
    let io = source.downcast_ref::<std::io::Error>().expect("an I/O error");
    assert!(io.get_ref().is_some_and(|inner| inner.is::<tokio_rustls::rustls::Error>()), "{io:?}");
}

#[tokio::test]
async fn server_certificate_for_another_name_is_refused() {
    // A certificate from the trusted CA, but for echo-api.amazon.com.
    let server = serve("valid.pem", "leaf.key", Reply::Files).await;
    let result = fetcher(&server).fetch(&url("valid.pem")).await;
    assert!(matches!(&result, Err(FetchError::Tls(_))), "{result:?}");
}

#[tokio::test]
async fn a_silent_server_times_out() {
    let server = serve("server-chain.pem", "server.key", Reply::Hang).await;
    let fetcher = fetcher(&server).with_timeouts(Duration::from_secs(2), Duration::from_millis(300));
    let started = Instant::now();
    assert_eq!(fetcher.fetch(&url("valid.pem")).await, Err(FetchError::Timeout));
    assert!(started.elapsed() < Duration::from_secs(2), "{:?}", started.elapsed());
}

#[tokio::test]
async fn refused_connection_is_a_connect_error() {
    // Bound and not listening for the whole test: a port freed at once can be taken by
    // another test's server before the connection is tried.
    let reserved = tokio::net::TcpSocket::new_v4().unwrap();
    reserved.bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let addr = reserved.local_addr().unwrap();
    let fetcher = HttpsFetcher::new(std::slice::from_ref(&pki().root)).unwrap().with_connect_override(addr);
    let result = fetcher.fetch(&url("valid.pem")).await;
    assert!(
        matches!(&result, Err(FetchError::Connect(e)) if e.kind() == std::io::ErrorKind::ConnectionRefused),
        "{result:?}"
    );
    let error = result.unwrap_err();
    assert!(std::error::Error::source(&error).is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()));
}

#[test]
fn no_usable_roots_is_a_config_error() {
    let garbage = [CertificateDer::from(b"not a certificate".to_vec())];
    assert_eq!(HttpsFetcher::new(&garbage).unwrap_err(), ConfigError::NoUsableTrustRoots);
    assert_eq!(HttpsFetcher::new(&[]).unwrap_err(), ConfigError::NoUsableTrustRoots);
}

#[tokio::test]
async fn verifier_over_https_end_to_end() {
    let server = serve("server-chain.pem", "server.key", Reply::Files).await;
    let verifier = Verifier::new(config(), Arc::new(fetcher(&server))).unwrap();
    let body = valid_body();
    let signature = sign(&body);
    for _ in 0..3 {
        let verified = verifier.verify(&headers(&cert_url("valid.pem"), &signature), &body, now()).await.unwrap();
        assert_eq!(verified.skill_id, SKILL_ID);
    }
    assert_eq!(server.seen.lock().unwrap().len(), 1, "downloaded once, then cached");
    let error = verifier.verify(&headers(&cert_url("expired.pem"), &signature), &body, now()).await.unwrap_err();
    assert_eq!(error, hrc_alexa_verify::VerifyError::CertExpired);
}
