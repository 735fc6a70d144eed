//! The one harness: every node of the cell is a [`Node`], and a [`Composition`] runs any
//! set of them in one process on one bus.
//!
//! Each node runs on a thread of its own with a [`NodeContext`]: the bus, the shared
//! [`Shutdown`] token, its [`hrc_node::Health`] and its signer. One thread publishes the
//! health of every node of the composition on `HRC_NODE_STATUS`. Nodes start in
//! [`Stage`]s — consumers (controller, twin, voice, bridges), then the simulated robot,
//! then the scripted operator — and the next stage starts only when every node of the
//! previous one has announced on the bus that it runs: readiness is a handshake, not a
//! sleep. In one process the cell is one unit: when any node ends, for whatever reason,
//! the token is set and every other node ends too; a node that failed makes
//! [`Running::join`] fail with its reason.

use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use hrc_bus::Lcm;
use hrc_bus::auth::CellKey;
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeContext, NodeKind, NotReady, Shutdown, spawn_status_thread, wait_ready};

use crate::nodes::NodeReport;

/// Why a node failed: any error, with its chain.
pub type NodeFailure = Box<dyn std::error::Error + Send + Sync>;

/// When a node starts in its composition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Stage {
    /// Nodes that consume what others produce: controller, twin, voice, bridges.
    Consumers,
    /// The simulated robot (in lockstep it waits for the controller's answers).
    Producers,
    /// The scripted operator (it starts the job).
    Operator,
}

/// One unit of the cell that runs on the bus until its context's shutdown.
pub trait Node: Send {
    /// Its kind (its name on the bus).
    fn kind(&self) -> NodeKind;

    /// When it starts in a composition.
    fn stage(&self) -> Stage {
        Stage::Consumers
    }

    /// Runs it: subscribes, says it is ready (`ctx.health.ready()`), runs until
    /// `ctx.shutdown` is set or its work is done, and reports.
    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure>;
}

/// A cell that could not run.
#[derive(Debug)]
#[non_exhaustive]
pub enum CellError {
    /// A part could not be built.
    Setup {
        /// Which part.
        what: String,
        /// Why.
        source: NodeFailure,
    },
    /// Nodes did not announce themselves ready in time.
    NotReady(NotReady),
    /// Nodes failed (in the order they ended); the cell ended.
    Failed(Vec<(NodeKind, String)>),
}

impl std::fmt::Display for CellError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CellError::Setup { what, source } => write!(f, "{what}: {source}"),
            CellError::NotReady(e) => write!(f, "the cell did not come up: {e}"),
            CellError::Failed(nodes) => {
                let parts: Vec<String> = nodes.iter().map(|(k, why)| format!("{k}: {why}")).collect();
                write!(f, "nodes failed: {}", parts.join("; "))
            }
        }
    }
}

impl std::error::Error for CellError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            CellError::Setup { source, .. } => Some(source.as_ref()),
            CellError::NotReady(e) => Some(e),
            CellError::Failed(_) => None,
        }
    }
}

impl CellError {
    /// A setup error of `what`.
    pub fn setup(what: impl Into<String>, source: impl Into<NodeFailure>) -> CellError {
        CellError::Setup { what: what.into(), source: source.into() }
    }
}

/// Nodes to run together.
pub struct Composition {
    nodes: Vec<Box<dyn Node>>,
    key: Option<Arc<CellKey>>,
    ready_timeout: Duration,
}

impl std::fmt::Debug for Composition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kinds: Vec<NodeKind> = self.nodes.iter().map(|n| n.kind()).collect();
        f.debug_struct("Composition").field("nodes", &kinds).finish_non_exhaustive()
    }
}

impl Composition {
    /// An empty composition; its nodes sign with `key` (or hold none).
    pub fn new(key: Option<Arc<CellKey>>) -> Composition {
        Composition { nodes: Vec::new(), key, ready_timeout: Duration::from_secs(60) }
    }

    /// Adds a node.
    pub fn add(&mut self, node: impl Node + 'static) -> &mut Composition {
        self.nodes.push(Box::new(node));
        self
    }

    /// How long a stage may take to come up (default 60 s).
    pub fn ready_timeout(&mut self, timeout: Duration) -> &mut Composition {
        self.ready_timeout = timeout;
        self
    }

    /// The kinds of its nodes.
    pub fn kinds(&self) -> Vec<NodeKind> {
        self.nodes.iter().map(|n| n.kind()).collect()
    }

    /// Starts every node, stage by stage, each stage once the previous one announced
    /// that it runs. On an error every started node is stopped and joined.
    pub fn start(self, lcm: &Lcm, shutdown: &Shutdown) -> Result<Running, CellError> {
        let Composition { nodes, key, ready_timeout } = self;
        // Subscribed before any node can announce itself (memq delivers only to
        // subscriptions that exist).
        let statuses = lcm
            .subscribe::<hrc::NodeStatus>(channels::NODE_STATUS, 1024)
            .map_err(|e| CellError::setup("the node status subscription", e))?;
        let mut staged: Vec<(Stage, Box<dyn Node>, NodeContext)> = nodes
            .into_iter()
            .map(|n| {
                let ctx = NodeContext::new(lcm, n.kind(), shutdown, key.clone());
                (n.stage(), n, ctx)
            })
            .collect();
        staged.sort_by_key(|(stage, _, _)| *stage);
        let status = spawn_status_thread(lcm, staged.iter().map(|(_, _, c)| c.health.clone()).collect())
            .map_err(|e| CellError::setup("the node status thread", e))?;
        let mut running = Running { threads: Vec::new(), status: Some(status), shutdown: shutdown.clone() };
        let mut staged = staged.into_iter().peekable();
        while let Some((stage, _, _)) = staged.peek() {
            let stage = *stage;
            let mut expected = Vec::new();
            while let Some((_, node, ctx)) = staged.next_if(|(s, _, _)| *s == stage) {
                let kind = node.kind();
                expected.push((kind, ctx.health.identity().instance_id));
                if let Err(e) = running.spawn(node, ctx) {
                    shutdown.set();
                    let _ = running.join();
                    return Err(e);
                }
            }
            if let Err(e) = wait_ready(&statuses, &expected, ready_timeout, shutdown) {
                shutdown.set();
                return Err(match running.join() {
                    Err(failed @ CellError::Failed(_)) => failed,
                    _ => CellError::NotReady(e),
                });
            }
        }
        Ok(running)
    }

    /// [`Composition::start`], then [`Running::join`].
    pub fn run(self, lcm: &Lcm, shutdown: &Shutdown) -> Result<Reports, CellError> {
        self.start(lcm, shutdown)?.join()
    }
}

/// A node's thread: its kind, its instance id, and what it returns (its report, or
/// why it failed).
type NodeThread = (NodeKind, i64, JoinHandle<Result<NodeReport, String>>);

/// A started composition.
#[derive(Debug)]
pub struct Running {
    threads: Vec<NodeThread>,
    status: Option<hrc_node::StatusThread>,
    shutdown: Shutdown,
}

impl Running {
    fn spawn(&mut self, node: Box<dyn Node>, ctx: NodeContext) -> Result<(), CellError> {
        let kind = node.kind();
        let id = ctx.health.identity().instance_id;
        let handle = std::thread::Builder::new()
            .name(kind.name().into())
            .spawn(move || {
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| node.run(&ctx)));
                let r = match r {
                    Ok(Ok(report)) => {
                        ctx.health.stopped();
                        Ok(report)
                    }
                    Ok(Err(e)) => {
                        let why = error_chain(e.as_ref());
                        ctx.health.failed(&why);
                        Err(why)
                    }
                    Err(_) => {
                        ctx.health.failed("panicked");
                        Err("panicked".to_owned())
                    }
                };
                // One process, one cell: a node that ends ends the others.
                ctx.shutdown.set();
                r
            })
            .map_err(|e| CellError::setup(format!("the {kind} thread"), e))?;
        self.threads.push((kind, id, handle));
        Ok(())
    }

    /// The nodes started, with their instance ids.
    pub fn instances(&self) -> Vec<(NodeKind, i64)> {
        self.threads.iter().map(|(k, id, _)| (*k, *id)).collect()
    }

    /// Asks every node to end.
    pub fn stop(&self) {
        self.shutdown.set();
    }

    /// Waits until every node ended (the first to end ends the others) and returns
    /// their reports, or the reasons of those that failed.
    pub fn join(mut self) -> Result<Reports, CellError> {
        let mut reports = Vec::new();
        let mut failed = Vec::new();
        for (kind, _, h) in std::mem::take(&mut self.threads) {
            match h.join() {
                Ok(Ok(r)) => reports.push((kind, r)),
                Ok(Err(why)) => failed.push((kind, why)),
                Err(_) => failed.push((kind, "panicked".to_owned())),
            }
        }
        if let Some(s) = self.status.take() {
            s.finish();
        }
        if failed.is_empty() { Ok(Reports { reports }) } else { Err(CellError::Failed(failed)) }
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if !self.threads.is_empty() {
            self.shutdown.set();
        }
    }
}

/// An error with its sources, "outer: inner: innermost".
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut cur = e.source();
    while let Some(c) = cur {
        let t = c.to_string();
        if !s.ends_with(&t) {
            s.push_str(": ");
            s.push_str(&t);
        }
        cur = c.source();
    }
    s
}

/// What the nodes of a composition reported.
#[derive(Debug, Default)]
pub struct Reports {
    /// Each node's report, by kind.
    pub reports: Vec<(NodeKind, NodeReport)>,
}

impl Reports {
    /// Takes the report of the first node of `kind`.
    pub fn take(&mut self, kind: NodeKind) -> Option<NodeReport> {
        let i = self.reports.iter().position(|(k, _)| *k == kind)?;
        Some(self.reports.remove(i).1)
    }
}
