//! The CBF-QP and its solver, built once for the controller and the twin.

use hrc_cbf::controller::BuildError;
use hrc_cbf::{ActiveSetSolver, CbfController, ClarabelSolver, QpSolver};
use hrc_kinematics::RobotModel;

use crate::CellConfig;

/// Which QP solver runs the CBF-QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SolverChoice {
    /// The dense active-set solver (a few microseconds per solve).
    ActiveSet,
    /// Clarabel, the interior-point reference (about 100 µs).
    Clarabel,
}

impl SolverChoice {
    /// Its name (`active-set`, `clarabel`).
    pub fn name(self) -> &'static str {
        match self {
            SolverChoice::ActiveSet => "active-set",
            SolverChoice::Clarabel => "clarabel",
        }
    }
}

/// The CBF-QP of this configuration for `model`: its gains and planes, room for the
/// operator and every configured object.
pub fn cbf_controller(cfg: &CellConfig, model: RobotModel) -> Result<CbfController, BuildError> {
    CbfController::new(model, cfg.cbf_params(), cfg.obstacles.len() + 1)
}

/// A solver of `choice` sized for the largest QP `ctl` can make (every row of every
/// obstacle, plane and bound), so that it never refuses a problem of this cell.
pub fn solver_for(choice: SolverChoice, ctl: &CbfController) -> Box<dyn QpSolver + Send> {
    let (n, m) = ctl.capacity();
    match choice {
        SolverChoice::ActiveSet => Box::new(ActiveSetSolver::new(n, m)),
        SolverChoice::Clarabel => Box::new(ClarabelSolver::new()),
    }
}
