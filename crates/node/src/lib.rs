//! What every node of the cell shares.
//!
//! A node is one unit of the cell on the bus: the simulated robot, a hardware bridge,
//! the controller, the twin, the voice layer (decision layer, skill endpoint, speech) or
//! the scripted operator. Alone in its process or with others in one, each has
//!
//! - a [`NodeKind`], the name `hrc status` lists it by, and an identity ([`Identity`]:
//!   instance id, host, pid, start time);
//! - a [`Shutdown`] token that ends its loop;
//! - a [`Health`]: its [`NodeState`], the last problem, what it consumed and produced per
//!   channel, named counters (messages dropped and why) and a heartbeat of its loop. The
//!   loop updates atomics and allocates nothing; a [`StatusPublisher`] turns it into
//!   `node_status_t` on `HRC_NODE_STATUS` at 2 Hz, and at once when the state changes;
//! - on the reading side, a [`Directory`] keeps the newest status of every node heard,
//!   so that the decision layer knows whether the twin and the controller run and
//!   `hrc status` can list the cell.
//!
//! Readiness is announced, not assumed: a node is [`NodeState::Starting`] until its
//! loop has subscribed to everything it reads; then it says [`NodeState::Ready`] on the
//! bus, and whoever composes a cell waits for that ([`wait_ready`]).
//!
//! The modules are private; what they define is re-exported here:
//!
//! - `health`: [`Health`], [`Identity`], and the handles a loop counts through
//!   ([`Stream`], [`Counter`]);
//! - `publisher`: [`StatusPublisher`], its thread ([`spawn_status_thread`]), and
//!   [`wait_ready`];
//! - `directory`: [`Directory`], and why no node of a kind runs ([`Absence`]).

mod directory;
mod health;
mod publisher;

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use hrc_bus::auth::{CellKey, Guard, Signer};
use hrc_bus::{BusError, Lcm, Message};

pub use directory::{Absence, Directory, NodeEntry, STATUS_TIMEOUT_S};
pub use health::{
    Counter, Direction, Health, HealthSnapshot, Identity, MAX_COUNTERS, MAX_STREAMS, StatusWaker, Stream,
};
pub use publisher::{
    LOOP_STALL_US, NotReady, STATUS_PERIOD_US, StatusPublisher, StatusThread, spawn_status_thread, wait_ready,
};

/// The kinds of node, by the name they carry on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum NodeKind {
    /// The simulated UR10e and mocap (`hrc sim`).
    Sim,
    /// The UR10e over RTDE (`hrc bridge ur`).
    BridgeUr,
    /// OptiTrack over NatNet (`hrc bridge natnet`).
    BridgeNatnet,
    /// The live controller (`hrc controller`).
    Controller,
    /// The prediction module (`hrc twin`).
    Twin,
    /// The decision layer, the skill endpoint and speech (`hrc voice`).
    Voice,
    /// The scripted operator (`hrc operator`).
    Operator,
}

impl NodeKind {
    /// Every kind, in the order `hrc status` lists them.
    pub const ALL: [NodeKind; 7] = [
        NodeKind::Sim,
        NodeKind::BridgeUr,
        NodeKind::BridgeNatnet,
        NodeKind::Controller,
        NodeKind::Twin,
        NodeKind::Voice,
        NodeKind::Operator,
    ];

    /// The name on the bus.
    pub fn name(self) -> &'static str {
        match self {
            NodeKind::Sim => "sim",
            NodeKind::BridgeUr => "bridge-ur",
            NodeKind::BridgeNatnet => "bridge-natnet",
            NodeKind::Controller => "controller",
            NodeKind::Twin => "twin",
            NodeKind::Voice => "voice",
            NodeKind::Operator => "operator",
        }
    }

    /// The kind of a name on the bus.
    pub fn from_name(name: &str) -> Option<NodeKind> {
        NodeKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl std::fmt::Display for NodeKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a node is doing, as `node_status_t.state` says.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NodeState {
    /// Setting up; not subscribed to all its inputs yet.
    Starting,
    /// Running normally.
    Ready,
    /// Running, but not doing its job fully (stale input, a lost device); the detail says why.
    Degraded,
    /// Ended with an error; the detail says which.
    Failed,
    /// Ended normally.
    Stopped,
}

impl NodeState {
    /// The wire code.
    pub fn code(self) -> i8 {
        use hrc_msgs::hrc::NodeStatus as S;
        match self {
            NodeState::Starting => S::STATE_STARTING,
            NodeState::Ready => S::STATE_READY,
            NodeState::Degraded => S::STATE_DEGRADED,
            NodeState::Failed => S::STATE_FAILED,
            NodeState::Stopped => S::STATE_STOPPED,
        }
    }

    /// The state of a wire code (`None`: unknown).
    pub fn from_code(code: i8) -> Option<NodeState> {
        [NodeState::Starting, NodeState::Ready, NodeState::Degraded, NodeState::Failed, NodeState::Stopped]
            .into_iter()
            .find(|s| s.code() == code)
    }

    /// Lower-case name (`hrc status`).
    pub fn name(self) -> &'static str {
        match self {
            NodeState::Starting => "starting",
            NodeState::Ready => "ready",
            NodeState::Degraded => "degraded",
            NodeState::Failed => "failed",
            NodeState::Stopped => "stopped",
        }
    }

    /// The node runs (ready or degraded).
    pub fn is_running(self) -> bool {
        matches!(self, NodeState::Ready | NodeState::Degraded)
    }
}

/// Ends a node's loop. Clones share the flag: a composition hands one token to all its
/// nodes, and setting it ends them all.
#[derive(Debug, Clone, Default)]
pub struct Shutdown {
    flag: Arc<AtomicBool>,
}

impl Shutdown {
    /// A token not set.
    pub fn new() -> Shutdown {
        Shutdown::default()
    }

    /// A token around an existing flag (for callers that hold one already).
    pub fn from_flag(flag: Arc<AtomicBool>) -> Shutdown {
        Shutdown { flag }
    }

    /// Asks every holder to end.
    pub fn set(&self) {
        self.flag.store(true, Ordering::Relaxed);
    }

    /// Whether ending was asked.
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// The flag itself, for APIs that take `&AtomicBool`.
    pub fn flag(&self) -> &AtomicBool {
        &self.flag
    }

    /// Sleeps up to `d`, waking early when the token is set; returns whether it is set.
    pub fn sleep(&self, d: Duration) -> bool {
        let until = Instant::now() + d;
        while !self.is_set() {
            let now = Instant::now();
            if now >= until {
                break;
            }
            std::thread::sleep((until - now).min(Duration::from_millis(10)));
        }
        self.is_set()
    }
}

/// On a one-source stream (commands at the robot, state and mocap at the controller and
/// the twin), the followed sender must be silent this long before another one is
/// followed, µs: longer than any gap of a live 500 Hz or 120 Hz stream, shorter than a
/// killed node takes to be replaced.
pub const SOURCE_SWITCH_US: i64 = 300_000;

/// What a node's loop needs from whoever runs it: the bus, the shutdown token, its
/// health, and its signer (the node's instance id and the cell key, if any).
#[derive(Debug, Clone)]
pub struct NodeContext {
    /// The bus.
    pub lcm: Lcm,
    /// Ends the loop.
    pub shutdown: Shutdown,
    /// Its health, published by whoever runs it.
    pub health: Arc<Health>,
    /// Stamps what it publishes on authenticated channels.
    pub signer: Arc<Signer>,
    key: Option<Arc<CellKey>>,
}

impl NodeContext {
    /// A context for a new node of `kind` on `lcm`, with the cell key or without one.
    pub fn new(lcm: &Lcm, kind: NodeKind, shutdown: &Shutdown, key: Option<Arc<CellKey>>) -> NodeContext {
        let health = Arc::new(Health::new(kind));
        let signer = Arc::new(Signer::new(health.identity().instance_id, key.clone()));
        NodeContext { lcm: lcm.clone(), shutdown: shutdown.clone(), health, signer, key }
    }

    /// The cell key, if the node holds one.
    pub fn key(&self) -> Option<&Arc<CellKey>> {
        self.key.as_ref()
    }

    /// A guard for an authenticated channel: with the key, only signed messages in
    /// rising order per sender.
    pub fn guard(&self) -> Guard {
        Guard::new(self.key.clone())
    }

    /// Subscribes to an authenticated stream that must have one source: messages of the
    /// first sender are taken, a second sender's are refused and counted
    /// (`Subscription::guard_stats`) until the first has been silent for
    /// [`SOURCE_SWITCH_US`]. The robot side follows one controller this way.
    pub fn subscribe_one_source<T: Message>(
        &self,
        channel: &str,
        queue_len: usize,
    ) -> Result<hrc_bus::Subscription<T>, BusError> {
        self.lcm.subscribe_guarded::<T>(channel, queue_len, self.guard().one_source(SOURCE_SWITCH_US))
    }

    /// Publishes `msg`, stamped with this node's sender id (and MAC) on an authenticated
    /// channel.
    pub fn publish<T: Message>(&self, channel: &str, msg: &T) -> Result<(), BusError> {
        self.lcm.publish_signed(channel, msg, &self.signer)
    }
}

/// A random positive 63-bit number from the operating system (instance ids).
pub fn random_id() -> i64 {
    let mut b = [0u8; 8];
    // The system's generator only fails where no entropy source exists at all; the
    // time and pid then still make ids of concurrent processes differ.
    if ring::rand::SecureRandom::fill(&ring::rand::SystemRandom::new(), &mut b).is_err() {
        let t = hrc_bus::now_utime() as u64;
        b = (t ^ (u64::from(std::process::id()) << 40)).to_le_bytes();
    }
    (u64::from_le_bytes(b) >> 1).max(1) as i64
}
