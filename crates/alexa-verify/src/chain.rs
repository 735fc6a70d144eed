//! The certificate chain (rules 3 and 4): parsing once, checking on every use, and a
//! bounded cache keyed by normalised URL that downloads each URL once even under
//! concurrent requests.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, MutexGuard};

use rustls_pki_types::pem::PemObject;
use rustls_pki_types::{CertificateDer, TrustAnchor, UnixTime};
use tokio::sync::OnceCell;
use webpki::{EndEntityCert, KeyUsage};

use crate::error::{ChainError, VerifyError};
use crate::fetch::ChainFetcher;
use crate::url::CertUrl;

/// The DNS name Amazon's signing certificate must carry in its SAN.
pub const ECHO_API_DNS_NAME: &str = "echo-api.amazon.com";
/// Most certificates accepted in one chain file.
pub const MAX_CHAIN_CERTS: usize = 10;

/// A parsed chain: the leaf first, then whatever else the file held.
#[derive(Debug)]
pub(crate) struct Chain {
    certs: Vec<CertificateDer<'static>>,
}

impl Chain {
    /// Parses a PEM chain. It must hold 1 ..= [`MAX_CHAIN_CERTS`] certificates, and the
    /// first must parse as an end-entity certificate.
    pub(crate) fn parse(pem: &[u8]) -> Result<Self, VerifyError> {
        let certs = CertificateDer::pem_slice_iter(pem)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| VerifyError::InvalidCertChain(ChainError::Pem(Arc::new(e))))?;
        if certs.is_empty() {
            return Err(VerifyError::InvalidCertChain(ChainError::NoCertificate));
        }
        if certs.len() > MAX_CHAIN_CERTS {
            return Err(VerifyError::InvalidCertChain(ChainError::TooManyCertificates { count: certs.len() }));
        }
        let chain = Self { certs };
        chain.leaf()?;
        Ok(chain)
    }

    fn leaf(&self) -> Result<EndEntityCert<'_>, VerifyError> {
        let first = self.certs.first().ok_or(VerifyError::InvalidCertChain(ChainError::NoCertificate))?;
        EndEntityCert::try_from(first).map_err(|e| VerifyError::InvalidCertChain(ChainError::Leaf(e)))
    }

    /// The certificate checks, then the signature, at the request's time: every certificate
    /// on the path within NotBefore ..= NotAfter, a path from the leaf through the
    /// file's other certificates to one of `anchors` (server-auth key usage, when the
    /// leaf names extended key usages at all), `echo-api.amazon.com` in the leaf's SAN
    /// DNS names, and then the signature over the exact body bytes.
    pub(crate) fn verify(
        &self,
        anchors: &[TrustAnchor<'static>],
        now: UnixTime,
        body: &[u8],
        signature: &[u8],
    ) -> Result<(), VerifyError> {
        let leaf = self.leaf()?;
        leaf.verify_for_usage(
            webpki::ALL_VERIFICATION_ALGS,
            anchors,
            &self.certs[1..],
            now,
            KeyUsage::server_auth(),
            None,
            None,
        )
        .map_err(map_path_error)?;
        // An exact (case-insensitive) SAN entry: a wildcard such as `*.amazon.com` is not
        // "echo-api.amazon.com in the SAN".
        if !leaf.valid_dns_names().any(|name| name.eq_ignore_ascii_case(ECHO_API_DNS_NAME)) {
            return Err(VerifyError::WrongCertSubject);
        }
        leaf.verify_signature(webpki::ring::RSA_PKCS1_2048_8192_SHA256, body, signature)
            .map_err(|_| VerifyError::BadSignature)
    }
}

fn map_path_error(error: webpki::Error) -> VerifyError {
    match error {
        webpki::Error::CertExpired { .. } => VerifyError::CertExpired,
        webpki::Error::CertNotValidYet { .. } => VerifyError::CertNotYetValid,
        webpki::Error::UnknownIssuer => VerifyError::UntrustedCertChain,
        other => VerifyError::CertChainRejected(other),
    }
}

/// Default number of chain URLs kept by the cache.
pub const DEFAULT_CACHE_CAPACITY: usize = 16;

struct Slot {
    cell: Arc<OnceCell<Arc<Chain>>>,
    last_used: u64,
}

struct CacheState {
    slots: HashMap<String, Slot>,
    clock: u64,
}

/// Chains by normalised URL, least recently used evicted first. A slot is created
/// before the download starts, so concurrent requests for one URL wait for the one
/// download; a failed download leaves nothing behind (the next request, or a waiter,
/// tries again).
pub(crate) struct ChainCache {
    state: Mutex<CacheState>,
    capacity: usize,
}

impl ChainCache {
    pub(crate) fn new(capacity: usize) -> Self {
        Self { state: Mutex::new(CacheState { slots: HashMap::new(), clock: 0 }), capacity: capacity.max(1) }
    }

    fn lock(&self) -> MutexGuard<'_, CacheState> {
        // The state is consistent after every statement, so a panic elsewhere while
        // it was held leaves nothing half-done.
        self.state.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    fn slot(&self, key: &str) -> Arc<OnceCell<Arc<Chain>>> {
        let mut state = self.lock();
        state.clock += 1;
        let now = state.clock;
        if let Some(slot) = state.slots.get_mut(key) {
            slot.last_used = now;
            return Arc::clone(&slot.cell);
        }
        while state.slots.len() >= self.capacity {
            let Some(oldest) = state.slots.iter().min_by_key(|(_, slot)| slot.last_used).map(|(k, _)| k.clone()) else {
                break;
            };
            state.slots.remove(&oldest);
        }
        let cell = Arc::new(OnceCell::new());
        state.slots.insert(key.to_owned(), Slot { cell: Arc::clone(&cell), last_used: now });
        cell
    }

    /// The chain for `url`, downloaded through `fetcher` and parsed if not cached.
    pub(crate) async fn get(&self, url: &CertUrl, fetcher: &dyn ChainFetcher) -> Result<Arc<Chain>, VerifyError> {
        let cell = self.slot(url.as_str());
        let result = cell
            .get_or_try_init(|| async {
                let pem = fetcher.fetch(url).await.map_err(VerifyError::FetchFailed)?;
                Chain::parse(&pem).map(Arc::new)
            })
            .await
            .map(Arc::clone);
        if result.is_err() {
            let mut state = self.lock();
            let ours = state.slots.get(url.as_str()).is_some_and(|slot| Arc::ptr_eq(&slot.cell, &cell));
            if ours && !cell.initialized() {
                state.slots.remove(url.as_str());
            }
        }
        result
    }

    #[cfg(test)]
    fn len(&self) -> usize {
        self.lock().slots.len()
    }
}

#[cfg(test)]
mod tests {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use super::*;
    use crate::error::FetchError;
    use crate::fetch::FetchFuture;

    /// Serves a fixed answer and counts calls.
    struct Fixed {
        answer: Result<Vec<u8>, FetchError>,
        calls: AtomicUsize,
    }

    impl ChainFetcher for Fixed {
        fn fetch<'a>(&'a self, _url: &'a CertUrl) -> FetchFuture<'a> {
            self.calls.fetch_add(1, Ordering::SeqCst);
            let answer = self.answer.clone();
            Box::pin(async move { answer })
        }
    }

    fn url(name: &str) -> CertUrl {
        CertUrl::parse(&format!("https://s3.amazonaws.com/echo.api/{name}")).unwrap()
    }

    fn runtime() -> tokio::runtime::Runtime {
        tokio::runtime::Builder::new_current_thread().build().unwrap()
    }

    #[test]
    fn unparseable_chains_are_refused_and_not_cached() {
        let rt = runtime();
        let cache = ChainCache::new(4);
        for (pem, what) in [
            (&b""[..], "empty"),
            (b"not pem at all", "text"),
            (b"-----BEGIN CERTIFICATE-----\nMAA=\n-----END CERTIFICATE-----\n", "not a certificate"),
        ] {
            let fetcher = Fixed { answer: Ok(pem.to_vec()), calls: AtomicUsize::new(0) };
            let result = rt.block_on(cache.get(&url("x.pem"), &fetcher));
            assert!(matches!(result, Err(VerifyError::InvalidCertChain(_))), "{what}: {result:?}");
            assert_eq!(cache.len(), 0, "{what}");
        }
    }

    #[test]
    fn too_many_certificates_are_refused() {
        let one = "-----BEGIN CERTIFICATE-----\nMAA=\n-----END CERTIFICATE-----\n";
        let pem = one.repeat(MAX_CHAIN_CERTS + 1);
        let e = Chain::parse(pem.as_bytes()).expect_err("too many");
        assert_eq!(e, VerifyError::InvalidCertChain(ChainError::TooManyCertificates { count: MAX_CHAIN_CERTS + 1 }));
        assert!(e.to_string().contains("11 certificates, at most 10 accepted"), "{e}");
    }

    #[test]
    fn a_malformed_chain_keeps_the_parsers_error_as_its_source() {
        use std::error::Error;
        let e = Chain::parse(b"-----BEGIN CERTIFICATE-----\n!!!!\n-----END CERTIFICATE-----\n").expect_err("bad PEM");
        assert!(matches!(&e, VerifyError::InvalidCertChain(ChainError::Pem(_))), "{e:?}");
        let chain = e.source().expect("the chain error is the source");
        assert!(chain.source().is_some_and(|pem| pem.downcast_ref::<rustls_pki_types::pem::Error>().is_some()));
        let e = Chain::parse(b"-----BEGIN CERTIFICATE-----\nMAA=\n-----END CERTIFICATE-----\n").expect_err("bad DER");
        assert!(matches!(&e, VerifyError::InvalidCertChain(ChainError::Leaf(_))), "{e:?}");
        assert!(e.source().and_then(Error::source).is_some_and(|w| w.downcast_ref::<webpki::Error>().is_some()));
    }

    #[test]
    fn fetch_errors_are_reported_and_retried() {
        let rt = runtime();
        let cache = ChainCache::new(4);
        let fetcher = Fixed { answer: Err(FetchError::Status(404)), calls: AtomicUsize::new(0) };
        for _ in 0..2 {
            let result = rt.block_on(cache.get(&url("x.pem"), &fetcher));
            assert_eq!(result.err(), Some(VerifyError::FetchFailed(FetchError::Status(404))));
        }
        assert_eq!(fetcher.calls.load(Ordering::SeqCst), 2);
        assert_eq!(cache.len(), 0);
    }

    #[test]
    fn capacity_evicts_least_recently_used() {
        let cache = ChainCache::new(2);
        let a = cache.slot("a");
        let b = cache.slot("b");
        assert!(Arc::ptr_eq(&a, &cache.slot("a")));
        let _c = cache.slot("c"); // evicts b, the least recently used
        assert_eq!(cache.len(), 2);
        assert!(Arc::ptr_eq(&a, &cache.slot("a")));
        let b_again = cache.slot("b"); // evicts c
        assert!(!Arc::ptr_eq(&b, &b_again));
        assert_eq!(cache.len(), 2);
        assert!(ChainCache::new(0).capacity >= 1);
    }
}
