//! The closed-form derivatives of the transcription: the per-interval quad
//! defect Jacobian and Hessian against the dual-number references and
//! central differences, and every block of the whole NLP's Jacobian and
//! Lagrangian Hessian against central differences of its values.
#![allow(missing_docs, clippy::unwrap_used, clippy::needless_range_loop)]

mod common;

use nalgebra::{SMatrix, SVector};
use proptest::prelude::*;
use sim::{QuadParams, World};
use trajopt::clearance::{self, Group};
use trajopt::defects::{
    quad_defect_generic, quad_defect_hessian, quad_defect_hessian_dual, quad_defect_jacobian,
    quad_defect_jacobian_dual, QUAD_BLOCK,
};
use trajopt::guess::initial_guess;
use trajopt::layout::Layout;
use trajopt::transcription::Transcription;
use trajopt::{CollocationSettings, Impact, Nlp, Task, TerminalMode};

type Block = SVector<f64, QUAD_BLOCK>;

/// Counts heap allocations per thread (to check that the callbacks do not allocate).
#[allow(unsafe_code)]
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local!(pub static ALLOCATIONS: Cell<usize> = const { Cell::new(0) });

    pub struct Counting;

    // SAFETY: forwards to the system allocator; the counter is a const-initialised
    // thread-local `Cell`, which never allocates.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // SAFETY: same contract as the caller's.
            unsafe { System.alloc(layout) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            // SAFETY: same contract as the caller's.
            unsafe { System.dealloc(ptr, layout) }
        }
    }

    pub fn count() -> usize {
        ALLOCATIONS.with(Cell::get)
    }
}

#[global_allocator]
static ALLOCATOR: counting::Counting = counting::Counting;

/// Largest absolute entry.
fn max_abs<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> f64 {
    m.iter().fold(0.0, |a, v| a.max(v.abs()))
}

/// `|a − b| ≤ tol · (1 + max|b|)` entrywise, with the worst entry in the message.
fn assert_close<const R: usize, const C: usize>(
    a: &SMatrix<f64, R, C>,
    b: &SMatrix<f64, R, C>,
    tol: f64,
    what: &str,
) -> Result<(), TestCaseError> {
    let scale = 1.0 + max_abs(b);
    let mut worst = (0.0, 0, 0);
    for r in 0..R {
        for c in 0..C {
            let e = (a[(r, c)] - b[(r, c)]).abs();
            if e > worst.0 {
                worst = (e, r, c);
            }
        }
    }
    prop_assert!(
        worst.0 <= tol * scale,
        "{what}: entry ({}, {}) differs by {:.3e} (scale {:.3e}): {} vs {}",
        worst.1,
        worst.2,
        worst.0,
        scale,
        a[(worst.1, worst.2)],
        b[(worst.1, worst.2)]
    );
    Ok(())
}

/// A random interval block `[h, x0, u0, x1, u1]` within the bounds, and multipliers.
fn block_and_multipliers() -> impl Strategy<Value = (Block, SVector<f64, 6>)> {
    let q = QuadParams::default();
    let state = (
        -2.0..2.0f64,
        0.0..2.5f64,
        -q.pitch_max..q.pitch_max,
        -3.0..3.0f64,
        -3.0..3.0f64,
        -8.0..8.0f64,
    );
    let input = (0.0..q.thrust_max, 0.0..q.thrust_max);
    (
        0.005..0.08f64,
        state.clone(),
        input.clone(),
        state,
        input,
        proptest::collection::vec(-10.0..10.0f64, 6),
    )
        .prop_map(|(h, x0, u0, x1, u1, lam)| {
            let z = Block::from_column_slice(&[
                h, x0.0, x0.1, x0.2, x0.3, x0.4, x0.5, u0.0, u0.1, x1.0, x1.1, x1.2, x1.3, x1.4,
                x1.5, u1.0, u1.1,
            ]);
            (z, SVector::<f64, 6>::from_column_slice(&lam))
        })
}

fn model() -> (QuadParams, World) {
    (QuadParams::default(), World::default())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(256))]

    #[test]
    fn quad_jacobian_matches_dual_numbers((z, _lam) in block_and_multipliers()) {
        let (p, w) = model();
        let (d, j) = quad_defect_jacobian(&p, &w, &z);
        let (d_ref, j_ref) = quad_defect_jacobian_dual(&p, &w, &z);
        assert_close(&d, &d_ref, 1e-12, "defect")?;
        assert_close(&j, &j_ref, 1e-10, "jacobian")?;
    }

    #[test]
    fn quad_hessian_matches_dual_numbers((z, lam) in block_and_multipliers()) {
        let (p, w) = model();
        let h = quad_defect_hessian(&p, &w, &z, &lam);
        let h_ref = quad_defect_hessian_dual(&p, &w, &z, &lam);
        assert_close(&h, &h_ref, 1e-10, "hessian")?;
        assert_close(&h, &h.transpose(), 1e-14, "hessian symmetry")?;
    }

    #[test]
    fn quad_jacobian_matches_central_differences((z, _lam) in block_and_multipliers()) {
        let (p, w) = model();
        let (_, j) = quad_defect_jacobian(&p, &w, &z);
        let (_, j_ref) = quad_defect_jacobian_dual(&p, &w, &z);
        let mut fd = SMatrix::<f64, 6, QUAD_BLOCK>::zeros();
        for c in 0..QUAD_BLOCK {
            let eps = 1e-6 * (1.0 + z[c].abs());
            let (mut zp, mut zm) = (z, z);
            zp[c] += eps;
            zm[c] -= eps;
            let col = (quad_defect_generic(&p, &w, &zp) - quad_defect_generic(&p, &w, &zm)) / (2.0 * eps);
            fd.set_column(c, &col);
        }
        assert_close(&j, &fd, 1e-6, "jacobian vs central differences")?;
        assert_close(&j_ref, &fd, 1e-6, "dual jacobian vs central differences")?;
    }

    #[test]
    fn quad_hessian_matches_central_differences((z, lam) in block_and_multipliers()) {
        let (p, w) = model();
        let h = quad_defect_hessian(&p, &w, &z, &lam);
        let h_ref = quad_defect_hessian_dual(&p, &w, &z, &lam);
        // Column c of ∇²(λᵀd) = ∂/∂z_c of Jᵀλ.
        let mut fd = SMatrix::<f64, QUAD_BLOCK, QUAD_BLOCK>::zeros();
        for c in 0..QUAD_BLOCK {
            let eps = 1e-6 * (1.0 + z[c].abs());
            let (mut zp, mut zm) = (z, z);
            zp[c] += eps;
            zm[c] -= eps;
            let gp = quad_defect_jacobian(&p, &w, &zp).1.transpose() * lam;
            let gm = quad_defect_jacobian(&p, &w, &zm).1.transpose() * lam;
            fd.set_column(c, &((gp - gm) / (2.0 * eps)));
        }
        assert_close(&h, &fd, 1e-6, "hessian vs central differences")?;
        assert_close(&h_ref, &fd, 1e-6, "dual hessian vs central differences")?;
    }
}

/// A small deterministic generator (xorshift64*), uniform in `[-1, 1)`.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11;
        2.0 * (u as f64 / (1u64 << 53) as f64) - 1.0
    }
}

/// `∇f·σ + Jᵀλ` at `x`, dense.
fn lagrangian_gradient(
    nlp: &mut Transcription<'_>,
    x: &[f64],
    sigma: f64,
    lambda: &[f64],
) -> Vec<f64> {
    let n = nlp.num_variables();
    let nnz = nlp.jacobian_nonzeros();
    let (mut rows, mut cols) = (vec![0; nnz], vec![0; nnz]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    let mut vals = vec![0.0; nnz];
    nlp.jacobian_values(x, &mut vals);
    let mut g = vec![0.0; n];
    nlp.objective_gradient(x, &mut g);
    g.iter_mut().for_each(|v| *v *= sigma);
    for e in 0..nnz {
        g[cols[e]] += lambda[rows[e]] * vals[e];
    }
    g
}

/// Checks the whole NLP's gradient, Jacobian and Lagrangian Hessian at a
/// perturbed guess against central differences, entry by entry over the
/// dense matrices (so entries missing from the sparsity patterns fail too).
fn check_nlp(task: &Task, impacts: &[Impact], settings: &CollocationSettings, seed: u64) {
    check_nlp_with(task, impacts, settings, &[], seed);
}

/// [`check_nlp`] with the rows of clearance groups (their lines set from
/// the guess).
fn check_nlp_with(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    groups: &[Group],
    seed: u64,
) {
    let base = Layout::of_task(task, settings.knots, impacts);
    let mut guess = initial_guess(task, &base, settings);
    let layout = base.clone().with_groups(groups);
    guess.resize(layout.len(), 0.0);
    for g in 0..groups.len() {
        clearance::init_line(task, &base.impacts, settings, &layout, g, &mut guess);
    }
    let mut nlp = Transcription::with_groups(task, impacts, settings, groups, guess.clone());
    assert_eq!(nlp.num_variables(), layout.len());
    let n = nlp.num_variables();
    let m = nlp.num_constraints();
    let mut rng = Rng(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    // Perturb the guess (keeping the steps positive and the pitches moderate).
    let mut x = guess;
    for v in x.iter_mut() {
        *v += 0.1 * rng.next();
    }
    for k in 0..layout.knots {
        let s = layout.step(k);
        x[s] = 0.005 + (x[s] - 0.005).abs();
    }
    let lambda: Vec<f64> = (0..m).map(|_| rng.next()).collect();
    let sigma = 1.0;
    let eps_of = |v: f64| 1e-6 * (1.0 + v.abs());
    let which = |nlp: &Transcription<'_>, r: usize| nlp.describe_row(r);

    // Objective gradient.
    let mut grad = vec![0.0; n];
    nlp.objective_gradient(&x, &mut grad);
    for c in 0..n {
        let eps = eps_of(x[c]);
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += eps;
        xm[c] -= eps;
        let fd = (nlp.objective(&xp) - nlp.objective(&xm)) / (2.0 * eps);
        assert!(
            (fd - grad[c]).abs() <= 1e-6 * (1.0 + grad[c].abs()),
            "objective gradient, variable {c}: {} vs {fd}",
            grad[c]
        );
    }

    // Constraint Jacobian, dense.
    let nnz = nlp.jacobian_nonzeros();
    let (mut rows, mut cols) = (vec![0; nnz], vec![0; nnz]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    let mut vals = vec![0.0; nnz];
    nlp.jacobian_values(&x, &mut vals);
    let mut jac = vec![vec![0.0; n]; m];
    for e in 0..nnz {
        assert!(
            rows[e] < m && cols[e] < n,
            "jacobian entry {e} out of range"
        );
        jac[rows[e]][cols[e]] += vals[e];
    }
    let (mut gp, mut gm) = (vec![0.0; m], vec![0.0; m]);
    for c in 0..n {
        let eps = eps_of(x[c]);
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += eps;
        xm[c] -= eps;
        nlp.constraints(&xp, &mut gp);
        nlp.constraints(&xm, &mut gm);
        for r in 0..m {
            let fd = (gp[r] - gm[r]) / (2.0 * eps);
            let a = jac[r][c];
            assert!(
                (fd - a).abs() <= 1e-6 * (1.0 + a.abs()),
                "jacobian of row {r} ({}) by variable {c}: {a} vs central difference {fd}",
                which(&nlp, r)
            );
        }
    }

    // Lagrangian Hessian (lower triangle), dense and symmetric.
    let nnz = nlp.hessian_nonzeros();
    let (mut rows, mut cols) = (vec![0; nnz], vec![0; nnz]);
    nlp.hessian_structure(&mut rows, &mut cols);
    let mut vals = vec![0.0; nnz];
    nlp.hessian_values(&x, sigma, &lambda, &mut vals);
    let mut hess = vec![vec![0.0; n]; n];
    for e in 0..nnz {
        let (r, c) = (rows[e], cols[e]);
        assert!(
            c <= r && r < n,
            "hessian entry {e} = ({r}, {c}) is not in the lower triangle"
        );
        hess[r][c] += vals[e];
        if r != c {
            hess[c][r] += vals[e];
        }
    }
    for c in 0..n {
        let eps = eps_of(x[c]);
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[c] += eps;
        xm[c] -= eps;
        let lp = lagrangian_gradient(&mut nlp, &xp, sigma, &lambda);
        let lm = lagrangian_gradient(&mut nlp, &xm, sigma, &lambda);
        for r in 0..n {
            let fd = (lp[r] - lm[r]) / (2.0 * eps);
            let a = hess[r][c];
            assert!(
                (fd - a).abs() <= 1e-6 * (1.0 + a.abs()),
                "hessian entry ({r}, {c}): {a} vs central difference {fd} (seed {seed})"
            );
        }
    }
}

fn small(terminal: TerminalMode) -> CollocationSettings {
    CollocationSettings {
        knots: 10,
        terminal,
        ..Default::default()
    }
}

#[test]
fn whole_nlp_single_ball_matches_central_differences() {
    let (task, _) = common::single_ball(0.05);
    let impacts: Vec<Impact> = [3, 6, 8]
        .iter()
        .map(|&knot| Impact::new(0, 0, knot))
        .collect();
    for seed in 1..=4 {
        check_nlp(&task, &impacts, &small(TerminalMode::Box), seed);
    }
    check_nlp(
        &task,
        &impacts,
        &small(TerminalMode::Quadratic { weight: 30.0 }),
        5,
    );
    // The goal-centring cost on top of the box, and with the soft goals.
    for (seed, terminal) in [
        (6, TerminalMode::Box),
        (7, TerminalMode::Quadratic { weight: 30.0 }),
    ] {
        let settings = CollocationSettings {
            goal_weight: 2.5,
            ..small(terminal)
        };
        check_nlp(&task, &impacts, &settings, seed);
    }
}

#[test]
fn whole_nlp_two_by_two_matches_central_differences() {
    let (task, _) = common::two_by_two(0.05);
    let impacts = common::impacts(&[
        (0, 0, 2),
        (1, 1, 3),
        (0, 0, 5),
        (1, 1, 6),
        (0, 0, 8),
        (1, 1, 9),
    ]);
    for seed in 1..=3 {
        check_nlp(&task, &impacts, &small(TerminalMode::Box), seed);
    }
    check_nlp(
        &task,
        &impacts,
        &small(TerminalMode::Quadratic { weight: 30.0 }),
        4,
    );
}

/// The apex rows of a juggle window's balls (their goals are apex boxes):
/// Jacobian and Hessian against central differences, with and without
/// clearance groups; their rows round-trip and sit before the clearance
/// rows; the apex-ball's final state has no bound.
#[test]
fn apex_rows_match_central_differences() {
    use trajopt::layout::Row;
    let (mut task, _) = common::two_by_two(0.05);
    for g in &mut task.ball_goals {
        g.apex = true;
        g.velocity = Some(nalgebra::Vector2::zeros());
    }
    task.ball_goals[1].apex = false;
    let impacts = common::impacts(&[(0, 0, 3), (1, 1, 4), (0, 0, 7)]);
    let settings = small(TerminalMode::Box);
    for seed in 1..=3 {
        check_nlp(&task, &impacts, &settings, seed);
    }
    let layout = Layout::of_task(&task, settings.knots, &impacts);
    assert_eq!(layout.apex_impacts(), &[0, 2]);
    let groups = clearance::candidates(&task, &layout.impacts, &settings);
    assert!(!groups.is_empty());
    check_nlp_with(&task, &impacts, &settings, &groups, 4);
    let with = layout.clone().with_groups(&groups);
    let apex_rows: Vec<usize> = (0..with.rows())
        .filter(|&r| matches!(with.row(r), Row::Apex { .. }))
        .collect();
    assert_eq!(apex_rows.len(), 4);
    assert_eq!(with.row(apex_rows[0]), Row::Apex { m: 0, c: 0 });
    assert_eq!(with.row(apex_rows[3]), Row::Apex { m: 2, c: 1 });
    assert!(matches!(
        with.row(apex_rows[3] + 1),
        Row::Clearance { g: 0, r: 0 }
    ));
    for r in 0..with.rows() {
        assert_eq!(with.row_index(with.row(r)), Some(r), "row {r}");
    }
    // The values: the apex of the post-impact flight, exactly.
    let guess = initial_guess(&task, &layout, &settings);
    let mut nlp = Transcription::new(&task, &impacts, &settings, guess.clone());
    let mut gv = vec![0.0; nlp.num_constraints()];
    nlp.constraints(&guess, &mut gv);
    let world = &task.model.world;
    for (p, &m) in layout.apex_impacts().iter().enumerate() {
        let b = layout.post(m) + 6;
        let post = sim::BallState::from_column_slice(&guess[b..b + 4]);
        let rise = post[3] / world.gravity;
        let top = sim::dynamics::ball_flight(world, &post, rise);
        let r = layout.row_index(Row::Apex { m, c: 0 }).unwrap();
        assert_eq!(r, layout.apex_first_row() + 2 * p);
        assert!((gv[r] - top[0]).abs() < 1e-12 && (gv[r + 1] - top[1]).abs() < 1e-12);
    }
    let (lower, upper) = nlp.bounds();
    let end = layout.ball_x(settings.knots, 0);
    // Free but for the ground bound every knot has on y.
    assert!([0, 2, 3].iter().all(|&a| lower[end + a].is_infinite()));
    assert!(upper[end..end + 4].iter().all(|v| v.is_infinite()));
    let end1 = layout.ball_x(settings.knots, 1);
    assert!(upper[end1].is_finite(), "ball 1 keeps its final box");
}

/// Every kind of clearance row (quad–ball, ball–ball, quad–quad, at knots
/// and midpoints, with margins full and relaxed next to impacts) and the
/// free contact offsets: Jacobian and Hessian against central differences.
#[test]
fn clearance_rows_match_central_differences() {
    let (task, _) = common::two_by_two(0.05);
    let impacts = common::impacts(&[(0, 0, 2), (1, 1, 3), (0, 0, 6), (1, 1, 7)]);
    let settings = small(TerminalMode::Box);
    let groups = clearance::candidates(&task, &impacts, &settings);
    for kind in ["quad-ball", "ball-ball", "quad-quad"] {
        let n = groups
            .iter()
            .filter(|g| match g.pair {
                trajopt::Pair::QuadBall { .. } => kind == "quad-ball",
                trajopt::Pair::BallBall { .. } => kind == "ball-ball",
                trajopt::Pair::QuadQuad { .. } => kind == "quad-quad",
                _ => false,
            })
            .count();
        assert!(n > 0, "{kind} rows are checked");
    }
    for seed in 1..=3 {
        check_nlp_with(&task, &impacts, &settings, &groups, seed);
    }
}

#[test]
fn callbacks_do_not_allocate() {
    let (task, _) = common::two_by_two(0.05);
    let impacts = common::impacts(&[(0, 0, 2), (1, 1, 3), (0, 0, 5), (1, 1, 6)]);
    let settings = small(TerminalMode::Quadratic { weight: 30.0 });
    let layout = Layout::new(settings.knots, 2, 2, &impacts);
    let groups = clearance::candidates(&task, &layout.impacts, &settings);
    let mut guess = initial_guess(&task, &layout, &settings);
    guess.resize(layout.clone().with_groups(&groups).len(), 0.1);
    let mut nlp = Transcription::with_groups(&task, &impacts, &settings, &groups, guess.clone());
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    let mut grad = vec![0.0; n];
    let mut g = vec![0.0; m];
    let mut jac = vec![0.0; nlp.jacobian_nonzeros()];
    let mut hess = vec![0.0; nlp.hessian_nonzeros()];
    let lambda = vec![0.5; m];
    let probe = counting::count();
    drop(std::hint::black_box(vec![0u8; 8]));
    assert!(counting::count() > probe, "the allocation counter counts");
    let before = counting::count();
    let f = nlp.objective(&guess);
    nlp.objective_gradient(&guess, &mut grad);
    nlp.constraints(&guess, &mut g);
    nlp.jacobian_values(&guess, &mut jac);
    nlp.hessian_values(&guess, 1.0, &lambda, &mut hess);
    let allocations = counting::count() - before;
    assert!(f.is_finite());
    assert_eq!(
        allocations, 0,
        "the value callbacks allocated {allocations} times"
    );
}

#[test]
fn constraint_row_layout_round_trips_and_matches_the_transcription() {
    use trajopt::layout::{Layout, Row};
    for (task, impacts) in [common::single_ball(0.05), common::two_by_two(0.05)] {
        let settings = CollocationSettings::default();
        let layout = Layout::new(
            settings.knots,
            task.model.quads.len(),
            task.model.balls.len(),
            &impacts,
        );
        let guess = trajopt::guess::initial_guess(&task, &layout, &settings);
        let nlp = trajopt::transcription::Transcription::new(&task, &impacts, &settings, guess);
        assert_eq!(layout.rows(), trajopt::Nlp::num_constraints(&nlp));
        for r in 0..layout.rows() {
            assert_eq!(
                layout.row_index(layout.row(r)),
                Some(r),
                "row {r}: {:?}",
                layout.row(r)
            );
        }
        assert_eq!(layout.row(layout.rows() - 1), Row::Duration);
        // With clearance groups (rows after the duration), likewise.
        let groups = trajopt::clearance::candidates(&task, &layout.impacts, &settings);
        let with = layout.clone().with_groups(&groups);
        for r in 0..with.rows() {
            assert_eq!(with.row_index(with.row(r)), Some(r), "row {r}");
        }
        assert!(matches!(with.row(with.rows() - 1), Row::Clearance { .. }));
        // Shifting by 0 maps every variable and row onto itself.
        let (vars, rows) = layout.shift_map(&layout, 0);
        assert!(vars.iter().enumerate().all(|(i, v)| *v == Some(i)));
        assert!(rows.iter().enumerate().all(|(i, v)| *v == Some(i)));
    }
}
