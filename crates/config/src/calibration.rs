//! A calibration of the robot: what `hrc calibrate` fits to a log. `--calibration FILE`
//! (or a cell file's `[cell] calibration`) gives it to the twin, which models the robot
//! so, and to the controller, whose tracking check allows for its latency.
//!
//! ```toml
//! [calibration]
//! latency_s = 0.040              # always: the delay between a command and its effect
//! servo_time_constant_s = 0.015  # only if the log identified it: the joints' response
//! mass_scale = 1.3               # only if the log identified it
//! damping_scale = 3.0            # only if the log identified it
//! ```
//!
//! A parameter the log could not identify is left out, and the twin keeps the scene's
//! nominal value for it: a calibration never states what it does not know. Unknown keys
//! and values outside physical ranges are refused with the field's name.

use serde::{Deserialize, Serialize};

use crate::ConfigError;
use crate::config::{err, within};

/// The twin's robot model as fitted to a log.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotCalibration {
    /// Delay between a command's arrival at the robot and its effect, s.
    pub latency_s: f64,
    /// Factor on every arm link's mass and inertia (`None`: not identified, nominal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mass_scale: Option<f64>,
    /// Factor on every arm joint's damping (`None`: not identified, nominal).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub damping_scale: Option<f64>,
    /// Time constant of the joints' first-order response to a velocity command, s
    /// (`None`: not identified, immediate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_time_constant_s: Option<f64>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct File {
    calibration: RobotCalibration,
}

/// The largest latency a calibration may state, s (a UR10e over RTDE is a few ms; a
/// tenth of a second is already a broken network).
pub const MAX_LATENCY_S: f64 = 0.25;

/// The largest joint-servo time constant a calibration may state, s (a servo slower
/// than this is broken, not slow).
pub const MAX_SERVO_TIME_CONSTANT_S: f64 = 0.2;

/// Checks a command latency against the range a calibration may state (`[0,
/// MAX_LATENCY_S]`); the error names `calibration.latency_s`.
pub fn check_latency_s(latency_s: f64) -> Result<(), ConfigError> {
    within("calibration.latency_s", latency_s, 0.0, MAX_LATENCY_S, true, " s")
}

impl RobotCalibration {
    /// Parses and validates a calibration file; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let file: File = toml::from_str(text).map_err(|e| {
            let why =
                crate::FileKind::mismatch(text, crate::FileKind::RobotCalibration).unwrap_or_else(|| e.to_string());
            err(origin, why)
        })?;
        file.calibration.validate()?;
        Ok(file.calibration)
    }

    /// Checks every range; the error names the field.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_latency_s(self.latency_s)?;
        if let Some(m) = self.mass_scale {
            within("calibration.mass_scale", m, 0.25, 4.0, false, "")?;
        }
        if let Some(d) = self.damping_scale {
            within("calibration.damping_scale", d, 0.1, 10.0, false, "")?;
        }
        if let Some(t) = self.servo_time_constant_s {
            within("calibration.servo_time_constant_s", t, 0.0, MAX_SERVO_TIME_CONSTANT_S, true, " s")?;
        }
        Ok(())
    }

    /// The file's text, after `comment` (one `# ` line per line of it).
    pub fn to_toml(&self, comment: &str) -> String {
        let mut out: String = comment.lines().map(|l| format!("# {l}\n")).collect();
        let body = toml::to_string(&File { calibration: *self }).unwrap_or_default();
        out.push_str(&body);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_calibration_reads_back_and_bad_ones_name_their_field() {
        let c = RobotCalibration {
            latency_s: 0.04,
            mass_scale: Some(1.3),
            damping_scale: None,
            servo_time_constant_s: None,
        };
        let text = c.to_toml("fitted by a test\nsecond line");
        assert!(text.starts_with("# fitted by a test\n# second line\n[calibration]\n"), "{text}");
        assert!(!text.contains("damping_scale"), "what was not identified is not written: {text}");
        assert_eq!(RobotCalibration::from_toml(&text, "t.toml").expect("reads back"), c);
        for (text, field) in [
            ("[calibration]\nlatency_s = 0.5\n", "calibration.latency_s"),
            ("[calibration]\nlatency_s = -0.001\n", "calibration.latency_s"),
            ("[calibration]\nlatency_s = 0.01\nmass_scale = 0.0\n", "calibration.mass_scale"),
            ("[calibration]\nlatency_s = 0.01\ndamping_scale = nan\n", "calibration.damping_scale"),
            ("[calibration]\nlatency_s = 0.01\nservo_time_constant_s = 0.5\n", "calibration.servo_time_constant_s"),
            ("[calibration]\nlatency_s = 0.01\nservo_time_constant_s = -0.01\n", "calibration.servo_time_constant_s"),
        ] {
            let e = RobotCalibration::from_toml(text, "t.toml").expect_err(text);
            assert_eq!(e.field, field, "{text}: {e}");
        }
        let e =
            RobotCalibration::from_toml("[calibration]\nlatency_s = 0.01\ngain = 2\n", "t.toml").expect_err("unknown");
        assert!(e.to_string().contains("unknown field `gain`"), "{e}");
        let e = RobotCalibration::from_toml("[calibration]\n", "t.toml").expect_err("latency required");
        assert!(e.to_string().contains("missing field `latency_s`"), "{e}");
        let e = RobotCalibration::from_toml("[cbf]\nrho_task = 1.0\n", "t.toml").expect_err("another kind");
        assert!(e.to_string().contains("this is a cell configuration"), "{e}");
    }
}
