//! The whole cell in one process on one bus: the simulated UR10e and mocap (on the
//! calling thread, scene changes following the job), the live controller, the twin, the
//! decision node, the voice endpoint, the speech sink and, optionally, the scripted
//! operator. `hrc up` and the end-to-end tests run the same function.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, PoisonError, mpsc};
use std::time::{Duration, Instant};

use hrc_bus::{Lcm, now_utime};
use hrc_comms::signer::LocalSigner;
use hrc_comms::sinks::{SpeechSink, is_robot_initiated};
use hrc_comms::{BusGateway, EndpointConfig, EndpointStats};
use hrc_control::{CellConfig, ControllerNode, HOME_Q_RAD, ur10e_model};
use hrc_decision::{Machine, Mode, Stats};
use hrc_msgs::{channels, hrc};
use hrc_twin::job::JobScenario;
use hrc_twin::predictor::{Predictor, SolverKind};
use hrc_twin::sim_node::{Pace, SimNodeConfig, SimStats, run_sim};
use hrc_twin::{Plant, PlantConfig};

use crate::operator::{OperatorResult, OperatorScript, Transcript, Voice, Who, run_operator};
use crate::{CheckSettings, DecisionNode, run_decision};

/// Everything a cell run needs.
pub struct CellOptions {
    /// The job.
    pub scenario: JobScenario,
    /// One-way or bidirectional.
    pub mode: Mode,
    /// The MuJoCo scene (twin and plant).
    pub scene: PathBuf,
    /// The cell configuration.
    pub cfg: CellConfig,
    /// The plant's mismatch against the twin.
    pub plant: PlantConfig,
    /// Pacing of the plant.
    pub pace: Pace,
    /// Worker threads of the twin.
    pub twin_threads: usize,
    /// The voice endpoint: request verification, limits, TLS.
    pub endpoint: EndpointConfig,
    /// Where the endpoint listens (bound by the caller, so errors come early).
    pub listener: std::net::TcpListener,
    /// Robot-initiated speech.
    pub sink: Option<Box<dyn SpeechSink>>,
    /// A scripted operator, run once the cell is up; the run ends when it is done.
    pub scripted: Option<(OperatorScript, Option<Arc<LocalSigner>>)>,
    /// Told the endpoint address once every node listens (for external operators).
    pub ready: Option<mpsc::Sender<SocketAddr>>,
    /// Also serve the simulated robot's state over RTDE (read-only: the bus commands it).
    pub rtde: Option<hrc_bridge::sim_robot::SimRtdeRobot>,
}

impl CellOptions {
    /// The embedded default cell for `scenario` in `mode`: the shipped scene and
    /// configuration, an ideal plant in real time, two twin threads, no speech sink, no
    /// scripted operator. Fields can be changed afterwards.
    pub fn new(
        scenario: JobScenario,
        mode: Mode,
        endpoint: EndpointConfig,
        listener: std::net::TcpListener,
    ) -> Result<CellOptions, CellError> {
        Ok(CellOptions {
            scenario,
            mode,
            scene: default_scene(),
            cfg: CellConfig::default_cell().map_err(|e| err("configuration")(&e))?,
            plant: PlantConfig::ideal(),
            pace: Pace::RealTime,
            twin_threads: 2,
            endpoint,
            listener,
            sink: None,
            scripted: None,
            ready: None,
            rtde: None,
        })
    }
}

/// One control period of the simulated robot's RTDE face: publishes what `plant`
/// measures and, with `apply_commands`, makes the plant follow the uploaded program.
pub fn serve_rtde(robot: &mut hrc_bridge::sim_robot::SimRtdeRobot, plant: &mut Plant, apply_commands: bool) {
    use hrc_bridge::sim_robot::{ArmCommand, RobotSample};
    let s = plant.measured_state();
    let m = RobotSample { time_s: s.time_s, q_rad: s.q_rad, qd_radps: s.qd_radps, tcp_pose_base: s.tcp_pose_base };
    let cmd = robot.step(&m, std::time::Instant::now());
    if apply_commands {
        match cmd {
            ArmCommand::Velocity { qd_radps, valid_s } => plant.command(qd_radps, valid_s),
            ArmCommand::Stop => plant.command([0.0; 6], 0.0),
        }
    }
}

/// The MuJoCo scene shipped in this source tree.
pub fn default_scene() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../models/mjcf/scene.xml")
}

impl std::fmt::Debug for CellOptions {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CellOptions")
            .field("scenario", &self.scenario.name)
            .field("mode", &self.mode)
            .finish_non_exhaustive()
    }
}

/// What a run did.
#[derive(Debug)]
pub struct CellReport {
    /// The decision layer's counters.
    pub stats: Stats,
    /// Which job tasks are done.
    pub done: Vec<bool>,
    /// The plant's counters.
    pub sim: SimStats,
    /// Smallest arm-obstacle distance the controller saw while solving, m.
    pub min_clearance_m: f64,
    /// Smallest distance per controller task id, m (to check a relaxed motion against
    /// its own limit).
    pub min_clearance_by_task: Vec<(i64, f64)>,
    /// Physics steps with an arm contact.
    pub contact_steps: u64,
    /// The endpoint's counters.
    pub endpoint: Arc<EndpointStats>,
    /// The scripted operator's result.
    pub operator: Option<Result<OperatorResult, String>>,
    /// Wall time, s.
    pub wall_s: f64,
}

/// A cell that could not run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CellError(pub String);

impl std::fmt::Display for CellError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for CellError {}

pub(crate) fn err(what: &str) -> impl Fn(&dyn std::fmt::Display) -> CellError + '_ {
    move |e| CellError(format!("{what}: {e}"))
}

/// The parts of a cell that hold state: the twin's predictor, the plant with the
/// scenario's bodies in place, and the decision node with the scenario's job.
pub struct Assembled {
    /// The twin.
    pub predictor: Predictor,
    /// The simulated robot.
    pub plant: Plant,
    /// The decision layer.
    pub decision: DecisionNode,
}

/// Builds the stateful parts of a cell for `scenario` in `mode`; the decision layer's ids
/// start above `id_base`.
pub fn assemble(
    scenario: &JobScenario,
    mode: Mode,
    cfg: &CellConfig,
    scene: &std::path::Path,
    mut plant_cfg: PlantConfig,
    twin_threads: usize,
    id_base: i64,
) -> Result<Assembled, CellError> {
    // The simulated robot runs at the controller's period.
    plant_cfg.period_s = cfg.cbf.dt_s;
    let model = ur10e_model().map_err(|e| err("robot model")(&e))?;
    let predictor = Predictor::new(scene, cfg.clone(), model, twin_threads.max(1), SolverKind::ActiveSet)
        .map_err(|e| err("twin")(&e))?;
    let job = scenario.job(&predictor).map_err(|e| err("job")(&e))?;
    let mut plant = Plant::from_scene_file(scene, plant_cfg, HOME_Q_RAD).map_err(|e| err("plant")(&e))?;
    for b in &scenario.bodies {
        plant.set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz).map_err(|e| err("scenario bodies")(&e))?;
    }
    let machine = Machine::new(crate::settings(cfg, mode, plant.tcp_world()), job, id_base)
        .map_err(|e| err("decision layer")(&e))?;
    let check = CheckSettings {
        horizon_s: scenario.prediction.horizon_s,
        max_alternatives: scenario.prediction.max_alternatives.min(i8::MAX as usize) as i8,
    };
    Ok(Assembled { predictor, plant, decision: DecisionNode::new(machine, cfg.clone(), check) })
}

/// Runs the cell on `lcm` until `stop` is set (or the scripted operator is done). The
/// plant runs on the calling thread.
pub fn run_cell(
    opts: CellOptions,
    lcm: &Lcm,
    stop: &Arc<AtomicBool>,
    transcript: &Arc<Transcript>,
) -> Result<CellReport, CellError> {
    let CellOptions {
        scenario,
        mode,
        scene,
        cfg,
        plant: plant_cfg,
        pace,
        twin_threads,
        endpoint: endpoint_cfg,
        listener,
        sink,
        scripted,
        ready,
        mut rtde,
    } = opts;
    let Assembled { predictor, mut plant, mut decision } =
        assemble(&scenario, mode, &cfg, &scene, plant_cfg, twin_threads, now_utime())?;
    listener.set_nonblocking(true).map_err(|e| err("endpoint socket")(&e))?;
    let endpoint = listener.local_addr().map_err(|e| err("endpoint socket")(&e))?;

    type Job = Box<dyn FnOnce() -> Result<(), CellError> + Send>;
    let mut threads: Vec<(&str, std::thread::JoinHandle<Result<(), CellError>>)> = Vec::new();
    let mut spawn = |name: &'static str, f: Job| -> Result<(), CellError> {
        // A node that fails stops the whole cell: the others must not go on without it.
        let stop_all = stop.clone();
        let f = move || {
            let r = f();
            if r.is_err() {
                stop_all.store(true, Ordering::Relaxed);
            }
            r
        };
        let h = std::thread::Builder::new().name(name.into()).spawn(f).map_err(|e| err("thread")(&e))?;
        threads.push((name, h));
        Ok(())
    };
    let started = Instant::now();
    {
        let (lcm, stop, cfg) = (lcm.clone(), stop.clone(), cfg.clone());
        spawn(
            "controller",
            Box::new(move || {
                let model = ur10e_model().map_err(|e| err("robot model")(&e))?;
                let solver = Box::new(hrc_cbf::ActiveSetSolver::new(32, 256));
                let mut node = ControllerNode::new(cfg, model, solver).map_err(|e| err("controller")(&e))?;
                hrc_control::run(&lcm, &mut node, &stop).map_err(|e| err("controller")(&e))?;
                Ok(())
            }),
        )?;
    }
    {
        let (lcm, stop) = (lcm.clone(), stop.clone());
        spawn(
            "twin",
            Box::new(move || {
                hrc_twin::twin_node::run_twin(&lcm, &predictor, &stop).map_err(|e| err("twin")(&e))?;
                Ok(())
            }),
        )?;
    }
    type Final = Option<(Stats, Vec<bool>)>;
    let final_stats: Arc<Mutex<Final>> = Arc::default();
    {
        let (lcm, stop, final_stats) = (lcm.clone(), stop.clone(), final_stats.clone());
        spawn(
            "decision",
            Box::new(move || {
                run_decision(&lcm, &mut decision, &stop, |_, _| {}).map_err(|e| err("decision")(&e))?;
                *final_stats.lock().unwrap_or_else(PoisonError::into_inner) =
                    Some((decision.machine().stats(), decision.machine().done().to_vec()));
                Ok(())
            }),
        )?;
    }
    let gateway = Arc::new(BusGateway::new(lcm).map_err(|e| err("voice gateway")(&e))?);
    if let Some(mut s) = sink {
        let rx = gateway.listen();
        let stop = stop.clone();
        spawn(
            "speech",
            Box::new(move || {
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(u) = rx.recv_timeout(Duration::from_millis(100))
                        && is_robot_initiated(&u)
                        && let Err(e) = s.speak(&u)
                    {
                        eprintln!("speech ({}): {e}", s.name());
                    }
                }
                Ok(())
            }),
        )?;
    }
    let operator_result: Arc<Mutex<Option<Result<OperatorResult, String>>>> = Arc::default();
    let endpoint_stats = Arc::new(EndpointStats::default());
    {
        let (lcm, stop, gateway, transcript) = (lcm.clone(), stop.clone(), gateway.clone(), transcript.clone());
        let (operator_result, endpoint_stats) = (operator_result.clone(), endpoint_stats.clone());
        spawn(
            "voice",
            Box::new(move || {
                let rt = tokio::runtime::Builder::new_multi_thread()
                    .worker_threads(2)
                    .enable_all()
                    .build()
                    .map_err(|e| err("voice runtime")(&e))?;
                rt.block_on(async move {
                    let listener =
                        tokio::net::TcpListener::from_std(listener).map_err(|e| err("endpoint socket")(&e))?;
                    let shutdown = {
                        let stop = stop.clone();
                        async move {
                            while !stop.load(Ordering::Relaxed) {
                                tokio::time::sleep(Duration::from_millis(20)).await;
                            }
                        }
                    };
                    let server =
                        tokio::spawn(hrc_comms::serve(listener, endpoint_cfg, gateway, endpoint_stats, shutdown));
                    wait_until_up(&lcm, &stop).await;
                    if let Some(tx) = ready {
                        let _ = tx.send(endpoint);
                    }
                    if let Some((script, signer)) = scripted {
                        let mut voice = Voice::new(endpoint, signer);
                        let r = run_operator(&mut voice, &lcm, &script, &transcript, &stop).await;
                        *operator_result.lock().unwrap_or_else(PoisonError::into_inner) = Some(r);
                        stop.store(true, Ordering::Relaxed);
                    }
                    match server.await {
                        Ok(Ok(())) => Ok(()),
                        Ok(Err(e)) => Err(err("endpoint")(&e)),
                        Err(e) => Err(err("endpoint")(&e)),
                    }
                })
            }),
        )?;
    }

    // The plant runs here; scene changes follow the job's progress.
    let bus = |e: hrc_bus::BusError| err("bus")(&e);
    let states = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 1024).map_err(bus)?;
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 16).map_err(bus)?;
    let mut triggered: Vec<Option<f64>> = vec![None; scenario.placements.len()];
    let mut placed = vec![false; scenario.placements.len()];
    let mut min_clearance = f64::INFINITY;
    let mut by_task: Vec<(i64, f64)> = Vec::new();
    let mut contact_steps = 0u64;
    let sim_cfg = SimNodeConfig {
        pace,
        mocap_hz: 120.0,
        robot_on_bus: true,
        duration_s: None,
        command_timeout: Duration::from_millis(100),
    };
    let sim = run_sim(lcm, &mut plant, &sim_cfg, stop, |p| {
        if let Some(r) = rtde.as_mut() {
            // Read-only: the cell's controller commands the plant over the bus.
            serve_rtde(r, p, false);
        }
        while let Some(Ok(s)) = states.try_recv() {
            for (k, pl) in scenario.placements.iter().enumerate() {
                if triggered[k].is_none()
                    && s.msg.task_index >= 0
                    && s.msg.task_index as usize + 1 >= pl.when_task_starts
                {
                    triggered[k] = Some(p.time_s() + pl.delay_s);
                }
            }
        }
        for (k, pl) in scenario.placements.iter().enumerate() {
            if !placed[k] && triggered[k].is_some_and(|t| p.time_s() >= t) {
                placed[k] = true;
                if p.set_mocap_pose(&pl.body, pl.position_m, [1.0, 0.0, 0.0, 0.0]).is_ok() {
                    transcript.push(
                        Who::Scene,
                        &format!(
                            "the operator puts the {} at ({:.2}, {:.2}, {:.2}) m",
                            pl.body, pl.position_m[0], pl.position_m[1], pl.position_m[2]
                        ),
                    );
                }
            }
        }
        while let Some(Ok(s)) = statuses.try_recv() {
            let s = s.msg;
            if s.qp_status == hrc::ControlStatus::QP_SOLVED {
                min_clearance = min_clearance.min(s.min_clearance_m);
                match by_task.last_mut() {
                    Some((id, m)) if *id == s.task_id => *m = m.min(s.min_clearance_m),
                    _ => by_task.push((s.task_id, s.min_clearance_m)),
                }
            }
        }
        if !p.arm_contacts().is_empty() {
            contact_steps += 1;
        }
    });
    stop.store(true, Ordering::Relaxed);
    let mut failed = Vec::new();
    for (name, h) in threads {
        match h.join() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => failed.push(e.0),
            Err(_) => failed.push(format!("{name}: panicked")),
        }
    }
    let sim = sim.map_err(|e| err("plant")(&e))?;
    if !failed.is_empty() {
        return Err(CellError(format!("nodes failed: {}", failed.join("; "))));
    }
    let (stats, done) = final_stats
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .take()
        .ok_or_else(|| CellError("the decision node did not report".into()))?;
    Ok(CellReport {
        stats,
        done,
        sim,
        min_clearance_m: min_clearance,
        min_clearance_by_task: by_task,
        contact_steps,
        endpoint: endpoint_stats,
        operator: operator_result.lock().unwrap_or_else(PoisonError::into_inner).take(),
        wall_s: started.elapsed().as_secs_f64(),
    })
}

/// Waits until the decision node and the controller publish, then a little longer so
/// that the twin (started at the same time) has subscribed too: memq delivers only to
/// existing subscriptions.
async fn wait_until_up(lcm: &Lcm, stop: &AtomicBool) {
    let Ok(states) = lcm.subscribe::<hrc::DecisionState>(channels::DECISION_STATE, 16) else { return };
    let Ok(statuses) = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 16) else { return };
    let (mut decision, mut control) = (false, false);
    while !(stop.load(Ordering::Relaxed) || decision && control) {
        decision |= states.try_recv().is_some();
        control |= statuses.try_recv().is_some();
        tokio::time::sleep(Duration::from_millis(10)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
}
