//! Clarabel (interior point) as the reference solver of the same QP.
//!
//! Clarabel's form is `min ½ xᵀPx + qᵀx, A x + s = b, s ≥ 0`; our rows `C x ≥ b` become
//! `A = −C`, `b = −b`. The solver is rebuilt every call: reusing it with `update_*`
//! re-applies the first problem's equilibration and was measured to fail on some ticks.
//!
//! **Tolerances.** The first attempt runs at tight tolerances (gap 1e-12 absolute, 1e-13
//! relative, feasibility 1e-12), so that the polish below starts close to the optimum.
//! On about one problem in 25,000 of `solvers_agree.rs` Clarabel cannot reach them: it
//! stops with `InsufficientProgress` after 12–15 iterations (rounding noise, not a hard
//! problem: at Clarabel's default tolerances the same problem solves in under 20
//! iterations and the polished point is the active-set solver's to rounding), or it
//! reports `AlmostSolved` (reduced accuracy) with a point up to 3e-4 outside a row or
//! 0.35 from the optimum, or it runs to its iteration cap. Whenever the tight attempt
//! ends in anything but `Solved` or `PrimalInfeasible`, the problem is solved again at
//! Clarabel's default tolerances (1e-8), whose `Solved`, `AlmostSolved`,
//! `PrimalInfeasible` and `AlmostPrimalInfeasible` are taken. This holds for `--solver
//! clarabel` as much as for the reference: without it those ticks were lost (zero
//! velocity) or, worse, commanded from a point outside the constraints. Whatever the
//! attempt, a point that violates a row by more than [`Qp::feasibility_tolerance`] (the
//! active-set solver's bound) is never returned as `Solved`: the status is then
//! `NumericalFailure`.
//!
//! **Polish.** An interior-point method stops at a relative duality gap, which on these
//! problems (objective up to ~1e6 when the task slack is large) leaves directions that
//! barely change the cost (the wrist-3 joint does not move the TCP, and the relaxation
//! slacks are cheap) off by up to ~1e-3 at the tight tolerances and ~1e-2 at the default
//! ones; the polish removes that. The rows the interior point leaves active (dual larger
//! than slack) define an equality-constrained QP whose KKT system is solved by LU
//! (nalgebra, with two steps of iterative refinement: the multipliers reach 1e8 on some
//! CBF-QPs). That guess is refined, because measured on random CBF-QPs it can be
//! wrong in three ways: a weakly active row (slack and dual both ~1e-4) comes out with a
//! negative multiplier (dropped), a row that should be active is missed (added when
//! violated), and a velocity bound and an acceleration bound of the same joint, the
//! same row with different bounds, are both taken (the second is skipped as dependent).
//! The polished point is kept only if it is feasible and no negative multiplier can
//! move it by more than rounding: it then satisfies the KKT conditions, which for a
//! strictly convex QP identify the optimum. Otherwise the interior point's own answer
//! stands.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};

use crate::qp::{Qp, QpSolver, QpStatus, dot};

/// Clarabel behind [`QpSolver`].
#[derive(Debug, Clone)]
pub struct ClarabelSolver {
    settings: DefaultSettings<f64>,
    fallback: DefaultSettings<f64>,
    /// Interior-point iterations of the last solve (both attempts when it was re-solved).
    pub iterations: u32,
    /// Clarabel's own status of the last solve's first attempt (tight tolerances).
    pub status: SolverStatus,
    /// Clarabel's own status of the re-solve at its default tolerances, if there was one.
    pub fallback_status: Option<SolverStatus>,
}

impl Default for ClarabelSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl ClarabelSolver {
    /// Clarabel with quiet output, no presolve and tolerances of 1e-12 (gap 1e-13 relative),
    /// falling back to Clarabel's default tolerances when those cannot be reached.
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
        let fallback = DefaultSettingsBuilder::default()
            .verbose(false)
            .presolve_enable(false)
            .max_iter(200)
            .build()
            .unwrap_or_default();
        ClarabelSolver { settings, fallback, iterations: 0, status: SolverStatus::Unsolved, fallback_status: None }
    }
}

/// The outcome of one Clarabel run.
struct Attempt {
    status: SolverStatus,
    iterations: u32,
    x: Vec<f64>,
    s: Vec<f64>,
    z: Vec<f64>,
}

/// The problem in Clarabel's form.
struct ClarabelForm {
    p: CscMatrix<f64>,
    q: Vec<f64>,
    a: CscMatrix<f64>,
    b: Vec<f64>,
    cones: [SupportedConeT<f64>; 1],
}

impl ClarabelForm {
    fn of(qp: &Qp) -> Self {
        let (n, m) = (qp.n(), qp.m());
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
        let b = qp.b[..m].iter().map(|v| -v).collect();
        ClarabelForm { p, q: qp.a[..n].to_vec(), a, b, cones: [SupportedConeT::NonnegativeConeT(m)] }
    }

    fn run(&self, settings: &DefaultSettings<f64>) -> Option<Attempt> {
        let mut solver = DefaultSolver::new(&self.p, &self.q, &self.a, &self.b, &self.cones, settings.clone()).ok()?;
        solver.solve();
        let sol = solver.solution;
        Some(Attempt { status: sol.status, iterations: sol.iterations, x: sol.x, s: sol.s, z: sol.z })
    }
}

impl ClarabelSolver {
    /// Polishes an interior-point solution into `x` and checks it against the rows.
    fn accept(qp: &Qp, attempt: &Attempt, x: &mut [f64]) -> QpStatus {
        let n = qp.n();
        x[..n].copy_from_slice(&attempt.x);
        polish(qp, &attempt.s, &attempt.z, &mut x[..n]);
        if qp.max_violation(x) <= qp.feasibility_tolerance() { QpStatus::Solved } else { QpStatus::NumericalFailure }
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &Qp, x: &mut [f64]) -> QpStatus {
        self.iterations = 0;
        self.status = SolverStatus::Unsolved;
        self.fallback_status = None;
        if x.len() < qp.n() || !qp.is_well_formed() {
            return QpStatus::NumericalFailure;
        }
        let form = ClarabelForm::of(qp);
        let Some(tight) = form.run(&self.settings) else { return QpStatus::NumericalFailure };
        self.iterations = tight.iterations;
        self.status = tight.status;
        match tight.status {
            SolverStatus::Solved => return Self::accept(qp, &tight, x),
            SolverStatus::PrimalInfeasible => return QpStatus::Infeasible,
            _ => {}
        }
        // The tight tolerances were not reached: Clarabel's defaults.
        let Some(loose) = form.run(&self.fallback) else { return QpStatus::NumericalFailure };
        self.iterations += loose.iterations;
        self.fallback_status = Some(loose.status);
        match loose.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Self::accept(qp, &loose, x),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => QpStatus::Infeasible,
            _ => QpStatus::NumericalFailure,
        }
    }
}

/// Solves the KKT system of the rows the interior point leaves active and refines that
/// set until the KKT conditions hold, then keeps the result (see the module doc).
///
/// The starting set: rows with dual larger than slack (`z_i > s_i`), the largest
/// `z_i / s_i` first, skipping a row that depends on those already taken (a velocity
/// bound and an acceleration bound of the same joint are the same row with different
/// bounds, and Clarabel at its default tolerances can leave both with `z > s`), at most
/// `n` rows. Then, at most `2 m + 2` times: a row whose negative multiplier could move
/// the point by more than rounding is dropped; otherwise the most violated row is added;
/// otherwise the point is the optimum.
fn polish(qp: &Qp, s: &[f64], z: &[f64], x: &mut [f64]) {
    let (n, m) = (qp.n(), qp.m());
    let scale = 1.0 + qp.b[..m].iter().fold(0.0f64, |s, v| s.max(v.abs()));
    let g_min = qp.g[..n].iter().fold(f64::INFINITY, |a, v| a.min(*v));
    let mut order: Vec<usize> = (0..m).filter(|&i| z[i] > s[i]).collect();
    order.sort_by(|&i, &j| (z[j] / s[j]).total_cmp(&(z[i] / s[i])));
    let mut active: Vec<usize> = Vec::with_capacity(n);
    for i in order {
        if active.len() < n && independent(qp, &active, i) {
            active.push(i);
        }
    }
    for _ in 0..2 * m + 2 {
        let Some(sol) = equality_qp(qp, &active) else { return };
        // x minimises the Lagrangian with these multipliers, so for the optimum x*
        // (g ≥ g_min, x feasible) ‖x − x*‖ ≤ (2 / g_min) Σ_{λ_i < 0} |λ_i| ‖c_i‖: the
        // worst such row is dropped unless that bound is below 1e-10 (1 + max |x_j|).
        let mut bound = 0.0;
        let mut worst = (0, 0.0);
        for (r, &i) in active.iter().enumerate() {
            let effect = (-sol[n + r]).max(0.0) * dot(qp.row(i), qp.row(i)).sqrt() * 2.0 / g_min;
            bound += effect;
            if effect > worst.1 {
                worst = (r, effect);
            }
        }
        let x_max = sol[..n].iter().fold(0.0f64, |a, v| a.max(v.abs()));
        if bound > 1e-10 * (1.0 + x_max) {
            active.remove(worst.0);
            continue;
        }
        let (row, violation) = (0..m)
            .map(|i| (i, qp.b[i] - dot(qp.row(i), &sol[..n])))
            .fold((0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        if violation > 1e-9 * scale {
            if active.len() < n && !active.contains(&row) && independent(qp, &active, row) {
                active.push(row);
                continue;
            }
            return;
        }
        x.copy_from_slice(&sol[..n]);
        return;
    }
}

/// The minimiser of the QP with the rows of `active` as equalities and its multipliers
/// (`x` then `λ`), from the KKT system
///
/// ```text
/// [diag(g)  −C_Aᵀ] [x]   [−a ]
/// [C_A       0   ] [λ] = [b_A]
/// ```
///
/// by LU (nalgebra) and two steps of iterative refinement (the multipliers reach 1e8 on
/// some CBF-QPs, and the unrefined solution then misses an active row by 1e-9); `None`
/// if it is singular or the result not finite.
fn equality_qp(qp: &Qp, active: &[usize]) -> Option<Vec<f64>> {
    use nalgebra::{DMatrix, DVector};
    let (n, k) = (qp.n(), active.len());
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
    let lu = kkt.clone().lu();
    let mut sol = lu.solve(&rhs)?;
    for _ in 0..2 {
        let correction = lu.solve(&(&rhs - &kkt * &sol))?;
        sol += correction;
    }
    sol.iter().all(|v| v.is_finite()).then(|| sol.as_slice().to_vec())
}

/// Whether row `i` is independent of the rows of `set`, in the metric of the Hessian
/// (rows scaled by `g^{-1/2}`): its distance to their span is more than 1e-9 of its
/// length. Gram–Schmidt, each vector orthogonalised twice.
fn independent(qp: &Qp, set: &[usize], i: usize) -> bool {
    let n = qp.n();
    let scaled = |r: usize| -> Vec<f64> { (0..n).map(|j| qp.row(r)[j] / qp.g[j].sqrt()).collect() };
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(set.len());
    let orthogonalise = |v: &mut Vec<f64>, basis: &[Vec<f64>]| -> f64 {
        let norm0 = dot(v, v).sqrt();
        for _ in 0..2 {
            for q in basis {
                let p = dot(q, v);
                v.iter_mut().zip(q).for_each(|(vi, qi)| *vi -= p * qi);
            }
        }
        dot(v, v).sqrt() / norm0.max(f64::MIN_POSITIVE)
    };
    for &r in set {
        let mut v = scaled(r);
        if orthogonalise(&mut v, &basis) > 1e-9 {
            let norm = dot(&v, &v).sqrt();
            v.iter_mut().for_each(|vi| *vi /= norm);
            basis.push(v);
        }
    }
    let mut v = scaled(i);
    dot(&v, &v) > 0.0 && orthogonalise(&mut v, &basis) > 1e-9
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_and_infeasible() {
        let mut qp = Qp::with_capacity(2, 8);
        let mut solver = ClarabelSolver::new();
        let mut x = [0.0; 2];
        qp.reset(2).expect("fits");
        qp.a[..2].copy_from_slice(&[-2.0, -4.0]); // min ½‖x‖² − 2 x₀ − 4 x₁
        qp.push_row(&[-1.0, -1.0], -1.0).expect("fits"); // x₀ + x₁ ≤ 1
        qp.push_bounds(0, 0.5, 10.0).expect("fits");
        assert_eq!(solver.solve(&qp, &mut x), QpStatus::Solved);
        assert!((x[0] - 0.5).abs() < 1e-12 && (x[1] - 0.5).abs() < 1e-12, "{x:?}");
        assert_eq!(solver.status, SolverStatus::Solved);
        qp.push_row(&[0.0, 1.0], 0.9).expect("fits"); // contradicts x₀ ≥ 0.5, x₀ + x₁ ≤ 1
        assert_eq!(solver.solve(&qp, &mut x), QpStatus::Infeasible);
    }

    #[test]
    fn polish_skips_dependent_rows_and_drops_negative_multipliers() {
        // min ½ (2 x₀² + 2 x₁²), x₀ ≥ 1, x₀ ≥ 1 − 5e-5 (the same row, like a velocity and
        // an acceleration bound of one joint), x₁ ≥ −0.4 (inactive): optimum (1, 0).
        let mut qp = Qp::with_capacity(2, 3);
        qp.reset(2).expect("fits");
        qp.g[..2].copy_from_slice(&[2.0, 2.0]);
        qp.push_row(&[1.0, 0.0], 1.0).expect("fits");
        qp.push_row(&[1.0, 0.0], 1.0 - 5e-5).expect("fits");
        qp.push_row(&[0.0, 1.0], -0.4).expect("fits");
        // An interior point that looks as if all three rows were active: the duplicate
        // must be skipped (else the KKT system is singular) and the third row, whose
        // multiplier would be −0.8, dropped.
        let (s, z) = ([1e-9, 5e-5, 1e-5], [2.0, 30.0, 1e-3]);
        let mut x = [1.0 + 1e-6, 1e-3];
        polish(&qp, &s, &z, &mut x);
        assert!((x[0] - 1.0).abs() < 1e-15 && x[1].abs() < 1e-15, "{x:?}");
    }
}
