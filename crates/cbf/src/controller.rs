//! Assembly of the CBF-QP (written out in the crate documentation) for one control tick.
//!
//! Decision variables `x = [u (6), δ (1 if a goal is set), η (one per relaxable obstacle,
//! relaxation search only)]`; cost `‖u‖² + l δ² + l_η ‖η‖²` with `l_η = 10⁻³ l` (the
//! paper's eq. 6 weighs both with `l`; see [`RELAXATION_WEIGHT_RATIO`]).
//!
//! | row | barrier `h` | constraint |
//! | --- | --- | --- |
//! | position task | `−ρ_p ‖x − x_goal‖²` | `∇h J u + δ ≥ −γ_p h` |
//! | joint limit i | `ρ_l (q⁺−q)(q−q⁻)/(q⁺−q⁻)` | `h'(q_i) u_i ≥ −γ_l h` (hard) |
//! | obstacle o, capsule c (closest axis point, and the ends of the stretch within 3 mm of it) | `ρ_s ((d + R)² − (D + R)²)` | `∇h J u + η_o ≥ −γ_s h − ∂h/∂t` |
//! | operator, capsule c | same, D = separation | hard, never relaxed |
//! | plane k, capsule c | `n·p − r − offset` | `n J u ≥ −γ_w h` (hard) |
//! | box | — | `max(−s q̇max, u⁻ − a Δt) ≤ u ≤ min(s q̇max, u⁻ + a Δt)` |
//!
//! For obstacles, `d` is the distance between the capsule's surface and the obstacle's,
//! `D` the clearance in force, and `R` a reference radius: the capsule's radius, plus
//! the obstacle's radius for spheres. For the tool point and a sphere this is exactly
//! `ρ_s (‖x − x_obs‖² − D_min²)` with `D_min` measured between centres.
//!
//! **Correction to the paper.** The paper prints `h_safe = −ρ_s (d² − D_min²)`, which is
//! negative (unsafe) where the distance exceeds `D_min`; the safe set is "distance ≥
//! D_min", so the barrier here has the opposite sign. For a moving obstacle with tracked
//! velocity `v`, `∂h/∂t = −2 ρ_s (d + R) n·v` (`n`: unit normal from the obstacle to the
//! capsule's closest point), i.e. `−2 ρ_s (x − x_obs)·ẋ_obs` in the paper's point case.
//!
//! If the problem is infeasible with the acceleration bounds, it is solved again without
//! them (stopping hard is better than violating a barrier); if it is still infeasible, or
//! the solver fails, or any input is not finite, the command is zero velocity.

use nalgebra::{Matrix3x6, Point3, Vector3, Vector6};

use hrc_kinematics::{DOF, KinematicsData, RobotModel};

use crate::geometry::{Shape, flat_stretch, segment_proximity};
use crate::qp::{CapacityError, Qp, QpSolver, QpStatus, dot};

/// The most decision variables a tick assembles (a row is built on the stack): 6 joint
/// velocities, the task slack and one η per obstacle, so at most 57 obstacles;
/// [`CbfController::new`] refuses more. Rows have no fixed bound: the QP and the dense
/// solver are sized from [`CbfController::capacity`].
pub const MAX_VARIABLES: usize = 64;

/// Weight of η relative to δ in the relaxation search.
pub const RELAXATION_WEIGHT_RATIO: f64 = 1e-3;

/// Gains and limits of the CBF-QP. There is no `Default`: every safety-relevant value
/// must come from configuration. [`CbfParams::validate`] names a bad field.
#[derive(Debug, Clone, PartialEq)]
pub struct CbfParams {
    /// ρ_p of the position task (paper: 5).
    pub rho_task: f64,
    /// ρ_l of the joint-limit barriers (paper: 1).
    pub rho_joint: f64,
    /// ρ_s of the obstacle and operator barriers (paper: 10).
    pub rho_obstacle: f64,
    /// Class-K gain of the task, α(h) = γ h (paper: 1).
    pub gamma_task: f64,
    /// Class-K gain of the joint limits.
    pub gamma_joint: f64,
    /// Class-K gain of obstacles and operator.
    pub gamma_obstacle: f64,
    /// Class-K gain of the workspace planes.
    pub gamma_workspace: f64,
    /// Weight l of the slacks.
    pub slack_weight: f64,
    /// Control period, s.
    pub dt_s: f64,
    /// Joint acceleration bound, rad/s².
    pub accel_max_radps2: f64,
    /// Workspace half-spaces every moving capsule must stay in.
    pub planes: Vec<Plane>,
    /// Which capsules keep the clearance to objects (the operator separation always
    /// applies to every capsule).
    pub object_capsules: CapsuleGuard,
}

/// Which link capsules get obstacle rows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CapsuleGuard {
    /// Every capsule of the arm (this project's default).
    All,
    /// Only the tool, as in the paper (the end-effector position alone).
    ToolOnly,
}

/// A half-space `normal · p ≥ offset_m` (normal of unit length, world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal pointing into the allowed side.
    pub normal: Vector3<f64>,
    /// Offset, m.
    pub offset_m: f64,
}

/// A configuration value out of its range.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
    /// What is required.
    pub requirement: &'static str,
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} = {} is invalid: must be {}", self.field, self.value, self.requirement)
    }
}

impl std::error::Error for ParamError {}

impl CbfParams {
    /// Checks every field.
    pub fn validate(&self) -> Result<(), ParamError> {
        let positive = [
            ("rho_task", self.rho_task),
            ("rho_joint", self.rho_joint),
            ("rho_obstacle", self.rho_obstacle),
            ("gamma_task", self.gamma_task),
            ("gamma_joint", self.gamma_joint),
            ("gamma_obstacle", self.gamma_obstacle),
            ("gamma_workspace", self.gamma_workspace),
            ("slack_weight", self.slack_weight),
            ("dt_s", self.dt_s),
            ("accel_max_radps2", self.accel_max_radps2),
        ];
        for (field, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ParamError { field, value, requirement: "finite and > 0" });
            }
        }
        for p in &self.planes {
            let n = p.normal.norm();
            if !(n.is_finite() && (n - 1.0).abs() < 1e-6) {
                return Err(ParamError { field: "planes.normal", value: n, requirement: "a unit vector" });
            }
            if !p.offset_m.is_finite() {
                return Err(ParamError { field: "planes.offset_m", value: p.offset_m, requirement: "finite" });
            }
        }
        Ok(())
    }
}

/// The scalar gains of [`CbfParams`], copied for use while rows are pushed.
#[derive(Debug, Clone, Copy)]
struct ScalarParams {
    rho_task: f64,
    rho_joint: f64,
    rho_obstacle: f64,
    gamma_task: f64,
    gamma_joint: f64,
    gamma_obstacle: f64,
    gamma_workspace: f64,
    slack_weight: f64,
    dt_s: f64,
    accel_max_radps2: f64,
}

impl ScalarParams {
    fn of(p: &CbfParams) -> Self {
        ScalarParams {
            rho_task: p.rho_task,
            rho_joint: p.rho_joint,
            rho_obstacle: p.rho_obstacle,
            gamma_task: p.gamma_task,
            gamma_joint: p.gamma_joint,
            gamma_obstacle: p.gamma_obstacle,
            gamma_workspace: p.gamma_workspace,
            slack_weight: p.slack_weight,
            dt_s: p.dt_s,
            accel_max_radps2: p.accel_max_radps2,
        }
    }
}

/// What an obstacle is, which decides whether its clearance may ever be relaxed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ObstacleKind {
    /// An object (the TurtleBot): its clearance is relaxable if configured so.
    Object,
    /// The tracked operator: the separation is a hard limit, never relaxed.
    Operator,
}

/// An obstacle as the controller sees it this tick.
#[derive(Debug, Clone, PartialEq)]
pub struct Obstacle {
    /// Index reported in the control status.
    pub id: i16,
    /// Object or operator.
    pub kind: ObstacleKind,
    /// Shape and pose, world frame.
    pub shape: Shape,
    /// Tracked velocity, m/s, world frame.
    pub velocity_mps: Vector3<f64>,
    /// Clearance in force between arm and obstacle surfaces, m (≥ 0).
    pub clearance_m: f64,
    /// Whether the configuration lets the relaxation search give on this clearance.
    /// Ignored (treated as false) for the operator.
    pub relaxable: bool,
}

/// The task in force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    /// Tool centre point goal, world frame, m; `None` holds position (no task row).
    pub goal_world_m: Option<Point3<f64>>,
    /// Scale of the joint speed limits, (0, 1].
    pub speed_scale: f64,
}

/// Whether relaxable obstacle rows get a slack η (the relaxation search of the
/// predictor) or are hard (the live controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Relaxation {
    /// η = 0: every limit holds.
    Off,
    /// η free on relaxable obstacles, penalised like δ.
    On,
}

/// Kind of a constraint row (values match `hrc.constraint_status_t` kinds).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RowKind {
    /// Position task.
    Task = 1,
    /// Joint position limit.
    JointPosition = 2,
    /// Joint velocity box (reported once per joint).
    JointVelocity = 3,
    /// Obstacle clearance.
    Obstacle = 4,
    /// Operator separation.
    Operator = 5,
    /// Workspace plane.
    Workspace = 6,
}

/// One constraint row after the solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RowReport {
    /// What it constrains.
    pub kind: RowKind,
    /// Joint (joint rows) or capsule index (distance rows); -1 for the task.
    pub link: i16,
    /// Obstacle id or plane index; -1 otherwise.
    pub body: i16,
    /// Barrier value.
    pub h: f64,
    /// Slack used (δ for the task, η for relaxable obstacles), else 0.
    pub slack: f64,
    /// Holds with equality at the solution.
    pub active: bool,
    /// For distance rows: surface distance d, m (NaN otherwise).
    pub distance_m: f64,
}

/// Outcome of a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CbfStatus {
    /// The QP was solved; the command is its solution.
    Solved,
    /// Solved only after dropping the acceleration bounds.
    SolvedWithoutAccelLimits,
    /// No command satisfies the hard limits: zero velocity.
    Infeasible,
    /// The solver failed: zero velocity.
    SolverFailure,
    /// An input was not finite, or too many obstacles: zero velocity.
    InvalidInput,
}

impl CbfStatus {
    /// Whether the command is the QP's solution (not the zero fallback).
    pub fn is_solved(self) -> bool {
        matches!(self, CbfStatus::Solved | CbfStatus::SolvedWithoutAccelLimits)
    }
}

/// The command and diagnostics of one tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CbfOutput {
    /// Joint velocity command, rad/s (zero unless solved).
    pub qd_radps: Vector6<f64>,
    /// What happened.
    pub status: CbfStatus,
    /// Distance from the TCP to the goal, m (0 without a goal).
    pub task_error_m: f64,
    /// δ of the task.
    pub task_slack: f64,
    /// Smallest surface distance between a capsule and any obstacle, m (∞ without obstacles).
    pub min_clearance_m: f64,
}

/// The live CBF-QP: immutable model and parameters, preallocated workspace.
#[derive(Debug, Clone)]
pub struct CbfController {
    model: RobotModel,
    params: CbfParams,
    max_obstacles: usize,
    kin: KinematicsData,
    qp: Qp,
    x: Vec<f64>,
    rows: Vec<RowReport>,
    row_slack_var: Vec<Option<usize>>,
    eta: Vec<f64>,
    eta_var: Vec<Option<usize>>,
    jac: Matrix3x6<f64>,
    prev_u: Vector6<f64>,
    accel_rows: (usize, usize),
}

/// Why a controller cannot be built.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum BuildError {
    /// A parameter is out of range.
    Param(ParamError),
    /// More obstacles than the QP's decision vector has room for.
    Capacity {
        /// Obstacles asked for (operator included).
        obstacles: usize,
        /// Decision variables they would need in the relaxation search.
        variables: usize,
        /// The most the controller assembles.
        max_variables: usize,
    },
}

impl std::fmt::Display for BuildError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BuildError::Param(e) => write!(f, "{e}"),
            BuildError::Capacity { obstacles, variables, max_variables } => write!(
                f,
                "{obstacles} obstacles need {variables} QP variables (6 joints, the task slack and one η \
                 each), more than the {max_variables} the controller assembles"
            ),
        }
    }
}

impl std::error::Error for BuildError {}

impl CbfController {
    /// A controller for `model` with room for `max_obstacles` obstacles (operator included).
    pub fn new(model: RobotModel, params: CbfParams, max_obstacles: usize) -> Result<Self, BuildError> {
        params.validate().map_err(BuildError::Param)?;
        let ncaps = model.capsules.len();
        let max_n = DOF + 1 + max_obstacles;
        if max_n > MAX_VARIABLES {
            return Err(BuildError::Capacity {
                obstacles: max_obstacles,
                variables: max_n,
                max_variables: MAX_VARIABLES,
            });
        }
        let max_m = 1 + DOF + ncaps * (3 * max_obstacles + params.planes.len()) + 4 * DOF;
        let kin = KinematicsData::new(&model);
        Ok(CbfController {
            kin,
            qp: Qp::with_capacity(max_n, max_m),
            x: vec![0.0; max_n],
            rows: Vec::with_capacity(max_m),
            row_slack_var: Vec::with_capacity(max_m),
            eta: vec![0.0; max_obstacles],
            eta_var: vec![None; max_obstacles],
            jac: Matrix3x6::zeros(),
            prev_u: Vector6::zeros(),
            accel_rows: (0, 0),
            model,
            params,
            max_obstacles,
        })
    }

    /// The largest QP it can make: (variables, rows), every row of every obstacle,
    /// plane and bound counted (what a solver must have room for).
    pub fn capacity(&self) -> (usize, usize) {
        (self.qp.max_n(), self.qp.max_m())
    }

    /// The robot model.
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The parameters.
    pub fn params(&self) -> &CbfParams {
        &self.params
    }

    /// Kinematics computed in the last tick.
    pub fn kinematics(&self) -> &KinematicsData {
        &self.kin
    }

    /// Barrier rows of the last tick, in QP order (the velocity and acceleration bounds,
    /// which follow them in the QP, are not reported here).
    pub fn rows(&self) -> &[RowReport] {
        &self.rows
    }

    /// η of each obstacle in the last tick (indexed like the obstacle slice; 0 when not relaxable).
    pub fn eta(&self) -> &[f64] {
        &self.eta
    }

    /// The QP of the last tick (for inspection and solver comparisons).
    pub fn qp(&self) -> &Qp {
        &self.qp
    }

    /// Sets the previous command used by the acceleration bound (e.g. the measured
    /// joint velocities at start-up).
    pub fn set_previous_command(&mut self, qd_radps: &Vector6<f64>) {
        self.prev_u = *qd_radps;
    }

    /// Builds the QP for joint positions `q_rad`, the task and the obstacles, without
    /// solving it. Returns false for invalid input (not finite, too many obstacles).
    pub fn assemble(
        &mut self,
        q_rad: &Vector6<f64>,
        task: &TaskSpec,
        obstacles: &[Obstacle],
        relax: Relaxation,
    ) -> bool {
        self.rows.clear();
        self.row_slack_var.clear();
        self.eta.fill(0.0);
        let finite = q_rad.iter().all(|v| v.is_finite())
            && task.speed_scale.is_finite()
            && task.speed_scale > 0.0
            && task.speed_scale <= 1.0
            && task.goal_world_m.is_none_or(|g| g.coords.iter().all(|v| v.is_finite()))
            && obstacles.iter().all(|o| {
                o.shape.is_valid()
                    && o.velocity_mps.iter().all(|v| v.is_finite())
                    && o.clearance_m.is_finite()
                    && o.clearance_m >= 0.0
            });
        if !finite || obstacles.len() > self.max_obstacles {
            return false;
        }
        self.model.forward(q_rad, &mut self.kin);
        // Scalars only: cloning the parameters would allocate (their planes) every tick.
        let p = ScalarParams::of(&self.params);

        // Variables: u, then δ, then one η per relaxable obstacle.
        let has_task = task.goal_world_m.is_some();
        let mut n = DOF + usize::from(has_task);
        let delta_var = has_task.then_some(DOF);
        self.eta_var.fill(None);
        for (k, o) in obstacles.iter().enumerate() {
            if relax == Relaxation::On && o.relaxable && o.kind == ObstacleKind::Object {
                self.eta_var[k] = Some(n);
                n += 1;
            }
        }
        if n > MAX_VARIABLES {
            return false;
        }
        if self.qp.reset(n).is_err() {
            return false;
        }
        // In the relaxation search η is much cheaper than δ: the search is to find how
        // far a limit must give for the task to complete, not a compromise between the two
        // (with equal weights the fading pull of the quadratic task barrier stops the arm
        // a centimetre inside the clearance, far from the goal).
        for j in 0..n {
            self.qp.g[j] = match j {
                _ if j < DOF => 2.0,
                _ if Some(j) == delta_var => 2.0 * p.slack_weight,
                _ => 2.0 * p.slack_weight * RELAXATION_WEIGHT_RATIO,
            };
        }
        let mut row = [0.0f64; MAX_VARIABLES];
        let row = &mut row[..n];

        // Position task.
        let mut ok = true;
        if let Some(goal) = task.goal_world_m {
            let e = self.kin.tcp_world - goal;
            let h = -p.rho_task * e.norm_squared();
            let grad = -2.0 * p.rho_task * e;
            row.fill(0.0);
            let gj = grad.transpose() * self.kin.jac_tcp;
            row[..DOF].copy_from_slice(gj.as_slice());
            row[DOF] = 1.0;
            ok &= self.push(row, -p.gamma_task * h, RowKind::Task, -1, -1, h, delta_var, f64::NAN);
        }

        // Joint position limits (hard).
        for i in 0..DOF {
            let (lo, hi, q) = (self.model.q_min_rad[i], self.model.q_max_rad[i], q_rad[i]);
            let h = p.rho_joint * (hi - q) * (q - lo) / (hi - lo);
            let dh = p.rho_joint * (hi + lo - 2.0 * q) / (hi - lo);
            row.fill(0.0);
            row[i] = dh;
            ok &= self.push(row, -p.gamma_joint * h, RowKind::JointPosition, i as i16, -1, h, None, f64::NAN);
        }

        // Obstacles and operator, every capsule.
        for (k, o) in obstacles.iter().enumerate() {
            let sphere_r = match o.shape {
                Shape::Sphere { radius_m, .. } => radius_m,
                _ => 0.0,
            };
            let ncaps = self.model.capsules.len();
            for c in 0..ncaps {
                if o.kind == ObstacleKind::Object
                    && self.params.object_capsules == CapsuleGuard::ToolOnly
                    && c + 1 != ncaps
                {
                    continue;
                }
                let cap = self.kin.capsules_world[c];
                let frame = self.model.capsules[c].frame;
                let prox = segment_proximity(&cap.a, &cap.b, &o.shape);
                let kind = if o.kind == ObstacleKind::Operator { RowKind::Operator } else { RowKind::Obstacle };
                let slack = self.eta_var[k];
                // The closest point of the capsule's axis, and also the two ends of the
                // stretch of the axis that is nearly as close: when the axis is (nearly)
                // parallel to a face the closest point is not unique, and a rotation can
                // bring either end of that stretch closer while the chosen point stays put.
                let mut points = [(prox.point, prox.distance_m, prox.normal); 3];
                let mut count = 1;
                if let Some((lo, hi)) = flat_stretch(&cap.a, &cap.b, &o.shape, &prox, 0.003, 0.01) {
                    for end in [lo, hi] {
                        if (end - prox.point).norm() > 1e-6 {
                            let (d_end, n_end) = o.shape.point_distance(&end);
                            points[count] = (end, d_end, n_end);
                            count += 1;
                        }
                    }
                }
                for &(point, axis_distance, normal) in &points[..count] {
                    let d = axis_distance - cap.radius_m;
                    let r_ref = cap.radius_m + sphere_r;
                    let h = p.rho_obstacle * ((d + r_ref).powi(2) - (o.clearance_m + r_ref).powi(2));
                    let scale = 2.0 * p.rho_obstacle * (d + r_ref);
                    self.model.point_jacobian(&self.kin, frame, &point, &mut self.jac);
                    let gj = (normal.transpose() * self.jac) * scale;
                    let dh_dt = -scale * normal.dot(&o.velocity_mps);
                    row.fill(0.0);
                    row[..DOF].copy_from_slice(gj.as_slice());
                    if let Some(v) = slack {
                        row[v] = 1.0;
                    }
                    ok &= self.push(row, -p.gamma_obstacle * h - dh_dt, kind, c as i16, o.id, h, slack, d);
                }
            }
        }

        // Workspace planes, every capsule that joint 2 or later moves.
        for k in 0..self.params.planes.len() {
            let plane = self.params.planes[k];
            for c in 0..self.model.capsules.len() {
                let frame = self.model.capsules[c].frame;
                if frame < self.model.joint_frame[1] {
                    continue;
                }
                let cap = self.kin.capsules_world[c];
                let (pa, pb) = (plane.normal.dot(&cap.a.coords), plane.normal.dot(&cap.b.coords));
                let pt = if pa <= pb { cap.a } else { cap.b };
                let h = pa.min(pb) - cap.radius_m - plane.offset_m;
                self.model.point_jacobian(&self.kin, frame, &pt, &mut self.jac);
                let gj = plane.normal.transpose() * self.jac;
                row.fill(0.0);
                row[..DOF].copy_from_slice(gj.as_slice());
                ok &= self.push(row, -p.gamma_workspace * h, RowKind::Workspace, c as i16, k as i16, h, None, h);
            }
        }

        // Velocity box, then acceleration bounds (kept last so they can be dropped).
        for j in 0..DOF {
            let vmax = task.speed_scale * self.model.qd_max_radps[j];
            ok &= self.qp.push_bounds(j, -vmax, vmax).is_ok();
        }
        let first_accel = self.qp.m();
        let dv = p.accel_max_radps2 * p.dt_s;
        for j in 0..DOF {
            ok &= self.qp.push_bounds(j, self.prev_u[j] - dv, self.prev_u[j] + dv).is_ok();
        }
        self.accel_rows = (first_accel, self.qp.m());
        ok && self.qp.is_well_formed()
    }

    #[allow(clippy::too_many_arguments)]
    fn push(
        &mut self,
        c: &[f64],
        b: f64,
        kind: RowKind,
        link: i16,
        body: i16,
        h: f64,
        slack_var: Option<usize>,
        distance_m: f64,
    ) -> bool {
        let pushed: Result<usize, CapacityError> = self.qp.push_row(c, b);
        self.rows.push(RowReport { kind, link, body, h, slack: 0.0, active: false, distance_m });
        self.row_slack_var.push(slack_var);
        pushed.is_ok()
    }

    /// One control tick: assemble and solve. The command is zero unless solved.
    pub fn step(
        &mut self,
        q_rad: &Vector6<f64>,
        task: &TaskSpec,
        obstacles: &[Obstacle],
        relax: Relaxation,
        solver: &mut dyn QpSolver,
    ) -> CbfOutput {
        let valid = self.assemble(q_rad, task, obstacles, relax);
        let task_error_m = task.goal_world_m.map_or(0.0, |g| (self.kin.tcp_world - g).norm());
        let min_clearance_m = self
            .rows
            .iter()
            .filter(|r| matches!(r.kind, RowKind::Obstacle | RowKind::Operator))
            .map(|r| r.distance_m)
            .fold(f64::INFINITY, f64::min);
        let mut out = CbfOutput {
            qd_radps: Vector6::zeros(),
            status: CbfStatus::InvalidInput,
            task_error_m,
            task_slack: 0.0,
            min_clearance_m,
        };
        if !valid {
            self.prev_u = Vector6::zeros();
            return out;
        }
        let mut status = solver.solve(&self.qp, &mut self.x);
        out.status = CbfStatus::Solved;
        if status == QpStatus::Infeasible {
            // Drop the acceleration bounds and try again.
            self.qp.truncate_rows(self.accel_rows.0);
            status = solver.solve(&self.qp, &mut self.x);
            out.status = CbfStatus::SolvedWithoutAccelLimits;
        }
        match status {
            QpStatus::Solved => {}
            QpStatus::Infeasible => out.status = CbfStatus::Infeasible,
            QpStatus::NumericalFailure => out.status = CbfStatus::SolverFailure,
        }
        if !out.status.is_solved() {
            self.prev_u = Vector6::zeros();
            return out;
        }
        let n = self.qp.n();
        for (i, r) in self.rows.iter_mut().enumerate() {
            let resid = dot(self.qp.row(i), &self.x[..n]) - self.qp.b[i];
            r.active = resid.abs() <= 1e-7 * (1.0 + self.qp.b[i].abs());
            r.slack = self.row_slack_var[i].map_or(0.0, |v| self.x[v]);
        }
        for (e, v) in self.eta.iter_mut().zip(&self.eta_var) {
            *e = v.map_or(0.0, |v| self.x[v]);
        }
        out.task_slack = if task.goal_world_m.is_some() { self.x[DOF] } else { 0.0 };
        out.qd_radps = Vector6::from_column_slice(&self.x[..DOF]);
        self.prev_u = out.qd_radps;
        out
    }
}
