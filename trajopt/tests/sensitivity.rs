//! The parametric sensitivity of a solved collocation NLP
//! (`trajopt::sensitivity`) against re-solves of the perturbed problem:
//! the corrected point equals the re-solve to first order (its error
//! shrinks quadratically with the parameter step), its derivative matches
//! central differences of re-solves, and a step that changes the active
//! set is refused without holding limits and, holding them, follows the
//! re-solve past the bound. These run IPOPT: use `--release`.

mod common;

use common::{settings, single_ball};
use trajopt::guess::initial_guess;
use trajopt::ipopt::{solve, IpoptSettings, Solution};
use trajopt::layout::Layout;
use trajopt::sensitivity::{Point, Rejection, Sensitivity, SensitivitySettings};
use trajopt::transcription::Transcription;
use trajopt::{CollocationSettings, Impact, Task};

/// Tight IPOPT settings: the re-solves must be exact well below the
/// second-order error being measured.
fn tight() -> IpoptSettings {
    IpoptSettings {
        ipopt_tol: 1e-11,
        ipopt_constr_viol_tol: 1e-11,
        ..IpoptSettings::default()
    }
}

fn point(s: &Solution) -> Point {
    Point {
        x: s.x.clone(),
        lambda: s.lambda.clone(),
        z_lower: s.z_lower.clone(),
        z_upper: s.z_upper.clone(),
    }
}

/// The problem's parameters: the variables of every body's start (knot 0).
fn parameters(layout: &Layout) -> Vec<usize> {
    let mut p = Vec::new();
    for i in 0..layout.quads {
        p.extend((0..6).map(|a| layout.quad_x(0, i) + a));
    }
    for j in 0..layout.balls {
        p.extend((0..4).map(|a| layout.ball_x(0, j) + a));
    }
    p
}

/// `task` with its start moved by `dp` (in the order of [`parameters`]).
fn moved(task: &Task, dp: &[f64]) -> Task {
    let mut t = task.clone();
    let mut k = 0;
    for q in &mut t.start.quads {
        for a in 0..6 {
            q[a] += dp[k];
            k += 1;
        }
    }
    for b in &mut t.start.balls {
        for a in 0..4 {
            b[a] += dp[k];
            k += 1;
        }
    }
    t
}

/// Solves `task`, from the physics guess or warm from `warm`.
fn solved(
    task: &Task,
    impacts: &[Impact],
    s: &CollocationSettings,
    warm: Option<&Point>,
) -> Solution {
    let layout = Layout::new(s.knots, 1, 1, impacts);
    let guess = warm.map_or_else(|| initial_guess(task, &layout, s), |w| w.x.clone());
    let mut nlp = Transcription::new(task, impacts, s, guess);
    if let Some(w) = warm {
        nlp.set_warm_start(w.lambda.clone(), w.z_lower.clone(), w.z_upper.clone());
    }
    let sol = solve(&mut nlp, &tight()).expect("IPOPT runs");
    assert!(sol.status.is_solved(), "{}", sol.status_name);
    sol
}

struct Fixture {
    task: Task,
    impacts: Vec<Impact>,
    settings: CollocationSettings,
    base: Point,
    params: Vec<usize>,
    /// A direction in parameter space: the quad 2 cm right, the ball 1 cm
    /// left and 2 cm up, and 5 cm/s faster to the right.
    direction: Vec<f64>,
}

fn fixture() -> Fixture {
    let (task, impacts) = single_ball(0.05);
    let settings = settings(80, false);
    let base = point(&solved(&task, &impacts, &settings, None));
    let layout = Layout::new(settings.knots, 1, 1, &impacts);
    let params = parameters(&layout);
    let mut direction = vec![0.0; params.len()];
    direction[0] = 0.02;
    direction[6] = -0.01;
    direction[7] = 0.02;
    direction[8] = 0.05;
    Fixture {
        task,
        impacts,
        settings,
        base,
        params,
        direction,
    }
}

fn sensitivity(f: &Fixture) -> Sensitivity {
    let guess = f.base.x.clone();
    let mut nlp = Transcription::new(&f.task, &f.impacts, &f.settings, guess);
    Sensitivity::at(
        &mut nlp,
        &f.base,
        &f.params,
        &SensitivitySettings::default(),
    )
    .expect("the sensitivity system factors at the paper task's optimum")
}

fn scaled(d: &[f64], e: f64) -> Vec<f64> {
    d.iter().map(|v| v * e).collect()
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max)
}

#[test]
fn the_corrected_point_matches_a_resolve_to_second_order() {
    let f = fixture();
    let sens = sensitivity(&f);
    let mut errors = Vec::new();
    for e in [0.2, 0.1, 0.05] {
        let dp = scaled(&f.direction, e);
        let step = sens.step(&dp).expect("a step");
        let predicted: Vec<f64> = f.base.x.iter().zip(&step.x).map(|(a, b)| a + b).collect();
        let resolved = solved(&moved(&f.task, &dp), &f.impacts, &f.settings, Some(&f.base));
        let moved_by = max_diff(&resolved.x, &f.base.x);
        let error = max_diff(&predicted, &resolved.x);
        eprintln!(
            "scale {e}: the optimum moved {moved_by:.3e}, the correction is off by {error:.3e}"
        );
        assert!(
            error < 0.1 * moved_by,
            "scale {e}: the correction ({error:.3e} off) is not first-order exact (moved {moved_by:.3e})"
        );
        errors.push(error);
    }
    // Quadratic: halving the step quarters the error (3 allows for the
    // third-order term and the re-solves' tolerance).
    for w in errors.windows(2) {
        assert!(
            w[0] / w[1] > 3.0,
            "errors {errors:?} do not shrink quadratically"
        );
    }
}

#[test]
fn the_sensitivity_is_the_central_difference_of_resolves() {
    let f = fixture();
    let sens = sensitivity(&f);
    let e = 0.1;
    let plus = solved(
        &moved(&f.task, &scaled(&f.direction, e)),
        &f.impacts,
        &f.settings,
        Some(&f.base),
    );
    let minus = solved(
        &moved(&f.task, &scaled(&f.direction, -e)),
        &f.impacts,
        &f.settings,
        Some(&f.base),
    );
    let step = sens.step(&f.direction).expect("a step");
    let scale = step.x.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let worst = plus
        .x
        .iter()
        .zip(&minus.x)
        .zip(&step.x)
        .map(|((p, m), d)| ((p - m) / (2.0 * e) - d).abs())
        .fold(0.0, f64::max);
    assert!(scale > 0.0, "the optimum moves with the start");
    assert!(
        worst < 1e-2 * scale,
        "dx/dp off by {worst:.3e} against the central difference (largest component {scale:.3e})"
    );
}

/// The scale of `f.direction` at which the first-order step first reaches
/// the bound of a free variable, and that variable.
fn first_bound(f: &Fixture, step: &Point) -> (f64, usize) {
    let nlp = Transcription::new(&f.task, &f.impacts, &f.settings, f.base.x.clone());
    let n = f.base.x.len();
    let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
    trajopt::Nlp::variable_bounds(&nlp, &mut lower, &mut upper);
    (0..n)
        .filter(|&i| lower[i] < upper[i] && step.x[i] != 0.0)
        .filter_map(|i| {
            let (x, d) = (f.base.x[i], step.x[i]);
            let slack = if d > 0.0 { upper[i] - x } else { x - lower[i] };
            (slack.is_finite() && slack > 1e-6).then_some((slack / d.abs(), i))
        })
        .fold(
            (f64::INFINITY, usize::MAX),
            |a, b| if b.0 < a.0 { b } else { a },
        )
}

#[test]
fn a_step_that_changes_the_active_set_falls_back() {
    let f = fixture();
    // sIPOPT's step: no limit held.
    let no_holding = SensitivitySettings {
        held_limits: 0,
        ..SensitivitySettings::default()
    };
    let guess = f.base.x.clone();
    let mut nlp = Transcription::new(&f.task, &f.impacts, &f.settings, guess);
    let sens = Sensitivity::at(&mut nlp, &f.base, &f.params, &no_holding).expect("factors");
    let step = sens.step(&f.direction).expect("a step");
    let (first, _) = first_bound(&f, &step);
    assert!(first.is_finite(), "some bound lies along the step");
    let dp = scaled(&f.direction, 1.05 * first);
    let refused = sens
        .correct(&mut nlp, &dp)
        .expect_err("a correction past a bound is refused");
    assert!(
        matches!(
            refused,
            Rejection::BoundCrossed { .. } | Rejection::Infeasible { .. }
        ),
        "{refused}"
    );
    // A small step keeps the active set and is taken.
    let small = scaled(&f.direction, 0.01);
    let taken = sens
        .correct(&mut nlp, &small)
        .expect("a small step is taken");
    assert!(taken.violation <= no_holding.accept_violation);
    assert_eq!(taken.held, 0);
}

/// A small problem whose optimum is known in closed form: variables
/// `[p, a, b]` with `p` the parameter (fixed), `min ½(a − p)² + ½(b − a)²`
/// with `b ≤ b_max` and the row `a + b ≤ row_max`. Unconstrained, `a = b = p`.
struct Toy {
    p: f64,
    b_max: f64,
    row_max: f64,
}

impl trajopt::Nlp for Toy {
    fn num_variables(&self) -> usize {
        3
    }
    fn num_constraints(&self) -> usize {
        1
    }
    fn variable_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower.copy_from_slice(&[self.p, -1e19, -1e19]);
        upper.copy_from_slice(&[self.p, 1e19, self.b_max]);
    }
    fn constraint_bounds(&self, lower: &mut [f64], upper: &mut [f64]) {
        lower[0] = -1e19;
        upper[0] = self.row_max;
    }
    fn initial_point(&self, x: &mut [f64]) {
        x.copy_from_slice(&[self.p, self.p, self.p]);
    }
    fn objective(&mut self, x: &[f64]) -> f64 {
        0.5 * (x[1] - x[0]).powi(2) + 0.5 * (x[2] - x[1]).powi(2)
    }
    fn objective_gradient(&mut self, x: &[f64], grad: &mut [f64]) {
        grad[0] = -(x[1] - x[0]);
        grad[1] = (x[1] - x[0]) - (x[2] - x[1]);
        grad[2] = x[2] - x[1];
    }
    fn constraints(&mut self, x: &[f64], g: &mut [f64]) {
        g[0] = x[1] + x[2];
    }
    fn jacobian_nonzeros(&self) -> usize {
        2
    }
    fn jacobian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&[0, 0]);
        cols.copy_from_slice(&[1, 2]);
    }
    fn jacobian_values(&mut self, _x: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&[1.0, 1.0]);
    }
    fn hessian_nonzeros(&self) -> usize {
        5
    }
    fn hessian_structure(&self, rows: &mut [usize], cols: &mut [usize]) {
        rows.copy_from_slice(&[0, 1, 1, 2, 2]);
        cols.copy_from_slice(&[0, 0, 1, 1, 2]);
    }
    fn hessian_values(&mut self, _x: &[f64], f: f64, _lambda: &[f64], values: &mut [f64]) {
        values.copy_from_slice(&[f, -f, 2.0 * f, -f, f]);
    }
}

/// Corrects the toy's optimum at `p = 0.5` (no limit active) to `p = 1.5`.
fn toy_corrected(
    b_max: f64,
    row_max: f64,
    held_limits: usize,
) -> Result<trajopt::sensitivity::Corrected, Rejection> {
    let mut base_nlp = Toy {
        p: 0.5,
        b_max,
        row_max,
    };
    let base = Point {
        x: vec![0.5, 0.5, 0.5],
        lambda: vec![0.0],
        z_lower: vec![0.0; 3],
        z_upper: vec![0.0; 3],
    };
    let settings = SensitivitySettings {
        held_limits,
        ..SensitivitySettings::default()
    };
    let sens = Sensitivity::at(&mut base_nlp, &base, &[0], &settings).expect("factors");
    let mut moved = Toy {
        p: 1.5,
        b_max,
        row_max,
    };
    sens.correct(&mut moved, &[1.0])
}

#[test]
fn a_step_past_a_bound_holds_it_at_the_new_optimum() {
    // b ≤ 1 becomes active: b = 1, a = (1.5 + 1)/2, z_U(b) = a − b.
    let c = toy_corrected(1.0, 100.0, 128).expect("the bound is held");
    assert_eq!(c.held, 1);
    assert!(
        max_diff(&c.point.x, &[1.5, 1.25, 1.0]) < 1e-9,
        "{:?}",
        c.point.x
    );
    assert!(
        (c.point.z_upper[2] - 0.25).abs() < 1e-9,
        "{:?}",
        c.point.z_upper
    );
    assert!(c.point.lambda[0].abs() < 1e-12);
    // Without holding, the step (a = b = 1.5) crosses it and is refused.
    let refused = toy_corrected(1.0, 100.0, 0).expect_err("refused without holding");
    assert_eq!(refused, Rejection::BoundCrossed { variable: 2 });
}

#[test]
fn a_step_past_an_inequality_row_holds_it_at_the_new_optimum() {
    // a + b ≤ 2 becomes active: a = 1.1, b = 0.9, its multiplier 0.2
    // (positive at an upper limit, IPOPT's sign).
    let c = toy_corrected(100.0, 2.0, 128).expect("the row is held");
    assert_eq!(c.held, 1);
    assert!(
        max_diff(&c.point.x, &[1.5, 1.1, 0.9]) < 1e-9,
        "{:?}",
        c.point.x
    );
    assert!(
        (c.point.lambda[0] - 0.2).abs() < 1e-9,
        "{:?}",
        c.point.lambda
    );
    // Both limits, each crossed by the step: only the row binds at the
    // optimum (b = 0.9 < 1), which the complementarity problem finds.
    let both = toy_corrected(1.0, 2.0, 128).expect("held");
    assert!(
        max_diff(&both.point.x, &[1.5, 1.1, 0.9]) < 1e-9,
        "{:?}",
        both.point.x
    );
    assert!(both.point.z_upper[2].abs() < 1e-9);
    assert_eq!(both.held, 1);
}

#[test]
fn a_row_over_held_variables_only_stays_out_of_the_active_set() {
    // A fixed duration (a juggle's window): the row `Σ h = T` is over the
    // time steps only, which a re-plan's correction holds, so in the
    // active set it would be a zero row and the matrix singular.
    let f = fixture();
    let layout = Layout::new(f.settings.knots, 1, 1, &f.impacts);
    let steps: Vec<usize> = (0..layout.knots).map(|k| layout.step(k)).collect();
    let total: f64 = steps.iter().map(|&i| f.base.x[i]).sum();
    let mut task = f.task.clone();
    task.duration_min = total;
    task.duration_max = total;
    let base = point(&solved(&task, &f.impacts, &f.settings, Some(&f.base)));
    let mut nlp = Transcription::new(&task, &f.impacts, &f.settings, base.x.clone());
    let sens = Sensitivity::holding(
        &mut nlp,
        &base,
        &f.params,
        &steps,
        &SensitivitySettings::default(),
    )
    .expect("the fixed duration's row is left out: the system factors");
    // A small start offset is corrected on the held grid, which keeps the
    // duration.
    let dp = scaled(&f.direction, 0.1);
    let measured = moved(&task, &dp);
    let mut moved_nlp = Transcription::new(&measured, &f.impacts, &f.settings, base.x.clone());
    let taken = sens
        .correct(&mut moved_nlp, &dp)
        .expect("a small step on the held grid is taken");
    assert!(taken.violation <= SensitivitySettings::default().accept_violation);
    for &i in &steps {
        assert_eq!(taken.point.x[i], base.x[i], "step {i} is held");
    }
    let corrected: f64 = steps.iter().map(|&i| taken.point.x[i]).sum();
    assert!((corrected - total).abs() < 1e-12);
}
