//! Verifies that an HTTP request to a self-hosted Alexa custom-skill endpoint really
//! comes from Alexa, by the rules Amazon's certification tests.
//!
//! [`Verifier::verify`] takes the request's headers, its raw body bytes (verify before
//! parsing: the signature covers the exact bytes) and the current time, and runs these
//! rules in order; the first that fails gives a [`VerifyError`], to be answered with
//! HTTP 400 and [`VerifyError::reason`] as the body.
//!
//! 1. **Headers**: `SignatureCertChainUrl` and `Signature-256`, names matched
//!    case-insensitively, each present exactly once and not empty. The legacy SHA-1
//!    `Signature` header is ignored.
//! 2. **Certificate URL** ([`CertUrl::parse`]): normalised (percent-encoding, `.` and
//!    `..` segments), then scheme `https` and host `s3.amazonaws.com` in any letter
//!    case, port 443 if given, path starting with `/echo.api/` (case-sensitive), no
//!    user information, query or fragment. Nothing is downloaded for a refused URL.
//!    The `Signature-256` value is base64-decoded right after this rule, so that a
//!    malformed request never causes a download either.
//! 3. **Certificate chain**: downloaded through a [`ChainFetcher`] (normally
//!    [`HttpsFetcher`]) once per normalised URL, parsed, and kept in a bounded cache
//!    ([`DEFAULT_CACHE_CAPACITY`] URLs, least recently used evicted; new URLs are
//!    accepted). On **every** use, cache hit or not, at the request's time: each
//!    certificate on the path within NotBefore ..= NotAfter, a path from the leaf
//!    through the file's other certificates to a configured trust root (webpki),
//!    and `echo-api.amazon.com` among the leaf's SAN DNS names.
//! 4. **Signature**: RSA PKCS#1 v1.5 with SHA-256, with the leaf's key, over the raw
//!    body bytes.
//! 5. **Timestamp**: the body is parsed as JSON; `request.timestamp` (ISO-8601 with
//!    optional fraction and offset, or epoch milliseconds as a number or a string of
//!    digits) must be within the configured tolerance (at most 150 s) of the clock, in
//!    both directions; an `AlexaSkillEvent.*` request may instead be up to 1 h old.
//! 6. **Skill ID**: `context.System.application.applicationId`, or when that is absent
//!    `session.application.applicationId`, must be in the allowlist.
//!
//! The modules are private; what they define is re-exported here:
//!
//! - `url`: [`CertUrl`], the strict parser of rule 2;
//! - `fetch`: the [`ChainFetcher`] trait and [`HttpsFetcher`] (hyper over tokio-rustls
//!   with *ring*);
//! - `chain`: rules 3 and 4: the parsed chain, its checks on every use, and the cache;
//! - `timestamp`: rule 5's `request.timestamp` parsing, without a date crate;
//! - `config`: [`VerifierConfig`] and loading trust roots from PEM bundles;
//! - `error`: [`VerifyError`], [`ChainError`], [`FetchError`], [`ConfigError`].
//!
//! ```no_run
//! # async fn example(headers: http::HeaderMap, body: Vec<u8>) -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::Arc;
//! use hrc_alexa_verify::{HttpsFetcher, Verifier, VerifierConfig, load_system_trust_roots};
//!
//! let roots = load_system_trust_roots()?;
//! let fetcher = Arc::new(HttpsFetcher::new(&roots)?);
//! let verifier = Verifier::new(VerifierConfig::new(vec!["amzn1.ask.skill.example".into()], roots), fetcher)?;
//! match verifier.verify(&headers, &body, std::time::SystemTime::now()).await {
//!     Ok(verified) => println!("{} for {}", verified.request_type, verified.skill_id),
//!     Err(e) => eprintln!("400: {} ({e})", e.reason()),
//! }
//! # Ok(())
//! # }
//! ```

mod chain;
mod config;
mod error;
mod fetch;
mod timestamp;
mod url;

use std::fmt;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine as _;
use http::{HeaderMap, HeaderName};
use rustls_pki_types::{TrustAnchor, UnixTime};
use serde_json::Value;

pub use crate::chain::{DEFAULT_CACHE_CAPACITY, ECHO_API_DNS_NAME, MAX_CHAIN_CERTS};
pub use crate::config::{
    DEFAULT_TOLERANCE_MS, MAX_TOLERANCE_MS, SKILL_EVENT_TOLERANCE_MS, SYSTEM_BUNDLE_PATHS, VerifierConfig,
    load_system_trust_roots, load_trust_roots_file, load_trust_roots_pem, system_trust_bundle_path,
};
pub use crate::error::{ChainError, ConfigError, FetchError, VerifyError};
pub use crate::fetch::{ChainFetcher, FetchFuture, HttpsFetcher};
pub use crate::url::{CERT_HOST, CERT_PATH_PREFIX, CERT_PORT, CertUrl, CertUrlError, MAX_CERT_URL_LEN};
pub use rustls_pki_types::CertificateDer;

use crate::chain::ChainCache;

/// The certificate chain URL header (matched case-insensitively, as all header names).
pub const CERT_URL_HEADER: HeaderName = HeaderName::from_static("signaturecertchainurl");
/// The SHA-256 signature header (matched case-insensitively).
pub const SIGNATURE_HEADER: HeaderName = HeaderName::from_static("signature-256");
/// Request types with this prefix get the 1 h timestamp allowance.
pub const SKILL_EVENT_PREFIX: &str = "AlexaSkillEvent.";

/// What a request that passed every rule carries.
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq)]
pub struct Verified {
    /// `request.type`, e.g. `IntentRequest`.
    pub request_type: String,
    /// The accepted skill ID.
    pub skill_id: String,
    /// `request.timestamp`, in milliseconds since the Unix epoch.
    pub timestamp_ms: i64,
    /// The normalised certificate chain URL the request was signed under.
    pub cert_url: CertUrl,
    /// The parsed body.
    pub envelope: Value,
}

/// Checks requests against a [`VerifierConfig`]. Share one (`Arc<Verifier>`) between
/// all requests so they share the chain cache.
pub struct Verifier {
    skill_ids: Vec<String>,
    tolerance_ms: i64,
    anchors: Vec<TrustAnchor<'static>>,
    fetcher: Arc<dyn ChainFetcher>,
    cache: ChainCache,
}

impl Verifier {
    /// A verifier for `config` (checked with [`VerifierConfig::validate`]) that
    /// downloads chains through `fetcher`. Trust roots webpki cannot use as anchors are
    /// skipped; none usable is [`ConfigError::NoUsableTrustRoots`].
    pub fn new(config: VerifierConfig, fetcher: Arc<dyn ChainFetcher>) -> Result<Self, ConfigError> {
        Self::with_cache_capacity(config, fetcher, DEFAULT_CACHE_CAPACITY)
    }

    /// [`Verifier::new`] with a cache of `capacity` URLs (at least 1).
    pub fn with_cache_capacity(
        config: VerifierConfig,
        fetcher: Arc<dyn ChainFetcher>,
        capacity: usize,
    ) -> Result<Self, ConfigError> {
        config.validate()?;
        let anchors: Vec<TrustAnchor<'static>> = config
            .trust_roots
            .iter()
            .filter_map(|der| webpki::anchor_from_trusted_cert(der).ok().map(|anchor| anchor.to_owned()))
            .collect();
        if anchors.is_empty() {
            return Err(ConfigError::NoUsableTrustRoots);
        }
        Ok(Self {
            skill_ids: config.skill_ids,
            tolerance_ms: config.tolerance_ms,
            anchors,
            fetcher,
            cache: ChainCache::new(capacity),
        })
    }

    /// Runs rules 1–6 (see the crate documentation) on one request. `body` must be the
    /// exact bytes received; `now` is the time every date check uses.
    pub async fn verify(&self, headers: &HeaderMap, body: &[u8], now: SystemTime) -> Result<Verified, VerifyError> {
        // Rule 1.
        let url_header = single_header(
            headers,
            &CERT_URL_HEADER,
            VerifyError::MissingCertUrlHeader,
            VerifyError::EmptyCertUrlHeader,
            VerifyError::DuplicateCertUrlHeader,
        )?;
        let signature_header = single_header(
            headers,
            &SIGNATURE_HEADER,
            VerifyError::MissingSignatureHeader,
            VerifyError::EmptySignatureHeader,
            VerifyError::DuplicateSignatureHeader,
        )?;
        // Rule 2. A value that is not visible ASCII cannot be a valid URL.
        let url_text = url_header.to_str().map_err(|_| VerifyError::InvalidCertUrl(CertUrlError::BadCharacter))?;
        let cert_url = CertUrl::parse(url_text).map_err(VerifyError::InvalidCertUrl)?;
        let signature = base64::engine::general_purpose::STANDARD
            .decode(signature_header.as_bytes())
            .map_err(|_| VerifyError::SignatureNotBase64)?;
        // Rules 3 and 4.
        let chain = self.cache.get(&cert_url, self.fetcher.as_ref()).await?;
        let cert_time = UnixTime::since_unix_epoch(now.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO));
        chain.verify(&self.anchors, cert_time, body, &signature)?;
        // Rule 5.
        let envelope: Value = serde_json::from_slice(body).map_err(|_| VerifyError::BodyNotJson)?;
        if !envelope.is_object() {
            return Err(VerifyError::BodyNotJson);
        }
        let request = envelope.get("request");
        let request_type =
            request.and_then(|r| r.get("type")).and_then(Value::as_str).ok_or(VerifyError::MissingRequestType)?;
        let timestamp_value = request.and_then(|r| r.get("timestamp")).ok_or(VerifyError::MissingTimestamp)?;
        let timestamp_ms = timestamp::timestamp_ms(timestamp_value).ok_or(VerifyError::InvalidTimestamp)?;
        let skew_ms = timestamp::system_time_ms(now).saturating_sub(timestamp_ms);
        let past_limit =
            if request_type.starts_with(SKILL_EVENT_PREFIX) { SKILL_EVENT_TOLERANCE_MS } else { self.tolerance_ms };
        if skew_ms > past_limit || skew_ms < -self.tolerance_ms {
            return Err(VerifyError::TimestampOutOfTolerance { skew_ms });
        }
        // Rule 6.
        let skill_id = skill_id(&envelope).ok_or(VerifyError::MissingSkillId)?;
        if !self.skill_ids.iter().any(|allowed| allowed == skill_id) {
            return Err(VerifyError::SkillIdNotAllowed(skill_id.to_owned()));
        }
        Ok(Verified {
            request_type: request_type.to_owned(),
            skill_id: skill_id.to_owned(),
            timestamp_ms,
            cert_url,
            envelope,
        })
    }
}

impl fmt::Debug for Verifier {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Verifier")
            .field("skill_ids", &self.skill_ids)
            .field("tolerance_ms", &self.tolerance_ms)
            .field("trust_anchors", &self.anchors.len())
            .finish_non_exhaustive()
    }
}

/// The one value of a header, refusing absent, empty and repeated headers.
fn single_header<'h>(
    headers: &'h HeaderMap,
    name: &HeaderName,
    missing: VerifyError,
    empty: VerifyError,
    duplicate: VerifyError,
) -> Result<&'h http::HeaderValue, VerifyError> {
    let mut values = headers.get_all(name).iter();
    let value = values.next().ok_or(missing)?;
    if values.next().is_some() {
        return Err(duplicate);
    }
    if value.as_bytes().iter().all(u8::is_ascii_whitespace) {
        return Err(empty);
    }
    Ok(value)
}

fn skill_id(envelope: &Value) -> Option<&str> {
    let from_context = envelope.pointer("/context/System/application/applicationId").and_then(Value::as_str);
    from_context.or_else(|| envelope.pointer("/session/application/applicationId").and_then(Value::as_str))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn skill_id_prefers_context() {
        let both = json!({
            "context": {"System": {"application": {"applicationId": "from-context"}}},
            "session": {"application": {"applicationId": "from-session"}},
        });
        assert_eq!(skill_id(&both), Some("from-context"));
        let session_only = json!({"session": {"application": {"applicationId": "from-session"}}});
        assert_eq!(skill_id(&session_only), Some("from-session"));
        let not_a_string = json!({
            "context": {"System": {"application": {"applicationId": 5}}},
            "session": {"application": {"applicationId": "from-session"}},
        });
        assert_eq!(skill_id(&not_a_string), Some("from-session"));
        assert_eq!(skill_id(&json!({"request": {}})), None);
    }

    #[test]
    fn header_rules() {
        let mut headers = HeaderMap::new();
        let get = |h: &HeaderMap| {
            single_header(
                h,
                &SIGNATURE_HEADER,
                VerifyError::MissingSignatureHeader,
                VerifyError::EmptySignatureHeader,
                VerifyError::DuplicateSignatureHeader,
            )
            .map(|v| v.as_bytes().to_vec())
        };
        assert_eq!(get(&headers), Err(VerifyError::MissingSignatureHeader));
        headers.insert("Signature-256", http::HeaderValue::from_static(""));
        assert_eq!(get(&headers), Err(VerifyError::EmptySignatureHeader));
        headers.insert("SIGNATURE-256", http::HeaderValue::from_static("abc"));
        assert_eq!(get(&headers), Ok(b"abc".to_vec()));
        headers.append("signature-256", http::HeaderValue::from_static("def"));
        assert_eq!(get(&headers), Err(VerifyError::DuplicateSignatureHeader));
    }

    #[test]
    fn reasons_are_distinct() {
        let errors = [
            VerifyError::MissingCertUrlHeader,
            VerifyError::EmptyCertUrlHeader,
            VerifyError::DuplicateCertUrlHeader,
            VerifyError::MissingSignatureHeader,
            VerifyError::EmptySignatureHeader,
            VerifyError::DuplicateSignatureHeader,
            VerifyError::InvalidCertUrl(CertUrlError::WrongHost),
            VerifyError::SignatureNotBase64,
            VerifyError::FetchFailed(FetchError::Timeout),
            VerifyError::InvalidCertChain(ChainError::NoCertificate),
            VerifyError::CertExpired,
            VerifyError::CertNotYetValid,
            VerifyError::UntrustedCertChain,
            VerifyError::CertChainRejected(webpki::Error::CaUsedAsEndEntity),
            VerifyError::WrongCertSubject,
            VerifyError::BadSignature,
            VerifyError::BodyNotJson,
            VerifyError::MissingRequestType,
            VerifyError::MissingTimestamp,
            VerifyError::InvalidTimestamp,
            VerifyError::TimestampOutOfTolerance { skew_ms: 0 },
            VerifyError::MissingSkillId,
            VerifyError::SkillIdNotAllowed(String::new()),
        ];
        let mut reasons: Vec<&str> = errors.iter().map(VerifyError::reason).collect();
        assert!(reasons.iter().all(|r| !r.is_empty() && r.len() < 80));
        reasons.sort_unstable();
        reasons.dedup();
        assert_eq!(reasons.len(), errors.len());
        assert_eq!(
            VerifyError::TimestampOutOfTolerance { skew_ms: -151_000 }.to_string(),
            "request timestamp out of tolerance: now - timestamp = -151000 ms"
        );
    }

    #[test]
    fn verifier_is_send_and_sync() {
        fn assert_send_sync<T: Send + Sync>() {}
        assert_send_sync::<Verifier>();
        assert_send_sync::<HttpsFetcher>();
    }
}
