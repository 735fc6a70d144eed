//! `hrc validate LOG`: every motion episode of a recorded run predicted again in the twin
//! and compared with what the log shows (`hrc_replay::validate`): a table or JSON, and
//! with `--out DIR` per episode a figure (`hrc_replay::plot`, SVG and PNG) and a CSV of the
//! predicted and recorded distance to the goal and clearances over time; with `--render`
//! also a picture of the two tool paths in the cell (`hrc_twin::render::comparison`).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, bail};
use hrc_config::{CellConfig, ur10e_model};
use hrc_replay::validate::{Episode, Outcome, Report, Settings, point_at, validate_log};
use hrc_twin::Scene;
use hrc_twin::predictor::Predictor;
use hrc_twin::render::{CellRenderer, comparison};
use serde_json::json;

use crate::nodes::{SolverArg, load_config, load_dynamics};

#[derive(Debug, clap::Args)]
pub struct ValidateArgs {
    /// The LCM log (lcm-logger's format: `hrc log record`, or any lcm-logger on a cell).
    log: PathBuf,
    /// The window each episode is predicted and judged over, s (at most 60).
    #[arg(long, default_value_t = 10.0)]
    horizon: f64,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    json: bool,
    /// Write per episode into this directory (created if missing) a figure of the
    /// predicted and recorded distance to the goal and clearance over time (SVG and PNG)
    /// and its data as CSV (time, distance to the goal, clearance to objects and operator).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// With --out: also a picture per episode of the predicted against the recorded tool
    /// path in the cell (MuJoCo headless through EGL, as `hrc predict --render`).
    #[arg(long, requires = "out")]
    render: bool,
    /// Cell configuration the run used (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// QP solver of the rollouts.
    #[arg(long, value_enum, default_value_t = SolverArg::ActiveSet)]
    solver: SolverArg,
    /// The twin's model of the robot fitted to a log (`hrc calibrate --out FILE`;
    /// default: the scene's nominal model).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
}

fn number(v: f64) -> serde_json::Value {
    if v.is_finite() { json!((v * 1e6).round() / 1e6) } else { serde_json::Value::Null }
}

fn outcome_json(o: &Outcome) -> serde_json::Value {
    json!({
        "reached": o.reached,
        "time_to_goal_s": o.time_to_goal_s.map(number),
        "min_clearance_m": number(o.min_clearance_m),
        "min_operator_distance_m": number(o.min_operator_distance_m),
        "final_error_m": number(o.final_error_m),
        "success": o.success,
    })
}

fn episode_json(e: &Episode) -> serde_json::Value {
    json!({
        "task_id": e.task_id,
        "label": e.label,
        "start_utime": e.start_utime,
        "goal_m": e.goal_m.map(number),
        "predicted": e.predicted.as_ref().ok().map(outcome_json),
        "not_predicted": e.predicted.as_ref().err(),
        "actual": outcome_json(&e.actual),
        "agree": e.agree,
        "tcp_rms_error_m": e.tcp_rms_error_m.map(number),
    })
}

/// The report as the JSON `--json` prints.
pub fn to_json(r: &Report, seconds: f64) -> serde_json::Value {
    let (matched, total) = r.agreement();
    json!({
        "episodes": r.episodes.iter().map(episode_json).collect::<Vec<_>>(),
        "agreement": {"matched": matched, "total": total},
        "other_tasks": r.other_tasks,
        "log": {
            "events": r.events,
            "bytes": r.log_bytes,
            "states": r.states,
            "mocap_frames": r.mocap_frames,
            "tasks": r.tasks,
            "foreign_events": r.foreign_events,
            "undecodable": r.undecodable,
            "damaged_regions": r.damaged_regions,
            "bytes_skipped": r.bytes_skipped,
        },
        "wall_time_s": number(seconds),
    })
}

fn describe(o: &Outcome) -> String {
    match o.time_to_goal_s {
        Some(t) if o.reached => format!("reached {t:5.2} s"),
        _ => format!("not reached, {:.0} mm off", o.final_error_m * 1e3),
    }
}

/// One episode's figure (SVG, PNG) and series (CSV) in `dir`, and with a renderer its
/// picture of the two paths in the cell; the paths written.
fn write_episode(
    dir: &Path,
    index: usize,
    e: &Episode,
    horizon_s: f64,
    picture: Option<(&mut CellRenderer, &CellConfig)>,
) -> anyhow::Result<Vec<PathBuf>> {
    let stem = format!("episode-{index:03}-task-{}", e.task_id);
    let figure = hrc_replay::plot::episode_figure(e, horizon_s);
    let svg = dir.join(format!("{stem}.svg"));
    std::fs::write(&svg, figure.svg()).with_context(|| format!("cannot write {}", svg.display()))?;
    let png = dir.join(format!("{stem}.png"));
    std::fs::write(&png, figure.png()?).with_context(|| format!("cannot write {}", png.display()))?;
    let mut written = vec![svg, png, write_csv(&dir.join(format!("{stem}.csv")), e)?];
    if let (Some((r, cfg)), Some(snap)) = (picture, &e.start) {
        let p = comparison(r, cfg, snap, e.goal_m, &e.clearance_m, &e.predicted_path, &e.actual_path)?;
        let path = dir.join(format!("{stem}-cell.png"));
        let png = hrc_plot::encode_rgb(p.width as u32, p.height as u32, &p.rgb)?;
        std::fs::write(&path, png).with_context(|| format!("cannot write {}", path.display()))?;
        written.push(path);
    }
    Ok(written)
}

/// One episode's series as CSV: the predicted point nearest each recorded state's time.
fn write_csv(path: &Path, e: &Episode) -> anyhow::Result<PathBuf> {
    let path = path.to_owned();
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    let cell = |v: Option<f64>| v.filter(|x| x.is_finite()).map_or_else(String::new, |x| format!("{x:.6}"));
    writeln!(
        f,
        "t_s,predicted_goal_error_m,actual_goal_error_m,predicted_object_clearance_m,actual_object_clearance_m,predicted_operator_distance_m,actual_operator_distance_m"
    )?;
    for a in &e.actual_path {
        let p = point_at(&e.predicted_path, a.t_s);
        writeln!(
            f,
            "{:.4},{},{},{},{},{},{}",
            a.t_s,
            cell(p.map(|p| p.goal_error_m)),
            cell(Some(a.goal_error_m)),
            cell(p.map(|p| p.object_distance_m)),
            cell(Some(a.object_distance_m)),
            cell(p.map(|p| p.operator_distance_m)),
            cell(Some(a.operator_distance_m)),
        )?;
    }
    f.flush()?;
    Ok(path)
}

pub fn run(args: &ValidateArgs, quiet: bool) -> anyhow::Result<()> {
    if !args.log.is_file() {
        bail!("{} does not exist", args.log.display());
    }
    let cfg = load_config(args.config.as_ref())?;
    let dynamics = load_dynamics(args.calibration.as_ref())?;
    let predictor = Predictor::with_dynamics(&Scene::Shipped, cfg, ur10e_model()?, 1, args.solver.choice(), dynamics)?;
    // The renderer first: without EGL, say so before the log is read.
    let mut renderer =
        if args.render { Some(CellRenderer::new(&Scene::Shipped, None).context("cannot render")?) } else { None };
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    let cfg = predictor.config().clone();
    let size = std::fs::metadata(&args.log).map(|m| m.len()).unwrap_or(0);
    let mut bar = crate::progress::Progress::new(size.div_ceil(1 << 20).max(1), "MB", quiet);
    let started = std::time::Instant::now();
    let mut written = Vec::new();
    let mut csv_error = None;
    let mut index = 0;
    let report = validate_log(
        &args.log,
        &predictor,
        Settings { horizon_s: args.horizon },
        &mut |e| {
            index += 1;
            if let (Some(dir), None) = (&args.out, &csv_error) {
                match write_episode(dir, index, e, args.horizon, renderer.as_mut().map(|r| (r, &cfg))) {
                    Ok(p) => written.extend(p),
                    Err(err) => csv_error = Some(err),
                }
            }
        },
        &mut |done, _| bar.set(done >> 20, ""),
    )
    .with_context(|| format!("cannot validate {}", args.log.display()))?;
    bar.finish("validated");
    if let Some(e) = csv_error {
        return Err(e);
    }
    let seconds = started.elapsed().as_secs_f64();
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(&report, seconds))?);
        return Ok(());
    }
    println!(
        "{:>4} {:>16} {:<14} {:<20} {:<20} {:>5} {:>9} {:>19}",
        "#", "task", "label", "predicted", "recorded", "agree", "tcp rms", "clearance pred/rec"
    );
    for (i, e) in report.episodes.iter().enumerate() {
        let label: String = e.label.chars().take(14).collect();
        match &e.predicted {
            Ok(p) => println!(
                "{:>4} {:>16} {label:<14} {:<20} {:<20} {:>5} {:>6.1} mm {:>9.3}/{:.3} m",
                i + 1,
                e.task_id,
                describe(p),
                describe(&e.actual),
                if e.agree == Some(true) { "yes" } else { "NO" },
                e.tcp_rms_error_m.unwrap_or(f64::NAN) * 1e3,
                p.min_clearance_m,
                e.actual.min_clearance_m,
            ),
            Err(why) => println!(
                "{:>4} {:>16} {label:<14} {:<20} {:<20} {:>5}   not predicted: {why}",
                i + 1,
                e.task_id,
                "-",
                describe(&e.actual),
                "-"
            ),
        }
    }
    let (matched, total) = report.agreement();
    println!("agreement  {matched}/{total} episodes' verdicts match");
    if report.other_tasks > 0 {
        println!("other      {} holds or stops, not predicted", report.other_tasks);
    }
    if report.foreign_events + report.undecodable > 0 {
        println!("left out   {} events of other channels, {} undecodable", report.foreign_events, report.undecodable);
    }
    if report.damaged_regions > 0 {
        println!(
            "damaged    {} stretches of the log ({} bytes) skipped; every readable event around them was used",
            report.damaged_regions, report.bytes_skipped
        );
    }
    println!(
        "speed      {} episodes in {seconds:.2} s: {:.1} episodes/s, {:.1} MB/s of log",
        report.episodes.len(),
        report.episodes.len() as f64 / seconds.max(1e-9),
        report.log_bytes as f64 / 1e6 / seconds.max(1e-9)
    );
    if let Some(dir) = &args.out {
        println!(
            "wrote      {} files into {} (per episode a figure as SVG and PNG, its data as CSV)",
            written.len(),
            dir.display()
        );
    }
    Ok(())
}
