//! The reading side: the newest status of every node heard on `HRC_NODE_STATUS`.

use hrc_msgs::hrc;

use crate::{NodeKind, NodeState};

/// A node whose status has not arrived for this long is gone, s (it reports at 2 Hz).
pub const STATUS_TIMEOUT_S: f64 = 1.5;

/// Entries not heard from for this long are forgotten, s.
const FORGET_S: f64 = 60.0;

/// Nodes kept at most (statuses from further instances are ignored until old ones are
/// forgotten).
const MAX_ENTRIES: usize = 64;

/// One node as its newest status showed it.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeEntry {
    /// Its kind (`None`: a name this build does not know).
    pub kind: Option<NodeKind>,
    /// When its newest status arrived, on the reader's clock, µs.
    pub received_utime: i64,
    /// The newest status.
    pub status: hrc::NodeStatus,
}

impl NodeEntry {
    /// Its state (an unknown code counts as starting).
    pub fn state(&self) -> NodeState {
        NodeState::from_code(self.status.state).unwrap_or(NodeState::Starting)
    }

    /// Seconds since its newest status at `now_utime`.
    pub fn age_s(&self, now_utime: i64) -> f64 {
        (now_utime - self.received_utime) as f64 * 1e-6
    }
}

/// Why no node of a kind runs.
#[derive(Debug, Clone, PartialEq)]
pub enum Absence {
    /// No status of that kind ever arrived.
    NeverSeen,
    /// The newest one is this old, s.
    Silent(f64),
    /// It said it ended (failed or stopped), with its detail.
    Ended(NodeState, String),
    /// It is still starting.
    Starting,
}

impl std::fmt::Display for Absence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Absence::NeverSeen => f.write_str("is not running"),
            Absence::Silent(age) => write!(f, "has not reported for {age:.1} seconds"),
            Absence::Ended(NodeState::Failed, d) if !d.is_empty() => write!(f, "has failed ({d})"),
            Absence::Ended(NodeState::Failed, _) => f.write_str("has failed"),
            Absence::Ended(..) => f.write_str("has stopped"),
            Absence::Starting => f.write_str("is still starting"),
        }
    }
}

/// Every node heard, by instance.
#[derive(Debug, Clone, Default)]
pub struct Directory {
    entries: Vec<NodeEntry>,
}

impl Directory {
    /// An empty directory.
    pub fn new() -> Directory {
        Directory::default()
    }

    /// Takes a status received at `now_utime`.
    pub fn on_status(&mut self, msg: &hrc::NodeStatus, now_utime: i64) {
        if let Some(e) = self.entries.iter_mut().find(|e| e.status.instance_id == msg.instance_id) {
            // Statuses of one instance can arrive out of order on a lossy network.
            if msg.seq >= e.status.seq {
                e.status.clone_from(msg);
                e.received_utime = now_utime;
            }
            return;
        }
        self.entries.retain(|e| e.age_s(now_utime) < FORGET_S);
        if self.entries.len() < MAX_ENTRIES {
            self.entries.push(NodeEntry {
                kind: NodeKind::from_name(&msg.node),
                received_utime: now_utime,
                status: msg.clone(),
            });
        }
    }

    /// A running node of `kind` (fresh and ready or degraded), or why there is none.
    pub fn running(&self, kind: NodeKind, now_utime: i64) -> Result<&NodeEntry, Absence> {
        let fresh = |e: &&NodeEntry| e.age_s(now_utime) <= STATUS_TIMEOUT_S;
        let of_kind = || self.entries.iter().filter(|e| e.kind == Some(kind));
        if let Some(e) = of_kind().filter(fresh).find(|e| e.state().is_running()) {
            return Ok(e);
        }
        // The most recent instance says why.
        match of_kind().max_by_key(|e| e.received_utime) {
            None => Err(Absence::NeverSeen),
            Some(e) if !fresh(&e) => Err(Absence::Silent(e.age_s(now_utime))),
            Some(e) => match e.state() {
                NodeState::Starting => Err(Absence::Starting),
                s => Err(Absence::Ended(s, e.status.detail.clone())),
            },
        }
    }

    /// Every entry, in the order first heard.
    pub fn entries(&self) -> &[NodeEntry] {
        &self.entries
    }

    /// The entry of an instance.
    pub fn instance(&self, instance_id: i64) -> Option<&NodeEntry> {
        self.entries.iter().find(|e| e.status.instance_id == instance_id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(kind: &str, id: i64, seq: i64, state: NodeState) -> hrc::NodeStatus {
        hrc::NodeStatus { node: kind.into(), instance_id: id, seq, state: state.code(), ..Default::default() }
    }

    #[test]
    fn a_node_runs_while_its_status_is_fresh_and_a_restart_is_picked_up() {
        let mut d = Directory::new();
        assert_eq!(d.running(NodeKind::Twin, 0), Err(Absence::NeverSeen));
        d.on_status(&status("twin", 7, 1, NodeState::Starting), 0);
        assert_eq!(d.running(NodeKind::Twin, 0), Err(Absence::Starting));
        d.on_status(&status("twin", 7, 2, NodeState::Ready), 100_000);
        assert!(d.running(NodeKind::Twin, 1_000_000).is_ok());
        assert!(d.running(NodeKind::Controller, 1_000_000).is_err());
        // Killed: silent.
        assert!(matches!(d.running(NodeKind::Twin, 2_000_000), Err(Absence::Silent(_))));
        // Restarted: a new instance.
        d.on_status(&status("twin", 8, 1, NodeState::Ready), 3_000_000);
        assert_eq!(d.running(NodeKind::Twin, 3_000_000).map(|e| e.status.instance_id), Ok(8));
        // An old status of an instance does not overwrite a newer one.
        d.on_status(&status("twin", 8, 5, NodeState::Failed), 3_100_000);
        d.on_status(&status("twin", 8, 4, NodeState::Ready), 3_200_000);
        assert_eq!(d.running(NodeKind::Twin, 3_200_000), Err(Absence::Ended(NodeState::Failed, String::new())));
    }
}
