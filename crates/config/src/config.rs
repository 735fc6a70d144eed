//! The cell configuration (`config/cell.toml`): CBF gains, limits, watchdog, workspace,
//! operator and obstacles.
//!
//! Every field is required and unknown fields are refused, so a missing or misspelt limit
//! fails at start-up with its name; [`CellConfig::validate`] then checks ranges and names
//! the offending field. Safety limits have no defaults in the code.

use serde::Deserialize;

use hrc_cbf::{CbfParams, Plane, Shape};
use nalgebra::{Point3, UnitQuaternion, Vector3};

/// The configuration shipped for the paper's cell.
pub const DEFAULT_CELL_TOML: &str = include_str!("../../../config/cell.toml");

/// The whole cell configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellConfig {
    /// CBF gains and period.
    pub cbf: CbfSection,
    /// Joint limits beyond the URDF's.
    pub limits: LimitsSection,
    /// Input freshness and task progress.
    pub watchdog: WatchdogSection,
    /// Goal box and half-spaces.
    pub workspace: WorkspaceSection,
    /// The tracked operator.
    pub operator: OperatorSection,
    /// Tracked objects.
    pub obstacles: Vec<ObstacleSection>,
}

/// `[cbf]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
#[allow(missing_docs)]
pub struct CbfSection {
    pub rho_task: f64,
    pub rho_joint: f64,
    pub rho_obstacle: f64,
    pub gamma_task: f64,
    pub gamma_joint: f64,
    pub gamma_obstacle: f64,
    pub gamma_workspace: f64,
    pub slack_weight: f64,
    pub dt_s: f64,
    /// `"all"` capsules keep the object clearances, or only the `"tool"` (the paper).
    pub object_capsules: GuardSection,
}

/// `cbf.object_capsules`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
#[allow(missing_docs)]
pub enum GuardSection {
    All,
    Tool,
}

/// `[limits]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsSection {
    /// Joint acceleration bound, rad/s².
    pub accel_max_radps2: f64,
    /// Smallest speed scale a task may ask for.
    pub speed_scale_min: f64,
}

/// `[watchdog]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WatchdogSection {
    /// State older than this many control periods stops the arm.
    pub state_timeout_periods: u32,
    /// Validity of a command after it is computed, s.
    pub command_validity_s: f64,
    /// Window of the stall detector, s.
    pub stall_time_s: f64,
    /// Progress below which the task counts as stalled over the window, m.
    pub stall_progress_m: f64,
    /// A joint whose measured velocity is further than this outside what the controller
    /// commanded (over the last 20 ms, while it tracks) ...
    pub tracking_error_radps: f64,
    /// ... for this long stops the arm: it does not follow its commands (a forged
    /// command, a failing servo, a blocked joint), s.
    pub tracking_error_time_s: f64,
}

/// `[workspace]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorkspaceSection {
    /// Lower corner of the goal box, world frame, m.
    pub goal_min_m: [f64; 3],
    /// Upper corner of the goal box, world frame, m.
    pub goal_max_m: [f64; 3],
    /// Half-spaces every moving capsule stays in.
    pub planes: Vec<PlaneSection>,
}

/// `[[workspace.planes]]`: `normal · p ≥ offset_m`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneSection {
    /// Normal (normalised on load; must not be zero).
    pub normal: [f64; 3],
    /// Offset, m.
    pub offset_m: f64,
}

/// `[operator]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatorSection {
    /// Mocap rigid-body name.
    pub body: String,
    /// Radius of the sphere around the tracked point, m.
    pub radius_m: f64,
    /// Separation kept between arm and that sphere, m (hard).
    pub separation_m: f64,
    /// Older mocap stops the arm, s.
    pub max_age_s: f64,
    /// Fastest the hand can move, m/s: a pose that jumps faster is not believed.
    pub max_speed_mps: f64,
}

/// Obstacle shape, in the rigid body's frame.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, tag = "type", rename_all = "lowercase")]
#[allow(missing_docs)]
pub enum ShapeSection {
    Sphere { radius_m: f64 },
    Box { half_extents_m: [f64; 3] },
    Cylinder { radius_m: f64, half_height_m: f64 },
}

/// `[[obstacles]]`
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSection {
    /// Mocap rigid-body name.
    pub body: String,
    /// Shape around the body's tracked pose.
    pub shape: ShapeSection,
    /// Nominal clearance, m.
    pub clearance_m: f64,
    /// Floor of any relaxation, m.
    pub min_clearance_m: f64,
    /// Whether the operator may accept a smaller clearance.
    pub relaxable: bool,
    /// Older mocap stops the arm, s.
    pub max_age_s: f64,
    /// Fastest the body can move (carried by a person), m/s: a pose that jumps faster
    /// is not believed.
    pub max_speed_mps: f64,
}

/// A configuration that cannot be used, with the field's path.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ConfigError {
    /// Dotted path of the field (`obstacles[0].clearance_m`), or the file.
    pub field: String,
    /// What is wrong.
    pub message: String,
}

impl std::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

impl std::error::Error for ConfigError {}

pub(crate) fn err(field: impl Into<String>, message: impl Into<String>) -> ConfigError {
    ConfigError { field: field.into(), message: message.into() }
}

/// `v` in `(lo, hi]` (`lo` excluded) or `[lo, hi]` with `closed`.
pub(crate) fn within(field: &str, v: f64, lo: f64, hi: f64, closed: bool, unit: &str) -> Result<(), ConfigError> {
    let ok = v.is_finite() && v <= hi && if closed { v >= lo } else { v > lo };
    if ok {
        Ok(())
    } else {
        let open = if closed { "[" } else { "(" };
        Err(err(field, format!("must be in {open}{lo}, {hi}]{unit}, is {}", readable(v))))
    }
}

/// A value as a reader wants it in an error: plain when it is of an everyday size,
/// in exponent form when it is not (1e308 rather than 309 digits).
fn readable(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-4..1e7).contains(&v.abs()) { format!("{v:e}") } else { format!("{v}") }
}

/// Objects a configuration may name: each adds rows to the 500 Hz QP (up to three per
/// arm capsule) and a variable to the relaxation search, so their number is bounded like
/// every other value, at what the prediction benchmark's growth table covers.
pub const MAX_OBJECTS: usize = 16;

impl CellConfig {
    /// Parses and validates a TOML document; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let cfg: CellConfig = toml::from_str(text).map_err(|e| {
            let why = crate::FileKind::mismatch(text, crate::FileKind::CellConfig).unwrap_or_else(|| e.to_string());
            err(origin, why)
        })?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The shipped configuration of the paper's cell.
    pub fn default_cell() -> Result<Self, ConfigError> {
        Self::from_toml(DEFAULT_CELL_TOML, "config/cell.toml (embedded)")
    }

    /// Checks every range; the error names the first bad field. Every safety value has
    /// a physical range, so that a typo (a validity of an hour, a period of 1e308 s)
    /// stops start-up instead of running.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let c = &self.cbf;
        for (f, v) in [
            ("cbf.rho_task", c.rho_task),
            ("cbf.rho_joint", c.rho_joint),
            ("cbf.rho_obstacle", c.rho_obstacle),
            ("cbf.gamma_task", c.gamma_task),
            ("cbf.gamma_joint", c.gamma_joint),
            ("cbf.gamma_obstacle", c.gamma_obstacle),
            ("cbf.gamma_workspace", c.gamma_workspace),
        ] {
            within(f, v, 0.0, 1e4, false, "")?;
        }
        within("cbf.slack_weight", c.slack_weight, 0.0, 1e9, false, "")?;
        // The UR e-Series runs RTDE at 500 Hz; slower than 50 Hz is no live control.
        within("cbf.dt_s", c.dt_s, 0.0005, 0.02, true, " s")?;
        within("limits.accel_max_radps2", self.limits.accel_max_radps2, 0.0, 100.0, false, " rad/s²")?;
        let s = self.limits.speed_scale_min;
        within("limits.speed_scale_min", s, 0.0, 1.0, false, "")?;
        let w = &self.watchdog;
        // A command outlives a dead controller by its validity: at most 0.1 s.
        within("watchdog.command_validity_s", w.command_validity_s, 0.0, 0.1, false, " s")?;
        if !(1..=50).contains(&w.state_timeout_periods) {
            return Err(err(
                "watchdog.state_timeout_periods",
                format!("must be in [1, 50], is {}", w.state_timeout_periods),
            ));
        }
        let timeout_s = f64::from(w.state_timeout_periods) * c.dt_s;
        if timeout_s > 0.1 {
            return Err(err(
                "watchdog.state_timeout_periods",
                format!(
                    "{} periods of {} s is {timeout_s} s: a state may be at most 0.1 s old",
                    w.state_timeout_periods, c.dt_s
                ),
            ));
        }
        within("watchdog.stall_time_s", w.stall_time_s, 0.0, 10.0, false, " s")?;
        within("watchdog.stall_progress_m", w.stall_progress_m, 0.0, 0.1, true, " m")?;
        within("watchdog.tracking_error_radps", w.tracking_error_radps, 0.0, 2.0, false, " rad/s")?;
        within("watchdog.tracking_error_time_s", w.tracking_error_time_s, 0.0, 0.5, false, " s")?;
        for i in 0..3 {
            let (lo, hi) = (self.workspace.goal_min_m[i], self.workspace.goal_max_m[i]);
            within(&format!("workspace.goal_min_m[{i}]"), lo, -5.0, 5.0, true, " m")?;
            within(&format!("workspace.goal_max_m[{i}]"), hi, -5.0, 5.0, true, " m")?;
            if lo >= hi {
                return Err(err(
                    format!("workspace.goal_min_m[{i}]"),
                    format!("must be below goal_max_m ({lo} vs {hi})"),
                ));
            }
        }
        for (k, p) in self.workspace.planes.iter().enumerate() {
            let n = Vector3::from(p.normal).norm();
            if !(n.is_finite() && n > 1e-9) {
                return Err(err(format!("workspace.planes[{k}].normal"), "must be a non-zero vector"));
            }
            within(&format!("workspace.planes[{k}].offset_m"), p.offset_m, -5.0, 5.0, true, " m")?;
        }
        let o = &self.operator;
        if o.body.is_empty() {
            return Err(err("operator.body", "must name a mocap rigid body"));
        }
        within("operator.radius_m", o.radius_m, 0.0, 1.0, false, " m")?;
        within("operator.separation_m", o.separation_m, 0.0, 2.0, false, " m")?;
        within("operator.max_age_s", o.max_age_s, 0.0, 0.5, false, " s")?;
        within("operator.max_speed_mps", o.max_speed_mps, 0.0, 10.0, false, " m/s")?;
        if self.obstacles.len() > MAX_OBJECTS {
            return Err(err("obstacles", format!("at most {MAX_OBJECTS} objects, has {}", self.obstacles.len())));
        }
        for (k, o) in self.obstacles.iter().enumerate() {
            let f = |name: &str| format!("obstacles[{k}].{name}");
            if o.body.is_empty() || o.body == self.operator.body {
                return Err(err(f("body"), "must name a mocap rigid body other than the operator"));
            }
            if self.obstacles[..k].iter().any(|p| p.body == o.body) {
                return Err(err(f("body"), format!("{} is configured twice", o.body)));
            }
            let size = |name: &str, v: f64| within(&f(name), v, 0.0, 5.0, false, " m");
            match o.shape {
                ShapeSection::Sphere { radius_m } => size("shape.radius_m", radius_m)?,
                ShapeSection::Box { half_extents_m } => {
                    for (i, v) in half_extents_m.iter().enumerate() {
                        size(&format!("shape.half_extents_m[{i}]"), *v)?;
                    }
                }
                ShapeSection::Cylinder { radius_m, half_height_m } => {
                    size("shape.radius_m", radius_m)?;
                    size("shape.half_height_m", half_height_m)?;
                }
            }
            within(&f("clearance_m"), o.clearance_m, 0.0, 2.0, true, " m")?;
            within(&f("min_clearance_m"), o.min_clearance_m, 0.0, 2.0, true, " m")?;
            if o.min_clearance_m > o.clearance_m {
                return Err(err(f("min_clearance_m"), "must not exceed clearance_m"));
            }
            within(&f("max_age_s"), o.max_age_s, 0.0, 0.5, false, " s")?;
            within(&f("max_speed_mps"), o.max_speed_mps, 0.0, 10.0, false, " m/s")?;
        }
        self.cbf_params().validate().map_err(|e| err(format!("cbf.{}", e.field), e.to_string()))?;
        Ok(())
    }

    /// Checks that every body the configuration tracks is one of `scene_bodies` (the
    /// mocap bodies of the scene it runs with); the error names the field.
    pub fn check_bodies(&self, scene_bodies: &[&str]) -> Result<(), ConfigError> {
        let known = || scene_bodies.join(", ");
        let fields = std::iter::once(("operator.body".to_owned(), &self.operator.body))
            .chain(self.obstacles.iter().enumerate().map(|(k, o)| (format!("obstacles[{k}].body"), &o.body)));
        for (field, body) in fields {
            if !scene_bodies.contains(&body.as_str()) {
                return Err(err(field, format!("{body:?} is not a mocap body of the scene ({})", known())));
            }
        }
        Ok(())
    }

    /// The fastest tracked body `k` ([`CellConfig::tracked_bodies`] order) can move, m/s.
    pub fn max_body_speed_mps(&self, k: usize) -> f64 {
        match k {
            0 => self.operator.max_speed_mps,
            k => self.obstacles.get(k - 1).map_or(0.0, |o| o.max_speed_mps),
        }
    }

    /// The CBF parameters this configuration gives.
    pub fn cbf_params(&self) -> CbfParams {
        let c = &self.cbf;
        CbfParams {
            rho_task: c.rho_task,
            rho_joint: c.rho_joint,
            rho_obstacle: c.rho_obstacle,
            gamma_task: c.gamma_task,
            gamma_joint: c.gamma_joint,
            gamma_obstacle: c.gamma_obstacle,
            gamma_workspace: c.gamma_workspace,
            slack_weight: c.slack_weight,
            dt_s: c.dt_s,
            accel_max_radps2: self.limits.accel_max_radps2,
            planes: self
                .workspace
                .planes
                .iter()
                .map(|p| {
                    let n = Vector3::from(p.normal);
                    let norm = n.norm();
                    Plane { normal: n / norm, offset_m: p.offset_m / norm }
                })
                .collect(),
            object_capsules: match c.object_capsules {
                GuardSection::All => hrc_cbf::CapsuleGuard::All,
                GuardSection::Tool => hrc_cbf::CapsuleGuard::ToolOnly,
            },
        }
    }

    /// Every tracked body the cell needs: the operator first, then the objects in
    /// configuration order (the index of [`crate::fill_obstacles`] and of the trackers).
    pub fn tracked_bodies(&self) -> impl Iterator<Item = &str> {
        std::iter::once(self.operator.body.as_str()).chain(self.obstacles.iter().map(|o| o.body.as_str()))
    }

    /// The oldest pose allowed for tracked body `k` ([`CellConfig::tracked_bodies`]
    /// order), s.
    pub fn max_body_age_s(&self, k: usize) -> f64 {
        match k {
            0 => self.operator.max_age_s,
            k => self.obstacles.get(k - 1).map_or(0.0, |o| o.max_age_s),
        }
    }

    /// Whether a TCP goal lies in the goal box.
    pub fn goal_in_workspace(&self, g: &Point3<f64>) -> bool {
        (0..3).all(|i| g[i] >= self.workspace.goal_min_m[i] && g[i] <= self.workspace.goal_max_m[i])
    }
}

impl ShapeSection {
    /// The shape at a tracked pose.
    pub fn at(&self, center: Point3<f64>, rotation: UnitQuaternion<f64>) -> Shape {
        match *self {
            ShapeSection::Sphere { radius_m } => Shape::Sphere { center, radius_m },
            ShapeSection::Box { half_extents_m } => {
                Shape::Box { center, rotation, half_extents_m: Vector3::from(half_extents_m) }
            }
            ShapeSection::Cylinder { radius_m, half_height_m } => {
                Shape::Cylinder { center, rotation, radius_m, half_height_m }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::strategy::Strategy as _;

    #[test]
    fn the_shipped_configuration_is_valid() {
        let c = CellConfig::default_cell().expect("valid");
        assert_eq!(c.obstacles[0].body, "turtlebot");
        assert!(c.obstacles[0].relaxable);
        assert_eq!(c.cbf_params().planes.len(), 1);
    }

    #[test]
    fn at_most_max_objects_objects() {
        let with = |extra: usize| {
            let mut text = DEFAULT_CELL_TOML.to_owned();
            for k in 0..extra {
                text.push_str(&format!(
                    "\n[[obstacles]]\nbody = \"box_{k}\"\nshape = {{ type = \"sphere\", radius_m = 0.05 }}\n\
                     clearance_m = 0.1\nmin_clearance_m = 0.05\nrelaxable = false\nmax_age_s = 0.05\nmax_speed_mps = 1.0\n"
                ));
            }
            CellConfig::from_toml(&text, "t.toml")
        };
        assert_eq!(with(MAX_OBJECTS - 1).expect("the most objects").obstacles.len(), MAX_OBJECTS);
        let e = with(MAX_OBJECTS).expect_err("one too many");
        assert_eq!(e.field, "obstacles", "{e}");
        assert!(e.to_string().contains(&format!("at most {MAX_OBJECTS} objects, has {}", MAX_OBJECTS + 1)), "{e}");
    }

    #[test]
    fn missing_and_out_of_range_fields_are_named() {
        let without = DEFAULT_CELL_TOML.replace("separation_m = 0.25\n", "");
        let e = CellConfig::from_toml(&without, "t.toml").expect_err("missing");
        assert!(e.message.contains("separation_m"), "{e}");
        for (from, to, field) in [
            ("clearance_m = 0.20", "clearance_m = -0.1", "obstacles[0].clearance_m"),
            ("min_clearance_m = 0.05", "min_clearance_m = 0.5", "obstacles[0].min_clearance_m"),
            ("accel_max_radps2 = 40.0", "accel_max_radps2 = nan", "limits.accel_max_radps2"),
            ("separation_m = 0.25", "separation_m = 0.0", "operator.separation_m"),
            ("speed_scale_min = 0.05", "speed_scale_min = 1.5", "limits.speed_scale_min"),
            ("state_timeout_periods = 3", "state_timeout_periods = 0", "watchdog.state_timeout_periods"),
            ("normal = [0.0, 0.0, 1.0]", "normal = [0.0, 0.0, 0.0]", "workspace.planes[0].normal"),
            ("goal_min_m = [-1.25, -0.95, 0.02]", "goal_min_m = [1.25, -0.95, 0.02]", "workspace.goal_min_m[0]"),
        ] {
            let text = DEFAULT_CELL_TOML.replace(from, to);
            assert_ne!(text, DEFAULT_CELL_TOML, "{from}");
            let e = CellConfig::from_toml(&text, "t.toml").expect_err(to);
            assert_eq!(e.field, field, "{e}");
        }
        // Values of the right type outside their physical range.
        for (from, to, field) in [
            ("dt_s = 0.002", "dt_s = 1e308", "cbf.dt_s"),
            ("command_validity_s = 0.01", "command_validity_s = 3600.0", "watchdog.command_validity_s"),
            ("state_timeout_periods = 3", "state_timeout_periods = 4000000000", "watchdog.state_timeout_periods"),
            ("max_age_s = 0.05\n", "max_age_s = 1e9\n", "operator.max_age_s"),
            ("radius_m = 0.06", "radius_m = 1e300", "operator.radius_m"),
            ("max_speed_mps = 3.0", "max_speed_mps = inf", "operator.max_speed_mps"),
            ("tracking_error_radps = 0.5", "tracking_error_radps = 0.0", "watchdog.tracking_error_radps"),
        ] {
            let text = DEFAULT_CELL_TOML.replacen(from, to, 1);
            assert_ne!(text, DEFAULT_CELL_TOML, "{from}");
            let e = CellConfig::from_toml(&text, "t.toml").expect_err(to);
            assert_eq!(e.field, field, "{e}");
            assert!(e.to_string().len() < 120, "the error is short enough to read: {e}");
        }
        let e = CellConfig::from_toml(&DEFAULT_CELL_TOML.replacen("dt_s = 0.002", "dt_s = 1e308", 1), "t.toml");
        assert!(e.expect_err("out of range").to_string().ends_with("is 1e308"));
        let ghost = DEFAULT_CELL_TOML.replace("body = \"operator_hand\"", "body = \"ghost\"");
        let c = CellConfig::from_toml(&ghost, "t.toml").expect("parses: the scene is not known here");
        let e = c.check_bodies(&["turtlebot", "operator_hand"]).expect_err("no such body");
        assert_eq!(e.field, "operator.body", "{e}");
        assert!(CellConfig::default_cell().expect("valid").check_bodies(&["turtlebot", "operator_hand"]).is_ok());
        let unknown = DEFAULT_CELL_TOML.replace("rho_task = 5.0", "rho_task = 5.0\nrho_taks = 1.0");
        let e = CellConfig::from_toml(&unknown, "t.toml").expect_err("unknown field");
        assert!(e.message.contains("rho_taks"), "{e}");
    }

    /// Every `key = number` line of the shipped file, as (line index, key).
    fn numeric_lines() -> Vec<(usize, String)> {
        DEFAULT_CELL_TOML
            .lines()
            .enumerate()
            .filter_map(|(i, l)| {
                let (k, v) = l.split_once(" = ")?;
                v.trim().parse::<f64>().ok().map(|_| (i, k.trim().to_owned()))
            })
            .collect()
    }

    proptest::proptest! {
        /// Any number in any numeric field: the file is refused with the field named, or
        /// accepted and then builds a controller. Never a panic.
        #[test]
        fn any_number_in_any_field_is_refused_by_name_or_builds(
            pick in 0usize..1000,
            value in proptest::prop_oneof![
                proptest::num::f64::ANY,
                (-1e3f64..1e3),
                (0.0f64..1.0),
                proptest::num::i64::ANY.prop_map(|v| v as f64),
            ],
        ) {
            let lines = numeric_lines();
            let (at, key) = &lines[pick % lines.len()];
            let text: String = DEFAULT_CELL_TOML
                .lines()
                .enumerate()
                .map(|(i, l)| if i == *at { format!("{key} = {value:?}\n") } else { format!("{l}\n") })
                .collect();
            match CellConfig::from_toml(&text, "t.toml") {
                Ok(cfg) => {
                    let model = crate::ur10e_model().expect("model");
                    proptest::prop_assert!(crate::cbf_controller(&cfg, model).is_ok(), "{key} = {value:?} accepted but builds no controller");
                }
                Err(e) => proptest::prop_assert!(!e.field.is_empty() && !e.message.is_empty(), "{e}"),
            }
        }
    }
}
