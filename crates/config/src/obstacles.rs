//! The barrier obstacles of the cell, built one way for the controller and the twin.

use hrc_cbf::{Obstacle, ObstacleKind, Shape};
use nalgebra::{Point3, UnitQuaternion, Vector3};

use crate::CellConfig;

/// A tracked body's pose and velocity at the time the barrier is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyPose {
    /// Position, world frame, m.
    pub position: Point3<f64>,
    /// Orientation, world frame.
    pub rotation: UnitQuaternion<f64>,
    /// Velocity, world frame, m/s (the barrier's time derivative uses it).
    pub velocity: Vector3<f64>,
}

/// Fills `out` with the cell's obstacles: the operator (id 0, a sphere of the configured
/// radius, the hard separation, never relaxable) and each configured object (ids 1..,
/// configuration order, its shape at the tracked pose, the clearance in force from
/// `clearance_m`). `pose(k)` gives body `k` in [`CellConfig::tracked_bodies`] order (0 is
/// the operator). Allocates nothing once `out` has room for them.
pub fn fill_obstacles(
    cfg: &CellConfig,
    clearance_m: &[f64],
    mut pose: impl FnMut(usize) -> BodyPose,
    out: &mut Vec<Obstacle>,
) {
    out.clear();
    let op = pose(0);
    out.push(Obstacle {
        id: 0,
        kind: ObstacleKind::Operator,
        shape: Shape::Sphere { center: op.position, radius_m: cfg.operator.radius_m },
        velocity_mps: op.velocity,
        clearance_m: cfg.operator.separation_m,
        relaxable: false,
    });
    for (k, o) in cfg.obstacles.iter().enumerate() {
        let p = pose(k + 1);
        out.push(Obstacle {
            id: (k + 1) as i16,
            kind: ObstacleKind::Object,
            shape: o.shape.at(p.position, p.rotation),
            velocity_mps: p.velocity,
            clearance_m: clearance_m.get(k).copied().unwrap_or(o.clearance_m),
            relaxable: o.relaxable,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_operator_comes_first_and_objects_keep_their_clearance_in_force() {
        let cfg = CellConfig::default_cell().expect("valid");
        let mut out = Vec::new();
        let at = |k: usize| BodyPose {
            position: Point3::new(k as f64, 0.0, 0.0),
            rotation: UnitQuaternion::identity(),
            velocity: Vector3::new(0.0, k as f64, 0.0),
        };
        fill_obstacles(&cfg, &[0.08], at, &mut out);
        assert_eq!(out.len(), 1 + cfg.obstacles.len());
        assert_eq!((out[0].kind, out[0].clearance_m, out[0].relaxable), (ObstacleKind::Operator, 0.25, false));
        assert_eq!(out[1].kind, ObstacleKind::Object);
        assert_eq!((out[1].id, out[1].clearance_m, out[1].relaxable), (1, 0.08, true));
        assert_eq!(out[1].shape.center(), Point3::new(1.0, 0.0, 0.0));
        assert_eq!(out[1].velocity_mps, Vector3::new(0.0, 1.0, 0.0));
    }
}
