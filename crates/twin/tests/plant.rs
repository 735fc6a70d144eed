//! The simulated robot's joint servo under a mass mismatch: a held pose stays held and a
//! commanded velocity is tracked without a standing error (the robot's own joint
//! controller has integral action), while a plain proportional servo would drift.

use hrc_config::HOME_Q_RAD;
use hrc_twin::{Plant, PlantConfig, Scene};

fn plant(mass_scale: f64) -> Plant {
    let cfg = PlantConfig { mass_scale, ..PlantConfig::ideal() };
    Plant::from_scene(&Scene::Shipped, cfg, HOME_Q_RAD).expect("plant")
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

/// An arm stopped from speed (the robot's watchdog zeroing its command): every joint's
/// reported velocity is what its position does, step after step, and the arm comes to
/// rest at its torque limits. Before the servo limited its own command, a wrist whose
/// torque saturated alternated between two velocities 0.2–0.4 rad/s apart on every
/// 1 ms physics step while its position hardly moved. Six poses and speeds, the
/// kill -9 ones among them.
#[test]
fn an_arm_stopped_from_speed_reports_the_velocity_its_position_has_and_comes_to_rest() {
    let cases: [([f64; 6], [f64; 6]); 6] = [
        ([0.023, -1.877, 1.921, -1.553, -1.548, 0.0], [-0.006, 0.10, 0.38, 0.018, -0.33, 0.0]),
        ([0.004, -1.896, 1.903, -1.567, -1.566, 0.0], [0.33, 0.32, 0.33, 0.32, 0.16, 0.0]),
        (HOME_Q_RAD, [0.4, 0.4, 0.39, 0.24, 0.05, 0.0]),
        (HOME_Q_RAD, [0.49, 0.49, 0.49, 0.49, 0.49, 0.49]),
        (HOME_Q_RAD, [-0.49, 0.3, -0.49, 0.49, -0.49, 0.3]),
        ([0.5, -1.2, 1.4, -2.0, -1.0, 0.7], [0.0, 0.0, 0.0, 0.8, -0.8, 1.0]),
    ];
    for (q0, qd) in cases {
        let mut p = Plant::from_scene(&Scene::Shipped, PlantConfig::ideal(), q0).expect("plant");
        for _ in 0..100 {
            p.command(qd, 0.01);
            p.step();
        }
        let dt = p.timestep_s();
        let mut last_q = p.true_q();
        let mut at_rest_after_s = None;
        for k in 1..=150 {
            p.command([0.0; 6], 0.0);
            p.step();
            let (q, v) = (p.true_q(), p.true_qd());
            for i in (0..6).filter(|_| k > 3) {
                let from_position = (q[i] - last_q[i]) / dt;
                // After the first periods of braking (where the velocity changes within
                // a period, which the position averages), the two agree.
                assert!(
                    (v[i] - from_position).abs() < 0.05,
                    "from {qd:?}: joint {i} at {} ms reports {:.3} rad/s, its position moves at {from_position:.3}",
                    2 * k,
                    v[i]
                );
            }
            last_q = q;
            let speed = v.iter().map(|x| x.abs()).fold(0.0, f64::max);
            if at_rest_after_s.is_none() && speed < 0.03 {
                at_rest_after_s = Some(k as f64 * dt);
            }
        }
        let rest = at_rest_after_s.unwrap_or_else(|| panic!("from {qd:?}: not at rest after 0.3 s: {:?}", p.true_qd()));
        assert!(rest < 0.1, "from {qd:?}: at rest only after {rest} s");
    }
}

/// The joint servo's response: with a time constant τ a velocity step is followed as a
/// first-order lag (63 % after τ, 95 % after 3τ); without one at once. A time constant
/// out of range is refused by name.
#[test]
fn a_servo_with_a_time_constant_follows_a_step_as_a_first_order_lag() {
    let step = [0.0, 0.0, 0.0, 0.0, 0.0, 0.5];
    let fraction_after = |tau_s: f64, seconds: f64| {
        let cfg = PlantConfig { servo_time_constant_s: tau_s, ..PlantConfig::ideal() };
        let mut p = Plant::from_scene(&Scene::Shipped, cfg, HOME_Q_RAD).expect("plant");
        for _ in 0..(seconds / p.timestep_s()).round() as usize {
            p.command(step, 0.01);
            p.step();
        }
        p.true_qd()[5] / step[5]
    };
    let tau = 0.03;
    let (one, three) = (fraction_after(tau, tau), fraction_after(tau, 3.0 * tau));
    assert!((one - (1.0 - (-1.0f64).exp())).abs() < 0.05, "after τ: {one}");
    assert!((three - (1.0 - (-3.0f64).exp())).abs() < 0.03, "after 3τ: {three}");
    assert!(fraction_after(0.0, 0.01) > 0.97, "no lag: {}", fraction_after(0.0, 0.01));
    let mut p = plant(1.0);
    let e = p.set_servo_time_constant(0.5).expect_err("half a second").to_string();
    assert!(e.contains("servo_time_constant_s"), "{e}");
    p.set_servo_time_constant(tau).expect("in range");
}
