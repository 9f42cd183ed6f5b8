//! Time-varying LQR tracking of an optimized trajectory, through impacts.
//!
//! Along each quad's reference, sampled at the control rate, the dynamics
//! are linearised with `sim`'s exact Jacobians, discretised for inputs held
//! over a control period (zero-order hold, via the exponential of the
//! augmented matrix `[[A, B], [0, 0]] Δ`), and the finite-horizon Riccati
//! recursion is run backwards:
//!
//! ```text
//! P_M = Q_f,   K_j = (R + BᵀP_{j+1}B)⁻¹ BᵀP_{j+1}A,   P_j = Q + AᵀP_{j+1}(A − B K_j)
//! ```
//!
//! Where a planned impact falls inside a period, the recursion is carried
//! through the linearised reset `δx⁺ = J δx⁻` (`J` the quad block of
//! [`sim::reset::quad_ball_face_reset_jacobian`]): `P⁻ = Jᵀ P⁺ J`. Drake's
//! finite-horizon LQR has no such jump; the seed paper froze time at each
//! knot. The control law is `u = u* − K_j (x − x*)`, saturated to
//! `[0, thrust_max]`, with the reference on the branch of the impacts that
//! have actually happened ([`crate::reference`]).

use crate::reference::QuadReference;
use nalgebra::{Matrix2, Matrix6, SMatrix};
use serde::{Deserialize, Serialize};
use sim::dynamics::quad_jacobians;
use sim::hybrid::{Body, Controller, Event, EventKind};
use sim::reset::quad_ball_face_reset_jacobian;
use sim::{Model, QuadInput, SceneState};
use trajopt::optimize::Trajectory;

/// Feedback gain `K` (2×6).
pub type Gain = SMatrix<f64, 2, 6>;

/// TVLQR weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TvlqrSettings {
    /// Diagonal of the state weight Q over `[x, y, θ, ẋ, ẏ, θ̇]` (default `[100, 100, 10, 10, 10, 1]`).
    pub tvlqr_q: [f64; 6],
    /// Diagonal of the input weight R over `[u1, u2]`, 1/N² (default `[1, 1]`).
    pub tvlqr_r: [f64; 2],
    /// Terminal weight `Q_f = tvlqr_qf_scale · Q` (default 10).
    pub tvlqr_qf_scale: f64,
}

impl Default for TvlqrSettings {
    fn default() -> Self {
        Self {
            tvlqr_q: [100.0, 100.0, 10.0, 10.0, 10.0, 1.0],
            tvlqr_r: [1.0, 1.0],
            tvlqr_qf_scale: 10.0,
        }
    }
}

impl TvlqrSettings {
    /// Checks that the weights are finite and positive.
    pub fn validate(&self) -> Result<(), crate::ControlError> {
        let ok = self
            .tvlqr_q
            .iter()
            .chain(&self.tvlqr_r)
            .all(|v| v.is_finite() && *v > 0.0)
            && self.tvlqr_qf_scale.is_finite()
            && self.tvlqr_qf_scale > 0.0;
        if ok {
            Ok(())
        } else {
            Err(crate::ControlError::Invalid {
                name: "tvlqr".into(),
                value: format!("{self:?}"),
                expected: "finite weights > 0".into(),
            })
        }
    }

    fn q(&self) -> Matrix6<f64> {
        Matrix6::from_diagonal(&self.tvlqr_q.into())
    }

    fn r(&self) -> Matrix2<f64> {
        Matrix2::from_diagonal(&self.tvlqr_r.into())
    }
}

/// Zero-order-hold discretisation `(A_d, B_d)` of `ẋ = A x + B u` over `dt`.
pub fn discretize(
    a: &Matrix6<f64>,
    b: &SMatrix<f64, 6, 2>,
    dt: f64,
) -> (Matrix6<f64>, SMatrix<f64, 6, 2>) {
    let mut m = SMatrix::<f64, 8, 8>::zeros();
    m.fixed_view_mut::<6, 6>(0, 0).copy_from(&(a * dt));
    m.fixed_view_mut::<6, 2>(0, 6).copy_from(&(b * dt));
    // exp(M) by scaling and squaring of a Taylor series.
    let squarings = 4;
    let ms = m / f64::from(1 << squarings);
    let mut e = SMatrix::<f64, 8, 8>::identity();
    let mut term = SMatrix::<f64, 8, 8>::identity();
    for k in 1..=10 {
        term = term * ms / k as f64;
        e += term;
    }
    for _ in 0..squarings {
        e = e * e;
    }
    (
        e.fixed_view::<6, 6>(0, 0).into_owned(),
        e.fixed_view::<6, 2>(0, 6).into_owned(),
    )
}

/// The infinite-horizon discrete LQR cost matrix by the doubling algorithm
/// (an independent check of the Riccati recursion).
pub fn dare_doubling(
    a: &Matrix6<f64>,
    b: &SMatrix<f64, 6, 2>,
    q: &Matrix6<f64>,
    r: &Matrix2<f64>,
) -> Option<Matrix6<f64>> {
    let mut ak = *a;
    let mut gk = b * r.try_inverse()? * b.transpose();
    let mut hk = *q;
    for _ in 0..60 {
        let w = (Matrix6::identity() + gk * hk).try_inverse()?;
        let a1 = ak * w * ak;
        let g1 = gk + ak * w * gk * ak.transpose();
        let h1 = hk + ak.transpose() * hk * w * ak;
        let done = (h1 - hk).norm() <= 1e-12 * h1.norm();
        ak = a1;
        gk = g1;
        hk = h1;
        if done {
            break;
        }
    }
    Some(hk)
}

/// Gains of one quad along its reference, per control sample.
#[derive(Debug, Clone)]
pub struct QuadGains {
    /// `K_j` at sample `j` (time `t0 + j Δ`).
    pub k: Vec<Gain>,
    /// Riccati matrix at each sample (for tests: symmetric, PSD).
    pub p: Vec<Matrix6<f64>>,
    /// Where planned impacts fall: `(j, P⁻)` for each sample period
    /// `(t_j, t_j + Δ]` holding impacts, `P⁻ = Jᵀ P_{j+1} J` the cost-to-go
    /// matrix just before them, in time order (for tests).
    pub jumps: Vec<(usize, Matrix6<f64>)>,
}

/// The time grid of a gain schedule: from `t0` to `t_end` at period `dt`.
#[derive(Debug, Clone, Copy)]
pub struct Horizon {
    /// First sample time, s.
    pub t0: f64,
    /// Final time, s.
    pub t_end: f64,
    /// Control period, s.
    pub dt: f64,
}

/// Finite-horizon TVLQR gains for quad `i` of trajectory `tr` along its
/// `reference`, on the samples of `horizon`.
pub fn quad_gains(
    model: &Model,
    tr: &Trajectory,
    i: usize,
    reference: &QuadReference,
    horizon: Horizon,
    settings: &TvlqrSettings,
) -> QuadGains {
    let Horizon { t0, t_end, dt } = horizon;
    let p_quad = &model.quads[i];
    let samples = (((t_end - t0) / dt).ceil() as usize).max(1);
    let q = settings.q();
    let r = settings.r();
    let mut p = q * settings.tvlqr_qf_scale;
    let mut ks = vec![Gain::zeros(); samples + 1];
    let mut ps = vec![Matrix6::zeros(); samples + 1];
    let mut jumps = Vec::new();
    ps[samples] = p;
    for j in (0..samples).rev() {
        let t = t0 + j as f64 * dt;
        let b_now = reference.planned_branch(t);
        let b_next = reference.planned_branch(t + dt);
        // Jumps of planned impacts inside (t, t + dt]: P⁻ = Jᵀ P⁺ J.
        for b in (b_now..b_next).rev() {
            let (_, _, m) = reference.impacts[b];
            let imp = &tr.impacts[m];
            let (_, jac) = quad_ball_face_reset_jacobian(
                p_quad,
                &model.balls[imp.ball],
                &imp.quad_pre,
                &imp.ball_pre,
            );
            let jq: Matrix6<f64> = jac.fixed_view::<6, 6>(0, 0).into_owned();
            p = jq.transpose() * p * jq;
        }
        if b_next > b_now {
            jumps.push((j, p));
        }
        let (x, u) = reference.branches[b_now].eval(t);
        let (ac, bc) = quad_jacobians(p_quad, &x, &u);
        let (a, b) = discretize(&ac, &bc, dt);
        let btp = b.transpose() * p;
        let k = (r + btp * b)
            .try_inverse()
            .map_or(Gain::zeros(), |inv| inv * btp * a);
        p = q + a.transpose() * p * (a - b * k);
        p = (p + p.transpose()) * 0.5;
        ks[j] = k;
        ps[j] = p;
    }
    ks[samples] = ks[samples.saturating_sub(1)];
    jumps.reverse();
    QuadGains {
        k: ks,
        p: ps,
        jumps,
    }
}

/// The tracking controller: `u = u* − K (x − x*)` per quad, on the branch
/// of the impacts that have happened.
#[derive(Debug, Clone)]
pub struct Tracker {
    references: Vec<QuadReference>,
    gains: Vec<QuadGains>,
    branch: Vec<usize>,
    t0: f64,
    dt: f64,
    thrust_max: Vec<f64>,
}

impl Tracker {
    /// A tracker of trajectory `tr` (planned from time `t0`), at control period `dt`.
    pub fn new(model: &Model, tr: &Trajectory, t0: f64, dt: f64, settings: &TvlqrSettings) -> Self {
        let t_end = t0 + tr.t[tr.t.len() - 1];
        let references: Vec<QuadReference> = (0..model.quads.len())
            .map(|i| QuadReference::new(tr, i, &model.quads[i], &model.world, t0))
            .collect();
        let gains = references
            .iter()
            .enumerate()
            .map(|(i, r)| quad_gains(model, tr, i, r, Horizon { t0, t_end, dt }, settings))
            .collect();
        Self {
            branch: vec![0; references.len()],
            references,
            gains,
            t0,
            dt,
            thrust_max: model.quads.iter().map(|q| q.thrust_max).collect(),
        }
    }

    /// A tracker of trajectory `tr` (planned from time `t0`) that reuses
    /// the gain schedule of `other`, a tracker of a nearby trajectory on
    /// the same time grid from the same `t0` (an advanced-step re-plan's
    /// corrected plan and the plan solved ahead): the references are
    /// `tr`'s, the gains `other`'s, which differ from `tr`'s own to first
    /// order in the distance between the two (the Riccati sweep is smooth
    /// in its linearization). `None` when the two do not share the grid
    /// (start, period, end, or the quads' branch counts), so that the
    /// caller computes the gains.
    pub fn with_gains_of(other: &Tracker, model: &Model, tr: &Trajectory, t0: f64) -> Option<Self> {
        let references: Vec<QuadReference> = (0..model.quads.len())
            .map(|i| QuadReference::new(tr, i, &model.quads[i], &model.world, t0))
            .collect();
        let t_end = t0 + tr.t.last().copied()?;
        let len = other.gains.first().map(|g| g.k.len())?;
        let samples = (((t_end - t0) / other.dt).ceil() as usize).max(1);
        let same_grid = (other.t0 - t0).abs() < 1e-12
            && samples + 1 == len
            && references.len() == other.references.len()
            && references
                .iter()
                .zip(&other.references)
                .all(|(a, b)| a.branches.len() == b.branches.len());
        same_grid.then(|| Self {
            branch: vec![0; references.len()],
            references,
            gains: other.gains.clone(),
            t0,
            dt: other.dt,
            thrust_max: model.quads.iter().map(|q| q.thrust_max).collect(),
        })
    }

    /// How many of its planned impacts quad `i` has had.
    pub fn branch(&self, i: usize) -> usize {
        self.branch[i]
    }

    /// Reference state and input of quad `i` at `t` on its current branch.
    pub fn reference(&self, i: usize, t: f64) -> (sim::QuadState, QuadInput) {
        let b = self.branch[i].min(self.references[i].branches.len() - 1);
        self.references[i].branches[b].eval(t)
    }

    fn gain(&self, i: usize, t: f64) -> Gain {
        let r = &self.references[i];
        let g = &self.gains[i].k;
        let last = g.len() - 1;
        let idx = |t: f64| (((t - self.t0) / self.dt).round().max(0.0) as usize).min(last);
        let mut j = idx(t);
        // Keep the gain on the actual branch: a late impact keeps the last
        // pre-impact gain, an early one takes the first post-impact gain.
        let b = self.branch[i];
        if let Some(&(t_imp, _, _)) = r.impacts.get(b) {
            j = j.min(idx(t_imp - 0.5 * self.dt).min(idx(t_imp)));
        }
        if b > 0 {
            if let Some(&(t_prev, _, _)) = r.impacts.get(b - 1) {
                j = j.max(idx(t_prev + 0.5 * self.dt));
            }
        }
        g[j.min(last)]
    }
}

impl Controller for Tracker {
    fn control(&mut self, t: f64, state: &SceneState, inputs: &mut [QuadInput]) {
        for (i, u) in inputs.iter_mut().enumerate() {
            let (xr, ur) = self.reference(i, t);
            let k = self.gain(i, t);
            let v = ur - k * (state.quads[i] - xr);
            *u = QuadInput::new(
                v[0].clamp(0.0, self.thrust_max[i]),
                v[1].clamp(0.0, self.thrust_max[i]),
            );
        }
    }

    fn on_event(&mut self, event: &Event) {
        if event.kind != EventKind::QuadBall {
            return;
        }
        if let [Body::Quad(i), Body::Ball(j)] = event.bodies[..] {
            if let Some(r) = self.references.get(i) {
                // Switch branch only for the quad's next planned impact.
                if r.impacts
                    .get(self.branch[i])
                    .is_some_and(|&(_, ball, _)| ball == j)
                {
                    self.branch[i] += 1;
                }
            }
        }
    }
}
