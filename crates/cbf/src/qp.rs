//! The QP every solver of this crate solves, in one dense form:
//!
//! ```text
//! minimise ½ xᵀ diag(g) x + aᵀ x   subject to   C x ≥ b   (row by row)
//! ```
//!
//! `g > 0` (the CBF-QP's Hessian is diagonal: 2 for joint velocities, 2 l for slacks).
//! `C` is stored row-major, `m × n`. Storage is allocated once for the largest problem
//! ([`Qp::with_capacity`]) and reused every tick.

/// Outcome of a solve. Anything but `Solved` must be treated as "no safe command":
/// the controller then commands zero velocity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpStatus {
    /// An optimal point was found.
    Solved,
    /// The constraints cannot all hold.
    Infeasible,
    /// The solver gave up (iteration limit, or a numerical breakdown).
    NumericalFailure,
}

/// The largest row violation a solution may have, relative to [`Qp::bound_scale`].
pub const RELATIVE_FEASIBILITY: f64 = 1e-7;

/// A dense QP with preallocated storage.
#[derive(Debug, Clone)]
pub struct Qp {
    n: usize,
    m: usize,
    cap_n: usize,
    cap_m: usize,
    /// Hessian diagonal (`n`).
    pub g: Vec<f64>,
    /// Linear term (`n`).
    pub a: Vec<f64>,
    /// Constraint matrix, row-major (`m × n`, capacity `cap_m × cap_n`).
    pub c: Vec<f64>,
    /// Constraint bounds (`m`).
    pub b: Vec<f64>,
}

/// A QP whose sizes exceed the preallocated capacity.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CapacityError {
    /// Variables asked for.
    pub n: usize,
    /// Rows asked for.
    pub m: usize,
}

impl std::fmt::Display for CapacityError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "a QP of {} variables and {} rows exceeds the preallocated capacity", self.n, self.m)
    }
}

impl std::error::Error for CapacityError {}

impl Qp {
    /// Storage for up to `cap_n` variables and `cap_m` rows.
    pub fn with_capacity(cap_n: usize, cap_m: usize) -> Self {
        Qp {
            n: 0,
            m: 0,
            cap_n,
            cap_m,
            g: vec![0.0; cap_n],
            a: vec![0.0; cap_n],
            c: vec![0.0; cap_n * cap_m],
            b: vec![0.0; cap_m],
        }
    }

    /// The largest number of variables it has room for.
    pub fn max_n(&self) -> usize {
        self.cap_n
    }

    /// The largest number of rows it has room for.
    pub fn max_m(&self) -> usize {
        self.cap_m
    }

    /// Starts a problem of `n` variables with no rows: g = 1, a = 0.
    pub fn reset(&mut self, n: usize) -> Result<(), CapacityError> {
        if n > self.cap_n {
            return Err(CapacityError { n, m: 0 });
        }
        self.n = n;
        self.m = 0;
        self.g[..n].fill(1.0);
        self.a[..n].fill(0.0);
        Ok(())
    }

    /// Appends a row `cᵀ x ≥ b` (c of length n); returns its index.
    pub fn push_row(&mut self, c: &[f64], b: f64) -> Result<usize, CapacityError> {
        if self.m >= self.cap_m || c.len() != self.n {
            return Err(CapacityError { n: c.len(), m: self.m + 1 });
        }
        let i = self.m;
        self.c[i * self.n..(i + 1) * self.n].copy_from_slice(c);
        self.b[i] = b;
        self.m += 1;
        Ok(i)
    }

    /// Appends `x_j ≥ lo` and `x_j ≤ hi` (as `−x_j ≥ −hi`); returns the first row's index.
    pub fn push_bounds(&mut self, j: usize, lo: f64, hi: f64) -> Result<usize, CapacityError> {
        if self.m + 2 > self.cap_m || j >= self.n {
            return Err(CapacityError { n: j + 1, m: self.m + 2 });
        }
        let i = self.m;
        for (k, (sign, bound)) in [(1.0, lo), (-1.0, -hi)].into_iter().enumerate() {
            let row = &mut self.c[(i + k) * self.n..(i + k + 1) * self.n];
            row.fill(0.0);
            row[j] = sign;
            self.b[i + k] = bound;
        }
        self.m += 2;
        Ok(i)
    }

    /// Drops every row from index `m` on.
    pub fn truncate_rows(&mut self, m: usize) {
        self.m = self.m.min(m);
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of rows.
    pub fn m(&self) -> usize {
        self.m
    }

    /// Row `i` of `C`.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.c[i * self.n..(i + 1) * self.n]
    }

    /// Objective value at `x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        (0..self.n).map(|j| 0.5 * self.g[j] * x[j] * x[j] + self.a[j] * x[j]).sum()
    }

    /// Largest violation `max(0, b_i − c_iᵀ x)` over the rows.
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        (0..self.m).map(|i| self.b[i] - dot(self.row(i), &x[..self.n])).fold(0.0, f64::max)
    }

    /// The scale feasibility is judged at: `1 + max_i |b_i|`.
    pub fn bound_scale(&self) -> f64 {
        1.0 + self.b[..self.m].iter().fold(0.0f64, |s, v| s.max(v.abs()))
    }

    /// The largest violation a point may have and still count as feasible:
    /// [`RELATIVE_FEASIBILITY`] × [`Qp::bound_scale`]. Both solvers refuse to call a
    /// point `Solved` beyond it.
    pub fn feasibility_tolerance(&self) -> f64 {
        RELATIVE_FEASIBILITY * self.bound_scale()
    }

    /// Whether every coefficient is finite and the Hessian positive.
    pub fn is_well_formed(&self) -> bool {
        self.g[..self.n].iter().all(|v| *v > 0.0)
            && all_finite(&self.g[..self.n])
            && all_finite(&self.a[..self.n])
            && all_finite(&self.c[..self.n * self.m])
            && all_finite(&self.b[..self.m])
    }
}

/// Whether no value is infinite or NaN. It counts the values whose exponent bits are all
/// set instead of stopping at the first: a loop without an early exit is vectorised, and
/// every controller tick checks a few hundred coefficients twice (once when the QP is
/// assembled, once by the solver).
fn all_finite(v: &[f64]) -> bool {
    const EXPONENT: u64 = 0x7ff0_0000_0000_0000;
    v.iter().map(|x| u64::from(x.to_bits() & EXPONENT == EXPONENT)).sum::<u64>() == 0
}

pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// A QP solver with its own preallocated workspace.
pub trait QpSolver {
    /// Short name for reports ("active-set", "clarabel").
    fn name(&self) -> &'static str;
    /// Solves `qp`, writing the solution into `x[..qp.n()]` when `Solved`.
    fn solve(&mut self, qp: &Qp, x: &mut [f64]) -> QpStatus;
    /// Forgets anything carried from one solve to the next (warm starts), so that a new
    /// sequence of problems is solved as from a fresh solver.
    fn reset(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_qp_is_well_formed_only_when_every_coefficient_is_finite_and_the_hessian_positive() {
        let mut qp = Qp::with_capacity(3, 4);
        qp.reset(3).expect("fits");
        qp.push_row(&[1.0, -2.0, f64::MAX], -f64::MAX).expect("fits");
        qp.push_bounds(1, -1.0, 1.0).expect("fits");
        assert!(qp.is_well_formed(), "the largest finite values are finite");
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -f64::NAN] {
            for k in 0..4 {
                let mut q = qp.clone();
                let (n, m) = (q.n(), q.m());
                match k {
                    0 => q.g[2] = bad,
                    1 => q.a[0] = bad,
                    2 => q.c[n * 2 + 1] = bad,
                    _ => q.b[m - 1] = bad,
                }
                assert!(!q.is_well_formed(), "{bad} in array {k}");
            }
        }
        let mut q = qp.clone();
        q.g[1] = 0.0;
        assert!(!q.is_well_formed(), "a Hessian entry of zero");
        // Storage beyond the problem's size is not looked at.
        let mut q = qp.clone();
        q.truncate_rows(1);
        q.b[2] = f64::NAN;
        assert!(q.is_well_formed());
    }
}
