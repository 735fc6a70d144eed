//! What the cell's end-to-end tests share.

use std::time::{Duration, Instant};

use hrc_bus::Subscription;
use hrc_msgs::hrc;

/// Waits for a decision state with `phase`, returning it.
pub fn wait_phase(states: &Subscription<hrc::DecisionState>, phase: i8, timeout_s: f64) -> hrc::DecisionState {
    let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
    let mut last = None;
    while Instant::now() < deadline {
        if let Ok(Some(Ok(s))) = states.recv_timeout(Duration::from_millis(50)) {
            if s.msg.state == phase {
                return s.msg;
            }
            last = Some(s.msg);
        }
    }
    panic!("phase {phase} not reached within {timeout_s} s; last state {last:?}");
}

/// Says Continue (`say_continue`) until the decision layer executes the step. The whole
/// cell shares the machine's two cores with the test (and a browser, or other cells):
/// when the twin could not check the step because its synchronised state was late (a
/// refusal for a stale twin) or the check timed out, the robot says so and waits, and the
/// test asks again, as an operator would — at most three times. Any other outcome fails
/// the test. `checks` is a subscription to the twin's results.
pub fn continue_to_execute(
    states: &Subscription<hrc::DecisionState>,
    checks: &Subscription<hrc::PredictionResult>,
    mut say_continue: impl FnMut(),
) {
    while checks.try_recv().is_some() {}
    for attempt in 1..=3 {
        say_continue();
        let deadline = Instant::now() + Duration::from_secs(20);
        let mut left_idle = false;
        let last = loop {
            assert!(Instant::now() < deadline, "no motion within 20 s of Continue (attempt {attempt})");
            let Ok(Some(Ok(s))) = states.recv_timeout(Duration::from_millis(50)) else { continue };
            match s.msg.state {
                hrc::DecisionState::STATE_EXECUTE => return,
                hrc::DecisionState::STATE_IDLE if left_idle => break s.msg,
                hrc::DecisionState::STATE_IDLE => {}
                _ => left_idle = true,
            }
        };
        let mut refusal = None;
        while let Some(Ok(r)) = checks.try_recv() {
            refusal = (!r.msg.feasible).then(|| (r.msg.reason_code, r.msg.reason.clone()));
        }
        match refusal {
            None | Some((hrc::PredictionResult::REASON_STALE_TWIN, _)) => {
                eprintln!("attempt {attempt}: the step was not checked ({refusal:?}); {:?}", last.detail);
            }
            Some(other) => panic!("the twin refused the step: {other:?}; {:?}", last.detail),
        }
    }
    panic!("three Continues, and the twin never checked the step");
}
