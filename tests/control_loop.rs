//! The live controller against the simulated robot over a real LCM bus: the arm reaches
//! a pick location, stops at the TurtleBot's clearance, and stops when the state stream
//! stops.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread;
use std::time::{Duration, Instant};

use hrc_bus::Lcm;
use hrc_cbf::ActiveSetSolver;
use hrc_control::{CellConfig, ControllerNode, ur10e_model};
use hrc_msgs::{channels, hrc};
use hrc_twin::sim_node::{Pace, SimNodeConfig, run_sim};
use hrc_twin::{Plant, PlantConfig};

const HOME: [f64; 6] = hrc_control::HOME_Q_RAD;

fn scene() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/mjcf/scene.xml")
}

fn task(id: i64, goal: [f64; 3]) -> hrc::ActiveTask {
    hrc_control::position_task(id, goal, 0.01, 1.0)
}

/// The controller node on its own thread, with `goal` as its task, until `stop`.
fn spawn_controller(lcm: &Lcm, stop: &Arc<AtomicBool>, goal: [f64; 3]) -> thread::JoinHandle<hrc_control::RunStats> {
    let (lcm, stop) = (lcm.clone(), stop.clone());
    thread::spawn(move || {
        let mut node = ControllerNode::new(
            CellConfig::default_cell().expect("valid"),
            ur10e_model().expect("urdf"),
            Box::new(ActiveSetSolver::new(16, 128)),
        )
        .expect("node");
        node.on_task(&task(1, goal)).expect("valid task");
        hrc_control::run(&lcm, &mut node, &stop).expect("controller runs")
    })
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
    let stop = Arc::new(AtomicBool::new(false));
    let status = lcm.subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 100_000).expect("subscribe");
    let controller = spawn_controller(&lcm, &stop, goal);
    let mut plant = Plant::from_scene_file(&scene(), PlantConfig::ideal(), HOME).expect("scene");
    plant.set_mocap_pose("turtlebot", turtlebot, [1.0, 0.0, 0.0, 0.0]).expect("mocap body");
    let cfg = SimNodeConfig {
        pace: Pace::Lockstep,
        mocap_hz: 120.0,
        robot_on_bus: true,
        duration_s: Some(sim_s),
        command_timeout: Duration::from_millis(200),
    };
    let mut contacts = 0;
    let stats = run_sim(&lcm, &mut plant, &cfg, &stop, |p| {
        contacts += p.arm_contacts().iter().filter(|(_, o)| o == "turtlebot").count()
    })
    .expect("sim runs");
    stop.store(true, Ordering::Relaxed);
    controller.join().expect("controller thread");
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
    let stop = Arc::new(AtomicBool::new(false));
    let cmds = lcm.subscribe::<hrc::JointVelocityCommand>(channels::JOINT_VELOCITY_COMMAND, 10_000).expect("subscribe");
    let controller = spawn_controller(&lcm, &stop, [-0.6, -0.4, 0.1]);
    let mut plant = Plant::from_scene_file(&scene(), PlantConfig::ideal(), HOME).expect("scene");
    let cfg = SimNodeConfig {
        pace: Pace::RealTime,
        mocap_hz: 120.0,
        robot_on_bus: true,
        duration_s: Some(0.5),
        command_timeout: Duration::from_millis(20),
    };
    run_sim(&lcm, &mut plant, &cfg, &stop, |_| {}).expect("sim");
    // The plant is gone; within a few periods every command must be zero.
    thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let stats = controller.join().expect("thread");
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
