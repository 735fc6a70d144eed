//! The decision node at its edge: control statuses that say the robot stopped itself (a
//! contact, a protective stop) or that the arm did not follow its commands fail the
//! motion, the operator is told, and the job never counts that task as done, whatever
//! the arm's position says afterwards.

use hrc_cell::{CheckSettings, DecisionNode, Outgoing};
use hrc_comms::intents::names;
use hrc_config::CellConfig;
use hrc_decision::{Job, JobTask, Machine, Mode, Step};
use hrc_msgs::hrc;

const CONTROLLER: i64 = 7;

fn node() -> DecisionNode {
    let cfg = CellConfig::default_cell().expect("the embedded configuration");
    let job = Job {
        name: "one part".into(),
        tasks: vec![JobTask {
            name: "part 1".into(),
            steps: vec![Step { label: "pick part 1".into(), goal_world_m: [-0.6, -0.3, 0.2] }],
        }],
    };
    let settings = hrc_cell::settings(&cfg, Mode::Bidirectional, [-0.3, 0.0, 0.6]);
    let machine = Machine::new(settings, job, 1000).expect("valid setup");
    DecisionNode::new(machine, cfg, CheckSettings { horizon_s: 5.0, max_alternatives: 4 })
}

fn request(id: i64, intent: &str) -> hrc::OperatorRequest {
    hrc::OperatorRequest { request_id: id, intent: intent.into(), ..Default::default() }
}

fn status(t: i64, task_id: i64, reached: bool, flags: i32, message: &str) -> hrc::ControlStatus {
    hrc::ControlStatus {
        utime: t,
        task_id,
        task_reached: reached,
        flags,
        message: message.into(),
        auth: hrc::Auth { sender_id: CONTROLLER, ..Default::default() },
        ..Default::default()
    }
}

fn task(out: &[Outgoing]) -> Option<hrc::ActiveTask> {
    out.iter().find_map(|o| match o {
        Outgoing::Task(t) => Some(t.clone()),
        _ => None,
    })
}

fn said(out: &[Outgoing]) -> Vec<String> {
    out.iter()
        .filter_map(|o| match o {
            Outgoing::Utterance(u) => Some(u.text.clone()),
            _ => None,
        })
        .collect()
}

/// Drives a fresh node to the first motion of the job and returns it with that task.
fn executing(t: &mut i64) -> (DecisionNode, hrc::ActiveTask) {
    let mut n = node();
    let home = task(&n.on_request(&request(1, names::START_JOB), *t)).expect("a home motion");
    *t += 10_000;
    n.on_status(&status(*t, home.task_id, true, 0, ""), *t);
    *t += 10_000;
    let out = n.on_request(&request(2, names::CONTINUE), *t);
    let check = out
        .iter()
        .find_map(|o| match o {
            Outgoing::Prediction(p) => Some(p.request_id),
            _ => None,
        })
        .expect("a check before the motion");
    *t += 10_000;
    let result = hrc::PredictionResult { request_id: check, feasible: true, time_to_goal_s: 2.0, ..Default::default() };
    let motion = task(&n.on_prediction(&result, *t)).expect("the checked motion");
    assert_eq!(motion.kind, hrc::ActiveTask::KIND_POSITION);
    *t += 2_000;
    assert!(n.on_status(&status(*t, motion.task_id, false, 0, ""), *t).is_empty());
    (n, motion)
}

#[test]
fn a_robot_stop_or_a_tracking_fault_fails_the_motion_and_the_job_never_counts_it_done() {
    let cases = [
        (hrc::ControlStatus::FLAG_ROBOT_STOPPED, "The robot stopped itself: a protective stop."),
        (hrc::ControlStatus::FLAG_TRACKING_FAULT, "Joint 1 does not follow its commands."),
    ];
    for (flag, message) in cases {
        let mut t = 1_000_000;
        let (mut n, motion) = executing(&mut t);
        t += 2_000;
        // The stop arrives as the arm sits at its goal: reached says nothing then.
        let out = n.on_status(&status(t, motion.task_id, true, flag, message), t);
        let words = said(&out).join(" ");
        assert!(words.contains(message.trim_end_matches('.')), "flag {flag}: the operator hears why: {words:?}");
        let state = n.state_msg(t);
        assert_eq!(state.failed_motions, 1, "flag {flag}: {state:?}");
        assert_eq!(state.tasks_done, 0, "flag {flag}: {state:?}");
        assert_ne!(state.state, hrc::DecisionState::STATE_EXECUTE, "flag {flag}: the motion is over");
        // Later statuses of the same task (the fault clears, the arm is at the goal) do
        // not turn the failed motion into a done task.
        for k in 1..=50 {
            let after = t + k * 2_000;
            n.on_status(&status(after, motion.task_id, true, 0, ""), after);
            n.on_tick(after);
        }
        let state = n.state_msg(t + 200_000);
        assert_eq!(state.tasks_done, 0, "flag {flag}: {state:?}");
        assert_eq!(state.failed_motions, 1, "flag {flag}: {state:?}");
    }
}

#[test]
fn the_same_status_without_a_fault_flag_completes_the_task() {
    // The counterpart: what makes the test above fail is the flag, not the status.
    let mut t = 1_000_000;
    let (mut n, motion) = executing(&mut t);
    t += 2_000;
    n.on_status(&status(t, motion.task_id, true, 0, ""), t);
    let state = n.state_msg(t);
    assert_eq!(state.failed_motions, 0, "{state:?}");
    assert_eq!(state.tasks_done, 1, "{state:?}");
}
