//! `hrc fidelity`: how well the twin predicts the simulated robot (the study is
//! `hrc_cell::fidelity`).

use std::path::PathBuf;

use anyhow::{Context, bail};
use hrc_cell::fidelity::{FidelitySettings, run_fidelity, summarize};
use hrc_twin::Scene;
use serde_json::json;

use crate::nodes::{load_config, load_dynamics};
use crate::progress::Progress;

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
    /// The twin's model of the robot fitted to a log (`hrc calibrate --out FILE`;
    /// default: the scene's nominal model).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Execute every scene on one plant with this command latency, ms, instead of a small
    /// random mismatch per scene (with --plant-mass-scale, --plant-damping-scale and --plant-servo-ms).
    #[arg(long, value_name = "MS")]
    plant_latency_ms: Option<f64>,
    /// The fixed plant's link-mass factor (default 1).
    #[arg(long, value_name = "X", requires = "plant_latency_ms")]
    plant_mass_scale: Option<f64>,
    /// The fixed plant's joint-damping factor (default 1).
    #[arg(long, value_name = "X", requires = "plant_latency_ms")]
    plant_damping_scale: Option<f64>,
    /// The fixed plant's joint-servo time constant, ms (default 0: immediate).
    #[arg(long, value_name = "MS", requires = "plant_latency_ms")]
    plant_servo_ms: Option<f64>,
}

pub fn run(args: &FidelityArgs, quiet: bool) -> anyhow::Result<()> {
    if args.scenes == 0 || !(args.horizon.is_finite() && args.horizon > 0.0 && args.horizon <= 60.0) {
        bail!("--scenes must be at least 1 and --horizon in (0, 60] s");
    }
    let cfg = load_config(None)?;
    let plant = match args.plant_latency_ms {
        Some(ms) => {
            let d = hrc_twin::RobotDynamics {
                latency_s: ms * 1e-3,
                mass_scale: args.plant_mass_scale.unwrap_or(1.0),
                damping_scale: args.plant_damping_scale.unwrap_or(1.0),
                servo_time_constant_s: args.plant_servo_ms.unwrap_or(0.0) * 1e-3,
            };
            d.validate().context("the fixed plant (--plant-*)")?;
            Some(d)
        }
        None => None,
    };
    let twin = load_dynamics(args.calibration.as_ref())?;
    let settings = FidelitySettings { scenes: args.scenes, seed: args.seed, horizon_s: args.horizon, plant, twin };
    let started = std::time::Instant::now();
    let mut progress = Progress::new(args.scenes as u64, "scenes", quiet || args.json);
    let results = run_fidelity(&cfg, &Scene::Shipped, &settings, |done, results| {
        let matched = results.iter().filter(|r| r.predicted == r.executed).count();
        progress.set(done as u64, &format!("{matched} verdicts matched"));
    })?;
    let matched = results.iter().filter(|r| r.predicted == r.executed).count();
    progress.finish(&format!("{matched} verdicts matched"));
    let s = summarize(&results);
    let n = s.scenes;
    let (dt, dc) = (s.time_error_s, s.clearance_error_m);
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&json!({
                "scenes": n, "seed": args.seed, "horizon_s": args.horizon,
                "plant": plant.map(|d| dynamics_json(&d)),
                "twin": dynamics_json(&twin),
                "verdict_match": s.matched, "match_rate": s.matched as f64 / n as f64,
                "predicted_feasible_executed_ok": s.confusion[0], "predicted_feasible_executed_failed": s.confusion[1],
                "predicted_infeasible_executed_ok": s.confusion[2], "predicted_infeasible_executed_failed": s.confusion[3],
                "time_to_goal_error_s": {"n": dt.0, "mean": dt.1, "p95": dt.2, "max": dt.3},
                "min_clearance_error_m": {"n": dc.0, "mean": dc.1, "p95": dc.2, "max": dc.3},
                "wall_time_s": started.elapsed().as_secs_f64(),
            }))?
        );
        return Ok(());
    }
    println!("scenes                {n} (seed {}, horizon {} s)", args.seed, args.horizon);
    println!("verdict matched       {}/{n} ({:.1} %)", s.matched, 100.0 * s.matched as f64 / n as f64);
    println!("  predicted ok,  plant ok      {}", s.confusion[0]);
    println!("  predicted ok,  plant failed  {}", s.confusion[1]);
    println!("  predicted no,  plant ok      {}", s.confusion[2]);
    println!("  predicted no,  plant failed  {}", s.confusion[3]);
    println!(
        "time to goal error    mean {:.3} s, p95 {:.3} s, max {:.3} s ({} scenes reached in both)",
        dt.1, dt.2, dt.3, dt.0
    );
    println!("min clearance error   mean {:.1} mm, p95 {:.1} mm, max {:.1} mm", dc.1 * 1e3, dc.2 * 1e3, dc.3 * 1e3);
    println!("wall time             {:.1} s", started.elapsed().as_secs_f64());
    Ok(())
}

/// A robot's dynamics as the JSON report gives them.
fn dynamics_json(d: &hrc_twin::RobotDynamics) -> serde_json::Value {
    json!({
        "latency_s": d.latency_s, "mass_scale": d.mass_scale, "damping_scale": d.damping_scale,
        "servo_time_constant_s": d.servo_time_constant_s,
    })
}
