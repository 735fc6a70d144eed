//! Test material made at test time with the `openssl` command-line tool: a test PKI
//! (root, intermediate, leaves and their variants, TLS server certificates), request
//! bodies signed by `openssl dgst`, and a fetcher that serves the chain files.

#![allow(dead_code, reason = "each test binary uses a different part of this module")]
#![allow(clippy::unwrap_used, reason = "test support: a failure here is a test failure")]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine as _;
use hrc_alexa_verify::{
    CertUrl, CertificateDer, ChainFetcher, FetchError, FetchFuture, Verified, Verifier, VerifierConfig, VerifyError,
    load_trust_roots_file,
};
use http::{HeaderMap, HeaderValue};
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

const CA_CONFIG: &str = "\
[ca]
default_ca = test_ca

[test_ca]
dir = .
database = index.txt
new_certs_dir = newcerts
serial = serial
default_md = sha256
policy = policy_any
unique_subject = no
copy_extensions = none
email_in_dn = no
default_days = 365

[policy_any]
commonName = supplied

[req]
distinguished_name = req_dn

[req_dn]

[ext_root]
basicConstraints = critical,CA:TRUE
keyUsage = critical,keyCertSign,cRLSign
subjectKeyIdentifier = hash

[ext_inter]
basicConstraints = critical,CA:TRUE,pathlen:0
keyUsage = critical,keyCertSign,cRLSign
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid:always

[ext_leaf]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyEncipherment
extendedKeyUsage = serverAuth,clientAuth
subjectAltName = DNS:echo-api.amazon.com
subjectKeyIdentifier = hash
authorityKeyIdentifier = keyid

[ext_wrong_san]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyEncipherment
extendedKeyUsage = serverAuth,clientAuth
subjectAltName = DNS:echo-api.example.com
authorityKeyIdentifier = keyid

[ext_wildcard]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyEncipherment
extendedKeyUsage = serverAuth,clientAuth
subjectAltName = DNS:*.amazon.com
authorityKeyIdentifier = keyid

[ext_client_only]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature
extendedKeyUsage = clientAuth
subjectAltName = DNS:echo-api.amazon.com
authorityKeyIdentifier = keyid

[ext_server]
basicConstraints = critical,CA:FALSE
keyUsage = critical,digitalSignature,keyEncipherment
extendedKeyUsage = serverAuth
subjectAltName = DNS:s3.amazonaws.com
authorityKeyIdentifier = keyid
";

fn openssl(dir: &Path, args: &[&str]) {
    let output = Command::new("openssl").args(args).current_dir(dir).stdin(Stdio::null()).output();
    let output = match output {
        Ok(output) => output,
        Err(e) => panic!(
            "these tests need the `openssl` command-line tool to build their certificates, \
             and running it failed ({e}); install it (Debian: apt-get install openssl)"
        ),
    };
    assert!(
        output.status.success(),
        "openssl {} failed: {}\n{}",
        args.join(" "),
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

fn key(dir: &Path, name: &str) {
    openssl(dir, &["genpkey", "-algorithm", "RSA", "-pkeyopt", "rsa_keygen_bits:2048", "-out", name]);
}

/// Issues `out` for `key` with subject `cn`, signed by `issuer` (`None`: self-signed),
/// valid from `start` to `end` (`YYMMDDHHMMSSZ`), with extension section `ext`.
fn issue(dir: &Path, out: &str, key: &str, cn: &str, issuer: Option<(&str, &str)>, dates: (&str, &str), ext: &str) {
    let csr = format!("{out}.csr");
    let subject = format!("/CN={cn}");
    openssl(dir, &["req", "-new", "-config", "ca.cnf", "-key", key, "-subj", &subject, "-out", &csr]);
    let mut args = vec![
        "ca",
        "-batch",
        "-config",
        "ca.cnf",
        "-notext",
        "-in",
        &csr,
        "-out",
        out,
        "-startdate",
        dates.0,
        "-enddate",
        dates.1,
        "-extensions",
        ext,
    ];
    match issuer {
        Some((cert, issuer_key)) => args.extend(["-cert", cert, "-keyfile", issuer_key]),
        None => args.extend(["-selfsign", "-keyfile", key]),
    }
    openssl(dir, &args);
}

fn concat(dir: &Path, out: &str, parts: &[&str]) {
    let mut bytes = Vec::new();
    for part in parts {
        bytes.extend(std::fs::read(dir.join(part)).unwrap());
    }
    std::fs::write(dir.join(out), bytes).unwrap();
}

const ROOT_DATES: (&str, &str) = ("000101000000Z", "491231235959Z");
const INTER_DATES: (&str, &str) = ("010101000000Z", "481231000000Z");
/// The leaf: 2020-01-01 to 2030-01-01.
const LEAF_DATES: (&str, &str) = ("200101000000Z", "300101000000Z");
/// A moment after the leaf's NotAfter, while the CAs are still valid.
pub const AFTER_LEAF_MS: i64 = 1_893_628_800_000; // 2030-01-03T00:00:00Z
const EXPIRED_DATES: (&str, &str) = ("100101000000Z", "150101000000Z");
const NOT_YET_DATES: (&str, &str) = ("400101000000Z", "450101000000Z");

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
    std::fs::create_dir_all(dir.join("newcerts")).unwrap();
    std::fs::write(dir.join("ca.cnf"), CA_CONFIG).unwrap();
    std::fs::write(dir.join("index.txt"), "").unwrap();
    std::fs::write(dir.join("serial"), "1000\n").unwrap();
    let d = dir.as_path();

    for name in ["root.key", "inter.key", "leaf.key", "other.key", "server.key", "rogue-root.key"] {
        key(d, name);
    }
    issue(d, "root.pem", "root.key", "Test Root CA", None, ROOT_DATES, "ext_root");
    issue(d, "rogue-root.pem", "rogue-root.key", "Rogue Root CA", None, ROOT_DATES, "ext_root");
    let root = Some(("root.pem", "root.key"));
    let inter = Some(("inter.pem", "inter.key"));
    let rogue = Some(("rogue-root.pem", "rogue-root.key"));
    issue(d, "inter.pem", "inter.key", "Test Intermediate CA", root, INTER_DATES, "ext_inter");
    // The same intermediate (same name and key) with dates long past.
    issue(d, "inter-expired.pem", "inter.key", "Test Intermediate CA", root, EXPIRED_DATES, "ext_inter");

    issue(d, "leaf.pem", "leaf.key", "echo-api.amazon.com", inter, LEAF_DATES, "ext_leaf");
    issue(d, "leaf-expired.pem", "leaf.key", "echo-api.amazon.com", inter, EXPIRED_DATES, "ext_leaf");
    issue(d, "leaf-not-yet.pem", "leaf.key", "echo-api.amazon.com", inter, NOT_YET_DATES, "ext_leaf");
    issue(d, "leaf-wrong-san.pem", "leaf.key", "echo-api.amazon.com", inter, LEAF_DATES, "ext_wrong_san");
    issue(d, "leaf-wildcard.pem", "leaf.key", "echo-api.amazon.com", inter, LEAF_DATES, "ext_wildcard");
    issue(d, "leaf-client-only.pem", "leaf.key", "echo-api.amazon.com", inter, LEAF_DATES, "ext_client_only");
    issue(d, "leaf-rogue.pem", "leaf.key", "echo-api.amazon.com", rogue, LEAF_DATES, "ext_leaf");
    issue(d, "server.pem", "server.key", "s3.amazonaws.com", inter, INTER_DATES, "ext_server");
    issue(d, "server-rogue.pem", "server.key", "s3.amazonaws.com", rogue, INTER_DATES, "ext_server");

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

/// `openssl dgst -sha256 -sign <key>` over `body`, base64-encoded.
pub fn sign_with(key: &str, body: &[u8]) -> String {
    let pki = pki();
    let mut child = Command::new("openssl")
        .args(["dgst", "-sha256", "-sign", key])
        .current_dir(&pki.dir)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the `openssl` command-line tool is needed to sign test requests");
    {
        use std::io::Write as _;
        let mut stdin = child.stdin.take().unwrap();
        stdin.write_all(body).unwrap();
    }
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "openssl dgst failed: {}", String::from_utf8_lossy(&output.stderr));
    assert_eq!(output.stdout.len(), 256, "an RSA-2048 signature");
    base64::engine::general_purpose::STANDARD.encode(output.stdout)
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
