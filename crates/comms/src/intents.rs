//! Operator intents: the names shared by the Alexa skill, the text channel and the
//! decision node, the mapping from an `operator_request_t` to a decision
//! [`Command`], and the text channel's parser (typed words → intent and slots).

use hrc_decision::Command;
use hrc_msgs::hrc;

/// Intent names (the skill's interaction model uses exactly these).
pub mod names {
    /// "start the job".
    pub const START_JOB: &str = "StartJobIntent";
    /// "do task {task}", slot `task` (AMAZON.NUMBER).
    pub const DO_TASK: &str = "DoTaskIntent";
    /// "continue".
    pub const CONTINUE: &str = "ContinueIntent";
    /// "go home".
    pub const GO_HOME: &str = "GoHomeIntent";
    /// "slower".
    pub const SLOWER: &str = "SlowerIntent";
    /// "faster".
    pub const FASTER: &str = "FasterIntent";
    /// "speed {percent} percent", slot `percent` (AMAZON.NUMBER).
    pub const SET_SPEED: &str = "SetSpeedIntent";
    /// "what are you doing".
    pub const STATUS: &str = "StatusIntent";
    /// "why".
    pub const WHY: &str = "WhyIntent";
    /// "skip this task".
    pub const SKIP: &str = "SkipIntent";
    /// Built-in: yes.
    pub const YES: &str = "AMAZON.YesIntent";
    /// Built-in: no.
    pub const NO: &str = "AMAZON.NoIntent";
    /// Built-in: stop.
    pub const STOP: &str = "AMAZON.StopIntent";
    /// Built-in: cancel.
    pub const CANCEL: &str = "AMAZON.CancelIntent";
    /// Built-in: pause.
    pub const PAUSE: &str = "AMAZON.PauseIntent";
    /// Built-in: resume.
    pub const RESUME: &str = "AMAZON.ResumeIntent";
    /// Built-in: repeat.
    pub const REPEAT: &str = "AMAZON.RepeatIntent";
    /// Built-in: help.
    pub const HELP: &str = "AMAZON.HelpIntent";
    /// Built-in: anything else.
    pub const FALLBACK: &str = "AMAZON.FallbackIntent";
    /// Built-in, required by the console on screen devices.
    pub const NAVIGATE_HOME: &str = "AMAZON.NavigateHomeIntent";
    /// Not an intent: the skill was opened ("Alexa, open the robot").
    pub const LAUNCH: &str = "LaunchRequest";
    /// Slot of DoTaskIntent.
    pub const SLOT_TASK: &str = "task";
    /// Slot of SetSpeedIntent.
    pub const SLOT_PERCENT: &str = "percent";
    /// Not a skill slot: the proposal the voice session last heard, added by the
    /// endpoint from the session's attributes to a yes or no.
    pub const SLOT_PROPOSAL: &str = "proposal_id";
}

/// Every intent the skill declares and the decision node acts on.
pub const SKILL_INTENTS: &[&str] = &[
    names::START_JOB,
    names::DO_TASK,
    names::CONTINUE,
    names::GO_HOME,
    names::SLOWER,
    names::FASTER,
    names::SET_SPEED,
    names::STATUS,
    names::WHY,
    names::SKIP,
    names::YES,
    names::NO,
    names::STOP,
    names::CANCEL,
    names::PAUSE,
    names::RESUME,
    names::REPEAT,
    names::HELP,
    names::FALLBACK,
    names::NAVIGATE_HOME,
];

/// Whether `intent` is one the skill declares.
pub fn is_known(intent: &str) -> bool {
    intent == names::LAUNCH || SKILL_INTENTS.contains(&intent)
}

fn slot<'a>(req: &'a hrc::OperatorRequest, name: &str) -> Option<&'a hrc::Slot> {
    req.slots.iter().find(|s| s.name == name)
}

/// A number said or typed: digits, or the words one to twenty, or "first" to "tenth".
pub fn parse_number(s: &str) -> Option<f64> {
    const WORDS: [&str; 21] = [
        "zero",
        "one",
        "two",
        "three",
        "four",
        "five",
        "six",
        "seven",
        "eight",
        "nine",
        "ten",
        "eleven",
        "twelve",
        "thirteen",
        "fourteen",
        "fifteen",
        "sixteen",
        "seventeen",
        "eighteen",
        "nineteen",
        "twenty",
    ];
    const ORDINALS: [&str; 10] =
        ["first", "second", "third", "fourth", "fifth", "sixth", "seventh", "eighth", "ninth", "tenth"];
    let s = s.trim().trim_end_matches('%').trim().to_ascii_lowercase();
    if let Ok(v) = s.parse::<f64>() {
        return v.is_finite().then_some(v);
    }
    if let Some(i) = WORDS.iter().position(|w| *w == s) {
        return Some(i as f64);
    }
    ORDINALS.iter().position(|w| *w == s).map(|i| (i + 1) as f64)
}

/// The proposal a yes or no answers, when the channel knows it (the voice endpoint keeps
/// it in the session: slot [`names::SLOT_PROPOSAL`]).
fn proposal_heard(req: &hrc::OperatorRequest) -> Option<i64> {
    slot(req, names::SLOT_PROPOSAL).and_then(|s| s.value.parse().ok()).filter(|id| *id != 0)
}

/// What the decision layer makes of a request. Unknown intents and unusable slot values
/// become [`Command::NotUnderstood`] with words that can be spoken back.
pub fn command(req: &hrc::OperatorRequest) -> Command {
    let heard = |what: &str| {
        let text = if req.text.is_empty() { what.to_owned() } else { req.text.clone() };
        Command::NotUnderstood(text)
    };
    match req.intent.as_str() {
        names::START_JOB => Command::StartJob,
        names::CONTINUE => Command::Continue,
        names::GO_HOME => Command::GoHome,
        names::SLOWER => Command::Slower,
        names::FASTER => Command::Faster,
        names::STATUS | names::LAUNCH | names::NAVIGATE_HOME => Command::Status,
        names::WHY => Command::Why,
        names::SKIP => Command::Skip,
        names::YES => Command::Yes(proposal_heard(req)),
        names::NO => Command::No(proposal_heard(req)),
        names::STOP => Command::Stop,
        names::CANCEL => Command::Cancel,
        names::PAUSE => Command::Pause,
        names::RESUME => Command::Resume,
        names::REPEAT => Command::Repeat,
        names::HELP => Command::Help,
        names::DO_TASK => match slot(req, names::SLOT_TASK) {
            Some(s) => {
                let v = if s.resolved_id.is_empty() { &s.value } else { &s.resolved_id };
                match parse_number(v) {
                    Some(n) if n >= 1.0 && n.fract() == 0.0 && n <= 1000.0 => Command::DoTask(n as usize - 1),
                    _ => heard(&format!("task {}", s.value)),
                }
            }
            None => heard("do a task, but which one"),
        },
        names::SET_SPEED => match slot(req, names::SLOT_PERCENT).and_then(|s| parse_number(&s.value)) {
            Some(p) => Command::SetSpeed(p / 100.0),
            None => heard("a speed"),
        },
        names::FALLBACK => heard(""),
        other => heard(other),
    }
}

/// The text channel: typed words to an intent and its slots (a small keyword grammar
/// with the same intents as the skill; anything else is the fallback intent).
pub fn parse_text(text: &str) -> (String, Vec<hrc::Slot>) {
    let lower: String =
        text.to_lowercase().chars().map(|c| if c.is_alphanumeric() || c == '%' { c } else { ' ' }).collect();
    let words: Vec<&str> = lower.split_whitespace().collect();
    let has = |w: &str| words.contains(&w);
    let phrase = |p: &str| format!(" {} ", words.join(" ")).contains(&format!(" {p} "));
    let number_after = |keys: &[&str]| {
        words.windows(2).find(|w| keys.contains(&w[0])).and_then(|w| parse_number(w[1]).map(|_| w[1].to_owned()))
    };
    let slot = |name: &str, value: String| hrc::Slot { name: name.into(), value, resolved_id: String::new() };
    let intent = |n: &str| (n.to_owned(), Vec::new());
    if words.is_empty() {
        return intent(names::FALLBACK);
    }
    if words[0] == "why" {
        return intent(names::WHY);
    }
    if matches!(words[0], "yes" | "yeah" | "yep" | "sure" | "ok" | "okay") || phrase("go ahead") || phrase("do it") {
        return intent(names::YES);
    }
    if matches!(words[0], "no" | "nope") || phrase("don t") {
        return intent(names::NO);
    }
    if has("stop") || has("halt") {
        return intent(names::STOP);
    }
    if has("cancel") {
        return intent(names::CANCEL);
    }
    if has("pause") || words == ["wait"] {
        return intent(names::PAUSE);
    }
    if has("resume") {
        return intent(names::RESUME);
    }
    if has("skip") || phrase("leave it") {
        return intent(names::SKIP);
    }
    if (has("start") || has("begin") || has("run")) && (has("job") || words.len() == 1) {
        return intent(names::START_JOB);
    }
    if let Some(n) = number_after(&["task", "part"]) {
        return (names::DO_TASK.into(), vec![slot(names::SLOT_TASK, n)]);
    }
    if let Some(p) = number_after(&["speed", "to", "at"])
        .or_else(|| words.windows(2).find(|w| w[1] == "percent" || w[1] == "%").map(|w| w[0].to_owned()))
        && (has("speed") || has("percent") || lower.contains('%'))
    {
        return (names::SET_SPEED.into(), vec![slot(names::SLOT_PERCENT, p)]);
    }
    if has("slower") || phrase("slow down") {
        return intent(names::SLOWER);
    }
    if has("faster") || phrase("speed up") {
        return intent(names::FASTER);
    }
    if has("home") {
        return intent(names::GO_HOME);
    }
    if has("continue") || has("next") || phrase("carry on") || phrase("go on") || phrase("keep going") {
        return intent(names::CONTINUE);
    }
    if has("repeat") || phrase("say again") || phrase("say that again") {
        return intent(names::REPEAT);
    }
    if has("why") {
        return intent(names::WHY);
    }
    if has("status") || phrase("what are you doing") || phrase("going on") {
        return intent(names::STATUS);
    }
    if has("help") {
        return intent(names::HELP);
    }
    intent(names::FALLBACK)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn req(text: &str) -> hrc::OperatorRequest {
        let (intent, slots) = parse_text(text);
        hrc::OperatorRequest { intent, num_slots: slots.len() as i8, slots, text: text.into(), ..Default::default() }
    }

    #[test]
    fn typed_requests_map_to_commands() {
        let cases: &[(&str, Command)] = &[
            ("yes", Command::Yes(None)),
            ("Yes, go ahead.", Command::Yes(None)),
            ("no", Command::No(None)),
            ("stop!", Command::Stop),
            ("cancel", Command::Cancel),
            ("pause", Command::Pause),
            ("resume", Command::Resume),
            ("start the job", Command::StartJob),
            ("do task 2", Command::DoTask(1)),
            ("pick part three", Command::DoTask(2)),
            ("set the speed to 40 percent", Command::SetSpeed(0.4)),
            ("40 %", Command::SetSpeed(0.4)),
            ("slower please", Command::Slower),
            ("speed up", Command::Faster),
            ("go home", Command::GoHome),
            ("continue", Command::Continue),
            ("next task", Command::Continue),
            ("repeat", Command::Repeat),
            ("why?", Command::Why),
            ("what are you doing", Command::Status),
            ("help", Command::Help),
            ("skip this task", Command::Skip),
        ];
        for (text, want) in cases {
            assert_eq!(&command(&req(text)), want, "{text:?} → {:?}", parse_text(text));
        }
        assert_eq!(command(&req("paint it blue")), Command::NotUnderstood("paint it blue".into()));
        assert_eq!(command(&req("do task zero")), Command::NotUnderstood("do task zero".into()));
    }

    #[test]
    fn alexa_slots_and_resolutions_are_used() {
        let mut r = hrc::OperatorRequest { intent: names::DO_TASK.into(), ..Default::default() };
        r.slots.push(hrc::Slot { name: "task".into(), value: "the second".into(), resolved_id: "2".into() });
        assert_eq!(command(&r), Command::DoTask(1));
        r.slots[0] = hrc::Slot { name: "task".into(), value: "?".into(), resolved_id: String::new() };
        assert_eq!(command(&r), Command::NotUnderstood("task ?".into()));
        r.slots.clear();
        assert!(matches!(command(&r), Command::NotUnderstood(_)));
        let mut yes = hrc::OperatorRequest { intent: names::YES.into(), ..Default::default() };
        yes.slots.push(hrc::Slot { name: names::SLOT_PROPOSAL.into(), value: "42".into(), resolved_id: String::new() });
        assert_eq!(command(&yes), Command::Yes(Some(42)));
        let unknown = hrc::OperatorRequest { intent: "OrderPizzaIntent".into(), ..Default::default() };
        assert_eq!(command(&unknown), Command::NotUnderstood("OrderPizzaIntent".into()));
        for i in
            SKILL_INTENTS.iter().filter(|i| **i != names::FALLBACK && **i != names::DO_TASK && **i != names::SET_SPEED)
        {
            let r = hrc::OperatorRequest { intent: (*i).into(), ..Default::default() };
            assert!(!matches!(command(&r), Command::NotUnderstood(_)), "{i} is not handled");
        }
    }
}
