//! Downloading a certificate chain: the [`ChainFetcher`] trait and [`HttpsFetcher`],
//! its HTTPS implementation (hyper 1 over tokio-rustls with *ring*).

use std::fmt;
use std::future::Future;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use http_body_util::{BodyExt, Empty, LengthLimitError, Limited};
use hyper_util::rt::TokioIo;
use rustls_pki_types::{CertificateDer, ServerName};
use tokio::net::TcpStream;
use tokio::task::JoinHandle;
use tokio_rustls::TlsConnector;
use tokio_rustls::rustls::{self, ClientConfig, RootCertStore};

use crate::error::{ConfigError, FetchError};
use crate::url::CertUrl;

/// The future a [`ChainFetcher`] returns.
pub type FetchFuture<'a> = Pin<Box<dyn Future<Output = Result<Vec<u8>, FetchError>> + Send + 'a>>;

/// Downloads the PEM certificate chain a validated [`CertUrl`] names. Object-safe, so a
/// [`Verifier`](crate::Verifier) holds an `Arc<dyn ChainFetcher>`; tests use one that
/// serves local files.
pub trait ChainFetcher: Send + Sync {
    /// The raw bytes at `url` (a PEM chain, leaf first). Called only for URLs that
    /// passed every URL rule, and at most once at a time per URL by a verifier.
    fn fetch<'a>(&'a self, url: &'a CertUrl) -> FetchFuture<'a>;
}

/// Fetches a chain over HTTPS: a GET of the URL's path from `s3.amazonaws.com:443`
/// (SNI and `Host` both `s3.amazonaws.com`), HTTP/1.1, one connection per fetch, no
/// proxy, no redirects (only status 200 is accepted), the server certificate checked
/// against the configured roots. Bounded by a connect timeout (name resolution, TCP
/// and TLS handshake), a total timeout, and a body size cap.
///
/// Must be used inside a Tokio runtime (the connection is driven by a spawned task,
/// aborted when the fetch ends or is dropped).
#[derive(Clone)]
pub struct HttpsFetcher {
    tls: TlsConnector,
    connect_override: Option<SocketAddr>,
    connect_timeout: Duration,
    total_timeout: Duration,
    max_body: usize,
}

impl HttpsFetcher {
    /// Default connect timeout: 3 s.
    pub const DEFAULT_CONNECT_TIMEOUT: Duration = Duration::from_secs(3);
    /// Default total timeout: 5 s (Alexa waits about 8 s for the whole answer).
    pub const DEFAULT_TOTAL_TIMEOUT: Duration = Duration::from_secs(5);
    /// Default body cap: 64 KiB (Amazon's chains are about 7 KiB).
    pub const DEFAULT_MAX_BODY: usize = 64 * 1024;

    /// A fetcher that trusts `roots` for the server's certificate (TLS 1.2 and 1.3,
    /// *ring* provider). Roots that rustls cannot use are skipped; none usable is an
    /// error.
    pub fn new(roots: &[CertificateDer<'static>]) -> Result<Self, ConfigError> {
        let mut store = RootCertStore::empty();
        let (added, _ignored) = store.add_parsable_certificates(roots.iter().cloned());
        if added == 0 {
            return Err(ConfigError::NoUsableTrustRoots);
        }
        // rustls 0.23.48 deprecates its *ring* provider for lacking post-quantum key
        // exchange. That protects confidentiality against future decryption, which a
        // public certificate download does not need; integrity (the server certificate
        // check) is unaffected, and this crate stays off aws-lc-rs on purpose.
        #[allow(deprecated)]
        let provider = Arc::new(rustls::crypto::ring::default_provider());
        let mut config = ClientConfig::builder_with_provider(provider)
            .with_safe_default_protocol_versions()
            .map_err(ConfigError::Tls)?
            .with_root_certificates(store)
            .with_no_client_auth();
        config.alpn_protocols = vec![b"http/1.1".to_vec()];
        Ok(Self {
            tls: TlsConnector::from(Arc::new(config)),
            connect_override: None,
            connect_timeout: Self::DEFAULT_CONNECT_TIMEOUT,
            total_timeout: Self::DEFAULT_TOTAL_TIMEOUT,
            max_body: Self::DEFAULT_MAX_BODY,
        })
    }

    /// Connects to `addr` instead of resolving `s3.amazonaws.com`, still sending SNI and
    /// `Host: s3.amazonaws.com` and checking the certificate for that name. For tests
    /// against a local server.
    #[must_use]
    pub fn with_connect_override(mut self, addr: SocketAddr) -> Self {
        self.connect_override = Some(addr);
        self
    }

    /// Sets the connect timeout and the total timeout.
    #[must_use]
    pub fn with_timeouts(mut self, connect: Duration, total: Duration) -> Self {
        self.connect_timeout = connect;
        self.total_timeout = total;
        self
    }

    /// Sets the body cap, in bytes.
    #[must_use]
    pub fn with_max_body(mut self, bytes: usize) -> Self {
        self.max_body = bytes;
        self
    }

    async fn connect(&self, url: &CertUrl) -> Result<tokio_rustls::client::TlsStream<TcpStream>, FetchError> {
        let tcp = match self.connect_override {
            Some(addr) => TcpStream::connect(addr).await,
            None => TcpStream::connect((url.host(), url.port())).await,
        }
        .map_err(|e| FetchError::Connect(Arc::new(e)))?;
        // Nagle only delays the one small request.
        let _ = tcp.set_nodelay(true);
        let tls = |e| FetchError::Tls(Arc::new(e));
        let name = ServerName::try_from(url.host())
            .map_err(|e| tls(std::io::Error::new(std::io::ErrorKind::InvalidInput, e)))?
            .to_owned();
        self.tls.connect(name, tcp).await.map_err(tls)
    }

    async fn get(&self, url: &CertUrl) -> Result<Vec<u8>, FetchError> {
        fn http(e: impl std::error::Error + Send + Sync + 'static) -> FetchError {
            FetchError::Http(Arc::new(e))
        }
        let tls =
            tokio::time::timeout(self.connect_timeout, self.connect(url)).await.map_err(|_| FetchError::Timeout)??;
        let (mut sender, connection) =
            hyper::client::conn::http1::handshake::<_, Empty<&'static [u8]>>(TokioIo::new(tls)).await.map_err(http)?;
        let _connection = AbortOnDrop(tokio::spawn(connection));
        let request = http::Request::get(url.path())
            .header(http::header::HOST, url.host())
            .header(http::header::USER_AGENT, concat!("hrc-alexa-verify/", env!("CARGO_PKG_VERSION")))
            .header(http::header::ACCEPT, "*/*")
            .body(Empty::new())
            .map_err(http)?;
        let response = sender.send_request(request).await.map_err(http)?;
        if response.status() != http::StatusCode::OK {
            return Err(FetchError::Status(response.status().as_u16()));
        }
        let declared = response
            .headers()
            .get(http::header::CONTENT_LENGTH)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.parse::<u64>().ok());
        if declared.is_some_and(|len| len > u64::try_from(self.max_body).unwrap_or(u64::MAX)) {
            return Err(FetchError::TooLarge { limit: self.max_body });
        }
        let body = Limited::new(response.into_body(), self.max_body).collect().await.map_err(|e| {
            if e.downcast_ref::<LengthLimitError>().is_some() {
                FetchError::TooLarge { limit: self.max_body }
            } else {
                FetchError::Http(Arc::from(e))
            }
        })?;
        Ok(body.to_bytes().to_vec())
    }
}

impl ChainFetcher for HttpsFetcher {
    fn fetch<'a>(&'a self, url: &'a CertUrl) -> FetchFuture<'a> {
        Box::pin(async move {
            tokio::time::timeout(self.total_timeout, self.get(url)).await.unwrap_or(Err(FetchError::Timeout))
        })
    }
}

impl fmt::Debug for HttpsFetcher {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HttpsFetcher")
            .field("connect_override", &self.connect_override)
            .field("connect_timeout", &self.connect_timeout)
            .field("total_timeout", &self.total_timeout)
            .field("max_body", &self.max_body)
            .finish_non_exhaustive()
    }
}

/// Aborts the connection task when the fetch ends, times out, or is dropped.
struct AbortOnDrop<T>(JoinHandle<T>);

impl<T> Drop for AbortOnDrop<T> {
    fn drop(&mut self) {
        self.0.abort();
    }
}
