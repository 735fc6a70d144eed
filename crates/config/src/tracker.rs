//! A tracked rigid body, the same for the controller and the twin.

use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3};

use crate::CellConfig;

/// Measurement noise allowed on top of the speed bound between two samples, m.
const JUMP_SLACK_M: f64 = 0.005;

/// A tracked position further than this from the world origin on any axis is not a
/// pose in the cell (a capture volume is a few metres): it is refused like a
/// non-finite one, which also keeps the estimated velocity finite.
pub const MAX_POSITION_M: f64 = 100.0;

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
    /// Fastest it can move, m/s: a pose further from the last than this allows is a
    /// jump (a second source, a mislabelled body, a glitch).
    pub max_speed_mps: f64,
    /// When the newest jump was seen, µs (`None`: never).
    pub jumped_utime: Option<i64>,
}

/// A body whose pose jumped is believed again after this long without a jump, µs.
pub const SETTLE_US: i64 = 100_000;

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
    /// A body not seen yet that moves at most `max_speed_mps`.
    pub fn new(name: &str, max_speed_mps: f64) -> Self {
        BodyTracker {
            name: name.to_owned(),
            last_utime: None,
            position: Point3::origin(),
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            velocity: Vector3::zeros(),
            max_speed_mps,
            jumped_utime: None,
        }
    }

    /// The trackers of every body the configuration tracks, in
    /// [`CellConfig::tracked_bodies`] order (the controller, the twin and observers
    /// track the same way).
    pub fn for_cell(cfg: &CellConfig) -> Vec<BodyTracker> {
        cfg.tracked_bodies().enumerate().map(|(k, name)| BodyTracker::new(name, cfg.max_body_speed_mps(k))).collect()
    }

    /// Whether its pose can be believed at `now`: no jump for [`SETTLE_US`].
    pub fn settled(&self, now: i64) -> bool {
        self.jumped_utime.is_none_or(|j| now - j > SETTLE_US)
    }

    /// Takes a sample taken at `utime`. Samples that are lost (tracking invalid), not
    /// finite, outside [`MAX_POSITION_M`], with a degenerate quaternion or not newer
    /// than the last are ignored, so the body ages and the last valid pose stays.
    /// Returns whether the sample was a number (finite and within the bound).
    pub fn update(&mut self, utime: i64, sample: &BodySample) -> bool {
        let p = Point3::from(sample.position_m);
        let q = sample.quaternion_wxyz;
        let finite =
            p.coords.iter().all(|v| v.is_finite() && v.abs() <= MAX_POSITION_M) && q.iter().all(|v| v.is_finite());
        if self.last_utime.is_some_and(|t| utime <= t) {
            return finite;
        }
        let norm = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
        if !(finite && sample.tracking_valid && norm > 0.5 && norm < 1.5) {
            return finite;
        }
        if let Some(prev) = self.last_utime {
            let dt = (utime - prev) as f64 * 1e-6;
            if (p - self.position).norm() > self.max_speed_mps * dt + JUMP_SLACK_M {
                // Faster than the body can move: the newest pose is kept, its velocity
                // is not estimated across the jump, and the body is not believed until
                // its poses agree again ([`BodyTracker::settled`]).
                self.jumped_utime = Some(utime);
                self.velocity = Vector3::zeros();
            } else if dt > 1e-4 {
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

    /// The pose and velocity as an obstacle is built from ([`crate::fill_obstacles`]).
    pub fn pose(&self) -> crate::BodyPose {
        crate::BodyPose { position: self.position, rotation: self.rotation(), velocity: self.velocity }
    }

    /// Age of the newest sample at `now`, s (∞ before the first).
    pub fn age_s(&self, now: i64) -> f64 {
        self.last_utime.map_or(f64::INFINITY, |t| (now - t) as f64 * 1e-6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(x: f64) -> BodySample {
        BodySample { position_m: [x, 0.5, 0.1], quaternion_wxyz: [1.0, 0.0, 0.0, 0.0], tracking_valid: true }
    }

    #[test]
    fn bad_samples_among_good_ones_leave_the_last_good_pose_and_a_finite_velocity() {
        let mut t = BodyTracker::new("turtlebot", 2.0);
        let bad = [
            BodySample { position_m: [f64::NAN, 0.0, 0.0], ..at(0.0) },
            BodySample { position_m: [f64::INFINITY, 0.0, 0.0], ..at(0.0) },
            at(1e300),
            at(-150.0),
            BodySample { position_m: [f64::NAN; 3], ..at(0.0) },
            BodySample { quaternion_wxyz: [f64::NAN, 0.0, 0.0, 0.0], ..at(0.0) },
            BodySample { quaternion_wxyz: [0.0, 0.0, 0.0, 0.0], ..at(0.0) },
            BodySample { tracking_valid: false, ..at(0.3) },
        ];
        let mut utime = 1_000_000;
        for (k, b) in bad.iter().enumerate() {
            utime += 8_333;
            assert!(t.update(utime, &at(0.01 * k as f64)));
            let (pose, velocity) = (t.position, t.velocity);
            utime += 8_333;
            t.update(utime, b);
            assert_eq!(t.position, pose, "{b:?} moved the body");
            assert_eq!(t.velocity, velocity, "{b:?} changed the velocity");
            assert!(t.velocity.iter().all(|v| v.is_finite()));
            assert_eq!(t.last_utime, Some(utime - 8_333), "{b:?} refreshed the age");
        }
        // A sample older than the newest (a second source, a replay) is not taken either.
        let newest = t.last_utime.expect("seen");
        t.update(newest - 1, &at(0.9));
        assert_ne!(t.position.x, 0.9);
        assert_eq!(t.last_utime, Some(newest));
    }

    #[test]
    fn a_pose_that_jumps_faster_than_the_body_moves_is_not_believed_until_poses_agree() {
        let mut t = BodyTracker::new("turtlebot", 2.0);
        let frame = 8_333;
        let mut utime = 0;
        // Carried at 1 m/s: believed, with its velocity.
        for k in 0..20 {
            utime += frame;
            t.update(utime, &at(0.008 * k as f64));
            assert!(t.settled(utime));
        }
        assert!((t.velocity.x - 0.96).abs() < 0.1, "{}", t.velocity.x);
        // Two sources that disagree (one says it is parked 1 m away): every frame jumps.
        for k in 0..30 {
            utime += frame;
            let x = if k % 2 == 0 { 1.2 } else { 0.16 };
            t.update(utime, &at(x));
            assert!(!t.settled(utime), "frame {k}");
            assert_eq!(t.velocity, Vector3::zeros());
        }
        // One source again: believed after SETTLE_US without a jump.
        let quiet_from = utime;
        while utime - quiet_from <= SETTLE_US + frame {
            utime += frame;
            t.update(utime, &at(0.16));
        }
        assert!(t.settled(utime));
        assert!(!t.settled(quiet_from + SETTLE_US / 2));
        let cfg = CellConfig::default_cell().expect("valid");
        let cell = BodyTracker::for_cell(&cfg);
        assert_eq!(
            cell.iter().map(|b| (b.name.as_str(), b.max_speed_mps)).collect::<Vec<_>>(),
            [("operator_hand", 3.0), ("turtlebot", 2.0)]
        );
    }
}
