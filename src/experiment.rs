//! `hrc experiment`: the paper's comparative experiment in the twin — the job once per
//! participant and mode on simulated time through the whole cell, the one-way penalty,
//! Table I, the per-run CSV and the Fig. 4 chart.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, bail};
use hrc_cell::experiment::{Participant, RunOutcome, WORDS_PER_S, run_once};
use hrc_decision::Mode;
use hrc_experiment::chart::Chart;
use hrc_experiment::record::table_one;
use hrc_experiment::{RunRecord, apply_penalties, mode_name, records_to_csv};
use hrc_twin::Scene;

use crate::nodes::{load_config, load_job_scenario};
use crate::progress::Progress;

#[derive(Debug, clap::Args)]
pub struct ExperimentArgs {
    /// Participants (each runs the job once per mode).
    #[arg(long, default_value_t = 12)]
    participants: u32,
    /// Seed of the first participant; participant i uses seed + i.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Penalty coefficient κ of P = κ t_m per failed task.
    #[arg(long, default_value_t = 1.5, allow_hyphen_values = true)]
    kappa: f64,
    /// Significance level of F crit.
    #[arg(long, default_value_t = 0.05)]
    alpha: f64,
    /// Job scenario (default: the embedded scenarios/paper_job.toml).
    #[arg(long, value_name = "FILE")]
    scenario: Option<PathBuf>,
    /// Give a run up after this much simulated time, s.
    #[arg(long, default_value_t = 300.0, allow_hyphen_values = true)]
    timeout: f64,
    /// Write runs.csv, fig4.svg, fig4.png and dialogs/ (one transcript per run) here.
    #[arg(long, value_name = "DIR", default_value = "experiment-out")]
    out: PathBuf,
    /// Print the results as JSON instead of the report.
    #[arg(long)]
    json: bool,
}

fn record(seed: u64, mode: Mode, o: &RunOutcome) -> RunRecord {
    RunRecord {
        seed,
        mode,
        measured_s: o.job_s,
        tasks: o.task_times_s.len() as u32,
        tasks_completed: o.task_times_s.iter().filter(|t| t.is_some()).count() as u32,
        task_times_s: o.task_times_s.clone(),
        penalty_s: 0.0,
        relaxations_accepted: o.relaxations_accepted,
        min_clearance_m: o.min_clearance_m,
        dialog_s: o.dialog_s,
    }
}

pub fn run(args: &ExperimentArgs, quiet: bool) -> anyhow::Result<()> {
    if args.participants < 2 {
        bail!("--participants must be at least 2: each group needs 2 runs for a variance (got {})", args.participants);
    }
    if !(args.kappa.is_finite() && args.kappa >= 0.0) {
        bail!("--kappa must be a number ≥ 0, got {}", args.kappa);
    }
    if !(args.timeout.is_finite() && args.timeout > 0.0) {
        bail!("--timeout must be a positive number of seconds");
    }
    let scenario = load_job_scenario(args.scenario.as_ref())?;
    let cfg = load_config(None)?;
    let scene = Scene::Shipped;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let dialogs = args.out.join("dialogs");
    std::fs::create_dir_all(&dialogs).with_context(|| format!("creating {}", dialogs.display()))?;
    let started = Instant::now();
    let total = args.participants as usize * 2;
    let mut runs = Vec::with_capacity(total);
    let mut progress = Progress::new(total as u64, "runs", quiet);
    for i in 0..args.participants {
        let seed = args.seed + u64::from(i);
        let p = Participant::from_seed(seed);
        for mode in [Mode::OneWay, Mode::Bidirectional] {
            progress.set(runs.len() as u64, &format!("participant {} {}", i + 1, mode_name(mode)));
            let o = run_once(&scenario, mode, &p, &cfg, &scene, args.timeout)
                .with_context(|| format!("participant {} (seed {seed})", i + 1))?;
            runs.push(record(seed, mode, &o));
            let mut text = String::new();
            for (t, who, words) in &o.transcript {
                text.push_str(&format!("{t:8.2}  {who:8}  {words}\n"));
            }
            let name = format!("dialog-{seed}-{}.txt", mode_name(mode));
            std::fs::write(dialogs.join(&name), text).with_context(|| format!("writing {name}"))?;
        }
    }
    progress.finish("");
    let t_m = apply_penalties(&mut runs, args.kappa)?;
    let table = table_one(&runs, args.alpha)?;
    let csv = records_to_csv(&runs);
    std::fs::write(args.out.join("runs.csv"), &csv)?;
    let by = |m: Mode| runs.iter().filter(|r| r.mode == m).map(RunRecord::job_time_s).collect::<Vec<_>>();
    let chart = Chart {
        title: format!(
            "job time per participant (seeds {}..{})",
            args.seed,
            args.seed + u64::from(args.participants) - 1
        ),
        one_way_s: by(Mode::OneWay),
        bidirectional_s: by(Mode::Bidirectional),
    };
    std::fs::write(args.out.join("fig4.svg"), chart.svg())?;
    std::fs::write(args.out.join("fig4.png"), chart.png()?)?;
    let wall_s = started.elapsed().as_secs_f64();
    if args.json {
        let v = serde_json::json!({
            "seed": args.seed, "participants": args.participants, "kappa": args.kappa,
            "mean_task_time_s": t_m,
            "anova": crate::anova::json(&table),
            "runs": runs.iter().map(|r| serde_json::json!({
                "seed": r.seed, "mode": mode_name(r.mode), "job_time_s": r.job_time_s(), "measured_s": r.measured_s,
                "penalty_s": r.penalty_s, "tasks": r.tasks, "tasks_completed": r.tasks_completed,
                "relaxations_accepted": r.relaxations_accepted, "min_clearance_m": r.min_clearance_m, "dialog_s": r.dialog_s,
            })).collect::<Vec<_>>(),
            "wall_time_s": wall_s,
        });
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "The paper's experiment in the twin: {} participants (seeds {}..{}), both modes, κ = {}.\n",
        args.participants,
        args.seed,
        args.seed + u64::from(args.participants) - 1,
        args.kappa
    );
    print!("{}", crate::anova::table(&table));
    let failed: u32 = runs.iter().map(|r| r.tasks - r.tasks_completed).sum();
    let accepted: u32 = runs.iter().map(|r| r.relaxations_accepted).sum();
    let min_clear = runs.iter().map(|r| r.min_clearance_m).fold(f64::INFINITY, f64::min);
    println!(
        "\nruns: {} in {:.1} s wall; {} failed task(s) charged, {} relaxation(s) accepted; smallest clearance {:.3} m",
        runs.len(),
        wall_s,
        failed,
        accepted,
        min_clear
    );
    println!(
        "mean task times t_m, s: {}",
        t_m.iter().map(|t| t.map_or("-".into(), |v| format!("{v:.2}"))).collect::<Vec<_>>().join(", ")
    );
    println!("paper (12 participants): one-way mean 114.9 s, bidirectional 95.75 s, F = 15.073, p = 0.00080");
    println!(
        "\nModel: times are simulated; speech takes words / {WORDS_PER_S} s (robot and operator); the operator reacts \
         0.6-1.6 s after the robot stops speaking, gives a silent stopped robot up after 4-10 s (\"skip this task\") and a task the robot \
         refused after 1-3 continues, and accepts every proposal; the TurtleBot is put 0.5-3 s after part 2 starts, within 3 cm of the scenario's place; \
         the plant has 0-4 ms latency, mass x0.95-1.05 and damping x0.8-1.2 against the twin, and its joint servo holds a commanded velocity under load (integral action); a check costs no simulated \
         time. Every value comes from the runs just made; a seed reproduces its run exactly."
    );
    println!("files: {} (runs.csv, fig4.svg, fig4.png, dialogs/)", args.out.display());
    Ok(())
}
