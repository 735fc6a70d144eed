//! Clarabel (interior point) as the reference solver of the same QP.
//!
//! Clarabel's form is `min ½ xᵀPx + qᵀx, A x + s = b, s ≥ 0`; our rows `C x ≥ b` become
//! `A = −C`, `b = −b`. The solver is rebuilt every call: reusing it with `update_*`
//! re-applies the first problem's equilibration and was measured to fail on some ticks.
//! Tolerances are tightened, and the interior-point answer is polished: the rows it
//! leaves active define an equality-constrained QP whose KKT system is solved by LU
//! (nalgebra). An interior-point method stops at a relative duality gap, which on these
//! problems (objective up to ~1e6 when the task slack is large) leaves directions that
//! barely change the cost (the wrist-3 joint does not move the TCP) off by ~1e-6; the
//! polish removes that. The polished point is kept only if it is feasible and its
//! multipliers are non-negative.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::qp::{Qp, QpSolver, QpStatus};

/// Clarabel behind [`QpSolver`].
#[derive(Debug, Clone)]
pub struct ClarabelSolver {
    settings: DefaultSettings<f64>,
    /// Interior-point iterations of the last solve.
    pub iterations: u32,
}

impl Default for ClarabelSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl ClarabelSolver {
    /// Clarabel with quiet output, no presolve and tolerances of 1e-12 (gap 1e-13 relative).
    pub fn new() -> Self {
        let settings = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .tol_gap_abs(1e-12)
            .tol_gap_rel(1e-13)
            .tol_feas(1e-12)
            .tol_ktratio(1e-10)
            .max_iter(200)
            .build()
            .unwrap_or_default();
        ClarabelSolver { settings, iterations: 0 }
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &Qp, x: &mut [f64]) -> QpStatus {
        let (n, m) = (qp.n(), qp.m());
        if x.len() < n || !qp.is_well_formed() {
            return QpStatus::NumericalFailure;
        }
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), qp.g[..n].to_vec());
        // Dense A (explicit zeros kept), column-major.
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(n * m);
        let mut nzval = Vec::with_capacity(n * m);
        colptr.push(0);
        for j in 0..n {
            for i in 0..m {
                rowval.push(i);
                nzval.push(-qp.row(i)[j]);
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(m, n, colptr, rowval, nzval);
        let b: Vec<f64> = qp.b[..m].iter().map(|v| -v).collect();
        let cones = [SupportedConeT::NonnegativeConeT(m)];
        let Ok(mut solver) = DefaultSolver::new(&p, &qp.a[..n], &a, &b, &cones, self.settings.clone()) else {
            return QpStatus::NumericalFailure;
        };
        solver.solve();
        self.iterations = solver.solution.iterations;
        match solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => {
                x[..n].copy_from_slice(&solver.solution.x);
                polish(qp, &solver.solution.s, &solver.solution.z, &mut x[..n]);
                QpStatus::Solved
            }
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpStatus::Infeasible,
            _ => QpStatus::NumericalFailure,
        }
    }
}

/// Solves the KKT system of the rows the interior point leaves active (dual larger than
/// slack, `z_i > s_i`) and keeps the result if it is a valid optimum (feasible,
/// non-negative multipliers).
fn polish(qp: &Qp, s: &[f64], z: &[f64], x: &mut [f64]) {
    use nalgebra::{DMatrix, DVector};
    let (n, m) = (qp.n(), qp.m());
    let scale = 1.0 + qp.b[..m].iter().fold(0.0f64, |s, v| s.max(v.abs()));
    let active: Vec<usize> = (0..m).filter(|&i| z[i] > s[i]).collect();
    let k = active.len();
    if k > n {
        return;
    }
    // [diag(g)  −C_Aᵀ] [x]   [−a ]
    // [C_A       0   ] [λ] = [b_A]
    let mut kkt = DMatrix::<f64>::zeros(n + k, n + k);
    let mut rhs = DVector::<f64>::zeros(n + k);
    for j in 0..n {
        kkt[(j, j)] = qp.g[j];
        rhs[j] = -qp.a[j];
    }
    for (r, &i) in active.iter().enumerate() {
        for j in 0..n {
            kkt[(j, n + r)] = -qp.row(i)[j];
            kkt[(n + r, j)] = qp.row(i)[j];
        }
        rhs[n + r] = qp.b[i];
    }
    let Some(sol) = kkt.lu().solve(&rhs) else { return };
    if (0..k).any(|r| sol[n + r].is_nan() || sol[n + r] < -1e-9) {
        return;
    }
    let candidate: Vec<f64> = (0..n).map(|j| sol[j]).collect();
    if qp.max_violation(&candidate) <= 1e-9 * scale {
        x.copy_from_slice(&candidate);
    }
}
