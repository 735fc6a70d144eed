//! A local stand-in for Alexa's request signing, so that scripted runs and tests go
//! through every verification rule: a throw-away root CA and a leaf certificate for
//! `echo-api.amazon.com`, both RSA-2048 and made in-process (keys by the `rsa` crate,
//! certificates by `rcgen`), a PKCS#1 v1.5 SHA-256 signature of each body (ring), and a
//! verifier that trusts only that root and fetches the chain from memory.
//!
//! A signer's directory holds `root.pem`, `leaf.pem`, the leaf's key as PKCS#8 (`leaf.pk8`,
//! DER; `leaf.key`, PEM; both readable by the owner only) and `skill_id`. The root's key
//! is never written: nothing else can be issued under that root.
//!
//! Nothing here weakens the endpoint: a verifier built by [`LocalSigner::verifier`]
//! accepts only requests signed by this one signer.

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine;
use hrc_alexa_verify::{
    CertUrl, CertUrlError, ChainFetcher, ConfigError, FetchError, FetchFuture, Verifier, VerifierConfig,
};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose,
};
use ring::rand::SecureRandom as _;
use rsa::pkcs8::EncodePrivateKey as _;
use rustls_pki_types::PrivatePkcs8KeyDer;

/// The chain URL the local signer announces (it passes the URL rules).
pub const LOCAL_CERT_URL: &str = "https://s3.amazonaws.com/echo.api/hrc-local-signer.pem";

/// The DNS name in the leaf's SAN, the one Alexa's signing certificate carries.
const LEAF_DNS_NAME: &str = "echo-api.amazon.com";
/// The modulus of both keys, as in Amazon's chain.
const RSA_BITS: usize = 2048;
/// How long the root and the leaf are valid from the moment they are made.
const VALIDITY: Duration = Duration::from_secs(30 * 86_400);

/// Why a local signer (or a [`StaticFetcher`]) cannot be made, loaded or used.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SignerError {
    /// A file or directory of the signer cannot be written or read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The clock is before 1970, so no validity period can be written.
    #[error("the system clock is before 1970: {source}")]
    Clock {
        /// How far before.
        #[source]
        source: std::time::SystemTimeError,
    },
    /// An RSA key could not be generated.
    #[error("generating the {which} RSA key: {source}")]
    KeyGeneration {
        /// Whose key (`root` or `leaf`).
        which: &'static str,
        /// The `rsa` crate's error.
        #[source]
        source: rsa::Error,
    },
    /// A generated key could not be encoded as PKCS#8.
    #[error("encoding the {which} RSA key as PKCS#8: {source}")]
    KeyEncoding {
        /// Whose key (`root` or `leaf`).
        which: &'static str,
        /// The encoder's error.
        #[source]
        source: rsa::pkcs8::Error,
    },
    /// A certificate could not be made (or a key not taken for one).
    #[error("making the {which} certificate: {source}")]
    Certificate {
        /// Which certificate (`root` or `leaf`).
        which: &'static str,
        /// rcgen's error.
        #[source]
        source: rcgen::Error,
    },
    /// The leaf key file is not an RSA key in PKCS#8 that ring can sign with.
    #[error("{}: not a usable RSA PKCS#8 key: {source}", path.display())]
    BadKey {
        /// The key file.
        path: PathBuf,
        /// ring's reason.
        #[source]
        source: ring::error::KeyRejected,
    },
    /// The skill id file is not UTF-8.
    #[error("{}: not UTF-8: {source}", path.display())]
    SkillIdNotUtf8 {
        /// The skill id file.
        path: PathBuf,
        /// The decoding error.
        #[source]
        source: std::string::FromUtf8Error,
    },
    /// ring could not sign a body.
    #[error("signing the body failed: {source}")]
    Sign {
        /// ring's (deliberately uninformative) error.
        #[source]
        source: ring::error::Unspecified,
    },
    /// A chain URL does not pass the URL rules.
    #[error("{url}: {source}")]
    ChainUrl {
        /// The URL as given.
        url: String,
        /// The rule it breaks.
        #[source]
        source: CertUrlError,
    },
    /// The signer's root cannot be a trust root.
    #[error("the signer's root: {source}")]
    Root {
        /// Why not.
        #[source]
        source: ConfigError,
    },
    /// The verifier refuses its configuration.
    #[error("the local verifier: {source}")]
    Verifier {
        /// Why.
        #[source]
        source: ConfigError,
    },
}

/// Serves fixed chains by URL.
#[derive(Debug, Clone, Default)]
pub struct StaticFetcher {
    chains: HashMap<String, Vec<u8>>,
}

impl StaticFetcher {
    /// Serves `pem` at `url` (normalised); [`SignerError::ChainUrl`] if `url` breaks
    /// the URL rules.
    pub fn with(mut self, url: &str, pem: Vec<u8>) -> Result<StaticFetcher, SignerError> {
        let u = CertUrl::parse(url).map_err(|source| SignerError::ChainUrl { url: url.to_owned(), source })?;
        self.chains.insert(u.as_str().to_owned(), pem);
        Ok(self)
    }
}

impl ChainFetcher for StaticFetcher {
    fn fetch<'a>(&'a self, url: &'a CertUrl) -> FetchFuture<'a> {
        let found = self.chains.get(url.as_str()).cloned();
        Box::pin(async move { found.ok_or(FetchError::Status(404)) })
    }
}

/// Signs request bodies the way Alexa does, under a local root.
pub struct LocalSigner {
    key: ring::signature::RsaKeyPair,
    chain_pem: Vec<u8>,
    root_pem: Vec<u8>,
    skill_id: String,
}

impl std::fmt::Debug for LocalSigner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LocalSigner").field("skill_id", &self.skill_id).finish_non_exhaustive()
    }
}

/// ring's system random source, as the RNG that the `rsa` crate's key generation takes.
struct SystemRng(ring::rand::SystemRandom);

impl rsa::rand_core::TryRng for SystemRng {
    type Error = ring::error::Unspecified;

    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        let mut bytes = [0; 4];
        self.0.fill(&mut bytes)?;
        Ok(u32::from_le_bytes(bytes))
    }

    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        let mut bytes = [0; 8];
        self.0.fill(&mut bytes)?;
        Ok(u64::from_le_bytes(bytes))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        self.0.fill(dst)
    }
}

impl rsa::rand_core::TryCryptoRng for SystemRng {}

/// A fresh RSA key (public exponent 65537) for PKCS#1 v1.5 SHA-256 signatures.
fn rsa_key(which: &'static str) -> Result<KeyPair, SignerError> {
    let key = rsa::PrivateKey::new(&mut SystemRng(ring::rand::SystemRandom::new()), RSA_BITS)
        .map_err(|source| SignerError::KeyGeneration { which, source })?;
    let pkcs8 = key.to_pkcs8_der().map_err(|source| SignerError::KeyEncoding { which, source })?;
    KeyPair::from_pkcs8_der_and_sign_algo(&PrivatePkcs8KeyDer::from(pkcs8.as_bytes()), &rcgen::PKCS_RSA_SHA256)
        .map_err(|source| SignerError::Certificate { which, source })
}

/// Certificate parameters with subject `CN=cn`, valid from `not_before` for [`VALIDITY`].
fn params(cn: &str, not_before: Duration) -> CertificateParams {
    let mut params = CertificateParams::default();
    params.distinguished_name = DistinguishedName::new();
    params.distinguished_name.push(DnType::CommonName, cn);
    let epoch = rcgen::date_time_ymd(1970, 1, 1);
    params.not_before = epoch + not_before;
    params.not_after = epoch + not_before + VALIDITY;
    params
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), SignerError> {
    let path = dir.join(name);
    std::fs::write(&path, bytes).map_err(|source| SignerError::Io { path, source })
}

/// Writes a private key file readable by its owner only (where the platform has modes).
fn write_private(dir: &Path, name: &str, bytes: &[u8]) -> Result<(), SignerError> {
    let path = dir.join(name);
    let mut options = std::fs::OpenOptions::new();
    options.write(true).create(true).truncate(true);
    #[cfg(unix)]
    std::os::unix::fs::OpenOptionsExt::mode(&mut options, 0o600);
    let written = options.open(&path).and_then(|mut f| f.write_all(bytes));
    written.map_err(|source| SignerError::Io { path, source })
}

fn read(dir: &Path, name: &str) -> Result<Vec<u8>, SignerError> {
    let path = dir.join(name);
    std::fs::read(&path).map_err(|source| SignerError::Io { path, source })
}

impl LocalSigner {
    /// Makes a root (`CN=hrc local skill root`, a CA) and a leaf for it with SAN
    /// `echo-api.amazon.com` (digital signature, server auth), both RSA-2048 and valid
    /// for 30 days from now, writes them and the leaf's key into `dir` (created if
    /// need be), and loads the signer from there.
    pub fn generate(dir: &Path, skill_id: &str) -> Result<LocalSigner, SignerError> {
        std::fs::create_dir_all(dir).map_err(|source| SignerError::Io { path: dir.to_owned(), source })?;
        // Whole seconds: the certificates cannot say more, and NotBefore must not be
        // after the moment the first request is signed.
        let now = SystemTime::now().duration_since(UNIX_EPOCH).map_err(|source| SignerError::Clock { source })?;
        let now = Duration::from_secs(now.as_secs());

        let root_key = rsa_key("root")?;
        let mut root = params("hrc local skill root", now);
        root.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
        root.key_usages = vec![KeyUsagePurpose::KeyCertSign, KeyUsagePurpose::CrlSign];
        let root_cert =
            root.self_signed(&root_key).map_err(|source| SignerError::Certificate { which: "root", source })?;

        let leaf_key = rsa_key("leaf")?;
        let mut leaf = params(LEAF_DNS_NAME, now);
        leaf.subject_alt_names = vec![rcgen::SanType::DnsName(
            LEAF_DNS_NAME.try_into().map_err(|source| SignerError::Certificate { which: "leaf", source })?,
        )];
        leaf.is_ca = IsCa::ExplicitNoCa;
        leaf.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        leaf.extended_key_usages = vec![ExtendedKeyUsagePurpose::ServerAuth];
        leaf.use_authority_key_identifier_extension = true;
        let leaf_cert = leaf
            .signed_by(&leaf_key, &Issuer::new(root, root_key))
            .map_err(|source| SignerError::Certificate { which: "leaf", source })?;

        write(dir, "root.pem", root_cert.pem().as_bytes())?;
        write(dir, "leaf.pem", leaf_cert.pem().as_bytes())?;
        write_private(dir, "leaf.pk8", leaf_key.serialized_der())?;
        write_private(dir, "leaf.key", leaf_key.serialize_pem().as_bytes())?;
        write(dir, SKILL_ID_FILE, skill_id.as_bytes())?;
        LocalSigner::load(dir)
    }

    /// The signer [`LocalSigner::generate`] left in `dir`.
    pub fn load(dir: &Path) -> Result<LocalSigner, SignerError> {
        let pk8 = read(dir, "leaf.pk8")?;
        let key = ring::signature::RsaKeyPair::from_pkcs8(&pk8)
            .map_err(|source| SignerError::BadKey { path: dir.join("leaf.pk8"), source })?;
        let (chain_pem, root_pem, skill_id) = public_parts(dir)?;
        Ok(LocalSigner { key, chain_pem, root_pem, skill_id })
    }

    /// The skill id its requests carry.
    pub fn skill_id(&self) -> &str {
        &self.skill_id
    }

    /// The chain (leaf, root) as PEM.
    pub fn chain_pem(&self) -> &[u8] {
        &self.chain_pem
    }

    /// The root as PEM.
    pub fn root_pem(&self) -> &[u8] {
        &self.root_pem
    }

    /// The base64 `Signature-256` of `body`.
    pub fn sign(&self, body: &[u8]) -> Result<String, SignerError> {
        let mut sig = vec![0; self.key.public().modulus_len()];
        self.key
            .sign(&ring::signature::RSA_PKCS1_SHA256, &ring::rand::SystemRandom::new(), body, &mut sig)
            .map_err(|source| SignerError::Sign { source })?;
        Ok(base64::engine::general_purpose::STANDARD.encode(sig))
    }

    /// The two headers Alexa sends with a signed body.
    pub fn headers(&self, body: &[u8]) -> Result<Vec<(&'static str, String)>, SignerError> {
        Ok(vec![("SignatureCertChainUrl", LOCAL_CERT_URL.to_owned()), ("Signature-256", self.sign(body)?)])
    }

    /// A verifier that trusts only this signer's root and allows its skill id.
    pub fn verifier(&self) -> Result<Verifier, SignerError> {
        local_verifier(&self.chain_pem, &self.root_pem, &self.skill_id)
    }
}

/// The file of a signer's directory that holds its skill id.
const SKILL_ID_FILE: &str = "skill_id";

/// The public parts of the signer in `dir`: its chain (leaf, root), its root and the
/// skill id its requests carry.
fn public_parts(dir: &Path) -> Result<(Vec<u8>, Vec<u8>, String), SignerError> {
    let root_pem = read(dir, "root.pem")?;
    let mut chain_pem = read(dir, "leaf.pem")?;
    chain_pem.extend(&root_pem);
    let skill_id = String::from_utf8(read(dir, SKILL_ID_FILE)?)
        .map_err(|source| SignerError::SkillIdNotUtf8 { path: dir.join(SKILL_ID_FILE), source })?;
    Ok((chain_pem, root_pem, skill_id.trim().to_owned()))
}

/// A verifier that trusts only the signer whose public parts are in `dir` (made by
/// [`LocalSigner::generate`]; the private key is not read), for an endpoint that a
/// scripted operator in another process talks to.
pub fn verifier_for_dir(dir: &Path) -> Result<Verifier, SignerError> {
    let (chain_pem, root_pem, skill_id) = public_parts(dir)?;
    local_verifier(&chain_pem, &root_pem, &skill_id)
}

fn local_verifier(chain_pem: &[u8], root_pem: &[u8], skill_id: &str) -> Result<Verifier, SignerError> {
    let roots = hrc_alexa_verify::load_trust_roots_pem(root_pem).map_err(|source| SignerError::Root { source })?;
    let config = VerifierConfig::new(vec![skill_id.to_owned()], roots);
    let fetcher = StaticFetcher::default().with(LOCAL_CERT_URL, chain_pem.to_vec())?;
    Verifier::new(config, Arc::new(fetcher)).map_err(|source| SignerError::Verifier { source })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "a failure here is a test failure")]

    use super::*;

    fn temp_dir(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("hrc-signer-{name}-{}", std::process::id()))
    }

    #[test]
    fn a_generated_signer_is_trusted_by_its_directory_and_by_no_other_root() {
        let dir = temp_dir("generate");
        let signer = LocalSigner::generate(&dir, "amzn1.ask.skill.unit\n").unwrap();
        assert_eq!(signer.skill_id(), "amzn1.ask.skill.unit");
        #[cfg(unix)]
        for key in ["leaf.pk8", "leaf.key"] {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(dir.join(key)).unwrap().permissions().mode();
            assert_eq!(mode & 0o077, 0, "{key} is readable by others: {mode:o}");
        }
        assert!(!dir.join("root.key").exists(), "the root's key is not kept");
        let loaded = LocalSigner::load(&dir).unwrap();
        let from_dir = verifier_for_dir(&dir).unwrap();
        let other = LocalSigner::generate(&temp_dir("other"), "amzn1.ask.skill.unit").unwrap();
        let now = SystemTime::now();
        let unix_s = i64::try_from(now.duration_since(UNIX_EPOCH).unwrap().as_secs()).unwrap();
        let body = crate::alexa::request_envelope(
            "amzn1.ask.skill.unit",
            "amzn1.echo-api.session.unit",
            "amzn1.echo-api.request.unit",
            &crate::alexa::iso8601(unix_s),
            None,
        )
        .to_string()
        .into_bytes();
        let headers = |s: &LocalSigner| {
            let mut map = http::HeaderMap::new();
            for (name, value) in s.headers(&body).unwrap() {
                map.insert(name, value.parse().unwrap());
            }
            map
        };
        let rt = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
        for verifier in [signer.verifier().unwrap(), from_dir] {
            let verified = rt.block_on(verifier.verify(&headers(&loaded), &body, now)).unwrap();
            assert_eq!(verified.skill_id, "amzn1.ask.skill.unit");
            // Another signer's signature under this signer's chain URL is refused.
            assert!(rt.block_on(verifier.verify(&headers(&other), &body, now)).is_err());
        }
        let _ = std::fs::remove_dir_all(&dir);
        let _ = std::fs::remove_dir_all(temp_dir("other"));
    }

    #[test]
    fn a_missing_directory_names_the_file() {
        let dir = temp_dir("missing").join("nothing-here");
        let error = LocalSigner::load(&dir).unwrap_err();
        assert!(matches!(&error, SignerError::Io { path, .. } if *path == dir.join("leaf.pk8")), "{error:?}");
        assert!(std::error::Error::source(&error).is_some());
        let error = StaticFetcher::default().with("http://s3.amazonaws.com/echo.api/x.pem", Vec::new()).unwrap_err();
        assert!(matches!(error, SignerError::ChainUrl { source: CertUrlError::SchemeNotHttps, .. }), "{error:?}");
    }
}
