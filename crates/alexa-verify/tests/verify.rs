//! `Verifier::verify` end to end over a test PKI made in-process (rcgen, rsa): headers,
//! URL rules, certificate variants, signatures, timestamps, skill IDs, the chain cache.

#![allow(clippy::unwrap_used, reason = "test helpers outside #[test] functions unwrap too")]

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::*;
use hrc_alexa_verify::{
    CertUrlError, CertificateDer, ConfigError, FetchError, MAX_TOLERANCE_MS, Verifier, VerifierConfig, VerifyError,
};
use http::{HeaderMap, HeaderValue};
use serde_json::json;

#[tokio::test]
async fn valid_request_passes() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    let verified = verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap();
    assert_eq!(verified.request_type, "IntentRequest");
    assert_eq!(verified.skill_id, SKILL_ID);
    assert_eq!(verified.timestamp_ms, NOW_MS);
    assert_eq!(verified.cert_url.as_str(), "https://s3.amazonaws.com/echo.api/valid.pem");
    assert_eq!(verified.envelope["request"]["intent"]["slots"]["thing"]["value"], "Pokémon");
    assert_eq!(fetcher.calls(), 1);
}

#[tokio::test]
async fn chain_that_includes_its_root_passes() {
    let (verifier, _) = verifier();
    let body = valid_body();
    let verified = verify_signed(&verifier, "valid-with-root.pem", &body, now()).await.unwrap();
    assert_eq!(verified.skill_id, SKILL_ID);
}

#[tokio::test]
async fn header_names_are_case_insensitive() {
    let (verifier, _) = verifier();
    let body = valid_body();
    let mut headers = HeaderMap::new();
    headers.insert("SIGNATURECERTCHAINURL", HeaderValue::from_str(&cert_url("valid.pem")).unwrap());
    headers.insert("signature-256", HeaderValue::from_str(&sign(&body)).unwrap());
    assert!(verifier.verify(&headers, &body, now()).await.is_ok());
}

#[tokio::test]
async fn missing_empty_and_repeated_headers_are_refused_without_download() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    let good = headers(&cert_url("valid.pem"), &sign(&body));

    type Edit = Box<dyn Fn(&mut HeaderMap)>;
    let cases: Vec<(&str, Edit, VerifyError)> = vec![
        (
            "no cert URL",
            Box::new(|h| {
                h.remove("signaturecertchainurl");
            }),
            VerifyError::MissingCertUrlHeader,
        ),
        (
            "empty cert URL",
            Box::new(|h| {
                h.insert("SignatureCertChainUrl", HeaderValue::from_static(""));
            }),
            VerifyError::EmptyCertUrlHeader,
        ),
        (
            "blank cert URL",
            Box::new(|h| {
                h.insert("SignatureCertChainUrl", HeaderValue::from_static("  "));
            }),
            VerifyError::EmptyCertUrlHeader,
        ),
        (
            "two cert URLs",
            Box::new(|h| {
                h.append("SignatureCertChainUrl", HeaderValue::from_str(&cert_url("valid.pem")).unwrap());
            }),
            VerifyError::DuplicateCertUrlHeader,
        ),
        (
            "no Signature-256 (legacy Signature still there)",
            Box::new(|h| {
                h.remove("signature-256");
            }),
            VerifyError::MissingSignatureHeader,
        ),
        (
            "empty Signature-256",
            Box::new(|h| {
                h.insert("Signature-256", HeaderValue::from_static(""));
            }),
            VerifyError::EmptySignatureHeader,
        ),
        (
            "two Signature-256",
            Box::new(|h| {
                h.append("Signature-256", HeaderValue::from_static("AAAA"));
            }),
            VerifyError::DuplicateSignatureHeader,
        ),
        (
            "no headers at all",
            Box::new(|h| {
                h.clear();
            }),
            VerifyError::MissingCertUrlHeader,
        ),
    ];
    for (what, edit, expected) in cases {
        let mut h = good.clone();
        edit(&mut h);
        let error = verifier.verify(&h, &body, now()).await.unwrap_err();
        assert_eq!(error, expected, "{what}");
        assert!(!error.reason().is_empty());
    }
    assert_eq!(fetcher.calls(), 0, "no download for a request without its headers");
    // The untouched headers pass, so each case failed for its own reason.
    assert!(verifier.verify(&good, &body, now()).await.is_ok());
}

#[tokio::test]
async fn invalid_cert_urls_are_refused_without_download() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    let signature = sign(&body);
    let cases = [
        ("http://s3.amazonaws.com/echo.api/valid.pem", CertUrlError::SchemeNotHttps),
        ("https://notamazon.com/echo.api/valid.pem", CertUrlError::WrongHost),
        ("https://s3.amazonaws.com/EcHo.aPi/valid.pem", CertUrlError::WrongPath),
        ("https://s3.amazonaws.com/invalid.path/valid.pem", CertUrlError::WrongPath),
        ("https://s3.amazonaws.com:563/echo.api/valid.pem", CertUrlError::WrongPort),
        ("https://s3.amazonaws.com/echo.api/../cert", CertUrlError::WrongPath),
        ("https://s3.amazonaws.com/echo.api/../valid.pem", CertUrlError::WrongPath),
        ("badUrl", CertUrlError::NotAUrl),
        ("https://user:pw@s3.amazonaws.com/echo.api/valid.pem", CertUrlError::UserInfo),
        ("https://s3.amazonaws.com/echo.api/valid.pem?versionId=1", CertUrlError::QueryOrFragment),
        ("https://s3.amazonaws.com/echo.api/valid.pem#x", CertUrlError::QueryOrFragment),
    ];
    for (url, expected) in cases {
        let error = verifier.verify(&headers(url, &signature), &body, now()).await.unwrap_err();
        assert_eq!(error, VerifyError::InvalidCertUrl(expected), "{url}");
    }
    // A header value that is not visible ASCII.
    let mut h = headers(&cert_url("valid.pem"), &signature);
    h.insert(
        "SignatureCertChainUrl",
        HeaderValue::from_bytes("https://s3.amazonaws.com/echo.api/é".as_bytes()).unwrap(),
    );
    let error = verifier.verify(&h, &body, now()).await.unwrap_err();
    assert_eq!(error, VerifyError::InvalidCertUrl(CertUrlError::BadCharacter));
    assert_eq!(fetcher.calls(), 0, "nothing is downloaded for a refused URL");
}

#[tokio::test]
async fn valid_url_spellings_pass_and_share_one_download() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    let signature = sign(&body);
    for url in [
        "https://s3.amazonaws.com/echo.api/valid.pem",
        "https://s3.amazonaws.com:443/echo.api/valid.pem",
        "https://s3.amazonaws.com/echo.api/../echo.api/valid.pem",
        "HTTPS://s3.amazonaws.com/echo.api/valid.pem",
        "https://S3.AMAZONAWS.COM/echo.api/valid.pem",
    ] {
        let verified = verifier.verify(&headers(url, &signature), &body, now()).await;
        assert_eq!(verified.map(|v| v.cert_url.to_string()), Ok(cert_url("valid.pem")), "{url}");
    }
    assert_eq!(fetcher.calls(), 1, "one normalised URL, one download");
}

#[tokio::test]
async fn body_altered_after_signing_is_refused() {
    let (verifier, _) = verifier();
    let body = valid_body();
    let signature = sign(&body);
    let h = headers(&cert_url("valid.pem"), &signature);
    assert!(verifier.verify(&h, &body, now()).await.is_ok());
    // One byte changed: a space of the pretty-printing, which leaves the JSON equal.
    let mut altered = body.clone();
    let space = altered.iter().position(|&b| b == b' ').unwrap();
    altered[space] = b'\t';
    assert_eq!(
        serde_json::from_slice::<serde_json::Value>(&altered).unwrap(),
        serde_json::from_slice::<serde_json::Value>(&body).unwrap()
    );
    assert_eq!(verifier.verify(&h, &altered, now()).await.unwrap_err(), VerifyError::BadSignature);
    // One byte of content.
    let mut altered = body.clone();
    let at = altered.windows(4).position(|w| w == b"Move").unwrap();
    altered[at] = b'L';
    assert_eq!(verifier.verify(&h, &altered, now()).await.unwrap_err(), VerifyError::BadSignature);
    // One byte more.
    let mut longer = body.clone();
    longer.push(b'\n');
    assert_eq!(verifier.verify(&h, &longer, now()).await.unwrap_err(), VerifyError::BadSignature);
}

#[tokio::test]
async fn signature_by_another_key_is_refused() {
    let (verifier, _) = verifier();
    let body = valid_body();
    let signature = sign_with("other.key", &body);
    let error = verifier.verify(&headers(&cert_url("valid.pem"), &signature), &body, now()).await.unwrap_err();
    assert_eq!(error, VerifyError::BadSignature);
}

#[tokio::test]
async fn signature_not_base64_is_refused_without_download() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    let good = sign(&body);
    for bad in ["not base64!", "AAA", &good[..good.len() - 1], &good.replace('+', "-").replace('/', "_")] {
        if bad == good {
            continue;
        }
        let error = verifier.verify(&headers(&cert_url("valid.pem"), bad), &body, now()).await.unwrap_err();
        assert_eq!(error, VerifyError::SignatureNotBase64, "{bad}");
    }
    assert_eq!(fetcher.calls(), 0);
    // Valid base64 of the wrong length is a bad signature, not a decoding error.
    let error = verifier.verify(&headers(&cert_url("valid.pem"), "AAAA"), &body, now()).await.unwrap_err();
    assert_eq!(error, VerifyError::BadSignature);
}

#[tokio::test]
async fn certificate_variants_are_refused() {
    let (verifier, _) = verifier();
    let body = valid_body();
    let cases = [
        ("expired.pem", VerifyError::CertExpired),
        ("not-yet.pem", VerifyError::CertNotYetValid),
        ("wrong-san.pem", VerifyError::WrongCertSubject),
        ("wildcard.pem", VerifyError::WrongCertSubject),
        ("untrusted.pem", VerifyError::UntrustedCertChain),
        ("no-intermediate.pem", VerifyError::UntrustedCertChain),
        ("expired-intermediate.pem", VerifyError::CertExpired),
    ];
    for (file, expected) in cases {
        assert_eq!(verify_signed(&verifier, file, &body, now()).await.unwrap_err(), expected, "{file}");
    }
    let error = verify_signed(&verifier, "client-only.pem", &body, now()).await.unwrap_err();
    assert!(matches!(error, VerifyError::CertChainRejected(_)), "client-auth-only leaf: {error:?}");
    let error = verify_signed(&verifier, "garbage.pem", &body, now()).await.unwrap_err();
    assert!(matches!(error, VerifyError::InvalidCertChain(_)), "{error:?}");
    let error = verify_signed(&verifier, "no-such-file.pem", &body, now()).await.unwrap_err();
    assert_eq!(error, VerifyError::FetchFailed(FetchError::Status(404)));
    // The same leaf key under the good chain passes: each variant failed for its
    // certificate, not for the signature.
    assert!(verify_signed(&verifier, "valid.pem", &body, now()).await.is_ok());
}

#[tokio::test]
async fn a_leaf_is_valid_exactly_within_its_dates() {
    let (verifier, _) = verifier();
    // 2020-01-01T00:00:00Z and 2030-01-01T00:00:00Z, the leaf's NotBefore and NotAfter.
    let not_before = 1_577_836_800_000;
    let not_after = 1_893_456_000_000;
    for (at, ok) in [(not_before - 1000, false), (not_before, true), (not_after, true), (not_after + 1000, false)] {
        let body = to_body(&envelope("IntentRequest", json!(iso(at))));
        let result = verify_signed(&verifier, "valid.pem", &body, at_ms(at)).await;
        assert_eq!(result.is_ok(), ok, "{}: {result:?}", iso(at));
    }
}

async fn at_offset(verifier: &Verifier, request_type: &str, offset_s: i64) -> Result<(), VerifyError> {
    let body = to_body(&envelope(request_type, json!(iso(NOW_MS + offset_s * 1000))));
    verify_signed(verifier, "valid.pem", &body, now()).await.map(|_| ())
}

#[tokio::test]
async fn timestamp_tolerance_is_150_s_both_ways() {
    let (verifier, _) = verifier();
    for offset in [-150, -149, 0, 149, 150] {
        assert_eq!(at_offset(&verifier, "IntentRequest", offset).await, Ok(()), "{offset} s");
    }
    assert_eq!(
        at_offset(&verifier, "IntentRequest", -151).await,
        Err(VerifyError::TimestampOutOfTolerance { skew_ms: 151_000 })
    );
    assert_eq!(
        at_offset(&verifier, "IntentRequest", 151).await,
        Err(VerifyError::TimestampOutOfTolerance { skew_ms: -151_000 })
    );
    assert!(at_offset(&verifier, "LaunchRequest", -3599).await.is_err());
}

#[tokio::test]
async fn skill_events_may_be_an_hour_old() {
    let (verifier, _) = verifier();
    let event = "AlexaSkillEvent.SkillEnabled";
    assert_eq!(at_offset(&verifier, event, -3599).await, Ok(()));
    assert_eq!(at_offset(&verifier, event, -3600).await, Ok(()));
    assert_eq!(
        at_offset(&verifier, event, -3601).await,
        Err(VerifyError::TimestampOutOfTolerance { skew_ms: 3_601_000 })
    );
    // From the future, the normal tolerance still holds.
    assert_eq!(at_offset(&verifier, event, 149).await, Ok(()));
    assert_eq!(at_offset(&verifier, event, 151).await, Err(VerifyError::TimestampOutOfTolerance { skew_ms: -151_000 }));
    // The prefix is case-sensitive and must be a prefix.
    assert!(at_offset(&verifier, "alexaskillevent.SkillEnabled", -3599).await.is_err());
    assert!(at_offset(&verifier, "Messaging.AlexaSkillEvent.X", -3599).await.is_err());
}

#[tokio::test]
async fn a_smaller_configured_tolerance_is_used() {
    let mut cfg = config();
    cfg.tolerance_ms = 30_000;
    let verifier = Verifier::new(cfg, FileFetcher::new()).unwrap();
    assert_eq!(at_offset(&verifier, "IntentRequest", -29).await, Ok(()));
    assert!(matches!(
        at_offset(&verifier, "IntentRequest", -31).await,
        Err(VerifyError::TimestampOutOfTolerance { .. })
    ));
    assert!(matches!(
        at_offset(&verifier, "IntentRequest", 31).await,
        Err(VerifyError::TimestampOutOfTolerance { .. })
    ));
}

#[tokio::test]
async fn timestamp_forms() {
    let (verifier, _) = verifier();
    let accepted = [
        json!(NOW_MS - 1000),
        json!((NOW_MS + 1000).to_string()),
        json!("2026-12-14T06:07:05Z"),
        json!("2026-12-14T06:07:05.123Z"),
        json!("2026-12-14T07:07:05+01:00"),
        json!("2026-12-14T01:07:05-05:00"),
    ];
    for timestamp in accepted {
        let body = to_body(&envelope("IntentRequest", timestamp.clone()));
        let result = verify_signed(&verifier, "valid.pem", &body, now()).await;
        assert!(result.is_ok(), "{timestamp}: {result:?}");
    }
    let epoch = to_body(&envelope("IntentRequest", json!(NOW_MS + 42)));
    assert_eq!(verify_signed(&verifier, "valid.pem", &epoch, now()).await.unwrap().timestamp_ms, NOW_MS + 42);
    for garbage in [
        json!("yesterday"),
        json!("2026-12-14"),
        json!("2026-02-30T00:00:00Z"),
        json!(""),
        json!(null),
        json!(1.5),
        json!([]),
    ] {
        let body = to_body(&envelope("IntentRequest", garbage.clone()));
        assert_eq!(
            verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(),
            VerifyError::InvalidTimestamp,
            "{garbage}"
        );
    }
    let mut missing = envelope("IntentRequest", json!(null));
    missing["request"].as_object_mut().unwrap().remove("timestamp");
    let body = to_body(&missing);
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(), VerifyError::MissingTimestamp);
}

#[tokio::test]
async fn body_must_be_a_json_request() {
    let (verifier, _) = verifier();
    for body in [&b"not json"[..], b"[1, 2]", b""] {
        assert_eq!(verify_signed(&verifier, "valid.pem", body, now()).await.unwrap_err(), VerifyError::BodyNotJson);
    }
    let mut no_type = envelope("IntentRequest", json!(iso(NOW_MS)));
    no_type["request"].as_object_mut().unwrap().remove("type");
    let body = to_body(&no_type);
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(), VerifyError::MissingRequestType);
    let body = to_body(&json!({"version": "1.0"}));
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(), VerifyError::MissingRequestType);
}

#[tokio::test]
async fn skill_id_must_be_allowed() {
    let (verifier, _) = verifier();
    let mut other = envelope("IntentRequest", json!(iso(NOW_MS)));
    other["context"]["System"]["application"]["applicationId"] = json!("amzn1.ask.skill.stranger");
    let body = to_body(&other);
    assert_eq!(
        verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(),
        VerifyError::SkillIdNotAllowed("amzn1.ask.skill.stranger".into())
    );
    // The context's ID wins over the session's.
    other["session"]["application"]["applicationId"] = json!(SKILL_ID);
    let body = to_body(&other);
    assert!(matches!(
        verify_signed(&verifier, "valid.pem", &body, now()).await,
        Err(VerifyError::SkillIdNotAllowed(_))
    ));
    // The second allowed ID passes.
    other["context"]["System"]["application"]["applicationId"] = json!("amzn1.ask.skill.other");
    let body = to_body(&other);
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap().skill_id, "amzn1.ask.skill.other");
}

#[tokio::test]
async fn skill_id_falls_back_to_the_session() {
    let (verifier, _) = verifier();
    let mut no_context = envelope("IntentRequest", json!(iso(NOW_MS)));
    no_context.as_object_mut().unwrap().remove("context");
    let body = to_body(&no_context);
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap().skill_id, SKILL_ID);
    no_context["session"]["application"]["applicationId"] = json!("amzn1.ask.skill.stranger");
    let body = to_body(&no_context);
    assert!(matches!(
        verify_signed(&verifier, "valid.pem", &body, now()).await,
        Err(VerifyError::SkillIdNotAllowed(_))
    ));
    no_context.as_object_mut().unwrap().remove("session");
    let body = to_body(&no_context);
    assert_eq!(verify_signed(&verifier, "valid.pem", &body, now()).await.unwrap_err(), VerifyError::MissingSkillId);
}

#[tokio::test]
async fn cached_chain_is_not_downloaded_again_but_checked_again() {
    let (verifier, fetcher) = verifier();
    let body = valid_body();
    assert!(verify_signed(&verifier, "valid.pem", &body, now()).await.is_ok());
    assert!(verify_signed(&verifier, "valid.pem", &body, now()).await.is_ok());
    assert_eq!(fetcher.calls(), 1, "the second request used the cache");
    // The cached chain at a time after the leaf's NotAfter.
    let later = to_body(&envelope("IntentRequest", json!(iso(AFTER_LEAF_MS))));
    assert_eq!(
        verify_signed(&verifier, "valid.pem", &later, at_ms(AFTER_LEAF_MS)).await.unwrap_err(),
        VerifyError::CertExpired
    );
    assert_eq!(fetcher.calls(), 1, "the expiry was found on the cached chain");
    // And the cache still answers for a good time.
    assert!(verify_signed(&verifier, "valid.pem", &body, now()).await.is_ok());
    assert_eq!(fetcher.calls(), 1);
    // A bad chain is cached too, and refused on every use.
    for _ in 0..2 {
        assert_eq!(verify_signed(&verifier, "expired.pem", &body, now()).await.unwrap_err(), VerifyError::CertExpired);
    }
    assert_eq!(fetcher.calls(), 2);
}

#[tokio::test]
async fn cache_is_bounded_and_accepts_new_urls() {
    let fetcher = FileFetcher::new();
    let verifier = Verifier::with_cache_capacity(config(), fetcher.clone(), 1).unwrap();
    let body = valid_body();
    for (file, calls) in [("valid.pem", 1), ("valid.pem", 1), ("valid-with-root.pem", 2), ("valid.pem", 3)] {
        assert!(verify_signed(&verifier, file, &body, now()).await.is_ok(), "{file}");
        assert_eq!(fetcher.calls(), calls, "after {file}");
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_requests_share_one_download() {
    let fetcher = FileFetcher::with_delay(Duration::from_millis(200));
    let verifier = Arc::new(Verifier::new(config(), fetcher.clone()).unwrap());
    let body = Arc::new(valid_body());
    let signature = Arc::new(sign(&body));
    let tasks: Vec<_> = (0..16)
        .map(|_| {
            let (verifier, body, signature) = (Arc::clone(&verifier), Arc::clone(&body), Arc::clone(&signature));
            tokio::spawn(
                async move { verifier.verify(&headers(&cert_url("valid.pem"), &signature), &body, now()).await },
            )
        })
        .collect();
    for task in tasks {
        assert_eq!(task.await.unwrap().map(|v| v.skill_id), Ok(SKILL_ID.to_owned()));
    }
    assert_eq!(fetcher.calls(), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn concurrent_requests_for_a_missing_file_all_fail() {
    let fetcher = FileFetcher::with_delay(Duration::from_millis(20));
    let verifier = Arc::new(Verifier::new(config(), fetcher.clone()).unwrap());
    let body = Arc::new(valid_body());
    let signature = Arc::new(sign(&body));
    let tasks: Vec<_> = (0..4)
        .map(|_| {
            let (verifier, body, signature) = (Arc::clone(&verifier), Arc::clone(&body), Arc::clone(&signature));
            tokio::spawn(
                async move { verifier.verify(&headers(&cert_url("missing.pem"), &signature), &body, now()).await },
            )
        })
        .collect();
    for task in tasks {
        assert_eq!(task.await.unwrap().unwrap_err(), VerifyError::FetchFailed(FetchError::Status(404)));
    }
    // Failures are not cached: every waiter tried again itself, one at a time.
    assert_eq!(fetcher.calls(), 4);
}

#[test]
fn configuration_errors() {
    let fetcher = FileFetcher::new();
    let mut cfg = config();
    cfg.skill_ids.clear();
    assert_eq!(Verifier::new(cfg, fetcher.clone()).unwrap_err(), ConfigError::NoSkillIds);
    let mut cfg = config();
    cfg.tolerance_ms = MAX_TOLERANCE_MS + 1;
    assert!(matches!(Verifier::new(cfg, fetcher.clone()), Err(ConfigError::ToleranceTooLarge { .. })));
    let cfg = VerifierConfig::new(vec![SKILL_ID.into()], vec![CertificateDer::from(b"not DER".to_vec())]);
    assert_eq!(Verifier::new(cfg, fetcher.clone()).unwrap_err(), ConfigError::NoUsableTrustRoots);
    let cfg = VerifierConfig::new(vec![SKILL_ID.into()], Vec::new());
    assert_eq!(Verifier::new(cfg, fetcher.clone()).unwrap_err(), ConfigError::NoTrustRoots);
    // A bad root beside a good one is skipped.
    let cfg = VerifierConfig::new(vec![SKILL_ID.into()], vec![CertificateDer::from(b"x".to_vec()), pki().root.clone()]);
    assert!(Verifier::new(cfg, fetcher).is_ok());
}

#[test]
fn the_verify_future_is_send() {
    fn assert_send<T: Send>(_: &T) {}
    let (verifier, _) = verifier();
    let headers = HeaderMap::new();
    let future = verifier.verify(&headers, b"", now());
    assert_send(&future);
}

#[test]
fn untrusted_root_fails_with_the_right_roots_and_passes_with_them() {
    // The rogue chain verifies once its root is trusted: the untrusted case above failed
    // for trust alone.
    let rogue_root = hrc_alexa_verify::load_trust_roots_file(&pki().path("rogue-root.pem")).unwrap();
    let cfg = VerifierConfig::new(vec![SKILL_ID.into()], rogue_root);
    let verifier = Verifier::new(cfg, FileFetcher::new()).unwrap();
    let rt = tokio::runtime::Builder::new_current_thread().enable_time().build().unwrap();
    let body = valid_body();
    assert!(rt.block_on(verify_signed(&verifier, "untrusted.pem", &body, now())).is_ok());
    assert_eq!(
        rt.block_on(verify_signed(&verifier, "valid.pem", &body, now())).unwrap_err(),
        VerifyError::UntrustedCertChain
    );
}
