//! The nodes of the cell as harness units ([`crate::harness::Node`]): each wraps one
//! loop of a lower crate and reports what it did.
//!
//! - [`Sim`]: the simulated UR10e and mocap (`hrc_sim::run_sim`), with its RTDE and
//!   NatNet faces and the job's scene changes;
//! - [`Controller`]: the live controller (`hrc_control::run`);
//! - [`Twin`]: the prediction module (`hrc_twin::twin_node::run_twin`);
//! - [`Voice`]: the decision layer, the skill endpoint and the speech sink;
//! - [`Operator`]: the scripted operator, talking to an endpoint over HTTP;
//! - [`UrBridge`], [`NatNetBridge`]: the hardware bridges.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::{Duration, Instant};

use hrc_bridge::natnet::{NatNetBridgeConfig, NatNetBridgeStats};
use hrc_bridge::ur::{UrBridgeConfig, UrBridgeStats};
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::{SpeechSink, is_robot_initiated};
use hrc_comms::{BusGateway, EndpointConfig, EndpointStats};
use hrc_config::{CellConfig, Clock};
use hrc_control::{ControllerNode, RunStats};
use hrc_decision::Stats;
use hrc_msgs::{channels, hrc};
use hrc_node::{Directory, NodeContext, NodeKind};
use hrc_sim::{NatNetFace, Pace, ScenePlan, SimNodeConfig, SimRtdeRobot, SimStats, run_sim, serve_rtde};
use hrc_twin::Plant;
use hrc_twin::predictor::Predictor;
use hrc_twin::twin_node::{TwinStats, run_twin};

use crate::harness::{Node, NodeFailure, Stage};
use crate::observer::{JobSummary, Watch};
use crate::operator::{OperatorResult, OperatorScript, Transcript, Voice as VoiceClient, Who, run_operator};
use crate::{DecisionNode, run_decision};

/// What a node reported when it ended.
#[derive(Debug)]
#[non_exhaustive]
pub enum NodeReport {
    /// The simulated robot.
    Sim(Box<SimReport>),
    /// The controller's counters.
    Controller(RunStats),
    /// The twin's counters.
    Twin(TwinStats),
    /// The voice layer.
    Voice(VoiceReport),
    /// The scripted operator.
    Operator(Box<OperatorReport>),
    /// The UR bridge's counters.
    BridgeUr(UrBridgeStats),
    /// The NatNet bridge's counters.
    BridgeNatnet(NatNetBridgeStats),
}

/// What the simulated robot did.
#[derive(Debug)]
pub struct SimReport {
    /// The loop's counters.
    pub stats: SimStats,
    /// Control periods that ended with an arm geom touching something.
    pub contact_steps: u64,
    /// Each (arm geom, other geom) pair that touched, first occurrence first.
    pub contacts: Vec<(String, String)>,
    /// The plant as the run left it.
    pub plant: Plant,
}

/// A step hook of the simulated robot: runs after every control period.
pub type StepHook = Box<dyn FnMut(&mut Plant) + Send>;

/// The simulated UR10e and mocap.
pub struct Sim {
    /// The plant, scene bodies in place.
    pub plant: Plant,
    /// Pacing, rates, which faces are on the bus.
    pub cfg: SimNodeConfig,
    /// The RTDE face; with `true` the uploaded program moves the arm (RTDE only).
    pub rtde: Option<(SimRtdeRobot, bool)>,
    /// The NatNet face.
    pub natnet: Option<NatNetFace>,
    /// Scene changes that follow the decision layer's progress (`HRC_DECISION_STATE`).
    pub plan: Option<ScenePlan>,
    /// Where scene changes are written.
    pub transcript: Option<Arc<Transcript>>,
    /// Runs after every control period (a conductor, progress output).
    pub hook: Option<StepHook>,
}

impl Sim {
    /// The plant with `cfg` and nothing else.
    pub fn new(plant: Plant, cfg: SimNodeConfig) -> Sim {
        Sim { plant, cfg, rtde: None, natnet: None, plan: None, transcript: None, hook: None }
    }
}

impl std::fmt::Debug for Sim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Sim").field("cfg", &self.cfg).finish_non_exhaustive()
    }
}

impl Node for Sim {
    fn kind(&self) -> NodeKind {
        NodeKind::Sim
    }

    fn stage(&self) -> Stage {
        Stage::Producers
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        let Sim { mut plant, cfg, mut rtde, mut natnet, mut plan, transcript, mut hook } = *self;
        let states = match plan {
            Some(_) => Some(ctx.lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 256)?),
            None => None,
        };
        let names: Vec<String> = plant.mocap_bodies().map(str::to_owned).collect();
        let mut poses: Vec<([f64; 3], [f64; 4])> = Vec::with_capacity(names.len());
        let mocap_period_s = 1.0 / cfg.mocap_hz;
        let mut next_natnet = 0.0;
        let mut contact_steps = 0u64;
        let mut contacts: Vec<(String, String)> = Vec::new();
        let stats = run_sim(ctx, &mut plant, &cfg, |p| {
            if let Some((r, apply)) = rtde.as_mut() {
                serve_rtde(r, p, *apply);
            }
            if let Some(face) = natnet.as_mut()
                && p.time_s() + 1e-9 >= next_natnet
            {
                next_natnet += mocap_period_s;
                poses.clear();
                poses.extend(names.iter().filter_map(|n| p.mocap_pose(n)));
                face.send(p.time_s(), &poses);
            }
            if let (Some(plan), Some(states)) = (plan.as_mut(), states.as_ref()) {
                while let Some(Ok(s)) = states.try_recv() {
                    plan.observe(usize::try_from(s.msg.task_index).ok(), p.time_s());
                }
                for pl in plan.due(p.time_s()) {
                    if p.set_mocap_pose(&pl.body, pl.position_m, pl.quaternion_wxyz).is_ok()
                        && let Some(t) = &transcript
                    {
                        t.push(Who::Scene, &placement_words(&pl.body, pl.position_m));
                    }
                }
            }
            let touching = p.arm_contacts();
            if !touching.is_empty() {
                contact_steps += 1;
                for c in touching {
                    if !contacts.contains(&c) {
                        contacts.push(c);
                    }
                }
            }
            if let Some(h) = hook.as_mut() {
                h(p);
            }
        })?;
        Ok(NodeReport::Sim(Box::new(SimReport { stats, contact_steps, contacts, plant })))
    }
}

/// How a scene change is written in the transcript.
pub fn placement_words(body: &str, p: [f64; 3]) -> String {
    format!("the operator puts the {} at ({:.2}, {:.2}, {:.2}) m", body.replace('_', " "), p[0], p[1], p[2])
}

/// The live controller.
pub struct Controller {
    /// Its logic.
    pub node: ControllerNode,
    /// Wall clock, or the states' own (simulated time).
    pub clock: Clock,
}

impl std::fmt::Debug for Controller {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Controller").field("clock", &self.clock).finish_non_exhaustive()
    }
}

impl Node for Controller {
    fn kind(&self) -> NodeKind {
        NodeKind::Controller
    }

    fn run(mut self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        Ok(NodeReport::Controller(hrc_control::run(ctx, &mut self.node, self.clock)?))
    }
}

/// The prediction module.
pub struct Twin {
    /// The predictor.
    pub predictor: Predictor,
    /// Wall clock, or the states' own (simulated time).
    pub clock: Clock,
}

impl std::fmt::Debug for Twin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Twin").field("clock", &self.clock).finish_non_exhaustive()
    }
}

impl Node for Twin {
    fn kind(&self) -> NodeKind {
        NodeKind::Twin
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        Ok(NodeReport::Twin(run_twin(ctx, &self.predictor, self.clock)?))
    }
}

/// What the voice layer did.
#[derive(Debug)]
pub struct VoiceReport {
    /// The decision layer's counters and which job tasks are done (`None`: the decision
    /// layer was stepped elsewhere).
    pub decision: Option<(Stats, Vec<bool>)>,
    /// The endpoint's counters.
    pub endpoint: Arc<EndpointStats>,
}

/// The communication layer and the decision layer in one node: the skill endpoint
/// (and through it the text channel's requests on the bus), the decision node, and the
/// speech sink for what the robot says on its own.
pub struct Voice {
    /// The decision layer (`None`: stepped by a conductor; only the endpoint runs here).
    pub decision: Option<DecisionNode>,
    /// Verification, limits, TLS.
    pub endpoint: EndpointConfig,
    /// Where the endpoint listens (bound by the caller, so that errors come early).
    pub listener: std::net::TcpListener,
    /// Robot-initiated speech.
    pub sink: Option<Box<dyn SpeechSink>>,
    /// The operator panel, served beside the endpoint (`None`: no panel).
    pub panel: Option<hrc_panel::PanelSetup>,
}

impl std::fmt::Debug for Voice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Voice").field("listener", &self.listener.local_addr().ok()).finish_non_exhaustive()
    }
}

impl Node for Voice {
    fn kind(&self) -> NodeKind {
        NodeKind::Voice
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        let Voice { decision, endpoint, listener, sink, panel } = *self;
        let gateway = Arc::new(BusGateway::new(&ctx.lcm, ctx.signer.clone())?);
        let stats = Arc::new(EndpointStats::default());
        listener.set_nonblocking(true)?;
        let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
        let server = {
            let _enter = rt.enter();
            let listener = tokio::net::TcpListener::from_std(listener)?;
            let shutdown = ctx.shutdown.clone();
            let stop = hrc_comms::server::until(move || shutdown.is_set());
            rt.spawn(hrc_comms::serve(listener, endpoint, gateway.clone(), stats.clone(), stop))
        };
        let panel = panel.map(|p| hrc_panel::start(ctx, &rt, gateway.clone(), p)).transpose()?;
        let speech = match sink {
            None => None,
            Some(mut s) => {
                let rx = gateway.listen();
                let shutdown = ctx.shutdown.clone();
                Some(std::thread::Builder::new().name("speech".into()).spawn(move || {
                    while !shutdown.is_set() {
                        if let Ok(u) = rx.recv_timeout(Duration::from_millis(100))
                            && is_robot_initiated(&u)
                        {
                            // A sink that fails (espeak missing, Home Assistant down)
                            // loses that sentence; the dialog goes on.
                            let _ = s.speak(&u);
                        }
                    }
                })?)
            }
        };
        let decision = match decision {
            Some(mut d) => {
                run_decision(ctx, &mut d, |_, _| {})?;
                Some((d.machine().stats(), d.machine().done().to_vec()))
            }
            None => {
                ctx.health.ready();
                while !ctx.shutdown.sleep(Duration::from_millis(50)) {
                    ctx.health.beat(hrc_bus::now_utime());
                }
                None
            }
        };
        ctx.shutdown.set();
        rt.block_on(server)??;
        if let Some(p) = panel {
            p.join(&rt)?;
        }
        if let Some(t) = speech {
            let _ = t.join();
        }
        Ok(NodeReport::Voice(VoiceReport { decision, endpoint: stats }))
    }
}

/// What the scripted operator did and saw.
#[derive(Debug)]
pub struct OperatorReport {
    /// Its own account.
    pub result: OperatorResult,
    /// The summary from the bus.
    pub summary: JobSummary,
}

/// The scripted operator: signed Alexa requests to an endpoint over HTTP.
pub struct Operator {
    /// The endpoint.
    pub endpoint: SocketAddr,
    /// Signs its requests (`None`: unsigned, for an endpoint without verification).
    pub signer: Option<Arc<LocalSigner>>,
    /// How it behaves.
    pub script: OperatorScript,
    /// Where the dialog is written.
    pub transcript: Arc<Transcript>,
    /// The cell's configuration (for the clearances it observes).
    pub cfg: CellConfig,
    /// Nodes that must run on the bus before it starts the job.
    pub wait_for: Vec<NodeKind>,
    /// How long to wait for them.
    pub wait_timeout: Duration,
}

impl std::fmt::Debug for Operator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Operator").field("endpoint", &self.endpoint).finish_non_exhaustive()
    }
}

/// Waits on the bus until a node of each kind runs; returns what is still missing.
pub fn wait_for_nodes(ctx: &NodeContext, kinds: &[NodeKind], timeout: Duration) -> Result<(), NodeFailure> {
    let statuses = ctx.lcm.subscribe::<hrc::NodeStatus>(channels::NODE_STATUS, 256)?;
    let mut dir = Directory::new();
    let deadline = Instant::now() + timeout;
    loop {
        while let Some(Ok(s)) = statuses.try_recv() {
            dir.on_status(&s.msg, hrc_bus::now_utime());
        }
        let now = hrc_bus::now_utime();
        let missing: Vec<String> =
            kinds.iter().filter_map(|k| dir.running(*k, now).err().map(|why| format!("the {k} {why}"))).collect();
        if missing.is_empty() {
            return Ok(());
        }
        if Instant::now() >= deadline || ctx.shutdown.is_set() {
            return Err(format!("waited {:.0} s on the bus: {}", timeout.as_secs_f64(), missing.join(", ")).into());
        }
        ctx.health.beat(now);
        std::thread::sleep(Duration::from_millis(50));
    }
}

impl Node for Operator {
    fn kind(&self) -> NodeKind {
        NodeKind::Operator
    }

    fn stage(&self) -> Stage {
        Stage::Operator
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        let op = *self;
        let started = Instant::now();
        // The observer runs beside the dialog, on the same bus.
        let watch = Watch::spawn(ctx, &op.cfg)?;
        wait_for_nodes(ctx, &op.wait_for, op.wait_timeout)?;
        ctx.health.ready();
        let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
        let mut voice = VoiceClient::new(op.endpoint, op.signer.clone());
        let result = rt.block_on(run_operator(&mut voice, &ctx.lcm, &op.script, &op.transcript, ctx.shutdown.flag()));
        let seen = watch.finish()?;
        let result = result?;
        let summary = seen.summary(started.elapsed().as_secs_f64());
        Ok(NodeReport::Operator(Box::new(OperatorReport { result, summary })))
    }
}

/// The UR10e over RTDE.
#[derive(Debug)]
pub struct UrBridge {
    /// Where and how.
    pub cfg: UrBridgeConfig,
}

impl Node for UrBridge {
    fn kind(&self) -> NodeKind {
        NodeKind::BridgeUr
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        Ok(NodeReport::BridgeUr(hrc_bridge::ur::run(ctx, &self.cfg)?))
    }
}

/// OptiTrack Motive over NatNet.
#[derive(Debug)]
pub struct NatNetBridge {
    /// Where and how.
    pub cfg: NatNetBridgeConfig,
}

impl Node for NatNetBridge {
    fn kind(&self) -> NodeKind {
        NodeKind::BridgeNatnet
    }

    fn run(self: Box<Self>, ctx: &NodeContext) -> Result<NodeReport, NodeFailure> {
        Ok(NodeReport::BridgeNatnet(hrc_bridge::natnet::run(ctx, &self.cfg)?))
    }
}

/// The simulated robot of a cell, on the bus with its mocap, at `pace`. Off the wall
/// clock it waits for each command: 100 ms in lockstep, 5 s on simulated time (a run
/// of the experiment or the fidelity study, where nothing else paces the machine).
pub fn sim_config(pace: Pace, duration_s: Option<f64>) -> SimNodeConfig {
    let command_timeout = match pace {
        Pace::Simulated { .. } => Duration::from_secs(5),
        Pace::RealTime | Pace::Lockstep => Duration::from_millis(100),
    };
    SimNodeConfig { pace, mocap_hz: 120.0, robot_on_bus: true, mocap_on_bus: true, duration_s, command_timeout }
}
