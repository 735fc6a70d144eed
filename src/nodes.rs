//! `hrc controller` and `hrc sim`: the control layer's two nodes, each on its own.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{Context, bail};
use hrc_bus::Lcm;
use hrc_cbf::{ActiveSetSolver, ClarabelSolver, QpSolver};
use hrc_control::{CellConfig, ControllerNode, HOME_Q_RAD, ur10e_model};
use hrc_twin::sim_node::{Pace, SimNodeConfig, run_sim};
use hrc_twin::{Plant, PlantConfig};

/// Which QP solver the live controller uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SolverChoice {
    /// The dense active-set solver (a few microseconds).
    ActiveSet,
    /// Clarabel, the interior-point reference (about 100 µs).
    Clarabel,
}

#[derive(Debug, clap::Args)]
pub struct ControllerArgs {
    /// Cell configuration (TOML); default: the embedded config/cell.toml.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// QP solver.
    #[arg(long, value_enum, default_value_t = SolverChoice::ActiveSet)]
    solver: SolverChoice,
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

/// A boxed solver of the chosen kind, sized for the cell.
pub fn solver(choice: SolverChoice) -> Box<dyn QpSolver + Send> {
    match choice {
        SolverChoice::ActiveSet => Box::new(ActiveSetSolver::new(32, 256)),
        SolverChoice::Clarabel => Box::new(ClarabelSolver::new()),
    }
}

pub fn run_controller(lcm_url: Option<&str>, args: &ControllerArgs) -> anyhow::Result<()> {
    let cfg = load_config(args.config.as_ref())?;
    let mut node = ControllerNode::new(cfg, ur10e_model()?, solver(args.solver))?;
    let lcm = Lcm::new(lcm_url)?;
    eprintln!(
        "controller: {:?} solver, {} Hz, waiting for {} (Ctrl-C stops)",
        args.solver,
        (1.0 / node.config().cbf.dt_s).round(),
        hrc_msgs::channels::UR10E_STATE
    );
    let stop = AtomicBool::new(false);
    let stats = hrc_control::run(&lcm, &mut node, &stop)?;
    eprintln!("controller stopped: {stats:?}");
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// Scene (MJCF); default: models/mjcf/scene.xml of this source tree.
    #[arg(long, value_name = "FILE")]
    scene: Option<PathBuf>,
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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PaceArg {
    /// One step per 2 ms of wall time.
    Realtime,
    /// One step per controller answer.
    Lockstep,
}

/// The job `hrc up` and `hrc experiment` run when no `--scenario` is given.
const DEFAULT_JOB: &str = include_str!("../scenarios/paper_job.toml");

/// The job scenario in `path`, or the embedded paper job.
pub fn load_job_scenario(path: Option<&PathBuf>) -> anyhow::Result<hrc_twin::job::JobScenario> {
    use anyhow::Context;
    let (text, origin) = match path {
        Some(p) => {
            (std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?, p.display().to_string())
        }
        None => (DEFAULT_JOB.to_owned(), "scenarios/paper_job.toml (embedded)".to_owned()),
    };
    Ok(hrc_twin::job::JobScenario::from_toml(&text, &origin)?)
}

/// The scene shipped in this source tree.
pub fn default_scene() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/mjcf/scene.xml")
}

pub fn run_sim_node(lcm_url: Option<&str>, args: &SimArgs) -> anyhow::Result<()> {
    if !(args.mocap_hz.is_finite() && args.mocap_hz > 0.0 && args.mocap_hz <= 1000.0) {
        bail!("--mocap-hz must be in (0, 1000], got {}", args.mocap_hz);
    }
    if args.duration.is_some_and(|d| !(d.is_finite() && d > 0.0)) {
        bail!("--duration must be a positive number of seconds");
    }
    let scene = args.scene.clone().unwrap_or_else(default_scene);
    let cfg = PlantConfig {
        latency_s: args.latency_ms * 1e-3,
        noise_q_rad: args.noise_q,
        noise_qd_radps: args.noise_qd,
        mass_scale: args.mass_scale,
        damping_scale: args.damping_scale,
        seed: args.seed,
        period_s: hrc_twin::plant::UR_PERIOD_S,
    };
    let mut plant = Plant::from_scene_file(&scene, cfg, HOME_Q_RAD)?;
    let lcm = Lcm::new(lcm_url)?;
    let node_cfg = SimNodeConfig {
        pace: match args.pace {
            PaceArg::Realtime => Pace::RealTime,
            PaceArg::Lockstep => Pace::Lockstep,
        },
        mocap_hz: args.mocap_hz,
        robot_on_bus: !args.rtde_only,
        duration_s: args.duration,
        command_timeout: Duration::from_millis(50),
    };
    eprintln!(
        "simulated UR10e: {} ({:?}), {}mocap at {} Hz",
        scene.display(),
        args.pace,
        if args.rtde_only { "" } else { "publishing state at 500 Hz, " },
        args.mocap_hz
    );
    if args.rtde_only && args.pace != PaceArg::Realtime {
        bail!("--rtde-only needs --pace realtime (an RTDE client sets its own pace)");
    }
    let mut rtde = match &args.rtde_listen {
        None => None,
        Some(addr) => {
            let script = match &args.rtde_script_listen {
                Some(s) => s.clone(),
                None => {
                    let host = addr.rsplit_once(':').map_or(addr.as_str(), |(h, _)| h);
                    format!("{host}:{}", hrc_rtde::script::REALTIME_PORT)
                }
            };
            let r = hrc_bridge::sim_robot::SimRtdeRobot::bind(addr, Some(&script), args.rtde_only)?;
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
            Some(r)
        }
    };
    let stop = AtomicBool::new(false);
    let stats = run_sim(&lcm, &mut plant, &node_cfg, &stop, |p| {
        if let Some(r) = rtde.as_mut() {
            hrc_cell::cell::serve_rtde(r, p, args.rtde_only);
        }
    })?;
    eprintln!("simulation ended: {stats:?}");
    Ok(())
}
