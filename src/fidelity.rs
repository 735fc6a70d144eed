//! `hrc fidelity`: how well the twin predicts the simulated robot.
//!
//! For each random scene (goal, TurtleBot placement, plant mismatch) the twin predicts the
//! task (no relaxation), then the live controller executes it on the plant — a separate
//! MuJoCo instance with command latency, sensor noise, mass and damping mismatch — for the
//! same horizon. Reported: how often the verdict matched what the plant did, and the
//! errors of the predicted completion time and minimum clearance.

use anyhow::bail;
use hrc_control::{ControllerNode, HOME_Q_RAD, position_task, ur10e_model};
use hrc_msgs::hrc;
use hrc_twin::predictor::{BodyState, PredictionSpec, Predictor, Snapshot, SolverKind};
use hrc_twin::{Plant, PlantConfig};
use serde_json::json;

use crate::nodes::{SolverChoice, default_scene, load_config, solver};

#[derive(Debug, clap::Args)]
pub struct FidelityArgs {
    /// Number of random scenes.
    #[arg(long, default_value_t = 200)]
    scenes: usize,
    /// Seed of the scene generator.
    #[arg(long, default_value_t = 2026)]
    seed: u64,
    /// Horizon of prediction and execution, s.
    #[arg(long, default_value_t = 5.0)]
    horizon: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next()
    }
}

struct SceneResult {
    predicted: bool,
    executed: bool,
    predicted_time: Option<f64>,
    executed_time: Option<f64>,
    predicted_clearance: f64,
    executed_clearance: f64,
}

pub fn run(args: &FidelityArgs) -> anyhow::Result<()> {
    if args.scenes == 0 || !(args.horizon.is_finite() && args.horizon > 0.0 && args.horizon <= 60.0) {
        bail!("--scenes must be at least 1 and --horizon in (0, 60] s");
    }
    let cfg = load_config(None)?;
    let predictor = Predictor::new(&default_scene(), cfg.clone(), ur10e_model()?, 1, SolverKind::ActiveSet)?;
    let mut rng = Rng(args.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let mut results = Vec::with_capacity(args.scenes);
    let started = std::time::Instant::now();
    for k in 0..args.scenes {
        // A goal in front of the robot, and a TurtleBot that is parked or near the goal.
        let (r, az, z) = (rng.range(0.5, 0.9), rng.range(2.2, 4.1), rng.range(0.1, 0.4));
        let goal = [r * az.cos(), r * az.sin(), z];
        let turtlebot = if rng.next() < 0.4 {
            [-1.05, 0.55, 0.096]
        } else {
            let (d, a) = (rng.range(0.15, 0.45), rng.range(0.0, std::f64::consts::TAU));
            [(goal[0] + d * a.cos()).clamp(-1.1, 0.1), (goal[1] + d * a.sin()).clamp(-0.6, 0.6), 0.096]
        };
        let plant_cfg = PlantConfig {
            latency_s: rng.range(0.0, 0.008),
            noise_q_rad: 1e-4,
            noise_qd_radps: 1e-3,
            mass_scale: rng.range(0.9, 1.1),
            damping_scale: rng.range(0.7, 1.3),
            seed: args.seed.wrapping_add(k as u64),
            period_s: cfg.cbf.dt_s,
        };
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
            horizon_s: args.horizon,
            allow_relaxation: false,
            max_alternatives: 0,
        };
        let p =
            predictor.predict(&Snapshot { q_rad: HOME_Q_RAD, qd_radps: [0.0; 6], bodies: bodies.clone() }, &spec)?;

        // Execute on the plant with the live controller, in lockstep, for the same horizon.
        let mut plant = Plant::from_scene_file(&default_scene(), plant_cfg, HOME_Q_RAD)?;
        for b in &bodies {
            plant.set_mocap_pose(&b.name, b.position_m, b.quaternion_wxyz)?;
        }
        let mut node = ControllerNode::new(cfg.clone(), ur10e_model()?, solver(SolverChoice::ActiveSet))?;
        node.on_task(&position_task(1, goal, 0.01, 1.0)).map_err(|e| anyhow::anyhow!("{}", e.reason))?;
        let named: Vec<(&str, [f64; 3])> = bodies.iter().map(|b| (b.name.as_str(), b.position_m)).collect();
        let frame = hrc_control::mocap_frame(&named);
        let mut executed_time = None;
        let mut executed_clearance = f64::INFINITY;
        let mut contact = false;
        let steps = (args.horizon / plant.timestep_s()).round() as usize;
        for step in 0..steps {
            let now = (step as i64) * 2000;
            let s = plant.measured_state();
            node.on_state(
                &hrc::Ur10eState { seq: step as i64 + 1, q_rad: s.q_rad, qd_radps: s.qd_radps, ..Default::default() },
                now,
            );
            node.on_mocap(&frame, now);
            let (cmd, status) = node.tick(now);
            if status.qp_status == hrc::ControlStatus::QP_SOLVED {
                executed_clearance = executed_clearance.min(status.min_clearance_m);
            }
            if status.task_reached {
                executed_time = Some(s.time_s);
                break;
            }
            plant.command(cmd.qd_radps, 0.01);
            plant.step();
            contact |= !plant.arm_contacts().is_empty();
        }
        let executed = executed_time.is_some() && !contact;
        let predicted_clearance = p
            .rollout
            .min_distance_m
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
            .min(p.rollout.min_operator_distance_m);
        results.push(SceneResult {
            predicted: p.feasible,
            executed,
            predicted_time: p.rollout.time_to_goal_s,
            executed_time,
            predicted_clearance,
            executed_clearance,
        });
        if !args.json && (k + 1) % 20 == 0 {
            let matched = results.iter().filter(|r| r.predicted == r.executed).count();
            eprintln!(
                "  {:>4}/{} scenes, {matched} verdicts matched, {:.1} s",
                k + 1,
                args.scenes,
                started.elapsed().as_secs_f64()
            );
        }
    }
    let n = results.len();
    let matched = results.iter().filter(|r| r.predicted == r.executed).count();
    let count = |p: bool, e: bool| results.iter().filter(|r| r.predicted == p && r.executed == e).count();
    let dt: Vec<f64> = results.iter().filter_map(|r| Some((r.predicted_time? - r.executed_time?).abs())).collect();
    let dc: Vec<f64> = results
        .iter()
        .filter(|r| r.predicted_clearance.is_finite() && r.executed_clearance.is_finite())
        .map(|r| (r.predicted_clearance - r.executed_clearance).abs())
        .collect();
    let stats = |v: &[f64]| {
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let mean = if s.is_empty() { f64::NAN } else { s.iter().sum::<f64>() / s.len() as f64 };
        (
            mean,
            s.get(s.len().saturating_sub(1) * 95 / 100).copied().unwrap_or(f64::NAN),
            s.last().copied().unwrap_or(f64::NAN),
        )
    };
    let (t_mean, t_p95, t_max) = stats(&dt);
    let (c_mean, c_p95, c_max) = stats(&dc);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "scenes": n, "seed": args.seed, "horizon_s": args.horizon,
                "verdict_match": matched, "match_rate": matched as f64 / n as f64,
                "predicted_feasible_executed_ok": count(true, true), "predicted_feasible_executed_failed": count(true, false),
                "predicted_infeasible_executed_ok": count(false, true), "predicted_infeasible_executed_failed": count(false, false),
                "time_to_goal_error_s": {"n": dt.len(), "mean": t_mean, "p95": t_p95, "max": t_max},
                "min_clearance_error_m": {"n": dc.len(), "mean": c_mean, "p95": c_p95, "max": c_max},
                "wall_time_s": started.elapsed().as_secs_f64(),
            }))?
        );
        return Ok(());
    }
    println!("scenes                {n} (seed {}, horizon {} s)", args.seed, args.horizon);
    println!("verdict matched       {matched}/{n} ({:.1} %)", 100.0 * matched as f64 / n as f64);
    println!("  predicted ok,  plant ok      {}", count(true, true));
    println!("  predicted ok,  plant failed  {}", count(true, false));
    println!("  predicted no,  plant ok      {}", count(false, true));
    println!("  predicted no,  plant failed  {}", count(false, false));
    println!(
        "time to goal error    mean {t_mean:.3} s, p95 {t_p95:.3} s, max {t_max:.3} s ({} scenes reached in both)",
        dt.len()
    );
    println!("min clearance error   mean {:.1} mm, p95 {:.1} mm, max {:.1} mm", c_mean * 1e3, c_p95 * 1e3, c_max * 1e3);
    println!("wall time             {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}
