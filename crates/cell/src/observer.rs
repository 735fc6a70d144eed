//! What an independent observer of the bus can tell about a run: the arm's distance to
//! every tracked body from the state and mocap streams alone ([`BusObserver`]), per
//! task in force, and the decision layer's counters from its state messages — the
//! job summary of `hrc up --scripted --json` and `hrc operator --json`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use hrc_config::{BodyTracker, CellConfig, Clearances, fill_obstacles};
use hrc_control::body_sample;
use hrc_msgs::{channels, hrc};
use hrc_node::NodeContext;

use crate::harness::NodeFailure;

/// The job summary an operator can give from what it saw on the bus.
#[derive(Debug, Clone, PartialEq)]
pub struct JobSummary {
    /// Job tasks done.
    pub tasks_done: u32,
    /// Tasks in the job.
    pub tasks_total: u32,
    /// Proposals the operator accepted.
    pub relaxations_accepted: u32,
    /// Proposals the operator rejected.
    pub relaxations_rejected: u32,
    /// Smallest arm–object surface distance per configured object, m.
    pub min_clearance_m: Vec<(String, f64)>,
    /// Smallest arm–operator surface distance, m.
    pub min_operator_distance_m: f64,
    /// Motions that failed.
    pub failed_motions: u32,
    /// Wall time of the run, s.
    pub wall_time_s: f64,
}

impl JobSummary {
    /// As one JSON object.
    pub fn to_json(&self) -> serde_json::Value {
        let clearance: serde_json::Map<String, serde_json::Value> =
            self.min_clearance_m.iter().map(|(n, d)| (n.clone(), json_number(*d))).collect();
        serde_json::json!({
            "tasks_done": self.tasks_done,
            "tasks_total": self.tasks_total,
            "relaxations_accepted": self.relaxations_accepted,
            "relaxations_rejected": self.relaxations_rejected,
            "min_clearance_m": clearance,
            "min_operator_distance_m": json_number(self.min_operator_distance_m),
            "failed_motions": self.failed_motions,
            "wall_time_s": self.wall_time_s,
        })
    }
}

/// A distance for JSON: `null` when nothing was observed (infinite).
fn json_number(v: f64) -> serde_json::Value {
    if v.is_finite() { serde_json::json!((v * 1e6).round() / 1e6) } else { serde_json::Value::Null }
}

/// The arm's distance to every tracked body, from the state and mocap on the bus: what
/// an independent observer can say about the clearance kept.
#[derive(Debug)]
pub struct BusObserver {
    cfg: CellConfig,
    bodies: Vec<BodyTracker>,
    clearances: Clearances,
    obstacles: Vec<hrc_cbf::Obstacle>,
    distances: Vec<f64>,
    /// Smallest distance per tracked body (operator first), m.
    pub min_m: Vec<f64>,
    /// Smallest arm–object distance per task in force (the newest active task), m.
    pub by_task: Vec<(i64, f64)>,
    task_id: i64,
}

impl BusObserver {
    /// An observer for this cell.
    pub fn new(cfg: &CellConfig) -> Result<BusObserver, NodeFailure> {
        let n = cfg.tracked_bodies().count();
        Ok(BusObserver {
            bodies: BodyTracker::for_cell(cfg),
            clearances: Clearances::new(hrc_config::ur10e_model()?),
            obstacles: Vec::with_capacity(n),
            distances: Vec::with_capacity(n),
            min_m: vec![f64::INFINITY; n],
            by_task: Vec::new(),
            task_id: 0,
            cfg: cfg.clone(),
        })
    }

    /// A mocap frame.
    pub fn on_mocap(&mut self, f: &hrc::MocapFrame) {
        for b in &f.bodies {
            if let Some(t) = self.bodies.iter_mut().find(|t| t.name == b.name) {
                t.update(f.utime, &body_sample(b));
            }
        }
    }

    /// A robot state: distances once every body has been seen.
    pub fn on_state(&mut self, s: &hrc::Ur10eState) {
        if self.bodies.iter().any(|b| b.last_utime.is_none()) || !s.q_rad.iter().all(|v| v.is_finite()) {
            return;
        }
        let bodies = &self.bodies;
        let clearance: Vec<f64> = self.cfg.obstacles.iter().map(|o| o.clearance_m).collect();
        fill_obstacles(&self.cfg, &clearance, |k| bodies[k].pose(), &mut self.obstacles);
        self.clearances.distances(&s.q_rad, &self.obstacles, &mut self.distances);
        for (m, d) in self.min_m.iter_mut().zip(&self.distances) {
            *m = m.min(*d);
        }
        let objects = self.distances.iter().skip(1).copied().fold(f64::INFINITY, f64::min);
        match self.by_task.last_mut() {
            Some((id, m)) if *id == self.task_id => *m = m.min(objects),
            _ => self.by_task.push((self.task_id, objects)),
        }
    }

    /// A task published: distances from now on count for it.
    pub fn on_task(&mut self, t: &hrc::ActiveTask) {
        self.task_id = t.task_id;
    }

    /// The configured objects' names with their smallest distance, and the operator's.
    pub fn summary(&self) -> (Vec<(String, f64)>, f64) {
        let objects = self.cfg.obstacles.iter().zip(self.min_m.iter().skip(1)).map(|(o, d)| (o.body.clone(), *d));
        (objects.collect(), self.min_m.first().copied().unwrap_or(f64::INFINITY))
    }
}

/// What a [`Watch`] saw.
#[derive(Debug)]
pub struct Seen {
    /// The distances.
    pub observer: BusObserver,
    /// The newest decision state.
    pub last_decision: Option<hrc::DecisionState>,
}

impl Seen {
    /// The job summary, for a run of `wall_time_s`.
    pub fn summary(&self, wall_time_s: f64) -> JobSummary {
        let (min_clearance_m, min_operator_distance_m) = self.observer.summary();
        let count = |f: fn(&hrc::DecisionState) -> i16| self.last_decision.as_ref().map_or(0, |d| f(d).max(0) as u32);
        JobSummary {
            tasks_done: count(|d| d.tasks_done),
            tasks_total: count(|d| d.num_tasks),
            relaxations_accepted: count(|d| d.relaxations_accepted),
            relaxations_rejected: count(|d| d.relaxations_rejected),
            min_clearance_m,
            min_operator_distance_m,
            failed_motions: count(|d| d.failed_motions),
            wall_time_s,
        }
    }
}

/// A [`BusObserver`] on a thread of its own, fed from the bus until finished.
#[derive(Debug)]
pub struct Watch {
    done: Arc<AtomicBool>,
    handle: JoinHandle<Seen>,
}

impl Watch {
    /// Subscribes now (so nothing published from here on is missed) and watches.
    pub fn spawn(ctx: &NodeContext, cfg: &CellConfig) -> Result<Watch, NodeFailure> {
        let lcm = &ctx.lcm;
        let states = lcm.subscribe_guarded::<hrc::Ur10eState>(channels::UR10E_STATE, 4096, ctx.guard())?;
        let mocap = lcm.subscribe_guarded::<hrc::MocapFrame>(channels::MOCAP, 1024, ctx.guard())?;
        let tasks = lcm.subscribe_guarded::<hrc::ActiveTask>(channels::ACTIVE_TASK, 256, ctx.guard())?;
        let decisions = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 1024)?;
        let mut observer = BusObserver::new(cfg)?;
        let done = Arc::new(AtomicBool::new(false));
        let handle = {
            let (done, shutdown, health) = (done.clone(), ctx.shutdown.clone(), ctx.health.clone());
            std::thread::Builder::new().name("observer".into()).spawn(move || {
                let mut last_decision = None;
                // After the end is asked, what is already queued is still taken.
                let mut last_pass = false;
                loop {
                    let ending = done.load(Ordering::Relaxed) || shutdown.is_set();
                    // The watch runs as long as its node does: it is the node's heartbeat.
                    health.beat(hrc_bus::now_utime());
                    let got = if ending { None } else { states.recv_timeout(Duration::from_millis(20)).ok().flatten() };
                    while let Some(t) = tasks.try_recv() {
                        if let Ok(t) = t {
                            observer.on_task(&t.msg);
                        }
                    }
                    while let Some(m) = mocap.try_recv() {
                        if let Ok(m) = m {
                            observer.on_mocap(&m.msg);
                        }
                    }
                    if let Some(Ok(s)) = got {
                        observer.on_state(&s.msg);
                    }
                    while let Some(s) = states.try_recv() {
                        if let Ok(s) = s {
                            observer.on_state(&s.msg);
                        }
                    }
                    while let Some(Ok(d)) = decisions.try_recv() {
                        last_decision = Some(d.msg);
                    }
                    if last_pass {
                        break;
                    }
                    last_pass = ending;
                }
                Seen { observer, last_decision }
            })?
        };
        Ok(Watch { done, handle })
    }

    /// Stops watching and returns what was seen.
    pub fn finish(self) -> Result<Seen, NodeFailure> {
        self.done.store(true, Ordering::Relaxed);
        self.handle.join().map_err(|_| "the observer thread panicked".into())
    }
}
