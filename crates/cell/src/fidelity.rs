//! How well the twin predicts the simulated robot (`hrc fidelity`).
//!
//! For each random scene (a goal in front of the robot, the TurtleBot parked or near
//! the goal, a plant mismatch) the twin predicts the task without relaxation, then the
//! live controller executes it on the plant — a separate MuJoCo instance with command
//! latency, sensor noise, mass and damping mismatch — for the same horizon: the
//! controller and the simulated robot as two nodes of one composition on simulated time
//! over the bus, as in any other cell. Reported: how often the verdict matched what the
//! plant did, and the errors of the predicted completion time and minimum clearance.

use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use hrc_bus::Lcm;
use hrc_config::{CellConfig, Clock, HOME_Q_RAD, Seeded, SolverChoice, ur10e_model};
use hrc_msgs::{channels, hrc};
use hrc_node::Shutdown;
use hrc_sim::Pace;
use hrc_twin::predictor::{BodyState, PredictionSpec, Predictor, Snapshot};
use hrc_twin::{Plant, PlantConfig, RobotDynamics, Scene};

use crate::cell::controller;
use crate::harness::{CellError, Composition};
use crate::nodes::Sim;

/// What the study varies and for how long.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FidelitySettings {
    /// Random scenes.
    pub scenes: usize,
    /// Seed of the scene generator.
    pub seed: u64,
    /// Horizon of prediction and execution, s.
    pub horizon_s: f64,
    /// One plant for every scene (its latency, masses and damping) instead of a small
    /// random mismatch per scene; the scenes and the noise are drawn as without it.
    pub plant: Option<RobotDynamics>,
    /// The robot as calibrated, or the nominal one: the twin's model of it, and the
    /// command latency the controller's tracking check allows for.
    pub twin: RobotDynamics,
}

/// One scene: what the twin said and what the plant did.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneResult {
    /// The twin predicted success.
    pub predicted: bool,
    /// The plant reached the goal without contact.
    pub executed: bool,
    /// Predicted time to the goal, s.
    pub predicted_time_s: Option<f64>,
    /// When the plant reached it, s.
    pub executed_time_s: Option<f64>,
    /// Smallest predicted arm–body distance, m.
    pub predicted_clearance_m: f64,
    /// Smallest distance the controller saw while executing, m.
    pub executed_clearance_m: f64,
}

/// Simulated time zero of every execution.
const T0: i64 = 1_700_000_000_000_000;

/// Runs the study; `progress(done, results)` is called after every scene.
pub fn run_fidelity(
    cfg: &CellConfig,
    scene: &Scene,
    settings: &FidelitySettings,
    mut progress: impl FnMut(usize, &[SceneResult]),
) -> Result<Vec<SceneResult>, CellError> {
    let model = ur10e_model().map_err(|e| CellError::setup("robot model", e))?;
    let predictor = Predictor::with_dynamics(scene, cfg.clone(), model, 1, SolverChoice::ActiveSet, settings.twin)
        .map_err(|e| CellError::setup("twin", e))?;
    let mut rng = Seeded::new(settings.seed);
    let mut results = Vec::with_capacity(settings.scenes);
    for k in 0..settings.scenes {
        // A goal in front of the robot, and a TurtleBot that is parked or near the goal.
        let (r, az, z) = (rng.range(0.5, 0.9), rng.range(2.2, 4.1), rng.range(0.1, 0.4));
        let goal = [r * az.cos(), r * az.sin(), z];
        let turtlebot = if rng.uniform() < 0.4 {
            [-1.05, 0.55, 0.096]
        } else {
            let (d, a) = (rng.range(0.15, 0.45), rng.range(0.0, std::f64::consts::TAU));
            [(goal[0] + d * a.cos()).clamp(-1.1, 0.1), (goal[1] + d * a.sin()).clamp(-0.6, 0.6), 0.096]
        };
        let mut plant_cfg = PlantConfig {
            latency_s: rng.range(0.0, 0.008),
            noise_q_rad: 1e-4,
            noise_qd_radps: 1e-3,
            mass_scale: rng.range(0.9, 1.1),
            damping_scale: rng.range(0.7, 1.3),
            servo_time_constant_s: 0.0,
            // A stream of its own: not the scenes', nor another scene's or seed's.
            seed: rng.seed(),
            period_s: cfg.cbf.dt_s,
        };
        if let Some(d) = settings.plant {
            plant_cfg = plant_cfg.with_dynamics(d);
        }
        let bodies = vec![
            BodyState {
                name: "turtlebot".into(),
                position_m: turtlebot,
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                velocity_mps: [0.0; 3],
            },
            BodyState {
                name: "operator_hand".into(),
                position_m: [-1.35, 0.9, 0.3],
                quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                velocity_mps: [0.0; 3],
            },
        ];
        let spec = PredictionSpec {
            goal_m: goal,
            tolerance_m: 0.01,
            speed_scale: 1.0,
            clearance_m: cfg.obstacles.iter().map(|o| o.clearance_m).collect(),
            horizon_s: settings.horizon_s,
            allow_relaxation: false,
            max_alternatives: 0,
        };
        let p = predictor
            .predict(&Snapshot { q_rad: HOME_Q_RAD, qd_radps: [0.0; 6], bodies: bodies.clone() }, &spec)
            .map_err(|e| CellError::setup(format!("prediction of scene {k}"), e))?;
        let mut plant = Plant::from_scene(scene, plant_cfg, HOME_Q_RAD).map_err(|e| CellError::setup("plant", e))?;
        for b in &bodies {
            plant.set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz).map_err(|e| CellError::setup("plant", e))?;
        }
        let (executed_time_s, executed_clearance_m, contact) =
            execute(cfg, plant, goal, settings.horizon_s, settings.twin.latency_s)?;
        let predicted_clearance_m = p
            .rollout
            .min_distance_m
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .min(p.rollout.min_operator_distance_m);
        results.push(SceneResult {
            predicted: p.feasible,
            executed: executed_time_s.is_some() && !contact,
            predicted_time_s: p.rollout.time_to_goal_s,
            executed_time_s,
            predicted_clearance_m,
            executed_clearance_m,
        });
        progress(k + 1, &results);
    }
    Ok(results)
}

/// What the plant's run showed so far.
#[derive(Debug, Default)]
struct Execution {
    reached_s: Option<f64>,
    clearance_m: f64,
    contact: bool,
}

impl Execution {
    /// Takes one control status: the clearance the controller saw until the goal was
    /// reached, and when it was.
    fn take(&mut self, s: &hrc::ControlStatus, stop: &Shutdown) {
        if s.qp_status == hrc::ControlStatus::QP_SOLVED && self.reached_s.is_none() {
            self.clearance_m = self.clearance_m.min(s.min_clearance_m);
        }
        if s.task_reached && self.reached_s.is_none() {
            self.reached_s = Some((s.utime - T0) as f64 * 1e-6);
            stop.set();
        }
    }
}

/// How long a plant step waits for the status of the state it has just stepped past.
/// The controller publishes it right after the command the plant waited for, so it is
/// microseconds away unless the controller did not answer at all.
const STATUS_WAIT: Duration = Duration::from_millis(200);

/// The controller executes `goal` on `plant` for `horizon_s` of simulated time, in
/// lockstep over the bus: when it was reached, the smallest clearance the controller saw
/// and whether the arm touched anything.
fn execute(
    cfg: &CellConfig,
    plant: Plant,
    goal: [f64; 3],
    horizon_s: f64,
    command_latency_s: f64,
) -> Result<(Option<f64>, f64, bool), CellError> {
    let lcm = Lcm::new(Some("memq://")).map_err(|e| CellError::setup("bus", e))?;
    let shutdown = Shutdown::new();
    let statuses = lcm
        .subscribe::<hrc::ControlStatus>(channels::CONTROL_STATUS, 1 << 12)
        .map_err(|e| CellError::setup("bus", e))?;
    let mut ctl = controller(cfg, SolverChoice::ActiveSet, Clock::State, command_latency_s)?;
    ctl.node.on_task(&hrc_control::position_task(1, goal, 0.01, 1.0)).map_err(|e| CellError::setup("task", e))?;
    let seen = Arc::new(Mutex::new(Execution { clearance_m: f64::INFINITY, ..Execution::default() }));
    let mut sim = Sim::new(plant, crate::nodes::sim_config(Pace::Simulated { t0_utime: T0 }, Some(horizon_s)));
    let (hook_seen, stop) = (seen.clone(), shutdown.clone());
    // The `seq` of the state the plant has just stepped past (one state per step).
    let mut stepped = 0i64;
    sim.hook = Some(Box::new(move |p: &mut Plant| {
        let mut e = hook_seen.lock().unwrap_or_else(PoisonError::into_inner);
        e.contact |= !p.arm_contacts().is_empty();
        // Every status up to the state this step answered (one state per step). The
        // plant stepped once the command for it came, and its status follows the command:
        // taking only what had arrived by now made the run's last status count or not by
        // thread timing, and with it a clearance that was still shrinking at the end.
        stepped += 1;
        let deadline = Instant::now() + STATUS_WAIT;
        loop {
            match statuses.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
                Ok(Some(Ok(s))) => {
                    e.take(&s.msg, &stop);
                    if s.msg.state_seq >= stepped {
                        break;
                    }
                }
                Ok(Some(Err(_))) => {}
                Ok(None) | Err(_) => break,
            }
        }
    }));
    let mut c = Composition::new(None);
    c.add(ctl);
    c.add(sim);
    c.run(&lcm, &shutdown)?;
    let e = seen.lock().unwrap_or_else(PoisonError::into_inner);
    Ok((e.reached_s, e.clearance_m, e.contact))
}

/// The study's figures.
#[derive(Debug, Clone, PartialEq)]
pub struct FidelitySummary {
    /// Scenes.
    pub scenes: usize,
    /// Verdicts that matched.
    pub matched: usize,
    /// (predicted, executed) → count, in the order (ok, ok), (ok, failed), (no, ok), (no, failed).
    pub confusion: [usize; 4],
    /// |predicted − executed| time to goal where both reached: n, mean, p95, max (s).
    pub time_error_s: (usize, f64, f64, f64),
    /// |predicted − executed| clearance: n, mean, p95, max (m).
    pub clearance_error_m: (usize, f64, f64, f64),
}

/// Sums up results.
pub fn summarize(results: &[SceneResult]) -> FidelitySummary {
    let count = |p: bool, e: bool| results.iter().filter(|r| r.predicted == p && r.executed == e).count();
    let dt: Vec<f64> = results.iter().filter_map(|r| Some((r.predicted_time_s? - r.executed_time_s?).abs())).collect();
    let dc: Vec<f64> = results
        .iter()
        .filter(|r| r.predicted_clearance_m.is_finite() && r.executed_clearance_m.is_finite())
        .map(|r| (r.predicted_clearance_m - r.executed_clearance_m).abs())
        .collect();
    let stats = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let mean = if s.is_empty() { f64::NAN } else { s.iter().sum::<f64>() / s.len() as f64 };
        (
            s.len(),
            mean,
            s.get(s.len().saturating_sub(1) * 95 / 100).copied().unwrap_or(f64::NAN),
            s.last().copied().unwrap_or(f64::NAN),
        )
    };
    FidelitySummary {
        scenes: results.len(),
        matched: results.iter().filter(|r| r.predicted == r.executed).count(),
        confusion: [count(true, true), count(true, false), count(false, true), count(false, false)],
        time_error_s: stats(&dt),
        clearance_error_m: stats(&dc),
    }
}
