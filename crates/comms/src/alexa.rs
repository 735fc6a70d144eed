//! The Alexa custom-skill JSON: what the endpoint reads from a request envelope and the
//! response envelope it writes. Read tolerantly (unknown fields ignored, missing optional
//! parts allowed); anything the endpoint cannot act on is a value, not a panic.

use serde_json::{Value, json};

/// A slot of an intent.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Slot {
    /// Slot name.
    pub name: String,
    /// What was heard (may be empty).
    pub value: String,
    /// The canonical id from entity resolution (`ER_SUCCESS_MATCH`), or empty.
    pub resolved_id: String,
}

/// What the request asks for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum RequestKind {
    /// The skill was opened.
    Launch,
    /// An intent with its slots.
    Intent {
        /// Intent name.
        name: String,
        /// Its slots.
        slots: Vec<Slot>,
    },
    /// Alexa asks whether the skill could handle this intent (no side effects).
    CanFulfill {
        /// Intent name.
        name: String,
        /// Its slots.
        slots: Vec<Slot>,
    },
    /// The session ended (reply content is ignored).
    SessionEnded {
        /// `USER_INITIATED`, `ERROR`, `EXCEEDED_MAX_REPROMPTS`.
        reason: String,
        /// The error message, when there is one.
        error: String,
    },
    /// Any other request type (answered with an empty 200).
    Other(String),
}

/// The parts of a request envelope the endpoint uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct AlexaRequest {
    /// `request.requestId`.
    pub request_id: String,
    /// `session.sessionId` (empty without a session).
    pub session_id: String,
    /// `request.locale`.
    pub locale: String,
    /// The proposal this session last heard (`session.attributes.proposalId`, set by
    /// [`speak_proposal`]).
    pub proposal_id: Option<i64>,
    /// What it asks.
    pub kind: RequestKind,
}

/// A request envelope that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct EnvelopeError(pub &'static str);

impl std::fmt::Display for EnvelopeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.0)
    }
}

impl std::error::Error for EnvelopeError {}

fn text(v: Option<&Value>) -> String {
    v.and_then(Value::as_str).unwrap_or_default().to_owned()
}

fn slots(intent: &Value) -> Vec<Slot> {
    let Some(map) = intent.get("slots").and_then(Value::as_object) else { return Vec::new() };
    let mut out: Vec<Slot> = map
        .iter()
        .map(|(key, s)| {
            let resolved_id = s
                .pointer("/resolutions/resolutionsPerAuthority")
                .and_then(Value::as_array)
                .and_then(|auths| {
                    auths.iter().find(|a| a.pointer("/status/code").and_then(Value::as_str) == Some("ER_SUCCESS_MATCH"))
                })
                .and_then(|a| a.pointer("/values/0/value"))
                .map(|v| {
                    let id = text(v.get("id"));
                    if id.is_empty() { text(v.get("name")) } else { id }
                })
                .unwrap_or_default();
            let name = s.get("name").and_then(Value::as_str).unwrap_or(key).to_owned();
            // Newer envelopes also carry `slotValue` (Simple, or List for multi-value
            // slots); `value` may then be absent.
            let mut value = text(s.get("value"));
            if value.is_empty() {
                value = text(s.pointer("/slotValue/value").or_else(|| s.pointer("/slotValue/values/0/value")));
            }
            Slot { name, value, resolved_id }
        })
        .collect();
    out.sort_by(|a, b| a.name.cmp(&b.name));
    out
}

impl AlexaRequest {
    /// Reads a request envelope.
    pub fn from_envelope(v: &Value) -> Result<AlexaRequest, EnvelopeError> {
        let request = v.get("request").filter(|r| r.is_object()).ok_or(EnvelopeError("no request object"))?;
        let kind = request.get("type").and_then(Value::as_str).ok_or(EnvelopeError("no request type"))?;
        let intent_of = || -> Result<(String, Vec<Slot>), EnvelopeError> {
            let intent = request.get("intent").filter(|i| i.is_object()).ok_or(EnvelopeError("no intent"))?;
            let name = intent.get("name").and_then(Value::as_str).ok_or(EnvelopeError("no intent name"))?;
            Ok((name.to_owned(), slots(intent)))
        };
        let kind = match kind {
            "LaunchRequest" => RequestKind::Launch,
            "IntentRequest" => {
                let (name, slots) = intent_of()?;
                RequestKind::Intent { name, slots }
            }
            "CanFulfillIntentRequest" => {
                let (name, slots) = intent_of()?;
                RequestKind::CanFulfill { name, slots }
            }
            "SessionEndedRequest" => RequestKind::SessionEnded {
                reason: text(request.get("reason")),
                error: text(request.pointer("/error/message")),
            },
            other => RequestKind::Other(other.to_owned()),
        };
        Ok(AlexaRequest {
            request_id: text(request.get("requestId")),
            session_id: text(v.pointer("/session/sessionId")),
            locale: text(request.get("locale")),
            proposal_id: v.pointer("/session/attributes/proposalId").and_then(Value::as_i64),
            kind,
        })
    }
}

/// Alexa's limit on spoken text, characters.
pub const MAX_SPEECH_CHARS: usize = 8000;

fn clip(s: &str) -> &str {
    match s.char_indices().nth(MAX_SPEECH_CHARS) {
        Some((i, _)) => &s[..i],
        None => s,
    }
}

/// A response that speaks `speech`; with `reprompt` the session stays open (the robot
/// waits for an answer), without it the session ends unless `keep_open`.
pub fn speak(speech: &str, reprompt: Option<&str>, keep_open: bool) -> Value {
    let mut response = json!({
        "outputSpeech": { "type": "PlainText", "text": clip(speech) },
        "shouldEndSession": !(keep_open || reprompt.is_some()),
    });
    if let Some(r) = reprompt {
        response["reprompt"] = json!({ "outputSpeech": { "type": "PlainText", "text": clip(r) } });
    }
    json!({ "version": "1.0", "sessionAttributes": {}, "response": response })
}

/// A proposal: the session stays open with `reprompt`, and remembers which proposal the
/// operator heard, so that the yes or no answers that one.
pub fn speak_proposal(speech: &str, reprompt: &str, proposal_id: i64) -> Value {
    let mut v = speak(speech, Some(reprompt), false);
    v["sessionAttributes"] = json!({ "proposalId": proposal_id });
    v
}

/// The empty response (SessionEndedRequest, unknown request types).
pub fn empty() -> Value {
    json!({ "version": "1.0", "response": {} })
}

/// The answer to a CanFulfillIntentRequest.
pub fn can_fulfill(known: bool, slots: &[(String, bool)]) -> Value {
    let yes_no = |b: bool| if b { "YES" } else { "NO" };
    let mut s = serde_json::Map::new();
    for (name, ok) in slots {
        s.insert(name.clone(), json!({ "canUnderstand": yes_no(*ok), "canFulfill": yes_no(*ok) }));
    }
    json!({
        "version": "1.0",
        "response": { "canFulfillIntent": { "canFulfill": yes_no(known), "slots": Value::Object(s) } }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_intents_slots_and_resolutions() {
        let v: Value = serde_json::from_str(
            r#"{"version":"1.0","session":{"new":false,"sessionId":"s1","application":{"applicationId":"a"}},
            "request":{"type":"IntentRequest","requestId":"r1","timestamp":"2026-12-14T06:00:00Z","locale":"en-US",
            "intent":{"name":"DoTaskIntent","confirmationStatus":"NONE","slots":{"task":{"name":"task","value":"the second",
            "resolutions":{"resolutionsPerAuthority":[{"authority":"x","status":{"code":"ER_SUCCESS_NO_MATCH"}},
            {"authority":"y","status":{"code":"ER_SUCCESS_MATCH"},"values":[{"value":{"name":"two","id":"2"}}]}]}}}}}}"#,
        )
        .unwrap();
        let r = AlexaRequest::from_envelope(&v).unwrap();
        assert_eq!(r.session_id, "s1");
        assert_eq!(r.proposal_id, None);
        assert_eq!(
            r.kind,
            RequestKind::Intent {
                name: "DoTaskIntent".into(),
                slots: vec![Slot { name: "task".into(), value: "the second".into(), resolved_id: "2".into() }]
            }
        );
    }

    #[test]
    fn reads_slot_values_of_simple_and_list_slot_value_forms() {
        let v: Value = serde_json::from_str(
            r#"{"request":{"type":"IntentRequest","intent":{"name":"DoTaskIntent","slots":{
            "task":{"name":"task","slotValue":{"type":"List","values":[{"type":"Simple","value":"3"},{"type":"Simple","value":"1"}]}},
            "percent":{"name":"percent","slotValue":{"type":"Simple","value":"40"}}}}}}"#,
        )
        .unwrap();
        let RequestKind::Intent { slots, .. } = AlexaRequest::from_envelope(&v).unwrap().kind else { panic!() };
        assert_eq!(slots[0], Slot { name: "percent".into(), value: "40".into(), resolved_id: String::new() });
        assert_eq!(slots[1].value, "3", "the first value of a list");
    }

    #[test]
    fn tolerates_missing_parts_and_names_what_is_missing() {
        let v: Value = serde_json::from_str(r#"{"request":{"type":"SessionEndedRequest"}}"#).unwrap();
        let r = AlexaRequest::from_envelope(&v).unwrap();
        assert_eq!(r.kind, RequestKind::SessionEnded { reason: String::new(), error: String::new() });
        let v: Value = serde_json::from_str(r#"{"request":{"type":"AudioPlayer.PlaybackStarted"}}"#).unwrap();
        assert_eq!(
            AlexaRequest::from_envelope(&v).unwrap().kind,
            RequestKind::Other("AudioPlayer.PlaybackStarted".into())
        );
        for (body, why) in [
            (r#"{}"#, "no request object"),
            (r#"{"request":[]}"#, "no request object"),
            (r#"{"request":{}}"#, "no request type"),
            (r#"{"request":{"type":"IntentRequest"}}"#, "no intent"),
            (r#"{"request":{"type":"IntentRequest","intent":{}}}"#, "no intent name"),
        ] {
            let v: Value = serde_json::from_str(body).unwrap();
            assert_eq!(AlexaRequest::from_envelope(&v).unwrap_err().0, why, "{body}");
        }
    }

    #[test]
    fn a_proposal_is_remembered_in_the_session() {
        let r = speak_proposal("Shall I?", "Yes or no?", 77);
        assert_eq!(r["sessionAttributes"]["proposalId"], 77);
        assert_eq!(r["response"]["shouldEndSession"], false);
        // Alexa returns the attributes with the next request of the session.
        let mut next = request_envelope("a", "s", "r", "2026-12-14T06:00:00Z", Some(("AMAZON.YesIntent", &[])));
        next["session"]["attributes"] = r["sessionAttributes"].clone();
        assert_eq!(AlexaRequest::from_envelope(&next).unwrap().proposal_id, Some(77));
    }

    #[test]
    fn responses_keep_the_session_open_only_when_asked() {
        let r = speak("Shall I?", Some("Please say yes or no."), false);
        assert_eq!(r["response"]["shouldEndSession"], false);
        assert_eq!(r["response"]["reprompt"]["outputSpeech"]["text"], "Please say yes or no.");
        let r = speak("Stopped.", None, false);
        assert_eq!(r["response"]["shouldEndSession"], true);
        assert!(r["response"].get("reprompt").is_none());
        let long = "a".repeat(9000);
        let r = speak(&long, None, true);
        assert_eq!(r["response"]["outputSpeech"]["text"].as_str().unwrap().len(), MAX_SPEECH_CHARS);
        assert_eq!(r["response"]["shouldEndSession"], false);
    }
}

/// A request envelope as Alexa sends it (the scripted operator and the tests speak to
/// the endpoint with these). `intent = None` makes a LaunchRequest.
pub fn request_envelope(
    skill_id: &str,
    session_id: &str,
    request_id: &str,
    timestamp: &str,
    intent: Option<(&str, &[(&str, &str)])>,
) -> Value {
    let request = match intent {
        None => json!({ "type": "LaunchRequest", "requestId": request_id, "timestamp": timestamp, "locale": "en-US" }),
        Some((name, slots)) => {
            let mut s = serde_json::Map::new();
            for (n, v) in slots {
                s.insert((*n).to_owned(), json!({ "name": n, "value": v, "confirmationStatus": "NONE" }));
            }
            json!({
                "type": "IntentRequest", "requestId": request_id, "timestamp": timestamp, "locale": "en-US",
                "dialogState": "COMPLETED",
                "intent": { "name": name, "confirmationStatus": "NONE", "slots": Value::Object(s) }
            })
        }
    };
    json!({
        "version": "1.0",
        "session": {
            "new": false, "sessionId": session_id,
            "application": { "applicationId": skill_id },
            "attributes": {}, "user": { "userId": "amzn1.ask.account.scripted" }
        },
        "context": { "System": {
            "application": { "applicationId": skill_id },
            "user": { "userId": "amzn1.ask.account.scripted" },
            "device": { "deviceId": "scripted", "supportedInterfaces": {} },
            "apiEndpoint": "https://api.amazonalexa.com"
        } },
        "request": request
    })
}

/// ISO-8601 UTC time of a Unix time in seconds (the `request.timestamp` format).
pub fn iso8601(unix_s: i64) -> String {
    let days = unix_s.div_euclid(86_400);
    let secs = unix_s.rem_euclid(86_400);
    // Civil date from days since 1970-01-01 (proleptic Gregorian).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", secs / 3600, secs / 60 % 60, secs % 60)
}

#[cfg(test)]
mod time_tests {
    #[test]
    fn iso8601_of_known_instants() {
        assert_eq!(super::iso8601(0), "1970-01-01T00:00:00Z");
        assert_eq!(super::iso8601(951_782_400), "2000-02-29T00:00:00Z");
        assert_eq!(super::iso8601(1_797_228_425), "2026-12-14T06:07:05Z");
    }
}
