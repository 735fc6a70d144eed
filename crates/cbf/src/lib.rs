//! The control-barrier-function QP of the UR10e (paper eqs. 1–5, with the sign of its
//! `h_safe` corrected; see [`controller`]).
//!
//! Each control tick solves
//!
//! ```text
//! minimise over u ∈ R⁶, δ, η:   ‖u‖² + l (δ² + ‖η‖²)
//! task:    ∂h/∂t + ∇h·J u + α(h) ≥ −δ
//! limits:  ∂h/∂t + ∇h·J u + α(h) ≥ −η      (η = 0 live; free only in the relaxation search)
//! box:     |u_j| ≤ s q̇max_j,  |u_j − u⁻_j| ≤ a_max Δt
//! ```
//!
//! - [`controller`]: builds the rows from the kinematics, the task and the obstacles
//!   ([`CbfController::step`]), and maps every non-solution to zero velocity;
//! - [`qp`]: the dense QP form and the [`QpSolver`] trait;
//! - [`active_set`]: the fast solver (Lawson–Hanson least-distance active set);
//! - [`clarabel_solver`]: the reference interior-point solver;
//! - [`geometry`]: capsule-to-sphere/box/cylinder distances.
//!
//! Pure: no I/O, no clock, no threads; storage is allocated when a controller is built.

pub mod active_set;
pub mod clarabel_solver;
pub mod controller;
pub mod geometry;
pub mod qp;

pub use active_set::ActiveSetSolver;
pub use clarabel_solver::ClarabelSolver;
pub use controller::{
    BuildError, CapsuleGuard, CbfController, CbfOutput, CbfParams, CbfStatus, MAX_VARIABLES, Obstacle, ObstacleKind,
    ParamError, Plane, Relaxation, RowKind, RowReport, TaskSpec,
};
pub use geometry::{Proximity, Shape, segment_proximity};
pub use qp::{Qp, QpSolver, QpStatus};
