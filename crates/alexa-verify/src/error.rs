//! Error types: [`VerifyError`] for a refused request (with [`ChainError`] for a
//! downloaded chain that does not parse), [`FetchError`] for a failed chain download,
//! [`ConfigError`] for a configuration that cannot be used.
//!
//! An error from a library below (the OS, hyper, rustls, webpki, the PEM parser) is kept
//! as the [`source`](std::error::Error::source) of the variant that wraps it, and its
//! text is also part of that variant's [`Display`](fmt::Display). Those kept behind an
//! [`Arc`] (they are not `Clone` themselves) compare equal when they say the same thing.

use std::error::Error as StdError;
use std::fmt;
use std::io;
use std::path::PathBuf;
use std::sync::Arc;

use rustls_pki_types::pem;
use tokio_rustls::rustls;

use crate::url::CertUrlError;

/// Whether two errors from below say the same thing (for the hand-written `PartialEq`s).
fn same(a: &dyn StdError, b: &dyn StdError) -> bool {
    a.to_string() == b.to_string()
}

/// Whether two OS errors are of the same kind and say the same thing.
fn same_io(a: &io::Error, b: &io::Error) -> bool {
    a.kind() == b.kind() && same(a, b)
}

/// Why a request was refused. Every variant means "answer HTTP 400"; [`reason`]
/// gives a short text for that answer's body, and [`Display`](fmt::Display) a longer
/// one for the log (it may quote what the request sent, so do not echo it to the
/// caller).
///
/// [`reason`]: VerifyError::reason
#[non_exhaustive]
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum VerifyError {
    /// No `SignatureCertChainUrl` header.
    MissingCertUrlHeader,
    /// The `SignatureCertChainUrl` header is empty.
    EmptyCertUrlHeader,
    /// More than one `SignatureCertChainUrl` header.
    DuplicateCertUrlHeader,
    /// No `Signature-256` header.
    MissingSignatureHeader,
    /// The `Signature-256` header is empty.
    EmptySignatureHeader,
    /// More than one `Signature-256` header.
    DuplicateSignatureHeader,
    /// The `SignatureCertChainUrl` failed a URL rule; nothing was downloaded.
    InvalidCertUrl(CertUrlError),
    /// `Signature-256` is not standard, padded base64.
    SignatureNotBase64,
    /// The certificate chain could not be downloaded.
    FetchFailed(FetchError),
    /// The downloaded bytes are not a PEM certificate chain webpki can parse
    /// (no certificate, bad PEM or DER, too many certificates).
    InvalidCertChain(ChainError),
    /// A certificate of the chain (the leaf or one on the path to the root) is past its
    /// NotAfter at the request's time.
    CertExpired,
    /// A certificate of the chain is before its NotBefore at the request's time.
    CertNotYetValid,
    /// The chain does not lead to a configured trust root (unknown issuer, or an
    /// intermediate missing).
    UntrustedCertChain,
    /// The chain failed another path check (key usage, basic constraints, signature
    /// algorithm, ...); webpki's error.
    CertChainRejected(webpki::Error),
    /// `echo-api.amazon.com` is not among the leaf's SAN DNS names.
    WrongCertSubject,
    /// The RSA PKCS#1 v1.5 SHA-256 signature does not verify over the body with the
    /// leaf's key.
    BadSignature,
    /// The body is not a JSON object.
    BodyNotJson,
    /// `request.type` is missing or not a string.
    MissingRequestType,
    /// `request.timestamp` is missing.
    MissingTimestamp,
    /// `request.timestamp` is neither ISO-8601 nor epoch milliseconds.
    InvalidTimestamp,
    /// `request.timestamp` is too far from the verifier's clock. `skew_ms` is
    /// now − timestamp: positive for a request from the past, negative for one from the
    /// future.
    TimestampOutOfTolerance {
        /// now − timestamp, in milliseconds.
        skew_ms: i64,
    },
    /// Neither `context.System.application.applicationId` nor
    /// `session.application.applicationId` is a string.
    MissingSkillId,
    /// The skill ID is not in the allowlist.
    SkillIdNotAllowed(String),
}

impl VerifyError {
    /// A short reason for the HTTP 400 body. It quotes nothing from the request.
    pub fn reason(&self) -> &'static str {
        match self {
            Self::MissingCertUrlHeader => "missing SignatureCertChainUrl header",
            Self::EmptyCertUrlHeader => "empty SignatureCertChainUrl header",
            Self::DuplicateCertUrlHeader => "more than one SignatureCertChainUrl header",
            Self::MissingSignatureHeader => "missing Signature-256 header",
            Self::EmptySignatureHeader => "empty Signature-256 header",
            Self::DuplicateSignatureHeader => "more than one Signature-256 header",
            Self::InvalidCertUrl(_) => "invalid signature certificate URL",
            Self::SignatureNotBase64 => "signature is not base64",
            Self::FetchFailed(_) => "could not download the signing certificate",
            Self::InvalidCertChain(_) => "signing certificate chain is malformed",
            Self::CertExpired => "signing certificate has expired",
            Self::CertNotYetValid => "signing certificate is not yet valid",
            Self::UntrustedCertChain => "signing certificate is not trusted",
            Self::CertChainRejected(_) => "signing certificate chain is invalid",
            Self::WrongCertSubject => "signing certificate is not for echo-api.amazon.com",
            Self::BadSignature => "request signed with invalid signature",
            Self::BodyNotJson => "request body is not a JSON object",
            Self::MissingRequestType => "request type missing",
            Self::MissingTimestamp => "request timestamp missing",
            Self::InvalidTimestamp => "request timestamp unreadable",
            Self::TimestampOutOfTolerance { .. } => "request timestamp out of tolerance",
            Self::MissingSkillId => "skill ID missing",
            Self::SkillIdNotAllowed(_) => "skill ID not accepted",
        }
    }
}

impl fmt::Display for VerifyError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::InvalidCertUrl(e) => write!(f, "invalid signature certificate URL: {e}"),
            Self::FetchFailed(e) => write!(f, "could not download the signing certificate: {e}"),
            Self::InvalidCertChain(e) => write!(f, "signing certificate chain is malformed: {e}"),
            Self::CertChainRejected(e) => write!(f, "signing certificate chain is invalid: {e}"),
            Self::TimestampOutOfTolerance { skew_ms } => {
                write!(f, "request timestamp out of tolerance: now - timestamp = {skew_ms} ms")
            }
            Self::SkillIdNotAllowed(id) => write!(f, "skill ID not accepted: {id:?}"),
            other => f.write_str(other.reason()),
        }
    }
}

impl std::error::Error for VerifyError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::InvalidCertUrl(e) => Some(e),
            Self::FetchFailed(e) => Some(e),
            Self::InvalidCertChain(e) => Some(e),
            Self::CertChainRejected(e) => Some(e),
            _ => None,
        }
    }
}

/// Why downloaded bytes are not a certificate chain
/// ([`VerifyError::InvalidCertChain`]).
#[non_exhaustive]
#[derive(Clone, Debug)]
pub enum ChainError {
    /// A PEM section is malformed.
    Pem(Arc<pem::Error>),
    /// The file holds no certificate.
    NoCertificate,
    /// The file holds more than [`MAX_CHAIN_CERTS`](crate::MAX_CHAIN_CERTS) certificates.
    TooManyCertificates {
        /// The certificates in the file.
        count: usize,
    },
    /// The first certificate does not parse as an end-entity certificate.
    Leaf(webpki::Error),
}

impl fmt::Display for ChainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Pem(e) => write!(f, "{e}"),
            Self::NoCertificate => f.write_str("no certificate"),
            Self::TooManyCertificates { count } => {
                write!(f, "{count} certificates, at most {} accepted", crate::MAX_CHAIN_CERTS)
            }
            Self::Leaf(e) => write!(f, "leaf: {e}"),
        }
    }
}

impl StdError for ChainError {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        match self {
            Self::Pem(e) => Some(&**e),
            Self::Leaf(e) => Some(e),
            Self::NoCertificate | Self::TooManyCertificates { .. } => None,
        }
    }
}

impl PartialEq for ChainError {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::Pem(a), Self::Pem(b)) => same(&**a, &**b),
            (Self::NoCertificate, Self::NoCertificate) => true,
            (Self::TooManyCertificates { count: a }, Self::TooManyCertificates { count: b }) => a == b,
            (Self::Leaf(a), Self::Leaf(b)) => a == b,
            _ => false,
        }
    }
}

impl Eq for ChainError {}

/// Why a certificate chain download failed. A [`ChainFetcher`](crate::ChainFetcher)
/// of one's own may use any variant; [`FetchError::Other`] fits what none describes.
#[non_exhaustive]
#[derive(Clone, Debug)]
pub enum FetchError {
    /// Name resolution or the TCP connection failed.
    Connect(Arc<io::Error>),
    /// The TLS handshake failed (including an untrusted server certificate: the
    /// [`rustls::Error`] is the I/O error's inner error).
    Tls(Arc<io::Error>),
    /// The connect or the total timeout passed.
    Timeout,
    /// The HTTP exchange failed (hyper's or http's error).
    Http(Arc<dyn StdError + Send + Sync>),
    /// The server answered with a status other than 200.
    Status(u16),
    /// The body is longer than the limit, in bytes.
    TooLarge {
        /// The limit that was exceeded, in bytes.
        limit: usize,
    },
    /// Anything else.
    Other(String),
}

impl fmt::Display for FetchError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Connect(detail) => write!(f, "connection failed: {detail}"),
            Self::Tls(detail) => write!(f, "TLS failed: {detail}"),
            Self::Timeout => f.write_str("timed out"),
            Self::Http(detail) => write!(f, "HTTP failed: {detail}"),
            Self::Status(status) => write!(f, "HTTP status {status}, expected 200"),
            Self::TooLarge { limit } => write!(f, "body larger than {limit} bytes"),
            Self::Other(detail) => f.write_str(detail),
        }
    }
}

impl StdError for FetchError {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        match self {
            Self::Connect(e) | Self::Tls(e) => Some(&**e),
            Self::Http(e) => Some(&**e),
            Self::Timeout | Self::Status(_) | Self::TooLarge { .. } | Self::Other(_) => None,
        }
    }
}

impl PartialEq for FetchError {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::Connect(a), Self::Connect(b)) | (Self::Tls(a), Self::Tls(b)) => same_io(a, b),
            (Self::Timeout, Self::Timeout) => true,
            (Self::Http(a), Self::Http(b)) => same(&**a, &**b),
            (Self::Status(a), Self::Status(b)) => a == b,
            (Self::TooLarge { limit: a }, Self::TooLarge { limit: b }) => a == b,
            (Self::Other(a), Self::Other(b)) => a == b,
            _ => false,
        }
    }
}

impl Eq for FetchError {}

/// Why a configuration or a trust-root bundle cannot be used.
#[non_exhaustive]
#[derive(Clone, Debug)]
pub enum ConfigError {
    /// The skill-ID allowlist is empty.
    NoSkillIds,
    /// The skill-ID allowlist holds an empty string.
    EmptySkillId,
    /// The timestamp tolerance is above [`MAX_TOLERANCE_MS`](crate::MAX_TOLERANCE_MS).
    ToleranceTooLarge {
        /// The configured tolerance, in milliseconds.
        tolerance_ms: i64,
    },
    /// The timestamp tolerance is zero or negative.
    ToleranceNotPositive {
        /// The configured tolerance, in milliseconds.
        tolerance_ms: i64,
    },
    /// No trust roots are configured.
    NoTrustRoots,
    /// None of the configured trust roots can be used as a webpki trust anchor.
    NoUsableTrustRoots,
    /// A PEM bundle is malformed.
    Pem(Arc<pem::Error>),
    /// A PEM bundle holds no certificate.
    NoCertificatesInPem,
    /// A bundle file could not be read.
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: Arc<io::Error>,
    },
    /// `SSL_CERT_FILE` is not set and none of the usual bundle files exists.
    NoSystemBundle,
    /// The TLS client could not be set up.
    Tls(rustls::Error),
}

impl fmt::Display for ConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::NoSkillIds => f.write_str("the skill-ID allowlist is empty"),
            Self::EmptySkillId => f.write_str("the skill-ID allowlist holds an empty ID"),
            Self::ToleranceTooLarge { tolerance_ms } => write!(
                f,
                "timestamp tolerance {tolerance_ms} ms is above {} ms, which Amazon does not certify",
                crate::MAX_TOLERANCE_MS
            ),
            Self::ToleranceNotPositive { tolerance_ms } => {
                write!(f, "timestamp tolerance {tolerance_ms} ms is not positive")
            }
            Self::NoTrustRoots => f.write_str("no trust roots configured"),
            Self::NoUsableTrustRoots => f.write_str("none of the trust roots is a usable trust anchor"),
            Self::Pem(e) => write!(f, "malformed PEM: {e}"),
            Self::NoCertificatesInPem => f.write_str("no certificate in the PEM bundle"),
            Self::Io { path, source } => write!(f, "cannot read {}: {source}", path.display()),
            Self::NoSystemBundle => f.write_str("SSL_CERT_FILE is not set and no system CA bundle was found"),
            Self::Tls(e) => write!(f, "TLS client setup failed: {e}"),
        }
    }
}

impl StdError for ConfigError {
    fn source(&self) -> Option<&(dyn StdError + 'static)> {
        match self {
            Self::Pem(e) => Some(&**e),
            Self::Io { source, .. } => Some(&**source),
            Self::Tls(e) => Some(e),
            _ => None,
        }
    }
}

impl PartialEq for ConfigError {
    fn eq(&self, other: &Self) -> bool {
        match (self, other) {
            (Self::NoSkillIds, Self::NoSkillIds)
            | (Self::EmptySkillId, Self::EmptySkillId)
            | (Self::NoTrustRoots, Self::NoTrustRoots)
            | (Self::NoUsableTrustRoots, Self::NoUsableTrustRoots)
            | (Self::NoCertificatesInPem, Self::NoCertificatesInPem)
            | (Self::NoSystemBundle, Self::NoSystemBundle) => true,
            (Self::ToleranceTooLarge { tolerance_ms: a }, Self::ToleranceTooLarge { tolerance_ms: b })
            | (Self::ToleranceNotPositive { tolerance_ms: a }, Self::ToleranceNotPositive { tolerance_ms: b }) => {
                a == b
            }
            (Self::Pem(a), Self::Pem(b)) => same(&**a, &**b),
            (Self::Io { path: pa, source: a }, Self::Io { path: pb, source: b }) => pa == pb && same_io(a, b),
            (Self::Tls(a), Self::Tls(b)) => same(a, b),
            _ => false,
        }
    }
}

impl Eq for ConfigError {}
