#![no_main]
// Any JSON body: reading the envelope, mapping its intent and slots to a decision
// command, and writing the spoken answer never panic.
use hrc_comms::alexa::{self, AlexaRequest, RequestKind};
use hrc_msgs::hrc;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(v) = serde_json::from_slice::<serde_json::Value>(data) else { return };
    let Ok(r) = AlexaRequest::from_envelope(&v) else { return };
    if let RequestKind::Intent { name, slots } | RequestKind::CanFulfill { name, slots } = &r.kind {
        let slots: Vec<hrc::Slot> = slots
            .iter()
            .map(|s| hrc::Slot { name: s.name.clone(), value: s.value.clone(), resolved_id: s.resolved_id.clone() })
            .collect();
        let req = hrc::OperatorRequest { intent: name.clone(), num_slots: slots.len() as i8, slots, ..Default::default() };
        let _ = hrc_comms::intents::command(&req);
        let out = alexa::speak(name, Some(&r.session_id), false);
        assert!(out["response"]["outputSpeech"]["text"].as_str().is_some_and(|t| t.chars().count() <= alexa::MAX_SPEECH_CHARS));
    }
});
