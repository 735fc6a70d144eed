//! [`VerifierConfig`] and loading trust roots from PEM bundles.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use rustls_pki_types::CertificateDer;
use rustls_pki_types::pem::PemObject;

use crate::error::ConfigError;

/// Default timestamp tolerance: 150 s, the most Amazon certifies.
pub const DEFAULT_TOLERANCE_MS: i64 = 150_000;
/// Largest timestamp tolerance [`VerifierConfig::validate`] accepts: 150 s. "Web services
/// that allow a longer tolerance cannot be published to Amazon customers."
pub const MAX_TOLERANCE_MS: i64 = 150_000;
/// How old the timestamp of an `AlexaSkillEvent.*` request may be: 1 h (fixed).
pub const SKILL_EVENT_TOLERANCE_MS: i64 = 3_600_000;

/// Where [`system_trust_bundle_path`] looks, in order, when `SSL_CERT_FILE` is not set:
/// the usual Linux CA bundle files.
pub const SYSTEM_BUNDLE_PATHS: &[&str] = &[
    "/etc/ssl/certs/ca-certificates.crt",
    "/etc/pki/tls/certs/ca-bundle.crt",
    "/etc/pki/ca-trust/extracted/pem/tls-ca-bundle.pem",
    "/etc/ssl/ca-bundle.pem",
    "/etc/pki/tls/cacert.pem",
    "/etc/ssl/cert.pem",
];

/// What a [`Verifier`](crate::Verifier) checks against. Every rule is always on; an
/// endpoint that does not want verification simply does not call the verifier.
#[derive(Clone, Debug)]
pub struct VerifierConfig {
    /// The skill IDs (`amzn1.ask.skill.…`) accepted; must not be empty.
    pub skill_ids: Vec<String>,
    /// How far `request.timestamp` may be from the verifier's clock, in milliseconds,
    /// in both directions. 1 ..= [`MAX_TOLERANCE_MS`]; [`DEFAULT_TOLERANCE_MS`] by
    /// default. `AlexaSkillEvent.*` requests may be up to [`SKILL_EVENT_TOLERANCE_MS`]
    /// old instead (their future limit stays this one).
    pub tolerance_ms: i64,
    /// The roots a certificate chain must lead to (Amazon's chains lead to "Amazon Root
    /// CA 1" and, cross-signed, to Starfield roots; a system bundle has both).
    pub trust_roots: Vec<CertificateDer<'static>>,
}

impl VerifierConfig {
    /// A configuration with the default tolerance.
    pub fn new(skill_ids: Vec<String>, trust_roots: Vec<CertificateDer<'static>>) -> Self {
        Self { skill_ids, tolerance_ms: DEFAULT_TOLERANCE_MS, trust_roots }
    }

    /// Checks the configuration: a non-empty allowlist without empty IDs, a tolerance in
    /// 1 ..= [`MAX_TOLERANCE_MS`] (a larger one is refused, not clamped), and at least
    /// one trust root. Whether each root is a usable trust anchor is checked by
    /// [`Verifier::new`](crate::Verifier::new).
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.skill_ids.is_empty() {
            return Err(ConfigError::NoSkillIds);
        }
        if self.skill_ids.iter().any(String::is_empty) {
            return Err(ConfigError::EmptySkillId);
        }
        if self.tolerance_ms <= 0 {
            return Err(ConfigError::ToleranceNotPositive { tolerance_ms: self.tolerance_ms });
        }
        if self.tolerance_ms > MAX_TOLERANCE_MS {
            return Err(ConfigError::ToleranceTooLarge { tolerance_ms: self.tolerance_ms });
        }
        if self.trust_roots.is_empty() {
            return Err(ConfigError::NoTrustRoots);
        }
        Ok(())
    }
}

/// Reads every `CERTIFICATE` block of a PEM bundle (other blocks are skipped). A bundle
/// with a malformed block or without any certificate is an error.
pub fn load_trust_roots_pem(bytes: &[u8]) -> Result<Vec<CertificateDer<'static>>, ConfigError> {
    let certs = CertificateDer::pem_slice_iter(bytes)
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| ConfigError::Pem(Arc::new(e)))?;
    if certs.is_empty() {
        return Err(ConfigError::NoCertificatesInPem);
    }
    Ok(certs)
}

/// [`load_trust_roots_pem`] on a file's contents.
pub fn load_trust_roots_file(path: &Path) -> Result<Vec<CertificateDer<'static>>, ConfigError> {
    let bytes = std::fs::read(path).map_err(|e| ConfigError::Io { path: path.to_path_buf(), source: Arc::new(e) })?;
    load_trust_roots_pem(&bytes)
}

/// The system CA bundle: the file named by `SSL_CERT_FILE` if that is set and not
/// empty (used as given, even if it does not exist, so a typo is an error rather than a
/// silent fallback), else the first of [`SYSTEM_BUNDLE_PATHS`] that exists.
pub fn system_trust_bundle_path() -> Result<PathBuf, ConfigError> {
    pick_bundle(std::env::var_os("SSL_CERT_FILE"), |path| path.is_file())
}

/// [`load_trust_roots_file`] on [`system_trust_bundle_path`].
pub fn load_system_trust_roots() -> Result<Vec<CertificateDer<'static>>, ConfigError> {
    load_trust_roots_file(&system_trust_bundle_path()?)
}

fn pick_bundle(env: Option<OsString>, exists: impl Fn(&Path) -> bool) -> Result<PathBuf, ConfigError> {
    if let Some(file) = env.filter(|value| !value.is_empty()) {
        return Ok(PathBuf::from(file));
    }
    SYSTEM_BUNDLE_PATHS
        .iter()
        .map(Path::new)
        .find(|path| exists(path))
        .map(Path::to_path_buf)
        .ok_or(ConfigError::NoSystemBundle)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustls_pki_types::pem;

    fn config() -> VerifierConfig {
        VerifierConfig::new(vec!["amzn1.ask.skill.test".into()], vec![CertificateDer::from(vec![0x30, 0x00])])
    }

    #[test]
    fn default_config_is_valid() {
        let cfg = config();
        assert_eq!(cfg.tolerance_ms, DEFAULT_TOLERANCE_MS);
        assert_eq!(cfg.validate(), Ok(()));
    }

    #[test]
    fn empty_allowlist_is_refused() {
        let mut cfg = config();
        cfg.skill_ids.clear();
        assert_eq!(cfg.validate(), Err(ConfigError::NoSkillIds));
        cfg.skill_ids.push(String::new());
        assert_eq!(cfg.validate(), Err(ConfigError::EmptySkillId));
    }

    #[test]
    fn tolerance_is_capped_not_clamped() {
        let mut cfg = config();
        cfg.tolerance_ms = MAX_TOLERANCE_MS;
        assert_eq!(cfg.validate(), Ok(()));
        cfg.tolerance_ms = 30_000;
        assert_eq!(cfg.validate(), Ok(()));
        cfg.tolerance_ms = MAX_TOLERANCE_MS + 1;
        assert_eq!(cfg.validate(), Err(ConfigError::ToleranceTooLarge { tolerance_ms: 150_001 }));
        cfg.tolerance_ms = 0;
        assert_eq!(cfg.validate(), Err(ConfigError::ToleranceNotPositive { tolerance_ms: 0 }));
        cfg.tolerance_ms = -1;
        assert_eq!(cfg.validate(), Err(ConfigError::ToleranceNotPositive { tolerance_ms: -1 }));
    }

    #[test]
    fn no_roots_is_refused() {
        let mut cfg = config();
        cfg.trust_roots.clear();
        assert_eq!(cfg.validate(), Err(ConfigError::NoTrustRoots));
    }

    #[test]
    fn pem_without_certificates_is_refused() {
        assert_eq!(load_trust_roots_pem(b""), Err(ConfigError::NoCertificatesInPem));
        assert_eq!(load_trust_roots_pem(b"just text\n"), Err(ConfigError::NoCertificatesInPem));
        let key_only = b"-----BEGIN PRIVATE KEY-----\nAAAA\n-----END PRIVATE KEY-----\n";
        assert_eq!(load_trust_roots_pem(key_only), Err(ConfigError::NoCertificatesInPem));
        let broken = b"-----BEGIN CERTIFICATE-----\n!!!!\n-----END CERTIFICATE-----\n";
        assert!(matches!(load_trust_roots_pem(broken), Err(ConfigError::Pem(_))));
        let unterminated = b"-----BEGIN CERTIFICATE-----\nMAA=\n";
        let e = load_trust_roots_pem(unterminated).expect_err("unterminated");
        assert!(matches!(e, ConfigError::Pem(_)), "{e:?}");
        assert!(std::error::Error::source(&e).is_some_and(|s| s.downcast_ref::<pem::Error>().is_some()), "{e:?}");
    }

    #[test]
    fn pem_blocks_are_read_in_order() {
        let pem = b"junk\n-----BEGIN CERTIFICATE-----\nMAA=\n-----END CERTIFICATE-----\n\
                    -----BEGIN CERTIFICATE-----\nMAEA\n-----END CERTIFICATE-----\n";
        let certs = load_trust_roots_pem(pem).unwrap();
        assert_eq!(certs.len(), 2);
        assert_eq!(certs[0].as_ref(), &[0x30, 0x00]);
        assert_eq!(certs[1].as_ref(), &[0x30, 0x01, 0x00]);
    }

    #[test]
    fn missing_file_is_an_io_error() {
        let path = Path::new("no-such-dir-hrc-alexa-verify/bundle.pem");
        let e = load_trust_roots_file(path).expect_err("no such file");
        assert!(
            matches!(&e, ConfigError::Io { path: p, source } if p == path && source.kind() == std::io::ErrorKind::NotFound)
        );
        let source = std::error::Error::source(&e).expect("the OS error is the source");
        assert!(source.downcast_ref::<std::io::Error>().is_some(), "{source:?}");
        assert!(e.to_string().starts_with("cannot read no-such-dir-hrc-alexa-verify/bundle.pem: "), "{e}");
    }

    #[test]
    fn bundle_choice() {
        let env = Some(OsString::from("custom/bundle.pem"));
        assert_eq!(pick_bundle(env, |_| false), Ok(PathBuf::from("custom/bundle.pem")));
        assert_eq!(pick_bundle(Some(OsString::new()), |_| false), Err(ConfigError::NoSystemBundle));
        assert_eq!(pick_bundle(None, |_| false), Err(ConfigError::NoSystemBundle));
        assert_eq!(pick_bundle(None, |_| true), Ok(PathBuf::from(SYSTEM_BUNDLE_PATHS[0])));
        let second = Path::new(SYSTEM_BUNDLE_PATHS[1]);
        assert_eq!(pick_bundle(None, |p| p == second), Ok(second.to_path_buf()));
    }
}
