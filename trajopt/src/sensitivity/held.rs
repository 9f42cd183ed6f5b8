//! Active-set changes of a correction, on the factor of the base point's
//! active set: the limits (variable bounds and inequality rows) that the
//! first-order step crosses are *held*, and the active rows whose
//! multiplier it turns to the wrong sign are *released*, by a small dense
//! complementarity problem on the Schur complement of the factored
//! system.
//!
//! The step of the active set's system solves `K s = b` (the free
//! variables, then the active rows). Each change adds a column `c_w` to
//! the system with a coefficient `t_w ≥ 0`, so `s = s₀ + Σ_w y_w t_w`,
//! `y_w = K⁻¹ c_w`:
//! - a held limit `aᵀ dx_F ≥ β` adds `c = [a; 0]` (its multiplier `t`
//!   enters the stationarity rows), and must keep `aᵀ dx_F − β ≥ 0`;
//! - a released row adds a unit column on its own row (`t` is how far
//!   the row moves inside its range), and must keep its multiplier of
//!   the limit's sign, `≥ 0`.
//!
//! Each condition is `q_w + (M t)_w ≥ 0` with `M_wv = f_wᵀ y_v` (`f_w` the
//! condition's functional), complementary to `t_w ≥ 0`: a linear
//! complementarity problem. Its matrix is monotone at a strict minimum
//! (`M + Mᵀ ⪰ 0`: `(K⁻¹)_FF ⪰ 0` for the holds, `−(K⁻¹)_λλ ⪰ 0` for the
//! releases, the coupling antisymmetric), so Lemke's method solves it
//! ([`lemke`]). This is the parametric QP's directional derivative when the
//! active set changes (Ralph & Dempe), formed the way Schur-complement
//! active-set QP methods (Gill, Murray, Saunders & Wright; qpOASES's Schur
//! variant) change the active set of a factored KKT matrix: one back-solve
//! per change and a dense solve of the size of the changes.

use nalgebra::{DMatrix, DVector};

/// Which side of its range a limit holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Side {
    /// `value ≥ lower`.
    Lower,
    /// `value ≤ upper`.
    Upper,
}

impl Side {
    /// `+1` for a lower limit, `−1` for an upper one: the limit is
    /// `sign · (value − limit) ≥ 0`.
    pub(super) fn sign(self) -> f64 {
        match self {
            Side::Lower => 1.0,
            Side::Upper => -1.0,
        }
    }
}

/// What a change is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Of {
    /// A free variable's bound, held.
    Bound(usize),
    /// An inactive inequality row, held.
    Row(usize),
    /// An active inequality row, released (at the limit `side`).
    Release(usize),
}

/// A change of the active set made by a correction.
#[derive(Debug, Clone)]
pub(super) struct Limit {
    /// The variable or row.
    pub of: Of,
    /// Its side.
    pub side: Side,
    /// The limit's value (the bound, or the row's bound).
    pub limit: f64,
    /// Its column `c`, in the system's coordinates.
    pub column: Vec<(usize, f64)>,
    /// Its condition's functional `f` (a hold's is its column `[a; 0]`),
    /// and the constant: the condition is `fᵀ s + constant ≥ 0` (a hold's
    /// constant is `−β`, a release's its base multiplier, signed).
    pub f: Vec<(usize, f64)>,
    /// The condition's constant.
    pub constant: f64,
    /// By how much the step that found it crossed it (linearized), or
    /// turned its multiplier.
    pub crossing: f64,
    /// `K⁻¹ c`.
    pub y: Vec<f64>,
}

/// The changes and their coefficients.
#[derive(Debug, Clone, Default)]
pub(super) struct Held {
    /// The changes.
    pub limits: Vec<Limit>,
    /// Their coefficients `t ≥ 0` (a hold's multiplier, a release's move
    /// inside; a change at zero is not made).
    pub mu: Vec<f64>,
}

impl Held {
    /// `M_wv = f_wᵀ y_v`.
    pub(super) fn schur(&self) -> DMatrix<f64> {
        let k = self.limits.len();
        DMatrix::from_fn(k, k, |w, v| dot(&self.limits[w].f, &self.limits[v].y))
    }

    /// `s += Σ_w y_w c_w`.
    pub(super) fn add_to(&self, s: &mut [f64], c: &[f64]) {
        for (l, &cw) in self.limits.iter().zip(c) {
            if cw != 0.0 {
                s.iter_mut().zip(&l.y).for_each(|(s, y)| *s += cw * y);
            }
        }
    }

    /// The changes made (a positive coefficient).
    pub(super) fn binding(&self) -> Vec<usize> {
        (0..self.limits.len())
            .filter(|&w| self.mu[w] > 0.0)
            .collect()
    }
}

/// `aᵀ s` over `a`'s entries.
pub(super) fn dot(a: &[(usize, f64)], s: &[f64]) -> f64 {
    a.iter().map(|&(p, c)| c * s[p]).sum()
}

/// The regularization of the Schur complement's solves, relative to its
/// largest diagonal entry: a held limit can be dependent on the active
/// rows and on the other held limits (a bound where a defect row already
/// fixes the variable), which makes `M` singular; the correction's own
/// checks judge the point the regularized solve gives.
const RELATIVE_REGULARIZATION: f64 = 1e-10;

/// `ε` of `M` on `set`: [`RELATIVE_REGULARIZATION`] of its largest
/// diagonal entry.
fn regularization(m: &DMatrix<f64>, set: impl Iterator<Item = usize>) -> f64 {
    let scale = set.map(|w| m[(w, w)].abs()).fold(0.0, f64::max);
    RELATIVE_REGULARIZATION * scale.max(f64::MIN_POSITIVE)
}

/// `(M + εI)` restricted to `set`, factored: `None` when singular even so.
pub(super) fn factor_on(
    m: &DMatrix<f64>,
    set: &[usize],
) -> Option<nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>> {
    let k = set.len();
    let eps = regularization(m, set.iter().copied());
    let sub = DMatrix::from_fn(k, k, |i, j| {
        m[(set[i], set[j])] + if i == j { eps } else { 0.0 }
    });
    let lu = sub.lu();
    lu.is_invertible().then_some(lu)
}

/// `t ≥ 0` with `q + M t ≥ 0` and `tᵀ(q + M t) = 0`, by Lemke's
/// complementary pivoting (the covering vector of ones, a dense
/// tableau), with `M` regularized as [`factor_on`] does. `None` on a ray
/// (no solution, which a monotone `M` rules out only when the problem is
/// feasible) or after `50 k + 100` pivots.
pub(super) fn lemke(m: &DMatrix<f64>, q: &DVector<f64>) -> Option<DVector<f64>> {
    let k = q.len();
    if q.iter().all(|&v| v >= 0.0) {
        return Some(DVector::zeros(k));
    }
    let eps = regularization(m, 0..k);
    // Columns: w (0..k), t (k..2k), the artificial t₀ (2k); the rows read
    // `w − M t − 1 t₀ = q` with the basis' values on the right.
    let cols = 2 * k + 1;
    let mut tab = DMatrix::<f64>::zeros(k, cols);
    let mut rhs = q.clone();
    for i in 0..k {
        tab[(i, i)] = 1.0;
        for j in 0..k {
            tab[(i, k + j)] = -m[(i, j)] - if i == j { eps } else { 0.0 };
        }
        tab[(i, 2 * k)] = -1.0;
    }
    let mut basis: Vec<usize> = (0..k).collect();
    let pivot = |tab: &mut DMatrix<f64>, rhs: &mut DVector<f64>, r: usize, c: usize| {
        let p = tab[(r, c)];
        for j in 0..cols {
            tab[(r, j)] /= p;
        }
        rhs[r] /= p;
        for i in 0..k {
            if i != r {
                let f = tab[(i, c)];
                if f != 0.0 {
                    for j in 0..cols {
                        tab[(i, j)] -= f * tab[(r, j)];
                    }
                    rhs[i] -= f * rhs[r];
                }
            }
        }
    };
    // t₀ enters at the most negative q.
    let r0 = (0..k).min_by(|&a, &b| q[a].total_cmp(&q[b]))?;
    let mut leaving = basis[r0];
    pivot(&mut tab, &mut rhs, r0, 2 * k);
    basis[r0] = 2 * k;
    let tol = 1e-12;
    for _ in 0..50 * k + 100 {
        // The complement of the variable that left enters.
        let entering = if leaving < k {
            leaving + k
        } else {
            leaving - k
        };
        let mut best: Option<(usize, f64)> = None;
        for i in 0..k {
            let a = tab[(i, entering)];
            if a > tol {
                let ratio = rhs[i] / a;
                let better = match best {
                    None => true,
                    // Ties: let t₀ leave first (the end), else the lower row.
                    Some((b, br)) => {
                        ratio < br - 1e-14
                            || (ratio <= br + 1e-14 && basis[i] == 2 * k && basis[b] != 2 * k)
                    }
                };
                if better {
                    best = Some((i, ratio));
                }
            }
        }
        let (r, _) = best?;
        leaving = basis[r];
        pivot(&mut tab, &mut rhs, r, entering);
        basis[r] = entering;
        if leaving == 2 * k {
            let mut t = DVector::zeros(k);
            for (i, &b) in basis.iter().enumerate() {
                if (k..2 * k).contains(&b) {
                    t[b - k] = rhs[i].max(0.0);
                }
            }
            return Some(t);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks the complementarity conditions of a solution.
    fn complementary(m: &DMatrix<f64>, q: &DVector<f64>, mu: &DVector<f64>) {
        let s = m * mu + q;
        for i in 0..q.len() {
            assert!(mu[i] >= 0.0, "μ {mu}");
            assert!(s[i] >= -1e-9, "slack {s}");
            assert!((mu[i] * s[i]).abs() <= 1e-9, "μ {mu}, slack {s}");
        }
    }

    #[test]
    fn a_positive_definite_problem_meets_its_conditions() {
        let m = DMatrix::from_row_slice(3, 3, &[4.0, 1.0, 0.5, 1.0, 3.0, -1.0, 0.5, -1.0, 2.0]);
        for q in [
            [-1.0, -1.0, -1.0],
            [1.0, -2.0, 0.5],
            [2.0, 2.0, 2.0],
            [-3.0, 1.0, -0.1],
        ] {
            let q = DVector::from_row_slice(&q);
            let mu = lemke(&m, &q).expect("it ends");
            complementary(&m, &q, &mu);
        }
    }

    #[test]
    fn a_monotone_unsymmetric_problem_meets_its_conditions() {
        // A hold and a release: symmetric positive parts, an antisymmetric
        // coupling.
        let m = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, -1.0, 0.5]);
        for q in [[-1.0, -1.0], [-1.0, 1.0], [1.0, -1.0], [1.0, 1.0]] {
            let q = DVector::from_row_slice(&q);
            let mu = lemke(&m, &q).expect("it ends");
            complementary(&m, &q, &mu);
        }
    }

    #[test]
    fn a_singular_problem_is_solved_too() {
        // Two copies of one limit: any split of the multiplier is a
        // solution; the slack must close.
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let q = DVector::from_row_slice(&[-2.0, -2.0]);
        let mu = lemke(&m, &q).expect("it ends");
        let s = &m * &mu + &q;
        assert!(s.amax() < 1e-6, "slack {s}");
        assert!(mu.iter().all(|&v| v >= 0.0));
    }
}
