//! `hrc reach`: the control layer end to end on the embedded default cell — the simulated
//! UR10e and the live controller as two nodes on one bus, one position task, progress
//! while it runs, and a summary. With `--lcm-url udpm://…` the run can be watched in
//! `hrc spy` or recorded with `hrc log record`.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::bail;
use hrc_bus::Lcm;
use hrc_control::{ControllerNode, HOME_Q_RAD, ur10e_model};
use hrc_msgs::{channels, hrc};
use hrc_twin::sim_node::{Pace, SimNodeConfig, run_sim};
use hrc_twin::{Plant, PlantConfig};

use crate::nodes::{PaceArg, SolverChoice, default_scene, load_config, solver};

#[derive(Debug, clap::Args)]
pub struct ReachArgs {
    /// Tool centre point goal x,y,z in the world frame, m (default: the pick location).
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true, default_value = "-0.60,-0.40,0.10", value_parser = parse_xyz)]
    goal: [f64; 3],
    /// Where the TurtleBot stands, x,y on the table, m (default: parked in the corner).
    #[arg(long, value_name = "X,Y", allow_hyphen_values = true, default_value = "-1.05,0.55", value_parser = parse_xy)]
    turtlebot: [f64; 2],
    /// Joint speed scale, (0, 1].
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Give up after this much simulated time, s.
    #[arg(long, default_value_t = 20.0)]
    timeout: f64,
    /// QP solver of the controller.
    #[arg(long, value_enum, default_value_t = SolverChoice::ActiveSet)]
    solver: SolverChoice,
    /// Lockstep runs faster than real time; realtime paces the plant on the wall clock.
    #[arg(long, value_enum, default_value_t = PaceArg::Lockstep)]
    pace: PaceArg,
}

fn parse_floats<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}"))).collect::<Result<_, _>>()?;
    let arr: [f64; N] = v.try_into().map_err(|_| format!("expected {N} comma-separated numbers, got {s:?}"))?;
    if arr.iter().all(|x| x.is_finite()) { Ok(arr) } else { Err("values must be finite".into()) }
}

fn parse_xyz(s: &str) -> Result<[f64; 3], String> {
    parse_floats::<3>(s)
}

fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    parse_floats::<2>(s)
}

pub fn run(lcm_url: Option<&str>, args: &ReachArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    let cfg = load_config(None)?;
    let task = hrc::ActiveTask { label: "reach".into(), ..hrc_control::position_task(1, args.goal, 0.01, args.speed) };
    // Checked before anything starts, with the controller's own rules.
    hrc_control::task_from_msg(&cfg, &task).map_err(|e| anyhow::anyhow!("{}", e.reason))?;
    let lcm = Lcm::new(Some(lcm_url.unwrap_or("memq://")))?;
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 16)?;
    let stop = Arc::new(AtomicBool::new(false));
    let controller = {
        let (lcm, stop, cfg, solver) = (lcm.clone(), stop.clone(), cfg.clone(), solver(args.solver));
        std::thread::Builder::new().name("controller".into()).spawn(move || -> anyhow::Result<()> {
            let mut node = ControllerNode::new(cfg, ur10e_model()?, solver)?;
            hrc_control::run(&lcm, &mut node, &stop)?;
            Ok(())
        })?
    };
    let mut plant = Plant::from_scene_file(&default_scene(), PlantConfig::ideal(), HOME_Q_RAD)?;
    plant.set_mocap_pose("turtlebot", [args.turtlebot[0], args.turtlebot[1], 0.096], [1.0, 0.0, 0.0, 0.0])?;
    let sim_cfg = SimNodeConfig {
        pace: if args.pace == PaceArg::Realtime { Pace::RealTime } else { Pace::Lockstep },
        mocap_hz: 120.0,
        robot_on_bus: true,
        duration_s: Some(args.timeout),
        command_timeout: Duration::from_millis(100),
    };
    eprintln!(
        "reach: goal ({:.3}, {:.3}, {:.3}) m, TurtleBot at ({:.2}, {:.2}), speed {:.0} %, {:?} solver",
        args.goal[0],
        args.goal[1],
        args.goal[2],
        args.turtlebot[0],
        args.turtlebot[1],
        args.speed * 100.0,
        args.solver
    );
    let started = Instant::now();
    let mut reached_at = None;
    let mut next_print = 0.0;
    let mut min_clearance = f64::INFINITY;
    let mut last_status: Option<hrc::ControlStatus> = None;
    let mut published_task = false;
    let mut contacts = 0usize;
    let result = run_sim(&lcm, &mut plant, &sim_cfg, &stop, |p| {
        if !published_task {
            // The controller may subscribe after the first step; re-sent until seen.
            let _ = lcm.publish(channels::ACTIVE_TASK, &task);
        }
        contacts += p.arm_contacts().len();
        while let Some(Ok(s)) = statuses.try_recv() {
            let s = s.msg;
            published_task |= s.task_id == task.task_id;
            if s.qp_status == hrc::ControlStatus::QP_SOLVED {
                min_clearance = min_clearance.min(s.min_clearance_m);
            }
            if s.task_reached && reached_at.is_none() {
                reached_at = Some(p.time_s());
                stop.store(true, Ordering::Relaxed);
            }
            last_status = Some(s);
        }
        if p.time_s() >= next_print {
            if let Some(s) = &last_status {
                eprintln!(
                    "  t {:5.2} s  error {:.3} m  clearance {:.3} m  qp {}  solve {:5.1} us{}",
                    p.time_s(),
                    s.task_error_m,
                    s.min_clearance_m,
                    ["solved", "infeasible", "numerical failure", "not run"][s.qp_status.clamp(0, 3) as usize],
                    s.solve_time_us,
                    if s.stalled { "  (stalled)" } else { "" }
                );
            }
            next_print += 0.5;
        }
    });
    stop.store(true, Ordering::Relaxed);
    let sim = result?;
    controller.join().map_err(|_| anyhow::anyhow!("the controller thread panicked"))??;
    let tcp = plant.tcp_world();
    let err =
        ((tcp[0] - args.goal[0]).powi(2) + (tcp[1] - args.goal[1]).powi(2) + (tcp[2] - args.goal[2]).powi(2)).sqrt();
    println!("goal              ({:.3}, {:.3}, {:.3}) m", args.goal[0], args.goal[1], args.goal[2]);
    println!("final TCP         ({:.3}, {:.3}, {:.3}) m, {:.1} mm from the goal", tcp[0], tcp[1], tcp[2], err * 1e3);
    match reached_at {
        Some(t) => println!("reached           after {t:.2} s (simulated)"),
        None => println!("not reached       within {:.1} s (simulated)", args.timeout),
    }
    println!(
        "min clearance     {min_clearance:.3} m (TurtleBot {} m, operator {} m required)",
        cfg.obstacles[0].clearance_m, cfg.operator.separation_m
    );
    println!("arm contacts      {contacts} step(s)");
    println!(
        "run               {} steps, {:.2} s wall ({:.1}x real time)",
        sim.steps,
        started.elapsed().as_secs_f64(),
        sim.sim_time_s / started.elapsed().as_secs_f64().max(1e-9)
    );
    if reached_at.is_none() {
        std::process::exit(2);
    }
    Ok(())
}
