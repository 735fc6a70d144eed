//! Scenario files (`scenarios/*.toml`): a start state of the cell, the tracked bodies and
//! a task to predict.
//!
//! ```toml
//! name = "free path"
//! [start]                      # optional; default the home configuration at rest
//! q_rad = [0.0, -1.9, 1.9, -1.5708, -1.5708, 0.0]
//! [task]
//! goal_site = "place_1"        # a site of the scene, or goal_m = [x, y, z]
//! tolerance_m = 0.01
//! speed_scale = 1.0
//! [prediction]
//! horizon_s = 5.0
//! allow_relaxation = true
//! max_alternatives = 4
//! [[bodies]]
//! name = "turtlebot"
//! position_m = [-1.05, 0.55, 0.096]
//! velocity_mps = [0.0, 0.0, 0.0] # optional
//! ```
//!
//! Unknown fields are refused; the bodies must be mocap bodies of the scene and every
//! body the configuration tracks must be given.

use serde::Deserialize;

use crate::predictor::{BodyState, PredictionSpec, Predictor, Snapshot};

/// A parsed scenario.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// What it shows.
    #[serde(default)]
    pub description: String,
    /// Overrides `cbf.object_capsules` of the cell configuration (`"all"` or `"tool"`).
    #[serde(default)]
    pub object_capsules: Option<hrc_config::config::GuardSection>,
    /// Start state.
    #[serde(default)]
    pub start: Option<StartSection>,
    /// The task.
    pub task: TaskSection,
    /// Prediction settings.
    pub prediction: PredictionSection,
    /// Tracked bodies.
    pub bodies: Vec<BodySection>,
}

/// `[start]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSection {
    /// Joint positions, rad.
    pub q_rad: [f64; 6],
    /// Joint velocities, rad/s.
    #[serde(default)]
    pub qd_radps: [f64; 6],
}

/// `[task]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSection {
    /// A site of the scene to reach.
    #[serde(default)]
    pub goal_site: Option<String>,
    /// Or a position, world frame, m.
    #[serde(default)]
    pub goal_m: Option<[f64; 3]>,
    /// Reached within this distance, m.
    pub tolerance_m: f64,
    /// Joint speed scale.
    pub speed_scale: f64,
    /// Clearance per object by body name (default: the configured value).
    #[serde(default)]
    pub clearance_m: std::collections::BTreeMap<String, f64>,
}

/// `[prediction]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PredictionSection {
    /// Simulated window, s.
    pub horizon_s: f64,
    /// Search alternatives when infeasible.
    pub allow_relaxation: bool,
    /// At most this many alternatives.
    pub max_alternatives: usize,
}

/// `[[bodies]]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodySection {
    /// Rigid body name.
    pub name: String,
    /// Position, world frame, m.
    pub position_m: [f64; 3],
    /// Orientation w x y z (default identity).
    #[serde(default = "identity")]
    pub quaternion_wxyz: [f64; 4],
    /// Velocity, m/s (default at rest).
    #[serde(default)]
    pub velocity_mps: [f64; 3],
}

fn identity() -> [f64; 4] {
    [1.0, 0.0, 0.0, 0.0]
}

/// A scenario that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScenarioError {
    /// The file.
    pub origin: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.origin, self.message)
    }
}

impl std::error::Error for ScenarioError {}

impl Scenario {
    /// The cell configuration with this scenario's overrides applied.
    pub fn apply_overrides(&self, cfg: &mut hrc_config::CellConfig) {
        if let Some(g) = self.object_capsules {
            cfg.cbf.object_capsules = g;
        }
    }

    /// Parses a scenario; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        toml::from_str(text).map_err(|e| ScenarioError {
            origin: origin.to_owned(),
            message: hrc_config::FileKind::mismatch(text, hrc_config::FileKind::PredictionScenario)
                .unwrap_or_else(|| e.to_string()),
        })
    }

    /// The snapshot and the prediction spec for `predictor`'s scene and configuration.
    pub fn to_request(
        &self,
        predictor: &Predictor,
        home_q_rad: [f64; 6],
    ) -> Result<(Snapshot, PredictionSpec), ScenarioError> {
        let err = |message: String| ScenarioError { origin: self.name.clone(), message };
        let goal = match (&self.task.goal_site, self.task.goal_m) {
            (Some(site), None) => {
                predictor.site_position(site).ok_or_else(|| err(format!("the scene has no site {site:?}")))?
            }
            (None, Some(g)) => g,
            _ => return Err(err("give exactly one of task.goal_site and task.goal_m".into())),
        };
        let cfg = predictor.config();
        for name in self.task.clearance_m.keys() {
            if !cfg.obstacles.iter().any(|o| &o.body == name) {
                return Err(err(format!("task.clearance_m names {name:?}, which is not a configured object")));
            }
        }
        let clearance_m = cfg
            .obstacles
            .iter()
            .map(|o| self.task.clearance_m.get(&o.body).copied().unwrap_or(o.clearance_m))
            .collect();
        let (q_rad, qd_radps) = self.start.as_ref().map_or((home_q_rad, [0.0; 6]), |s| (s.q_rad, s.qd_radps));
        let snapshot = Snapshot {
            q_rad,
            qd_radps,
            bodies: self
                .bodies
                .iter()
                .map(|b| BodyState {
                    name: b.name.clone(),
                    position_m: b.position_m,
                    quaternion_wxyz: b.quaternion_wxyz,
                    velocity_mps: b.velocity_mps,
                })
                .collect(),
        };
        let spec = PredictionSpec {
            goal_m: goal,
            tolerance_m: self.task.tolerance_m,
            speed_scale: self.task.speed_scale,
            clearance_m,
            horizon_s: self.prediction.horizon_s,
            allow_relaxation: self.prediction.allow_relaxation,
            max_alternatives: self.prediction.max_alternatives,
        };
        Ok((snapshot, spec))
    }
}
