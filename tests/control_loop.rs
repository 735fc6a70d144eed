//! The live controller against the simulated robot over a real LCM bus: the arm reaches
//! a pick location, stops at the TurtleBot's clearance, and stops when the state stream
//! stops.

use std::sync::{Arc, Mutex, PoisonError};
use std::thread;
use std::time::{Duration, Instant};

use hrc_bus::Lcm;
use hrc_cell::harness::Composition;
use hrc_cell::nodes::{Sim, sim_config};
use hrc_config::{CellConfig, Clock, SolverChoice};
use hrc_msgs::{channels, hrc};
use hrc_node::Shutdown;
use hrc_sim::Pace;
use hrc_twin::{Plant, PlantConfig, Scene};

const HOME: [f64; 6] = hrc_config::HOME_Q_RAD;

fn task(id: i64, goal: [f64; 3]) -> hrc::ActiveTask {
    hrc_control::position_task(id, goal, 0.01, 1.0)
}

/// The controller node with `goal` as its task.
fn controller(goal: [f64; 3], clock: Clock) -> hrc_cell::nodes::Controller {
    let cfg = CellConfig::default_cell().expect("valid");
    let mut c = hrc_cell::cell::controller(&cfg, SolverChoice::ActiveSet, clock, 0.0).expect("controller");
    c.node.on_task(&task(1, goal)).expect("valid task");
    c
}

struct Run {
    reached_at_s: Option<f64>,
    final_tcp: [f64; 3],
    min_clearance_m: f64,
    contacts: usize,
}

/// Runs controller and plant in lockstep over `memq` for `sim_s` simulated seconds with
/// the TurtleBot at `turtlebot`.
fn closed_loop(goal: [f64; 3], turtlebot: [f64; 3], sim_s: f64) -> Run {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let shutdown = Shutdown::new();
    let status = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 100_000).expect("subscribe");
    let mut plant = Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), HOME).expect("scene");
    plant.set_mocap_pose("turtlebot", turtlebot, [1.0, 0.0, 0.0, 0.0]).expect("mocap body");
    let contacts = Arc::new(Mutex::new(0usize));
    let mut sim = Sim::new(plant, sim_config(Pace::Lockstep, Some(sim_s)));
    let counted = contacts.clone();
    sim.hook = Some(Box::new(move |p: &mut Plant| {
        *counted.lock().unwrap_or_else(PoisonError::into_inner) +=
            p.arm_contacts().iter().filter(|(_, o)| o == "turtlebot").count()
    }));
    let mut c = Composition::new(None);
    c.add(controller(goal, Clock::Wall));
    c.add(sim);
    let mut reports = c.run(&lcm, &shutdown).expect("the cell runs");
    let Some(hrc_cell::nodes::NodeReport::Sim(sim)) = reports.take(hrc_node::NodeKind::Sim) else {
        panic!("the simulated robot reports")
    };
    let stats = sim.stats;
    let plant = sim.plant;
    let contacts = *contacts.lock().unwrap_or_else(PoisonError::into_inner);
    assert!(stats.commands as f64 > 0.95 * stats.steps as f64, "{stats:?}");
    let mut reached_at_s = None;
    let mut min_clearance_m = f64::INFINITY;
    let mut first_seq = None;
    while let Some(s) = status.try_recv() {
        let s = s.expect("decodes").msg;
        let k = *first_seq.get_or_insert(s.seq);
        if s.qp_status == hrc::ControlStatus::QP_SOLVED {
            min_clearance_m = min_clearance_m.min(s.min_clearance_m);
        }
        if std::env::var_os("HRC_TRACE").is_some() && (s.seq - k) % 250 == 0 {
            let active: Vec<(i8, i16, i16)> =
                s.constraints.iter().filter(|c| c.active).map(|c| (c.kind, c.link, c.body)).collect();
            eprintln!(
                "t {:.2} err {:.4} slack {:?} qp {} flags {:#x} active {:?}",
                (s.seq - k) as f64 * 0.002,
                s.task_error_m,
                s.constraints.first().map(|c| c.slack),
                s.qp_status,
                s.flags,
                active
            );
        }
        if s.task_reached && reached_at_s.is_none() {
            reached_at_s = Some((s.seq - k) as f64 * 0.002);
        }
    }
    Run { reached_at_s, final_tcp: plant.tcp_world(), min_clearance_m, contacts }
}

#[test]
fn the_arm_reaches_the_pick_location_in_the_plant() {
    let started = Instant::now();
    let goal = [-0.60, -0.40, 0.10];
    let run = closed_loop(goal, [-1.05, 0.55, 0.096], 12.0);
    let err = ((run.final_tcp[0] - goal[0]).powi(2)
        + (run.final_tcp[1] - goal[1]).powi(2)
        + (run.final_tcp[2] - goal[2]).powi(2))
    .sqrt();
    assert!(run.reached_at_s.is_some(), "never reached; final error {err} m");
    assert!(err < 0.012, "final TCP {:?} is {err} m from the goal", run.final_tcp);
    println!(
        "reached after {:.2} s (sim), wall {:.2} s",
        run.reached_at_s.unwrap_or(f64::NAN),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn a_turtlebot_on_the_goal_stops_the_arm_at_its_clearance() {
    // The TurtleBot stands on the pick location: the goal is unreachable without
    // violating the 0.20 m clearance, so the arm must stop short, without contact.
    let goal = [-0.60, -0.40, 0.10];
    let run = closed_loop(goal, [-0.60, -0.40, 0.096], 6.0);
    assert!(run.reached_at_s.is_none(), "reached a blocked goal");
    assert_eq!(run.contacts, 0, "no contact with the TurtleBot");
    assert!(run.min_clearance_m > 0.20 - 0.01, "clearance {} m kept within 1 cm", run.min_clearance_m);
}

#[test]
fn the_arm_stops_when_states_stop() {
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let cmds = lcm.subscribe::<hrc::JointVelocityCommand>(channels::JOINT_VELOCITY_COMMAND, 10_000).expect("subscribe");
    // The controller and the robot as two compositions on one bus: the robot ends on its
    // own after 0.5 s, the controller goes on.
    let (stop_controller, stop_sim) = (Shutdown::new(), Shutdown::new());
    let mut c = Composition::new(None);
    c.add(controller([-0.6, -0.4, 0.1], Clock::Wall));
    let controller = c.start(&lcm, &stop_controller).expect("controller up");
    let plant = Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), HOME).expect("scene");
    let mut s = Composition::new(None);
    s.add(Sim::new(plant, sim_config(Pace::RealTime, Some(0.5))));
    s.run(&lcm, &stop_sim).expect("sim");
    // The plant is gone; within a few periods every command must be zero.
    thread::sleep(Duration::from_millis(100));
    stop_controller.set();
    let mut reports = controller.join().expect("controller ran");
    let Some(hrc_cell::nodes::NodeReport::Controller(stats)) = reports.take(hrc_node::NodeKind::Controller) else {
        panic!("the controller reports")
    };
    let all: Vec<hrc::JointVelocityCommand> =
        std::iter::from_fn(|| cmds.try_recv()).map(|c| c.expect("decodes").msg).collect();
    assert!(all.iter().any(|c| c.qd_radps.iter().any(|v| v.abs() > 1e-3)), "it moved while states came");
    let tail = &all[all.len() - 10..];
    assert!(
        tail.iter().all(|c| c.qd_radps == [0.0; 6] && c.reason == hrc::JointVelocityCommand::REASON_WATCHDOG_ZERO),
        "{tail:?}"
    );
    assert!(stats.watchdog_ticks >= 10, "{stats:?}");
}

#[test]
fn the_controller_answers_each_state_once_and_only_the_watchdog_acts_between_states() {
    // In real time: the robot publishes a state every 2 ms; the controller answers each
    // state it takes once, and never runs a QP on an old state when its wait for the next
    // one times out: between states only the watchdog acts, and only once the newest
    // state is too old.
    let lcm = Lcm::new(Some("memq://")).expect("memq");
    let statuses = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 10_000).expect("subscribe");
    let states = lcm.subscribe::<hrc::Ur10eState>(channels::UR10E_STATE, 10_000).expect("subscribe");
    let shutdown = Shutdown::new();
    let plant = Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), HOME).expect("scene");
    let mut c = Composition::new(None);
    c.add(controller([-0.6, -0.4, 0.1], Clock::Wall));
    c.add(Sim::new(plant, sim_config(Pace::RealTime, Some(2.0))));
    c.run(&lcm, &shutdown).expect("the cell runs");
    let all: Vec<hrc::ControlStatus> =
        std::iter::from_fn(|| statuses.try_recv()).map(|c| c.expect("decodes").msg).collect();
    let n_states = std::iter::from_fn(|| states.try_recv()).count();
    let stale = |s: &hrc::ControlStatus| s.flags & hrc::ControlStatus::FLAG_STATE_STALE != 0;
    let answers: Vec<&hrc::ControlStatus> = all.iter().filter(|s| !stale(s)).collect();
    let solved = answers.iter().filter(|s| s.qp_status == hrc::ControlStatus::QP_SOLVED).count();
    let (first, last) = (answers[0].utime, answers[answers.len() - 1].utime);
    let stale_between = all.iter().filter(|s| stale(s) && s.utime > first && s.utime < last).count();
    eprintln!(
        "{n_states} states: {} statuses, {} answers ({solved} QPs), {stale_between} watchdog zeros while states came",
        all.len(),
        answers.len()
    );
    // No state is answered twice: the state numbers of the answers rise.
    assert!(answers.windows(2).all(|w| w[1].state_seq > w[0].state_seq), "a state was answered twice");
    assert!(answers.len() <= n_states);
    assert!(answers.len() as f64 >= 0.95 * n_states as f64, "{} answers for {n_states} states", answers.len());
    // A 6 ms gap in a real-time stream on a loaded machine is rare, not impossible.
    assert!(stale_between as f64 <= 0.02 * n_states as f64, "{stale_between} watchdog zeros while states came");
}
