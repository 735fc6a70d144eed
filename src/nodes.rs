//! `hrc controller` and `hrc sim`: the control layer's node and the simulated robot, each
//! on its own; and what the commands share to load the configuration, the job and the
//! scene.

use std::net::SocketAddrV4;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_cell::job::JobScenario;
use hrc_cell::nodes::{NodeReport, Sim};
use hrc_config::{CellConfig, Clock, HOME_Q_RAD};
use hrc_sim::{NatNetFace, Pace, SimNodeConfig, SimRtdeRobot};
use hrc_twin::{Plant, PlantConfig, Scene};

use crate::bus::{Global, run_alone};

/// Which QP solver runs the CBF-QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverArg {
    /// The dense active-set solver (a few microseconds).
    ActiveSet,
    /// Clarabel, the interior-point reference (about 100 µs).
    Clarabel,
}

impl SolverArg {
    /// The library's choice.
    pub fn choice(self) -> hrc_config::SolverChoice {
        match self {
            SolverArg::ActiveSet => hrc_config::SolverChoice::ActiveSet,
            SolverArg::Clarabel => hrc_config::SolverChoice::Clarabel,
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct ControllerArgs {
    /// Cell configuration (TOML); default: the embedded config/cell.toml.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// QP solver.
    #[arg(long, value_enum, default_value_t = SolverArg::ActiveSet)]
    solver: SolverArg,
    /// The robot's calibration (`hrc calibrate --out`): the tracking check allows for its
    /// command latency (default: none).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
}

/// The robot's calibration: a calibration file's (`hrc calibrate --out`), or the
/// scene's nominal one: the twin's model of the robot, and the command latency the
/// controller's tracking check allows for.
pub fn load_dynamics(path: Option<&PathBuf>) -> anyhow::Result<hrc_twin::RobotDynamics> {
    Ok(match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            let c = hrc_config::RobotCalibration::from_toml(&text, &p.display().to_string())?;
            hrc_twin::RobotDynamics::from(&c)
        }
        None => hrc_twin::RobotDynamics::NOMINAL,
    })
}

/// Loads the cell configuration from a file or the embedded default.
pub fn load_config(path: Option<&PathBuf>) -> anyhow::Result<CellConfig> {
    Ok(match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?;
            CellConfig::from_toml(&text, &p.display().to_string())?
        }
        None => CellConfig::default_cell()?,
    })
}

pub fn run_controller(global: &Global, args: &ControllerArgs) -> anyhow::Result<()> {
    let cfg = load_config(args.config.as_ref())?;
    let latency_s = load_dynamics(args.calibration.as_ref())?.latency_s;
    let node = hrc_cell::cell::controller(&cfg, args.solver.choice(), Clock::Wall, latency_s)?;
    let bus = global.open(None)?;
    eprintln!(
        "controller: {:?} solver, {} Hz, one QP per {} on {} (Ctrl-C stops)",
        args.solver,
        (1.0 / cfg.cbf.dt_s).round(),
        hrc_msgs::channels::UR10E_STATE,
        bus.url
    );
    if let NodeReport::Controller(stats) = run_alone(&bus, node)? {
        eprintln!("controller stopped: {stats:?}");
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scene (MJCF); default: the shipped models/mjcf/scene.xml, built into hrc.
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
    /// A job scenario: where its bodies start, and its scene changes as the decision
    /// layer on the bus goes through the job (the TurtleBot put beside place 2).
    #[arg(long, value_name = "JOB")]
    scenario: Option<PathBuf>,
    /// Step on the wall clock, or in lockstep with the controller (faster than real time).
    #[arg(long, value_enum, default_value_t = PaceArg::Realtime)]
    pace: PaceArg,
    /// Stop after this many simulated seconds (default: run until stopped).
    #[arg(long)]
    duration: Option<f64>,
    /// Command latency, ms.
    #[arg(long, default_value_t = 0.0)]
    latency_ms: f64,
    /// Joint position noise (standard deviation), rad.
    #[arg(long, default_value_t = 0.0)]
    noise_q: f64,
    /// Joint velocity noise (standard deviation), rad/s.
    #[arg(long, default_value_t = 0.0)]
    noise_qd: f64,
    /// Factor on link masses (model mismatch).
    #[arg(long, default_value_t = 1.0)]
    mass_scale: f64,
    /// Factor on joint damping (model mismatch).
    #[arg(long, default_value_t = 1.0)]
    damping_scale: f64,
    /// Time constant of the joints' response to a velocity command, ms (first-order lag;
    /// 0: immediate).
    #[arg(long, default_value_t = 0.0)]
    servo_ms: f64,
    /// Noise seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Mocap rate, Hz.
    #[arg(long, default_value_t = 120.0)]
    mocap_hz: f64,
    /// Also serve the robot's state over RTDE here, as a UR10e controller does (e.g.
    /// 127.0.0.1:30004, the port ur_rtde insists on).
    #[arg(long, value_name = "ADDR")]
    rtde_listen: Option<String>,
    /// Accept the bridge's speedj program here (as the robot's port 30003); default: the
    /// host of --rtde-listen, port 30003.
    #[arg(long, value_name = "ADDR", requires = "rtde_listen")]
    rtde_script_listen: Option<String>,
    /// The robot speaks only RTDE: no state on the bus and no bus commands; the uploaded
    /// program moves the arm (run `hrc bridge ur` to put it on the bus). Real-time pace.
    #[arg(long, requires = "rtde_listen")]
    rtde_only: bool,
    /// Serve the mocap bodies over NatNet as Motive does in unicast mode: commands on
    /// HOST:PORT, the stream from PORT+1 (run `hrc bridge natnet --server HOST
    /// --command-port PORT --data-port PORT+1 --transport unicast`); the simulated
    /// robot then publishes no mocap on the bus itself.
    #[arg(long, value_name = "HOST:PORT")]
    natnet_listen: Option<SocketAddrV4>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PaceArg {
    /// One step per 2 ms of wall time.
    Realtime,
    /// One step per controller answer.
    Lockstep,
}

impl PaceArg {
    /// The simulated robot's pace.
    pub fn pace(self) -> Pace {
        match self {
            PaceArg::Realtime => Pace::RealTime,
            PaceArg::Lockstep => Pace::Lockstep,
        }
    }
}

/// The job scenario in `path` (a file, or the name of a shipped scenario), or the
/// paper's job when none is given.
pub fn load_job_scenario(path: Option<&PathBuf>) -> anyhow::Result<JobScenario> {
    let (text, origin) = crate::shipped::read_scenario(path.map_or(Path::new("paper_job"), PathBuf::as_path))?;
    Ok(JobScenario::from_toml(&text, &origin)?)
}

pub fn run_sim_node(global: &Global, args: &SimArgs) -> anyhow::Result<()> {
    if !(args.mocap_hz.is_finite() && args.mocap_hz > 0.0 && args.mocap_hz <= 1000.0) {
        bail!("--mocap-hz must be in (0, 1000], got {}", args.mocap_hz);
    }
    if args.duration.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        bail!("--duration must be a positive number of seconds");
    }
    if (args.rtde_only || args.natnet_listen.is_some()) && args.pace != PaceArg::Realtime {
        bail!("--rtde-only and --natnet-listen need --pace realtime (a client sets its own pace)");
    }
    let scene = Scene::file_or_shipped(args.scene.clone());
    let cfg = PlantConfig {
        latency_s: args.latency_ms * 1e-3,
        noise_q_rad: args.noise_q,
        noise_qd_radps: args.noise_qd,
        mass_scale: args.mass_scale,
        damping_scale: args.damping_scale,
        servo_time_constant_s: args.servo_ms * 1e-3,
        seed: args.seed,
        period_s: hrc_twin::plant::UR_PERIOD_S,
    };
    let mut plant = Plant::from_scene(&scene, cfg, HOME_Q_RAD)?;
    let job = args.scenario.as_ref().map(|p| load_job_scenario(Some(p))).transpose()?;
    if let Some(job) = &job {
        for b in &job.bodies {
            plant
                .set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz)
                .with_context(|| format!("{}: body {:?}", job.name, b.name))?;
        }
    }
    let node_cfg = SimNodeConfig {
        pace: args.pace.pace(),
        mocap_hz: args.mocap_hz,
        robot_on_bus: !args.rtde_only,
        mocap_on_bus: args.natnet_listen.is_none(),
        duration_s: args.duration,
        command_timeout: Duration::from_millis(50),
    };
    let rtde = match &args.rtde_listen {
        None => None,
        Some(addr) => {
            let script = match &args.rtde_script_listen {
                Some(s) => s.clone(),
                None => {
                    let host = addr.rsplit_once(':').map_or(addr.as_str(), |(h, _)| h);
                    format!("{host}:{}", hrc_rtde::script::REALTIME_PORT)
                }
            };
            let r = SimRtdeRobot::bind(addr, Some(&script), args.rtde_only)?;
            eprintln!(
                "simulated UR10e: RTDE on {}, program upload on {}{}",
                r.rtde_addr(),
                script,
                if args.rtde_only {
                    " (RTDE only: the uploaded program moves the arm)"
                } else {
                    " (read-only: the bus commands the arm)"
                }
            );
            Some((r, args.rtde_only))
        }
    };
    let natnet = match args.natnet_listen {
        None => None,
        Some(addr) => {
            let names: Vec<String> = plant.mocap_bodies().map(str::to_owned).collect();
            let face = NatNetFace::bind(addr, &names)?;
            eprintln!(
                "simulated mocap: NatNet on {} (stream from port {}), bodies {}",
                face.command_addr(),
                addr.port() + 1,
                names.join(", ")
            );
            Some(face)
        }
    };
    let bus = global.open(None)?;
    eprintln!(
        "simulated UR10e: {} ({:?}), {}{} at {} Hz",
        scene,
        args.pace,
        if args.rtde_only { "" } else { "state at 500 Hz on the bus, " },
        if args.natnet_listen.is_some() { "mocap over NatNet" } else { "mocap on the bus" },
        args.mocap_hz
    );
    let mut sim = Sim::new(plant, node_cfg);
    sim.rtde = rtde;
    sim.natnet = natnet;
    if let Some(job) = &job {
        sim.plan = Some(job.scene_plan(None, [0.0, 0.0]));
    }
    let transcript = std::sync::Arc::new(hrc_cell::operator::Transcript::new(true));
    sim.transcript = Some(transcript);
    if let NodeReport::Sim(r) = run_alone(&bus, sim)? {
        eprintln!("simulation ended: {:?}; {} control period(s) with an arm contact", r.stats, r.contact_steps);
    }
    Ok(())
}
