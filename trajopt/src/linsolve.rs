//! The sparse symmetric indefinite solver interface IPOPT's KKT systems need.
//!
//! An interior-point method solves, a few times per iteration, systems
//! with the KKT matrix `K = [W + Σ + δ_w I, Jᵀ; J, −δ_c I]`, and reads the
//! inertia of `K` (how many eigenvalues are positive, negative, zero) to
//! decide on Hessian regularization. [`LdlSolver`] is that job and nothing
//! else — analyse a sparsity structure once, factor values on it, solve,
//! report the inertia — in the manner of Clarabel's `DirectLDLSolver`.
//! [`crate::kkt::KktFactor`] (a multifrontal `LDLᵀ`) implements it; the
//! IPOPT backend hands IPOPT an implementation through IPOPT's MA27 entry
//! points, one instance per solve.

use crate::kkt::KktError;

/// The inertia of a factored symmetric matrix: how many of its
/// eigenvalues are positive, negative and zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Inertia {
    /// Positive eigenvalues.
    pub positive: usize,
    /// Negative eigenvalues.
    pub negative: usize,
    /// Zero eigenvalues (to working precision).
    pub zero: usize,
}

/// A direct `LDLᵀ` solver for sparse symmetric indefinite matrices.
pub trait LdlSolver: Send {
    /// Analyses the structure of an `n × n` symmetric matrix given by
    /// 0-based triplets `(rows[k], cols[k])` of either triangle
    /// (duplicates are summed at factorization).
    ///
    /// # Errors
    /// An index outside the matrix, or an analysis that fails.
    fn analyse(n: usize, rows: &[usize], cols: &[usize]) -> Result<Self, KktError>
    where
        Self: Sized;

    /// Factors the matrix whose triplet values (in the analysed order) are
    /// `values`, with relative pivot threshold `pivot_tolerance`; returns
    /// its inertia.
    ///
    /// # Errors
    /// Too few or non-finite values, or a matrix singular to working
    /// precision.
    fn factor(&mut self, values: &[f64], pivot_tolerance: f64) -> Result<Inertia, KktError>;

    /// When factorizations must stop (wall clock), if ever: one running
    /// past it is abandoned with [`KktError::Interrupted`]. The default
    /// ignores it (a solver that cannot be interrupted).
    fn set_deadline(&mut self, _deadline: Option<std::time::Instant>) {}

    /// Solves `K x = rhs` in place with the latest factor.
    ///
    /// # Errors
    /// No factor, or a right-hand side of the wrong length.
    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), KktError>;

    /// The inertia of the latest factor, if there is one.
    fn inertia(&self) -> Option<Inertia>;
}
