//! Job scenarios (`scenarios/*job*.toml`): the pick-and-place job of the decision layer,
//! where the tracked bodies start, and scene changes during the job (the operator puts
//! the TurtleBot in the task area).
//!
//! ```toml
//! name = "paper job"
//! mode = "bidirectional"            # or "one-way"; `hrc up --mode` overrides
//! [prediction]
//! horizon_s = 5.0
//! max_alternatives = 4
//! [[tasks]]
//! name = "part 1"
//! pick_site = "pick"                # sites of the scene, or pick_m / place_m = [x, y, z]
//! place_site = "place_1"
//! [[bodies]]
//! name = "turtlebot"
//! position_m = [-1.05, 0.55, 0.096]
//! [[placements]]
//! when_task_starts = 2              # 1-based task number
//! delay_s = 1.5                     # simulated seconds after that (default 0)
//! body = "turtlebot"
//! position_m = [-0.55, 0.22, 0.096]
//! ```

use serde::Deserialize;

use hrc_sim::{ScenePlacement, ScenePlan};
use hrc_twin::predictor::Predictor;
use hrc_twin::scenario::{BodySection, ScenarioError};

/// A parsed job scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobScenario {
    /// Short name (spoken: "Starting {name}").
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// `"bidirectional"` or `"one-way"`.
    pub mode: String,
    /// Prediction settings of every check.
    pub prediction: JobPrediction,
    /// The tasks, in order.
    pub tasks: Vec<JobTaskSection>,
    /// Where the tracked bodies are at the start.
    pub bodies: Vec<BodySection>,
    /// Scene changes during the job.
    #[serde(default)]
    pub placements: Vec<Placement>,
}

/// `[prediction]` of a job.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobPrediction {
    /// Simulated window of a check, s.
    pub horizon_s: f64,
    /// Alternatives searched per check.
    pub max_alternatives: usize,
}

/// `[[tasks]]`: a pick and a place.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JobTaskSection {
    /// Spoken name ("part 1").
    pub name: String,
    /// Pick location: a site of the scene...
    #[serde(default)]
    pub pick_site: Option<String>,
    /// ... or a position, world frame, m.
    #[serde(default)]
    pub pick_m: Option<[f64; 3]>,
    /// Place location: a site ...
    #[serde(default)]
    pub place_site: Option<String>,
    /// ... or a position, world frame, m.
    #[serde(default)]
    pub place_m: Option<[f64; 3]>,
}

/// `[[placements]]`: a body moves when a task starts.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// The task (1-based) whose start triggers it.
    pub when_task_starts: usize,
    /// Simulated seconds after the trigger (default 0).
    #[serde(default)]
    pub delay_s: f64,
    /// The mocap body.
    pub body: String,
    /// Its new position, world frame, m.
    pub position_m: [f64; 3],
}

/// The decision layer's mode named in a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScenarioMode {
    /// `"one-way"`.
    OneWay,
    /// `"bidirectional"`.
    Bidirectional,
}

impl JobScenario {
    /// Parses and checks a job scenario; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<JobScenario, ScenarioError> {
        let err = |message: String| ScenarioError { origin: origin.to_owned(), message };
        let s: JobScenario = toml::from_str(text).map_err(|e| {
            err(hrc_config::FileKind::mismatch(text, hrc_config::FileKind::JobScenario)
                .unwrap_or_else(|| e.to_string()))
        })?;
        s.mode().map_err(err)?;
        if s.tasks.is_empty() {
            return Err(err("the job has no tasks".into()));
        }
        if !(s.prediction.horizon_s.is_finite() && s.prediction.horizon_s > 0.0) {
            return Err(err(format!("prediction.horizon_s must be positive, got {}", s.prediction.horizon_s)));
        }
        for p in &s.placements {
            if p.when_task_starts == 0 || p.when_task_starts > s.tasks.len() {
                return Err(err(format!(
                    "placement of {:?}: when_task_starts = {} is not a task number (1..={})",
                    p.body,
                    p.when_task_starts,
                    s.tasks.len()
                )));
            }
            if !(p.delay_s.is_finite() && p.delay_s >= 0.0) {
                return Err(err(format!("placement of {:?}: delay_s must be >= 0, got {}", p.body, p.delay_s)));
            }
            if !p.position_m.iter().all(|v| v.is_finite()) {
                return Err(err(format!("placement of {:?}: the position is not finite", p.body)));
            }
        }
        Ok(s)
    }

    /// The mode.
    pub fn mode(&self) -> Result<ScenarioMode, String> {
        match self.mode.as_str() {
            "bidirectional" => Ok(ScenarioMode::Bidirectional),
            "one-way" => Ok(ScenarioMode::OneWay),
            m => Err(format!("mode {m:?} is neither \"bidirectional\" nor \"one-way\"")),
        }
    }

    /// The scene changes of a run: the scenario's placements, each `delay_s` after its
    /// trigger (or `delay_override_s`, a participant's) and moved by `offset_m` in x and y.
    pub fn scene_plan(&self, delay_override_s: Option<f64>, offset_m: [f64; 2]) -> ScenePlan {
        ScenePlan::new(
            self.placements
                .iter()
                .map(|p| ScenePlacement {
                    when_task_starts: p.when_task_starts.saturating_sub(1),
                    delay_s: delay_override_s.unwrap_or(p.delay_s),
                    body: p.body.clone(),
                    position_m: [p.position_m[0] + offset_m[0], p.position_m[1] + offset_m[1], p.position_m[2]],
                    quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
                })
                .collect(),
        )
    }

    /// The job with every site resolved in `predictor`'s scene.
    pub fn job(&self, predictor: &Predictor) -> Result<hrc_decision::Job, ScenarioError> {
        let err = |message: String| ScenarioError { origin: self.name.clone(), message };
        let place = |what: &str, task: &str, site: &Option<String>, m: Option<[f64; 3]>| match (site, m) {
            (Some(s), None) => {
                predictor.site_position(s).ok_or_else(|| err(format!("task {task:?}: the scene has no site {s:?}")))
            }
            (None, Some(m)) => Ok(m),
            _ => Err(err(format!("task {task:?}: give exactly one of {what}_site and {what}_m"))),
        };
        let mut tasks = Vec::with_capacity(self.tasks.len());
        for t in &self.tasks {
            let pick = place("pick", &t.name, &t.pick_site, t.pick_m)?;
            let place_at = place("place", &t.name, &t.place_site, t.place_m)?;
            let where_ = t.place_site.as_deref().map(|s| s.replace('_', " ")).unwrap_or_else(|| "its place".into());
            tasks.push(hrc_decision::JobTask {
                name: t.name.clone(),
                steps: vec![
                    hrc_decision::Step { label: format!("pick {}", t.name), goal_world_m: pick },
                    hrc_decision::Step { label: format!("place {} at {where_}", t.name), goal_world_m: place_at },
                ],
            });
        }
        let job = hrc_decision::Job { name: self.name.clone(), tasks };
        job.validate().map_err(|e| err(e.to_string()))?;
        Ok(job)
    }
}
