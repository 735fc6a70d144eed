//! What request verification costs per request with the chain cached: headers, URL
//! rules, chain path and dates, SAN, RSA-2048 PKCS#1 v1.5 SHA-256 signature, timestamp
//! and skill id — against parsing the envelope alone.

use std::sync::Arc;
use std::time::SystemTime;

use criterion::{Criterion, criterion_group, criterion_main};
use hrc_comms::alexa;
use hrc_comms::signer::LocalSigner;

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("hrc-verify-bench-{}", std::process::id()));
    let signer = Arc::new(LocalSigner::generate(&dir, "amzn1.ask.skill.bench").expect("signer"));
    let _ = std::fs::remove_dir_all(&dir);
    let verifier = signer.verifier().expect("verifier");
    let now = hrc_bus::now_utime() / 1_000_000;
    let body = alexa::request_envelope(
        signer.skill_id(),
        "s",
        "r",
        &alexa::iso8601(now),
        Some(("DoTaskIntent", &[("task", "2")])),
    )
    .to_string()
    .into_bytes();
    let mut headers = http::HeaderMap::new();
    for (k, v) in signer.headers(&body).expect("sign") {
        headers.insert(
            http::HeaderName::from_static(if k == "Signature-256" { "signature-256" } else { "signaturecertchainurl" }),
            v.parse().expect("value"),
        );
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("rt");
    // Warm the chain cache.
    rt.block_on(verifier.verify(&headers, &body, SystemTime::now())).expect("valid");
    let mut g = c.benchmark_group("alexa request");
    g.bench_function("verify (chain cached)", |b| {
        b.iter(|| rt.block_on(verifier.verify(&headers, &body, SystemTime::now())).expect("valid"))
    });
    g.bench_function("parse envelope only", |b| {
        b.iter(|| {
            let v: serde_json::Value = serde_json::from_slice(&body).expect("json");
            alexa::AlexaRequest::from_envelope(&v).expect("request")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
