//! `hrc predict --scenario FILE [--json]`: the prediction module offline, from a scenario
//! file: the verdict, its reason, and verified alternatives.

use std::path::PathBuf;

use hrc_cell::nodes::{NodeReport, Twin};
use hrc_config::{Clock, HOME_Q_RAD, ur10e_model};
use hrc_twin::Scene;
use hrc_twin::predictor::{PhaseWork, Prediction, Predictor, Reason, Work};
use hrc_twin::scenario::Scenario;
use serde_json::json;

use crate::bus::{Global, run_alone};
use crate::nodes::{SolverArg, load_config, load_dynamics};

#[derive(Debug, clap::Args)]
pub struct PredictArgs {
    /// Scenario file, or the name of a shipped one: paper_turtlebot_blocks_place,
    /// free_path, moving_obstacle, link_only_collision (built into hrc; see scenarios/).
    #[arg(long, value_name = "FILE|NAME")]
    scenario: PathBuf,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
    /// Worker threads for the candidates.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// QP solver of the rollouts.
    #[arg(long, value_enum, default_value_t = SolverArg::ActiveSet)]
    solver: SolverArg,
    /// Cell configuration (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The twin's model of the robot fitted to a log (`hrc calibrate --out FILE`;
    /// default: the scene's nominal model).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
    /// Also write pictures of the prediction into DIR (created if missing), 1280×720 PNG
    /// rendered headless by MuJoCo: start.png, nominal.png, alternative-N.png and
    /// overview.png (every path, with a legend). Needs an EGL driver (Mesa's will do).
    #[arg(long, value_name = "DIR")]
    render: Option<PathBuf>,
    /// The scene's camera the pictures are taken from.
    #[arg(long, value_name = "NAME", default_value = hrc_twin::render::DEFAULT_CAMERA, requires = "render")]
    camera: String,
}

fn reason_name(r: Reason) -> &'static str {
    match r {
        Reason::None => "none",
        Reason::NotConverged => "task_not_converged",
        Reason::LimitViolated => "limit_violated",
        Reason::Contact => "contact",
        Reason::QpInfeasible => "qp_infeasible",
    }
}

/// The JSON form of a prediction (`d_min_m` is the clearance to the first relaxable object).
pub fn to_json(p: &Prediction, relaxable: usize) -> serde_json::Value {
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let num = |v: f64| if v.is_finite() { json!(v) } else { serde_json::Value::Null };
    json!({
        "feasible": p.feasible,
        "reason": reason_name(p.reason),
        "reason_text": p.reason_text,
        "time_to_goal_s": p.rollout.time_to_goal_s,
        "final_error_m": num(p.rollout.final_error_m),
        "min_clearance_m": num(min(&p.rollout.min_distance_m)),
        "min_operator_distance_m": num(p.rollout.min_operator_distance_m),
        "contacts": p.rollout.contacts.iter().map(|(a, o, t)| json!({"robot": a, "other": o, "time_s": t})).collect::<Vec<_>>(),
        "alternatives": p.alternatives.iter().map(|a| json!({
            "relaxations": { "d_min_m": a.clearance_m.get(relaxable).copied(), "speed_scale": a.speed_scale },
            "feasible": a.feasible,
            "time_to_goal_s": a.rollout.time_to_goal_s,
            "min_clearance_m": num(min(&a.rollout.min_distance_m)),
            "explanation": a.explanation,
        })).collect::<Vec<_>>(),
        "candidates_tried": p.candidates_tried,
        "wall_time_ms": p.wall_time_ms,
        "work": work_json(&p.work),
    })
}

/// The phase breakdown: each phase's rollouts, control periods and busy time.
fn work_json(w: &Work) -> serde_json::Value {
    let phase = |p: &PhaseWork| json!({"rollouts": p.rollouts, "periods": p.periods, "physics_steps": p.physics_steps, "busy_ms": p.busy_ms});
    json!({
        "nominal": phase(&w.nominal),
        "relaxed_search": phase(&w.relaxed_search),
        "verification": phase(&w.verification),
        "cancelled": phase(&w.cancelled),
        "periods": w.periods(),
        "physics_steps": w.physics_steps(),
        "physics_steps_per_period": w.physics_steps_per_period,
        "threads": w.threads,
    })
}

pub fn run(args: &PredictArgs) -> anyhow::Result<()> {
    let (text, origin) = crate::shipped::read_scenario(&args.scenario)?;
    let scenario = Scenario::from_toml(&text, &origin)?;
    let mut cfg = load_config(args.config.as_ref())?;
    scenario.apply_overrides(&mut cfg);
    let solver = args.solver.choice();
    let relaxable = cfg.obstacles.iter().position(|o| o.relaxable).unwrap_or(0);
    let dynamics = load_dynamics(args.calibration.as_ref())?;
    let predictor = Predictor::with_dynamics(&Scene::Shipped, cfg, ur10e_model()?, args.threads, solver, dynamics)?;
    let (snapshot, spec) = scenario.to_request(&predictor, HOME_Q_RAD)?;
    let p = predictor.predict(&snapshot, &spec)?;
    // The answer is printed whether or not the pictures can be made.
    print_prediction(args, &scenario, &spec, &p, relaxable)?;
    if let Some(dir) = &args.render {
        render(dir, &args.camera, &predictor, &snapshot, &spec, &p, args.json)?;
    }
    Ok(())
}

/// Renders the views of `p` into `dir` as PNG; what was written goes to standard error.
fn render(
    dir: &std::path::Path,
    camera: &str,
    predictor: &Predictor,
    snapshot: &hrc_twin::predictor::Snapshot,
    spec: &hrc_twin::predictor::PredictionSpec,
    p: &Prediction,
    quiet: bool,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    let started = std::time::Instant::now();
    let mut r = hrc_twin::render::CellRenderer::new(&Scene::Shipped, Some(camera)).context("cannot render")?;
    let views = hrc_twin::render::prediction_views(&mut r, predictor, snapshot, spec, p).context("cannot render")?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    for v in &views {
        let png = hrc_plot::encode_rgb(v.picture.width as u32, v.picture.height as u32, &v.picture.rgb)?;
        let path = dir.join(format!("{}.png", v.name));
        std::fs::write(&path, png).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let (frames, chosen) =
        hrc_twin::render::animation(&mut r, predictor, snapshot, spec, p).context("cannot render")?;
    let rgb: Vec<&[u8]> = frames.iter().map(|f| f.rgb.as_slice()).collect();
    let (w, h) = (hrc_twin::render::WIDTH as u32, hrc_twin::render::HEIGHT as u32);
    let frame_ms = (hrc_twin::render::FRAME_S * 1e3).round() as u16;
    let path = dir.join("animation.png");
    std::fs::write(&path, hrc_plot::encode_rgb_animation(w, h, &rgb, frame_ms)?)
        .with_context(|| format!("cannot write {}", path.display()))?;
    if !quiet {
        eprintln!(
            "rendered   {} pictures and an animation of {chosen} ({} frames) into {} in {:.1} s",
            views.len(),
            frames.len(),
            dir.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

fn print_prediction(
    args: &PredictArgs,
    scenario: &Scenario,
    spec: &hrc_twin::predictor::PredictionSpec,
    p: &Prediction,
    relaxable: usize,
) -> anyhow::Result<()> {
    if args.json {
        println!("{}", serde_json::to_string_pretty(&to_json(p, relaxable))?);
        return Ok(());
    }
    println!("scenario   {}", scenario.name);
    if p.feasible {
        println!("verdict    feasible: reaches the goal in {:.2} s", p.rollout.time_to_goal_s.unwrap_or(f64::NAN));
    } else {
        println!("verdict    infeasible ({}): {}", reason_name(p.reason), p.reason_text);
    }
    let min = p.rollout.min_distance_m.iter().copied().fold(f64::INFINITY, f64::min);
    println!("clearance  {min:.3} m to objects, {:.3} m to the operator", p.rollout.min_operator_distance_m);
    for (i, a) in p.alternatives.iter().enumerate() {
        println!("option {}   {}", i + 1, a.explanation);
    }
    if !p.feasible && p.alternatives.is_empty() && spec.allow_relaxation {
        println!("options    none of {} verified", p.candidates_tried);
    }
    println!("time       {:.1} ms ({} threads)", p.wall_time_ms, args.threads);
    for (name, phase) in ["nominal", "relaxed search", "verification", "cancelled"].iter().zip(p.work.phases()) {
        if phase.rollouts > 0 {
            println!(
                "  {name:<15} {:>6.1} ms busy, {} rollouts, {} periods, {} MuJoCo steps",
                phase.busy_ms, phase.rollouts, phase.periods, phase.physics_steps
            );
        }
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct TwinArgs {
    /// Worker threads for the candidates.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    /// QP solver of the rollouts.
    #[arg(long, value_enum, default_value_t = SolverArg::ActiveSet)]
    solver: SolverArg,
    /// Cell configuration (default: the embedded config/cell.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// The twin's model of the robot fitted to a log (`hrc calibrate --out FILE`;
    /// default: the scene's nominal model).
    #[arg(long, value_name = "FILE")]
    calibration: Option<PathBuf>,
}

pub fn run_twin_node(global: &Global, args: &TwinArgs) -> anyhow::Result<()> {
    let cfg = load_config(args.config.as_ref())?;
    let dynamics = load_dynamics(args.calibration.as_ref())?;
    let predictor =
        Predictor::with_dynamics(&Scene::Shipped, cfg, ur10e_model()?, args.threads, args.solver.choice(), dynamics)?;
    let bus = global.open(None)?;
    eprintln!(
        "twin: answering {} on {} ({} threads, bus {})",
        hrc_msgs::channels::PREDICTION_REQUEST,
        hrc_msgs::channels::PREDICTION_RESULT,
        args.threads,
        bus.url
    );
    if let NodeReport::Twin(stats) = run_alone(&bus, Twin { predictor, clock: Clock::Wall })? {
        eprintln!("twin stopped: {stats:?}");
    }
    Ok(())
}
