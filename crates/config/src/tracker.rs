//! A tracked rigid body, the same for the controller and the twin.

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

/// A tracked rigid body: newest valid pose, a velocity estimated from successive
/// positions, and the time of the newest sample.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyTracker {
    /// The rigid body's name.
    pub name: String,
    /// When the newest valid sample was taken, µs (`None` before the first).
    pub last_utime: Option<i64>,
    /// Position, world frame, m.
    pub position: Point3<f64>,
    /// Orientation, unit quaternion w x y z.
    pub quaternion_wxyz: [f64; 4],
    /// Estimated velocity, world frame, m/s.
    pub velocity: Vector3<f64>,
}

/// One sample of a rigid body as the capture system gave it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodySample {
    /// Position, world frame, m.
    pub position_m: [f64; 3],
    /// Orientation, w x y z (should be a unit quaternion).
    pub quaternion_wxyz: [f64; 4],
    /// The capture system tracked it in this frame.
    pub tracking_valid: bool,
}

impl BodyTracker {
    /// A body not seen yet.
    pub fn new(name: &str) -> Self {
        BodyTracker {
            name: name.to_owned(),
            last_utime: None,
            position: Point3::origin(),
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            velocity: Vector3::zeros(),
        }
    }

    /// Takes a sample taken at `utime`. Samples that are lost (tracking invalid), not
    /// finite or with a degenerate quaternion are ignored, so the body ages and the last
    /// valid pose stays. Returns whether the sample was finite.
    pub fn update(&mut self, utime: i64, sample: &BodySample) -> bool {
        let p = Point3::from(sample.position_m);
        let q = sample.quaternion_wxyz;
        let finite = p.coords.iter().all(|v| v.is_finite()) && q.iter().all(|v| v.is_finite());
        let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if !(finite && sample.tracking_valid && norm > 0.5 && norm < 1.5) {
            return finite;
        }
        if let Some(prev) = self.last_utime {
            let dt = (utime - prev) as f64 * 1e-6;
            if dt > 1e-4 {
                // First-order low-pass of the finite-difference velocity (time constant ~25 ms).
                let raw = (p - self.position) / dt;
                let a = (dt / 0.025).min(1.0);
                self.velocity += (raw - self.velocity) * a;
            }
        }
        self.position = p;
        self.quaternion_wxyz = q;
        self.last_utime = Some(utime);
        true
    }

    /// The orientation as a rotation.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        let q = self.quaternion_wxyz;
        UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]))
    }

    /// Age of the newest sample at `now`, s (∞ before the first).
    pub fn age_s(&self, now: i64) -> f64 {
        self.last_utime.map_or(f64::INFINITY, |t| (now - t) as f64 * 1e-6)
    }
}
