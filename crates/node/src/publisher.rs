//! Publishing nodes' health on `HRC_NODE_STATUS`, and waiting for nodes to be ready.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hrc_bus::{BusError, Lcm, now_utime};
use hrc_msgs::{channels, hrc};

use crate::health::{Direction, Health, StatusWaker};
use crate::{NodeKind, NodeState, Shutdown};

/// Every node reports this often, µs.
pub const STATUS_PERIOD_US: i64 = 500_000;

/// A loop that has not run for this long is reported as degraded, µs.
pub const LOOP_STALL_US: i64 = 1_000_000;

#[derive(Debug)]
struct Memo {
    published_utime: i64,
    state: Option<(NodeState, String)>,
    counts: Vec<u64>,
    counted_utime: i64,
    rates: Vec<f32>,
}

/// Makes `node_status_t` from healths and publishes it: every [`STATUS_PERIOD_US`], and
/// at once when a state changes.
#[derive(Debug)]
pub struct StatusPublisher {
    healths: Vec<Arc<Health>>,
    memos: Vec<Memo>,
    seq: i64,
}

impl StatusPublisher {
    /// A publisher for these nodes.
    pub fn new(healths: Vec<Arc<Health>>) -> StatusPublisher {
        let memos = healths
            .iter()
            .map(|_| Memo { published_utime: 0, state: None, counts: Vec::new(), counted_utime: 0, rates: Vec::new() })
            .collect();
        StatusPublisher { healths, memos, seq: 0 }
    }

    /// The status of node `k` at `now_utime`, with rates over the time since the last
    /// rate update.
    fn message(&mut self, k: usize, now_utime: i64, update_rates: bool) -> (hrc::NodeStatus, (NodeState, String)) {
        let h = &self.healths[k];
        let snap = h.snapshot();
        let memo = &mut self.memos[k];
        if update_rates || memo.rates.len() != snap.streams.len() {
            let dt_s = (now_utime - memo.counted_utime) as f64 * 1e-6;
            memo.rates = snap
                .streams
                .iter()
                .enumerate()
                .map(|(i, st)| match memo.counts.get(i) {
                    Some(before) if dt_s > 0.0 && memo.counted_utime > 0 => {
                        (st.count.saturating_sub(*before) as f64 / dt_s) as f32
                    }
                    _ => 0.0,
                })
                .collect();
            memo.counts = snap.streams.iter().map(|st| st.count).collect();
            memo.counted_utime = now_utime;
        }
        let loop_age_us = if snap.heartbeat_utime > 0 { (now_utime - snap.heartbeat_utime).max(0) } else { -1 };
        let (mut state, mut detail) = (snap.state, snap.detail);
        if state.is_running() && loop_age_us > LOOP_STALL_US {
            state = NodeState::Degraded;
            detail = format!("its loop has not run for {} ms", loop_age_us / 1000);
        }
        self.seq += 1;
        let id = h.identity();
        let streams: Vec<hrc::NodeStream> = snap
            .streams
            .iter()
            .zip(&memo.rates)
            .map(|(st, rate)| hrc::NodeStream {
                channel: st.channel.to_owned(),
                output: st.direction == Direction::Out,
                rate_hz: *rate,
                count: i64::try_from(st.count).unwrap_or(i64::MAX),
                refused: i64::try_from(st.refused).unwrap_or(i64::MAX),
                second_source: i64::try_from(st.second_source).unwrap_or(i64::MAX),
            })
            .collect();
        let counters: Vec<hrc::NodeCounter> = snap
            .counters
            .iter()
            .map(|(name, v)| hrc::NodeCounter {
                name: (*name).to_owned(),
                value: i64::try_from(*v).unwrap_or(i64::MAX),
            })
            .collect();
        let msg = hrc::NodeStatus {
            utime: now_utime,
            seq: self.seq,
            node: id.kind.name().to_owned(),
            instance_id: id.instance_id,
            host: id.host.clone(),
            pid: i32::try_from(id.pid).unwrap_or(-1),
            started_utime: id.started_utime,
            state: state.code(),
            detail: detail.clone(),
            loop_age_us,
            num_streams: streams.len() as i16,
            streams,
            num_counters: counters.len() as i16,
            counters,
        };
        (msg, (state, detail))
    }

    /// Publishes what is due at `now_utime` (or everything, with `all`).
    pub fn tick(&mut self, lcm: &Lcm, now_utime: i64, all: bool) -> Result<(), BusError> {
        for k in 0..self.healths.len() {
            let due = all || now_utime - self.memos[k].published_utime >= STATUS_PERIOD_US;
            let snap_state = self.healths[k].state();
            let changed = self.memos[k].state.as_ref().is_none_or(|(s, _)| *s != snap_state);
            if !(due || changed) {
                continue;
            }
            let (msg, state) = self.message(k, now_utime, due);
            lcm.publish(channels::NODE_STATUS, &msg)?;
            let memo = &mut self.memos[k];
            memo.state = Some(state);
            if due {
                memo.published_utime = now_utime;
            }
        }
        Ok(())
    }
}

/// A thread publishing the statuses of some nodes until [`StatusThread::finish`].
#[derive(Debug)]
pub struct StatusThread {
    stop: Arc<AtomicBool>,
    handle: Option<JoinHandle<StatusPublisher>>,
    lcm: Lcm,
}

impl StatusThread {
    /// Stops the thread and publishes every node's final status once more (call it after
    /// the nodes ended, so that their last state is on the bus).
    pub fn finish(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(Ok(mut p)) = self.handle.take().map(JoinHandle::join) {
            let _ = p.tick(&self.lcm, now_utime(), true);
        }
    }
}

impl Drop for StatusThread {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Publishes the statuses of `healths` on `lcm` as they fall due (2 Hz) and as soon as a
/// state changes, until finished.
pub fn spawn_status_thread(lcm: &Lcm, healths: Vec<Arc<Health>>) -> std::io::Result<StatusThread> {
    let stop = Arc::new(AtomicBool::new(false));
    let waker = Arc::new(StatusWaker::default());
    for h in &healths {
        h.set_waker(waker.clone());
    }
    let handle = {
        let (lcm, stop) = (lcm.clone(), stop.clone());
        std::thread::Builder::new().name("node-status".into()).spawn(move || {
            let mut p = StatusPublisher::new(healths);
            while !stop.load(Ordering::Relaxed) {
                // A failed publish is retried at the next tick; the nodes go on.
                let _ = p.tick(&lcm, now_utime(), false);
                // Woken at once by a state change, else every 50 ms for the periodic ones.
                waker.wait(Duration::from_millis(50));
            }
            p
        })?
    };
    Ok(StatusThread { stop, handle: Some(handle), lcm: lcm.clone() })
}

/// Why nodes were not ready in time.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NotReady {
    /// The nodes not ready, with what their last status said (or that none came).
    pub waiting: Vec<(NodeKind, String)>,
}

impl std::fmt::Display for NotReady {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let parts: Vec<String> = self.waiting.iter().map(|(k, why)| format!("{k} ({why})")).collect();
        write!(f, "not ready: {}", parts.join(", "))
    }
}

impl std::error::Error for NotReady {}

/// Waits on `statuses` (a subscription to `HRC_NODE_STATUS` made before the nodes
/// started) until every instance in `expected` has announced that it runs, the timeout
/// passes, or `shutdown` is set. A node that announced failure ends the wait at once.
pub fn wait_ready(
    statuses: &hrc_bus::Subscription<hrc::NodeStatus>,
    expected: &[(NodeKind, i64)],
    timeout: Duration,
    shutdown: &Shutdown,
) -> Result<(), NotReady> {
    let deadline = Instant::now() + timeout;
    let mut last: Vec<Option<(NodeState, String)>> = vec![None; expected.len()];
    let pending = |last: &[Option<(NodeState, String)>]| -> Vec<(NodeKind, String)> {
        expected
            .iter()
            .zip(last)
            .filter(|(_, s)| !s.as_ref().is_some_and(|(st, _)| st.is_running()))
            .map(|((k, _), s)| {
                let why = match s {
                    None => "no status yet".to_owned(),
                    Some((st, d)) if d.is_empty() => st.name().to_owned(),
                    Some((st, d)) => format!("{}: {d}", st.name()),
                };
                (*k, why)
            })
            .collect()
    };
    loop {
        if let Ok(Some(Ok(s))) = statuses.recv_timeout(Duration::from_millis(20))
            && let Some(i) = expected.iter().position(|(_, id)| *id == s.msg.instance_id)
        {
            let state = NodeState::from_code(s.msg.state).unwrap_or(NodeState::Starting);
            last[i] = Some((state, s.msg.detail.clone()));
            if state == NodeState::Failed {
                return Err(NotReady { waiting: pending(&last) });
            }
        }
        let waiting = pending(&last);
        if waiting.is_empty() {
            return Ok(());
        }
        if Instant::now() >= deadline || shutdown.is_set() {
            return Err(NotReady { waiting });
        }
    }
}
