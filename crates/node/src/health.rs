//! A node's health: state, last problem, per-channel counts, named counters, heartbeat.
//!
//! Streams and counters are registered while the node sets up (they name what it reads
//! and writes) and counted from its loop with one atomic add each: no lock and no
//! allocation on the hot path. Slots are fixed ([`MAX_STREAMS`], [`MAX_COUNTERS`]); a
//! registration past them gives a handle that counts nothing, which only loses a line of
//! `hrc status`, never a message.

use std::sync::atomic::{AtomicI64, AtomicU8, AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock, PoisonError};
use std::time::Duration;

use crate::{NodeKind, NodeState};

/// Channels a node can report.
pub const MAX_STREAMS: usize = 16;
/// Named counters a node can report.
pub const MAX_COUNTERS: usize = 16;

/// Whether a node reads or writes a channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// Consumed.
    In,
    /// Produced.
    Out,
}

/// Who a node is: the same for the whole life of its process.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Identity {
    /// Its kind.
    pub kind: NodeKind,
    /// Random at start; the sender id of everything it publishes.
    pub instance_id: i64,
    /// The host's name.
    pub host: String,
    /// The process id.
    pub pid: u32,
    /// When it started, µs since the Unix epoch.
    pub started_utime: i64,
}

impl Identity {
    /// A new identity of `kind` in this process.
    pub fn new(kind: NodeKind) -> Identity {
        Identity {
            kind,
            instance_id: crate::random_id(),
            host: host_name(),
            pid: std::process::id(),
            started_utime: hrc_bus::now_utime(),
        }
    }
}

/// The host's name (Linux: the kernel's; elsewhere "localhost").
fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|s| s.trim().to_owned())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "localhost".to_owned())
}

#[derive(Debug, Default)]
struct StreamSlot {
    meta: OnceLock<(&'static str, Direction)>,
    count: AtomicU64,
    refused: AtomicU64,
    second_source: AtomicU64,
}

#[derive(Debug, Default)]
struct CounterSlot {
    name: OnceLock<&'static str>,
    value: AtomicU64,
}

/// A registered stream (copyable handle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stream(usize);

impl Stream {
    /// A handle that counts nothing (for a channel a node does not use this run).
    pub const NONE: Stream = Stream(usize::MAX);
}

/// A registered counter (copyable handle).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counter(usize);

/// Wakes a status publisher when a node's state changes, so that the change is on the
/// bus at once (a composition waits for it) instead of at the next poll.
#[derive(Debug, Default)]
pub struct StatusWaker {
    changed: Mutex<bool>,
    cv: Condvar,
}

impl StatusWaker {
    /// Marks a change and wakes the waiting publisher.
    pub fn wake(&self) {
        *self.changed.lock().unwrap_or_else(PoisonError::into_inner) = true;
        self.cv.notify_all();
    }

    /// Waits up to `timeout` for a change; returns whether there was one.
    pub fn wait(&self, timeout: Duration) -> bool {
        let g = self.changed.lock().unwrap_or_else(PoisonError::into_inner);
        let (mut g, _) = self.cv.wait_timeout_while(g, timeout, |c| !*c).unwrap_or_else(PoisonError::into_inner);
        std::mem::take(&mut *g)
    }
}

/// A node's health, shared by its loop and its status publisher.
#[derive(Debug)]
pub struct Health {
    waker: OnceLock<Arc<StatusWaker>>,
    identity: Identity,
    state: AtomicU8,
    detail: Mutex<String>,
    heartbeat_utime: AtomicI64,
    streams: [StreamSlot; MAX_STREAMS],
    n_streams: AtomicUsize,
    counters: [CounterSlot; MAX_COUNTERS],
    n_counters: AtomicUsize,
}

/// What a [`Health`] shows at one moment.
#[derive(Debug, Clone, PartialEq)]
pub struct HealthSnapshot {
    /// The state.
    pub state: NodeState,
    /// The last problem, or what degrades it.
    pub detail: String,
    /// When the loop last ran, µs (0: not yet).
    pub heartbeat_utime: i64,
    /// Per stream.
    pub streams: Vec<StreamCount>,
    /// (name, value) per counter.
    pub counters: Vec<(&'static str, u64)>,
}

/// One stream of a [`HealthSnapshot`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StreamCount {
    /// The channel.
    pub channel: &'static str,
    /// Read or written.
    pub direction: Direction,
    /// Messages taken or sent.
    pub count: u64,
    /// Messages its guard dropped: unsigned, a bad MAC, replayed, too old or too new,
    /// under a sender id two sources share.
    pub refused: u64,
    /// Messages its guard dropped as coming from a second source.
    pub second_source: u64,
}

fn state_index(s: NodeState) -> u8 {
    match s {
        NodeState::Starting => 0,
        NodeState::Ready => 1,
        NodeState::Degraded => 2,
        NodeState::Failed => 3,
        NodeState::Stopped => 4,
    }
}

fn state_of(i: u8) -> NodeState {
    match i {
        0 => NodeState::Starting,
        1 => NodeState::Ready,
        2 => NodeState::Degraded,
        3 => NodeState::Failed,
        _ => NodeState::Stopped,
    }
}

impl Health {
    /// A starting node of `kind` with a new identity.
    pub fn new(kind: NodeKind) -> Health {
        Health::with_identity(Identity::new(kind))
    }

    /// A starting node with this identity.
    pub fn with_identity(identity: Identity) -> Health {
        Health {
            waker: OnceLock::new(),
            identity,
            state: AtomicU8::new(state_index(NodeState::Starting)),
            detail: Mutex::new(String::new()),
            heartbeat_utime: AtomicI64::new(0),
            streams: Default::default(),
            n_streams: AtomicUsize::new(0),
            counters: Default::default(),
            n_counters: AtomicUsize::new(0),
        }
    }

    /// Who the node is.
    pub fn identity(&self) -> &Identity {
        &self.identity
    }

    /// Its kind.
    pub fn kind(&self) -> NodeKind {
        self.identity.kind
    }

    /// Registers a channel it reads or writes (setup time).
    pub fn stream(&self, channel: &'static str, direction: Direction) -> Stream {
        let i = self.n_streams.fetch_add(1, Ordering::Relaxed);
        match self.streams.get(i) {
            Some(slot) => {
                let _ = slot.meta.set((channel, direction));
                Stream(i)
            }
            None => Stream(usize::MAX),
        }
    }

    /// Counts one message of a stream.
    pub fn count(&self, s: Stream) {
        self.count_n(s, 1);
    }

    /// Counts `n` messages of a stream.
    pub fn count_n(&self, s: Stream, n: u64) {
        if let Some(slot) = self.streams.get(s.0) {
            slot.count.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Takes the totals of an input stream's guard (`Subscription::guard_stats`), so
    /// that its status reports what was refused; `None` (no guard) leaves them.
    pub fn guarded(&self, s: Stream, stats: Option<hrc_bus::auth::GuardStats>) {
        if let (Some(slot), Some(g)) = (self.streams.get(s.0), stats) {
            slot.refused.store(g.unsigned + g.bad_mac + g.replayed + g.stale + g.spoofed, Ordering::Relaxed);
            slot.second_source.store(g.second_source, Ordering::Relaxed);
        }
    }

    /// Registers a named counter (setup time).
    pub fn counter(&self, name: &'static str) -> Counter {
        let i = self.n_counters.fetch_add(1, Ordering::Relaxed);
        match self.counters.get(i) {
            Some(slot) => {
                let _ = slot.name.set(name);
                Counter(i)
            }
            None => Counter(usize::MAX),
        }
    }

    /// Adds to a counter.
    pub fn add(&self, c: Counter, n: u64) {
        if let Some(slot) = self.counters.get(c.0) {
            slot.value.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// A counter's value.
    pub fn value(&self, c: Counter) -> u64 {
        self.counters.get(c.0).map_or(0, |s| s.value.load(Ordering::Relaxed))
    }

    /// The state.
    pub fn state(&self) -> NodeState {
        state_of(self.state.load(Ordering::Relaxed))
    }

    /// The detail.
    pub fn detail(&self) -> String {
        self.detail.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    fn set(&self, state: NodeState, detail: &str) {
        // An ended node stays ended.
        if matches!(self.state(), NodeState::Failed | NodeState::Stopped) {
            return;
        }
        let mut d = self.detail.lock().unwrap_or_else(PoisonError::into_inner);
        if d.as_str() != detail {
            d.clear();
            d.push_str(detail);
        }
        let before = self.state.swap(state_index(state), Ordering::Relaxed);
        if before != state_index(state)
            && let Some(w) = self.waker.get()
        {
            w.wake();
        }
    }

    /// Who to wake when the state changes (the status publisher; set once).
    pub fn set_waker(&self, waker: Arc<StatusWaker>) {
        let _ = self.waker.set(waker);
    }

    /// Subscribed to everything it reads: it runs.
    pub fn ready(&self) {
        self.set(NodeState::Ready, "");
    }

    /// Running but not fully doing its job, and why. Cheap when nothing changed.
    pub fn degraded(&self, why: &str) {
        if self.state() == NodeState::Degraded
            && self.detail.lock().unwrap_or_else(PoisonError::into_inner).as_str() == why
        {
            return;
        }
        self.set(NodeState::Degraded, why);
    }

    /// Back to normal after [`Health::degraded`]. Cheap when nothing changed.
    pub fn recovered(&self) {
        if self.state() == NodeState::Degraded {
            self.set(NodeState::Ready, "");
        }
    }

    /// Ended with an error.
    pub fn failed(&self, why: &str) {
        self.set(NodeState::Failed, why);
    }

    /// Ended normally.
    pub fn stopped(&self) {
        self.set(NodeState::Stopped, "");
    }

    /// The loop ran at `now_utime`.
    pub fn beat(&self, now_utime: i64) {
        self.heartbeat_utime.store(now_utime, Ordering::Relaxed);
    }

    /// Everything at this moment.
    pub fn snapshot(&self) -> HealthSnapshot {
        let n = self.n_streams.load(Ordering::Relaxed).min(MAX_STREAMS);
        let streams = self.streams[..n]
            .iter()
            .filter_map(|s| {
                s.meta.get().map(|(channel, direction)| StreamCount {
                    channel,
                    direction: *direction,
                    count: s.count.load(Ordering::Relaxed),
                    refused: s.refused.load(Ordering::Relaxed),
                    second_source: s.second_source.load(Ordering::Relaxed),
                })
            })
            .collect();
        let n = self.n_counters.load(Ordering::Relaxed).min(MAX_COUNTERS);
        let counters = self.counters[..n]
            .iter()
            .filter_map(|s| s.name.get().map(|name| (*name, s.value.load(Ordering::Relaxed))))
            .collect();
        HealthSnapshot {
            state: self.state(),
            detail: self.detail(),
            heartbeat_utime: self.heartbeat_utime.load(Ordering::Relaxed),
            streams,
            counters,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_and_counters_count_and_an_ended_node_stays_ended() {
        let h = Health::new(NodeKind::Twin);
        let s = h.stream("HRC_UR10E_STATE", Direction::In);
        let c = h.counter("refused");
        h.count(s);
        h.count_n(s, 2);
        h.add(c, 5);
        assert_eq!(h.state(), NodeState::Starting);
        h.ready();
        h.degraded("no state");
        assert_eq!((h.state(), h.detail().as_str()), (NodeState::Degraded, "no state"));
        h.recovered();
        assert_eq!(h.state(), NodeState::Ready);
        h.failed("bus");
        h.ready();
        assert_eq!((h.state(), h.detail().as_str()), (NodeState::Failed, "bus"));
        let snap = h.snapshot();
        let want = StreamCount {
            channel: "HRC_UR10E_STATE",
            direction: Direction::In,
            count: 3,
            refused: 0,
            second_source: 0,
        };
        assert_eq!(snap.streams, vec![want]);
        let g = hrc_bus::auth::GuardStats { bad_mac: 2, replayed: 1, second_source: 4, ..Default::default() };
        h.guarded(s, Some(g));
        assert_eq!((h.snapshot().streams[0].refused, h.snapshot().streams[0].second_source), (3, 4));
        assert_eq!(snap.counters, vec![("refused", 5)]);
    }

    #[test]
    fn registrations_past_the_slots_count_nothing() {
        let h = Health::new(NodeKind::Sim);
        let handles: Vec<Stream> = (0..MAX_STREAMS + 2).map(|_| h.stream("X", Direction::Out)).collect();
        for s in &handles {
            h.count(*s);
        }
        let snap = h.snapshot();
        assert_eq!(snap.streams.len(), MAX_STREAMS);
        assert!(snap.streams.iter().all(|s| s.count == 1));
    }
}
