//! End to end over real HTTP and the real bus: the whole cell (simulated UR10e, live
//! controller, MuJoCo twin, decision node, verified Alexa endpoint) on a private memq
//! bus, and an operator that sends signed Alexa request envelopes to the endpoint.

use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::Ordering;
use std::time::{Duration, Instant};

use hrc_bus::{AnyOnChannel, Lcm, Subscription};
use hrc_cell::cell::{CellOptions, CellReport, DecisionReport, RunningCell, start_cell};
use hrc_cell::job::JobScenario;
use hrc_cell::operator::Voice;
use hrc_comms::intents::names;
use hrc_comms::signer::LocalSigner;
use hrc_decision::Mode;
use hrc_msgs::{AnyMessage, channels, hrc};
use hrc_node::Shutdown;

mod common;
use common::{continue_to_execute, wait_phase};

/// One pick and one place; the TurtleBot stands beside the place from the start, so the
/// place needs a relaxation.
const BLOCKED_PLACE: &str = r#"
name = "blocked place"
mode = "bidirectional"
[prediction]
horizon_s = 8.0
max_alternatives = 4
[[tasks]]
name = "part 1"
pick_site = "pick"
place_site = "place_2"
[[tasks]]
name = "part 2"
pick_site = "pick"
place_site = "place_3"
[[bodies]]
name = "turtlebot"
position_m = [-0.55, 0.22, 0.096]
[[bodies]]
name = "operator_hand"
position_m = [-1.35, 0.9, 0.30]
"#;

struct Cell {
    lcm: Lcm,
    stop: Shutdown,
    endpoint: SocketAddr,
    signer: Arc<LocalSigner>,
    running: Option<RunningCell>,
    rt: tokio::runtime::Runtime,
    voice: Voice,
}

fn signer() -> Arc<LocalSigner> {
    let dir =
        std::env::temp_dir().join(format!("hrc-e2e-signer-{}-{:?}", std::process::id(), std::thread::current().id()));
    let s = LocalSigner::generate(&dir, "amzn1.ask.skill.e2e").expect("the test signer");
    let _ = std::fs::remove_dir_all(&dir);
    Arc::new(s)
}

impl Cell {
    fn start(mode: Mode) -> Cell {
        let scenario = JobScenario::from_toml(BLOCKED_PLACE, "e2e").expect("scenario");
        let signer = signer();
        let lcm = Lcm::new(Some("memq://")).expect("memq");
        let stop = Shutdown::new();
        let endpoint = hrc_comms::EndpointConfig::new(Some(Arc::new(signer.verifier().expect("verifier"))));
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
        let endpoint_addr = listener.local_addr().expect("address");
        let mut opts = CellOptions::new(scenario, mode, endpoint, listener).expect("options");
        opts.twin_threads = 1;
        // Returns when every node has announced on the bus that it runs.
        let running = start_cell(opts, &lcm, &stop).expect("the cell comes up");
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
        let voice = Voice::new(endpoint_addr, Some(signer.clone()));
        Cell { lcm, stop, endpoint: endpoint_addr, signer, running: Some(running), rt, voice }
    }

    fn say(&mut self, intent: &str, slots: &[(&str, &str)]) -> (u16, String, bool) {
        self.rt.block_on(self.voice.say(Some((intent, slots)))).expect("the endpoint answers")
    }

    fn finish(mut self) -> (CellReport, DecisionReport) {
        self.stop.set();
        let report = self.running.take().expect("running").join().expect("the cell ran");
        let decision = report.decision.clone().expect("the decision layer ran here");
        (report, decision)
    }
}

fn start_job(c: &mut Cell, states: &Subscription<hrc::DecisionState>) {
    let (status, text, _) = c.say(names::START_JOB, &[]);
    assert_eq!(status, 200, "{text}");
    assert!(text.starts_with("Starting blocked place"), "{text}");
    wait_phase(states, hrc::DecisionState::STATE_IDLE, 20.0);
}

#[test]
fn a_blocked_place_is_explained_proposed_accepted_and_done_within_the_relaxed_limit() {
    let mut c = Cell::start(Mode::Bidirectional);
    let states = c.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 4096).expect("sub");
    let tasks = c.lcm.subscribe::<hrc::ActiveTask>(channels::ACTIVE_TASK, 4096).expect("sub");
    let speech = c.lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 4096).expect("sub");
    start_job(&mut c, &states);
    let (_, text, _) = c.say(names::CONTINUE, &[]);
    assert_eq!(text, "OK, I will pick part 1.", "the pick is checked and feasible");
    let s = wait_phase(&states, hrc::DecisionState::STATE_PROPOSE, 60.0);
    assert_ne!(s.pending_proposal_id, 0);
    // The proposal was announced (no voice session asked for it) with the reason.
    let mut proposal = None;
    while let Some(Ok(u)) = speech.try_recv() {
        if u.msg.kind == hrc::RobotUtterance::KIND_PROPOSAL {
            proposal = Some(u.msg);
        }
    }
    let proposal = proposal.expect("a proposal on the bus");
    assert_eq!(proposal.reply_to, 0);
    assert!(proposal.expects_answer && proposal.proposal_id == s.pending_proposal_id);
    assert!(proposal.text.contains("turtlebot") && proposal.text.ends_with("Shall I?"), "{}", proposal.text);
    // No voice session asked for it: the next yes, from a new request, resolves it.
    let (status, text, open) = c.say(names::YES, &[]);
    assert_eq!(status, 200);
    assert!(text.contains("place part 1") && text.contains("that way"), "{text}");
    assert!(!open, "a plain confirmation ends the session");
    // The relaxed task as commanded (published with the reply; it may be dispatched a
    // moment after the reply arrived).
    let mut relaxed = None;
    let deadline = Instant::now() + Duration::from_secs(2);
    while relaxed.is_none() && Instant::now() < deadline {
        if let Ok(Some(Ok(t))) = tasks.recv_timeout(Duration::from_millis(50))
            && t.msg.limits.iter().any(|l| l.relaxed && l.name == "clearance:turtlebot")
        {
            relaxed = Some(t.msg);
        }
    }
    let relaxed = relaxed.expect("the accepted alternative is commanded");
    let limit = relaxed.limits.iter().find(|l| l.name == "clearance:turtlebot").expect("limit");
    assert!(limit.value < limit.nominal && limit.value >= 0.05, "{limit:?}");
    let ended = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        wait_phase(&states, hrc::DecisionState::STATE_JOB_END, 90.0);
    }));
    if ended.is_err() {
        let said: Vec<String> =
            std::iter::from_fn(|| speech.try_recv()).filter_map(|u| u.ok()).map(|u| u.msg.text).collect();
        panic!("the job did not end; the robot said {said:#?}");
    }
    let (report, d) = c.finish();
    assert_eq!(d.done, vec![true, true]);
    assert_eq!(d.stats.relaxations_accepted, 1);
    assert_eq!(report.contact_steps, 0, "no contact");
    // The relaxed motion never came closer than its own limit (1 mm for the plant's
    // tracking, the tolerance the control layer's safety test states).
    let during = report
        .min_clearance_by_task
        .iter()
        .filter(|(id, _)| *id == relaxed.task_id)
        .map(|(_, m)| *m)
        .fold(f64::INFINITY, f64::min);
    assert!(during.is_finite(), "the relaxed task ran");
    assert!(during >= limit.value - 1e-3, "clearance {during} m below the agreed {} m", limit.value);
    assert!(report.min_clearance_m >= 0.05 - 1e-3, "never below the floor: {}", report.min_clearance_m);
    assert_eq!(report.endpoint.refused.load(Ordering::Relaxed), 0);
}

#[test]
fn no_returns_to_idle_and_continue_asks_again() {
    let mut c = Cell::start(Mode::Bidirectional);
    let states = c.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 4096).expect("sub");
    start_job(&mut c, &states);
    c.say(names::CONTINUE, &[]);
    wait_phase(&states, hrc::DecisionState::STATE_PROPOSE, 60.0);
    let (_, text, _) = c.say(names::NO, &[]);
    assert!(text.contains("will not do it"), "{text}");
    let s = wait_phase(&states, hrc::DecisionState::STATE_IDLE, 5.0);
    assert_eq!(s.pending_proposal_id, 0);
    // Continue checks the same place again: the same question comes back as the reply.
    let (_, text, open) = c.say(names::CONTINUE, &[]);
    assert!(text.ends_with("Shall I?") && open, "{text} (open {open})");
    let (_, d) = c.finish();
    assert_eq!(d.done, vec![false, false]);
    assert_eq!(d.stats.proposals_rejected, 1);
}

#[test]
fn stop_commands_zero_within_two_control_periods() {
    let mut c = Cell::start(Mode::Bidirectional);
    let states = c.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 4096).expect("sub");
    let checks = c.lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 256).expect("sub");
    start_job(&mut c, &states);
    // Tasks and commands in one queue, in bus order.
    let bus: Subscription<AnyOnChannel> =
        c.lcm.subscribe_as("HRC_ACTIVE_TASK|HRC_JOINT_VELOCITY_COMMAND", 1 << 16).expect("sub");
    continue_to_execute(&states, &checks, || {
        c.say(names::CONTINUE, &[]);
    });
    std::thread::sleep(Duration::from_millis(500));
    let (status, text, open) = c.say(names::STOP, &[]);
    assert_eq!((status, text.as_str(), open), (200, "Stopped.", false));
    std::thread::sleep(Duration::from_millis(300));
    let mut stop_id = None;
    let mut moving_before = false;
    let mut nonzero_after = 0;
    let mut zero_after = 0;
    let mut seen = 0;
    while let Some(m) = bus.try_recv() {
        seen += 1;
        let Ok(m) = m else { panic!("undecodable: {m:?}") };
        match m.msg.0 {
            AnyMessage::ActiveTask(t) if t.kind == hrc::ActiveTask::KIND_NONE => stop_id = Some(t.task_id),
            AnyMessage::JointVelocityCommand(cmd) => {
                let moving = cmd.qd_radps.iter().any(|v| *v != 0.0);
                if stop_id.is_none() {
                    moving_before |= moving;
                } else if moving {
                    nonzero_after += 1;
                } else {
                    zero_after += 1;
                    assert!(
                        cmd.task_id == stop_id.unwrap_or(0) || nonzero_after <= 2,
                        "zero for another reason: {cmd:?}"
                    );
                }
            }
            _ => {}
        }
    }
    eprintln!("stop: {nonzero_after} moving command(s) after the stop task, then {zero_after} zero ({seen} messages)");
    assert!(moving_before, "the arm was moving when stopped ({seen} messages)");
    assert!(stop_id.is_some(), "the stop task was published");
    assert!(nonzero_after <= 2, "{nonzero_after} moving commands after the stop");
    assert!(zero_after > 50, "zero from then on ({zero_after} zero commands)");
    wait_phase(&states, hrc::DecisionState::STATE_STOPPED, 2.0);
    c.finish();
}

#[test]
fn a_request_while_executing_is_queued() {
    let mut c = Cell::start(Mode::Bidirectional);
    let states = c.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 4096).expect("sub");
    let checks = c.lcm.subscribe::<hrc::PredictionResult>(channels::PREDICTION_RESULT, 256).expect("sub");
    start_job(&mut c, &states);
    continue_to_execute(&states, &checks, || {
        c.say(names::CONTINUE, &[]);
    });
    let (status, text, _) = c.say(names::DO_TASK, &[(names::SLOT_TASK, "2")]);
    assert_eq!(status, 200);
    assert_eq!(text, "I will do part 2 after the current move.");
    let deadline = Instant::now() + Duration::from_secs(2);
    let mut queued = 0;
    while Instant::now() < deadline && queued == 0 {
        if let Ok(Some(Ok(s))) = states.recv_timeout(Duration::from_millis(50)) {
            queued = s.msg.queued;
        }
    }
    assert_eq!(queued, 1);
    c.finish();
}

#[test]
fn one_way_mode_fails_the_blocked_place_without_a_word() {
    let mut c = Cell::start(Mode::OneWay);
    let states = c.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 4096).expect("sub");
    let speech = c.lcm.subscribe::<hrc::RobotUtterance>(channels::ROBOT_UTTERANCE, 4096).expect("sub");
    let checks = c.lcm.subscribe::<hrc::PredictionRequest>(channels::PREDICTION_REQUEST, 64).expect("sub");
    start_job(&mut c, &states);
    let (_, text, _) = c.say(names::CONTINUE, &[]);
    assert_eq!(text, "OK, I will pick part 1.");
    wait_phase(&states, hrc::DecisionState::STATE_BLOCKED, 60.0);
    std::thread::sleep(Duration::from_millis(300));
    let (_, why, _) = c.say(names::WHY, &[]);
    assert!(why.contains("one-way"), "{why}");
    let (_, d) = c.finish();
    assert_eq!(checks.stats().received, 0, "one-way never asks the twin");
    while let Some(Ok(u)) = speech.try_recv() {
        assert_ne!(u.msg.kind, hrc::RobotUtterance::KIND_PROPOSAL, "{}", u.msg.text);
        assert!(u.msg.reply_to != 0 || !u.msg.text.contains("stuck"), "announced the failure: {}", u.msg.text);
    }
    assert_eq!(d.done, vec![false, false]);
    assert_eq!(d.stats.failures, 1);
    assert_eq!(d.stats.proposals, 0);
}

#[test]
fn forged_stale_foreign_and_malformed_requests_get_400_and_nothing_reaches_the_bus() {
    let mut c = Cell::start(Mode::Bidirectional);
    let requests = c.lcm.subscribe::<hrc::OperatorRequest>(channels::OPERATOR_REQUEST, 64).expect("sub");
    let now = hrc_bus::now_utime() / 1_000_000;
    let envelope = |skill: &str, t: i64| {
        hrc_comms::alexa::request_envelope(skill, "s", "r", &hrc_comms::alexa::iso8601(t), Some((names::STOP, &[])))
            .to_string()
            .into_bytes()
    };
    let post = |c: &Cell, headers: Vec<(&str, String)>, body: Vec<u8>| {
        c.rt.block_on(hrc_comms::client::post(c.endpoint, "/", &headers, body, Duration::from_secs(5))).expect("answer")
    };
    let good = envelope("amzn1.ask.skill.e2e", now);
    let signed = |body: &[u8]| c.signer.headers(body).expect("sign");
    type Case<'a> = (&'a str, Vec<(&'a str, String)>, Vec<u8>, u16);
    let cases: Vec<Case<'_>> = vec![
        ("unsigned", vec![], good.clone(), 400),
        ("signature of another body", signed(b"{}"), good.clone(), 400),
        (
            "certificate URL off Amazon's bucket",
            vec![
                ("SignatureCertChainUrl", "https://example.com/echo.api/cert.pem".into()),
                ("Signature-256", signed(&good)[1].1.clone()),
            ],
            good.clone(),
            400,
        ),
        (
            "stale by 10 minutes",
            signed(&envelope("amzn1.ask.skill.e2e", now - 600)),
            envelope("amzn1.ask.skill.e2e", now - 600),
            400,
        ),
        (
            "from the future",
            signed(&envelope("amzn1.ask.skill.e2e", now + 600)),
            envelope("amzn1.ask.skill.e2e", now + 600),
            400,
        ),
        ("foreign skill", signed(&envelope("amzn1.ask.skill.other", now)), envelope("amzn1.ask.skill.other", now), 400),
        ("signed but not JSON", signed(b"not json"), b"not json".to_vec(), 400),
        ("oversized", vec![], vec![b' '; 200 * 1024], 413),
    ];
    for (what, headers, body, want) in cases {
        let (status, body) = post(&c, headers, body);
        assert_eq!(status, want, "{what}: {}", String::from_utf8_lossy(&body));
        let v: serde_json::Value = serde_json::from_slice(&body).expect("a JSON error");
        assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{what}: a short reason");
    }
    std::thread::sleep(Duration::from_millis(200));
    assert_eq!(requests.stats().received, 0, "nothing reached the bus");
    // A valid request with an unknown intent is understood as not understood, and a yes
    // with nothing pending is explained.
    let (status, text, _) = c.say("OrderPizzaIntent", &[]);
    assert_eq!(status, 200);
    assert!(text.starts_with("I did not understand"), "{text}");
    let (_, text, _) = c.say(names::YES, &[]);
    assert!(text.contains("not asked you anything"), "{text}");
    let (report, _) = c.finish();
    assert_eq!(report.endpoint.refused.load(Ordering::Relaxed), 7);
    assert_eq!(requests.stats().received, 2);
}
