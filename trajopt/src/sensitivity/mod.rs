//! Parametric sensitivity of a solved NLP: how its optimum moves when some
//! of its fixed variables (the parameters: a re-plan's initial state) move.
//!
//! At a solution `(x*, λ*, z*)` that satisfies strict complementarity, the
//! second-order sufficient conditions and linear independence of the
//! active constraints, the optimum is a differentiable function of the
//! parameters `p` (Fiacco's theorem), and its derivative solves the KKT
//! system of the active set (sIPOPT's step, Pirnay, López-Negrete &
//! Biegler 2012; the correction of advanced-step NMPC, Zavala & Biegler
//! 2009):
//!
//! ```text
//!   [ W_FF   J_AFᵀ ] [ dx_F ]     [ W_FP ]
//!   [ J_AF     0   ] [ dλ_A ] = − [ J_AP ] dp
//! ```
//!
//! `W` the Hessian of the Lagrangian `f + λᵀg` (IPOPT's sign convention),
//! `J` the constraint Jacobian, `F` the free variables (no active or
//! fixed bound), `P` the parameters, `A` the active rows (equalities, and
//! inequalities at a bound with a multiplier that is not zero). Variables
//! at an active bound keep their value; the bound multipliers move with the
//! stationarity rows of those variables. One factorization of the matrix
//! (Volley's own [`KktFactor`]) serves every `dp`: each correction is one
//! back-solve.
//!
//! The corrected point `x* + dx` is the new problem's optimum to second
//! order in `|dp|` while the active set holds. When the step crosses a
//! free variable's bound or an inactive row, or turns an active
//! inequality's multiplier to the wrong sign, [`Sensitivity::correct`]
//! changes the active set on the same factor (module `held`: a
//! complementarity problem on the Schur complement, a back-solve per
//! change), then projects the point back onto its active rows (corrector
//! back-solves), and, when the projected point violates a limit that the
//! first-order step kept, holds that limit too with a second-order
//! correction (up to three passes). It takes the point
//! when its constraint violation is below
//! [`SensitivitySettings::accept_violation`] and the active set it ends
//! with is consistent (no multiplier of the wrong sign); otherwise it says
//! why, and the caller solves the problem again.
//!
//! Active rows are identified by Tapia's indicator as well as by
//! distance ([`SensitivitySettings::binds`]): an IPOPT re-plan stops at a
//! barrier of about 1e-7, where a row with a multiplier of 5e-3 sits 2e-5
//! inside its limit.

mod held;

use crate::kkt::{KktError, KktFactor};
use crate::nlp::Nlp;
use held::{dot, factor_on, lemke, Held, Limit, Of, Side};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// Settings of the active-set identification and of the acceptance test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensitivitySettings {
    /// A variable bound or an inequality row counts as active when the
    /// point is within this distance of it (default 1e-6).
    pub active_distance: f64,
    /// ... and its multiplier is larger than this (default 1e-6); a
    /// bound or row at its limit with a smaller multiplier is weakly
    /// active, left free, and a correction that crosses it is refused.
    pub active_multiplier: f64,
    /// The largest constraint violation (absolute, in the rows' units: m,
    /// m/s, rad) that a corrected point may have (default 1e-5: the
    /// re-plans' own feasibility tolerance is 1e-6, and the tracking error
    /// of a 200 Hz loop is larger than either).
    pub accept_violation: f64,
    /// Threshold of the factorization's pivoting, in (0, 0.5] (default 1e-8,
    /// as IPOPT asks of MA27).
    pub pivot_threshold: f64,
    /// Corrector back-solves after the first-order step, at most (default
    /// 10): each evaluates the active rows at the corrected point and
    /// projects it back onto them with the same factor (a simplified
    /// Newton step of the feasibility conditions, the Jacobian frozen at
    /// the base point), which removes the step's second-order violation;
    /// they stop once the violation is below a tenth of `accept_violation`
    /// (or stop reducing it). With the Jacobian frozen they converge
    /// linearly: on 20 perturbed trials of paper-two-by-two, 3 left 8 of
    /// the 100 corrections at 1.1e-5 to 7.6e-5 (refused, each then a warm
    /// IPOPT solve of 21–37 iterations), 4 or more none.
    pub corrector_steps: usize,
    /// Active-set changes a correction may make, at most (default 32; 0:
    /// a correction that crosses a bound or an inactive row, or turns an
    /// active row's multiplier, is refused, as sIPOPT's step would be
    /// wrong there). A free variable's bound or an inactive inequality row
    /// that the first-order step crosses (by more than a tenth of
    /// `accept_violation`, linearized) is held at its limit, and an active
    /// inequality row whose multiplier it turns (by more than
    /// `active_multiplier`) is released, from a complementarity problem
    /// on the Schur complement of the factored system (module `held`): the
    /// directional derivative of the solution when the active set
    /// changes, for a back-solve per change. On the four-quad crossing
    /// task the perturbed corrections move the ends of arcs where a quad
    /// rests at its ground clearance or at its pitch bound, or two quads
    /// at their separation, which the base point's active set cannot
    /// follow.
    pub held_limits: usize,
}

impl SensitivitySettings {
    /// Whether a limit at `distance` with multiplier `multiplier` (of the
    /// limit's sign) is active: a multiplier above
    /// [`SensitivitySettings::active_multiplier`], and the point within
    /// [`SensitivitySettings::active_distance`] of the limit or its
    /// multiplier larger than its distance (Tapia's indicator: at an
    /// interior point's solution of barrier `μ`, `distance · multiplier ≈ μ`,
    /// so a limit with a multiplier of 5e-3 sits 2e-5 inside at `μ` = 1e-7,
    /// the re-plans' barrier: active, though not within 1e-6).
    pub fn binds(&self, distance: f64, multiplier: f64) -> bool {
        multiplier > self.active_multiplier
            && (distance <= self.active_distance || multiplier >= distance)
    }
}

impl Default for SensitivitySettings {
    fn default() -> Self {
        Self {
            active_distance: 1e-6,
            active_multiplier: 1e-6,
            accept_violation: 1e-5,
            pivot_threshold: 1e-8,
            corrector_steps: 10,
            held_limits: 32,
        }
    }
}

/// Why a sensitivity cannot be formed at a point.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SensitivityError {
    /// The point's vectors do not have the problem's lengths.
    #[error("a point of {x} variables and {lambda} multipliers for a problem of {n} and {m}")]
    Dimensions {
        /// Variables given.
        x: usize,
        /// Constraint multipliers given.
        lambda: usize,
        /// The problem's variables.
        n: usize,
        /// The problem's constraints.
        m: usize,
    },
    /// A parameter index is not a fixed variable of the problem.
    #[error("parameter {index} is not a fixed variable (its bounds are {lower} and {upper})")]
    NotFixed {
        /// The variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// The KKT matrix could not be factored.
    #[error("the KKT matrix of the active set could not be factored: {0}")]
    Factor(#[from] KktError),
    /// The KKT matrix has the wrong inertia: the active set is not a
    /// strict local minimum's (second-order conditions fail, or the active
    /// rows are dependent).
    #[error(
        "the KKT matrix of the active set has {negative} negative eigenvalues, not {expected} \
         (no strict minimum on the active set)"
    )]
    Inertia {
        /// Negative eigenvalues found.
        negative: usize,
        /// Active rows (the negative eigenvalues of a strict minimum).
        expected: usize,
    },
}

/// A primal–dual point of a problem (IPOPT's conventions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Point {
    /// Variables.
    pub x: Vec<f64>,
    /// Constraint multipliers.
    pub lambda: Vec<f64>,
    /// Lower bound multipliers (≥ 0).
    pub z_lower: Vec<f64>,
    /// Upper bound multipliers (≥ 0).
    pub z_upper: Vec<f64>,
}

/// A corrected point that kept the active set.
#[derive(Debug, Clone, PartialEq)]
pub struct Corrected {
    /// The corrected primal–dual point.
    pub point: Point,
    /// Its worst constraint violation (absolute).
    pub violation: f64,
    /// Limits it holds that the base point's active set did not
    /// ([`SensitivitySettings::held_limits`]).
    pub held: usize,
}

/// Why a correction was not taken (the caller re-solves instead).
#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    /// `dp` has the wrong length or is not finite.
    BadStep,
    /// A free variable crossed one of its bounds.
    BoundCrossed {
        /// The variable.
        variable: usize,
    },
    /// An inactive inequality row was violated.
    RowViolated {
        /// The row.
        row: usize,
    },
    /// An active row's or bound's multiplier changed sign.
    MultiplierSign {
        /// The row (`Some`) or the variable of a bound (`None` row).
        row: Option<usize>,
        /// The variable of a bound.
        variable: Option<usize>,
    },
    /// The corrected point's violation is above the tolerance.
    Infeasible {
        /// Its worst violation.
        violation: f64,
    },
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Rejection::BadStep => write!(f, "the parameter step is malformed"),
            Rejection::BoundCrossed { variable } => {
                write!(f, "variable {variable} crossed a bound")
            }
            Rejection::RowViolated { row } => write!(f, "inactive row {row} became violated"),
            Rejection::MultiplierSign { row, variable } => match (row, variable) {
                (Some(r), _) => write!(f, "the multiplier of active row {r} changed sign"),
                (_, Some(v)) => write!(f, "the bound multiplier of variable {v} changed sign"),
                _ => write!(f, "a multiplier changed sign"),
            },
            Rejection::Infeasible { violation } => {
                write!(
                    f,
                    "the corrected point violates a constraint by {violation:.3e}"
                )
            }
        }
    }
}

/// Which bound of a variable is active at the base point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum BoundState {
    /// Neither: the variable is free.
    Free,
    /// A parameter (index into the parameter list).
    Parameter(usize),
    /// Fixed by equal bounds (not a parameter): it does not move.
    Fixed,
    /// At its lower bound with a positive multiplier.
    Lower,
    /// At its upper bound with a positive multiplier.
    Upper,
}

/// The factored sensitivity system at a solution.
#[derive(Debug, Clone)]
pub struct Sensitivity {
    settings: SensitivitySettings,
    base: Point,
    state: Vec<BoundState>,
    /// Free variables, in system order, and each variable's position.
    free: Vec<usize>,
    free_pos: Vec<Option<usize>>,
    /// Active rows, in system order, and each row's position.
    active: Vec<usize>,
    active_pos: Vec<Option<usize>>,
    /// The Hessian at the base point, both triangles: `(row, col, value)`.
    hessian: Vec<(usize, usize, f64)>,
    /// The Jacobian at the base point.
    jacobian: Vec<(usize, usize, f64)>,
    g_lower: Vec<f64>,
    g_upper: Vec<f64>,
    /// The rows' values at the base point.
    g_base: Vec<f64>,
    factor: KktFactor,
}

impl Sensitivity {
    /// Forms and factors the sensitivity system of `nlp` at its solution
    /// `point`, with respect to the fixed variables `parameters`.
    ///
    /// # Errors
    /// [`SensitivityError`] when the point does not fit the problem, a
    /// parameter is not a fixed variable, or the active set's KKT matrix is
    /// singular or not a strict minimum's.
    pub fn at(
        nlp: &mut dyn Nlp,
        point: &Point,
        parameters: &[usize],
        settings: &SensitivitySettings,
    ) -> Result<Self, SensitivityError> {
        Self::holding(nlp, point, parameters, &[], settings)
    }

    /// [`Sensitivity::at`], with the variables `held` kept at their values
    /// (treated as fixed: the step is the sensitivity of the problem in
    /// which they are constants). A re-plan holds its time steps: the
    /// optimum's time grid is a flat, ill-conditioned direction of the
    /// variable-step NLP (a first-order step moves a step by several
    /// times its size for a centimetre of start offset), while on a held
    /// grid the step is well-conditioned and its corrected point still
    /// meets every constraint.
    ///
    /// # Errors
    /// As [`Sensitivity::at`].
    pub fn holding(
        nlp: &mut dyn Nlp,
        point: &Point,
        parameters: &[usize],
        held: &[usize],
        settings: &SensitivitySettings,
    ) -> Result<Self, SensitivityError> {
        let (n, m) = (nlp.num_variables(), nlp.num_constraints());
        if point.x.len() != n
            || point.lambda.len() != m
            || point.z_lower.len() != n
            || point.z_upper.len() != n
        {
            return Err(SensitivityError::Dimensions {
                x: point.x.len(),
                lambda: point.lambda.len(),
                n,
                m,
            });
        }
        let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
        nlp.variable_bounds(&mut lower, &mut upper);
        let (mut g_lower, mut g_upper) = (vec![0.0; m], vec![0.0; m]);
        nlp.constraint_bounds(&mut g_lower, &mut g_upper);
        let mut state = bound_states(point, parameters, &lower, &upper, settings)?;
        for &i in held {
            if let Some(st @ (BoundState::Free | BoundState::Lower | BoundState::Upper)) =
                state.get_mut(i)
            {
                *st = BoundState::Fixed;
            }
        }
        let mut g = vec![0.0; m];
        nlp.constraints(&point.x, &mut g);
        let jacobian = jacobian_at(nlp, &point.x);
        // A row over fixed and held variables only (a window's fixed
        // duration, on a held grid) cannot move: it is kept out of the
        // active set, whose matrix it would make singular.
        let mut moves = vec![false; m];
        for &(r, c, v) in &jacobian {
            if v != 0.0 && state[c] == BoundState::Free {
                moves[r] = true;
            }
        }
        let at_limit: Vec<bool> = (0..m)
            .map(|r| row_active(r, &g, &g_lower, &g_upper, &point.lambda, settings))
            .collect();
        let active_rows: Vec<bool> = (0..m).map(|r| moves[r] && at_limit[r]).collect();
        let free: Vec<usize> = (0..n).filter(|&i| state[i] == BoundState::Free).collect();
        let active: Vec<usize> = (0..m).filter(|&r| active_rows[r]).collect();
        let free_pos = positions(n, &free);
        let active_pos = positions(m, &active);
        let mut hessian = hessian_at(nlp, &point.x, &point.lambda);
        // Rows kept out for not moving get no barrier term either: they
        // are at their limit, not strictly inside it.
        hessian.extend(barrier_terms(
            point,
            (&state, &lower, &upper),
            (&at_limit, &g, &g_lower, &g_upper),
            &jacobian,
        ));
        let factor = factor_system(
            &free_pos,
            &active_pos,
            free.len(),
            active.len(),
            &hessian,
            &jacobian,
            settings.pivot_threshold,
        )?;
        Ok(Self {
            settings: settings.clone(),
            base: point.clone(),
            state,
            free,
            free_pos,
            active,
            active_pos,
            hessian,
            jacobian,
            g_lower,
            g_upper,
            g_base: g,
            factor,
        })
    }

    /// How many variables are free and how many rows active.
    pub fn sizes(&self) -> (usize, usize) {
        (self.free.len(), self.active.len())
    }

    /// The first-order step of the primal–dual point for a parameter step
    /// `dp` (in the order of the `parameters` given to [`Sensitivity::at`]):
    /// one back-solve, on the base point's active set. `None` when `dp`
    /// has the wrong length or the solve fails.
    pub fn step(&self, dp: &[f64]) -> Option<Point> {
        let (sol, dx) = self.first_order(dp)?;
        Some(self.to_point(&sol, dx, &Held::default(), &[]))
    }

    /// The first-order step in the system's coordinates (the free
    /// variables, then the active rows), and `dx` with the parameters'
    /// steps (zero elsewhere).
    fn first_order(&self, dp: &[f64]) -> Option<(Vec<f64>, Vec<f64>)> {
        let params = self
            .state
            .iter()
            .filter(|s| matches!(s, BoundState::Parameter(_)))
            .count();
        if dp.len() != params || dp.iter().any(|v| !v.is_finite()) {
            return None;
        }
        let n = self.base.x.len();
        let mut dx = vec![0.0; n];
        for (i, s) in self.state.iter().enumerate() {
            if let BoundState::Parameter(k) = *s {
                dx[i] = dp[k];
            }
        }
        let (nf, na) = (self.free.len(), self.active.len());
        let mut rhs = vec![0.0; nf + na];
        for &(r, c, v) in &self.hessian {
            if let (Some(p), BoundState::Parameter(_)) = (self.free_pos[r], self.state[c]) {
                rhs[p] -= v * dx[c];
            }
        }
        for &(r, c, v) in &self.jacobian {
            if let (Some(a), BoundState::Parameter(_)) = (self.active_pos[r], self.state[c]) {
                rhs[nf + a] -= v * dx[c];
            }
        }
        self.factor.solve_shared(&mut rhs).then_some((rhs, dx))
    }

    /// The primal–dual step of a solution `sol` of the system (free
    /// variables, then active rows), `dx` holding the steps of the
    /// variables outside it, and `dmu` the steps of `held`'s multipliers:
    /// the bound multipliers of the active bounds from their stationarity
    /// rows, the held limits' multipliers as their rows' or bounds'.
    fn to_point(&self, sol: &[f64], mut dx: Vec<f64>, held: &Held, dmu: &[f64]) -> Point {
        let (n, nf) = (self.base.x.len(), self.free.len());
        for (p, &i) in self.free.iter().enumerate() {
            dx[i] = sol[p];
        }
        let m = self.base.lambda.len();
        let mut dlambda = vec![0.0; m];
        for (a, &r) in self.active.iter().enumerate() {
            dlambda[r] = sol[nf + a];
        }
        // A held row's multiplier, in IPOPT's sign (negative at a lower
        // limit): its stationarity term is −a μ = −sign · J_rᵀ μ.
        for (l, &d) in held.limits.iter().zip(dmu) {
            if let Of::Row(r) = l.of {
                dlambda[r] -= l.side.sign() * d;
            }
        }
        // Bound multipliers of the active bounds: d(∇ᵢL) = (W dx + Jᵀ dλ)ᵢ,
        // z_L = +∇ᵢL at a lower bound, z_U = −∇ᵢL at an upper one.
        let mut dgrad = vec![0.0; n];
        for &(r, c, v) in &self.hessian {
            dgrad[r] += v * dx[c];
        }
        for &(r, c, v) in &self.jacobian {
            dgrad[c] += v * dlambda[r];
        }
        let (mut dzl, mut dzu) = (vec![0.0; n], vec![0.0; n]);
        for (i, s) in self.state.iter().enumerate() {
            match s {
                BoundState::Lower => dzl[i] = dgrad[i],
                BoundState::Upper => dzu[i] = -dgrad[i],
                _ => {}
            }
        }
        for (l, &d) in held.limits.iter().zip(dmu) {
            match (l.of, l.side) {
                (Of::Bound(i), Side::Lower) => dzl[i] += d,
                (Of::Bound(i), Side::Upper) => dzu[i] += d,
                _ => {}
            }
        }
        Point {
            x: dx,
            lambda: dlambda,
            z_lower: dzl,
            z_upper: dzu,
        }
    }

    /// The corrected point for a parameter step `dp`, if it is feasible to
    /// [`SensitivitySettings::accept_violation`] and keeps the active set,
    /// up to the limits the step crosses, which are held
    /// ([`SensitivitySettings::held_limits`], module [`held`]); else why
    /// not. The constraints and bounds of `nlp`, the problem with the new
    /// parameters, are evaluated there: it may differ from the base
    /// problem in its bounds too, e.g. a re-plan's shorter duration
    /// window, which the step does not follow but the check catches.
    pub fn correct(&self, nlp: &mut dyn Nlp, dp: &[f64]) -> Result<Corrected, Rejection> {
        self.correct_or_nearest(nlp, dp).0
    }

    /// [`Sensitivity::correct`], and when it refuses a point it corrected,
    /// that point (the last pass's): the caller's re-solve can start from
    /// it.
    pub fn correct_or_nearest(
        &self,
        nlp: &mut dyn Nlp,
        dp: &[f64],
    ) -> (Result<Corrected, Rejection>, Option<Point>) {
        let Some((sol0, dxp)) = self.first_order(dp) else {
            return (Err(Rejection::BadStep), None);
        };
        let (n, m) = (self.base.x.len(), self.base.lambda.len());
        if nlp.num_variables() != n || nlp.num_constraints() != m {
            return (Err(Rejection::BadStep), None);
        }
        let (mut lower, mut upper) = (vec![0.0; n], vec![0.0; n]);
        nlp.variable_bounds(&mut lower, &mut upper);
        let (mut g_lower, mut g_upper) = (vec![0.0; m], vec![0.0; m]);
        nlp.constraint_bounds(&mut g_lower, &mut g_upper);
        let bounds = (&lower[..], &upper[..]);
        let g_bounds = (&g_lower[..], &g_upper[..]);
        let mut shifts = (vec![0.0; n], vec![0.0; m]);
        let mut g = vec![0.0; m];
        let mut pass = 0;
        loop {
            let (mut held, sol) = match self.hold(&sol0, &dxp, bounds, g_bounds, &shifts) {
                Ok(h) => h,
                Err(e) => return (Err(e), None),
            };
            let mut point = self.base.clone();
            add_step(
                &mut point,
                &self.to_point(&sol, dxp.clone(), &held, &held.mu),
            );
            let predicted = point.x.clone();
            // The correctors restore feasibility; the active set is judged,
            // and the multipliers kept, at the first-order step (the
            // correctors' multiplier changes are of second order, and would
            // flip the sign of a weakly active row's tiny multiplier).
            let duals = (
                point.lambda.clone(),
                point.z_lower.clone(),
                point.z_upper.clone(),
            );
            self.project(nlp, &mut point, g_bounds, &mut held);
            (point.lambda, point.z_lower, point.z_upper) = duals;
            let released: Vec<usize> = held
                .binding()
                .iter()
                .filter_map(|&w| match held.limits[w].of {
                    Of::Release(r) => Some(r),
                    _ => None,
                })
                .collect();
            pass += 1;
            let last = pass >= SECOND_ORDER_PASSES;
            nlp.constraints(&point.x, &mut g);
            match self.check(&point, &g, bounds, g_bounds, &released) {
                Ok(violation) => {
                    let held = held.binding().len();
                    let c = Corrected {
                        point,
                        violation,
                        held,
                    };
                    return (Ok(c), None);
                }
                Err(Rejection::RowViolated { .. } | Rejection::BoundCrossed { .. })
                    if !last
                        && self.second_order(
                            (&point, &g),
                            &predicted,
                            (bounds, g_bounds),
                            &mut shifts,
                        ) => {}
                Err(e) => return (Err(e), Some(point)),
            }
        }
    }

    /// The second-order correction of the limits that the corrected point
    /// violates though its first-order step (`predicted`) did not: each
    /// such free variable's bound and inactive row is shifted by the
    /// difference between its value at the corrected point and at the
    /// first-order step (the correctors' move, the rows' curvature), so
    /// that the next pass's step holds it where the correctors will leave
    /// it inside (IPOPT's second-order correction, for a step's limits).
    /// Whether any was shifted.
    fn second_order(
        &self,
        (point, g): (&Point, &[f64]),
        predicted: &[f64],
        ((lower, upper), (g_lower, g_upper)): (Range<'_>, Range<'_>),
        (shift_x, shift_g): &mut (Vec<f64>, Vec<f64>),
    ) -> bool {
        let tol = self.settings.accept_violation;
        let mut any = false;
        for &i in &self.free {
            let x = point.x[i];
            if x < lower[i] - tol || x > upper[i] + tol {
                shift_x[i] += x - predicted[i];
                any = true;
            }
        }
        // Each row's value at the first-order step, linearized: what the
        // step sees; the shift is what it misses.
        let dx: Vec<f64> = predicted
            .iter()
            .zip(&self.base.x)
            .map(|(p, b)| p - b)
            .collect();
        let lin = self.linearized(&dx);
        for r in 0..g_lower.len() {
            if self.active_pos[r].is_some() || g_lower[r] >= g_upper[r] {
                continue;
            }
            if g[r] < g_lower[r] - tol || g[r] > g_upper[r] + tol {
                shift_g[r] = g[r] - lin[r];
                any = true;
            }
        }
        any
    }

    /// The checks of [`Sensitivity::correct`] on its corrected point, whose
    /// rows' values are `g` (`released`: the rows it released): its worst
    /// violation, or why it is refused.
    fn check(
        &self,
        point: &Point,
        g: &[f64],
        (lower, upper): (&[f64], &[f64]),
        (g_lower, g_upper): (&[f64], &[f64]),
        released: &[usize],
    ) -> Result<f64, Rejection> {
        for (i, s) in self.state.iter().enumerate() {
            let x = point.x[i];
            match s {
                BoundState::Free | BoundState::Lower | BoundState::Upper
                    if x < lower[i] - self.settings.accept_violation
                        || x > upper[i] + self.settings.accept_violation =>
                {
                    return Err(Rejection::BoundCrossed { variable: i })
                }
                BoundState::Lower if point.z_lower[i] < -self.settings.active_multiplier => {
                    return Err(Rejection::MultiplierSign {
                        row: None,
                        variable: Some(i),
                    })
                }
                BoundState::Upper if point.z_upper[i] < -self.settings.active_multiplier => {
                    return Err(Rejection::MultiplierSign {
                        row: None,
                        variable: Some(i),
                    })
                }
                _ => {}
            }
        }
        for &r in &self.active {
            let (before, after) = (self.base.lambda[r], point.lambda[r]);
            let inequality = self.g_lower[r] < self.g_upper[r];
            let wrong = before * after < 0.0 && after.abs() > self.settings.active_multiplier;
            if inequality && wrong && !released.contains(&r) {
                return Err(Rejection::MultiplierSign {
                    row: Some(r),
                    variable: None,
                });
            }
        }
        let mut violation: f64 = 0.0;
        for (r, &gr) in g.iter().enumerate() {
            let over = (g_lower[r] - gr).max(gr - g_upper[r]).max(0.0);
            if !over.is_finite() {
                return Err(Rejection::Infeasible {
                    violation: f64::INFINITY,
                });
            }
            if self.active_pos[r].is_none() && over > self.settings.accept_violation {
                return Err(Rejection::RowViolated { row: r });
            }
            violation = violation.max(over);
        }
        if violation > self.settings.accept_violation {
            return Err(Rejection::Infeasible { violation });
        }
        Ok(violation)
    }

    /// The rows' values linearized at the base point for a step `dx` of
    /// every variable: `g_base + J dx`.
    fn linearized(&self, dx: &[f64]) -> Vec<f64> {
        let mut lin = self.g_base.clone();
        for &(r, c, v) in &self.jacobian {
            lin[r] += v * dx[c];
        }
        lin
    }

    /// Holds the limits that the first-order step `sol0` (with `dxp`
    /// outside the system) crosses, in rounds (a round's held step can
    /// cross others): the changes and the held step. Refused, as the first limit
    /// crossed, when more than [`SensitivitySettings::held_limits`] would
    /// be held, or the rounds do not settle.
    fn hold(
        &self,
        sol0: &[f64],
        dxp: &[f64],
        bounds: (&[f64], &[f64]),
        g_bounds: (&[f64], &[f64]),
        shifts: &(Vec<f64>, Vec<f64>),
    ) -> Result<(Held, Vec<f64>), Rejection> {
        let mut held = Held::default();
        let mut sol = sol0.to_vec();
        let tol = 0.1 * self.settings.accept_violation;
        let mut first: Option<Rejection> = None;
        for _ in 0..HOLD_ROUNDS {
            let mut fresh = self.crossed(&sol, dxp, (bounds, g_bounds), shifts, &held, tol);
            fresh.extend(self.released(&sol, &held));
            let Some(l) = fresh
                .iter()
                .max_by(|a, b| a.crossing.total_cmp(&b.crossing))
            else {
                return Ok((held, sol));
            };
            let why = match l.of {
                Of::Bound(variable) => Rejection::BoundCrossed { variable },
                Of::Row(row) => Rejection::RowViolated { row },
                Of::Release(row) => Rejection::MultiplierSign {
                    row: Some(row),
                    variable: None,
                },
            };
            let first = first.get_or_insert(why).clone();
            // The most crossed first: a few changes often bring the others
            // back (the ends of one arc move together).
            fresh.sort_by(|a, b| b.crossing.total_cmp(&a.crossing));
            fresh.truncate(HOLD_PER_ROUND);
            if held.limits.len() + fresh.len() > self.settings.held_limits {
                return Err(first);
            }
            for mut l in fresh {
                let mut y = vec![0.0; sol.len()];
                for &(p, c) in &l.column {
                    y[p] = c;
                }
                if !self.factor.solve_shared(&mut y) {
                    return Err(first);
                }
                l.y = y;
                held.limits.push(l);
            }
            let q = DVector::from_iterator(
                held.limits.len(),
                held.limits.iter().map(|l| dot(&l.f, sol0) + l.constant),
            );
            let Some(mu) = lemke(&held.schur(), &q) else {
                return Err(first);
            };
            held.mu = mu.iter().copied().collect();
            sol.copy_from_slice(sol0);
            held.add_to(&mut sol, &held.mu);
        }
        Err(first.unwrap_or(Rejection::BadStep))
    }

    /// The limits, not yet held, that the step `sol` (with `dxp` outside
    /// the system) crosses by more than `tol`, linearized at the base
    /// point: free variables' bounds, inactive inequality rows.
    fn crossed(
        &self,
        sol: &[f64],
        dxp: &[f64],
        ((lower, upper), (g_lower, g_upper)): (Range<'_>, Range<'_>),
        (shift_x, shift_g): &(Vec<f64>, Vec<f64>),
        held: &Held,
        tol: f64,
    ) -> Vec<Limit> {
        let mut dx = dxp.to_vec();
        for (p, &i) in self.free.iter().enumerate() {
            dx[i] = sol[p];
        }
        let is_held = |of: Of| held.limits.iter().any(|l| l.of == of);
        let side = |v: f64, lo: f64, hi: f64| {
            if v < lo - tol {
                Some((Side::Lower, lo))
            } else if v > hi + tol {
                Some((Side::Upper, hi))
            } else {
                None
            }
        };
        let mut out = Vec::new();
        for (p, &i) in self.free.iter().enumerate() {
            let x = self.base.x[i] + shift_x[i];
            if let Some((sd, limit)) = side(x + dx[i], lower[i], upper[i]) {
                if !is_held(Of::Bound(i)) {
                    let s = sd.sign();
                    out.push(Limit {
                        of: Of::Bound(i),
                        side: sd,
                        limit,
                        column: vec![(p, s)],
                        f: vec![(p, s)],
                        constant: -s * (limit - x),
                        crossing: -s * (x + dx[i] - limit),
                        y: Vec::new(),
                    });
                }
            }
        }
        let m = self.g_base.len();
        let mut lin = self.linearized(&dx);
        lin.iter_mut().zip(shift_g).for_each(|(l, s)| *l += s);
        let mut index = vec![usize::MAX; m];
        let mut rows = Vec::new();
        for r in 0..m {
            if self.active_pos[r].is_some() || g_lower[r] >= g_upper[r] {
                continue;
            }
            if let Some((sd, limit)) = side(lin[r], g_lower[r], g_upper[r]) {
                if !is_held(Of::Row(r)) {
                    index[r] = rows.len();
                    rows.push((r, sd, limit));
                }
            }
        }
        let mut coeffs: Vec<Vec<(usize, f64)>> = vec![Vec::new(); rows.len()];
        let mut outside = vec![0.0; rows.len()];
        for &(r, c, v) in &self.jacobian {
            let Some(k) = index.get(r).copied().filter(|&k| k != usize::MAX) else {
                continue;
            };
            match self.free_pos[c] {
                Some(p) => coeffs[k].push((p, v)),
                None => outside[k] += v * dx[c],
            }
        }
        for (k, (r, sd, limit)) in rows.into_iter().enumerate() {
            if coeffs[k].is_empty() {
                continue;
            }
            let s = sd.sign();
            let crossing = -s * (lin[r] - limit);
            let a: Vec<(usize, f64)> = coeffs[k].iter().map(|&(p, v)| (p, s * v)).collect();
            out.push(Limit {
                of: Of::Row(r),
                side: sd,
                limit,
                column: a.clone(),
                f: a,
                constant: -s * (limit - self.g_base[r] - shift_g[r] - outside[k]),
                crossing,
                y: Vec::new(),
            });
        }
        out
    }

    /// The active inequality rows, not yet released, whose multiplier the
    /// step `sol` turns to the wrong sign (released: a unit column on the
    /// row, which then moves inside its range, its multiplier held at
    /// zero).
    fn released(&self, sol: &[f64], held: &Held) -> Vec<Limit> {
        let nf = self.free.len();
        let mut out = Vec::new();
        for (a, &r) in self.active.iter().enumerate() {
            if self.g_lower[r] >= self.g_upper[r] {
                continue;
            }
            let base = self.base.lambda[r];
            // IPOPT's sign: negative at a lower limit.
            let (side, limit) = if base < 0.0 {
                (Side::Lower, self.g_lower[r])
            } else {
                (Side::Upper, self.g_upper[r])
            };
            let s = side.sign();
            let multiplier = -s * (base + sol[nf + a]);
            let wrong = multiplier < -self.settings.active_multiplier;
            if wrong && !held.limits.iter().any(|l| l.of == Of::Release(r)) {
                out.push(Limit {
                    of: Of::Release(r),
                    side,
                    limit,
                    column: vec![(nf + a, s)],
                    f: vec![(nf + a, -s)],
                    constant: -s * base,
                    crossing: -multiplier,
                    y: Vec::new(),
                });
            }
        }
        out
    }

    /// Up to [`SensitivitySettings::corrector_steps`] corrector back-solves
    /// of `point` onto the active rows of `nlp` (bounds `g_bounds`) and
    /// the binding held limits: right-hand side zero on the free variables
    /// and minus each active row's residual from its active bound, and
    /// each binding limit's residual removed through the Schur
    /// complement. Stops early when the rows are met to a tenth of the
    /// acceptance tolerance, or when a back-solve fails or does not reduce
    /// the residual (the checks that follow then judge the point as it is).
    fn project(
        &self,
        nlp: &mut dyn Nlp,
        point: &mut Point,
        g_bounds: (&[f64], &[f64]),
        held: &mut Held,
    ) {
        let (g_lower, g_upper) = g_bounds;
        let (n, m, nf) = (self.base.x.len(), self.base.lambda.len(), self.free.len());
        let target = |r: usize, g: f64| -> f64 {
            // An equality's bounds are equal: either is its target.
            if (g - g_lower[r]).abs() <= (g_upper[r] - g).abs() {
                g_lower[r]
            } else {
                g_upper[r]
            }
        };
        let binding = held.binding();
        let schur = if binding.is_empty() {
            None
        } else {
            match factor_on(&held.schur(), &binding) {
                Some(f) => Some(f),
                None => return,
            }
        };
        // The rows released: inside their range, not pulled back.
        let mut released = vec![false; m];
        for &w in &binding {
            if let Of::Release(r) = held.limits[w].of {
                released[r] = true;
            }
        }
        // Each change's condition, which it keeps at zero: a hold's
        // `sign · (value − limit)`, a release's multiplier (signed).
        let conditions = |p: &Point, g: &[f64]| -> Vec<f64> {
            binding
                .iter()
                .map(|&w| {
                    let l = &held.limits[w];
                    match l.of {
                        Of::Bound(i) => l.side.sign() * (p.x[i] - l.limit),
                        Of::Row(r) => l.side.sign() * (g[r] - l.limit),
                        Of::Release(r) => -l.side.sign() * p.lambda[r],
                    }
                })
                .collect()
        };
        let mut g = vec![0.0; m];
        let residual = |nlp: &mut dyn Nlp, p: &Point, g: &mut [f64]| {
            nlp.constraints(&p.x, g);
            let rows = self
                .active
                .iter()
                .filter(|&&r| !released[r])
                .map(|&r| (g[r] - target(r, g[r])).abs())
                .fold(0.0_f64, f64::max);
            conditions(p, g).iter().fold(rows, |w, v| w.max(v.abs()))
        };
        let mut worst = residual(nlp, point, &mut g);
        for _ in 0..self.settings.corrector_steps {
            if !worst.is_finite() || worst <= 0.1 * self.settings.accept_violation {
                return;
            }
            let mut sol = vec![0.0; nf + self.active.len()];
            for (a, &r) in self.active.iter().enumerate() {
                if !released[r] {
                    sol[nf + a] = -(g[r] - target(r, g[r]));
                }
            }
            if !self.factor.solve_shared(&mut sol) {
                return;
            }
            let mut dmu = vec![0.0; held.limits.len()];
            if let Some(lu) = &schur {
                let values = conditions(point, &g);
                let rhs = DVector::from_iterator(
                    binding.len(),
                    binding
                        .iter()
                        .zip(&values)
                        .map(|(&w, v)| -v - dot(&held.limits[w].f, &sol)),
                );
                let Some(d) = lu.solve(&rhs) else {
                    return;
                };
                for (p, &w) in binding.iter().enumerate() {
                    dmu[w] = d[p];
                }
                held.add_to(&mut sol, &dmu);
            }
            let step = self.to_point(&sol, vec![0.0; n], held, &dmu);
            let mut next = point.clone();
            add_step(&mut next, &step);
            let after = residual(nlp, &next, &mut g);
            if after.partial_cmp(&worst) != Some(std::cmp::Ordering::Less) {
                // `g` is `next`'s now; the loop ends here.
                return;
            }
            *point = next;
            held.mu.iter_mut().zip(&dmu).for_each(|(m, d)| *m += d);
            worst = after;
        }
    }
}

/// A range `(lower, upper)` per variable or row.
type Range<'a> = (&'a [f64], &'a [f64]);

/// Passes of [`Sensitivity::correct`]: each after the first holds, with
/// its second-order correction, what the previous pass's corrected point
/// violated.
const SECOND_ORDER_PASSES: usize = 3;

/// Rounds of [`Sensitivity::hold`]: a round holds what the previous one's
/// step crossed.
const HOLD_ROUNDS: usize = 12;

/// Limits [`Sensitivity::hold`] adds in a round, at most.
const HOLD_PER_ROUND: usize = 16;

/// `point += step`, component-wise.
fn add_step(point: &mut Point, step: &Point) {
    let add = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
    add(&mut point.x, &step.x);
    add(&mut point.lambda, &step.lambda);
    add(&mut point.z_lower, &step.z_lower);
    add(&mut point.z_upper, &step.z_upper);
}

/// Each variable's state at the base point.
fn bound_states(
    point: &Point,
    parameters: &[usize],
    lower: &[f64],
    upper: &[f64],
    settings: &SensitivitySettings,
) -> Result<Vec<BoundState>, SensitivityError> {
    let n = point.x.len();
    let mut state = vec![BoundState::Free; n];
    for i in 0..n {
        let x = point.x[i];
        state[i] = if lower[i] == upper[i] {
            BoundState::Fixed
        } else if settings.binds(x - lower[i], point.z_lower[i]) {
            BoundState::Lower
        } else if settings.binds(upper[i] - x, point.z_upper[i]) {
            BoundState::Upper
        } else {
            BoundState::Free
        };
    }
    for (k, &i) in parameters.iter().enumerate() {
        match state.get(i) {
            Some(BoundState::Fixed) => state[i] = BoundState::Parameter(k),
            _ => {
                return Err(SensitivityError::NotFixed {
                    index: i,
                    lower: lower.get(i).copied().unwrap_or(f64::NAN),
                    upper: upper.get(i).copied().unwrap_or(f64::NAN),
                })
            }
        }
    }
    Ok(state)
}

/// Whether row `r` is active: an equality, or an inequality at a bound
/// with a multiplier of the bound's sign above the threshold.
fn row_active(
    r: usize,
    g: &[f64],
    g_lower: &[f64],
    g_upper: &[f64],
    lambda: &[f64],
    settings: &SensitivitySettings,
) -> bool {
    if g_lower[r] == g_upper[r] {
        return true;
    }
    settings.binds(g[r] - g_lower[r], -lambda[r]) || settings.binds(g_upper[r] - g[r], lambda[r])
}

/// The primal–dual barrier terms of IPOPT's KKT matrix at its last point,
/// condensed onto the variables, for what the active set leaves out
/// (both triangles, to be added to the Hessian): `z_L/(x − l) + z_U/(u − x)`
/// on the diagonal of each free variable, and `|λ_r| / s_r · J_rᵀ J_r` for
/// each inactive inequality row `r` at distance `s_r` from its nearer
/// bound (its slack's barrier term, the slack eliminated). At a solution
/// these are what keeps a weakly active bound or row (a tiny multiplier at
/// a tiny distance) from leaving a direction of negative curvature in the
/// free space; far from every bound they vanish. sIPOPT factors the same
/// matrix.
fn barrier_terms(
    point: &Point,
    (state, lower, upper): (&[BoundState], &[f64], &[f64]),
    (active_rows, g, g_lower, g_upper): (&[bool], &[f64], &[f64], &[f64]),
    jacobian: &[(usize, usize, f64)],
) -> Vec<(usize, usize, f64)> {
    /// The smallest distance a barrier term divides by.
    const FLOOR: f64 = 1e-12;
    let mut terms = Vec::new();
    for (i, st) in state.iter().enumerate() {
        if *st != BoundState::Free {
            continue;
        }
        let mut sigma = 0.0;
        if lower[i].is_finite() {
            sigma += point.z_lower[i] / (point.x[i] - lower[i]).max(FLOOR);
        }
        if upper[i].is_finite() {
            sigma += point.z_upper[i] / (upper[i] - point.x[i]).max(FLOOR);
        }
        if sigma > 0.0 && sigma.is_finite() {
            terms.push((i, i, sigma));
        }
    }
    let mut by_row: Vec<Vec<(usize, f64)>> = vec![Vec::new(); g.len()];
    for &(r, c, v) in jacobian {
        if !active_rows[r] && g_lower[r] < g_upper[r] {
            by_row[r].push((c, v));
        }
    }
    for (r, entries) in by_row.iter().enumerate() {
        if entries.is_empty() {
            continue;
        }
        let s = (g[r] - g_lower[r]).min(g_upper[r] - g[r]).max(FLOOR);
        let sigma = point.lambda[r].abs() / s;
        if !(sigma > 0.0 && sigma.is_finite()) {
            continue;
        }
        for &(a, va) in entries {
            for &(b, vb) in entries {
                terms.push((a, b, sigma * va * vb));
            }
        }
    }
    terms
}

/// `pos[i]` = the position of `i` in `items`.
fn positions(len: usize, items: &[usize]) -> Vec<Option<usize>> {
    let mut pos = vec![None; len];
    for (p, &i) in items.iter().enumerate() {
        pos[i] = Some(p);
    }
    pos
}

/// The Hessian of the Lagrangian at `x`, both triangles.
fn hessian_at(nlp: &mut dyn Nlp, x: &[f64], lambda: &[f64]) -> Vec<(usize, usize, f64)> {
    let nh = nlp.hessian_nonzeros();
    let (mut rows, mut cols, mut vals) = (vec![0; nh], vec![0; nh], vec![0.0; nh]);
    nlp.hessian_structure(&mut rows, &mut cols);
    nlp.hessian_values(x, 1.0, lambda, &mut vals);
    let mut out = Vec::with_capacity(2 * nh);
    for k in 0..nh {
        out.push((rows[k], cols[k], vals[k]));
        if rows[k] != cols[k] {
            out.push((cols[k], rows[k], vals[k]));
        }
    }
    out
}

/// The constraint Jacobian at `x`.
fn jacobian_at(nlp: &mut dyn Nlp, x: &[f64]) -> Vec<(usize, usize, f64)> {
    let nj = nlp.jacobian_nonzeros();
    let (mut rows, mut cols, mut vals) = (vec![0; nj], vec![0; nj], vec![0.0; nj]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    nlp.jacobian_values(x, &mut vals);
    (0..nj).map(|k| (rows[k], cols[k], vals[k])).collect()
}

/// Analyses and factors the active set's KKT matrix, checking its inertia.
fn factor_system(
    free_pos: &[Option<usize>],
    active_pos: &[Option<usize>],
    nf: usize,
    na: usize,
    hessian: &[(usize, usize, f64)],
    jacobian: &[(usize, usize, f64)],
    pivot: f64,
) -> Result<KktFactor, SensitivityError> {
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    // Every diagonal entry, so that the pattern has them (zero where the
    // matrix has none: the constraint block).
    for d in 0..nf + na {
        rows.push(d);
        cols.push(d);
        vals.push(0.0);
    }
    for &(r, c, v) in hessian {
        if let (Some(a), Some(b)) = (free_pos[r], free_pos[c]) {
            if a >= b {
                rows.push(a);
                cols.push(b);
                vals.push(v);
            }
        }
    }
    for &(r, c, v) in jacobian {
        if let (Some(a), Some(b)) = (active_pos[r], free_pos[c]) {
            rows.push(nf + a);
            cols.push(b);
            vals.push(v);
        }
    }
    let mut factor = KktFactor::analyze(nf + na, &rows, &cols)?;
    let negative = factor.factorize(&vals, pivot)?;
    if negative != na {
        return Err(SensitivityError::Inertia {
            negative,
            expected: na,
        });
    }
    Ok(factor)
}
