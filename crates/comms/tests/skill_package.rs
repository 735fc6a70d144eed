//! The shipped skill package and the endpoint agree: the same intents, the same slots,
//! and every sample utterance, typed into the text channel, means the same intent.

use std::collections::BTreeSet;
use std::path::PathBuf;

use hrc_comms::intents::{self, SKILL_INTENTS, names};
use serde_json::Value;

fn read(rel: &str) -> Value {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..").join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn model() -> Value {
    read("skill-package/interactionModels/custom/en-US.json")
}

#[test]
fn the_model_declares_exactly_the_intents_the_endpoint_handles() {
    let m = model();
    let lm = &m["interactionModel"]["languageModel"];
    let declared: BTreeSet<&str> =
        lm["intents"].as_array().expect("intents").iter().map(|i| i["name"].as_str().expect("name")).collect();
    let handled: BTreeSet<&str> = SKILL_INTENTS.iter().copied().collect();
    assert_eq!(declared, handled);
    for required in [names::YES, names::NO, names::STOP, names::CANCEL, names::HELP, names::FALLBACK] {
        assert!(declared.contains(required), "{required} must be in the model");
    }
    let inv = lm["invocationName"].as_str().expect("invocation name");
    assert!(inv.split(' ').count() >= 2 && inv == inv.to_lowercase(), "{inv:?}");
}

#[test]
fn slots_match_and_every_sample_types_into_the_same_intent() {
    let m = model();
    let mut seen = BTreeSet::new();
    for i in m["interactionModel"]["languageModel"]["intents"].as_array().expect("intents") {
        let name = i["name"].as_str().expect("name");
        let slots: Vec<&str> = i["slots"]
            .as_array()
            .map(|s| s.iter().map(|x| x["name"].as_str().expect("slot name")).collect())
            .unwrap_or_default();
        match name {
            names::DO_TASK => assert_eq!(slots, [names::SLOT_TASK]),
            names::SET_SPEED => assert_eq!(slots, [names::SLOT_PERCENT]),
            _ => assert!(slots.is_empty(), "{name} has slots {slots:?} the endpoint ignores"),
        }
        for s in i["samples"].as_array().expect("samples") {
            let sample = s.as_str().expect("sample");
            assert!(seen.insert(sample.to_owned()), "sample {sample:?} appears twice");
            // Every {slot} names a declared slot.
            let mut rest = sample;
            while let Some(a) = rest.find('{') {
                let b = rest[a..].find('}').expect("closing brace") + a;
                assert!(slots.contains(&&rest[a + 1..b]), "{name}: {sample:?} uses an undeclared slot");
                rest = &rest[b + 1..];
            }
            let typed = sample.replace("{task}", "2").replace("{percent}", "40");
            let (intent, slots) = intents::parse_text(&typed);
            assert_eq!(intent, name, "the text channel reads {typed:?} as {intent}");
            if name == names::DO_TASK {
                assert_eq!(slots[0].value, "2");
            }
        }
    }
}

#[test]
fn the_manifest_points_at_an_https_endpoint() {
    let s = read("skill-package/skill.json");
    let ep = &s["manifest"]["apis"]["custom"]["endpoint"];
    assert!(ep["uri"].as_str().expect("uri").starts_with("https://"));
    assert!(["SelfSigned", "Wildcard", "Trusted"].contains(&ep["sslCertificateType"].as_str().expect("type")));
    let phrases =
        s["manifest"]["publishingInformation"]["locales"]["en-US"]["examplePhrases"].as_array().expect("phrases");
    let inv = model()["interactionModel"]["languageModel"]["invocationName"].as_str().expect("inv").to_owned();
    assert!(
        phrases.iter().all(|p| p.as_str().expect("phrase").contains(&inv)),
        "example phrases use the invocation name"
    );
}
