//! The prediction module (paper §IV-B, eq. 6): will a task work, and if not, what would?
//!
//! A [`Predictor`] owns an immutable MuJoCo model of the cell and the live controller's
//! configuration. [`Predictor::predict`] takes a [`Snapshot`] (joint state and tracked
//! bodies with their velocities) and a [`PredictionSpec`], and rolls the closed loop of the
//! *same* CBF-QP code as the live controller (`hrc_cbf::CbfController`) forward in MuJoCo,
//! one 2 ms control period of two 1 ms physics steps at a time, with the obstacles
//! extrapolated along their tracked velocities:
//!
//! - **feasible** when the tool reaches the goal within the horizon, no arm geom touches
//!   anything, no joint limit is crossed and every clearance holds (1 cm tolerance);
//! - otherwise **infeasible with a reason**: which body touched what and when, how far the
//!   task stayed from its goal and which clearance held it back, which joint hit its limit.
//!
//! When infeasible and relaxation is allowed, the relaxed problem (η free on the relaxable
//! clearances) is rolled out to learn how close the arm must get — a kinematic screen, in
//! which the arm follows the command exactly, at half a MuJoCo period's cost; candidate
//! alternatives (a smaller clearance, a lower speed, both) are derived from it and each is
//! **re-simulated in MuJoCo with the relaxed values as hard limits**; the ones that work
//! are ranked by the size of the relaxation, then by completion time. [`Work`] tells where
//! an answer's time went.
//!
//! Rollouts never touch a live twin: each worker thread owns an `MjData` into which the
//! snapshot is copied, so the same snapshot gives the same answer, bit for bit, with any
//! number of threads.

use std::time::Instant;

use mujoco_rs::prelude::*;
use nalgebra::{Point3, Quaternion, UnitQuaternion, Vector3, Vector6};

use hrc_cbf::{CbfController, Obstacle, QpSolver, Relaxation, RowKind, TaskSpec};
use hrc_config::{BodyPose, CellConfig, SolverChoice, cbf_controller, fill_obstacles, solver_for};
use hrc_kinematics::RobotModel;

use crate::plant::{CellIndex, RobotDynamics, ServoLag, apply_dynamics};
use crate::{Scene, TwinError};

/// The most alternatives one prediction searches for: each costs a verifying rollout,
/// and the prediction benchmark's growth table covers up to this many.
pub const MAX_ALTERNATIVES: usize = 16;

/// The longest horizon, s: a rollout's cost grows with it until the task ends or stalls.
pub const MAX_HORIZON_S: f64 = 60.0;

/// A tracked body at the snapshot's time.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyState {
    /// The rigid body's name (as configured and in the scene).
    pub name: String,
    /// Position, world frame, m.
    pub position_m: [f64; 3],
    /// Orientation, unit quaternion w x y z.
    pub quaternion_wxyz: [f64; 4],
    /// Tracked velocity, world frame, m/s.
    pub velocity_mps: [f64; 3],
}

impl BodyState {
    /// Where a rollout has the body `t_s` after the snapshot: moved along its tracked
    /// velocity, its orientation kept.
    pub fn pose_at(&self, t_s: f64) -> BodyPose {
        let q = self.quaternion_wxyz;
        BodyPose {
            position: Point3::from(self.position_m) + Vector3::from(self.velocity_mps) * t_s,
            rotation: UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3])),
            velocity: Vector3::from(self.velocity_mps),
        }
    }
}

/// The state a prediction starts from.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Joint positions, rad.
    pub q_rad: [f64; 6],
    /// Joint velocities, rad/s.
    pub qd_radps: [f64; 6],
    /// Every tracked body the configuration names (operator and objects).
    pub bodies: Vec<BodyState>,
}

/// What to predict.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictionSpec {
    /// Tool centre point goal, world frame, m.
    pub goal_m: [f64; 3],
    /// Reached within this distance, m.
    pub tolerance_m: f64,
    /// Joint speed scale in force, (0, 1].
    pub speed_scale: f64,
    /// Clearance in force per configured object (configuration order), m.
    pub clearance_m: Vec<f64>,
    /// Simulated window, s.
    pub horizon_s: f64,
    /// Search and verify relaxed alternatives when infeasible.
    pub allow_relaxation: bool,
    /// At most this many alternatives.
    pub max_alternatives: usize,
}

/// Why a task is infeasible.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// Feasible.
    None,
    /// The goal was not reached within the horizon.
    NotConverged,
    /// A hard limit was crossed (joint limit, clearance, separation).
    LimitViolated,
    /// An arm geom touched something.
    Contact,
    /// No command satisfied the hard limits for most of the run.
    QpInfeasible,
}

/// One closed-loop rollout.
#[derive(Debug, Clone, PartialEq)]
pub struct Rollout {
    /// The goal was reached.
    pub reached: bool,
    /// When, s.
    pub time_to_goal_s: Option<f64>,
    /// Distance from the goal at the end, m.
    pub final_error_m: f64,
    /// Smallest arm–object surface distance, per configured object, m.
    pub min_distance_m: Vec<f64>,
    /// Smallest arm–operator surface distance, m.
    pub min_operator_distance_m: f64,
    /// Arm–object surface distance at the last step, per configured object, m.
    pub final_distance_m: Vec<f64>,
    /// Arm–object surface distance at the first step, per configured object, m. An arm
    /// that starts inside an object's clearance (after a relaxed motion) only has to
    /// get no closer.
    pub start_distance_m: Vec<f64>,
    /// Largest η needed per configured object (relaxed rollouts).
    pub max_eta: Vec<f64>,
    /// Contacts seen: (arm geom, other geom, time s), first occurrence of each pair.
    pub contacts: Vec<(String, String, f64)>,
    /// Deepest joint-limit crossing, rad (0 if none).
    pub joint_limit_violation_rad: f64,
    /// Ticks without a QP solution.
    pub qp_failures: usize,
    /// Control periods simulated.
    pub steps: usize,
    /// The run stopped early because the task made no progress for 1 s.
    pub stalled: bool,
    /// A hash of every step's joint positions (determinism checks).
    pub trajectory_hash: u64,
}

/// A verified alternative.
#[derive(Debug, Clone, PartialEq)]
pub struct Alternative {
    /// Clearance per configured object, m.
    pub clearance_m: Vec<f64>,
    /// Speed scale.
    pub speed_scale: f64,
    /// The verifying rollout (hard limits at these values).
    pub rollout: Rollout,
    /// Whether it verified.
    pub feasible: bool,
    /// One sentence for speech.
    pub explanation: String,
}

impl Alternative {
    /// The request `asked` with this alternative's limits in force and no search: what
    /// [`Predictor::trace`] runs to give the path this alternative verified.
    pub fn spec(&self, asked: &PredictionSpec) -> PredictionSpec {
        PredictionSpec {
            clearance_m: self.clearance_m.clone(),
            speed_scale: self.speed_scale,
            allow_relaxation: false,
            ..asked.clone()
        }
    }
}

/// The answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The task works as asked.
    pub feasible: bool,
    /// Why not.
    pub reason: Reason,
    /// One sentence (empty when feasible).
    pub reason_text: String,
    /// The nominal rollout.
    pub rollout: Rollout,
    /// Verified alternatives, best first (only feasible ones).
    pub alternatives: Vec<Alternative>,
    /// Candidates the relaxed search derived. They are verified in the order of their
    /// relaxation's size until no candidate left could make the list; `work.verification`
    /// counts the rollouts that ran.
    pub candidates_tried: usize,
    /// Wall time of the whole answer, ms.
    pub wall_time_ms: f64,
    /// Where the answer's work went.
    pub work: Work,
}

/// One control period of a traced rollout ([`Predictor::trace`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time since the snapshot, s.
    pub t_s: f64,
    /// Joint positions, rad.
    pub q_rad: [f64; 6],
    /// Tool centre point, world frame, m.
    pub tcp_m: [f64; 3],
    /// Distance from the goal, m.
    pub goal_error_m: f64,
    /// Smallest arm–object surface distance over the configured objects, m (∞ without
    /// objects).
    pub object_distance_m: f64,
    /// Arm–operator surface distance, m.
    pub operator_distance_m: f64,
}

/// The nominal rollout alone with its path: what a recorded run is compared with.
#[derive(Debug, Clone, PartialEq)]
pub struct Traced {
    /// The task works as asked (the verdict of [`Predictor::predict`]).
    pub feasible: bool,
    /// Why not.
    pub reason: Reason,
    /// The rollout.
    pub rollout: Rollout,
    /// Every control period of it, from the snapshot on.
    pub points: Vec<TracePoint>,
}

/// The work of one phase of an answer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PhaseWork {
    /// Rollouts run.
    pub rollouts: usize,
    /// Control periods simulated.
    pub periods: usize,
    /// MuJoCo steps taken: [`Work::physics_steps_per_period`] per period, none in the
    /// kinematic relaxed search.
    pub physics_steps: usize,
    /// Time the worker threads spent on it, summed over the threads, ms.
    pub busy_ms: f64,
}

impl PhaseWork {
    fn add(&mut self, periods: usize, physics_steps: usize, busy_ms: f64) {
        self.rollouts += 1;
        self.periods += periods;
        self.physics_steps += physics_steps;
        self.busy_ms += busy_ms;
    }
}

/// Where an answer's time went, phase by phase. The busy times add up to at most
/// `threads` × the wall time; what is left is waiting (a worker with nothing to start).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Work {
    /// The nominal rollout.
    pub nominal: PhaseWork,
    /// The relaxed rollout that tells how far a limit must give, and the candidates
    /// derived from it.
    pub relaxed_search: PhaseWork,
    /// The verifying rollouts of the candidates.
    pub verification: PhaseWork,
    /// Rollouts stopped because they could no longer change the answer: speculative
    /// ones when the nominal task turned out feasible (the relaxed search and
    /// verification start before the nominal verdict is known, so that both cores are
    /// busy from the start), and candidates left once enough had verified. The ones not
    /// yet started are dropped.
    pub cancelled: PhaseWork,
    /// MuJoCo steps per control period.
    pub physics_steps_per_period: usize,
    /// Worker threads.
    pub threads: usize,
}

impl Work {
    /// The phases in order: nominal, relaxed search, verification, cancelled.
    pub fn phases(&self) -> [&PhaseWork; 4] {
        [&self.nominal, &self.relaxed_search, &self.verification, &self.cancelled]
    }

    /// Control periods simulated in all phases.
    pub fn periods(&self) -> usize {
        self.phases().iter().map(|p| p.periods).sum()
    }

    /// MuJoCo steps taken in all phases.
    pub fn physics_steps(&self) -> usize {
        self.phases().iter().map(|p| p.physics_steps).sum()
    }
}

/// Errors of a prediction: bad input, never a verdict from bad data.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PredictError {
    /// A number is not finite.
    NonFinite(&'static str),
    /// Horizon not in (0, 60] s.
    Horizon(f64),
    /// A body the configuration needs is missing from the snapshot.
    MissingBody(String),
    /// A body of the snapshot is not in the scene.
    UnknownBody(String),
    /// Another value out of range.
    Range {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// The goal is outside the configured workspace.
    GoalOutsideWorkspace([f64; 3]),
}

impl std::fmt::Display for PredictError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PredictError::NonFinite(what) => write!(f, "{what} is not finite"),
            PredictError::Horizon(h) => write!(f, "horizon {h} s must be in (0, {MAX_HORIZON_S}]"),
            PredictError::MissingBody(n) => write!(f, "the snapshot has no pose for {n:?}"),
            PredictError::UnknownBody(n) => write!(f, "body {n:?} is not in the scene"),
            PredictError::Range { field, value } => write!(f, "{field} = {value} is out of range"),
            PredictError::GoalOutsideWorkspace(g) => {
                write!(f, "the goal ({:.3}, {:.3}, {:.3}) m is outside the workspace", g[0], g[1], g[2])
            }
        }
    }
}

impl std::error::Error for PredictError {}

/// The cell in MuJoCo, resolved once.
struct TwinModel {
    model: MjModel,
    /// The same model with collision detection off, for every physics step of a control
    /// period but the first (see [`Worker::step_period`]).
    contact_free: MjModel,
    index: CellIndex,
    geom_names: Vec<String>,
    /// Physics steps per control period.
    substeps: usize,
    /// The robot's dynamics the model was made with.
    dynamics: RobotDynamics,
    /// The command latency in physics steps.
    latency_steps: usize,
}

/// The predictor: model, configuration and the number of worker threads.
pub struct Predictor {
    twin: TwinModel,
    cfg: CellConfig,
    template: CbfController,
    threads: usize,
    solver: SolverChoice,
    /// Stop a rollout when the error shrank by less than this over `stall_window_s`.
    stall_window_s: f64,
}

impl std::fmt::Debug for Predictor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Predictor").field("threads", &self.threads).field("solver", &self.solver).finish()
    }
}

impl Predictor {
    /// A predictor for `scene` with the controller's configuration and robot model.
    /// `threads` ≥ 1 workers run candidates in parallel.
    pub fn new(
        scene: &Scene,
        cfg: CellConfig,
        robot: RobotModel,
        threads: usize,
        solver: SolverChoice,
    ) -> Result<Self, TwinError> {
        Self::with_dynamics(scene, cfg, robot, threads, solver, RobotDynamics::NOMINAL)
    }

    /// A predictor whose model of the robot has these dynamics (a calibration fitted to a
    /// log by `hrc calibrate`): masses and damping as the plant applies them, commands
    /// delayed by the latency and followed through the servo's lag in its rollouts.
    pub fn with_dynamics(
        scene: &Scene,
        cfg: CellConfig,
        robot: RobotModel,
        threads: usize,
        solver: SolverChoice,
        dynamics: RobotDynamics,
    ) -> Result<Self, TwinError> {
        dynamics.validate()?;
        let mut model = scene.compile()?;
        let index = CellIndex::resolve(&mut model)?;
        apply_dynamics(&mut model, &index, dynamics.mass_scale, dynamics.damping_scale);
        let latency_steps = (dynamics.latency_s / model.ffi().opt.timestep).round() as usize;
        let substeps = crate::substeps(cfg.cbf.dt_s, model.ffi().opt.timestep)?;
        let ngeom = model.ffi().ngeom as usize;
        let geom_names = (0..ngeom)
            .map(|g| model.id_to_name(MjtObjBase::mjOBJ_GEOM, g).map_or_else(|| format!("geom{g}"), str::to_owned))
            .collect();
        // Every configured body must be a mocap body of the scene.
        let scene_bodies: Vec<&str> = index.mocap.iter().map(|(n, _)| n.as_str()).collect();
        cfg.check_bodies(&scene_bodies).map_err(TwinError::Configuration)?;
        let template = cbf_controller(&cfg, robot).map_err(TwinError::Cbf)?;
        let mut contact_free = model.clone();
        contact_free.opt_mut().disableflags |= MjtDisableBit::mjDSBL_CONTACT as i32;
        // `Worker::step_period` swaps the two under one data: they must agree in layout.
        if !model.is_compatible_with_model(&contact_free) {
            return Err(TwinError::Config { field: "contact-free copy of the scene", value: f64::NAN });
        }
        Ok(Predictor {
            twin: TwinModel { model, contact_free, index, geom_names, substeps, dynamics, latency_steps },
            cfg,
            template,
            threads: threads.max(1),
            solver,
            stall_window_s: 0.5,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &CellConfig {
        &self.cfg
    }

    /// The robot's dynamics the twin models.
    pub fn dynamics(&self) -> RobotDynamics {
        self.twin.dynamics
    }

    /// The robot model the rollouts' controller uses.
    pub fn robot_model(&self) -> &RobotModel {
        self.template.model()
    }

    /// The world position of a site of the scene (pick and place locations).
    pub fn site_position(&self, name: &str) -> Option<[f64; 3]> {
        let id = self.twin.model.name_to_id(MjtObjBase::mjOBJ_SITE, name)?;
        let mut data = MjData::new(&self.twin.model);
        data.forward();
        Some(data.site_xpos()[id])
    }

    /// Sets the number of worker threads (≥ 1).
    pub fn set_threads(&mut self, threads: usize) {
        self.threads = threads.max(1);
    }

    fn validate(&self, snap: &Snapshot, spec: &PredictionSpec) -> Result<(), PredictError> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if !finite(&snap.q_rad) || !finite(&snap.qd_radps) {
            return Err(PredictError::NonFinite("the joint state of the snapshot"));
        }
        for b in &snap.bodies {
            if !finite(&b.position_m) || !finite(&b.quaternion_wxyz) || !finite(&b.velocity_mps) {
                return Err(PredictError::NonFinite("a body pose of the snapshot"));
            }
            if self.twin.index.mocap_id(&b.name).is_none() {
                return Err(PredictError::UnknownBody(b.name.clone()));
            }
        }
        for name in self.cfg.tracked_bodies() {
            if !snap.bodies.iter().any(|b| b.name == name) {
                return Err(PredictError::MissingBody(name.to_owned()));
            }
        }
        if !finite(&spec.goal_m) {
            return Err(PredictError::NonFinite("the goal"));
        }
        if !(spec.horizon_s.is_finite() && spec.horizon_s > 0.0 && spec.horizon_s <= MAX_HORIZON_S) {
            return Err(PredictError::Horizon(spec.horizon_s));
        }
        if !(spec.tolerance_m.is_finite() && spec.tolerance_m > 0.0) {
            return Err(PredictError::Range { field: "tolerance_m", value: spec.tolerance_m });
        }
        if !(spec.speed_scale.is_finite() && spec.speed_scale > 0.0 && spec.speed_scale <= 1.0) {
            return Err(PredictError::Range { field: "speed_scale", value: spec.speed_scale });
        }
        if spec.max_alternatives > MAX_ALTERNATIVES {
            return Err(PredictError::Range { field: "max_alternatives", value: spec.max_alternatives as f64 });
        }
        if spec.clearance_m.len() != self.cfg.obstacles.len() {
            return Err(PredictError::Range { field: "clearance_m (count)", value: spec.clearance_m.len() as f64 });
        }
        for (c, o) in spec.clearance_m.iter().zip(&self.cfg.obstacles) {
            if !(c.is_finite() && *c >= o.min_clearance_m) || (*c < o.clearance_m && !o.relaxable) {
                return Err(PredictError::Range { field: "clearance_m", value: *c });
            }
        }
        if !self.cfg.goal_in_workspace(&Point3::from(spec.goal_m)) {
            return Err(PredictError::GoalOutsideWorkspace(spec.goal_m));
        }
        Ok(())
    }

    /// Predicts the task from the snapshot; see the module documentation.
    pub fn predict(&self, snap: &Snapshot, spec: &PredictionSpec) -> Result<Prediction, PredictError> {
        let start = Instant::now();
        self.validate(snap, spec)?;
        let nominal =
            Candidate { clearance_m: spec.clearance_m.clone(), speed_scale: spec.speed_scale, relax: Relaxation::Off };
        let any_relaxable = self.cfg.obstacles.iter().any(|o| o.relaxable);
        let search = spec.allow_relaxation && spec.max_alternatives > 0 && any_relaxable;
        let (runs, candidates, work) = self.run_pipeline(snap, spec, nominal, search);
        // The nominal rollout is never cancelled.
        let nominal_run = runs[0].clone().unwrap_or_default();
        let (feasible, reason, reason_text) = self.verdict(&nominal_run, spec);
        let mut prediction = Prediction {
            feasible,
            reason,
            reason_text,
            rollout: nominal_run,
            alternatives: Vec::new(),
            candidates_tried: 0,
            wall_time_ms: 0.0,
            work,
        };
        if !feasible && spec.allow_relaxation && spec.max_alternatives > 0 {
            if search {
                // Candidates not verified (verification stopped once they could no longer
                // make the list) are left out.
                prediction.candidates_tried = candidates.len();
                let mut alts: Vec<Alternative> = candidates
                    .into_iter()
                    .zip(runs.into_iter().skip(2))
                    .filter_map(|(c, r)| Some((c, r?)))
                    .map(|(c, r)| {
                        let ok = self.verifies(spec, &c, &r);
                        let explanation = self.explain(spec, &c, &r);
                        Alternative {
                            clearance_m: c.clearance_m,
                            speed_scale: c.speed_scale,
                            rollout: r,
                            feasible: ok,
                            explanation,
                        }
                    })
                    .filter(|a| a.feasible)
                    .collect();
                alts.sort_by(|a, b| {
                    let size = |a: &Alternative| Self::relaxation_size(spec, &a.clearance_m, a.speed_scale);
                    let (ra, rb) = (size(a), size(b));
                    ra.total_cmp(&rb).then(
                        a.rollout
                            .time_to_goal_s
                            .unwrap_or(f64::INFINITY)
                            .total_cmp(&b.rollout.time_to_goal_s.unwrap_or(f64::INFINITY)),
                    )
                });
                alts.truncate(spec.max_alternatives);
                if alts.is_empty() {
                    prediction.reason_text.push_str(" No relaxation I am allowed to make would help.");
                }
                prediction.alternatives = alts;
            } else if !any_relaxable {
                prediction.reason_text.push_str(" None of the limits involved may be relaxed.");
            }
        }
        prediction.wall_time_ms = start.elapsed().as_secs_f64() * 1e3;
        Ok(prediction)
    }

    /// The nominal rollout of `spec` from `snap` with the tool path and distances of every
    /// control period, on the calling thread; the same rollout and verdict as
    /// [`Predictor::predict`]'s nominal one (no relaxed search, no alternatives).
    pub fn trace(&self, snap: &Snapshot, spec: &PredictionSpec) -> Result<Traced, PredictError> {
        self.validate(snap, spec)?;
        let nominal =
            Candidate { clearance_m: spec.clearance_m.clone(), speed_scale: spec.speed_scale, relax: Relaxation::Off };
        let mut points = Vec::with_capacity((spec.horizon_s / self.cfg.cbf.dt_s).round() as usize + 1);
        let rollout = Worker::new(self)
            .rollout(self, snap, spec, &nominal, None, Some(&mut points))
            .unwrap_or_else(|_| unreachable!("a rollout without a stop flag runs to its end"));
        let (feasible, reason, _) = self.verdict(&rollout, spec);
        Ok(Traced { feasible, reason, rollout, points })
    }

    /// Relative size of a relaxation: clearance given up (fraction of nominal, summed) plus
    /// speed given up.
    fn relaxation_size(spec: &PredictionSpec, clearance_m: &[f64], speed_scale: f64) -> f64 {
        let clearance: f64 = clearance_m
            .iter()
            .zip(&spec.clearance_m)
            .map(|(c, n)| if *n > 0.0 { ((n - c) / n).max(0.0) } else { 0.0 })
            .sum();
        clearance + (spec.speed_scale - speed_scale).max(0.0) / spec.speed_scale
    }

    /// The size of a candidate's relaxation, the answer's ranking key.
    fn candidate_size(spec: &PredictionSpec, c: &Candidate) -> f64 {
        Self::relaxation_size(spec, &c.clearance_m, c.speed_scale)
    }

    /// Whether candidate `c`'s rollout `r` verifies it: the verdict with its relaxed
    /// clearances as the limits in force.
    fn verifies(&self, spec: &PredictionSpec, c: &Candidate, r: &Rollout) -> bool {
        self.verdict(r, &PredictionSpec { clearance_m: c.clearance_m.clone(), ..spec.clone() }).0
    }

    fn verdict(&self, r: &Rollout, spec: &PredictionSpec) -> (bool, Reason, String) {
        const TOL: f64 = 0.01;
        if let Some((arm, other, t)) = r.contacts.first() {
            return (
                false,
                Reason::Contact,
                format!("My {} would touch the {} after {:.1} seconds.", speak(arm), speak(other), t),
            );
        }
        if r.joint_limit_violation_rad > 1e-6 {
            return (false, Reason::LimitViolated, "A joint would run into its limit.".to_owned());
        }
        if r.min_operator_distance_m < self.cfg.operator.separation_m - TOL {
            return (
                false,
                Reason::LimitViolated,
                format!(
                    "I would come within {:.0} centimetres of you; I keep {:.0}.",
                    r.min_operator_distance_m.max(0.0) * 100.0,
                    self.cfg.operator.separation_m * 100.0
                ),
            );
        }
        for (k, o) in self.cfg.obstacles.iter().enumerate() {
            let start = r.start_distance_m.get(k).copied().unwrap_or(f64::INFINITY);
            if r.min_distance_m[k] < spec.clearance_m[k].min(start) - TOL {
                return (
                    false,
                    Reason::LimitViolated,
                    format!(
                        "I would come within {:.0} centimetres of the {}; I must keep {:.0}.",
                        r.min_distance_m[k].max(0.0) * 100.0,
                        speak(&o.body),
                        spec.clearance_m[k] * 100.0
                    ),
                );
            }
        }
        if !r.reached {
            // Which limit held the task back: the one the arm ended up against.
            // The object the arm came closest to its clearance, if within 5 cm of it.
            let mut blocker = None;
            let mut best = 0.05;
            for (k, o) in self.cfg.obstacles.iter().enumerate() {
                let margin = r.min_distance_m[k] - spec.clearance_m[k];
                if margin < best {
                    best = margin;
                    blocker =
                        Some(format!("{:.0} centimetres from the {}", spec.clearance_m[k] * 100.0, speak(&o.body)));
                }
            }
            if blocker.is_none() && r.min_operator_distance_m < self.cfg.operator.separation_m + 0.05 {
                blocker = Some(format!("{:.0} centimetres from you", self.cfg.operator.separation_m * 100.0));
            }
            let why = match blocker {
                Some(b) => format!(" because I have to keep {b}"),
                None if r.qp_failures > r.steps / 2 => " because no motion satisfies my limits".to_owned(),
                None => String::new(),
            };
            let reason = if r.qp_failures > r.steps / 2 { Reason::QpInfeasible } else { Reason::NotConverged };
            return (
                false,
                reason,
                format!("I cannot reach the goal{why}: I would stop {:.0} centimetres short.", r.final_error_m * 100.0),
            );
        }
        (true, Reason::None, String::new())
    }

    fn explain(&self, spec: &PredictionSpec, c: &Candidate, r: &Rollout) -> String {
        let mut parts = Vec::new();
        for (k, o) in self.cfg.obstacles.iter().enumerate() {
            if c.clearance_m[k] < spec.clearance_m[k] - 1e-9 {
                parts.push(format!("keep {:.0} centimetres from the {}", c.clearance_m[k] * 100.0, speak(&o.body)));
            }
        }
        if c.speed_scale < spec.speed_scale - 1e-9 {
            parts.push(format!("move at {:.0} percent speed", c.speed_scale * 100.0));
        }
        let t = r.time_to_goal_s.map_or(String::new(), |t| format!("; it would take about {:.0} seconds", t.max(1.0)));
        format!("I can do it if I {}{t}. Shall I?", parts.join(" and "))
    }

    /// Candidates from the relaxed rollout (paper eq. 6). For each relaxable object the
    /// relaxed run tells two clearances: the distance it ended at, next to the goal (an
    /// upper estimate of what the task needs), and the closest it came on the way (a
    /// lower one). Candidates: the upper estimate, the midpoint, the lower one, and each
    /// bound 2 cm further (rounded down to a centimetre, never below the floor, duplicates
    /// dropped), each also at 40 % speed, and 40 % speed alone when something moves;
    /// the first `max_alternatives + 1` of them are kept, sorted by the size of their
    /// relaxation (the answer's ranking) for verification.
    fn candidates(&self, spec: &PredictionSpec, relaxed: &Rollout, moving: bool) -> Vec<Candidate> {
        let cm = |v: f64| (v * 100.0).floor() / 100.0;
        let pick = |f: &dyn Fn(f64, f64, f64) -> f64| -> Vec<f64> {
            self.cfg
                .obstacles
                .iter()
                .enumerate()
                .map(|(k, o)| {
                    let nominal = spec.clearance_m[k];
                    let hi = relaxed.final_distance_m[k].min(nominal);
                    let lo = relaxed.min_distance_m[k].min(hi);
                    if !o.relaxable || relaxed.min_distance_m[k] >= nominal - 1e-3 {
                        nominal
                    } else {
                        cm(f(hi, lo, nominal) - 0.005).clamp(o.min_clearance_m, nominal)
                    }
                })
                .collect()
        };
        let mut clearances: Vec<Vec<f64>> = Vec::new();
        for c in [
            pick(&|hi, _, _| hi),
            pick(&|hi, lo, _| 0.5 * (hi + lo)),
            pick(&|_, lo, _| lo),
            pick(&|hi, _, _| hi - 0.02),
            pick(&|_, lo, _| lo - 0.02),
        ] {
            if c != spec.clearance_m && !clearances.contains(&c) {
                clearances.push(c);
            }
        }
        let slow = (spec.speed_scale * 0.4).max(self.cfg.limits.speed_scale_min);
        let mut out = Vec::new();
        for c in &clearances {
            out.push(Candidate { clearance_m: c.clone(), speed_scale: spec.speed_scale, relax: Relaxation::Off });
            if slow < spec.speed_scale {
                out.push(Candidate { clearance_m: c.clone(), speed_scale: slow, relax: Relaxation::Off });
            }
        }
        // Slowing down alone only helps against something that moves.
        if slow < spec.speed_scale && moving {
            out.insert(
                out.len().min(2),
                Candidate { clearance_m: spec.clearance_m.clone(), speed_scale: slow, relax: Relaxation::Off },
            );
        }
        // Verifying costs a rollout each: the most promising first, one spare.
        out.truncate(spec.max_alternatives.max(1) + 1);
        // Verified in the order of the answer's ranking, so that verification can stop as
        // soon as no candidate left could make the list (see `run_pipeline`).
        out.sort_by(|a, b| Self::candidate_size(spec, a).total_cmp(&Self::candidate_size(spec, b)));
        out
    }

    /// Runs the nominal rollout and, when `search`, the relaxed one, on the worker
    /// threads; as soon as the relaxed one is done its candidates join the queue, so that
    /// their verification overlaps the nominal rollout. When the nominal turns out
    /// feasible no further candidate is started and the ones under way stop at their next
    /// check (every [`CANCEL_CHECK_PERIODS`] periods); the same happens to the candidates
    /// left once enough have verified and none of them could rank among the kept ones.
    /// Returns the rollouts in job order (nominal, relaxed, candidates…; `None` for the
    /// ones stopped or never started), the candidates and the work done.
    fn run_pipeline(
        &self,
        snap: &Snapshot,
        spec: &PredictionSpec,
        nominal: Candidate,
        search: bool,
    ) -> (Vec<Option<Rollout>>, Vec<Candidate>, Work) {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::sync::{Condvar, Mutex};
        struct Queue {
            jobs: Vec<Candidate>,
            results: Vec<Option<Rollout>>,
            next: usize,
            in_flight: usize,
            expanded: bool,
            cancelled: bool,
            work: Work,
            /// Relaxation sizes of the candidates verified feasible so far.
            verified_sizes: Vec<f64>,
        }
        let mut jobs = vec![nominal.clone()];
        if search {
            jobs.push(Candidate { relax: Relaxation::On, ..nominal });
        }
        let n = jobs.len();
        let queue = Mutex::new(Queue {
            jobs,
            results: vec![None; n],
            next: 0,
            in_flight: 0,
            expanded: !search,
            cancelled: false,
            verified_sizes: Vec::new(),
            work: Work {
                physics_steps_per_period: self.twin.substeps,
                threads: self.threads.max(1),
                ..Work::default()
            },
        });
        // Set with `Queue::cancelled`, read by the rollouts under way without the lock.
        let stop = AtomicBool::new(false);
        let changed = Condvar::new();
        let moving = snap.bodies.iter().any(|b| b.velocity_mps.iter().any(|v| v.abs() > 1e-3));
        let lock = || queue.lock().unwrap_or_else(|p| p.into_inner());
        let work = || {
            let mut w = Worker::new(self);
            loop {
                let (i, job) = {
                    let mut q = lock();
                    loop {
                        if !q.cancelled && q.next < q.jobs.len() {
                            let i = q.next;
                            q.next += 1;
                            q.in_flight += 1;
                            break (i, q.jobs[i].clone());
                        }
                        if q.in_flight == 0 && (q.expanded || q.cancelled) {
                            return;
                        }
                        q = changed.wait(q).unwrap_or_else(|p| p.into_inner());
                    }
                };
                let started = Instant::now();
                // The nominal rollout is never stopped: it is what decides.
                let r = w.rollout(self, snap, spec, &job, (i > 0).then_some(&stop), None);
                let busy_ms = started.elapsed().as_secs_f64() * 1e3;
                let mut q = lock();
                let phase = match i {
                    _ if r.is_err() => &mut q.work.cancelled,
                    0 => &mut q.work.nominal,
                    1 if search => &mut q.work.relaxed_search,
                    _ => &mut q.work.verification,
                };
                let periods = r.as_ref().map_or_else(|periods| *periods, |r| r.steps);
                let per_period = if job.relax == Relaxation::On { 0 } else { self.twin.substeps };
                phase.add(periods, periods * per_period, busy_ms);
                let Ok(r) = r else {
                    q.in_flight -= 1;
                    changed.notify_all();
                    continue;
                };
                if i == 0 && self.verdict(&r, spec).0 {
                    q.cancelled = true;
                    stop.store(true, Ordering::Relaxed);
                }
                if i == 1 && !q.expanded {
                    let more = self.candidates(spec, &r, moving);
                    q.results.extend(std::iter::repeat_n(None, more.len()));
                    q.jobs.extend(more);
                    q.expanded = true;
                }
                if i >= n && !q.cancelled {
                    if self.verifies(spec, &q.jobs[i], &r) {
                        let size = Self::candidate_size(spec, &q.jobs[i]);
                        q.verified_sizes.push(size);
                        q.verified_sizes.sort_by(f64::total_cmp);
                    }
                    // Enough verified, and every candidate not done yet ranks below the
                    // last one the answer keeps (strictly: a tie is decided by time):
                    // the rest cannot change the answer.
                    if let Some(&last_kept) = q.verified_sizes.get(spec.max_alternatives.saturating_sub(1))
                        && (n..q.jobs.len())
                            .filter(|&j| j != i && q.results[j].is_none())
                            .all(|j| Self::candidate_size(spec, &q.jobs[j]) > last_kept)
                    {
                        q.cancelled = true;
                        stop.store(true, Ordering::Relaxed);
                    }
                }
                q.results[i] = Some(r);
                q.in_flight -= 1;
                changed.notify_all();
            }
        };
        let threads = self.threads.max(1);
        if threads == 1 {
            work();
        } else {
            std::thread::scope(|s| {
                for _ in 0..threads {
                    s.spawn(work);
                }
            });
        }
        let q = queue.into_inner().unwrap_or_else(|p| p.into_inner());
        let candidates = q.jobs[n.min(q.jobs.len())..].to_vec();
        let results = q.results;
        (results, candidates, q.work)
    }
}

impl Default for Rollout {
    fn default() -> Self {
        Rollout {
            reached: false,
            time_to_goal_s: None,
            final_error_m: f64::INFINITY,
            min_distance_m: Vec::new(),
            min_operator_distance_m: f64::INFINITY,
            final_distance_m: Vec::new(),
            start_distance_m: Vec::new(),
            max_eta: Vec::new(),
            contacts: Vec::new(),
            joint_limit_violation_rad: 0.0,
            qp_failures: 0,
            steps: 0,
            stalled: false,
            trajectory_hash: 0,
        }
    }
}

/// How often a speculative rollout looks whether it is still wanted, periods (0.1 s of
/// simulated time; an atomic load, far below a period's cost).
const CANCEL_CHECK_PERIODS: usize = 50;

/// Speakable name of a body or geom ("upper_arm" → "upper arm").
fn speak(name: &str) -> String {
    name.replace('_', " ")
}

#[derive(Debug, Clone, PartialEq)]
struct Candidate {
    clearance_m: Vec<f64>,
    speed_scale: f64,
    relax: Relaxation,
}

/// One worker's mutable state: its own MuJoCo data, controller and solver, and the
/// commands in flight.
struct Worker<'m> {
    data: MjData<&'m MjModel>,
    ctl: CbfController,
    solver: Box<dyn QpSolver + Send>,
    obstacles: Vec<Obstacle>,
    /// The commands of the last `latency_steps` physics steps, oldest at `delay_head`.
    delay: Vec<[f64; 6]>,
    delay_head: usize,
    /// The joint servo's response to the command in force.
    lag: ServoLag,
}

impl<'m> Worker<'m> {
    /// One control period: the command held over the physics steps, each limited to what
    /// the servo's torque allows. Collisions are detected in the first step only, at the
    /// period's start; the later steps use the contact-free copy of the model. A rollout
    /// ends at its first arm contact, so contact forces never shape one beyond the period
    /// in which it is found, and detecting once per 2 ms period instead of once per 1 ms
    /// step halves the cost of MuJoCo's collision pipeline (see the prediction benchmark).
    ///
    /// Each new (arm geom, other geom) pair in contact is appended to `contacts` with
    /// the time `t_s`.
    fn step_period(
        &mut self,
        twin: &'m TwinModel,
        command_radps: &Vector6<f64>,
        contacts: &mut Vec<(String, String, f64)>,
        t_s: f64,
    ) {
        for s in 0..twin.substeps {
            let mut desired: [f64; 6] = std::array::from_fn(|i| command_radps[i]);
            if !self.delay.is_empty() {
                // The command takes effect `latency_steps` physics steps after it is sent.
                std::mem::swap(&mut desired, &mut self.delay[self.delay_head]);
                self.delay_head = (self.delay_head + 1) % self.delay.len();
            }
            self.lag.follow(&mut desired);
            for (i, d) in desired.iter().enumerate() {
                let qvel = self.data.qvel()[twin.index.dof_adr[i]];
                self.data.ctrl_mut()[twin.index.actuator[i]] = twin.index.servo(i, *d, qvel);
            }
            if s == 0 {
                self.data.step();
                for con in self.data.contact() {
                    let [g1, g2] = [con.geom[0] as usize, con.geom[1] as usize];
                    let (arm, other) = match (twin.index.geom_is_arm[g1], twin.index.geom_is_arm[g2]) {
                        (true, false) => (g1, g2),
                        (false, true) => (g2, g1),
                        _ => continue,
                    };
                    let (a, o) = (&twin.geom_names[arm], &twin.geom_names[other]);
                    if !contacts.iter().any(|(ca, co, _)| (ca, co) == (a, o)) {
                        contacts.push((a.clone(), o.clone(), t_s));
                    }
                }
                continue;
            }
            // SAFETY: `contact_free` is a copy of the data's model that differs only in a
            // disable flag; `Predictor::new` checked that the two have the same layout.
            let own = unsafe { self.data.swap_model_unchecked(&twin.contact_free) };
            self.data.step();
            // SAFETY: as above, swapping the data's own model back.
            unsafe { self.data.swap_model_unchecked(own) };
        }
    }

    fn new(p: &'m Predictor) -> Self {
        Worker {
            data: MjData::new(&p.twin.model),
            ctl: p.template.clone(),
            solver: solver_for(p.solver, &p.template),
            obstacles: Vec::with_capacity(p.cfg.obstacles.len() + 1),
            delay: vec![[0.0; 6]; p.twin.latency_steps],
            delay_head: 0,
            lag: ServoLag::new(p.twin.dynamics.servo_time_constant_s, p.twin.model.ffi().opt.timestep),
        }
    }

    /// One closed-loop rollout of candidate `c`; the periods simulated, as an error, when
    /// `stop` was set before it ended (checked every [`CANCEL_CHECK_PERIODS`] periods).
    /// With `trace`, every period is appended to it.
    fn rollout(
        &mut self,
        p: &'m Predictor,
        snap: &Snapshot,
        spec: &PredictionSpec,
        c: &Candidate,
        stop: Option<&std::sync::atomic::AtomicBool>,
        mut trace: Option<&mut Vec<TracePoint>>,
    ) -> Result<Rollout, usize> {
        let twin = &p.twin;
        let cfg = &p.cfg;
        let dt = cfg.cbf.dt_s;
        // Copy the snapshot into this worker's data.
        self.data.reset();
        for i in 0..6 {
            self.data.qpos_mut()[twin.index.qpos_adr[i]] = snap.q_rad[i];
            self.data.qvel_mut()[twin.index.dof_adr[i]] = snap.qd_radps[i];
        }
        let body = |name: &str| snap.bodies.iter().find(|b| b.name == name);
        let mocap_of = |name: &str| twin.index.mocap_id(name);
        for b in &snap.bodies {
            if let Some(m) = mocap_of(&b.name) {
                self.data.mocap_pos_mut()[m] = b.position_m;
                self.data.mocap_quat_mut()[m] = b.quaternion_wxyz;
            }
        }
        self.data.forward();
        self.ctl.set_previous_command(&Vector6::from_row_slice(&snap.qd_radps));
        // Every rollout starts like a fresh solver, whichever worker runs it, with the
        // commands in flight those that kept the arm at its velocity.
        self.solver.reset();
        self.delay.fill(snap.qd_radps);
        self.delay_head = 0;
        self.lag.settle(&snap.qd_radps);

        let n_obj = cfg.obstacles.len();
        let mut r = Rollout {
            min_distance_m: vec![f64::INFINITY; n_obj],
            final_distance_m: vec![f64::INFINITY; n_obj],
            start_distance_m: vec![f64::INFINITY; n_obj],
            max_eta: vec![0.0; n_obj],
            trajectory_hash: 0xcbf2_9ce4_8422_2325,
            ..Rollout::default()
        };
        let task = TaskSpec { goal_world_m: Some(Point3::from(spec.goal_m)), speed_scale: c.speed_scale };
        let steps = (spec.horizon_s / dt).round() as usize;
        let window = (p.stall_window_s / dt).round() as usize;
        let mut window_start_error = f64::INFINITY;
        // `validate` made sure that every configured body is in the snapshot and in the
        // scene, so this keeps the configuration's order (the index `fill_obstacles` uses).
        let tracked: Vec<(&BodyState, usize)> =
            cfg.tracked_bodies().filter_map(|n| body(n).and_then(|b| mocap_of(n).map(|m| (b, m)))).collect();
        for k in 0..steps {
            if k % CANCEL_CHECK_PERIODS == 0 && stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Relaxed)) {
                return Err(k);
            }
            let t = k as f64 * dt;
            // Obstacles extrapolated along their tracked velocities.
            let data = &mut self.data;
            fill_obstacles(
                cfg,
                &c.clearance_m,
                |i| {
                    let (b, m) = tracked[i];
                    let pose = b.pose_at(t);
                    data.mocap_pos_mut()[m] = pose.position.into();
                    pose
                },
                &mut self.obstacles,
            );
            let q = Vector6::from_fn(|i, _| self.data.qpos()[twin.index.qpos_adr[i]]);
            for v in q.iter() {
                r.trajectory_hash = (r.trajectory_hash ^ v.to_bits()).wrapping_mul(0x0100_0000_01b3);
            }
            let out = self.ctl.step(&q, &task, &self.obstacles, c.relax, self.solver.as_mut());
            if !out.status.is_solved() {
                r.qp_failures += 1;
            }
            r.final_distance_m.fill(f64::INFINITY);
            let mut operator_m = f64::INFINITY;
            for row in self.ctl.rows() {
                match row.kind {
                    RowKind::Obstacle if row.body >= 1 => {
                        let j = row.body as usize - 1;
                        r.min_distance_m[j] = r.min_distance_m[j].min(row.distance_m);
                        r.final_distance_m[j] = r.final_distance_m[j].min(row.distance_m);
                    }
                    RowKind::Operator => operator_m = operator_m.min(row.distance_m),
                    _ => {}
                }
            }
            r.min_operator_distance_m = r.min_operator_distance_m.min(operator_m);
            if let Some(points) = trace.as_deref_mut() {
                points.push(TracePoint {
                    t_s: t,
                    q_rad: q.into(),
                    tcp_m: self.ctl.kinematics().tcp_world.into(),
                    goal_error_m: out.task_error_m,
                    object_distance_m: r.final_distance_m.iter().copied().fold(f64::INFINITY, f64::min),
                    operator_distance_m: operator_m,
                });
            }
            if k == 0 {
                r.start_distance_m.clone_from(&r.final_distance_m);
            }
            for (j, e) in self.ctl.eta().iter().enumerate().skip(1).take(n_obj) {
                r.max_eta[j - 1] = r.max_eta[j - 1].max(*e);
            }
            for i in 0..6 {
                let over = (self.ctl.model().q_min_rad[i] - q[i]).max(q[i] - self.ctl.model().q_max_rad[i]);
                r.joint_limit_violation_rad = r.joint_limit_violation_rad.max(over.max(0.0));
            }
            r.final_error_m = out.task_error_m;
            r.steps = k + 1;
            if out.task_error_m <= spec.tolerance_m {
                r.reached = true;
                r.time_to_goal_s = Some(t);
                break;
            }
            if k % window == 0 {
                // Less progress than half the tolerance per window: a run that reaches the
                // goal shrinks its error faster than that until it is within tolerance.
                if window_start_error - out.task_error_m < cfg.watchdog.stall_progress_m.max(0.5 * spec.tolerance_m)
                    && k > 0
                {
                    r.stalled = true;
                    break;
                }
                window_start_error = out.task_error_m;
            }
            if c.relax == Relaxation::On {
                // The relaxed search is a kinematic screen: it only tells how far a limit
                // must give, so the arm follows the command exactly (q ← q + u Δt) and
                // MuJoCo is not stepped. Every candidate derived from it is verified in
                // MuJoCo, contacts and servo limits included.
                for i in 0..6 {
                    self.data.qpos_mut()[twin.index.qpos_adr[i]] += out.qd_radps[i] * dt;
                    self.data.qvel_mut()[twin.index.dof_adr[i]] = out.qd_radps[i];
                }
            } else {
                self.step_period(twin, &out.qd_radps, &mut r.contacts, t + dt);
            }
            if !r.contacts.is_empty() {
                break;
            }
        }
        Ok(r)
    }
}
