//! `hrc reach`: the control layer end to end on the embedded default cell — the simulated
//! UR10e and the live controller as two nodes on one bus, one position task, progress
//! while it runs, and a summary. With `--lcm-url udpm://…` the run can be watched in
//! `hrc spy` or recorded with `hrc log record`.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use anyhow::bail;
use hrc_cell::harness::Composition;
use hrc_cell::nodes::{NodeReport, Sim, sim_config};
use hrc_config::{Clock, HOME_Q_RAD};
use hrc_msgs::{channels, hrc};
use hrc_node::{NodeContext, NodeKind, Shutdown};
use hrc_twin::{Plant, PlantConfig, Scene};

use crate::bus::{Global, stop_on_ctrl_c};
use crate::nodes::{PaceArg, SolverArg, load_config};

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
    #[arg(long, value_enum, default_value_t = SolverArg::ActiveSet)]
    solver: SolverArg,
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

/// What the run showed so far.
#[derive(Debug, Default)]
struct Progress {
    reached_at: Option<f64>,
    next_print: f64,
    min_clearance: f64,
    last_status: Option<hrc::ControlStatus>,
    task_seen: bool,
    contacts: usize,
}

pub fn run(global: &Global, args: &ReachArgs) -> anyhow::Result<()> {
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    let cfg = load_config(None)?;
    let task = hrc::ActiveTask { label: "reach".into(), ..hrc_control::position_task(1, args.goal, 0.01, args.speed) };
    // Checked before anything starts, with the controller's own rules.
    hrc_control::task_from_msg(&cfg, &task).map_err(|e| anyhow::anyhow!("{}", e.reason))?;
    let bus = global.open(Some("memq://"))?;
    let lcm = bus.lcm.clone();
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 16)?;
    let shutdown = Shutdown::new();
    stop_on_ctrl_c(&shutdown)?;
    // The task goes out as the decision layer would send it, signed if there is a key.
    let publisher = NodeContext::new(&lcm, NodeKind::Voice, &shutdown, bus.key.clone());
    let mut plant = Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), HOME_Q_RAD)?;
    plant.set_mocap_pose("turtlebot", [args.turtlebot[0], args.turtlebot[1], 0.096], [1.0, 0.0, 0.0, 0.0])?;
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
    let progress = Arc::new(Mutex::new(Progress { min_clearance: f64::INFINITY, ..Progress::default() }));
    let mut sim = Sim::new(plant, sim_config(args.pace.pace(), Some(args.timeout)));
    let (seen, stop) = (progress.clone(), shutdown.clone());
    sim.hook = Some(Box::new(move |p: &mut Plant| {
        let mut g = seen.lock().unwrap_or_else(PoisonError::into_inner);
        if !g.task_seen {
            // Re-sent until the controller reports it.
            let _ = publisher.publish(channels::ACTIVE_TASK, &task);
        }
        g.contacts += p.arm_contacts().len();
        while let Some(Ok(s)) = statuses.try_recv() {
            let s = s.msg;
            g.task_seen |= s.task_id == task.task_id;
            if s.qp_status == hrc::ControlStatus::QP_SOLVED {
                g.min_clearance = g.min_clearance.min(s.min_clearance_m);
            }
            if s.task_reached && g.reached_at.is_none() {
                g.reached_at = Some(p.time_s());
                stop.set();
            }
            g.last_status = Some(s);
        }
        if p.time_s() >= g.next_print {
            if let Some(s) = &g.last_status {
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
            g.next_print += 0.5;
        }
    }));
    let mut c = Composition::new(bus.key.clone());
    // The plant is ideal: its commands take effect at once.
    c.add(hrc_cell::cell::controller(&cfg, args.solver.choice(), Clock::Wall, 0.0)?);
    c.add(sim);
    let mut reports = c.run(&lcm, &shutdown)?;
    let Some(NodeReport::Sim(sim)) = reports.take(NodeKind::Sim) else { bail!("the simulated robot did not report") };
    let g = progress.lock().unwrap_or_else(PoisonError::into_inner);
    let tcp = sim.plant.tcp_world();
    let err =
        ((tcp[0] - args.goal[0]).powi(2) + (tcp[1] - args.goal[1]).powi(2) + (tcp[2] - args.goal[2]).powi(2)).sqrt();
    println!("goal              ({:.3}, {:.3}, {:.3}) m", args.goal[0], args.goal[1], args.goal[2]);
    println!("final TCP         ({:.3}, {:.3}, {:.3}) m, {:.1} mm from the goal", tcp[0], tcp[1], tcp[2], err * 1e3);
    match g.reached_at {
        Some(t) => println!("reached           after {t:.2} s (simulated)"),
        None => println!("not reached       within {:.1} s (simulated)", args.timeout),
    }
    println!(
        "min clearance     {:.3} m (TurtleBot {} m, operator {} m required)",
        g.min_clearance, cfg.obstacles[0].clearance_m, cfg.operator.separation_m
    );
    println!("arm contacts      {} step(s)", g.contacts);
    println!(
        "run               {} steps, {:.2} s wall ({:.1}x real time)",
        sim.stats.steps,
        started.elapsed().as_secs_f64(),
        sim.stats.sim_time_s / started.elapsed().as_secs_f64().max(1e-9)
    );
    if g.reached_at.is_none() {
        std::process::exit(2);
    }
    Ok(())
}
