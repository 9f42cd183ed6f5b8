//! The multifrontal `LDLᵀ` ([`trajopt::kkt`]) against dense linear algebra:
//! solutions, inertia, singular and malformed input.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use proptest::prelude::*;
use trajopt::kkt::{KktError, KktFactor};

/// The lower triangle of a symmetric matrix as 1-based triplets, with every
/// diagonal entry present (as IPOPT gives them) and the off-diagonal zeros
/// left out.
fn triplets(a: &DMatrix<f64>) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let (mut r, mut c, mut v) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..a.ncols() {
        for i in j..a.nrows() {
            if a[(i, j)] != 0.0 || i == j {
                r.push(i);
                c.push(j);
                v.push(a[(i, j)]);
            }
        }
    }
    (r, c, v)
}

/// A KKT matrix `[H + σI, Jᵀ; J, −δI]` from a seed: `H` sparse symmetric
/// (possibly indefinite), `J` sparse `m × n`, each row with an entry.
fn kkt(n: usize, m: usize, seed: u64, sigma: f64, delta: f64, density: f64) -> DMatrix<f64> {
    let mut state = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
    let mut next = move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((state >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let dim = n + m;
    let mut a = DMatrix::zeros(dim, dim);
    for j in 0..n {
        a[(j, j)] = sigma + 4.0 * next() - 1.0;
        for i in j + 1..n {
            if next() < density {
                let v = 2.0 * next() - 1.0;
                a[(i, j)] = v;
                a[(j, i)] = v;
            }
        }
    }
    for r in 0..m {
        let forced = (next() * n as f64) as usize % n;
        for j in 0..n {
            if j == forced || next() < density {
                let v = 2.0 * next() - 1.0 + if j == forced { 2.0 } else { 0.0 };
                a[(n + r, j)] = v;
                a[(j, n + r)] = v;
            }
        }
        a[(n + r, n + r)] = -delta;
    }
    a
}

fn negative_eigenvalues(a: &DMatrix<f64>) -> (usize, f64) {
    let eig = SymmetricEigen::new(a.clone());
    let neg = eig.eigenvalues.iter().filter(|&&l| l < 0.0).count();
    let smallest = eig
        .eigenvalues
        .iter()
        .fold(f64::INFINITY, |m, &l| m.min(l.abs()));
    (neg, smallest)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// On random nonsingular KKT matrices (zero or tiny dual diagonals,
    /// indefinite Hessian blocks) the factor reports the inertia the
    /// eigenvalues give, at IPOPT's loose threshold 1e-8 and at MA27's
    /// default 0.1. At 0.1 it solves to a relative residual of 1e-10; at
    /// 1e-8 (whose pivots may grow by up to 1e8) it does after two steps of
    /// iterative refinement, as IPOPT runs them.
    #[test]
    fn solves_and_counts_inertia(
        n in 1usize..30,
        mfrac in 0.0f64..1.0,
        seed in any::<u64>(),
        sigma in prop_oneof![Just(0.0), 0.0f64..3.0],
        delta in prop_oneof![Just(0.0), Just(1e-9), 0.0f64..0.5],
        density in 0.05f64..0.6,
    ) {
        let m = ((n as f64) * mfrac) as usize;
        let a = kkt(n, m, seed, sigma, delta, density);
        let (neg, smallest) = negative_eigenvalues(&a);
        let norm = a.amax();
        prop_assume!(smallest > 1e-6 * norm.max(1.0));
        let (r, c, v) = triplets(&a);
        let x = DVector::from_fn(n + m, |i, _| (i as f64 * 0.37).sin() + 0.5);
        let b = &a * &x;
        let residual = |sol: &DVector<f64>| (&a * sol - &b).amax() / (norm * sol.amax() + b.amax());
        let mut f = KktFactor::analyze(n + m, &r, &c).expect("analysis");
        for u in [0.1, 1e-8] {
            prop_assert_eq!(f.factorize(&v, u).expect("factorization"), neg);
            let mut sol: Vec<f64> = b.iter().copied().collect();
            prop_assert!(f.solve(&mut sol));
            let mut sol = DVector::from_vec(sol);
            let steps = if u < 0.1 { 2 } else { 0 };
            for _ in 0..steps {
                let mut d: Vec<f64> = (&b - &a * &sol).iter().copied().collect();
                prop_assert!(f.solve(&mut d));
                sol += DVector::from_vec(d);
            }
            let res = residual(&sol);
            prop_assert!(res < 1e-10, "u = {u}: relative residual {res:e}");
        }
    }
}

/// The threshold test delays a pivot that is small against its column:
/// `[ε 1; 1 0]` needs the 2×2 pivot, never `ε` alone (which would make an
/// `L` entry of `1/ε`), and the solution is exact.
#[test]
fn a_tiny_diagonal_is_not_a_pivot() {
    let eps = 1e-14;
    let a = DMatrix::from_row_slice(3, 3, &[eps, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0]);
    let (neg, _) = negative_eigenvalues(&a);
    let (r, c, v) = triplets(&a);
    let mut f = KktFactor::analyze(3, &r, &c).expect("analysis");
    assert_eq!(f.factorize(&v, 1e-8).expect("factorization"), neg);
    let x = DVector::from_vec(vec![1.0, -2.0, 3.0]);
    let mut b: Vec<f64> = (&a * &x).iter().copied().collect();
    assert!(f.solve(&mut b));
    for (p, q) in b.iter().zip(x.iter()) {
        assert!((p - q).abs() < 1e-12, "{p} vs {q}");
    }
}

/// A singular KKT matrix (a constraint row with no entries) is reported
/// as such, with its numerical rank; the factor then refuses to solve.
#[test]
fn a_singular_matrix_is_reported() {
    let small = kkt(4, 2, 7, 3.0, 0.0, 0.3);
    let mut a = DMatrix::zeros(7, 7);
    a.view_mut((0, 0), (6, 6)).copy_from(&small);
    let (r, c, v) = triplets(&a);
    let mut f = KktFactor::analyze(7, &r, &c).expect("analysis");
    assert_eq!(
        f.factorize(&v, 1e-8),
        Err(KktError::Singular { rank: 6, n: 7 })
    );
    let mut b = vec![1.0; 7];
    assert!(!f.solve(&mut b));
}

/// Bad input: an index outside the matrix, too few values, a NaN.
#[test]
fn malformed_input_is_an_error() {
    assert_eq!(
        KktFactor::analyze(2, &[0, 2], &[0, 0]).expect_err("out of range"),
        KktError::IndexOutOfRange {
            entry: 1,
            row: 2,
            col: 0,
            n: 2
        }
    );
    assert!(matches!(
        KktFactor::analyze(2, &[0], &[7]),
        Err(KktError::IndexOutOfRange { entry: 0, .. })
    ));
    let mut f = KktFactor::analyze(2, &[0, 1, 1], &[0, 0, 1]).expect("analysis");
    assert_eq!(
        f.factorize(&[1.0, 2.0], 1e-8),
        Err(KktError::ValueCount {
            got: 2,
            expected: 3
        })
    );
    assert_eq!(
        f.factorize(&[1.0, f64::NAN, 1.0], 1e-8),
        Err(KktError::NotFinite)
    );
    let mut b = vec![1.0, 1.0];
    assert!(!f.solve(&mut b), "no factor after a failed factorization");
    // Duplicated triplets are summed: [[1, 2], [2, 1 + 4]].
    let mut f = KktFactor::analyze(2, &[0, 1, 1, 1], &[0, 0, 1, 1]).expect("analysis");
    assert_eq!(
        f.factorize(&[1.0, 2.0, 1.0, 4.0], 1e-8)
            .expect("factorization"),
        0
    );
    let mut b = vec![3.0, 7.0];
    assert!(f.solve(&mut b));
    assert!(
        (b[0] - 1.0).abs() < 1e-14 && (b[1] - 1.0).abs() < 1e-14,
        "{b:?}"
    );
}

/// A star whose 40 leaves have tiny diagonals: AMD eliminates the leaves
/// first, each in a front of its own beyond the few amalgamated into the
/// centre's, and there a pivot of 1e-13 against an off-diagonal 1 fails
/// the threshold test and is delayed to the centre's front. The solution is
/// exact (relative residual 1e-12) and the inertia right.
#[test]
fn tiny_pivots_are_delayed_to_the_parent_front() {
    let n = 41;
    let mut a = DMatrix::zeros(n, n);
    a[(0, 0)] = 1.0;
    for i in 1..n {
        a[(i, i)] = 1e-13 * (1.0 + (i % 3) as f64);
        a[(i, 0)] = 1.0 + 0.01 * i as f64;
        a[(0, i)] = a[(i, 0)];
    }
    let (neg, _) = negative_eigenvalues(&a);
    let (r, c, v) = triplets(&a);
    let mut f = KktFactor::analyze(n, &r, &c).expect("analysis");
    assert_eq!(f.factorize(&v, 1e-8).expect("factorization"), neg);
    assert!(
        f.supernodes() > 1 && f.delayed() > 0,
        "{} fronts, {} delayed",
        f.supernodes(),
        f.delayed()
    );
    let x = DVector::from_fn(n, |i, _| (i as f64).cos());
    let b = &a * &x;
    let mut sol: Vec<f64> = b.iter().copied().collect();
    assert!(f.solve(&mut sol));
    let sol = DVector::from_vec(sol);
    let res = (&a * &sol - &b).amax() / (a.amax() * sol.amax() + b.amax());
    assert!(res < 1e-12, "relative residual {res:e}");
}

/// A factorization past its deadline is abandoned (no factor to solve
/// with), and one without a deadline then factors the same values.
#[test]
fn a_factorization_past_its_deadline_is_interrupted() {
    use trajopt::linsolve::LdlSolver;
    let a = kkt(30, 12, 3, 3.0, 1e-8, 0.3);
    let (r, c, v) = triplets(&a);
    let mut f = KktFactor::analyze(42, &r, &c).expect("analysis");
    f.set_deadline(Some(std::time::Instant::now()));
    assert!(matches!(
        LdlSolver::factor(&mut f, &v, 1e-8),
        Err(KktError::Interrupted)
    ));
    let mut b = vec![1.0; 42];
    assert!(!f.solve(&mut b));
    f.set_deadline(None);
    let inertia = LdlSolver::factor(&mut f, &v, 1e-8).expect("factors");
    assert_eq!(inertia.negative, negative_eigenvalues(&a).0);
}

/// A front larger than its bound is refused (`FrontGrowth`, no factor to
/// solve with), and the same values factor with the default bound (8 × the
/// analysed largest front, at least 2048 rows: only delayed pivots can
/// exceed it; this matrix, a KKT matrix with a near-zero constraint block
/// at the threshold 0.5, has them).
#[test]
fn a_front_grown_past_its_bound_is_refused() {
    use trajopt::linsolve::LdlSolver;
    let a = kkt(30, 12, 3, 0.0, 1e-8, 0.3);
    let (r, c, v) = triplets(&a);
    let mut f = KktFactor::analyze(42, &r, &c).expect("analysis");
    let inertia = LdlSolver::factor(&mut f, &v, 0.5).expect("factors");
    assert_eq!(inertia.negative, negative_eigenvalues(&a).0);
    assert!(f.delayed() > 0, "the matrix delays pivots");
    f.set_front_limit(Some(2));
    match LdlSolver::factor(&mut f, &v, 0.5) {
        Err(KktError::FrontGrowth { front, limit }) => assert!(front > limit && limit == 2),
        other => panic!("{other:?}"),
    }
    let mut b = vec![1.0; 42];
    assert!(!f.solve(&mut b));
    f.set_front_limit(None);
    let again = LdlSolver::factor(&mut f, &v, 0.5).expect("factors");
    assert_eq!(again.negative, inertia.negative);
}

/// faer 0.22's AMD compared supervariables past the end of a shorter
/// list and indexed with whatever its workspace held there: with a used
/// (non-zero) workspace, as the allocator may hand back, it panicked on
/// KKT patterns such as these (a CI run hit one). The workspace here is
/// filled with such bytes; every ordering must come back a permutation.
#[test]
fn amd_reads_only_what_it_wrote() {
    use faer::dyn_stack::MemStack;
    use faer::sparse::linalg::amd;
    use faer::sparse::SymbolicSparseColMatRef;
    use std::mem::MaybeUninit;
    for (n, m, seed, density) in [
        (5, 4, 71_866u64, 0.325),
        (15, 4, 96_381, 0.16),
        (13, 3, 103_629, 0.325),
    ] {
        let a = kkt(n, m, seed.wrapping_mul(0x9E37), 1.0, 0.0, density);
        let dim = n + m;
        let (mut ptr, mut row) = (vec![0usize], Vec::new());
        for j in 0..dim {
            row.extend((0..dim).filter(|&i| a[(i, j)] != 0.0 || i == j));
            ptr.push(row.len());
        }
        let bytes = amd::order_scratch::<usize>(dim, row.len()).size_bytes() + 64;
        let used = 0x3FC2_0000_0000_0001u64.to_le_bytes();
        let mut buf: Vec<MaybeUninit<u8>> =
            (0..bytes).map(|k| MaybeUninit::new(used[k % 8])).collect();
        let (mut perm, mut inv) = (vec![0usize; dim], vec![0usize; dim]);
        let pattern = SymbolicSparseColMatRef::new_checked(dim, dim, &ptr, None, &row);
        amd::order(
            &mut perm,
            &mut inv,
            pattern,
            amd::Control::default(),
            MemStack::new(&mut buf),
        )
        .expect("ordering");
        let mut seen = vec![false; dim];
        for (k, &p) in perm.iter().enumerate() {
            assert!(
                !seen[p] && inv[p] == k,
                "n = {n}: not a permutation: {perm:?}"
            );
            seen[p] = true;
        }
    }
}
