//! From the capture system's frame to the cell's world frame, and from its rigid-body
//! names to the scene's.
//!
//! Motive streams in its own frame (y up by default) with the names given in Motive; the
//! twin and the controller want the world frame (z up, the robot base at the origin) and
//! the scene's body names. The calibration is a rigid transform `p_world = R p_capture +
//! t` and a name map, read from a TOML file:
//!
//! ```toml
//! [transform]
//! # Motive's y-up frame to z-up: +90 degrees about x.
//! rotation_wxyz = [0.7071067811865476, 0.7071067811865476, 0.0, 0.0]
//! translation_m = [-0.4, 0.0, 0.0]
//!
//! [bodies]
//! # Motive name = scene name; bodies not listed keep their names.
//! "TurtleBot3" = "turtlebot"
//! "Hand" = "operator_hand"
//! ```

use std::collections::BTreeMap;

use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use serde::Deserialize;

/// The capture-to-world transform and the name map.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    rotation: UnitQuaternion<f64>,
    translation_m: Vector3<f64>,
    names: BTreeMap<String, String>,
}

/// A calibration file that cannot be used; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// The text is not TOML, or not a calibration (unknown or mistyped fields).
    #[error("calibration: {0}")]
    Toml(#[source] toml::de::Error),
    /// `transform.rotation_wxyz` is not a unit quaternion.
    #[error("calibration: transform.rotation_wxyz must be a unit quaternion (norm {norm})")]
    NotUnitRotation {
        /// The quaternion given (w, x, y, z).
        rotation_wxyz: [f64; 4],
        /// Its norm.
        norm: f64,
    },
    /// `transform.translation_m` has a NaN or infinite coordinate.
    #[error("calibration: transform.translation_m must be finite")]
    TranslationNotFinite {
        /// The translation given, m.
        translation_m: [f64; 3],
    },
    /// A streamed body is mapped to the empty name.
    #[error("calibration: bodies.\"{body}\" maps to an empty name")]
    EmptyName {
        /// The streamed body's name.
        body: String,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    transform: Option<TransformSection>,
    #[serde(default)]
    bodies: BTreeMap<String, String>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TransformSection {
    rotation_wxyz: [f64; 4],
    translation_m: [f64; 3],
}

impl Calibration {
    /// The identity: capture frame = world frame, names as streamed.
    pub fn identity() -> Calibration {
        Calibration { rotation: UnitQuaternion::identity(), translation_m: Vector3::zeros(), names: BTreeMap::new() }
    }

    /// Parses a calibration file's text.
    pub fn from_toml(text: &str) -> Result<Calibration, CalibrationError> {
        let f: File = toml::from_str(text).map_err(CalibrationError::Toml)?;
        let mut c = Calibration::identity();
        if let Some(t) = f.transform {
            let [w, x, y, z] = t.rotation_wxyz;
            let norm = (w * w + x * x + y * y + z * z).sqrt();
            if !(norm.is_finite() && (norm - 1.0).abs() < 1e-3) {
                return Err(CalibrationError::NotUnitRotation { rotation_wxyz: t.rotation_wxyz, norm });
            }
            if !t.translation_m.iter().all(|v| v.is_finite()) {
                return Err(CalibrationError::TranslationNotFinite { translation_m: t.translation_m });
            }
            c.rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
            c.translation_m = Vector3::from(t.translation_m);
        }
        for (from, to) in &f.bodies {
            if to.is_empty() {
                return Err(CalibrationError::EmptyName { body: from.clone() });
            }
        }
        c.names = f.bodies;
        Ok(c)
    }

    /// The scene's name of a streamed body.
    pub fn name<'a>(&'a self, streamed: &'a str) -> &'a str {
        self.names.get(streamed).map_or(streamed, String::as_str)
    }

    /// A pose in the capture frame (m; quaternion w, x, y, z) in the world frame.
    pub fn to_world(&self, position_m: [f64; 3], quaternion_wxyz: [f64; 4]) -> ([f64; 3], [f64; 4]) {
        let p = self.rotation * Vector3::from(position_m) + self.translation_m;
        let [w, x, y, z] = quaternion_wxyz;
        let q = Quaternion::new(w, x, y, z);
        let n = q.norm();
        let q = if n.is_finite() && n > 1e-9 { UnitQuaternion::from_quaternion(q) } else { UnitQuaternion::identity() };
        let r = self.rotation * q;
        ([p.x, p.y, p.z], [r.w, r.i, r.j, r.k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn motive_y_up_becomes_z_up_and_names_map() {
        let c = Calibration::from_toml(
            "[transform]\nrotation_wxyz = [0.7071067811865476, 0.7071067811865476, 0.0, 0.0]\n\
             translation_m = [-0.4, 0.0, 0.0]\n[bodies]\n\"TurtleBot3\" = \"turtlebot\"\n",
        )
        .expect("valid");
        // Motive's y (up) is the world's z; its z is the world's -y.
        let (p, q) = c.to_world([0.0, 1.0, 2.0], [1.0, 0.0, 0.0, 0.0]);
        assert!((p[0] + 0.4).abs() < 1e-12 && (p[1] + 2.0).abs() < 1e-12 && (p[2] - 1.0).abs() < 1e-12, "{p:?}");
        let h = std::f64::consts::FRAC_1_SQRT_2;
        assert!((q[0] - h).abs() < 1e-12 && (q[1] - h).abs() < 1e-12);
        assert_eq!(c.name("TurtleBot3"), "turtlebot");
        assert_eq!(c.name("Hand"), "Hand");
        assert_eq!(Calibration::identity().to_world([1.0, 2.0, 3.0], [1.0, 0.0, 0.0, 0.0]).0, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn bad_files_name_the_problem() {
        for (text, needle) in [
            ("[transform]\nrotation_wxyz = [1.0, 1.0, 0.0, 0.0]\ntranslation_m = [0.0, 0.0, 0.0]\n", "unit quaternion"),
            ("[transform]\nrotation_wxyz = [1.0, 0.0, 0.0, 0.0]\n", "translation_m"),
            ("[bodies]\n\"a\" = \"\"\n", "empty name"),
            ("[transfrom]\n", "transfrom"),
        ] {
            let e = Calibration::from_toml(text).expect_err(text);
            assert!(e.to_string().contains(needle), "{text}: {e}");
        }
    }

    #[test]
    fn bad_files_carry_their_data_and_a_toml_error_its_source() {
        let e = Calibration::from_toml(
            "[transform]\nrotation_wxyz = [2.0, 0.0, 0.0, 0.0]\ntranslation_m = [0.0, 0.0, 0.0]\n",
        )
        .expect_err("not a unit quaternion");
        assert_eq!(e, CalibrationError::NotUnitRotation { rotation_wxyz: [2.0, 0.0, 0.0, 0.0], norm: 2.0 });
        let e = Calibration::from_toml("[bodies]\n\"a\" = \"\"\n").expect_err("empty name");
        assert_eq!(e, CalibrationError::EmptyName { body: "a".into() });
        let e = Calibration::from_toml("[transfrom]\n").expect_err("unknown section");
        assert!(matches!(e, CalibrationError::Toml(_)), "{e:?}");
        let source = std::error::Error::source(&e).expect("the TOML error is the source");
        assert!(source.to_string().contains("transfrom"), "{source}");
    }
}
