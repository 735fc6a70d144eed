//! The arm's surface distance to every tracked body, from joint positions and poses
//! alone: what an observer of the bus can tell about the clearance the controller kept.

use hrc_cbf::Obstacle;
use hrc_cbf::geometry::segment_proximity;
use hrc_kinematics::{KinematicsData, RobotModel};
use nalgebra::Vector6;

/// Forward kinematics and the smallest distance per body, reused between calls.
#[derive(Debug, Clone)]
pub struct Clearances {
    model: RobotModel,
    kin: KinematicsData,
}

impl Clearances {
    /// For `model` (the controller's).
    pub fn new(model: RobotModel) -> Clearances {
        let kin = KinematicsData::new(&model);
        Clearances { model, kin }
    }

    /// The smallest distance between any link capsule's surface and each obstacle's, m,
    /// into `out` (same order as `obstacles`; negative: they overlap).
    pub fn distances(&mut self, q_rad: &[f64; 6], obstacles: &[Obstacle], out: &mut Vec<f64>) {
        self.model.forward(&Vector6::from_row_slice(q_rad), &mut self.kin);
        out.clear();
        for o in obstacles {
            let d = self
                .kin
                .capsules_world
                .iter()
                .map(|c| segment_proximity(&c.a, &c.b, &o.shape).distance_m - c.radius_m)
                .fold(f64::INFINITY, f64::min);
            out.push(d);
        }
    }

    /// The tool centre point of the joint positions of the last [`Clearances::distances`],
    /// world frame, m.
    pub fn tcp_world_m(&self) -> [f64; 3] {
        self.kin.tcp_world.into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BodyPose, CellConfig, HOME_Q_RAD, fill_obstacles, ur10e_model};
    use nalgebra::{Point3, UnitQuaternion, Vector3};

    #[test]
    fn a_body_far_away_is_far_and_one_on_the_tool_overlaps() {
        let cfg = CellConfig::default_cell().expect("valid");
        let model = ur10e_model().expect("urdf");
        let mut kin = KinematicsData::new(&model);
        model.forward(&Vector6::from_row_slice(&HOME_Q_RAD), &mut kin);
        let tcp = kin.tcp_world;
        let mut c = Clearances::new(model);
        let mut obstacles = Vec::new();
        let at =
            |p: Point3<f64>| BodyPose { position: p, rotation: UnitQuaternion::identity(), velocity: Vector3::zeros() };
        fill_obstacles(&cfg, &[0.2], |k| if k == 0 { at(Point3::new(5.0, 5.0, 0.3)) } else { at(tcp) }, &mut obstacles);
        let mut d = Vec::new();
        c.distances(&HOME_Q_RAD, &obstacles, &mut d);
        assert!(d[0] > 4.0, "{d:?}");
        assert!(d[1] < 0.0, "{d:?}");
    }
}
