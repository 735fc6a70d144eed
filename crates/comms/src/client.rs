//! A small HTTP/1.1 client for the endpoint's and the panel's callers (the scripted
//! operator, tests).

use std::net::SocketAddr;
use std::time::Duration;

use http_body_util::{BodyExt, Full};
use hyper::body::Bytes;
use hyper_util::rt::TokioIo;

/// Why a POST got no answer. The error from below is the [`source`](std::error::Error::source).
#[derive(Debug)]
#[non_exhaustive]
pub enum ClientError {
    /// The TCP connection failed.
    Connect {
        /// The server.
        addr: SocketAddr,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The HTTP/1.1 handshake failed.
    Handshake(hyper::Error),
    /// The request could not be built (a header name or value that HTTP does not allow).
    Request(http::Error),
    /// Sending the request or reading the answer's head failed.
    Send(hyper::Error),
    /// Reading the answer's body failed.
    Body(hyper::Error),
    /// No whole answer within the timeout.
    Timeout {
        /// The server.
        addr: SocketAddr,
        /// The timeout.
        timeout: Duration,
    },
}

impl std::fmt::Display for ClientError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ClientError::Connect { addr, source } => write!(f, "connect {addr}: {source}"),
            ClientError::Handshake(e) => write!(f, "handshake: {e}"),
            ClientError::Request(e) => write!(f, "request: {e}"),
            ClientError::Send(e) => write!(f, "send: {e}"),
            ClientError::Body(e) => write!(f, "body: {e}"),
            ClientError::Timeout { addr, timeout } => write!(f, "no answer from {addr} within {timeout:?}"),
        }
    }
}

impl std::error::Error for ClientError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ClientError::Connect { source, .. } => Some(source),
            ClientError::Handshake(e) | ClientError::Send(e) | ClientError::Body(e) => Some(e),
            ClientError::Request(e) => Some(e),
            ClientError::Timeout { .. } => None,
        }
    }
}

/// One POST of `body` with `headers` (JSON unless they name another content type);
/// returns the status and the body.
pub async fn post(
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, String)],
    body: Vec<u8>,
    timeout: Duration,
) -> Result<(u16, Vec<u8>), ClientError> {
    request(http::Method::POST, addr, path, headers, body, timeout).await
}

/// One GET with `headers`; returns the status and the body.
pub async fn get(
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, String)],
    timeout: Duration,
) -> Result<(u16, Vec<u8>), ClientError> {
    request(http::Method::GET, addr, path, headers, Vec::new(), timeout).await
}

/// One request of `method` on a new connection; a POST or a body goes as JSON unless
/// `headers` name another content type, and `Host` is the address unless they name one.
pub async fn request(
    method: http::Method,
    addr: SocketAddr,
    path: &str,
    headers: &[(&str, String)],
    body: Vec<u8>,
    timeout: Duration,
) -> Result<(u16, Vec<u8>), ClientError> {
    let work = async {
        let stream =
            tokio::net::TcpStream::connect(addr).await.map_err(|source| ClientError::Connect { addr, source })?;
        let (mut sender, conn) =
            hyper::client::conn::http1::handshake(TokioIo::new(stream)).await.map_err(ClientError::Handshake)?;
        tokio::spawn(async move {
            let _ = conn.await;
        });
        let named = |name: &str| headers.iter().any(|(k, _)| k.eq_ignore_ascii_case(name));
        let json = (method == http::Method::POST || !body.is_empty()) && !named("content-type");
        let mut req = http::Request::builder().method(method).uri(path);
        if json {
            req = req.header(http::header::CONTENT_TYPE, "application/json; charset=utf-8");
        }
        if !named("host") {
            req = req.header(http::header::HOST, addr.to_string());
        }
        for (k, v) in headers {
            req = req.header(*k, v);
        }
        let req = req.body(Full::new(Bytes::from(body))).map_err(ClientError::Request)?;
        let resp = sender.send_request(req).await.map_err(ClientError::Send)?;
        let status = resp.status().as_u16();
        let bytes = resp.into_body().collect().await.map_err(ClientError::Body)?.to_bytes();
        Ok((status, bytes.to_vec()))
    };
    tokio::time::timeout(timeout, work).await.map_err(|_| ClientError::Timeout { addr, timeout })?
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::error::Error;

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime")
    }

    #[test]
    fn a_refused_connection_keeps_the_os_error_as_its_source() {
        // A port bound and not listening, held for the whole test: a port freed at once can be taken
        // by another test's server before the connection is tried.
        let reserved = tokio::net::TcpSocket::new_v4().expect("socket");
        reserved.bind("127.0.0.1:0".parse().expect("addr")).expect("bind");
        let addr = reserved.local_addr().expect("addr");
        let e = runtime().block_on(post(addr, "/", &[], Vec::new(), Duration::from_secs(5))).expect_err("refused");
        assert!(matches!(&e, ClientError::Connect { addr: a, .. } if *a == addr), "{e:?}");
        assert!(e.source().is_some_and(|s| s.downcast_ref::<std::io::Error>().is_some()), "{e:?}");
        assert!(e.to_string().starts_with(&format!("connect {addr}: ")), "{e}");
    }

    #[test]
    fn a_header_http_does_not_allow_is_a_request_error_with_its_source() {
        let rt = runtime();
        let listener = rt.block_on(tokio::net::TcpListener::bind("127.0.0.1:0")).expect("bind");
        let addr = listener.local_addr().expect("addr");
        let headers = [("X-Bad", "line\nbreak".to_owned())];
        let e = rt.block_on(async {
            tokio::spawn(async move {
                let _kept = listener.accept().await;
                std::future::pending::<()>().await;
            });
            post(addr, "/", &headers, Vec::new(), Duration::from_secs(5)).await
        });
        let e = e.expect_err("a newline in a header value");
        assert!(matches!(e, ClientError::Request(_)), "{e:?}");
        assert!(e.source().is_some_and(|s| s.downcast_ref::<http::Error>().is_some()), "{e:?}");
    }
}
