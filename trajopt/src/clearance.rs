//! Clearance: what the plan keeps apart besides its planned impacts (the
//! "negative guards" of balls, and quad–quad separation).
//!
//! # Rows: one separating line per pair and knot interval
//!
//! For two convex bodies `A`, `B` at one instant, `dist(A, B) ≥ c` if and
//! only if some unit direction `a = (cos φ, sin φ)` has
//! `min_{y ∈ B} a·y − max_{y ∈ A} a·y ≥ c` (the signed distance of convex
//! sets is the best such gap). For a disc the minimum is `a·p − R`; for a
//! rectangle the maximum is over its four corners ([`quad_corners_generic`]
//! of `sim::geometry`). So the exact distance is replaced by one angle `φ`
//! per pair and interval and smooth rows (products of `cos φ`, `sin φ` with
//! positions and the corners' `cos θ`, `sin θ`), instead of the signed
//! distance itself, which switches between its corner and face formulas and
//! is a `max` inside the rectangle. The rows are exact: they are feasible
//! for some `φ` exactly when the distance is at least the margin.
//!
//! Using *one* line for a whole interval `[t_k, t_{k+1}]` makes the motion
//! between the samples a question of curvature only, not of speed: for a
//! fixed `a`, each row is a scalar function `f(t)` along the motion, and if
//! `f ≥ m + A τ²/8` at samples `τ` apart and `f'' ≤ A` in between, then
//! `f ≥ m` throughout (a function lies at most `A τ²/8` below its chord).
//! A sampled distance would instead need a bound on the relative speed:
//! balls crossing at 5 m/s move 12 cm between the samples of an 0.05 s step.
//!
//! * **Ball–ball** (`balls a < b`, margin `clearance`): in relative
//!   coordinates `P = p_b − p_a` the motion between knots is a straight line
//!   (both balls are ballistic: gravity cancels), so two rows at the
//!   interval's ends, `a·P − (R_a + R_b + clearance) ≥ 0`, are exact for
//!   the whole interval.
//! * **Quad–ball** (margin `clearance`): `a·(p_b − corner_c) − R −
//!   clearance − A h²/32 ≥ 0` for the four corners at the knots and the
//!   Hermite–Simpson midpoint (samples `τ = h/2` apart, hence `A τ²/8 = A
//!   h²/32`). Along the motion `f'' = a·(p̈_b − p̈_q − d²/dt² (R(θ) c))`:
//!   gravity cancels, the quad's thrust acceleration is `(u1 + u2)/m_q`
//!   along `n`, and the corner turns with `θ̈ = r (u1 − u2)/I_q`, so over
//!   `0 ≤ u ≤ thrust_max` ([`curvature_bound`])
//!   `A = max(2 u_max/m_q, u_max/m_q + ρ r u_max/I_q)`, `ρ` the half-diagonal
//!   (110.7 m/s² for the default quad: 1.2 cm at `h = 0.05 s`, 2.8 cm at
//!   `h_max = 0.08 s`). The centripetal term `ρ θ̇²` has no bound in the
//!   task (the plan does not bound `θ̇`) and is left out: below 3 % of `A`
//!   for `|θ̇| < 3.6 rad/s`; the clearance itself covers it.
//! * **Quad–quad** (margin `quad_separation`, replacing the seed's elliptic
//!   surrogate on the centres): a line `a·y = β` with two variables
//!   `(φ, β)`; every corner of quad `a` has `β − a·corner ≥
//!   quad_separation/2 + A' h²/32` and every corner of quad `b` has
//!   `a·corner − β ≥` the same, at the knots and the midpoint; per side
//!   `A' = A + g` (gravity does not cancel against a fixed line). Pitched
//!   rectangles, exactly; no knot-only test.
//!
//! The samples are the plan's own: the knot values (the post-impact state
//! where the interval starts at the body's impact) and the Hermite–Simpson
//! midpoint `q_m = (q_k + q_{k+1})/2 + h (q̇_k − q̇_{k+1})/8` of each
//! position and pitch, which is the cubic's value there. The bound holds for
//! the motion under the dynamics and the input bounds; the plan's samples
//! are the collocation's approximation of that motion.
//!
//! # Near a planned impact
//!
//! At its planned impact a ball touches its quad, so the rows of that quad
//! and ball on the two intervals that end or start at the impact knot are
//! left out; on the next interval either side (`k − 2` and `k + 1`) their
//! margin is 0 instead of `clearance` (the line and the bound `A h²/32`
//! remain: the bodies still may not touch there). The impact's own guards
//! (contact on the face, approach speed) govern the impact itself. Every
//! other quad keeps its full clearance from the ball, at the impact too.
//! A pair that starts nearer than its margin and bound (at `h_max`) is
//! treated alike, as after an impact at knot 0: a re-plan starts right
//! after the impact that triggered it, with its ball still on the quad.
//!
//! # Which pairs get rows
//!
//! An outer loop ([`crate::optimize::optimize_from`]), not reachability:
//! over a task's duration any ball can reach any quad, so reachability from
//! the task's bounds prunes almost nothing. A pair and interval gets its
//! group when, at the initial point or at a solution, its exact distance
//! along the plan (`sim::geometry`'s signed distances at nine points of the
//! interval on the plan's cubics; the closest approach in closed form for
//! two balls) is within [`ACTIVATION_BAND`] of its margin plus its bound.
//! After each solve the pairs outside the problem are checked; if one is
//! closer than its margin plus bound, the groups within the band are added
//! and the problem is solved again from the last point (its multipliers
//! kept, the new rows' set to 0), at most [`MAX_ROUNDS`] solves in all.
//! Groups are only ever added. When no pair comes near, the problem is the
//! one without clearance, row for row.

use crate::guess::hermite;
use crate::layout::Layout;
use crate::problem::{CollocationSettings, Impact, Task};
use nalgebra::{SVector, Vector2};
use num_dual::{hessian, jacobian, Dual2SVec64, DualNum, DualSVec64};
use serde::{Deserialize, Serialize};
use sim::geometry::{ball_ball, quad_ball, quad_corners_generic, quad_quad};
use sim::{BallState, QuadParams, QuadState};

/// How close (m) a pair may come to its margin plus bound before its group
/// is added (see the module documentation).
pub const ACTIVATION_BAND: f64 = 0.1;

/// Most solves of one optimization (the first and the re-solves after
/// adding groups).
pub const MAX_ROUNDS: usize = 5;

/// Points per interval at which the outer loop checks a pair's distance.
const CHECK_POINTS: usize = 9;

/// Two bodies that the plan keeps apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pair {
    /// A quad and a ball (its own server too, away from their impacts).
    QuadBall {
        /// Quad index.
        quad: usize,
        /// Ball index.
        ball: usize,
    },
    /// Two balls, `a < b`.
    BallBall {
        /// First ball.
        a: usize,
        /// Second ball.
        b: usize,
    },
    /// Two quads, `a < b`.
    QuadQuad {
        /// First quad.
        a: usize,
        /// Second quad.
        b: usize,
    },
}

impl Pair {
    /// The bodies in words, e.g. "ball 0 and quad 1".
    pub fn describe(&self) -> String {
        match *self {
            Pair::QuadBall { quad, ball } => format!("ball {ball} and quad {quad}"),
            Pair::BallBall { a, b } => format!("balls {a} and {b}"),
            Pair::QuadQuad { a, b } => format!("quads {a} and {b}"),
        }
    }
}

/// The clearance rows of one pair on one knot interval, with their
/// separating line (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Group {
    /// The bodies.
    pub pair: Pair,
    /// The knot interval `k` (from knot `k` to knot `k + 1`).
    pub interval: usize,
}

impl Group {
    /// Line variables: `φ`, and `β` for two quads.
    pub fn lines(&self) -> usize {
        match self.pair {
            Pair::QuadQuad { .. } => 2,
            _ => 1,
        }
    }

    /// Rows: quad–ball 12 (3 samples × 4 corners), ball–ball 2 (the
    /// interval's ends), quad–quad 24 (2 quads × 3 samples × 4 corners).
    pub fn rows(&self) -> usize {
        match self.pair {
            Pair::QuadBall { .. } => 12,
            Pair::BallBall { .. } => 2,
            Pair::QuadQuad { .. } => 24,
        }
    }

    /// The group in words, e.g. "clearance of ball 0 and quad 1 between
    /// knots 37 and 38".
    pub fn describe(&self) -> String {
        let k = self.interval;
        format!("{} between knots {k} and {}", self.what(), k + 1)
    }

    fn what(&self) -> String {
        let what = match self.pair {
            Pair::QuadQuad { .. } => "separation",
            _ => "clearance",
        };
        format!("{what} of {}", self.pair.describe())
    }

    /// Row `r` in words, e.g. "clearance of ball 0 and quad 1 at knot 37".
    pub fn describe_row(&self, r: usize) -> String {
        let k = self.interval;
        // Sample 0: knot k, 1: the midpoint, 2: knot k + 1.
        let sample = match self.pair {
            Pair::QuadBall { .. } => r / 4,
            Pair::BallBall { .. } => 2 * r,
            Pair::QuadQuad { .. } => (r % 12) / 4,
        };
        let at = match sample {
            0 => format!("at knot {k}"),
            1 => format!("between knots {k} and {}", k + 1),
            _ => format!("at knot {}", k + 1),
        };
        format!("{} {at}", self.what())
    }
}

/// Upper bound on the second time derivative of a quad corner's
/// projection, relative to a ball, over the input bounds (see the module
/// documentation): `max(2 u_max/m, u_max/m + ρ r u_max/I)`, m/s².
pub fn curvature_bound(q: &QuadParams) -> f64 {
    let rho = q.half_width.hypot(q.half_height);
    let u = q.thrust_max;
    (2.0 * u / q.mass).max(u / q.mass + rho * q.arm * u / q.inertia)
}

/// The margin of a group's rows (m): `clearance`, `quad_separation`, or 0
/// next to the pair's planned impacts; `None` when its rows are left out
/// (at its planned impacts, or the kind is switched off). A pair that
/// starts nearer than its margin and bound (a re-plan's start just after
/// an impact, or bodies placed close) is treated as after an impact at
/// knot 0: its first interval is left out, its second has margin 0.
pub fn margin(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    group: &Group,
) -> Option<f64> {
    let k = group.interval;
    let full = match group.pair {
        Pair::BallBall { .. } | Pair::QuadBall { .. } => settings.clearance,
        Pair::QuadQuad { .. } => settings.quad_separation,
    };
    if full <= 0.0 {
        return None;
    }
    // Knots at which the pair touches: its planned impacts, and knot 0 if
    // it starts near.
    let mut touching: Vec<usize> = Vec::new();
    if let Pair::QuadBall { quad, ball } = group.pair {
        touching.extend(
            impacts
                .iter()
                .filter(|i| i.quad == quad && i.ball == ball)
                .map(|i| i.knot),
        );
    }
    let h = settings.h_max;
    if start_distance(task, &group.pair) < full + bound(task, &group.pair, h) {
        touching.push(0);
    }
    let mut m = full;
    for knot in touching {
        if k + 1 == knot || k == knot {
            return None;
        }
        if k + 2 == knot || k == knot + 1 {
            m = 0.0;
        }
    }
    Some(m)
}

/// The pair's exact signed distance at the task's start, m.
fn start_distance(task: &Task, pair: &Pair) -> f64 {
    let (model, start) = (&task.model, &task.start);
    match *pair {
        Pair::QuadBall { quad, ball } => {
            quad_ball(
                &model.quads[quad],
                &start.quads[quad],
                &model.balls[ball],
                &start.balls[ball],
            )
            .distance
        }
        Pair::BallBall { a, b } => {
            ball_ball(
                &model.balls[a],
                &start.balls[a],
                &model.balls[b],
                &start.balls[b],
            )
            .distance
        }
        Pair::QuadQuad { a, b } => {
            quad_quad(
                &model.quads[a],
                &start.quads[a],
                &model.quads[b],
                &start.quads[b],
            )
            .distance
        }
    }
}

/// A pair's bound `A h²/32` (summed over both sides for two quads), m.
fn bound(task: &Task, pair: &Pair, h: f64) -> f64 {
    let coef = match *pair {
        Pair::BallBall { .. } => 0.0,
        Pair::QuadBall { quad, .. } => bound_coefficient(task, pair, quad),
        Pair::QuadQuad { a, b } => {
            bound_coefficient(task, pair, a) + bound_coefficient(task, pair, b)
        }
    };
    coef * h * h
}

/// Every group that may get rows, in a fixed order: per interval, the
/// quad–ball pairs, the ball pairs, the quad pairs.
pub fn candidates(task: &Task, impacts: &[Impact], settings: &CollocationSettings) -> Vec<Group> {
    let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
    let mut out = Vec::new();
    for interval in 0..settings.knots {
        let mut push = |pair| {
            let g = Group { pair, interval };
            if margin(task, impacts, settings, &g).is_some() {
                out.push(g);
            }
        };
        for quad in 0..nq {
            for ball in 0..nb {
                push(Pair::QuadBall { quad, ball });
            }
        }
        for a in 0..nb {
            for b in a + 1..nb {
                push(Pair::BallBall { a, b });
            }
        }
        for a in 0..nq {
            for b in a + 1..nq {
                push(Pair::QuadQuad { a, b });
            }
        }
    }
    out
}

/// The `A h²/32` coefficient of a group's rows (`A/32`), per sampled side.
fn bound_coefficient(task: &Task, pair: &Pair, quad: usize) -> f64 {
    match pair {
        Pair::BallBall { .. } => 0.0,
        Pair::QuadBall { .. } => curvature_bound(&task.model.quads[quad]) / 32.0,
        Pair::QuadQuad { .. } => {
            (curvature_bound(&task.model.quads[quad]) + task.model.world.gravity) / 32.0
        }
    }
}

// ---------------------------------------------------------------------------
// The NLP side: samples of a group, their rows and exact derivatives.

/// Inner variables of a sample (at most).
const W: usize = 7;
/// Rows of a sample (at most).
const R: usize = 4;
/// Decision variables one sample depends on (at most).
pub(crate) const SAMPLE_VARS: usize = 24;

/// One coordinate of a sample: a decision variable, or the Hermite–Simpson
/// midpoint `(q0 + q1)/2 + h (v0 − v1)/8` of a position or pitch.
#[derive(Debug, Clone, Copy)]
enum Coord {
    Var(usize),
    Mid {
        q0: usize,
        q1: usize,
        v0: usize,
        v1: usize,
        h: usize,
    },
    /// An unused inner variable.
    Zero,
}

impl Coord {
    fn value(&self, x: &[f64]) -> f64 {
        match *self {
            Coord::Var(v) => x[v],
            Coord::Mid { q0, q1, v0, v1, h } => {
                0.5 * (x[q0] + x[q1]) + 0.125 * x[h] * (x[v0] - x[v1])
            }
            Coord::Zero => 0.0,
        }
    }

    /// The variables it depends on, in a fixed order, and how many.
    fn deps(&self) -> ([usize; 5], usize) {
        match *self {
            Coord::Var(v) => ([v, 0, 0, 0, 0], 1),
            Coord::Mid { q0, q1, v0, v1, h } => ([q0, q1, h, v0, v1], 5),
            Coord::Zero => ([0; 5], 0),
        }
    }

    /// Its derivatives by [`Coord::deps`] at `x`.
    fn grad(&self, x: &[f64]) -> [f64; 5] {
        match *self {
            Coord::Var(_) => [1.0, 0.0, 0.0, 0.0, 0.0],
            Coord::Mid { v0, v1, h, .. } => [
                0.5,
                0.5,
                0.125 * (x[v0] - x[v1]),
                0.125 * x[h],
                -0.125 * x[h],
            ],
            Coord::Zero => [0.0; 5],
        }
    }
}

/// What a sample's rows are, as functions of its inner variables.
#[derive(Debug, Clone, Copy)]
enum Inner {
    /// `w = [φ, h, x_b, y_b, x_q, y_q, θ]`: `a·(p_b − corner_c) − need − coef h²`.
    QuadBall { q: QuadParams, need: f64, coef: f64 },
    /// `w = [φ, β, h, x, y, θ]`: `sign (a·corner_c − β) − need − coef h²`.
    QuadSide {
        q: QuadParams,
        sign: f64,
        need: f64,
        coef: f64,
    },
    /// `w = [φ, x_a, y_a, x_b, y_b]`: `a·(p_b − p_a) − need` (one row).
    BallBall { need: f64 },
}

impl Inner {
    fn rows(&self) -> usize {
        match self {
            Inner::BallBall { .. } => 1,
            _ => R,
        }
    }

    fn eval<T: DualNum<Primitive = f64> + Copy>(&self, w: &SVector<T, W>) -> SVector<T, R> {
        let (s, c) = w[0].sin_cos();
        let mut out = SVector::<T, R>::from_element(T::zero());
        match *self {
            Inner::QuadBall { q, need, coef } => {
                let need = w[1] * w[1] * coef + need;
                let corners = quad_corners_generic(&q, w[4], w[5], w[6]);
                for (o, k) in out.iter_mut().zip(&corners) {
                    *o = (w[2] - k[0]) * c + (w[3] - k[1]) * s - need;
                }
            }
            Inner::QuadSide {
                q,
                sign,
                need,
                coef,
            } => {
                let need = w[2] * w[2] * coef + need;
                let corners = quad_corners_generic(&q, w[3], w[4], w[5]);
                for (o, k) in out.iter_mut().zip(&corners) {
                    *o = (k[0] * c + k[1] * s - w[1]) * sign - need;
                }
            }
            Inner::BallBall { need } => {
                out[0] = (w[3] - w[1]) * c + (w[4] - w[2]) * s - need;
            }
        }
        out
    }
}

/// One sample of a group: its rows as functions of a few coordinates, and
/// where they sit in the NLP (rows, Jacobian entries, Hessian entries).
#[derive(Debug, Clone)]
pub(crate) struct Sample {
    inner: Inner,
    coords: [Coord; W],
    /// First constraint row.
    pub row: usize,
    /// The decision variables the rows depend on (sorted, distinct).
    pub vars: Vec<usize>,
    /// Per coordinate, the positions in `vars` of its dependencies.
    map: [[usize; 5]; W],
    /// First Jacobian entry (each row has `vars.len()` entries, row-major).
    pub jac: usize,
    /// Hessian entries of the lower triangle over `vars` (`a ≥ b`, row-major).
    pub hess: Vec<usize>,
}

impl Sample {
    fn new(inner: Inner, coords: [Coord; W], row: usize) -> Self {
        let mut vars: Vec<usize> = Vec::new();
        for c in &coords {
            let (v, n) = c.deps();
            vars.extend_from_slice(&v[..n]);
        }
        vars.sort_unstable();
        vars.dedup();
        assert!(vars.len() <= SAMPLE_VARS, "a clearance sample's variables");
        let mut map = [[0; 5]; W];
        for (i, c) in coords.iter().enumerate() {
            let (v, n) = c.deps();
            for e in 0..n {
                map[i][e] = vars.partition_point(|&u| u < v[e]);
            }
        }
        Self {
            inner,
            coords,
            row,
            vars,
            map,
            jac: 0,
            hess: Vec::new(),
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.inner.rows()
    }

    fn inner_point(&self, x: &[f64]) -> SVector<f64, W> {
        SVector::<f64, W>::from_fn(|i, _| self.coords[i].value(x))
    }

    /// Writes the rows' values into `g` (the whole constraint vector).
    pub fn values(&self, x: &[f64], g: &mut [f64]) {
        let f = self.inner.eval(&self.inner_point(x));
        for r in 0..self.rows() {
            g[self.row + r] = f[r];
        }
    }

    /// Writes the rows' Jacobian entries into `values`.
    pub fn jacobian(&self, x: &[f64], values: &mut [f64]) {
        let inner = self.inner;
        let (_, jw): (_, nalgebra::SMatrix<f64, R, W>) = jacobian(
            |w: SVector<DualSVec64<W>, W>| inner.eval(&w),
            &self.inner_point(x),
        );
        let nv = self.vars.len();
        for r in 0..self.rows() {
            let out = &mut values[self.jac + r * nv..self.jac + (r + 1) * nv];
            out.fill(0.0);
            for (i, c) in self.coords.iter().enumerate() {
                let (d, n) = (c.grad(x), c.deps().1);
                for e in 0..n {
                    out[self.map[i][e]] += jw[(r, i)] * d[e];
                }
            }
        }
    }

    /// Adds `∇²(Σ_r λ_r row_r)` into the Hessian `values`.
    pub fn hessian(&self, x: &[f64], lambda: &[f64], values: &mut [f64]) {
        let inner = self.inner;
        let rows = self.rows();
        let lam = &lambda[self.row..self.row + rows];
        let (_, gw, hw): (f64, SVector<f64, W>, nalgebra::SMatrix<f64, W, W>) = hessian(
            |w: SVector<Dual2SVec64<W>, W>| -> Dual2SVec64<W> {
                let f = inner.eval(&w);
                (0..rows).map(|r| f[r] * lam[r]).sum()
            },
            &self.inner_point(x),
        );
        let mut hz = [[0.0; SAMPLE_VARS]; SAMPLE_VARS];
        let grads: [([usize; 5], [f64; 5], usize); W] = std::array::from_fn(|i| {
            let c = &self.coords[i];
            (self.map[i], c.grad(x), c.deps().1)
        });
        for (i, (pi, di, ni)) in grads.iter().enumerate() {
            for (j, (pj, dj, nj)) in grads.iter().enumerate() {
                let hij = hw[(i, j)];
                if hij == 0.0 {
                    continue;
                }
                for a in 0..*ni {
                    for b in 0..*nj {
                        hz[pi[a]][pj[b]] += hij * di[a] * dj[b];
                    }
                }
            }
            // The midpoint's own curvature: ∂²/∂h∂v0 = 1/8, ∂²/∂h∂v1 = −1/8
            // (positions [q0, q1, h, v0, v1] in `map`).
            if let Coord::Mid { .. } = self.coords[i] {
                let [_, _, h, v0, v1] = pi;
                for (v, s) in [(*v0, 0.125), (*v1, -0.125)] {
                    hz[*h][v] += gw[i] * s;
                    hz[v][*h] += gw[i] * s;
                }
            }
        }
        let mut e = 0;
        for (a, row) in hz.iter().enumerate().take(self.vars.len()) {
            for v in row.iter().take(a + 1) {
                values[self.hess[e]] += v;
                e += 1;
            }
        }
    }
}

/// Where interval `k`'s samples of a quad (`[x, y, θ]` at the start, the
/// midpoint and the end) are.
fn quad_coords(l: &Layout, k: usize, i: usize) -> [[Coord; 3]; 3] {
    let (s, e, h) = (l.quad_start(k, i), l.quad_x(k + 1, i), l.step(k));
    std::array::from_fn(|sample| {
        std::array::from_fn(|a| match sample {
            0 => Coord::Var(s + a),
            1 => Coord::Mid {
                q0: s + a,
                q1: e + a,
                v0: s + 3 + a,
                v1: e + 3 + a,
                h,
            },
            _ => Coord::Var(e + a),
        })
    })
}

/// Likewise for a ball's `[x, y]`.
fn ball_coords(l: &Layout, k: usize, j: usize) -> [[Coord; 2]; 3] {
    let (s, e, h) = (l.ball_start(k, j), l.ball_x(k + 1, j), l.step(k));
    std::array::from_fn(|sample| {
        std::array::from_fn(|a| match sample {
            0 => Coord::Var(s + a),
            1 => Coord::Mid {
                q0: s + a,
                q1: e + a,
                v0: s + 2 + a,
                v1: e + 2 + a,
                h,
            },
            _ => Coord::Var(e + a),
        })
    })
}

/// The samples of group `g` of the layout, with rows from its first row.
pub(crate) fn samples(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    l: &Layout,
    g: usize,
) -> Vec<Sample> {
    let group = l.groups()[g];
    let k = group.interval;
    let margin = margin(task, impacts, settings, &group).unwrap_or(0.0);
    let phi = Coord::Var(l.line(g));
    let h = Coord::Var(l.step(k));
    let first = l.group_first_row(g);
    let model = &task.model;
    match group.pair {
        Pair::QuadBall { quad, ball } => {
            let inner = Inner::QuadBall {
                q: model.quads[quad],
                need: model.balls[ball].radius + margin,
                coef: bound_coefficient(task, &group.pair, quad),
            };
            let (qc, bc) = (quad_coords(l, k, quad), ball_coords(l, k, ball));
            (0..3)
                .map(|s| {
                    let [xb, yb] = bc[s];
                    let [xq, yq, th] = qc[s];
                    Sample::new(inner, [phi, h, xb, yb, xq, yq, th], first + 4 * s)
                })
                .collect()
        }
        Pair::BallBall { a, b } => {
            let inner = Inner::BallBall {
                need: model.balls[a].radius + model.balls[b].radius + margin,
            };
            let (ca, cb) = (ball_coords(l, k, a), ball_coords(l, k, b));
            [0, 2]
                .iter()
                .enumerate()
                .map(|(r, &s)| {
                    let ([xa, ya], [xb, yb]) = (ca[s], cb[s]);
                    Sample::new(
                        inner,
                        [phi, xa, ya, xb, yb, Coord::Zero, Coord::Zero],
                        first + r,
                    )
                })
                .collect()
        }
        Pair::QuadQuad { a, b } => {
            let beta = Coord::Var(l.line(g) + 1);
            let mut out = Vec::with_capacity(6);
            for (side, (quad, sign)) in [(a, -1.0), (b, 1.0)].into_iter().enumerate() {
                let inner = Inner::QuadSide {
                    q: model.quads[quad],
                    sign,
                    need: 0.5 * margin,
                    coef: bound_coefficient(task, &group.pair, quad),
                };
                let qc = quad_coords(l, k, quad);
                for (s, [x, y, th]) in qc.into_iter().enumerate() {
                    out.push(Sample::new(
                        inner,
                        [phi, beta, h, x, y, th, Coord::Zero],
                        first + 12 * side + 4 * s,
                    ));
                }
            }
            out
        }
    }
}

// ---------------------------------------------------------------------------
// The outer loop's side: distances along the plan, and line initialisation.

/// A quad's pose `[x, y, θ]` at fraction `s ∈ [0, 1]` of an interval of
/// step `h`: the cubic Hermite of positions and pitch through the ends'
/// values and rates (the Hermite–Simpson cubic).
fn quad_pose(x0: &QuadState, x1: &QuadState, h: f64, s: f64) -> QuadState {
    let (b, _, _) = hermite(s);
    let mut out = QuadState::zeros();
    for a in 0..3 {
        out[a] = b[0] * x0[a] + b[1] * h * x0[3 + a] + b[2] * x1[a] + b[3] * h * x1[3 + a];
    }
    out
}

fn quad_ends(l: &Layout, x: &[f64], k: usize, i: usize) -> (QuadState, QuadState) {
    let (s, e) = (l.quad_start(k, i), l.quad_x(k + 1, i));
    (
        QuadState::from_column_slice(&x[s..s + 6]),
        QuadState::from_column_slice(&x[e..e + 6]),
    )
}

fn ball_ends(l: &Layout, x: &[f64], k: usize, j: usize) -> (BallState, BallState) {
    let (s, e) = (l.ball_start(k, j), l.ball_x(k + 1, j));
    (
        BallState::from_column_slice(&x[s..s + 4]),
        BallState::from_column_slice(&x[e..e + 4]),
    )
}

/// A pair's closest approach on an interval of the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// The smallest exact signed distance found, m.
    pub distance: f64,
    /// Distance minus the group's margin and bound (`A h²/32` per sampled
    /// side), m: negative when the group's rows would be violated.
    pub slack: f64,
    /// The contact normal there (from the first body into the second:
    /// quad into ball, ball `a` into ball `b`, quad `a` into quad `b`).
    pub normal: Vector2<f64>,
    /// The contact point there (on the first body).
    pub point: Vector2<f64>,
}

/// The closest approach of group `group`'s pair on its interval of the
/// point `x`: exact signed distances of `sim::geometry` at
/// [`CHECK_POINTS`] points of the interval (the ball's exact flight from
/// its start, the quad's cubic), or for two balls the closest approach of
/// their straight relative motion in closed form.
pub fn approach(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    l: &Layout,
    x: &[f64],
    group: &Group,
) -> Approach {
    let k = group.interval;
    let h = x[l.step(k)];
    let margin = margin(task, impacts, settings, group).unwrap_or(0.0);
    let model = &task.model;
    let world = &model.world;
    let mut best = Approach {
        distance: f64::INFINITY,
        slack: f64::INFINITY,
        normal: Vector2::new(0.0, 1.0),
        point: Vector2::zeros(),
    };
    let bound = bound(task, &group.pair, h);
    match group.pair {
        Pair::BallBall { a, b } => {
            let ((xa, _), (xb, _)) = (ball_ends(l, x, k, a), ball_ends(l, x, k, b));
            let p = Vector2::new(xb[0] - xa[0], xb[1] - xa[1]);
            let v = Vector2::new(xb[2] - xa[2], xb[3] - xa[3]);
            let vv = v.norm_squared();
            let t = if vv > 0.0 {
                (-p.dot(&v) / vv).clamp(0.0, h)
            } else {
                0.0
            };
            let d = p + v * t;
            let len = d.norm();
            let (ra, rb) = (model.balls[a].radius, model.balls[b].radius);
            best.distance = len - ra - rb;
            best.normal = if len > 0.0 {
                d / len
            } else {
                Vector2::new(1.0, 0.0)
            };
            best.point = Vector2::new(xa[0] + xa[2] * t, xa[1] + xa[3] * t) + best.normal * ra;
        }
        Pair::QuadBall { quad, ball } => {
            let (q0, q1) = quad_ends(l, x, k, quad);
            let (b0, _) = ball_ends(l, x, k, ball);
            for p in 0..CHECK_POINTS {
                let s = p as f64 / (CHECK_POINTS - 1) as f64;
                let xq = quad_pose(&q0, &q1, h, s);
                let xb = sim::dynamics::ball_flight(world, &b0, s * h);
                let c = quad_ball(&model.quads[quad], &xq, &model.balls[ball], &xb);
                if c.distance < best.distance {
                    (best.distance, best.normal, best.point) = (c.distance, c.normal, c.point);
                }
            }
        }
        Pair::QuadQuad { a, b } => {
            let (a0, a1) = quad_ends(l, x, k, a);
            let (b0, b1) = quad_ends(l, x, k, b);
            for p in 0..CHECK_POINTS {
                let s = p as f64 / (CHECK_POINTS - 1) as f64;
                let (xa, xb) = (quad_pose(&a0, &a1, h, s), quad_pose(&b0, &b1, h, s));
                let c = quad_quad(&model.quads[a], &xa, &model.quads[b], &xb);
                if c.distance < best.distance {
                    (best.distance, best.normal, best.point) = (c.distance, c.normal, c.point);
                }
            }
        }
    }
    best.slack = best.distance - margin - bound;
    best
}

/// Sets group `g`'s line variables in `x` from the pair's closest approach
/// at `x`: `φ` along the contact normal, and for two quads `β` halfway
/// across the gap.
pub fn init_line(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    l: &Layout,
    g: usize,
    x: &mut [f64],
) {
    let group = l.groups()[g];
    let a = approach(task, impacts, settings, l, x, &group);
    let at = l.line(g);
    x[at] = a.normal[1].atan2(a.normal[0]);
    if group.lines() == 2 {
        x[at + 1] = a.normal.dot(&a.point) + 0.5 * a.distance;
    }
}
