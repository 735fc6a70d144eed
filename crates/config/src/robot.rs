//! The shipped UR10e.

use hrc_kinematics::{KinematicsError, RobotModel};

/// The home configuration of the cell (tool above the pick area, pointing down), rad.
pub const HOME_Q_RAD: [f64; 6] = [0.0, -1.9, 1.9, -std::f64::consts::FRAC_PI_2, -std::f64::consts::FRAC_PI_2, 0.0];

/// The shipped UR10e description.
pub const UR10E_URDF: &str = include_str!("../../../models/urdf/ur10e.urdf");

/// The UR10e model from the shipped URDF, TCP at the gripper tip.
pub fn ur10e_model() -> Result<RobotModel, KinematicsError> {
    RobotModel::from_urdf_str(UR10E_URDF, "tcp")
}
