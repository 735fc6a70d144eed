#![no_main]
// Whatever is typed into `hrc shell`: parsed to an intent that the skill declares (or
// the fallback), and mapped to a command, without a panic.
use hrc_msgs::hrc;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let (intent, slots) = hrc_comms::intents::parse_text(text);
    assert!(hrc_comms::intents::is_known(&intent), "{text:?} -> {intent}");
    let req = hrc::OperatorRequest { intent, num_slots: slots.len() as i8, slots, text: text.into(), ..Default::default() };
    let _ = hrc_comms::intents::command(&req);
});
