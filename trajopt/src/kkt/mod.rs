//! A multifrontal `LDLᵀ` with threshold pivoting for IPOPT's KKT systems.
//!
//! IPOPT solves augmented systems `K d = r`,
//! `K = [W + Σ + δ_w I, Jᵀ; J, −δ_c I]`, a few times per iteration, and
//! needs the inertia of `K` (its number of negative eigenvalues) to decide
//! on Hessian regularization. This module factors `P K Pᵀ = L D Lᵀ`, `L`
//! unit lower triangular and `D` block diagonal with 1×1 and 2×2 blocks, the
//! way HSL's MA27 and MA57 do (Duff and Reid's multifrontal method):
//!
//! 1. **Analysis** (once per sparsity structure). AMD (faer's) orders the
//!    pattern of `K`; the elimination tree is put in postorder, and columns
//!    with nested patterns are grouped into supernodes, each one dense
//!    *front*.
//! 2. **Factorization.** The fronts are processed children first. A front
//!    holds its supernode's entries of `K` and its children's Schur
//!    complements (*contribution blocks*, kept on a stack). Its pivots are
//!    chosen by the threshold test of Duff and Reid: a 1×1 pivot `a_jj`
//!    must satisfy `|a_jj| ≥ u · max_i |a_ij|`, a 2×2 pivot `P` must satisfy
//!    `|P⁻¹| [max_i |a_ij|, max_i |a_ir|]ᵀ ≤ [1/u, 1/u]ᵀ`, with `u` IPOPT's
//!    `ma27_pivtol`. A column that finds no acceptable pivot in its front is
//!    *delayed*: it goes to the parent's front, where more rows are fully
//!    summed. This is what makes the factorization stable on KKT matrices
//!    whose constraint rows have zero diagonals.
//! 3. **Solve.** Forward substitution with `L`, the block diagonal `D`, and
//!    back substitution with `Lᵀ`.
//!
//! By Sylvester's law the inertia of `K` is that of `D`: a 1×1 block counts
//! by its sign, a 2×2 block by its determinant's (negative: one negative
//! eigenvalue) and trace's (both eigenvalues have its sign).

use crate::linsolve::Inertia;

const NONE: usize = usize::MAX;

/// Below this fraction of the largest entry of `K`, a pivot is zero.
pub const ZERO_PIVOT: f64 = 1e-20;

/// Delayed pivots may grow a front to at most this many times the analysed
/// largest front ([`FRONT_FLOOR`] rows at least); past it the factorization
/// is refused with [`KktError::FrontGrowth`].
pub const FRONT_GROWTH: usize = 8;

/// The least front bound, rows (a dense front of 2048 rows is ~3·10⁹ flops).
pub const FRONT_FLOOR: usize = 2048;

/// Why a KKT matrix could not be analysed or factored.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KktError {
    /// A triplet index is outside `0..n`.
    #[error("entry {entry} at ({row}, {col}) is outside a {n}×{n} matrix")]
    IndexOutOfRange {
        /// Triplet position.
        entry: usize,
        /// Its row (0-based).
        row: usize,
        /// Its column (0-based).
        col: usize,
        /// The dimension.
        n: usize,
    },
    /// The ordering failed (faer's error text).
    #[error("ordering failed: {0}")]
    Analysis(String),
    /// The value array is shorter than the structure.
    #[error("{got} values for {expected} structural entries")]
    ValueCount {
        /// Values given.
        got: usize,
        /// Entries in the structure.
        expected: usize,
    },
    /// A non-finite value.
    #[error("non-finite value in the matrix")]
    NotFinite,
    /// A solve was asked of no factor (none yet, or the latest
    /// factorization failed), or with a right-hand side of the wrong length.
    #[error("no factor to solve with (or a right-hand side of {got} values for {n})")]
    NotFactored {
        /// Length of the right-hand side.
        got: usize,
        /// The dimension.
        n: usize,
    },
    /// The factorization ran past its deadline and was abandoned.
    #[error("the factorization was stopped at its deadline")]
    Interrupted,
    /// Delayed pivots grew a front to `front` rows, past `limit`. Pivots that
    /// fail the threshold front after front cascade towards a dense root
    /// (measured: a 7,995-row KKT of rotation-3x3 whose largest analysed
    /// front is ~130 rows grew one to 7,857, a minute of work): the matrix
    /// is near-singular at the pivot threshold. IPOPT is told it is singular
    /// (MA27's rank-deficient warning), so it regularizes the matrix instead.
    #[error("delayed pivots grew a front to {front} rows (bound {limit})")]
    FrontGrowth {
        /// Rows of the front.
        front: usize,
        /// The bound.
        limit: usize,
    },
    /// The matrix is singular to working precision (`rank` of `n`).
    #[error("singular matrix (numerical rank {rank} of {n})")]
    Singular {
        /// Pivots found.
        rank: usize,
        /// The dimension.
        n: usize,
    },
}

/// One supernode of the assembly tree (columns in the postordered numbering).
///
/// A front's local layout, before delayed rows are added in front, is the
/// supernode's columns `first..end` and then `rows`.
#[derive(Debug, Clone)]
struct Node {
    /// Its columns `first..end`.
    first: usize,
    end: usize,
    /// Number of children (their contribution blocks are on top of the stack).
    children: usize,
    /// Rows below the supernode, ascending.
    rows: Vec<usize>,
    /// Local position of each of `rows` in the parent's layout.
    up: Vec<usize>,
    /// Entries of `K` assembled here: `(value slot, local row, local col)`,
    /// local row ≥ local col.
    entries: Vec<(usize, usize, usize)>,
}

/// Column patterns, flat: column `j` is `row[ptr[j]..ptr[j + 1]]`.
struct Pattern {
    ptr: Vec<usize>,
    row: Vec<usize>,
}

impl Pattern {
    fn col(&self, j: usize) -> &[usize] {
        &self.row[self.ptr[j]..self.ptr[j + 1]]
    }
}

mod analysis;
mod factor;

/// The numeric factor of one front.
#[derive(Debug, Clone, Default)]
struct FrontFactor {
    /// Global (postordered) indices of the front's rows, pivots first.
    index: Vec<usize>,
    /// Pivots eliminated.
    eliminated: usize,
    /// `L` below the pivots: column `c` holds rows `c+1..m` at `c * m`.
    l: Vec<f64>,
    /// Pivot blocks: `(position, size)` and the inverse `[a, b, c]` of
    /// `[[d00, d10], [d10, d11]]` (size 2) or `[1/d, 0, 0]` (size 1).
    pivots: Vec<(usize, usize, [f64; 3])>,
}

/// The analysed structure and the latest numeric factor of one KKT matrix
/// (a clone is an independent copy, its workspace included: runs that
/// share one factor read-only each solve with their own clone).
#[derive(Clone)]
pub struct KktFactor {
    n: usize,
    /// Input triplet `k` adds its value to `values[slot[k]]`.
    slot: Vec<usize>,
    values: Vec<f64>,
    /// The value slots `(col, row)`, `row ≥ col`, sorted.
    keys: Vec<(usize, usize)>,
    /// The full symmetric pattern, by column.
    fptr: Vec<usize>,
    frow: Vec<usize>,
    /// `order[new] = old`.
    order: Vec<usize>,
    nodes: Vec<Node>,
    factors: Vec<FrontFactor>,
    // Workspace.
    front: Vec<f64>,
    stack_val: Vec<f64>,
    stack_idx: Vec<usize>,
    /// `(value offset, index offset, size, delayed, node)` of each stacked block.
    stack: Vec<(usize, usize, usize, usize, usize)>,
    map: Vec<usize>,
    wcb: Vec<f64>,
    work: Vec<f64>,
    x: Vec<f64>,
    factored: bool,
    /// Pivots delayed in the latest factorization (summed over fronts).
    delayed: usize,
    /// Inertia of the latest factor (through [`crate::linsolve::LdlSolver`]).
    inertia: Option<Inertia>,
    /// When a factorization must stop, if ever (checked between fronts:
    /// a matrix whose pivots are delayed front after front can grow its
    /// fronts towards a dense root, seconds of work).
    deadline: Option<std::time::Instant>,
    /// The front bound, if set ([`KktFactor::set_front_limit`]).
    front_limit: Option<usize>,
}

impl std::fmt::Debug for KktFactor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("KktFactor")
            .field("n", &self.n)
            .field("entries", &self.slot.len())
            .field("supernodes", &self.nodes.len())
            .field("factored", &self.factored)
            .finish()
    }
}

impl KktFactor {
    /// The number of supernodes (fronts).
    pub fn supernodes(&self) -> usize {
        self.nodes.len()
    }

    /// Pivots delayed to a parent front in the latest factorization.
    pub fn delayed(&self) -> usize {
        self.delayed
    }

    /// Sets the largest front, in rows, that delayed pivots may grow a
    /// factorization's front to (`None`: [`FRONT_GROWTH`] times the
    /// analysed largest front, at least [`FRONT_FLOOR`]).
    pub fn set_front_limit(&mut self, rows: Option<usize>) {
        self.front_limit = rows;
    }
}

impl crate::linsolve::LdlSolver for KktFactor {
    fn analyse(n: usize, rows: &[usize], cols: &[usize]) -> Result<Self, KktError> {
        Self::analyze(n, rows, cols)
    }

    fn factor(&mut self, values: &[f64], pivot_tolerance: f64) -> Result<Inertia, KktError> {
        let negative = self.factorize(values, pivot_tolerance)?;
        let inertia = Inertia {
            positive: self.n - negative,
            negative,
            zero: 0,
        };
        self.inertia = Some(inertia);
        Ok(inertia)
    }

    fn set_deadline(&mut self, deadline: Option<std::time::Instant>) {
        self.deadline = deadline;
    }

    fn solve(&mut self, rhs: &mut [f64]) -> Result<(), KktError> {
        if KktFactor::solve(self, rhs) {
            Ok(())
        } else {
            Err(KktError::NotFactored {
                got: rhs.len(),
                n: self.n,
            })
        }
    }

    fn inertia(&self) -> Option<Inertia> {
        if self.factored {
            self.inertia
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dense symmetric matrix as lower triplets.
    fn triplets(a: &[Vec<f64>]) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
        let (mut r, mut c, mut v) = (Vec::new(), Vec::new(), Vec::new());
        for (i, row) in a.iter().enumerate() {
            for (j, &x) in row.iter().enumerate().take(i + 1) {
                if x != 0.0 || i == j {
                    r.push(i);
                    c.push(j);
                    v.push(x);
                }
            }
        }
        (r, c, v)
    }

    fn mul(a: &[Vec<f64>], x: &[f64]) -> Vec<f64> {
        a.iter()
            .map(|row| row.iter().zip(x).map(|(p, q)| p * q).sum())
            .collect()
    }

    /// A KKT matrix `[H Jᵀ; Jᵀ 0]` with a zero-diagonal constraint block
    /// solves exactly and reports `m` negative eigenvalues.
    #[test]
    fn kkt_with_zero_diagonal() {
        // H = diag(2, 1, 3, 1), J = [[1, 1, 0, 0], [0, 1, 0, 1]].
        let a = vec![
            vec![2.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            vec![0.0, 1.0, 0.0, 0.0, 1.0, 1.0],
            vec![0.0, 0.0, 3.0, 0.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0, 1.0, 0.0, 1.0],
            vec![1.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            vec![0.0, 1.0, 0.0, 1.0, 0.0, 0.0],
        ];
        let (r, c, v) = triplets(&a);
        let mut f = KktFactor::analyze(6, &r, &c).expect("analysis");
        assert_eq!(f.factorize(&v, 1e-8).expect("factorization"), 2);
        let x = [1.0, -2.0, 0.5, 3.0, -1.0, 2.0];
        let mut b = mul(&a, &x);
        assert!(f.solve(&mut b));
        for (p, q) in b.iter().zip(&x) {
            assert!((p - q).abs() < 1e-12, "{p} vs {q}");
        }
    }
}
