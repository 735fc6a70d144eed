//! Test material made at test time: a test PKI of RSA-2048 keys (the `rsa` crate) and
//! certificates (rcgen) — root, intermediate, leaves and their variants, TLS server
//! certificates — request bodies signed as Alexa signs them (ring), and a fetcher that
//! serves the chain files.

#![allow(dead_code, reason = "each test binary uses a different part of this module")]
#![allow(clippy::unwrap_used, reason = "test support: a failure here is a test failure")]

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine as _;
use hrc_alexa_verify::{
    CertUrl, CertificateDer, ChainFetcher, FetchError, FetchFuture, Verified, Verifier, VerifierConfig, VerifyError,
    load_trust_roots_file,
};
use http::{HeaderMap, HeaderValue};
use rcgen::{
    BasicConstraints, CertificateParams, DistinguishedName, DnType, ExtendedKeyUsagePurpose, IsCa, Issuer, KeyPair,
    KeyUsagePurpose, SerialNumber,
};
use rsa::pkcs8::EncodePrivateKey as _;
use rustls_pki_types::pem::PemObject as _;
use rustls_pki_types::{PrivateKeyDer, PrivatePkcs8KeyDer};
use serde_json::{Value, json};

/// The verifier's clock in these tests: 2026-12-14T06:07:05Z.
pub const NOW_MS: i64 = 1_797_228_425_000;
/// The skill the verifier accepts.
pub const SKILL_ID: &str = "amzn1.ask.skill.00000000-1111-2222-3333-444444444444";

pub fn now() -> SystemTime {
    at_ms(NOW_MS)
}

pub fn at_ms(ms: i64) -> SystemTime {
    UNIX_EPOCH + Duration::from_millis(u64::try_from(ms).unwrap())
}

/// An ISO-8601 UTC timestamp (second resolution) for epoch milliseconds.
pub fn iso(ms: i64) -> String {
    let secs = ms.div_euclid(1000);
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Civil date from days since the epoch (the inverse of days-from-civil), written
    // here independently of the crate's parser.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem / 60 % 60, rem % 60)
}

/// The files of the test PKI, made once per test binary.
pub struct Pki {
    pub dir: PathBuf,
    pub root: CertificateDer<'static>,
}

impl Pki {
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    pub fn read(&self, name: &str) -> Vec<u8> {
        std::fs::read(self.path(name)).unwrap_or_else(|e| panic!("read {name}: {e}"))
    }
}

/// A validity period, NotBefore and NotAfter, in seconds since the Unix epoch.
type Dates = (u64, u64);

/// 2000-01-01T00:00:00Z to 2049-12-31T23:59:59Z.
const ROOT_DATES: Dates = (946_684_800, 2_524_607_999);
/// 2001-01-01T00:00:00Z to 2048-12-31T00:00:00Z.
const INTER_DATES: Dates = (978_307_200, 2_492_985_600);
/// The leaf: 2020-01-01T00:00:00Z to 2030-01-01T00:00:00Z.
const LEAF_DATES: Dates = (1_577_836_800, 1_893_456_000);
/// A moment after the leaf's NotAfter, while the CAs are still valid.
pub const AFTER_LEAF_MS: i64 = 1_893_628_800_000; // 2030-01-03T00:00:00Z
/// 2010-01-01T00:00:00Z to 2015-01-01T00:00:00Z: over before [`NOW_MS`].
const EXPIRED_DATES: Dates = (1_262_304_000, 1_420_070_400);
/// 2040-01-01T00:00:00Z to 2045-01-01T00:00:00Z: not begun at [`NOW_MS`].
const NOT_YET_DATES: Dates = (2_208_988_800, 2_366_841_600);

/// The extension sets of the test PKI's certificates. Each leaf variant differs from
/// [`Profile::Leaf`] in exactly the one point its name says.
#[derive(Clone, Copy, Debug)]
enum Profile {
    /// basicConstraints critical CA:TRUE, keyUsage critical keyCertSign and cRLSign, a
    /// subject key identifier.
    Root,
    /// As [`Profile::Root`] with pathlen:0 and an authority key identifier.
    Inter,
    /// basicConstraints critical CA:FALSE, keyUsage critical digitalSignature and
    /// keyEncipherment, extendedKeyUsage serverAuth and clientAuth, SAN
    /// DNS:echo-api.amazon.com, key identifiers.
    Leaf,
    /// SAN DNS:echo-api.example.com.
    WrongSan,
    /// SAN DNS:*.amazon.com.
    Wildcard,
    /// keyUsage digitalSignature only, extendedKeyUsage clientAuth only: no serverAuth.
    ClientOnly,
    /// The TLS server of the HTTPS fetcher tests: extendedKeyUsage serverAuth, SAN
    /// DNS:s3.amazonaws.com.
    Server,
}

impl Profile {
    fn params(self, cn: &str, (not_before, not_after): Dates) -> CertificateParams {
        use ExtendedKeyUsagePurpose::{ClientAuth, ServerAuth};
        use KeyUsagePurpose::{CrlSign, DigitalSignature, KeyCertSign, KeyEncipherment};
        let san = match self {
            Self::Root | Self::Inter => None,
            Self::Leaf | Self::ClientOnly => Some("echo-api.amazon.com"),
            Self::WrongSan => Some("echo-api.example.com"),
            Self::Wildcard => Some("*.amazon.com"),
            Self::Server => Some("s3.amazonaws.com"),
        };
        let mut params = CertificateParams::new(san.map(str::to_owned).into_iter().collect::<Vec<_>>()).unwrap();
        params.distinguished_name = DistinguishedName::new();
        params.distinguished_name.push(DnType::CommonName, cn);
        let epoch = rcgen::date_time_ymd(1970, 1, 1);
        params.not_before = epoch + Duration::from_secs(not_before);
        params.not_after = epoch + Duration::from_secs(not_after);
        // Every certificate but a self-signed root names its issuer's key.
        params.use_authority_key_identifier_extension = !matches!(self, Self::Root);
        match self {
            Self::Root | Self::Inter => {
                let path_len = if matches!(self, Self::Root) {
                    BasicConstraints::Unconstrained
                } else {
                    BasicConstraints::Constrained(0)
                };
                params.is_ca = IsCa::Ca(path_len);
                params.key_usages = vec![KeyCertSign, CrlSign];
            }
            Self::Leaf | Self::WrongSan | Self::Wildcard => {
                params.is_ca = IsCa::ExplicitNoCa;
                params.key_usages = vec![DigitalSignature, KeyEncipherment];
                params.extended_key_usages = vec![ServerAuth, ClientAuth];
            }
            Self::ClientOnly => {
                params.is_ca = IsCa::ExplicitNoCa;
                params.key_usages = vec![DigitalSignature];
                params.extended_key_usages = vec![ClientAuth];
            }
            Self::Server => {
                params.is_ca = IsCa::ExplicitNoCa;
                params.key_usages = vec![DigitalSignature, KeyEncipherment];
                params.extended_key_usages = vec![ServerAuth];
            }
        }
        params
    }
}

/// ring's system random source, as the RNG that the `rsa` crate's key generation takes.
struct SystemRng(ring::rand::SystemRandom);

impl rsa::rand_core::TryRng for SystemRng {
    type Error = std::convert::Infallible;

    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        let mut bytes = [0; 4];
        self.try_fill_bytes(&mut bytes)?;
        Ok(u32::from_le_bytes(bytes))
    }

    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        let mut bytes = [0; 8];
        self.try_fill_bytes(&mut bytes)?;
        Ok(u64::from_le_bytes(bytes))
    }

    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        ring::rand::SecureRandom::fill(&self.0, dst).expect("the system's random source");
        Ok(())
    }
}

impl rsa::rand_core::TryCryptoRng for SystemRng {}

/// A fresh RSA-2048 key (exponent 65537), written to `<dir>/<name>` as PKCS#8 PEM.
fn key(dir: &Path, name: &str) -> KeyPair {
    let key = rsa::PrivateKey::new(&mut SystemRng(ring::rand::SystemRandom::new()), 2048).unwrap();
    let pkcs8 = key.to_pkcs8_der().unwrap();
    let pair =
        KeyPair::from_pkcs8_der_and_sign_algo(&PrivatePkcs8KeyDer::from(pkcs8.as_bytes()), &rcgen::PKCS_RSA_SHA256)
            .unwrap();
    std::fs::write(dir.join(name), pair.serialize_pem()).unwrap();
    pair
}

/// Issues the certificates of the test PKI into one directory, numbering their serials
/// from 0x1000 as a CA's serial file would (certificates with the same key and issuer,
/// such as the leaf variants, still have distinct serials).
struct Ca<'a> {
    dir: &'a Path,
    next_serial: u64,
}

impl Ca<'_> {
    /// Issues `out` (PEM) for `key` with subject `CN=cn`, signed by `issuer` (its
    /// parameters and key; `None`: self-signed), valid for `dates`, with the extensions
    /// of `profile`. Returns the parameters, for issuing under this certificate.
    fn issue(
        &mut self,
        out: &str,
        key: &KeyPair,
        cn: &str,
        issuer: Option<(&CertificateParams, &KeyPair)>,
        dates: Dates,
        profile: Profile,
    ) -> CertificateParams {
        let mut params = profile.params(cn, dates);
        params.serial_number = Some(SerialNumber::from(self.next_serial));
        self.next_serial += 1;
        let cert = match issuer {
            Some((ca, ca_key)) => params.signed_by(key, &Issuer::from_params(ca, ca_key)),
            None => params.self_signed(key),
        }
        .unwrap();
        std::fs::write(self.dir.join(out), cert.pem()).unwrap();
        params
    }
}

fn concat(dir: &Path, out: &str, parts: &[&str]) {
    let mut bytes = Vec::new();
    for part in parts {
        bytes.extend(std::fs::read(dir.join(part)).unwrap());
    }
    std::fs::write(dir.join(out), bytes).unwrap();
}

/// Removes PKI directories that earlier runs left in the temporary directory (only those
/// older than an hour, so a run going on beside this one keeps its own).
fn remove_stale_dirs() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else { return };
    for entry in entries.flatten() {
        let is_ours = entry.file_name().to_string_lossy().starts_with("hrc-alexa-verify-");
        let age = entry.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
        if is_ours && age.is_some_and(|age| age > Duration::from_secs(3600)) {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

fn build_pki() -> Pki {
    remove_stale_dirs();
    static COUNTER: AtomicUsize = AtomicUsize::new(0);
    let unique = format!(
        "hrc-alexa-verify-{}-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::SeqCst),
        SystemTime::now().duration_since(UNIX_EPOCH).unwrap().as_nanos()
    );
    let dir = std::env::temp_dir().join(unique);
    std::fs::create_dir_all(&dir).unwrap();
    let d = dir.as_path();

    let [root_key, inter_key, leaf_key, _other_key, server_key, rogue_key] =
        ["root.key", "inter.key", "leaf.key", "other.key", "server.key", "rogue-root.key"].map(|name| key(d, name));
    let mut ca = Ca { dir: d, next_serial: 0x1000 };
    let root_params = ca.issue("root.pem", &root_key, "Test Root CA", None, ROOT_DATES, Profile::Root);
    let rogue_params = ca.issue("rogue-root.pem", &rogue_key, "Rogue Root CA", None, ROOT_DATES, Profile::Root);
    let root = Some((&root_params, &root_key));
    let rogue = Some((&rogue_params, &rogue_key));
    let inter_params = ca.issue("inter.pem", &inter_key, "Test Intermediate CA", root, INTER_DATES, Profile::Inter);
    let inter = Some((&inter_params, &inter_key));
    // The same intermediate (same name and key) with dates long past.
    ca.issue("inter-expired.pem", &inter_key, "Test Intermediate CA", root, EXPIRED_DATES, Profile::Inter);

    for (out, issuer, dates, profile) in [
        ("leaf.pem", inter, LEAF_DATES, Profile::Leaf),
        ("leaf-expired.pem", inter, EXPIRED_DATES, Profile::Leaf),
        ("leaf-not-yet.pem", inter, NOT_YET_DATES, Profile::Leaf),
        ("leaf-wrong-san.pem", inter, LEAF_DATES, Profile::WrongSan),
        ("leaf-wildcard.pem", inter, LEAF_DATES, Profile::Wildcard),
        ("leaf-client-only.pem", inter, LEAF_DATES, Profile::ClientOnly),
        ("leaf-rogue.pem", rogue, LEAF_DATES, Profile::Leaf),
    ] {
        ca.issue(out, &leaf_key, "echo-api.amazon.com", issuer, dates, profile);
    }
    ca.issue("server.pem", &server_key, "s3.amazonaws.com", inter, INTER_DATES, Profile::Server);
    ca.issue("server-rogue.pem", &server_key, "s3.amazonaws.com", rogue, INTER_DATES, Profile::Server);

    // The chain files, as the fetcher serves them under /echo.api/.
    concat(d, "valid.pem", &["leaf.pem", "inter.pem"]);
    concat(d, "valid-with-root.pem", &["leaf.pem", "inter.pem", "root.pem"]);
    concat(d, "expired.pem", &["leaf-expired.pem", "inter.pem"]);
    concat(d, "not-yet.pem", &["leaf-not-yet.pem", "inter.pem"]);
    concat(d, "wrong-san.pem", &["leaf-wrong-san.pem", "inter.pem"]);
    concat(d, "wildcard.pem", &["leaf-wildcard.pem", "inter.pem"]);
    concat(d, "client-only.pem", &["leaf-client-only.pem", "inter.pem"]);
    concat(d, "untrusted.pem", &["leaf-rogue.pem", "rogue-root.pem"]);
    concat(d, "no-intermediate.pem", &["leaf.pem"]);
    concat(d, "expired-intermediate.pem", &["leaf.pem", "inter-expired.pem"]);
    concat(d, "server-chain.pem", &["server.pem", "inter.pem"]);
    concat(d, "server-rogue-chain.pem", &["server-rogue.pem", "rogue-root.pem"]);
    std::fs::write(d.join("garbage.pem"), "this is not a certificate\n").unwrap();

    let mut roots = load_trust_roots_file(&dir.join("root.pem")).unwrap();
    assert_eq!(roots.len(), 1);
    Pki { root: roots.remove(0), dir }
}

/// The test PKI of this test binary.
pub fn pki() -> &'static Pki {
    static PKI: OnceLock<Pki> = OnceLock::new();
    PKI.get_or_init(build_pki)
}

/// The RSA PKCS#1 v1.5 SHA-256 signature over `body` by the key in file `key` of the
/// test PKI, base64-encoded: what Alexa puts in `Signature-256`.
pub fn sign_with(key: &str, body: &[u8]) -> String {
    let der = PrivateKeyDer::from_pem_file(pki().path(key)).unwrap();
    let pair = ring::signature::RsaKeyPair::from_pkcs8(der.secret_der()).unwrap();
    let mut signature = vec![0; pair.public().modulus_len()];
    pair.sign(&ring::signature::RSA_PKCS1_SHA256, &ring::rand::SystemRandom::new(), body, &mut signature).unwrap();
    assert_eq!(signature.len(), 256, "an RSA-2048 signature");
    base64::engine::general_purpose::STANDARD.encode(signature)
}

/// Signed by the test leaf's key.
pub fn sign(body: &[u8]) -> String {
    sign_with("leaf.key", body)
}

/// An `IntentRequest` envelope as Alexa sends it, with the given type and timestamp.
pub fn envelope(request_type: &str, timestamp: Value) -> Value {
    json!({
        "version": "1.0",
        "session": {
            "new": false,
            "sessionId": "amzn1.echo-api.session.test",
            "application": {"applicationId": SKILL_ID},
            "user": {"userId": "amzn1.ask.account.test"}
        },
        "context": {
            "System": {
                "application": {"applicationId": SKILL_ID},
                "user": {"userId": "amzn1.ask.account.test"},
                "device": {"deviceId": "amzn1.ask.device.test", "supportedInterfaces": {}},
                "apiEndpoint": "https://api.amazonalexa.com"
            }
        },
        "request": {
            "type": request_type,
            "requestId": "amzn1.echo-api.request.test",
            "timestamp": timestamp,
            "locale": "de-DE",
            "intent": {"name": "MoveIntent", "slots": {"thing": {"name": "thing", "value": "Pokémon"}}}
        }
    })
}

/// The bytes of an envelope, pretty-printed so the body is not in any canonical form.
pub fn to_body(envelope: &Value) -> Vec<u8> {
    serde_json::to_vec_pretty(envelope).unwrap()
}

/// A valid `IntentRequest` body at [`NOW_MS`].
pub fn valid_body() -> Vec<u8> {
    to_body(&envelope("IntentRequest", json!(iso(NOW_MS))))
}

pub fn cert_url(file: &str) -> String {
    format!("https://s3.amazonaws.com/echo.api/{file}")
}

/// Headers as Alexa sends them (mixed-case names, also the legacy SHA-1 header).
pub fn headers(url: &str, signature: &str) -> HeaderMap {
    let mut headers = HeaderMap::new();
    headers.insert("Content-Type", HeaderValue::from_static("application/json; charset=utf-8"));
    headers.insert("SignatureCertChainUrl", HeaderValue::from_str(url).unwrap());
    headers.insert("Signature-256", HeaderValue::from_str(signature).unwrap());
    headers.insert("Signature", HeaderValue::from_static("bGVnYWN5IFNIQS0xIHNpZ25hdHVyZQ=="));
    headers
}

/// Serves `<dir>/<file>` for `/echo.api/<file>`, counting calls, optionally slowly.
pub struct FileFetcher {
    pub dir: PathBuf,
    pub calls: AtomicUsize,
    pub delay: Duration,
}

impl FileFetcher {
    pub fn new() -> Arc<Self> {
        Self::with_delay(Duration::ZERO)
    }

    pub fn with_delay(delay: Duration) -> Arc<Self> {
        Arc::new(Self { dir: pki().dir.clone(), calls: AtomicUsize::new(0), delay })
    }

    pub fn calls(&self) -> usize {
        self.calls.load(Ordering::SeqCst)
    }
}

impl ChainFetcher for FileFetcher {
    fn fetch<'a>(&'a self, url: &'a CertUrl) -> FetchFuture<'a> {
        self.calls.fetch_add(1, Ordering::SeqCst);
        Box::pin(async move {
            if !self.delay.is_zero() {
                tokio::time::sleep(self.delay).await;
            }
            let file = url.path().strip_prefix("/echo.api/").ok_or(FetchError::Status(404))?;
            if file.contains('/') {
                return Err(FetchError::Status(404));
            }
            std::fs::read(self.dir.join(file)).map_err(|_| FetchError::Status(404))
        })
    }
}

pub fn config() -> VerifierConfig {
    VerifierConfig::new(vec!["amzn1.ask.skill.other".into(), SKILL_ID.into()], vec![pki().root.clone()])
}

/// A verifier over the test root with a counting file fetcher.
pub fn verifier() -> (Verifier, Arc<FileFetcher>) {
    let fetcher = FileFetcher::new();
    (Verifier::new(config(), fetcher.clone()).unwrap(), fetcher)
}

/// Signs `body` with the leaf key and verifies it under chain file `file` at `now`.
pub async fn verify_signed(
    verifier: &Verifier,
    file: &str,
    body: &[u8],
    now: SystemTime,
) -> Result<Verified, VerifyError> {
    verifier.verify(&headers(&cert_url(file), &sign(body)), body, now).await
}
