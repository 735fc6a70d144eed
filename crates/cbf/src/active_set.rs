//! A dense active-set solver for the small, strictly convex QPs of the CBF controller.
//!
//! With a diagonal Hessian the QP is a least-distance problem: substituting
//! `x = G^{-1/2} y − G^{-1} a` turns it into
//!
//! ```text
//! minimise ‖y‖   subject to   E y ≥ f,   E = C G^{-1/2},   f = b + C G^{-1} a.
//! ```
//!
//! Lawson and Hanson (*Solving Least Squares Problems*, ch. 23) solve that exactly through
//! one non-negative least-squares problem, `min ‖Ẽ u − e‖, u ≥ 0` with
//! `Ẽ = [Eᵀ; fᵀ]` and `e = (0, …, 0, 1)`: if the residual `r = Ẽ u − e` vanishes the
//! constraints are inconsistent, otherwise `y = −r₁..ₙ / rₙ₊₁`. The NNLS is solved by
//! their active-set method; the least-squares problems on the passive set are solved by
//! modified Gram–Schmidt QR. Finite termination; an iteration cap turns cycling into a
//! `NumericalFailure` status. All storage is allocated in [`ActiveSetSolver::new`].
//!
//! **Stopping at the certificate.** In exact arithmetic the NNLS residual never grows
//! from one iteration to the next and is bounded below by zero, so once it is below
//! `INCONSISTENT_RESIDUAL` (1e-9) the verdict is "infeasible" whatever the remaining
//! iterations do, and the iteration stops there. Continuing is harmful: at a residual of
//! ~1e-13 the gradient `w = −Ẽᵀ r` is rounding noise of the order of the 1e-14
//! threshold, so columns were taken by noise; the least-squares problem on them was
//! nearly singular (multipliers of ~1e15), the residual jumped back to O(1) and the
//! iteration cycled to its cap. That happened on 63 of the 800,000 random CBF-QPs of
//! `solvers_agree.rs`'s seeds 1–80 (all infeasible; the solver reported
//! `NumericalFailure`, a lost control period, instead of `Infeasible`).

use crate::qp::{Qp, QpSolver, QpStatus, RELATIVE_FEASIBILITY, dot};

/// An NNLS residual `‖Ẽ u − e‖` below this is the certificate that the rows are
/// inconsistent. For consistent rows the optimal residual is `1 / √(1 + ‖y‖²)`, `y` the
/// least-distance solution (`‖y‖² = xᵀ G x + 2 aᵀ x + aᵀ G⁻¹ a`, i.e. `2 f(x)` for the
/// CBF-QP, whose `a` is zero), so the bound stands for `‖y‖ > 10⁹`. The largest
/// objective among the random CBF-QPs of `solvers_agree.rs` is ~10⁶ (`‖y‖ ≈ 1.4·10³`).
const INCONSISTENT_RESIDUAL: f64 = 1e-9;

/// The solver and its workspace, sized for problems up to `max_n` variables and `max_m` rows.
#[derive(Debug, Clone)]
pub struct ActiveSetSolver {
    max_n: usize,
    max_m: usize,
    /// Ẽ, column-major: column i is row i of E followed by f_i (length n + 1).
    e: Vec<f64>,
    u: Vec<f64>,
    z: Vec<f64>,
    w: Vec<f64>,
    passive: Vec<bool>,
    blocked: Vec<bool>,
    list: Vec<usize>,
    q: Vec<f64>,
    r: Vec<f64>,
    rhs: Vec<f64>,
    resid: Vec<f64>,
    kkt: Vec<f64>,
    /// Row interchanges of the KKT factorisation, and the refinement's residual.
    perm: Vec<usize>,
    refine: Vec<f64>,
    sol: Vec<f64>,
    xp: Vec<f64>,
    /// The passive set of the previous solve, tried first (warm start).
    warm: Vec<usize>,
    /// Outer iterations of the last solve.
    pub iterations: usize,
}

impl ActiveSetSolver {
    /// A solver for up to `max_n` variables and `max_m` rows.
    pub fn new(max_n: usize, max_m: usize) -> Self {
        let p = max_n + 1;
        ActiveSetSolver {
            max_n,
            max_m,
            e: vec![0.0; p * max_m],
            u: vec![0.0; max_m],
            z: vec![0.0; max_m],
            w: vec![0.0; max_m],
            passive: vec![false; max_m],
            blocked: vec![false; max_m],
            list: Vec::with_capacity(max_m),
            q: vec![0.0; p * p],
            r: vec![0.0; p * p],
            rhs: vec![0.0; p],
            resid: vec![0.0; p],
            kkt: vec![0.0; (2 * max_n) * (2 * max_n + 1)],
            perm: vec![0; 2 * max_n],
            refine: vec![0.0; 2 * max_n],
            sol: vec![0.0; 2 * max_n],
            xp: vec![0.0; max_n],
            warm: Vec::with_capacity(max_n + 1),
            iterations: 0,
        }
    }

    /// Least squares on the passive columns: z_P = argmin ‖Ẽ_P z − e‖. Returns false if the
    /// passive columns are numerically dependent.
    fn passive_least_squares(&mut self, p: usize) -> bool {
        let k = self.list.len();
        if k > p {
            return false;
        }
        // Modified Gram–Schmidt: Ẽ_P = Q R, Q is p × k (column-major), R is k × k.
        for (c, &col) in self.list.iter().enumerate() {
            self.q[c * p..(c + 1) * p].copy_from_slice(&self.e[col * p..(col + 1) * p]);
        }
        for c in 0..k {
            for prev in 0..c {
                let (head, tail) = self.q.split_at_mut(c * p);
                let qp = &head[prev * p..(prev + 1) * p];
                let qc = &mut tail[..p];
                let proj = dot(qp, qc);
                self.r[prev * p + c] = proj;
                for i in 0..p {
                    qc[i] -= proj * qp[i];
                }
            }
            let qc = &mut self.q[c * p..(c + 1) * p];
            let norm = dot(qc, qc).sqrt();
            let scale = dot(
                &self.e[self.list[c] * p..(self.list[c] + 1) * p],
                &self.e[self.list[c] * p..(self.list[c] + 1) * p],
            )
            .sqrt()
            .max(1e-300);
            if norm <= 1e-12 * scale {
                return false;
            }
            for v in qc.iter_mut() {
                *v /= norm;
            }
            self.r[c * p + c] = norm;
        }
        // R z = Qᵀ e, with e = unit vector of the last coordinate.
        for c in 0..k {
            self.rhs[c] = self.q[c * p + (p - 1)];
        }
        for c in (0..k).rev() {
            let mut s = self.rhs[c];
            for d in c + 1..k {
                s -= self.r[c * p + d] * self.z[self.list[d]];
            }
            self.z[self.list[c]] = s / self.r[c * p + c];
        }
        true
    }

    fn residual(&mut self, p: usize, m: usize) {
        self.resid[..p].fill(0.0);
        self.resid[p - 1] = -1.0;
        for i in 0..m {
            let ui = self.u[i];
            if ui != 0.0 {
                for r in 0..p {
                    self.resid[r] += self.e[i * p + r] * ui;
                }
            }
        }
    }
}

impl ActiveSetSolver {
    /// Re-solves the problem with the constraints of the passive set (the active rows)
    /// as equalities, from its KKT system in the original variables,
    ///
    /// ```text
    /// [diag(g)  −C_Aᵀ] [x]   [−a ]
    /// [C_A       0   ] [λ] = [b_A],
    /// ```
    ///
    /// by Gaussian elimination with partial pivoting and one step of iterative
    /// refinement. The least-distance form loses digits when a slack is large (its
    /// variable is scaled by `√(2 l)`); the original variables do not. The refinement
    /// matters when the multipliers are large: with an obstacle row that barely depends
    /// on the one joint the acceleration bounds leave free, they reach 1e8, and the
    /// elimination's rounding then left an active row violated by 1e-8 (a point 5e-5
    /// from the optimum); after one step the active rows hold to rounding, and no answer
    /// of `solvers_agree.rs`'s seeds 1–80 is more than 1.5e-10 from the reference's,
    /// which refines twice (a second step would cost about 0.2 µs). Kept if the
    /// multipliers are non-negative and the point is at least as feasible as the NNLS
    /// answer, or feasible to 1e-9 (relative). Returns the largest violation of the point
    /// left in `x` when it had to compute it, so that the caller's final check need not.
    fn polish(&mut self, qp: &Qp, p: usize, x: &mut [f64], scale: f64) -> Option<f64> {
        let n = p - 1;
        let k = self.list.len();
        if k == 0 || k > n {
            return None;
        }
        let s = n + k;
        let kkt = &mut self.kkt;
        kkt[..s * (s + 1)].fill(0.0);
        // Row-major s × (s + 1), last column the right-hand side.
        let w = s + 1;
        for j in 0..n {
            kkt[j * w + j] = qp.g[j];
            kkt[j * w + s] = -qp.a[j];
        }
        for (r, &i) in self.list.iter().enumerate() {
            let row = qp.row(i);
            for j in 0..n {
                kkt[j * w + n + r] = -row[j];
                kkt[(n + r) * w + j] = row[j];
            }
            kkt[(n + r) * w + s] = qp.b[i];
        }
        // P K = L U in place (whole rows are swapped, so the multipliers stored below
        // the diagonal follow their rows), the right-hand side eliminated alongside.
        for col in 0..s {
            let (piv, big) =
                (col..s).map(|r| (r, kkt[r * w + col].abs())).fold((col, 0.0), |a, b| if b.1 > a.1 { b } else { a });
            if big.is_nan() || big < 1e-14 {
                return None;
            }
            self.perm[col] = piv;
            if piv != col {
                for c in 0..w {
                    kkt.swap(piv * w + c, col * w + c);
                }
            }
            let d = kkt[col * w + col];
            for r in col + 1..s {
                let f = kkt[r * w + col] / d;
                if f != 0.0 {
                    for c in col + 1..w {
                        kkt[r * w + c] -= f * kkt[col * w + c];
                    }
                }
                kkt[r * w + col] = f;
            }
        }
        for r in (0..s).rev() {
            let mut v = kkt[r * w + s];
            for c in r + 1..s {
                v -= kkt[r * w + c] * self.sol[c];
            }
            self.sol[r] = v / kkt[r * w + r];
        }
        // One step of iterative refinement: ρ = rhs − K sol, from the problem itself,
        // then K d = ρ by the factors and sol += d.
        let (sol, rho) = (&self.sol, &mut self.refine);
        for j in 0..n {
            rho[j] = -qp.a[j] - qp.g[j] * sol[j];
        }
        for (r, &i) in self.list.iter().enumerate() {
            let row = qp.row(i);
            let mut ci = 0.0;
            for j in 0..n {
                rho[j] += row[j] * sol[n + r];
                ci += row[j] * sol[j];
            }
            rho[n + r] = qp.b[i] - ci;
        }
        for col in 0..s {
            rho.swap(col, self.perm[col]);
        }
        for r in 0..s {
            let l: f64 = self.kkt[r * w..r * w + r].iter().zip(&rho[..r]).map(|(l, y)| l * y).sum();
            rho[r] -= l;
        }
        for r in (0..s).rev() {
            let u: f64 = self.kkt[r * w + r + 1..r * w + s].iter().zip(&rho[r + 1..s]).map(|(u, y)| u * y).sum();
            rho[r] = (rho[r] - u) / self.kkt[r * w + r];
        }
        for (v, d) in self.sol[..s].iter_mut().zip(&self.refine[..s]) {
            *v += d;
        }
        let lam_max = self.sol[n..s].iter().fold(0.0f64, |a, l| a.max(l.abs()));
        if self.sol[..s].iter().any(|v| !v.is_finite()) || self.sol[n..s].iter().any(|l| *l < -1e-9 * (1.0 + lam_max)) {
            return None;
        }
        let before = qp.max_violation(x);
        let polished = qp.max_violation(&self.sol[..n]);
        if polished <= before.max(1e-9 * scale) {
            x[..n].copy_from_slice(&self.sol[..n]);
            Some(polished)
        } else {
            Some(before)
        }
    }
}

impl QpSolver for ActiveSetSolver {
    fn name(&self) -> &'static str {
        "active-set"
    }

    fn reset(&mut self) {
        self.warm.clear();
    }

    fn solve(&mut self, qp: &Qp, x: &mut [f64]) -> QpStatus {
        let (n, m) = (qp.n(), qp.m());
        if n > self.max_n || m > self.max_m || x.len() < n || !qp.is_well_formed() {
            return QpStatus::NumericalFailure;
        }
        let p = n + 1;
        self.iterations = 0;
        // Ẽ columns: E_i = c_i ∘ g^{-1/2}, f_i = b_i + Σ_j c_ij a_j / g_j.
        for j in 0..n {
            self.xp[j] = 1.0 / qp.g[j].sqrt();
            self.sol[j] = qp.a[j] / qp.g[j];
        }
        let (xp, shift) = (&self.xp[..n], &self.sol[..n]);
        for (i, col) in self.e.chunks_exact_mut(p).take(m).enumerate() {
            let mut f = qp.b[i];
            for (((e, c), s), x) in col.iter_mut().zip(qp.row(i)).zip(shift).zip(xp) {
                *e = c * x;
                f += c * s;
            }
            col[n] = f;
        }
        self.u[..m].fill(0.0);
        self.passive[..m].fill(false);
        self.blocked[..m].fill(false);
        self.list.clear();
        // Warm start: the previous tick's active rows, as long as the least-squares
        // solution on them stays positive (dropping the most negative one otherwise).
        // Any such set is a valid starting point of Lawson and Hanson's iteration.
        for &i in &self.warm {
            if i < m && !self.passive[i] {
                self.passive[i] = true;
                self.list.push(i);
            }
        }
        while !self.list.is_empty() {
            if !self.passive_least_squares(p) {
                self.list.clear();
                break;
            }
            let worst = self.list.iter().copied().min_by(|&a, &b| self.z[a].total_cmp(&self.z[b]));
            match worst {
                Some(w) if self.z[w] <= 0.0 => self.list.retain(|&i| i != w),
                _ => break,
            }
        }
        self.passive[..m].fill(false);
        for &i in &self.list {
            self.passive[i] = true;
            self.u[i] = self.z[i];
        }

        let max_outer = 3 * m + 10;
        let mut inner_total = 0;
        let mut failed = false;
        'outer: loop {
            self.residual(p, m);
            if dot(&self.resid[..p], &self.resid[..p]).sqrt() < INCONSISTENT_RESIDUAL {
                // Lawson and Hanson's certificate of inconsistency (see the module doc).
                break;
            }
            // w = Ẽᵀ (e − Ẽ u) = −Ẽᵀ r.
            let mut best = None;
            let mut best_w = 1e-14;
            for i in 0..m {
                if self.passive[i] || self.blocked[i] {
                    continue;
                }
                let wi = -dot(&self.e[i * p..(i + 1) * p], &self.resid[..p]);
                self.w[i] = wi;
                if wi > best_w {
                    best_w = wi;
                    best = Some(i);
                }
            }
            let Some(t) = best else { break };
            self.iterations += 1;
            if self.iterations > max_outer {
                failed = true;
                break 'outer;
            }
            self.passive[t] = true;
            self.list.push(t);
            let mut first = true;
            loop {
                inner_total += 1;
                if inner_total > 10 * m + 50 {
                    failed = true;
                    break 'outer;
                }
                if !self.passive_least_squares(p) || (first && self.z[t] <= 0.0) {
                    if first {
                        // The new column does not help (dependent, or rounding): skip it
                        // until the passive set changes.
                        self.passive[t] = false;
                        self.list.retain(|&i| i != t);
                        self.blocked[t] = true;
                        break;
                    }
                    failed = true;
                    break 'outer;
                }
                first = false;
                if self.list.iter().all(|&i| self.z[i] > 0.0) {
                    for &i in &self.list {
                        self.u[i] = self.z[i];
                    }
                    self.blocked[..m].fill(false);
                    break;
                }
                // Step back towards u until a passive variable reaches zero.
                let mut alpha = 1.0f64;
                for &i in &self.list {
                    if self.z[i] <= 0.0 {
                        let a = self.u[i] / (self.u[i] - self.z[i]);
                        alpha = alpha.min(a);
                    }
                }
                for &i in &self.list {
                    self.u[i] += alpha * (self.z[i] - self.u[i]);
                }
                let (u, passive) = (&mut self.u, &mut self.passive);
                self.list.retain(|&i| {
                    if u[i] <= 1e-15 {
                        u[i] = 0.0;
                        passive[i] = false;
                        false
                    } else {
                        true
                    }
                });
            }
        }
        self.warm.clear();
        self.warm.extend_from_slice(&self.list);
        self.residual(p, m);
        let rn = self.resid[n];
        let rnorm = dot(&self.resid[..p], &self.resid[..p]).sqrt();
        // A vanishing residual is Lawson and Hanson's certificate of inconsistency; it
        // is also where a breakdown of the passive-set factorisation happens.
        if rnorm < INCONSISTENT_RESIDUAL || rn.abs() < 1e-12 {
            return QpStatus::Infeasible;
        }
        if failed {
            return QpStatus::NumericalFailure;
        }
        for (j, xj) in x.iter_mut().enumerate().take(n) {
            let y = -self.resid[j] / rn;
            *xj = y / qp.g[j].sqrt() - qp.a[j] / qp.g[j];
        }
        // The division by r_{n+1} loses digits when ‖y‖ is large (large task slacks);
        // polish: solve the equality-constrained problem on the active set found.
        // The bounds' scale is that of both polish's acceptance and the final check
        // (`Qp::feasibility_tolerance`), and polish measures the violation the check needs.
        let scale = qp.bound_scale();
        let violation = self.polish(qp, p, x, scale).unwrap_or_else(|| qp.max_violation(x));
        // Guard against an inaccurate answer near infeasibility.
        if violation > RELATIVE_FEASIBILITY * scale {
            return QpStatus::Infeasible;
        }
        QpStatus::Solved
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unconstrained_bounded_and_infeasible() {
        let mut qp = Qp::with_capacity(3, 8);
        let mut s = ActiveSetSolver::new(3, 8);
        let mut x = [0.0; 3];
        qp.reset(2).expect("fits");
        qp.g[..2].copy_from_slice(&[2.0, 2.0]);
        qp.a[..2].copy_from_slice(&[-2.0, -4.0]); // min (x-1)^2 + (y-2)^2
        assert_eq!(s.solve(&qp, &mut x), QpStatus::Solved);
        assert!((x[0] - 1.0).abs() < 1e-12 && (x[1] - 2.0).abs() < 1e-12);
        qp.push_row(&[-1.0, -1.0], -1.0).expect("fits"); // x + y <= 1
        assert_eq!(s.solve(&qp, &mut x), QpStatus::Solved);
        // Projection of (1, 2) onto x + y <= 1: (0, 1).
        assert!((x[0] - 0.0).abs() < 1e-10 && (x[1] - 1.0).abs() < 1e-10, "{x:?}");
        qp.push_bounds(0, 0.5, 10.0).expect("fits");
        assert_eq!(s.solve(&qp, &mut x), QpStatus::Solved);
        assert!((x[0] - 0.5).abs() < 1e-10 && (x[1] - 0.5).abs() < 1e-10, "{x:?}");
        qp.push_row(&[0.0, 1.0], 0.9).expect("fits"); // y >= 0.9 contradicts x >= 0.5, x + y <= 1
        assert_eq!(s.solve(&qp, &mut x), QpStatus::Infeasible);
        qp.b[0] = f64::NAN;
        assert_eq!(s.solve(&qp, &mut x), QpStatus::NumericalFailure);
    }
}
