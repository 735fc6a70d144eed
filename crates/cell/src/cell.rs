//! The cell in one process: the stateful parts built from a job and the configuration
//! ([`parts`]), and the composition of every node around them ([`compose`]) that
//! `hrc up`, the end-to-end tests and the endpoint benchmark run ([`run_cell`]).
//!
//! The robot is the simulated plant or a UR10e over RTDE, the mocap the simulated one or
//! Motive over NatNet; the controller, the twin and the voice layer (decision layer,
//! skill endpoint, speech) always run; the scripted operator when asked.

use std::sync::Arc;
use std::time::Instant;

use hrc_bridge::natnet::NatNetBridgeConfig;
use hrc_bridge::ur::UrBridgeConfig;
use hrc_bus::Lcm;
use hrc_bus::auth::CellKey;
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::SpeechSink;
use hrc_comms::{EndpointConfig, EndpointStats};
use hrc_config::{CellConfig, Clock, HOME_Q_RAD, SolverChoice, ur10e_model};
use hrc_control::ControllerNode;
use hrc_decision::{Machine, Mode, Stats};
use hrc_node::{NodeContext, NodeKind, Shutdown};
use hrc_sim::{Pace, SimRtdeRobot, SimStats};
use hrc_twin::predictor::Predictor;
use hrc_twin::{Plant, PlantConfig, RobotDynamics, Scene};

pub use crate::harness::CellError;
use crate::harness::Composition;
use crate::job::JobScenario;
use crate::nodes::{self, NodeReport, OperatorReport, Sim};
use crate::observer::Watch;
use crate::operator::{OperatorScript, Transcript};
use crate::{CheckSettings, DecisionNode};

/// The stateful parts of a cell: the twin's predictor, the plant with the job's bodies
/// in place, and the decision node with the job.
pub struct Parts {
    /// The twin.
    pub predictor: Predictor,
    /// The simulated robot.
    pub plant: Plant,
    /// The decision layer.
    pub decision: DecisionNode,
}

/// Builds the parts of a cell for `scenario` in `mode`; the decision layer's ids start
/// above `id_base`.
pub fn parts(
    scenario: &JobScenario,
    mode: Mode,
    cfg: &CellConfig,
    scene: &Scene,
    mut plant_cfg: PlantConfig,
    twin: (usize, RobotDynamics),
    id_base: i64,
) -> Result<Parts, CellError> {
    let (twin_threads, robot_dynamics) = twin;
    // The simulated robot runs at the controller's period.
    plant_cfg.period_s = cfg.cbf.dt_s;
    let model = ur10e_model().map_err(|e| CellError::setup("robot model", e))?;
    let predictor = Predictor::with_dynamics(
        scene,
        cfg.clone(),
        model,
        twin_threads.max(1),
        SolverChoice::ActiveSet,
        robot_dynamics,
    )
    .map_err(|e| CellError::setup("twin", e))?;
    let job = scenario.job(&predictor).map_err(|e| CellError::setup("job", e))?;
    let mut plant = Plant::from_scene(scene, plant_cfg, HOME_Q_RAD).map_err(|e| CellError::setup("plant", e))?;
    for b in &scenario.bodies {
        plant
            .set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz)
            .map_err(|e| CellError::setup("job bodies", e))?;
    }
    let machine = Machine::new(crate::settings(cfg, mode, plant.tcp_world()), job, id_base)
        .map_err(|e| CellError::setup("decision layer", e))?;
    let check = CheckSettings {
        horizon_s: scenario.prediction.horizon_s,
        max_alternatives: scenario.prediction.max_alternatives.min(i8::MAX as usize) as i8,
    };
    Ok(Parts { predictor, plant, decision: DecisionNode::new(machine, cfg.clone(), check) })
}

/// The live controller of a configuration, as a node, for a robot whose commands take
/// effect `command_latency_s` after they are computed (a calibration's latency).
pub fn controller(
    cfg: &CellConfig,
    solver: SolverChoice,
    clock: Clock,
    command_latency_s: f64,
) -> Result<nodes::Controller, CellError> {
    let model = ur10e_model().map_err(|e| CellError::setup("robot model", e))?;
    let mut node = ControllerNode::new(cfg.clone(), model, solver).map_err(|e| CellError::setup("controller", e))?;
    node.set_command_latency(command_latency_s).map_err(|e| CellError::setup("controller", e))?;
    Ok(nodes::Controller { node, clock })
}

/// Where the robot is.
#[derive(Debug)]
pub enum Robot {
    /// The simulated UR10e (a MuJoCo plant with this mismatch, at this pace), optionally
    /// also serving its state over RTDE, read-only.
    Sim {
        /// Mismatch against the twin.
        plant: PlantConfig,
        /// Real time or lockstep.
        pace: Pace,
        /// A read-only RTDE face (an RTDE client can watch the arm).
        rtde: Option<Box<SimRtdeRobot>>,
    },
    /// A UR10e (or a simulated robot speaking only RTDE) through the UR bridge.
    Ur(UrBridgeConfig),
}

/// Where the mocap comes from.
#[derive(Debug)]
pub enum Mocap {
    /// The simulated robot's own mocap (only with [`Robot::Sim`]).
    Sim,
    /// Motive over NatNet, through the NatNet bridge.
    NatNet(Box<NatNetBridgeConfig>),
}

/// Everything a cell run needs.
pub struct CellOptions {
    /// The job.
    pub scenario: JobScenario,
    /// One-way or bidirectional.
    pub mode: Mode,
    /// The MuJoCo scene (twin, and plant when simulated).
    pub scene: Scene,
    /// The cell configuration.
    pub cfg: CellConfig,
    /// The robot.
    pub robot: Robot,
    /// The mocap.
    pub mocap: Mocap,
    /// Worker threads of the twin.
    pub twin_threads: usize,
    /// The robot as calibrated (or the nominal one): the twin's model of it, and the
    /// command latency the controller's tracking check allows for.
    pub robot_dynamics: RobotDynamics,
    /// The voice endpoint: request verification, limits, TLS.
    pub endpoint: EndpointConfig,
    /// Where the endpoint listens (bound by the caller, so errors come early).
    pub listener: std::net::TcpListener,
    /// Robot-initiated speech.
    pub sink: Option<Box<dyn SpeechSink>>,
    /// A scripted operator, run once the cell is up; the run ends when it is done.
    pub scripted: Option<(OperatorScript, Option<Arc<LocalSigner>>)>,
    /// The dialog and scene changes, as they happen.
    pub transcript: Arc<Transcript>,
    /// The cell key every node signs with (`None`: a host-local bus without one).
    pub key: Option<Arc<CellKey>>,
    /// The operator panel, served by the voice node (`None`: none); its live view
    /// pictures the twin's scene, configuration and robot dynamics.
    pub panel: Option<hrc_panel::PanelOptions>,
    /// The nodes this process runs (the others run elsewhere on the bus): the
    /// simulated robot or the UR bridge as `robot` says, the NatNet bridge when `mocap`
    /// is NatNet, the controller, the twin, the voice layer.
    pub nodes: Vec<NodeKind>,
}

impl CellOptions {
    /// The embedded default cell for `scenario` in `mode`: the shipped scene and
    /// configuration, an ideal simulated plant in real time with its own mocap, two twin
    /// threads, no speech sink, no scripted operator, a silent transcript, no key.
    /// Fields can be changed afterwards.
    pub fn new(
        scenario: JobScenario,
        mode: Mode,
        endpoint: EndpointConfig,
        listener: std::net::TcpListener,
    ) -> Result<CellOptions, CellError> {
        Ok(CellOptions {
            scenario,
            mode,
            scene: Scene::Shipped,
            cfg: CellConfig::default_cell().map_err(|e| CellError::setup("configuration", e))?,
            robot: Robot::Sim { plant: PlantConfig::ideal(), pace: Pace::RealTime, rtde: None },
            mocap: Mocap::Sim,
            twin_threads: 2,
            robot_dynamics: RobotDynamics::NOMINAL,
            endpoint,
            listener,
            sink: None,
            scripted: None,
            transcript: Arc::new(Transcript::new(false)),
            key: None,
            panel: None,
            nodes: vec![NodeKind::Sim, NodeKind::Controller, NodeKind::Twin, NodeKind::Voice],
        })
    }
}

impl std::fmt::Debug for CellOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellOptions")
            .field("scenario", &self.scenario.name)
            .field("mode", &self.mode)
            .field("robot", &self.robot)
            .field("mocap", &self.mocap)
            .finish_non_exhaustive()
    }
}

/// The composition of a cell: every node `opts` asks for.
pub fn compose(opts: CellOptions) -> Result<Composition, CellError> {
    let CellOptions {
        scenario,
        mode,
        scene,
        cfg,
        robot,
        mocap,
        twin_threads,
        robot_dynamics,
        endpoint,
        listener,
        sink,
        scripted,
        transcript,
        key,
        panel,
        nodes: run,
    } = opts;
    let (plant_cfg, pace) = match &robot {
        Robot::Sim { plant, pace, .. } => (plant.clone(), *pace),
        Robot::Ur(_) => (PlantConfig::ideal(), Pace::RealTime),
    };
    let command_latency_s = robot_dynamics.latency_s;
    let Parts { predictor, plant, mut decision } =
        parts(&scenario, mode, &cfg, &scene, plant_cfg, (twin_threads, robot_dynamics), hrc_bus::now_utime())?;
    decision.require_nodes(true);
    let endpoint_addr = listener.local_addr().map_err(|e| CellError::setup("endpoint socket", e))?;
    let runs = |k: NodeKind| run.contains(&k);
    if matches!(robot, Robot::Ur(_)) && matches!(mocap, Mocap::Sim) {
        return Err(CellError::setup("mocap", "a real robot needs a real capture system (Motive over NatNet)"));
    }
    let mut c = Composition::new(key);
    if runs(NodeKind::Controller) {
        c.add(controller(&cfg, SolverChoice::ActiveSet, Clock::Wall, command_latency_s)?);
    }
    if runs(NodeKind::Twin) {
        c.add(nodes::Twin { predictor, clock: Clock::Wall });
    }
    if runs(NodeKind::Voice) {
        let panel = panel.map(|p| {
            p.with_twin(hrc_panel::TwinModel { scene: scene.clone(), cfg: cfg.clone(), dynamics: robot_dynamics })
        });
        c.add(nodes::Voice { decision: Some(decision), endpoint, listener, sink, panel });
    }
    match robot {
        Robot::Sim { rtde, .. } if runs(NodeKind::Sim) => {
            let mut sim_cfg = nodes::sim_config(pace, None);
            sim_cfg.mocap_on_bus = matches!(mocap, Mocap::Sim);
            let mut sim = Sim::new(plant, sim_cfg);
            sim.rtde = rtde.map(|r| (*r, false));
            sim.plan = Some(scenario.scene_plan(None, [0.0, 0.0]));
            sim.transcript = Some(transcript.clone());
            c.add(sim);
        }
        Robot::Ur(cfg) if runs(NodeKind::BridgeUr) => {
            c.add(nodes::UrBridge { cfg });
        }
        _ => {}
    }
    if let Mocap::NatNet(cfg) = mocap
        && runs(NodeKind::BridgeNatnet)
    {
        c.add(nodes::NatNetBridge { cfg: *cfg });
    }
    if c.kinds().is_empty() && scripted.is_none() {
        return Err(CellError::setup("nodes", "none of the cell's nodes runs in this process"));
    }
    if let Some((script, signer)) = scripted {
        c.add(nodes::Operator {
            endpoint: endpoint_addr,
            signer,
            script,
            transcript,
            cfg: cfg.clone(),
            wait_for: vec![NodeKind::Voice, NodeKind::Controller, NodeKind::Twin],
            wait_timeout: std::time::Duration::from_secs(60),
        });
    }
    Ok(c)
}

/// What the decision layer of a run did.
#[derive(Debug, Clone, PartialEq)]
pub struct DecisionReport {
    /// Its counters.
    pub stats: Stats,
    /// Which job tasks are done.
    pub done: Vec<bool>,
}

/// What a cell run did.
#[derive(Debug)]
pub struct CellReport {
    /// The decision layer (`None`: it ran in another process).
    pub decision: Option<DecisionReport>,
    /// The simulated robot's counters (`None`: a real robot).
    pub sim: Option<SimStats>,
    /// Control periods with an arm contact in the simulated robot.
    pub contact_steps: u64,
    /// Smallest arm–object distance seen on the bus, m.
    pub min_clearance_m: f64,
    /// Smallest arm–object distance per task in force, m (to check a relaxed motion
    /// against its own limit).
    pub min_clearance_by_task: Vec<(i64, f64)>,
    /// Smallest arm–operator distance seen on the bus, m.
    pub min_operator_distance_m: f64,
    /// The endpoint's counters (zero when the voice layer ran elsewhere).
    pub endpoint: Arc<EndpointStats>,
    /// The scripted operator's report.
    pub operator: Option<Box<OperatorReport>>,
    /// Wall time, s.
    pub wall_s: f64,
}

/// A cell whose nodes have all announced that they run.
#[derive(Debug)]
pub struct RunningCell {
    running: crate::harness::Running,
    watch: Watch,
    started: Instant,
}

/// Starts the cell of `opts` on `lcm`: returns once every node in this process has
/// announced on the bus that it runs. It runs until `shutdown` is set, the scripted
/// operator is done, or a node fails; [`RunningCell::join`] waits for that.
pub fn start_cell(opts: CellOptions, lcm: &Lcm, shutdown: &Shutdown) -> Result<RunningCell, CellError> {
    let started = Instant::now();
    let cfg = opts.cfg.clone();
    let key = opts.key.clone();
    let composition = compose(opts)?;
    // The run's own observer of the bus, as an operator would see it.
    let watch_ctx = NodeContext::new(lcm, NodeKind::Operator, shutdown, key);
    let watch = Watch::spawn(&watch_ctx, &cfg).map_err(|e| CellError::Setup { what: "observer".into(), source: e })?;
    let running = composition.start(lcm, shutdown)?;
    Ok(RunningCell { running, watch, started })
}

impl RunningCell {
    /// Asks every node to end.
    pub fn stop(&self) {
        self.running.stop();
    }

    /// Waits until the cell ended and reports.
    pub fn join(self) -> Result<CellReport, CellError> {
        let RunningCell { running, watch, started } = self;
        let result = running.join();
        let seen = watch.finish().map_err(|e| CellError::Setup { what: "observer".into(), source: e })?;
        let mut reports = result?;
        let (decision, endpoint) = match reports.take(NodeKind::Voice) {
            Some(NodeReport::Voice(v)) => (v.decision.map(|(stats, done)| DecisionReport { stats, done }), v.endpoint),
            _ => (None, Arc::new(EndpointStats::default())),
        };
        let (sim, contact_steps) = match reports.take(NodeKind::Sim) {
            Some(NodeReport::Sim(s)) => (Some(s.stats), s.contact_steps),
            _ => (None, 0),
        };
        let operator = match reports.take(NodeKind::Operator) {
            Some(NodeReport::Operator(o)) => Some(o),
            _ => None,
        };
        let (objects, operator_distance) = seen.observer.summary();
        Ok(CellReport {
            decision,
            sim,
            contact_steps,
            min_clearance_m: objects.iter().map(|(_, d)| *d).fold(f64::INFINITY, f64::min),
            min_clearance_by_task: seen.observer.by_task.clone(),
            min_operator_distance_m: operator_distance,
            endpoint,
            operator,
            wall_s: started.elapsed().as_secs_f64(),
        })
    }
}

/// Runs the cell of `opts` on `lcm` until `shutdown` is set (or the scripted operator is
/// done, or a node fails).
pub fn run_cell(opts: CellOptions, lcm: &Lcm, shutdown: &Shutdown) -> Result<CellReport, CellError> {
    start_cell(opts, lcm, shutdown)?.join()
}
