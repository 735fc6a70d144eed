//! The panel's view of the cell, fed by bus messages: the dialog as it happens, the
//! decision layer's state and the job's progress, every node's health, and the proposal
//! with the prediction it came from. Pure: no I/O, no clock (times are arguments), every
//! collection bounded.

use std::collections::VecDeque;

use hrc_msgs::hrc;
use hrc_node::Directory;
use serde_json::{Value, json};

/// Lines of dialog kept (the oldest go first).
pub const DIALOG_LINES: usize = 60;
/// Characters kept of one line.
pub const LINE_CHARS: usize = 400;
/// Prediction requests kept to pair with their results.
const REQUESTS_KEPT: usize = 8;

/// Who said a line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Speaker {
    /// The operator, through a channel (`alexa`, `shell`, `panel`, `scripted`).
    Operator(String),
    /// The robot.
    Robot,
}

/// One line of the dialog.
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// When it was said, µs since the Unix epoch (the message's own stamp).
    pub utime: i64,
    /// Who said it.
    pub speaker: Speaker,
    /// What was said.
    pub text: String,
    /// The robot asks yes or no.
    pub asks: bool,
}

/// Where a proposal stands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProposalState {
    /// Waiting for yes or no.
    Pending,
    /// Accepted; the motion it carried is under way.
    Accepted,
}

/// The robot's proposal: what it said, and the prediction whose first verified
/// alternative it offers (the decision layer proposes that one).
#[derive(Debug, Clone, PartialEq)]
pub struct Proposal {
    /// The proposal's id (a yes or no names it).
    pub id: i64,
    /// The sentence.
    pub text: String,
    /// The request checked.
    pub request: hrc::PredictionRequest,
    /// The alternative offered.
    pub alternative: hrc::Alternative,
    /// Where it stands.
    pub state: ProposalState,
    /// Relaxations the operator had accepted when it was made.
    accepted_before: i16,
    /// When it was said (a decision state from before it says nothing about it).
    said_utime: i64,
}

/// The panel's view of the cell.
#[derive(Debug, Default)]
pub struct Board {
    dialog: VecDeque<Line>,
    decision: Option<hrc::DecisionState>,
    nodes: Directory,
    requests: VecDeque<hrc::PredictionRequest>,
    result: Option<(hrc::PredictionRequest, hrc::PredictionResult)>,
    proposal: Option<Proposal>,
    /// Lines said so far: a page redraws the dialog only when it changes (what else it
    /// shows, node ages included, changes every poll).
    changes: u64,
}

fn clip(text: &str) -> String {
    text.chars().take(LINE_CHARS).collect()
}

/// An operator request in words: its text, or its intent and slots.
fn words_of(r: &hrc::OperatorRequest) -> String {
    if !r.text.trim().is_empty() {
        return r.text.trim().to_owned();
    }
    let name = r.intent.strip_prefix("AMAZON.").unwrap_or(&r.intent);
    let name = name.strip_suffix("Intent").unwrap_or(name);
    let mut words = String::new();
    for (k, c) in name.chars().enumerate() {
        if c.is_uppercase() && k > 0 {
            words.push(' ');
        }
        words.extend(c.to_lowercase());
    }
    for s in r.slots.iter().filter(|s| s.name != hrc_comms::intents::names::SLOT_PROPOSAL) {
        words.push(' ');
        words.push_str(&s.value);
    }
    words
}

impl Board {
    /// An empty board.
    pub fn new() -> Board {
        Board::default()
    }

    fn say(&mut self, line: Line) {
        if self.dialog.len() == DIALOG_LINES {
            self.dialog.pop_front();
        }
        self.dialog.push_back(line);
        self.changes += 1;
    }

    /// Something the operator asked, on any channel.
    pub fn on_request(&mut self, r: &hrc::OperatorRequest) {
        let text = clip(&words_of(r));
        self.say(Line { utime: r.utime, speaker: Speaker::Operator(clip(&r.channel)), text, asks: false });
    }

    /// Something the robot said. A proposal is paired with the newest prediction that
    /// has a verified alternative.
    pub fn on_utterance(&mut self, u: &hrc::RobotUtterance) {
        self.say(Line { utime: u.utime, speaker: Speaker::Robot, text: clip(&u.text), asks: u.expects_answer });
        if u.kind == hrc::RobotUtterance::KIND_PROPOSAL && u.proposal_id != 0 {
            let offered = self
                .result
                .as_ref()
                .and_then(|(req, res)| res.alternatives.iter().find(|a| a.feasible).map(|a| (req.clone(), a.clone())));
            if let Some((request, alternative)) = offered {
                let accepted_before = self.decision.as_ref().map_or(0, |d| d.relaxations_accepted);
                self.proposal = Some(Proposal {
                    id: u.proposal_id,
                    text: clip(&u.text),
                    request,
                    alternative,
                    state: ProposalState::Pending,
                    accepted_before,
                    said_utime: u.utime,
                });
            }
        }
    }

    /// The decision layer's state. A pending proposal that is no longer pending was
    /// accepted (the accepted count rose) or is gone; an accepted one is shown until its
    /// motion ends.
    pub fn on_decision(&mut self, d: &hrc::DecisionState) {
        if self.decision.as_ref().is_some_and(|old| old.seq == d.seq && old.utime == d.utime) {
            return;
        }
        if let Some(p) = &mut self.proposal {
            let keep = match p.state {
                _ if d.pending_proposal_id == p.id || d.utime < p.said_utime => true,
                ProposalState::Pending if d.relaxations_accepted > p.accepted_before => {
                    p.state = ProposalState::Accepted;
                    d.state == hrc::DecisionState::STATE_EXECUTE
                }
                ProposalState::Pending => false,
                ProposalState::Accepted => d.state == hrc::DecisionState::STATE_EXECUTE,
            };
            if !keep {
                self.proposal = None;
            }
        }
        self.decision = Some(d.clone());
    }

    /// A node's status, heard at `now_utime`.
    pub fn on_node_status(&mut self, s: &hrc::NodeStatus, now_utime: i64) {
        self.nodes.on_status(s, now_utime);
    }

    /// A prediction request (kept to pair with its result).
    pub fn on_prediction_request(&mut self, r: &hrc::PredictionRequest) {
        if self.requests.len() == REQUESTS_KEPT {
            self.requests.pop_front();
        }
        self.requests.push_back(r.clone());
    }

    /// A prediction result: kept with its request.
    pub fn on_prediction_result(&mut self, r: &hrc::PredictionResult) {
        if let Some(req) = self.requests.iter().find(|q| q.request_id == r.request_id) {
            self.result = Some((req.clone(), r.clone()));
        }
    }

    /// The proposal shown, if any.
    pub fn proposal(&self) -> Option<&Proposal> {
        self.proposal.as_ref()
    }

    /// The dialog, oldest first.
    pub fn dialog(&self) -> impl Iterator<Item = &Line> {
        self.dialog.iter()
    }

    /// What the page shows, at `now_utime`.
    pub fn to_json(&self, now_utime: i64) -> Value {
        let dialog: Vec<Value> = self
            .dialog
            .iter()
            .map(|l| {
                let who = match &l.speaker {
                    Speaker::Operator(ch) => format!("operator ({ch})"),
                    Speaker::Robot => "robot".to_owned(),
                };
                json!({ "utime": l.utime, "who": who, "robot": l.speaker == Speaker::Robot,
                        "text": l.text, "asks": l.asks })
            })
            .collect();
        let decision = self.decision.as_ref().map(|d| {
            json!({
                "phase": phase_name(d.state),
                "mode": if d.mode == hrc::DecisionState::MODE_BIDIRECTIONAL { "bidirectional" } else { "one-way" },
                "job": d.job,
                "task_index": d.task_index,
                "num_tasks": d.num_tasks,
                "tasks_done": d.tasks_done,
                "tasks_skipped": d.tasks_skipped,
                "queued": d.queued,
                "detail": d.detail,
                "pending_proposal_id": d.pending_proposal_id.to_string(),
                "relaxations_accepted": d.relaxations_accepted,
                "relaxations_rejected": d.relaxations_rejected,
                "failed_motions": d.failed_motions,
            })
        });
        let proposal = self.proposal.as_ref().map(|p| {
            let a = &p.alternative;
            let limits: Vec<Value> = a
                .limits
                .iter()
                .filter(|l| l.relaxed)
                .map(|l| json!({ "name": l.name, "nominal": l.nominal, "value": l.value }))
                .collect();
            json!({
                // As a string: a JavaScript number cannot hold every i64.
                "id": p.id.to_string(),
                "text": p.text,
                "state": match p.state { ProposalState::Pending => "pending", ProposalState::Accepted => "accepted" },
                "speed_scale": a.speed_scale,
                "time_to_goal_s": (a.time_to_goal_s >= 0.0).then_some(a.time_to_goal_s),
                "min_clearance_m": a.min_clearance_m,
                "explanation": a.explanation,
                "relaxed": limits,
            })
        });
        let nodes: Vec<Value> = self
            .nodes
            .entries()
            .iter()
            .map(|e| {
                json!({
                    "name": e.status.node,
                    "instance": e.status.instance_id.to_string(),
                    "state": e.state().name(),
                    "detail": e.status.detail,
                    "age_s": (e.age_s(now_utime) * 10.0).round() / 10.0,
                })
            })
            .collect();
        json!({ "changes": self.changes, "dialog": dialog, "decision": decision, "proposal": proposal, "nodes": nodes })
    }
}

/// A decision state's name.
pub fn phase_name(state: i8) -> &'static str {
    match state {
        hrc::DecisionState::STATE_START => "start",
        hrc::DecisionState::STATE_HOME => "home",
        hrc::DecisionState::STATE_IDLE => "idle",
        hrc::DecisionState::STATE_CHECK => "check",
        hrc::DecisionState::STATE_PROPOSE => "propose",
        hrc::DecisionState::STATE_EXECUTE => "execute",
        hrc::DecisionState::STATE_PAUSED => "paused",
        hrc::DecisionState::STATE_STOPPED => "stopped",
        hrc::DecisionState::STATE_JOB_END => "job end",
        hrc::DecisionState::STATE_BLOCKED => "blocked",
        _ => "unknown",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decision(seq: i64, utime: i64, state: i8, pending: i64, accepted: i16) -> hrc::DecisionState {
        hrc::DecisionState {
            utime,
            seq,
            state,
            pending_proposal_id: pending,
            relaxations_accepted: accepted,
            num_tasks: 3,
            ..Default::default()
        }
    }

    fn checked(board: &mut Board, request_id: i64) {
        let request = hrc::PredictionRequest { request_id, ..Default::default() };
        let infeasible = hrc::Alternative { feasible: false, speed_scale: 0.1, ..Default::default() };
        let offered = hrc::Alternative { feasible: true, speed_scale: 0.4, ..Default::default() };
        board.on_prediction_request(&request);
        board.on_prediction_result(&hrc::PredictionResult {
            request_id,
            num_alternatives: 2,
            alternatives: vec![infeasible, offered],
            ..Default::default()
        });
    }

    fn propose(board: &mut Board, id: i64, utime: i64) {
        board.on_utterance(&hrc::RobotUtterance {
            utime,
            kind: hrc::RobotUtterance::KIND_PROPOSAL,
            text: "Shall I?".into(),
            expects_answer: true,
            proposal_id: id,
            ..Default::default()
        });
    }

    #[test]
    fn a_proposal_offers_the_first_verified_alternative_and_lives_until_its_motion_ends() {
        use hrc::DecisionState as D;
        let mut b = Board::new();
        b.on_decision(&decision(1, 100, D::STATE_CHECK, 0, 0));
        checked(&mut b, 7);
        propose(&mut b, 11, 200);
        let p = b.proposal().expect("a proposal");
        assert_eq!((p.id, p.request.request_id, p.alternative.speed_scale), (11, 7, 0.4));
        assert_eq!(p.state, ProposalState::Pending);
        // A state published before the proposal says nothing about it.
        b.on_decision(&decision(2, 150, D::STATE_CHECK, 0, 0));
        assert!(b.proposal().is_some());
        b.on_decision(&decision(3, 250, D::STATE_PROPOSE, 11, 0));
        assert_eq!(b.proposal().map(|p| p.state), Some(ProposalState::Pending));
        // Yes: the accepted count rises and the motion runs; the path stays shown.
        b.on_decision(&decision(4, 300, D::STATE_EXECUTE, 0, 1));
        assert_eq!(b.proposal().map(|p| p.state), Some(ProposalState::Accepted));
        b.on_decision(&decision(5, 400, D::STATE_EXECUTE, 0, 1));
        assert!(b.proposal().is_some());
        b.on_decision(&decision(6, 500, D::STATE_IDLE, 0, 1));
        assert!(b.proposal().is_none(), "the motion ended");

        // No, or a timeout: gone at once.
        checked(&mut b, 8);
        propose(&mut b, 12, 600);
        b.on_decision(&decision(7, 700, D::STATE_IDLE, 0, 1));
        assert!(b.proposal().is_none());
        // A proposal with no verified alternative heard is not shown.
        b.on_prediction_result(&hrc::PredictionResult { request_id: 8, ..Default::default() });
        propose(&mut b, 13, 800);
        assert!(b.proposal().is_none());
        // A result without its request is not paired.
        b.on_prediction_result(&hrc::PredictionResult { request_id: 99, ..Default::default() });
        assert_eq!(b.result.as_ref().map(|(q, _)| q.request_id), Some(8));
    }

    #[test]
    fn the_dialog_names_who_said_what_and_keeps_the_newest_lines() {
        let mut b = Board::new();
        b.on_request(&hrc::OperatorRequest {
            channel: "panel".into(),
            intent: "AMAZON.YesIntent".into(),
            ..Default::default()
        });
        b.on_request(&hrc::OperatorRequest {
            channel: "alexa".into(),
            intent: "DoTaskIntent".into(),
            num_slots: 1,
            slots: vec![hrc::Slot { name: "task".into(), value: "2".into(), resolved_id: String::new() }],
            ..Default::default()
        });
        b.on_request(&hrc::OperatorRequest { channel: "shell".into(), text: " go home ".into(), ..Default::default() });
        let lines: Vec<(Speaker, String)> = b.dialog().map(|l| (l.speaker.clone(), l.text.clone())).collect();
        assert_eq!(
            lines,
            vec![
                (Speaker::Operator("panel".into()), "yes".into()),
                (Speaker::Operator("alexa".into()), "do task 2".into()),
                (Speaker::Operator("shell".into()), "go home".into()),
            ]
        );
        let v = b.to_json(0);
        assert_eq!(v["dialog"][1]["who"], "operator (alexa)");
        for k in 0..(DIALOG_LINES + 10) {
            b.on_utterance(&hrc::RobotUtterance { text: format!("{k} {}", "y".repeat(1000)), ..Default::default() });
        }
        assert_eq!(b.dialog().count(), DIALOG_LINES);
        assert!(b.dialog().next().is_some_and(|l| l.text.starts_with("10 ")));
        assert!(b.dialog().all(|l| l.text.chars().count() == LINE_CHARS));
        assert_eq!(b.to_json(0)["dialog"][DIALOG_LINES - 1]["who"], "robot");
    }
}
