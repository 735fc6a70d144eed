//! The simulated robot's joint servo under a mass mismatch: a held pose stays held and a
//! commanded velocity is tracked without a standing error (the robot's own joint
//! controller has integral action), while a plain proportional servo would drift.

use std::path::Path;

use hrc_config::HOME_Q_RAD;
use hrc_twin::{Plant, PlantConfig};

fn plant(mass_scale: f64) -> Plant {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let cfg = PlantConfig { mass_scale, ..PlantConfig::ideal() };
    Plant::from_scene_file(&root.join("models/mjcf/scene.xml"), cfg, HOME_Q_RAD).expect("plant")
}

/// Steps `plant` for `seconds` with `qd` re-commanded every step; returns the largest
/// joint speed error seen over the last half second, rad/s.
fn run(plant: &mut Plant, qd: [f64; 6], seconds: f64) -> f64 {
    let steps = (seconds / plant.timestep_s()).round() as usize;
    let tail = (0.5 / plant.timestep_s()).round() as usize;
    let mut worst = 0.0f64;
    for k in 0..steps {
        plant.command(qd, 0.01);
        plant.step();
        if k + tail >= steps {
            let v = plant.true_qd();
            worst = worst.max((0..6).map(|i| (v[i] - qd[i]).abs()).fold(0.0, f64::max));
        }
    }
    worst
}

#[test]
fn a_lighter_arm_holds_its_pose() {
    for mass_scale in [0.95, 1.05] {
        let mut p = plant(mass_scale);
        let q0 = p.true_q();
        let tail_error = run(&mut p, [0.0; 6], 3.0);
        let q1 = p.true_q();
        let drift = (0..6).map(|i| (q1[i] - q0[i]).abs()).fold(0.0, f64::max);
        assert!(tail_error < 1e-5, "mass ×{mass_scale}: joint speed {tail_error:e} rad/s at rest");
        assert!(drift < 1e-3, "mass ×{mass_scale}: drifted {drift:e} rad");
    }
}

#[test]
fn a_commanded_velocity_is_tracked_under_mismatch() {
    let mut p = plant(0.95);
    let qd = [0.05, -0.04, 0.06, 0.0, 0.05, -0.05];
    let tail_error = run(&mut p, qd, 1.5);
    assert!(tail_error < 2e-5, "speed error {tail_error:e} rad/s after 1.5 s");
}

#[test]
fn the_ideal_arm_needs_no_correction() {
    let mut p = plant(1.0);
    let q0 = p.true_q();
    run(&mut p, [0.0; 6], 1.0);
    let q1 = p.true_q();
    let drift = (0..6).map(|i| (q1[i] - q0[i]).abs()).fold(0.0, f64::max);
    assert!(drift < 1e-6, "the ideal plant drifted {drift:e} rad");
}
