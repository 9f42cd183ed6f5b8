//! The collocation solution as a continuous reference, with impact branches.
//!
//! Between knots, each quad's reference state is the cubic Hermite spline
//! that Hermite–Simpson collocation implies (knot values and the dynamics
//! `f(x_k, u_k)` as end slopes); inputs are linear between knots. Each
//! planned impact of a quad splits its reference into branches: branch `b`
//! runs from the post-impact state of impact `b − 1` (or the start) to the
//! pre-impact state of impact `b` (or the end). Outside its planned time
//! span a branch is extended with constant acceleration and held input, so
//! a quad whose ball arrives late stays on its pre-impact branch until the
//! simulator's event, and one whose ball arrives early tracks the
//! post-impact branch from the event on.

use sim::dynamics::quad_derivative;
use sim::{QuadInput, QuadParams, QuadState, World};
use trajopt::optimize::Trajectory;

/// One branch of a quad's reference.
#[derive(Debug, Clone)]
pub struct Branch {
    t: Vec<f64>,
    x: Vec<QuadState>,
    xdot: Vec<QuadState>,
    u: Vec<QuadInput>,
}

impl Branch {
    /// First planned time, s.
    pub fn start(&self) -> f64 {
        self.t[0]
    }

    /// Last planned time, s.
    pub fn end(&self) -> f64 {
        self.t[self.t.len() - 1]
    }

    /// Reference state and input at time `t` (extended outside the span).
    pub fn eval(&self, t: f64) -> (QuadState, QuadInput) {
        let n = self.t.len();
        if n == 1 || t <= self.t[0] {
            return (extend(&self.x[0], &self.xdot[0], t - self.t[0]), self.u[0]);
        }
        if t >= self.t[n - 1] {
            return (
                extend(&self.x[n - 1], &self.xdot[n - 1], t - self.t[n - 1]),
                self.u[n - 1],
            );
        }
        let k = self
            .t
            .partition_point(|&tk| tk <= t)
            .saturating_sub(1)
            .min(n - 2);
        let h = self.t[k + 1] - self.t[k];
        let s = ((t - self.t[k]) / h).clamp(0.0, 1.0);
        let (s2, s3) = (s * s, s * s * s);
        let x = self.x[k] * (2.0 * s3 - 3.0 * s2 + 1.0)
            + self.xdot[k] * ((s3 - 2.0 * s2 + s) * h)
            + self.x[k + 1] * (-2.0 * s3 + 3.0 * s2)
            + self.xdot[k + 1] * ((s3 - s2) * h);
        let u = self.u[k] * (1.0 - s) + self.u[k + 1] * s;
        (x, u)
    }
}

fn extend(x: &QuadState, xdot: &QuadState, dt: f64) -> QuadState {
    let mut y = *x;
    for a in 0..3 {
        y[a] += x[3 + a] * dt + 0.5 * xdot[3 + a] * dt * dt;
        y[3 + a] += xdot[3 + a] * dt;
    }
    y
}

/// A quad's reference: its branches and the planned impact times between them.
#[derive(Debug, Clone)]
pub struct QuadReference {
    /// Branches, in order (one more than the quad's planned impacts).
    pub branches: Vec<Branch>,
    /// Planned impacts of this quad: (time, ball index, index into the trajectory's impacts).
    pub impacts: Vec<(f64, usize, usize)>,
}

impl QuadReference {
    /// The reference of quad `i` of a trajectory, shifted to start at `t0`.
    pub fn new(tr: &Trajectory, i: usize, p: &QuadParams, world: &World, t0: f64) -> Self {
        let n = tr.t.len() - 1;
        let mine: Vec<usize> = (0..tr.impacts.len())
            .filter(|&m| tr.impacts[m].quad == i)
            .collect();
        let mut branches = Vec::with_capacity(mine.len() + 1);
        let mut k0 = 0;
        let mut start = tr.quads[i][0];
        let mut bounds: Vec<(usize, Option<usize>)> = mine
            .iter()
            .map(|&m| (tr.impacts[m].knot, Some(m)))
            .collect();
        bounds.push((n, None));
        for &(k1, m) in &bounds {
            let mut t = Vec::with_capacity(k1 - k0 + 1);
            let mut x = Vec::with_capacity(k1 - k0 + 1);
            let mut u = Vec::with_capacity(k1 - k0 + 1);
            for k in k0..=k1 {
                t.push(t0 + tr.t[k]);
                x.push(if k == k0 { start } else { tr.quads[i][k] });
                u.push(tr.inputs[i][k]);
            }
            let xdot = x
                .iter()
                .zip(&u)
                .map(|(x, u)| quad_derivative(p, world, x, u))
                .collect();
            branches.push(Branch { t, x, xdot, u });
            if let Some(m) = m {
                start = tr.impacts[m].quad_post;
            }
            k0 = k1;
        }
        let impacts = mine
            .iter()
            .map(|&m| (t0 + tr.impacts[m].t, tr.impacts[m].ball, m))
            .collect();
        Self { branches, impacts }
    }

    /// The branch planned at time `t` (impacts at or before `t` have happened).
    pub fn planned_branch(&self, t: f64) -> usize {
        self.impacts.iter().filter(|(ti, _, _)| *ti <= t).count()
    }
}
