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
