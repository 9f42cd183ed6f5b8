//! The clearance groups' rows in the NLP: each sample (a knot or a
//! midpoint of one group) is a few rows as functions of a few inner
//! coordinates (the line, a step, positions and pitches: decision variables
//! or Hermite–Simpson midpoints of them), differentiated by dual numbers on
//! the inner coordinates and mapped to the decision variables by the chain
//! rule (the midpoints are bilinear in the step and the rates).

use super::{bound_coefficient, margin, Pair};
use crate::layout::Layout;
use crate::problem::{CollocationSettings, Impact, Task};
use nalgebra::SVector;
use num_dual::{hessian, jacobian, Dual2SVec64, DualNum, DualSVec64};
use sim::geometry::quad_corners_generic;
use sim::QuadParams;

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

/// Where interval `k`'s samples of a body's `D` coordinates are (at the
/// start, the midpoint and the end), its rates `rates` after them in its
/// state: a quad's `[x, y, θ]` (rates at +3), a ball's `[x, y]` (at +2),
/// from the interval's first state `s` and its last `e`.
fn coords<const D: usize>(s: usize, e: usize, h: usize, rates: usize) -> [[Coord; D]; 3] {
    std::array::from_fn(|sample| {
        std::array::from_fn(|a| match sample {
            0 => Coord::Var(s + a),
            1 => Coord::Mid {
                q0: s + a,
                q1: e + a,
                v0: s + rates + a,
                v1: e + rates + a,
                h,
            },
            _ => Coord::Var(e + a),
        })
    })
}

fn quad_coords(l: &Layout, k: usize, i: usize) -> [[Coord; 3]; 3] {
    coords(l.quad_start(k, i), l.quad_x(k + 1, i), l.step(k), 3)
}

fn ball_coords(l: &Layout, k: usize, j: usize) -> [[Coord; 2]; 3] {
    coords(l.ball_start(k, j), l.ball_x(k + 1, j), l.step(k), 2)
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
        Pair::QuadGround { .. } | Pair::BallGround { .. } => Vec::new(),
    }
}
