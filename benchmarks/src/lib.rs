//! Fixtures shared by the benchmarks in `benches/`.

use hrc_msgs::hrc;

/// A control status as the controller publishes it at 500 Hz: one row per constraint
/// of a UR10e CBF-QP with two obstacles (7 capsules each), joint limits and the task.
pub fn control_status() -> hrc::ControlStatus {
    let constraints: Vec<hrc::ConstraintStatus> = (0..27)
        .map(|i| hrc::ConstraintStatus {
            kind: (i % 6 + 1) as i8,
            link: (i % 7) as i16,
            body: (i / 7) as i16,
            h: 0.1 * i as f64,
            slack: 0.0,
            active: i % 5 == 0,
        })
        .collect();
    hrc::ControlStatus { num_constraints: constraints.len() as i16, constraints, seq: 1, ..Default::default() }
}

/// A mocap frame with the scenario's two bodies.
pub fn mocap_frame() -> hrc::MocapFrame {
    let bodies = ["turtlebot", "operator_hand"]
        .iter()
        .enumerate()
        .map(|(i, n)| hrc::RigidBody {
            id: i as i32 + 1,
            name: (*n).into(),
            tracking_valid: true,
            quaternion_wxyz: [1.0, 0.0, 0.0, 0.0],
            ..Default::default()
        })
        .collect::<Vec<_>>();
    hrc::MocapFrame { num_bodies: bodies.len() as i16, bodies, ..Default::default() }
}
