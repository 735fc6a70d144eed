//! Every (phase, event) pair of the decision machine, in both modes, against a table of
//! expected next phases, plus invariants that hold for every pair and for random event
//! sequences.

use hrc_decision::{
    Action, Alternative, Command, ControlFeedback, Event, Fault, Job, JobTask, Limit, Machine, Mode, Phase,
    PredictionOutcome, Settings, SetupError, Step, Timer, UtteranceKind,
};
use proptest::prelude::*;

fn settings(mode: Mode) -> Settings {
    Settings {
        mode,
        home_world_m: [-0.3, 0.0, 0.6],
        tolerance_m: 0.01,
        speed_min: 0.05,
        speed_step: 0.2,
        check_timeout_s: 6.0,
        proposal_timeout_s: 120.0,
        motion_timeout_s: 30.0,
    }
}

fn job() -> Job {
    let task = |n: usize| JobTask {
        name: format!("part {n}"),
        steps: vec![
            Step { label: format!("pick part {n}"), goal_world_m: [-0.6, -0.4 + 0.1 * n as f64, 0.1] },
            Step { label: format!("place part {n}"), goal_world_m: [-0.6, 0.3, 0.1] },
        ],
    };
    Job { name: "test job".into(), tasks: vec![task(1), task(2)] }
}

/// A machine with the ids it last handed out, so events can refer to them.
struct Harness {
    m: Machine,
    next_request: i64,
    check_id: i64,
    move_id: i64,
    proposal_id: i64,
}

impl Harness {
    fn new(mode: Mode) -> Harness {
        Harness {
            m: Machine::new(settings(mode), job(), 1000).expect("valid setup"),
            next_request: 0,
            check_id: -1,
            move_id: -1,
            proposal_id: -1,
        }
    }

    fn feed(&mut self, e: Event) -> Vec<Action> {
        let out = self.m.handle(e);
        for a in &out {
            match a {
                Action::Check { check_id, .. } => self.check_id = *check_id,
                Action::Move { task_id, .. } => self.move_id = *task_id,
                Action::Say(u) if u.kind == UtteranceKind::Proposal => {
                    self.proposal_id = u.proposal_id.expect("proposal id")
                }
                _ => {}
            }
        }
        out
    }

    fn ask(&mut self, c: Command) -> (i64, Vec<Action>) {
        self.next_request += 1;
        let id = self.next_request;
        (id, self.feed(Event::Request { id, command: c }))
    }

    fn event(&mut self, k: EventKind) -> Event {
        let alt = Alternative {
            speed_scale: 0.4,
            relaxed: vec![Limit { name: "clearance:turtlebot".into(), value: 0.08 }],
            time_to_goal_s: Some(4.0),
            explanation: "I can do it if I keep 8 centimetres from the turtlebot. Shall I?".into(),
        };
        let pred = |check_id, feasible, alternatives| {
            Event::Predicted(PredictionOutcome {
                check_id,
                feasible,
                reason: if feasible { String::new() } else { "I would come too close to the turtlebot.".into() },
                time_to_goal_s: if feasible { Some(2.0) } else { None },
                alternatives,
            })
        };
        let ctl = |task_id, reached, stalled, rejected: Option<&str>| {
            Event::Control(ControlFeedback {
                task_id,
                reached,
                stalled,
                rejected: rejected.map(str::to_owned),
                fault: None,
            })
        };
        self.next_request += 1;
        let id = self.next_request;
        let req = |command| Event::Request { id, command };
        match k {
            EventKind::StartJob => req(Command::StartJob),
            EventKind::DoTask0 => req(Command::DoTask(0)),
            EventKind::DoTask99 => req(Command::DoTask(99)),
            EventKind::Continue => req(Command::Continue),
            EventKind::GoHome => req(Command::GoHome),
            EventKind::Slower => req(Command::Slower),
            EventKind::Faster => req(Command::Faster),
            EventKind::Speed50 => req(Command::SetSpeed(0.5)),
            EventKind::Speed700 => req(Command::SetSpeed(7.0)),
            EventKind::Stop => req(Command::Stop),
            EventKind::Pause => req(Command::Pause),
            EventKind::Resume => req(Command::Resume),
            EventKind::Skip => req(Command::Skip),
            EventKind::Repeat => req(Command::Repeat),
            EventKind::Status => req(Command::Status),
            EventKind::Why => req(Command::Why),
            EventKind::Yes => req(Command::Yes(None)),
            EventKind::No => req(Command::No(None)),
            EventKind::Cancel => req(Command::Cancel),
            EventKind::Help => req(Command::Help),
            EventKind::NotUnderstood => req(Command::NotUnderstood("paint it blue".into())),
            EventKind::PredOk => pred(self.check_id, true, vec![]),
            EventKind::PredAlt => pred(self.check_id, false, vec![alt]),
            EventKind::PredNone => pred(self.check_id, false, vec![]),
            EventKind::PredStale => pred(self.check_id - 500, true, vec![]),
            EventKind::CtlReached => ctl(self.move_id, true, false, None),
            EventKind::CtlStalled => ctl(self.move_id, false, true, None),
            EventKind::CtlRejected => ctl(self.move_id, false, false, Some("the goal is outside the workspace")),
            EventKind::CtlStale => ctl(self.move_id - 500, true, false, None),
            EventKind::CtlInterrupted => Event::Control(ControlFeedback {
                task_id: self.move_id,
                reached: false,
                stalled: false,
                rejected: None,
                fault: Some(Fault::Interrupted("The controller restarted.".into())),
            }),
            EventKind::CtlContact => Event::Control(ControlFeedback {
                task_id: self.move_id,
                reached: false,
                stalled: false,
                rejected: None,
                fault: Some(Fault::Contact("The arm touched the turtlebot.".into())),
            }),
            EventKind::TCheck => Event::Timeout(Timer::Check(self.check_id)),
            EventKind::TProposal => Event::Timeout(Timer::Proposal(self.proposal_id)),
            EventKind::TMotion => Event::Timeout(Timer::Motion(self.move_id)),
            EventKind::TStale => Event::Timeout(Timer::Motion(self.move_id - 500)),
        }
    }

    fn reached(&mut self) -> Vec<Action> {
        let e = Event::Control(ControlFeedback {
            task_id: self.move_id,
            reached: true,
            stalled: false,
            rejected: None,
            fault: None,
        });
        self.feed(e)
    }

    fn predicted_ok(&mut self) -> Vec<Action> {
        let e = Event::Predicted(PredictionOutcome {
            check_id: self.check_id,
            feasible: true,
            reason: String::new(),
            time_to_goal_s: Some(2.0),
            alternatives: vec![],
        });
        self.feed(e)
    }

    /// Drives a fresh machine into `phase`.
    fn into_phase(mode: Mode, phase: Phase) -> Harness {
        let mut h = Harness::new(mode);
        let bidi = mode == Mode::Bidirectional;
        match phase {
            Phase::Start => {}
            Phase::Home => {
                h.ask(Command::StartJob);
            }
            Phase::Idle => {
                h.ask(Command::StartJob);
                h.reached();
            }
            Phase::Check | Phase::Propose | Phase::Execute | Phase::Paused | Phase::Stopped => {
                h.ask(Command::StartJob);
                h.reached();
                h.ask(Command::Continue);
                if phase == Phase::Check {
                    assert_eq!(h.m.phase(), Phase::Check);
                } else if phase == Phase::Propose {
                    let e = h.event(EventKind::PredAlt);
                    h.feed(e);
                } else {
                    if bidi {
                        h.predicted_ok();
                    }
                    if phase == Phase::Paused {
                        h.ask(Command::Pause);
                    } else if phase == Phase::Stopped {
                        h.ask(Command::Stop);
                    }
                }
            }
            Phase::Blocked => {
                h.ask(Command::StartJob);
                if bidi {
                    // Bidirectional: only a motion that is not checked (home) blocks.
                    let e = h.event(EventKind::CtlStalled);
                    h.feed(e);
                } else {
                    h.reached();
                    h.ask(Command::Continue);
                    let e = h.event(EventKind::CtlStalled);
                    h.feed(e);
                }
            }
            Phase::JobEnd => {
                h.ask(Command::StartJob);
                h.reached();
                h.ask(Command::Continue);
                for _ in 0..4 {
                    if bidi {
                        h.predicted_ok();
                    }
                    h.reached();
                }
            }
        }
        assert_eq!(h.m.phase(), phase, "could not drive the machine into {phase:?} ({mode:?})");
        h
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum EventKind {
    StartJob,
    DoTask0,
    DoTask99,
    Continue,
    GoHome,
    Slower,
    Faster,
    Speed50,
    Speed700,
    Stop,
    Pause,
    Resume,
    Skip,
    Repeat,
    Status,
    Why,
    Yes,
    No,
    Cancel,
    Help,
    NotUnderstood,
    PredOk,
    PredAlt,
    PredNone,
    PredStale,
    CtlReached,
    CtlStalled,
    CtlRejected,
    CtlStale,
    CtlInterrupted,
    CtlContact,
    TCheck,
    TProposal,
    TMotion,
    TStale,
}

use EventKind as K;

const EVENTS: [EventKind; 35] = [
    K::StartJob,
    K::DoTask0,
    K::DoTask99,
    K::Continue,
    K::GoHome,
    K::Slower,
    K::Faster,
    K::Speed50,
    K::Speed700,
    K::Stop,
    K::Pause,
    K::Resume,
    K::Skip,
    K::Repeat,
    K::Status,
    K::Why,
    K::Yes,
    K::No,
    K::Cancel,
    K::Help,
    K::NotUnderstood,
    K::PredOk,
    K::PredAlt,
    K::PredNone,
    K::PredStale,
    K::CtlReached,
    K::CtlStalled,
    K::CtlRejected,
    K::CtlStale,
    K::CtlInterrupted,
    K::CtlContact,
    K::TCheck,
    K::TProposal,
    K::TMotion,
    K::TStale,
];

use Phase::{
    Blocked as B, Check as C, Execute as X, Home as H, Idle as I, JobEnd as J, Paused as P, Propose as R, Start as S,
    Stopped as T,
};

/// Expected next phase for each event of `EVENTS`, per phase (bidirectional).
fn expected_bidirectional(p: Phase) -> [Phase; 35] {
    //   Start Do0 Do99 Cont Home Slow Fast S50 S700 Stop Paus Resu Skip Rep Stat Why Yes No Canc Help NU
    //   POk PAlt PNone PStale CReach CStall CRej CStale CInt CCont TChk TProp TMot TStale
    match p {
        S => [H, S, S, S, H, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S],
        H => [H, H, H, H, H, H, H, H, H, T, P, H, H, H, H, H, H, H, T, H, H, H, H, H, H, I, B, B, H, H, B, H, H, B, H],
        I => [I, C, I, C, H, I, I, I, I, T, I, C, I, I, I, I, I, I, T, I, I, I, I, I, I, I, I, I, I, I, I, I, I, I, I],
        C => [C, C, C, C, C, C, C, C, C, T, P, C, C, C, C, C, C, C, I, C, C, X, R, I, C, C, C, C, C, C, C, I, C, C, C],
        R => [R, R, R, R, R, R, R, R, R, T, P, R, C, R, R, R, X, I, I, R, R, R, R, R, R, R, R, R, R, R, R, R, I, R, R],
        X => [X, X, X, X, X, X, X, X, X, T, P, X, X, X, X, X, X, X, T, X, X, X, X, X, X, C, C, I, X, C, B, X, X, C, X],
        P => [P, P, P, X, P, P, P, P, P, T, P, X, C, P, P, P, P, P, T, P, P, P, P, P, P, P, P, P, P, P, P, P, P, P, P],
        T => [T, C, T, C, H, T, T, T, T, T, T, C, C, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T],
        B => [B, C, B, H, H, B, B, B, B, T, B, H, B, B, B, B, B, B, T, B, B, B, B, B, B, B, B, B, B, B, B, B, B, B, B],
        J => [H, C, J, J, H, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J],
    }
}

/// The same for one-way mode (Check and Propose are never entered).
fn expected_one_way(p: Phase) -> Option<[Phase; 35]> {
    Some(match p {
        S => [H, S, S, S, H, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S, S],
        H => [H, H, H, H, H, H, H, H, H, T, P, H, H, H, H, H, H, H, T, H, H, H, H, H, H, I, B, B, H, H, B, H, H, B, H],
        I => [I, X, I, X, H, I, I, I, I, T, I, X, I, I, I, I, I, I, T, I, I, I, I, I, I, I, I, I, I, I, I, I, I, I, I],
        X => [X, X, X, X, X, X, X, X, X, T, P, X, X, X, X, X, X, X, T, X, X, X, X, X, X, X, B, B, X, X, B, X, X, B, X],
        P => [P, P, P, X, P, P, P, P, P, T, P, X, X, P, P, P, P, P, T, P, P, P, P, P, P, P, P, P, P, P, P, P, P, P, P],
        T => [T, X, T, X, H, T, T, T, T, T, T, X, X, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T, T],
        B => [B, X, B, X, H, B, B, B, B, T, B, X, X, B, B, B, B, B, T, B, B, B, B, B, B, B, B, B, B, B, B, B, B, B, B],
        J => [H, X, J, J, H, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J, J],
        C | R => return None,
    })
}

fn is_request(k: EventKind) -> bool {
    EVENTS.iter().position(|e| *e == k).expect("listed") < 21
}

/// Checks what must hold after any single event.
fn check_invariants(mode: Mode, from: Phase, k: EventKind, h: &mut Harness, event: &Event, out: &[Action]) {
    let to = h.m.phase();
    let ctx = format!("{mode:?} {from:?} --{k:?}--> {to:?}: {out:?}");
    // Motion only in the phases that move.
    for a in out {
        if let Action::Move { motion, .. } = a {
            assert!(matches!(to, Phase::Execute | Phase::Home), "a move outside Execute/Home: {ctx}");
            // A relaxation is only ever commanded right after the operator said yes.
            if !motion.relaxed.is_empty() || motion.speed_scale < h.m.speed() - 1e-12 {
                assert!(
                    from == Phase::Propose && matches!(k, K::Yes) || k == K::Slower || k == K::Speed50,
                    "relaxed motion without a yes: {ctx}"
                );
            }
        }
    }
    if mode == Mode::OneWay {
        assert!(!out.iter().any(|a| matches!(a, Action::Check { .. })), "a check in one-way mode: {ctx}");
        assert!(
            !out.iter().any(|a| matches!(a, Action::Say(u) if u.kind == UtteranceKind::Proposal)),
            "one-way mode proposed: {ctx}"
        );
        // A contact is a safety event and is said in both modes.
        if to == Phase::Blocked && from != Phase::Blocked && k != K::CtlContact {
            assert!(
                !out.iter().any(|a| matches!(a, Action::Say(u) if u.kind == UtteranceKind::Announcement)),
                "one-way mode explained a failure: {ctx}"
            );
        }
    }
    if k == K::Stop || (k == K::Cancel && !matches!(from, Phase::Propose | Phase::Check)) {
        assert!(out.iter().any(|a| matches!(a, Action::Stop { .. })), "stop without a zero command: {ctx}");
    }
    // Exactly one reply per request; a request that started a check is answered when it ends.
    if let Event::Request { id, .. } = event {
        let replies = out.iter().filter(|a| matches!(a, Action::Say(u) if u.reply_to == Some(*id))).count();
        if replies == 0 {
            assert_eq!(to, Phase::Check, "unanswered request: {ctx}");
            let later = h.predicted_ok();
            let replies = later.iter().filter(|a| matches!(a, Action::Say(u) if u.reply_to == Some(*id))).count();
            assert_eq!(replies, 1, "the deferred reply did not come: {ctx} then {later:?}");
        } else {
            assert_eq!(replies, 1, "more than one reply: {ctx}");
        }
    }
}

fn run_table(mode: Mode) {
    let mut pairs = 0;
    for from in Phase::ALL {
        let expected = match mode {
            Mode::Bidirectional => Some(expected_bidirectional(from)),
            Mode::OneWay => expected_one_way(from),
        };
        let Some(expected) = expected else { continue };
        for (k, want) in EVENTS.iter().zip(expected) {
            let mut h = Harness::into_phase(mode, from);
            let e = h.event(*k);
            let out = h.feed(e.clone());
            assert_eq!(
                h.m.phase(),
                want,
                "{mode:?}: {from:?} --{k:?}--> {:?}, expected {want:?}; {out:?}",
                h.m.phase()
            );
            check_invariants(mode, from, *k, &mut h, &e, &out);
            assert_eq!(is_request(*k), matches!(e, Event::Request { .. }));
            pairs += 1;
        }
    }
    let states = if mode == Mode::Bidirectional { 10 } else { 8 };
    assert_eq!(pairs, states * EVENTS.len());
}

#[test]
fn every_phase_and_event_bidirectional() {
    run_table(Mode::Bidirectional);
}

#[test]
fn every_phase_and_event_one_way() {
    run_table(Mode::OneWay);
}

fn says(out: &[Action]) -> Vec<String> {
    out.iter()
        .filter_map(|a| match a {
            Action::Say(u) => Some(u.text.clone()),
            _ => None,
        })
        .collect()
}

#[test]
fn the_paper_job_with_a_blocked_place_is_proposed_accepted_and_completed() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Idle);
    let (id, out) = h.ask(Command::Continue);
    assert!(out.iter().any(|a| matches!(a, Action::Check { allow_relaxation: true, .. })));
    // Pick is fine.
    let out = h.predicted_ok();
    assert!(says(&out).iter().any(|s| s.contains("pick part 1")), "{out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Say(u) if u.reply_to == Some(id))));
    h.reached();
    // Place is blocked; the robot proposes the verified alternative.
    let e = h.event(K::PredAlt);
    let out = h.feed(e);
    let proposal = out
        .iter()
        .find_map(|a| match a {
            Action::Say(u) if u.kind == UtteranceKind::Proposal => Some(u.clone()),
            _ => None,
        })
        .expect("a proposal");
    assert!(proposal.text.contains("too close") && proposal.text.ends_with("Shall I?"), "{}", proposal.text);
    assert_eq!(proposal.reply_to, None, "the job went on by itself, so the proposal is an announcement");
    assert_eq!(h.m.view().pending_proposal_id, proposal.proposal_id.unwrap());
    // Yes: the relaxed motion is commanded with exactly the alternative's values.
    let (_, out) = h.ask(Command::Yes(None));
    let motion = out
        .iter()
        .find_map(|a| match a {
            Action::Move { motion, .. } => Some(motion.clone()),
            _ => None,
        })
        .unwrap();
    assert_eq!(motion.speed_scale, 0.4);
    assert_eq!(motion.relaxed, vec![Limit { name: "clearance:turtlebot".into(), value: 0.08 }]);
    assert_eq!(motion.label, "place part 1");
    // Faster during an agreed motion keeps the agreed speed.
    let (_, out) = h.ask(Command::Faster);
    assert!(!out.iter().any(|a| matches!(a, Action::Move { .. })), "{out:?}");
    assert!(says(&out)[0].contains("as we agreed"));
    h.reached();
    // Task 2 continues with nominal limits again.
    assert_eq!(h.m.phase(), Phase::Check);
    let out = h.predicted_ok();
    let m2 = out
        .iter()
        .find_map(|a| match a {
            Action::Move { motion, .. } => Some(motion.clone()),
            _ => None,
        })
        .unwrap();
    assert!(m2.relaxed.is_empty());
    h.reached();
    h.predicted_ok();
    let out = h.reached();
    assert_eq!(h.m.phase(), Phase::JobEnd);
    assert!(says(&out).iter().any(|s| s.contains("2 of 2 tasks")), "{out:?}");
    let st = h.m.stats();
    assert_eq!((st.tasks_done, st.proposals, st.relaxations_accepted), (2, 1, 1));
}

#[test]
fn one_way_blocked_task_fails_silently_and_why_has_no_answer() {
    let mut h = Harness::into_phase(Mode::OneWay, Phase::Blocked);
    assert_eq!(h.m.stats().failures, 1);
    let (_, out) = h.ask(Command::Why);
    assert!(says(&out)[0].contains("one-way"));
    // Resume retries the same motion.
    let before = h.move_id;
    let (_, out) = h.ask(Command::Resume);
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.label == "pick part 1")));
    assert!(h.move_id > before);
}

#[test]
fn rejecting_a_proposal_waits_and_continue_retries_the_same_step() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    let (_, out) = h.ask(Command::No(None));
    assert!(out.iter().any(|a| matches!(a, Action::Hold { .. })));
    assert_eq!(h.m.phase(), Phase::Idle);
    assert_eq!(h.m.stats().proposals_rejected, 1);
    let (_, out) = h.ask(Command::Continue);
    assert!(out.iter().any(|a| matches!(a, Action::Check { motion, .. } if motion.label == "pick part 1")), "{out:?}");
}

#[test]
fn requests_while_executing_are_queued_and_run_before_the_next_job_task() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    let (_, out) = h.ask(Command::DoTask(1));
    assert!(says(&out)[0].contains("after the current move"));
    assert_eq!(h.m.view().queued, 1);
    // Step 2 of task 1 first (a task's steps are not interrupted), then the queued task 2.
    h.reached();
    h.predicted_ok();
    let out = h.reached();
    assert!(out.iter().any(|a| matches!(a, Action::Check { motion, .. } if motion.label == "pick part 2")), "{out:?}");
    assert_eq!(h.m.view().queued, 0);
}

#[test]
fn a_stop_cancels_an_agreed_relaxation_and_resume_checks_again() {
    // Found by the random sequences: stop during an agreed relaxed motion, then continue,
    // re-issued the relaxed motion without a new yes.
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    let (_, out) = h.ask(Command::Yes(None));
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if !motion.relaxed.is_empty())));
    h.ask(Command::Stop);
    let (_, out) = h.ask(Command::Continue);
    assert!(!out.iter().any(|a| matches!(a, Action::Move { .. })), "{out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Check { .. })), "{out:?}");
    assert_eq!(h.m.phase(), Phase::Check);
    // A pause keeps the agreement: resume goes on with the same relaxed motion.
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    h.ask(Command::Yes(None));
    h.ask(Command::Pause);
    let (_, out) = h.ask(Command::Resume);
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if !motion.relaxed.is_empty())), "{out:?}");
}

#[test]
fn skip_gives_up_a_blocked_task_and_the_job_still_ends() {
    let mut h = Harness::into_phase(Mode::OneWay, Phase::Blocked);
    let (_, out) = h.ask(Command::Skip);
    assert!(says(&out)[0].contains("Skipping part 1"), "{out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.label == "pick part 2")));
    h.reached();
    let out = h.reached();
    assert_eq!(h.m.phase(), Phase::JobEnd, "the skipped task is not tried again");
    assert!(says(&out).iter().any(|s| s.contains("1 of 2 tasks done, 1 skipped")), "{out:?}");
    assert_eq!((h.m.stats().tasks_done, h.m.stats().tasks_skipped), (1, 1));
    assert_eq!(h.m.skipped(), &[true, false]);
    // Asked for explicitly, a skipped task runs again.
    h.ask(Command::DoTask(0));
    h.reached();
    h.reached();
    assert_eq!(h.m.done(), &[true, true]);
}

#[test]
fn an_agreed_relaxation_ends_with_its_motion() {
    // Review finding: after the relaxed place was reached, the controller kept the
    // relaxed task while the next step was checked.
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    h.ask(Command::Yes(None));
    let out = h.reached();
    let hold = out.iter().position(|a| matches!(a, Action::Hold { .. })).expect("a nominal hold");
    let check = out.iter().position(|a| matches!(a, Action::Check { .. })).expect("the next check");
    assert!(hold < check, "{out:?}");
}

#[test]
fn cancel_after_a_stall_holds_the_arm() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    let e = h.event(K::CtlStalled);
    h.feed(e);
    assert_eq!(h.m.phase(), Phase::Check);
    let (_, out) = h.ask(Command::Cancel);
    assert!(out.iter().any(|a| matches!(a, Action::Hold { .. })), "the stalled motion must not go on: {out:?}");
    // Its late "reached" changes nothing.
    let out = h.reached();
    assert!(out.is_empty(), "{out:?}");
}

#[test]
fn the_speed_asked_last_is_used_when_a_motion_starts() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Idle);
    h.ask(Command::Continue);
    h.ask(Command::SetSpeed(0.4));
    let out = h.predicted_ok();
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.speed_scale == 0.4)), "{out:?}");
    // An agreed alternative never runs faster than agreed, nor than asked since.
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    h.ask(Command::SetSpeed(0.3));
    let (_, out) = h.ask(Command::Yes(None));
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.speed_scale == 0.3)), "{out:?}");
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    h.ask(Command::Pause);
    h.ask(Command::SetSpeed(0.2));
    let (_, out) = h.ask(Command::Resume);
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.speed_scale == 0.2)), "{out:?}");
}

#[test]
fn requests_queued_during_the_home_move_run_when_home_is_reached() {
    let mut h = Harness::new(Mode::Bidirectional);
    h.ask(Command::StartJob);
    h.ask(Command::DoTask(1));
    let out = h.reached();
    assert!(out.iter().any(|a| matches!(a, Action::Check { motion, .. } if motion.label == "pick part 2")), "{out:?}");
    // Asking for the task already in progress does not queue it again.
    let (_, out) = h.ask(Command::DoTask(1));
    assert!(says(&out)[0].contains("already on part 2"), "{out:?}");
    assert_eq!(h.m.view().queued, 0);
}

#[test]
fn a_yes_to_a_question_no_longer_open_is_refused() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Propose);
    let current = h.proposal_id;
    let (_, out) = h.ask(Command::Yes(Some(current - 1)));
    assert!(!out.iter().any(|a| matches!(a, Action::Move { .. })), "{out:?}");
    assert!(says(&out)[0].starts_with("That question is no longer open."), "{out:?}");
    assert_eq!(h.m.phase(), Phase::Propose);
    let (_, out) = h.ask(Command::Yes(Some(current)));
    assert!(out.iter().any(|a| matches!(a, Action::Move { .. })), "{out:?}");
}

#[test]
fn yes_with_nothing_pending_is_explained() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Idle);
    let (id, out) = h.ask(Command::Yes(None));
    assert!(matches!(&out[..], [Action::Say(u)] if u.reply_to == Some(id) && u.text.contains("not asked")));
}

#[test]
fn speed_changes_are_clamped_and_reissue_the_motion() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    for _ in 0..10 {
        h.ask(Command::Slower);
    }
    assert_eq!(h.m.speed(), 0.05);
    let (_, out) = h.ask(Command::Slower);
    assert!(!out.iter().any(|a| matches!(a, Action::Move { .. })));
    let (_, out) = h.ask(Command::SetSpeed(0.5));
    assert!(out.iter().any(|a| matches!(a, Action::Move { motion, .. } if motion.speed_scale == 0.5)));
    let (_, out) = h.ask(Command::SetSpeed(f64::NAN));
    assert!(says(&out)[0].contains("between 5 and 100"));
    assert_eq!(h.m.speed(), 0.5);
}

#[test]
fn stalls_during_execution_are_rechecked_and_proposed() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    let e = h.event(K::CtlStalled);
    let out = h.feed(e);
    assert!(out.iter().any(|a| matches!(a, Action::Check { .. })));
    let e = h.event(K::PredAlt);
    let out = h.feed(e);
    assert!(says(&out)[0].starts_with("I had to stop."), "{out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Hold { .. })));
}

#[test]
fn invalid_setup_is_refused() {
    let mut s = settings(Mode::Bidirectional);
    s.speed_min = 0.0;
    let e = Machine::new(s, job(), 0).unwrap_err();
    assert_eq!(e, SetupError::SpeedMin { value: 0.0 });
    assert!(e.to_string().contains("speed_min"));
    let mut s = settings(Mode::Bidirectional);
    s.check_timeout_s = -1.0;
    assert_eq!(
        Machine::new(s, job(), 0).unwrap_err(),
        SetupError::NotPositive { setting: "check_timeout_s", value: -1.0 }
    );
    let empty = Job { name: "empty".into(), tasks: vec![] };
    let e = Machine::new(settings(Mode::OneWay), empty, 0).unwrap_err();
    assert_eq!(e, SetupError::NoTasks { job: "empty".into() });
    assert!(e.to_string().contains("no tasks"));
    let mut j = job();
    j.tasks[1].steps[0].goal_world_m[2] = f64::INFINITY;
    let e = Machine::new(settings(Mode::OneWay), j.clone(), 0).unwrap_err();
    assert!(e.to_string().contains("non-finite"));
    assert!(
        matches!(&e, SetupError::GoalNotFinite { task, step, goal_world_m }
            if *task == j.tasks[1].name && *step == j.tasks[1].steps[0].label && goal_world_m[2] == f64::INFINITY),
        "{e:?}"
    );
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 3000, ..ProptestConfig::default() })]

    /// Random event sequences: every request is answered exactly once (checks resolved by
    /// the end), relaxations are only commanded after a yes, and the machine never panics.
    #[test]
    fn random_sequences_keep_the_invariants(
        bidi in any::<bool>(),
        seq in proptest::collection::vec(0usize..EVENTS.len(), 1..60),
    ) {
        let mode = if bidi { Mode::Bidirectional } else { Mode::OneWay };
        let mut h = Harness::new(mode);
        let mut replies: std::collections::HashMap<i64, usize> = Default::default();
        let mut requests = Vec::new();
        let mut prev_phase = h.m.phase();
        // The motion the operator last agreed to (label, relaxed limits, speed).
        let mut agreed: Option<(String, Vec<Limit>, f64)> = None;
        let mut controller_relaxed = false;
        for i in seq {
            let k = EVENTS[i];
            let e = h.event(k);
            if let Event::Request { id, .. } = &e {
                requests.push(*id);
            }
            let out = h.feed(e);
            for a in &out {
                match a {
                    Action::Move { motion, .. } => controller_relaxed = !motion.relaxed.is_empty(),
                    Action::Hold { .. } | Action::Stop { .. } => controller_relaxed = false,
                    _ => {}
                }
            }
            if matches!(h.m.phase(), Phase::Idle | Phase::Propose | Phase::JobEnd | Phase::Stopped) {
                prop_assert!(!controller_relaxed, "a relaxed task left in force in {:?} after {:?}", h.m.phase(), k);
            }
            for a in &out {
                match a {
                    Action::Say(u) => {
                        if let Some(id) = u.reply_to {
                            *replies.entry(id).or_default() += 1;
                        }
                    }
                    Action::Move { motion, .. } if !motion.relaxed.is_empty() => {
                        if prev_phase == Phase::Propose && k == K::Yes {
                            agreed = Some((motion.label.clone(), motion.relaxed.clone(), motion.speed_scale));
                        } else {
                            // Only the agreed motion itself, re-issued slower or after a pause.
                            let a = agreed.as_ref();
                            prop_assert!(
                                a.is_some_and(|(l, r, v)| *l == motion.label && *r == motion.relaxed && motion.speed_scale <= *v + 1e-12),
                                "relaxed motion {:?} after {:?} without a yes (agreed {:?})", motion, k, agreed
                            );
                        }
                    }
                    Action::Move { .. } | Action::Stop { .. } => agreed = None,
                    Action::Check { .. } => {
                        prop_assert!(bidi);
                        prop_assert!(!controller_relaxed, "a check while the controller keeps a relaxed task");
                        agreed = None;
                    }
                    _ => {}
                }
            }
            prev_phase = h.m.phase();
        }
        // Resolve a check still in flight.
        if h.m.phase() == Phase::Check {
            for a in h.predicted_ok() {
                if let Action::Say(u) = a && let Some(id) = u.reply_to {
                    *replies.entry(id).or_default() += 1;
                }
            }
        }
        for id in requests {
            prop_assert_eq!(replies.get(&id).copied().unwrap_or(0), 1, "request {} answered {:?} times", id, replies.get(&id));
        }
    }
}

#[test]
fn an_interrupted_motion_holds_at_once_and_moves_again_only_after_a_new_check() {
    let mut h = Harness::into_phase(Mode::Bidirectional, Phase::Execute);
    let before = h.move_id;
    let e = h.event(K::CtlInterrupted);
    let out = h.feed(e);
    assert_eq!(h.m.phase(), Phase::Check);
    assert!(matches!(out.first(), Some(Action::Hold { .. })), "holds first: {out:?}");
    assert!(!out.iter().any(|a| matches!(a, Action::Move { .. })), "no move before the check: {out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Check { .. })), "checks again: {out:?}");
    assert!(out.iter().any(|a| matches!(a, Action::Say(u) if u.text.contains("restarted"))), "says why: {out:?}");
    let out = h.predicted_ok();
    assert!(out.iter().any(|a| matches!(a, Action::Move { task_id, .. } if *task_id != before)), "a new task: {out:?}");
    // One-way: the same motion is issued again under a new task id.
    let mut h = Harness::into_phase(Mode::OneWay, Phase::Execute);
    let before = h.move_id;
    let e = h.event(K::CtlInterrupted);
    let out = h.feed(e);
    assert_eq!(h.m.phase(), Phase::Execute);
    assert!(out.iter().any(|a| matches!(a, Action::Move { task_id, .. } if *task_id != before)), "{out:?}");
}

#[test]
fn a_contact_blocks_says_so_in_both_modes_and_the_task_is_not_done() {
    for mode in [Mode::Bidirectional, Mode::OneWay] {
        let mut h = Harness::into_phase(mode, Phase::Execute);
        let failures = h.m.stats().failures;
        let e = h.event(K::CtlContact);
        let out = h.feed(e);
        assert_eq!(h.m.phase(), Phase::Blocked, "{mode:?}");
        assert!(out.iter().any(|a| matches!(a, Action::Hold { .. })), "{mode:?}: holds");
        assert!(
            out.iter()
                .any(|a| matches!(a, Action::Say(u) if u.text.contains("touched") && u.text.contains("not done"))),
            "{mode:?}: {out:?}"
        );
        assert_eq!(h.m.stats().failures, failures + 1);
        assert!(h.m.done().iter().all(|d| !d), "{mode:?}: nothing done");
    }
}
