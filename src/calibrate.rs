//! `hrc calibrate LOG --out FILE`: the twin's model of the robot fitted to a recorded run
//! (`hrc_replay::calibrate`), checked on the part of the log held out of the fit (its
//! replay error, and `hrc validate` of its episodes with the nominal and the calibrated
//! twin), and written as a calibration file (`hrc_config::RobotCalibration`).

use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use hrc_config::{RobotCalibration, SolverChoice, ur10e_model};
use hrc_replay::calibrate::{Fit, Fitted, fit, windows};
use hrc_replay::validate::{Report, Settings, validate_log};
use hrc_twin::predictor::Predictor;
use hrc_twin::{RobotDynamics, Scene};
use serde_json::json;

use crate::nodes::load_config;

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The LCM log of the robot to fit (states, commands and tasks: `hrc log record`).
    log: PathBuf,
    /// The calibration file to write (TOML; `--calibration` of predict, twin and validate
    /// takes it).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Overwrite the calibration file if it exists.
    #[arg(long)]
    force: bool,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Cell configuration the run used (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The window the held-out episodes are validated over, s.
    #[arg(long, default_value_t = 10.0)]
    horizon: f64,
}

/// The held-out episodes of a validation: mean tool-path RMS and (matched, total).
fn held_out(report: &Report, tasks: &[i64]) -> (Option<f64>, (usize, usize)) {
    let episodes: Vec<_> = report.episodes.iter().filter(|e| tasks.contains(&e.task_id)).collect();
    let rms: Vec<f64> = episodes.iter().filter_map(|e| e.tcp_rms_error_m).collect();
    let mean = (!rms.is_empty()).then(|| rms.iter().sum::<f64>() / rms.len() as f64);
    let judged: Vec<bool> = episodes.iter().filter_map(|e| e.agree).collect();
    (mean, (judged.iter().filter(|a| **a).count(), judged.len()))
}

fn parameter_json(p: &Fitted) -> serde_json::Value {
    json!({"value": p.value, "identified": p.identified, "sensitivity": p.sensitivity})
}

/// The calibration file's content: what the log identified.
pub fn calibration_of(f: &Fit) -> RobotCalibration {
    RobotCalibration {
        latency_s: f.latency_s.value,
        mass_scale: f.mass_scale.identified.then_some(f.mass_scale.value),
        damping_scale: f.damping_scale.identified.then_some(f.damping_scale.value),
        servo_time_constant_s: f.servo_time_constant_s.identified.then_some(f.servo_time_constant_s.value),
    }
}

pub fn run(args: &CalibrateArgs, quiet: bool) -> anyhow::Result<()> {
    if !args.log.is_file() {
        bail!("{} does not exist", args.log.display());
    }
    if args.out.exists() && !args.force {
        bail!("{} exists; give --force to overwrite it", args.out.display());
    }
    let cfg = load_config(args.config.as_ref())?;
    let started = std::time::Instant::now();
    let size = std::fs::metadata(&args.log).map(|m| m.len()).unwrap_or(0);
    let mut bar = crate::progress::Progress::new(size.div_ceil(1 << 20).max(1), "MB", quiet || args.json);
    let w = windows(&args.log, &mut |done, _| bar.set(done >> 20, "reading windows"))
        .with_context(|| format!("cannot calibrate from {}", args.log.display()))?;
    bar.finish("read");
    let f = fit(&Scene::Shipped, &w).context("the fit failed")?;
    let settings = Settings { horizon_s: args.horizon };
    let validate_with = |d: RobotDynamics| -> anyhow::Result<Report> {
        let p = Predictor::with_dynamics(&Scene::Shipped, cfg.clone(), ur10e_model()?, 1, SolverChoice::ActiveSet, d)?;
        Ok(validate_log(&args.log, &p, settings, &mut |_| {}, &mut |_, _| {})?)
    };
    let before = held_out(&validate_with(RobotDynamics::NOMINAL)?, &w.held_out_tasks);
    let after = held_out(&validate_with(f.dynamics)?, &w.held_out_tasks);
    let calibration = calibration_of(&f);
    let comment = format!(
        "The twin's model of the robot, fitted by hrc calibrate to {} ({} windows fitted, {} held out).\n\
         Held-out replay error: {:.2} mrad nominal, {:.2} mrad calibrated.\n\
         Left out, nominal kept (the log does not identify them):{}{}{}",
        args.log.file_name().map_or_else(|| args.log.display().to_string(), |n| n.to_string_lossy().into_owned()),
        w.counts().0,
        w.counts().1,
        f.held_out_error.0.joint_rms_rad * 1e3,
        f.held_out_error.1.joint_rms_rad * 1e3,
        if f.mass_scale.identified { "" } else { " mass_scale" },
        if f.damping_scale.identified { "" } else { " damping_scale" },
        if f.servo_time_constant_s.identified { "" } else { " servo_time_constant_s" },
    );
    write_file(&args.out, &calibration.to_toml(&comment))?;
    let seconds = started.elapsed().as_secs_f64();
    let side = |(rms, (matched, total)): (Option<f64>, (usize, usize)), replay: f64| {
        json!({
            "tcp_rms_error_m": rms,
            "agreement": {"matched": matched, "total": total},
            "joint_replay_rms_rad": replay,
        })
    };
    if args.json {
        let v = json!({
            "parameters": {
                "latency_s": parameter_json(&f.latency_s),
                "mass_scale": parameter_json(&f.mass_scale),
                "damping_scale": parameter_json(&f.damping_scale),
                "servo_time_constant_s": parameter_json(&f.servo_time_constant_s),
            },
            "before": side(before, f.held_out_error.0.joint_rms_rad),
            "after": side(after, f.held_out_error.1.joint_rms_rad),
            "windows": {"fit": w.counts().0, "held_out": w.counts().1, "period_s": w.period_s},
            "held_out_tasks": w.held_out_tasks,
            "replays": f.evaluations,
            "wall_time_s": seconds,
            "out": args.out.display().to_string(),
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    let show = |name: &str, p: &Fitted, unit: &str, scale: f64| match p.sensitivity {
        Some(rise) if p.identified => {
            println!("{name:<14} {:.3}{unit} (identified: ±step raises the error {:.0} %)", p.value * scale, rise * 1e2)
        }
        Some(rise) => println!(
            "{name:<14} not identified (±step raises the error {:.1} %): the nominal model is kept",
            rise * 1e2
        ),
        None => println!("{name:<14} not identified (the servo's integral action hides it): the nominal model is kept"),
    };
    show("latency", &f.latency_s, " ms", 1e3);
    show("mass scale", &f.mass_scale, "", 1.0);
    show("damping scale", &f.damping_scale, "", 1.0);
    show("servo response", &f.servo_time_constant_s, " ms", 1e3);
    let mm = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{:.1} mm", v * 1e3));
    println!(
        "held out       {} windows, {} episodes: replay error {:.2} → {:.2} mrad; tool-path RMS {} → {}; agreement {}/{} → {}/{}",
        w.counts().1,
        w.held_out_tasks.len(),
        f.held_out_error.0.joint_rms_rad * 1e3,
        f.held_out_error.1.joint_rms_rad * 1e3,
        mm(before.0),
        mm(after.0),
        before.1.0,
        before.1.1,
        after.1.0,
        after.1.1
    );
    println!(
        "wrote          {} ({} windows fitted, {} replays, {seconds:.1} s)",
        args.out.display(),
        w.counts().0,
        f.evaluations
    );
    Ok(())
}

fn write_file(path: &Path, text: &str) -> anyhow::Result<()> {
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}
