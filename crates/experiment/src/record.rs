//! One run of the job, the penalty of the paper, and the per-run CSV.

pub use hrc_decision::Mode;

/// The name of a mode in tables and files.
pub fn mode_name(mode: Mode) -> &'static str {
    match mode {
        Mode::OneWay => "one-way",
        Mode::Bidirectional => "bidirectional",
    }
}

/// What one run of the job gave.
#[derive(Debug, Clone, PartialEq)]
pub struct RunRecord {
    /// The participant's seed.
    pub seed: u64,
    /// The mode.
    pub mode: Mode,
    /// Measured job time, s (simulated).
    pub measured_s: f64,
    /// Tasks of the job.
    pub tasks: u32,
    /// Tasks completed.
    pub tasks_completed: u32,
    /// Duration of each task that completed, by task index, s (`None`: not completed).
    pub task_times_s: Vec<Option<f64>>,
    /// Penalty charged, s (`κ t_m` per failed task).
    pub penalty_s: f64,
    /// Relaxations the operator accepted.
    pub relaxations_accepted: u32,
    /// Smallest arm–obstacle distance, m.
    pub min_clearance_m: f64,
    /// Time spent in the spoken dialog (robot and operator speaking), s.
    pub dialog_s: f64,
}

impl RunRecord {
    /// The job time with the penalty, s (what the analysis compares).
    pub fn job_time_s(&self) -> f64 {
        self.measured_s + self.penalty_s
    }
}

/// An error in the experiment's input, naming the problem.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum ExperimentError {
    /// The penalty coefficient κ is negative, NaN or infinite.
    #[error("the penalty coefficient κ must be a number ≥ 0, got {kappa}")]
    Kappa {
        /// The coefficient given.
        kappa: f64,
    },
    /// A task no run completed, so its mean time `t_m` (and its penalty) is unknown.
    #[error("task {task} was completed by no run, so its mean time t_m is unknown")]
    NoCompletedRun {
        /// The task, counted from 1.
        task: usize,
    },
    /// A mode has fewer than 2 runs for Table I.
    #[error("the {} group has {runs} run(s); the analysis needs at least 2 per group", mode_name(*.mode))]
    TooFewRuns {
        /// The mode.
        mode: Mode,
        /// Its runs.
        runs: usize,
    },
    /// The analysis of variance refused the groups.
    #[error("{0}")]
    Stats(#[from] hrc_stats::StatsError),
}

/// Charges `P = κ t_m` for every task a run did not complete, `t_m` being the mean time
/// of that task over the runs (of either mode) that completed it. Returns the t_m used
/// per task (`None`: no run completed it, so no penalty can be computed for it).
pub fn apply_penalties(runs: &mut [RunRecord], kappa: f64) -> Result<Vec<Option<f64>>, ExperimentError> {
    if !(kappa.is_finite() && kappa >= 0.0) {
        return Err(ExperimentError::Kappa { kappa });
    }
    let tasks = runs.iter().map(|r| r.task_times_s.len()).max().unwrap_or(0);
    let mut means = Vec::with_capacity(tasks);
    for k in 0..tasks {
        let done: Vec<f64> = runs.iter().filter_map(|r| r.task_times_s.get(k).copied().flatten()).collect();
        means.push((!done.is_empty()).then(|| done.iter().sum::<f64>() / done.len() as f64));
    }
    for r in runs.iter_mut() {
        r.penalty_s = 0.0;
        for k in 0..r.tasks as usize {
            if r.task_times_s.get(k).copied().flatten().is_none() {
                let t_m = means.get(k).copied().flatten().ok_or(ExperimentError::NoCompletedRun { task: k + 1 })?;
                r.penalty_s += kappa * t_m;
            }
        }
    }
    Ok(means)
}

/// The per-run CSV (header row, one row per run).
pub fn records_to_csv(runs: &[RunRecord]) -> String {
    let mut s = String::from(
        "seed,mode,job_time_s,measured_s,penalty_s,tasks,tasks_completed,relaxations_accepted,min_clearance_m,dialog_s\n",
    );
    for r in runs {
        s.push_str(&format!(
            "{},{},{:.3},{:.3},{:.3},{},{},{},{:.4},{:.3}\n",
            r.seed,
            mode_name(r.mode),
            r.job_time_s(),
            r.measured_s,
            r.penalty_s,
            r.tasks,
            r.tasks_completed,
            r.relaxations_accepted,
            r.min_clearance_m,
            r.dialog_s
        ));
    }
    s
}

/// Table I: the two groups' job times and the single-factor ANOVA at `alpha`.
pub fn table_one(runs: &[RunRecord], alpha: f64) -> Result<hrc_stats::Anova, ExperimentError> {
    let mut groups = Vec::new();
    for mode in [Mode::OneWay, Mode::Bidirectional] {
        let times: Vec<f64> = runs.iter().filter(|r| r.mode == mode).map(RunRecord::job_time_s).collect();
        if times.len() < 2 {
            return Err(ExperimentError::TooFewRuns { mode, runs: times.len() });
        }
        groups.push(hrc_stats::GroupSummary::from_samples(mode_name(mode), &times)?);
    }
    Ok(hrc_stats::anova(&groups, alpha)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(seed: u64, mode: Mode, t: f64) -> RunRecord {
        RunRecord {
            seed,
            mode,
            measured_s: t,
            tasks: 1,
            tasks_completed: 1,
            task_times_s: vec![Some(t)],
            penalty_s: 0.0,
            relaxations_accepted: 0,
            min_clearance_m: 0.1,
            dialog_s: 0.0,
        }
    }

    #[test]
    fn a_refused_analysis_keeps_the_stats_error_as_its_source() {
        // Equal job times within a group: the F test refuses zero variance.
        let runs = [
            run(1, Mode::OneWay, 10.0),
            run(2, Mode::OneWay, 10.0),
            run(3, Mode::Bidirectional, 11.0),
            run(4, Mode::Bidirectional, 12.0),
        ];
        let e = table_one(&runs, 0.05).expect_err("zero variance");
        assert_eq!(e, ExperimentError::Stats(hrc_stats::StatsError::ZeroVariance { group: "one-way".into() }));
        let source = std::error::Error::source(&e).expect("the stats error is the source");
        assert!(source.to_string().contains("\"one-way\" has zero variance"), "{source}");
        assert_eq!(e.to_string(), source.to_string());
    }

    #[test]
    fn refusals_carry_their_data() {
        let mut runs = [run(1, Mode::OneWay, 10.0)];
        assert!(apply_penalties(&mut runs, f64::NAN).unwrap_err().to_string().contains("κ must be a number ≥ 0"));
        assert!(matches!(apply_penalties(&mut runs, -1.0), Err(ExperimentError::Kappa { kappa }) if kappa == -1.0));
        runs[0].tasks = 2;
        assert_eq!(apply_penalties(&mut runs, 1.0), Err(ExperimentError::NoCompletedRun { task: 2 }));
        assert_eq!(table_one(&runs, 0.05).unwrap_err(), ExperimentError::TooFewRuns { mode: Mode::OneWay, runs: 1 });
    }
}
