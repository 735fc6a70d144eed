//! A local stand-in for Alexa's request signing, so that scripted runs and tests go
//! through every verification rule: a throw-away root CA and a leaf certificate for
//! `echo-api.amazon.com` made with the `openssl` command-line tool, a PKCS#1 v1.5
//! SHA-256 signature of each body (ring), and a verifier that trusts only that root and
//! fetches the chain from memory.
//!
//! Nothing here weakens the endpoint: a verifier built by [`LocalSigner::verifier`]
//! accepts only requests signed by this one signer.

use std::collections::HashMap;
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

use base64::Engine;
use hrc_alexa_verify::{CertUrl, ChainFetcher, FetchError, FetchFuture, Verifier, VerifierConfig};

/// The chain URL the local signer announces (it passes the URL rules).
pub const LOCAL_CERT_URL: &str = "https://s3.amazonaws.com/echo.api/hrc-local-signer.pem";

/// Serves fixed chains by URL.
#[derive(Debug, Clone, Default)]
pub struct StaticFetcher {
    chains: HashMap<String, Vec<u8>>,
}

impl StaticFetcher {
    /// Serves `pem` at `url` (normalised).
    pub fn with(mut self, url: &str, pem: Vec<u8>) -> Result<StaticFetcher, String> {
        let u = CertUrl::parse(url).map_err(|e| format!("{url}: {}", e.reason()))?;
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

fn openssl(dir: &Path, args: &[&str]) -> Result<(), String> {
    let out = Command::new("openssl")
        .args(args)
        .current_dir(dir)
        .output()
        .map_err(|e| format!("cannot run openssl ({e}); install it (Debian: openssl) or skip verification"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!("openssl {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim()))
    }
}

impl LocalSigner {
    /// Makes a root and a leaf with SAN `echo-api.amazon.com`, both valid for 30 days
    /// from now, and the leaf's key, in `dir`.
    pub fn generate(dir: &Path, skill_id: &str) -> Result<LocalSigner, String> {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let ext = "basicConstraints=critical,CA:FALSE\nkeyUsage=critical,digitalSignature\n\
                   extendedKeyUsage=serverAuth\nsubjectAltName=DNS:echo-api.amazon.com\n";
        std::fs::write(dir.join("leaf.ext"), ext).map_err(|e| format!("{}: {e}", dir.display()))?;
        openssl(
            dir,
            &[
                "req",
                "-x509",
                "-newkey",
                "rsa:2048",
                "-nodes",
                "-keyout",
                "root.key",
                "-out",
                "root.pem",
                "-days",
                "30",
                "-subj",
                "/CN=hrc local skill root",
                "-addext",
                "basicConstraints=critical,CA:TRUE",
                "-addext",
                "keyUsage=critical,keyCertSign,cRLSign",
            ],
        )?;
        openssl(
            dir,
            &[
                "req",
                "-newkey",
                "rsa:2048",
                "-nodes",
                "-keyout",
                "leaf.key",
                "-out",
                "leaf.csr",
                "-subj",
                "/CN=echo-api.amazon.com",
            ],
        )?;
        openssl(
            dir,
            &[
                "x509",
                "-req",
                "-in",
                "leaf.csr",
                "-CA",
                "root.pem",
                "-CAkey",
                "root.key",
                "-CAcreateserial",
                "-out",
                "leaf.pem",
                "-extfile",
                "leaf.ext",
                "-days",
                "30",
            ],
        )?;
        openssl(dir, &["pkcs8", "-topk8", "-nocrypt", "-in", "leaf.key", "-outform", "DER", "-out", "leaf.pk8"])?;
        std::fs::write(dir.join(SKILL_ID_FILE), skill_id).map_err(|e| format!("{}: {e}", dir.display()))?;
        LocalSigner::load(dir)
    }

    /// The signer [`LocalSigner::generate`] left in `dir`.
    pub fn load(dir: &Path) -> Result<LocalSigner, String> {
        let read = |name: &str| std::fs::read(dir.join(name)).map_err(|e| format!("{}: {e}", dir.join(name).display()));
        let pk8 = read("leaf.pk8")?;
        let key = ring::signature::RsaKeyPair::from_pkcs8(&pk8).map_err(|e| format!("the leaf key: {e}"))?;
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
    pub fn sign(&self, body: &[u8]) -> Result<String, String> {
        let mut sig = vec![0; self.key.public().modulus_len()];
        self.key
            .sign(&ring::signature::RSA_PKCS1_SHA256, &ring::rand::SystemRandom::new(), body, &mut sig)
            .map_err(|_| "signing failed".to_owned())?;
        Ok(base64::engine::general_purpose::STANDARD.encode(sig))
    }

    /// The two headers Alexa sends with a signed body.
    pub fn headers(&self, body: &[u8]) -> Result<Vec<(&'static str, String)>, String> {
        Ok(vec![("SignatureCertChainUrl", LOCAL_CERT_URL.to_owned()), ("Signature-256", self.sign(body)?)])
    }

    /// A verifier that trusts only this signer's root and allows its skill id.
    pub fn verifier(&self) -> Result<Verifier, String> {
        local_verifier(&self.chain_pem, &self.root_pem, &self.skill_id)
    }
}

/// The file of a signer's directory that holds its skill id.
const SKILL_ID_FILE: &str = "skill_id";

/// The public parts of the signer in `dir`: its chain (leaf, root), its root and the
/// skill id its requests carry.
fn public_parts(dir: &Path) -> Result<(Vec<u8>, Vec<u8>, String), String> {
    let read = |name: &str| std::fs::read(dir.join(name)).map_err(|e| format!("{}: {e}", dir.join(name).display()));
    let root_pem = read("root.pem")?;
    let mut chain_pem = read("leaf.pem")?;
    chain_pem.extend(&root_pem);
    let skill_id = String::from_utf8(read(SKILL_ID_FILE)?).map_err(|_| format!("{}: not UTF-8", SKILL_ID_FILE))?;
    Ok((chain_pem, root_pem, skill_id.trim().to_owned()))
}

/// A verifier that trusts only the signer whose public parts are in `dir` (made by
/// [`LocalSigner::generate`]; the private key is not read), for an endpoint that a
/// scripted operator in another process talks to.
pub fn verifier_for_dir(dir: &Path) -> Result<Verifier, String> {
    let (chain_pem, root_pem, skill_id) = public_parts(dir)?;
    local_verifier(&chain_pem, &root_pem, &skill_id)
}

fn local_verifier(chain_pem: &[u8], root_pem: &[u8], skill_id: &str) -> Result<Verifier, String> {
    let roots = hrc_alexa_verify::load_trust_roots_pem(root_pem).map_err(|e| e.to_string())?;
    let config = VerifierConfig::new(vec![skill_id.to_owned()], roots);
    let fetcher = StaticFetcher::default().with(LOCAL_CERT_URL, chain_pem.to_vec())?;
    Verifier::new(config, Arc::new(fetcher)).map_err(|e| e.to_string())
}
