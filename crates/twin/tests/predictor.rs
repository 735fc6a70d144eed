//! The prediction module on the shipped scenarios: verdicts, reasons, verified
//! alternatives, contacts the CBF alone misses, determinism across thread counts, and
//! bad input.

use std::path::{Path, PathBuf};

use hrc_config::SolverChoice;
use hrc_config::{CellConfig, HOME_Q_RAD, ur10e_model};
use hrc_twin::Scene;
use hrc_twin::predictor::{PredictError, PredictionSpec, Predictor, Reason};
use hrc_twin::scenario::Scenario;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn scenario(name: &str) -> Scenario {
    let text = std::fs::read_to_string(root().join("scenarios").join(name)).expect("scenario file");
    Scenario::from_toml(&text, name).expect("valid scenario")
}

fn predictor(sc: &Scenario, threads: usize) -> Predictor {
    let mut cfg = CellConfig::default_cell().expect("valid");
    sc.apply_overrides(&mut cfg);
    Predictor::new(
        &Scene::File(root().join("models/mjcf/scene.xml")),
        cfg,
        ur10e_model().expect("urdf"),
        threads,
        SolverChoice::ActiveSet,
    )
    .expect("predictor")
}

#[test]
fn a_free_path_is_feasible() {
    let sc = scenario("free_path.toml");
    let p = predictor(&sc, 2);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let out = p.predict(&snap, &spec).expect("prediction");
    assert!(out.feasible, "{}", out.reason_text);
    assert_eq!(out.reason, Reason::None);
    let t = out.rollout.time_to_goal_s.expect("reached");
    assert!(t > 0.5 && t < spec.horizon_s, "{t}");
    assert!(out.rollout.contacts.is_empty());
    assert!(out.alternatives.is_empty());
}

#[test]
fn a_blocked_place_gets_verified_alternatives() {
    let sc = scenario("paper_turtlebot_blocks_place.toml");
    let p = predictor(&sc, 2);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let out = p.predict(&snap, &spec).expect("prediction");
    assert!(!out.feasible);
    assert_eq!(out.reason, Reason::NotConverged);
    assert!(out.reason_text.contains("20 centimetres from the turtlebot"), "{}", out.reason_text);
    assert!(out.rollout.min_distance_m[0] > 0.19, "the nominal run keeps its clearance");
    assert!(out.alternatives.len() >= 4, "{} alternatives", out.alternatives.len());
    let floor = p.config().obstacles[0].min_clearance_m;
    for a in &out.alternatives {
        assert!(a.feasible && a.rollout.reached && a.rollout.contacts.is_empty());
        // Verified with the relaxed value as a hard limit: never closer than it (1 cm tolerance).
        assert!(a.rollout.min_distance_m[0] >= a.clearance_m[0] - 0.01, "{a:?}");
        assert!(a.clearance_m[0] >= floor && a.clearance_m[0] < spec.clearance_m[0]);
        assert!(
            a.explanation.starts_with("I can do it if I keep") && a.explanation.ends_with("Shall I?"),
            "{}",
            a.explanation
        );
    }
    // Ranked by the size of the relaxation: the first keeps the most clearance at full speed.
    let first = &out.alternatives[0];
    assert!(out.alternatives.iter().all(|a| a.clearance_m[0] <= first.clearance_m[0] + 1e-12));
    assert_eq!(first.speed_scale, 1.0);
    println!("spoken: {}", first.explanation);
}

#[test]
fn a_link_only_collision_is_found_by_the_twin() {
    // The controller guards the tool only (the paper's formulation): the tool keeps its
    // clearance, the forearm would still hit the TurtleBot. MuJoCo's contacts catch it.
    let sc = scenario("link_only_collision.toml");
    let p = predictor(&sc, 1);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let out = p.predict(&snap, &spec).expect("prediction");
    assert!(!out.feasible);
    assert_eq!(out.reason, Reason::Contact, "{}", out.reason_text);
    let (arm, other, _) = &out.rollout.contacts[0];
    assert_ne!(arm, "tool", "a link, not the tool, touches");
    assert_eq!(other, "turtlebot");
    assert!(out.reason_text.contains("turtlebot"), "{}", out.reason_text);
}

#[test]
fn a_moving_obstacle_is_extrapolated() {
    let sc = scenario("moving_obstacle.toml");
    let p = predictor(&sc, 2);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let moving = p.predict(&snap, &spec).expect("prediction");
    // The same scene with the TurtleBot standing still where it starts is feasible:
    // the verdict comes from where it is going.
    let mut still = snap.clone();
    still.bodies.iter_mut().for_each(|b| b.velocity_mps = [0.0; 3]);
    let standing = p.predict(&still, &spec).expect("prediction");
    assert!(standing.feasible, "{} {:?}", standing.reason_text, standing.rollout);
    assert!(!moving.feasible, "the TurtleBot drives onto the pick location");
    assert!(moving.reason_text.contains("turtlebot"), "{}", moving.reason_text);
}

#[test]
fn the_same_snapshot_gives_the_same_answer_with_one_or_two_threads() {
    let sc = scenario("paper_turtlebot_blocks_place.toml");
    let one = predictor(&sc, 1);
    let two = predictor(&sc, 2);
    let (snap, spec) = sc.to_request(&one, HOME_Q_RAD).expect("request");
    let a = one.predict(&snap, &spec).expect("prediction");
    let b = two.predict(&snap, &spec).expect("prediction");
    let c = two.predict(&snap, &spec).expect("prediction");
    for other in [&b, &c] {
        assert_eq!(a.rollout, other.rollout, "nominal rollouts are identical, trajectory hash included");
        assert_eq!(a.alternatives, other.alternatives);
        assert_eq!(a.reason_text, other.reason_text);
    }
    assert_ne!(a.rollout.trajectory_hash, 0);
}

/// The phase breakdown adds up: every rollout of the answer is in exactly one phase, with
/// the periods it simulated, and the busy time fits in the threads × the wall time.
#[test]
fn the_work_of_an_answer_adds_up() {
    let sc = scenario("paper_turtlebot_blocks_place.toml");
    for threads in [1, 2] {
        let p = predictor(&sc, threads);
        let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
        let out = p.predict(&snap, &spec).expect("prediction");
        let w = out.work;
        assert_eq!((w.threads, w.physics_steps_per_period), (threads, 2));
        assert_eq!((w.nominal.rollouts, w.nominal.periods), (1, out.rollout.steps));
        assert_eq!(w.relaxed_search.rollouts, 1);
        assert!(w.relaxed_search.periods > 0);
        // Two MuJoCo steps per period, none in the kinematic relaxed search.
        assert_eq!(w.nominal.physics_steps, 2 * w.nominal.periods);
        assert_eq!(w.verification.physics_steps, 2 * w.verification.periods);
        assert_eq!(w.relaxed_search.physics_steps, 0);
        // Infeasible: nothing is cancelled, and every candidate was verified.
        assert_eq!(w.cancelled, hrc_twin::predictor::PhaseWork::default());
        assert_eq!(w.verification.rollouts, out.candidates_tried);
        let verified: usize = out.alternatives.iter().map(|a| a.rollout.steps).sum();
        assert!(w.verification.periods >= verified, "{} < {verified}", w.verification.periods);
        assert_eq!(w.periods(), w.nominal.periods + w.relaxed_search.periods + w.verification.periods);
        let busy = w.nominal.busy_ms + w.relaxed_search.busy_ms + w.verification.busy_ms;
        assert!(busy > 0.0 && busy <= threads as f64 * out.wall_time_ms * 1.01 + 1.0, "{busy} ms busy");
    }
    // Feasible as asked: the speculative search is stopped, no candidate is verified.
    let sc = scenario("free_path.toml");
    let p = predictor(&sc, 2);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    assert!(spec.allow_relaxation);
    let out = p.predict(&snap, &spec).expect("prediction");
    assert!(out.feasible);
    assert_eq!(out.work.verification.rollouts, 0, "{:?}", out.work);
    assert_eq!(out.work.relaxed_search.rollouts + out.work.cancelled.rollouts, 1, "{:?}", out.work);
    let one = predictor(&sc, 1).predict(&snap, &spec).expect("prediction");
    assert_eq!(one.work.periods(), one.rollout.steps, "one thread never starts the search: {:?}", one.work);
}

/// Candidates are verified in the order of the answer's ranking, and verification stops
/// once no candidate left could make the list: asked for one alternative, one thread
/// verifies one, and it is the best of the full answer.
#[test]
fn verification_stops_when_the_rest_cannot_change_the_answer() {
    let sc = scenario("paper_turtlebot_blocks_place.toml");
    let p = predictor(&sc, 1);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let full = p.predict(&snap, &spec).expect("prediction");
    let one = p.predict(&snap, &PredictionSpec { max_alternatives: 1, ..spec.clone() }).expect("prediction");
    assert_eq!(one.alternatives.len(), 1);
    assert_eq!(one.alternatives[0], full.alternatives[0], "the best alternative either way");
    assert_eq!(one.candidates_tried, 2, "one wanted, one spare");
    assert_eq!(one.work.verification.rollouts, 1, "{:?}", one.work);
    // Two threads may verify the spare as well; the answer is the same.
    let two = predictor(&sc, 2).predict(&snap, &PredictionSpec { max_alternatives: 1, ..spec }).expect("prediction");
    assert_eq!(two.alternatives, one.alternatives);
}

#[test]
fn bad_input_is_an_error_never_a_verdict() {
    let sc = scenario("free_path.toml");
    let p = predictor(&sc, 1);
    let (snap, spec) = sc.to_request(&p, HOME_Q_RAD).expect("request");
    let mut nan = snap.clone();
    nan.q_rad[2] = f64::NAN;
    assert!(matches!(p.predict(&nan, &spec), Err(PredictError::NonFinite(_))));
    let mut nan_body = snap.clone();
    nan_body.bodies[0].velocity_mps[0] = f64::INFINITY;
    assert!(matches!(p.predict(&nan_body, &spec), Err(PredictError::NonFinite(_))));
    for h in [0.0, -1.0, f64::NAN, 1e6] {
        let mut s = spec.clone();
        s.horizon_s = h;
        assert!(matches!(p.predict(&snap, &s), Err(PredictError::Horizon(_))), "{h}");
    }
    let mut unknown = snap.clone();
    unknown.bodies[0].name = "forklift".into();
    assert!(matches!(p.predict(&unknown, &spec), Err(PredictError::UnknownBody(n)) if n == "forklift"));
    let mut missing = snap.clone();
    missing.bodies.retain(|b| b.name != "operator_hand");
    assert!(matches!(p.predict(&missing, &spec), Err(PredictError::MissingBody(n)) if n == "operator_hand"));
    let mut far = spec.clone();
    far.goal_m = [-3.0, 0.0, 0.1];
    assert!(matches!(p.predict(&snap, &far), Err(PredictError::GoalOutsideWorkspace(_))));
    // Beyond the documented caps: an error naming the field, never an unbounded run.
    let mut many = spec.clone();
    many.max_alternatives = hrc_twin::predictor::MAX_ALTERNATIVES + 1;
    assert!(matches!(p.predict(&snap, &many), Err(PredictError::Range { field: "max_alternatives", .. })));
    let mut longest = spec.clone();
    longest.horizon_s = hrc_twin::predictor::MAX_HORIZON_S + 1e-9;
    assert!(matches!(p.predict(&snap, &longest), Err(PredictError::Horizon(_))));
    let mut too_close = spec.clone();
    too_close.clearance_m[0] = 0.01;
    assert!(matches!(p.predict(&snap, &too_close), Err(PredictError::Range { field: "clearance_m", .. })));
    // Unreachable (but inside the workspace box): an infeasible verdict with that reason.
    let mut unreachable = spec.clone();
    unreachable.goal_m = [0.40, 0.90, 1.25];
    let out = p.predict(&snap, &unreachable).expect("a verdict");
    assert!(!out.feasible);
    assert!(out.reason_text.contains("cannot reach the goal"), "{}", out.reason_text);
    // Scenario errors.
    let e = Scenario::from_toml("name = \"x\"\n[task]\ngoal_site = \"nowhere\"\ntolerance_m = 0.01\nspeed_scale = 1.0\n[prediction]\nhorizon_s = 5.0\nallow_relaxation = false\nmax_alternatives = 0\n[[bodies]]\nname = \"turtlebot\"\nposition_m = [0.0, 0.0, 0.0]\n", "t.toml")
        .expect("parses");
    assert!(e.to_request(&p, HOME_Q_RAD).expect_err("unknown site").message.contains("nowhere"));
    assert!(Scenario::from_toml("name = \"x\"\nbogus = 1\n", "t.toml").is_err());
}

/// A calibrated twin models the robot it was fitted to: with a command latency the arm
/// starts later (it is still at rest while the first commands are in flight, and behind
/// the nominal rollout a tenth of a second in); with a lagging servo it starts at once
/// but slower; the traced rollout is the predicted one; impossible dynamics are refused.
#[test]
fn a_twin_with_latency_or_a_lagging_servo_moves_later_and_traces_what_it_predicts() {
    use hrc_twin::RobotDynamics;
    let sc = scenario("free_path.toml");
    let nominal = predictor(&sc, 1);
    let (snap, spec) = sc.to_request(&nominal, HOME_Q_RAD).expect("request");
    let mut cfg = CellConfig::default_cell().expect("valid");
    sc.apply_overrides(&mut cfg);
    let slow = RobotDynamics { latency_s: 0.06, ..RobotDynamics::NOMINAL };
    let scene = Scene::File(root().join("models/mjcf/scene.xml"));
    let twin = |d: RobotDynamics| {
        Predictor::with_dynamics(&scene, cfg.clone(), ur10e_model().expect("urdf"), 1, SolverChoice::ActiveSet, d)
    };
    let late = twin(slow).expect("predictor");
    assert_eq!(late.dynamics(), slow);
    let (a, b) = (nominal.trace(&snap, &spec).expect("nominal"), late.trace(&snap, &spec).expect("late"));
    assert!(a.feasible && b.feasible);
    assert_ne!(a.rollout.trajectory_hash, b.rollout.trajectory_hash);
    let at = |t: &hrc_twin::predictor::Traced, k: usize| t.points[k].goal_error_m;
    // 25 periods = 50 ms: still inside the latency, the arm has not moved.
    assert!((at(&b, 25) - at(&b, 0)).abs() < 1e-4, "{} → {}", at(&b, 0), at(&b, 25));
    assert!(at(&a, 25) < at(&a, 0) - 1e-3, "the nominal twin is moving: {} → {}", at(&a, 0), at(&a, 25));
    assert!(at(&b, 50) > at(&a, 50) + 0.005, "behind at 0.1 s: {} against {}", at(&b, 50), at(&a, 50));
    let predicted = late.predict(&snap, &spec).expect("predict");
    assert_eq!(b.rollout, predicted.rollout, "trace runs the nominal rollout of predict");
    assert_eq!(b.points.len(), predicted.rollout.steps);
    // A servo that lags: moving from the start, but behind the nominal twin.
    let lagging = RobotDynamics { servo_time_constant_s: 0.04, ..RobotDynamics::NOMINAL };
    let soft = twin(lagging).expect("predictor");
    let c = soft.trace(&snap, &spec).expect("lagging");
    assert!(c.feasible);
    assert!(at(&c, 25) < at(&c, 0) - 1e-4, "the lagging twin moves at once: {} → {}", at(&c, 0), at(&c, 25));
    assert!(at(&c, 25) > at(&a, 25) + 1e-3, "behind at 50 ms: {} against {}", at(&c, 25), at(&a, 25));
    for (bad, field) in [
        (RobotDynamics { latency_s: 2.0, ..RobotDynamics::NOMINAL }, "latency_s"),
        (RobotDynamics { servo_time_constant_s: 0.5, ..RobotDynamics::NOMINAL }, "servo_time_constant_s"),
    ] {
        let e = twin(bad).expect_err("out of range");
        assert!(e.to_string().contains(field), "{e}");
    }
}
