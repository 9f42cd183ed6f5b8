//! The contact search of a step: a rigorous proof, for each examined pair,
//! that it does not touch before the contact it reports (or before the
//! time it cuts the step at).
//!
//! # Tunnelling and the first contact
//!
//! A pair's distance at the ends of a step says little about what happens
//! in between: a ball fast enough to cross the quad inside a step (30 m/s
//! crosses the 15 cm of quad and ball in one 5 ms step), one clipping a
//! corner, a quad spinning at hundreds of rad/s over the ground, a ball
//! that leaves its quad and is hit again within the step. The cubic Hermite
//! model of `d(t)` sees a dip only where `d` is smooth (a central pass
//! makes it V-shaped). So every examined pair's step is searched with the
//! time-of-impact bounds (`broad_phase`), evaluated at probes (witnesses of
//! the dense output): from a probe, `d` provably stays positive forwards
//! for the bound's time from `(d − margin, V)`, and backwards for the time
//! from `(d − margin, V_back)`, `V_back` the closing speed with the
//! witness's rate reversed (within the margin, from `(max(d, 0), V)`: a
//! pair just reset and opening, a root seen from after it, or one about to
//! touch). Between two probes whose spans cover the interval it is clear;
//! otherwise it is halved at a new probe, earliest half first, down to
//! `sim_event_time_tol`. The first probe with `d ≤ 0` after one with
//! `d > 0` brackets the contact for the root finder (with both touching,
//! the part between is the contact already being resolved). The root found
//! is then checked to be the first: the part before it is searched again. A
//! search that runs out of its 64 probes cuts the step where it got to
//! (everything before is checked) and the next step searches on from there,
//! so nothing is ever taken as clear without a proof. "Positive" means
//! above the band of `1e-3 sim_event_distance_tol` in which the root finder
//! accepts a point as the root; a pair touching within it and opening (just
//! reset) is searched from its first probe at `sim_event_time_tol · 2ⁿ`
//! that is apart, so a ball hit again within the step is found. Crossings
//! that make neither progress nor an event 1000 times in a row end the run
//! as Zeno-like. A ball that comes to rest on its quad (the end of a Zeno
//! cascade with `e < 1`: its rebounds no longer take it out of the root
//! band) is beyond an impact model: when a ball touching its quad at a
//! step's start is found deeper than `sim_event_distance_tol` inside it
//! without having got apart, the run ends there
//! ([`Termination::Resting`](super::Termination::Resting)) rather than
//! letting it sink.
//!
//! Inside a step a quad–ball pair has a second, sharper bound, used where
//! the first falls short. In the quad's body frame the ball's centre is
//! `z = R(θ)ᵀ r` (`r` from the quad's centre to the ball's), and the
//! distance is `φ(z) − r_b` with `φ` the signed distance to the fixed
//! rectangle: a convex function, so
//! `φ(z(s')) ≥ φ(z(s)) + ∇φ·(z(s') − z(s))`, where `∇φ·ż` is the witness's
//! rate `ḋ` (the normal velocity of the contact point). With
//! `z̈ = Rᵀ (r̈ − 2 θ̇ J ṙ − θ̈ J r − θ̇² r)` and `|z̈| ≤ Z` over the step,
//! the distance from a probe is at least `d + ḋ τ − Z τ²/2` forwards (and
//! `d − ḋ τ − Z τ²/2` backwards): the time-of-impact bound with `V = −ḋ`
//! and `A = Z`. Over a step the input is held and known, so `|r̈| = σ` (the
//! ball falls freely, the quad's thrust is `σ` along its axis),
//! `|θ̈| = |α|`, `|θ̇|` is largest at an end of the step and `|r|`, `|ṙ|`
//! grow from their start values by at most what `σ` allows:
//! `Z = σ + 2 |θ̇| |ṙ| + (|α| + θ̇²) |r|` ([`Simulator::curvature`]). Near
//! a contact `|r|` is a few cm and `Z` is of the order of `σ`, where the
//! first-order bound adds `2 |θ̇| ρ` to the closing speed and the
//! worst-case rotation `r T_max ρ / I` to `A`: for a slow contact on a
//! turning quad (a ball meeting it at cm/s, the quad turning at 1 rad/s or
//! more) the search then needs a handful of probes rather than running out
//! of them.
//!
//! Each probe's state is its own quadrature from the step's start, so the
//! computed states are not exactly one trajectory. The second-order bound
//! allows for that: the flight through a probe's computed state differs
//! from the computed state at another time by at most twice the
//! quadrature's position error plus its velocity error times the time
//! between, both bounded by Gauss–Legendre's error term (`τ⁷ / 2016000`
//! times the sixth derivative of `σ e^{iθ(s)}`, bounded through `|θ̇|` and
//! `|α|`): negligible at 5 ms (3e-21 m near hover, 1e-17 m at 5 rad/s),
//! and large enough to switch the bound off for long steps of
//! fast-spinning quads (0.6 m at 100 ms and 170 rad/s, where the computed
//! states strayed 2e-4 m below the bound without it). The first-order
//! bound holds up to the same error, which its margin and `|θ̇| ρ`
//! terms absorb at 5 ms (5e-12 m at 100 rad/s and full thrust, 2.6e-10 m
//! at 200 rad/s); for control rates far below 200 Hz, `sim_max_step`
//! keeps the steps at 5 ms.

use super::broad_phase::{exact_closing_speed, time_to_cover};
use super::simulator::Simulator;
use super::witness::{bodies, quad_ball_witness, witness, WitnessValue};
use super::Body;
use crate::dynamics::ball_flight;
use crate::flight::held_input_flight;
use crate::geometry::Pair;
use crate::state::SceneState;
use smallvec::{smallvec, SmallVec};

/// A witness of a pair at a time `s` of a step, with the closing speed
/// bounds forward (`fwd`, as [`exact_closing_speed`]) and backward in time
/// (`back`: the same with the rate reversed) from there.
#[derive(Debug, Clone, Copy)]
struct Probe {
    s: f64,
    d: f64,
    fwd: f64,
    back: f64,
    /// The witness's rate `ḋ` (for the second-order bound of
    /// [`Simulator::curvature`]).
    rate: f64,
}

impl Probe {
    fn new(pair: Pair, s: f64, state: &SceneState, radius: &[f64], w: &WitnessValue) -> Self {
        Self::with_speed(pair, s, w, exact_closing_speed(pair, state, radius, w))
    }

    /// [`Probe::new`] with its forward closing speed `fwd` already known.
    #[inline(always)]
    fn with_speed(pair: Pair, s: f64, w: &WitnessValue, fwd: f64) -> Self {
        // `exact_closing_speed` is `−ḋ` plus terms of the state alone (for
        // two quads, those terms only): reversing the rate adds `2ḋ`.
        let back = match pair {
            Pair::QuadQuad { .. } => fwd,
            _ => fwd + 2.0 * w.rate,
        };
        Probe {
            s,
            d: w.distance,
            fwd,
            back,
            rate: w.rate,
        }
    }

    /// How long after this probe its pair's distance provably stays
    /// positive, in the direction of closing speed `v`, with relative
    /// acceleration bound `a` ([`clearance`] from its distance).
    fn clear_for(&self, v: f64, a: f64, margin: f64, tol: f64) -> f64 {
        clearance(self.d, v, a, margin, tol)
    }
}

/// How long a pair's distance provably stays positive from a probe of
/// distance `d` (a lower bound of it), in the direction of closing speed
/// `v`, with relative acceleration bound `a` (module documentation,
/// "Tunnelling").
#[inline(always)]
fn clearance(d: f64, v: f64, a: f64, margin: f64, tol: f64) -> f64 {
    if d > margin {
        time_to_cover(d - margin, v, a)
    } else if d > 0.0 || (d >= -tol && v < 0.0) {
        // Within the margin: touching and opening (just reset, or a
        // root seen from after it), or about to touch; positive until
        // the bound from the distance itself returns to zero.
        time_to_cover(d.max(0.0), v, a)
    } else {
        0.0
    }
}

/// The second-order bound of a quad–ball pair over a step
/// ([`Simulator::curvature`]): from a probe of distance `d` and rate `ḋ`,
/// the distance stays at least `d − distance + (ḋ − speed) τ − z τ²/2`
/// forwards (with `−ḋ` backwards).
#[derive(Debug, Clone, Copy)]
struct Curvature {
    /// `Z`, a bound on the body-frame acceleration of the ball's centre.
    z: f64,
    /// The allowance for the flight's quadrature error: a probe's state is
    /// within it of the exact flight through the other probe's state
    /// (twice the position error)...
    distance: f64,
    /// ... and the velocity error, which grows it by `speed · τ`.
    speed: f64,
}

/// A distance above `POSITIVE · sim_event_distance_tol` is apart for the
/// contact search: `isolate` takes a point within that band for a root.
pub(super) const POSITIVE: f64 = 1e-3;

/// Witnesses the contact search may evaluate for one pair in one call
/// before it cuts the step where it got to: a pair in lasting contact
/// (touching, neither opening nor closing) is clear nowhere, and must not
/// cost a whole tree of halvings every step.
const SEARCH_PROBES: u32 = 64;

/// What [`Simulator::search`] found.
#[derive(Debug, Clone, Copy)]
enum Search {
    /// No contact.
    Clear,
    /// The first sign change: `d > 0` at the probe, `d ≤ 0` at the time.
    Bracket(Probe, f64),
    /// Checked up to this time only.
    Cut(f64),
    /// A ball touching its quad at the start (within the root band) is
    /// later deeper than `sim_event_distance_tol` inside it without having
    /// got apart: it has come to rest on the quad (from the step's start).
    Sinking { quad: usize, ball: usize },
}

/// The earliest thing in a step.
#[derive(Debug, Clone, Copy)]
pub(super) enum Crossing {
    /// A contact of pair `pair` at time `t` of the step, to resolve.
    Contact { t: f64, pair: usize },
    /// A time to cut the step at and look again.
    Cut(f64),
    /// A ball found resting on its quad from the step's start on
    /// ([`Search::Sinking`]): the run ends.
    Resting { quad: usize, ball: usize },
}

impl Crossing {
    /// Its time in the step: a resting ball comes before anything else
    /// (another pair's contact later in the step would otherwise step the
    /// resting ball into its quad).
    pub(super) fn t(&self) -> f64 {
        match *self {
            Crossing::Contact { t, .. } | Crossing::Cut(t) => t,
            Crossing::Resting { .. } => 0.0,
        }
    }
}

impl Simulator<'_> {
    /// The earliest contact of pair `k` in the step `(0, h]` (module
    /// documentation, "Tunnelling"), from its witnesses at both ends (and
    /// the [`exact_closing_speed`] at the end): a crossing, or a time to
    /// cut the step at when the check ran out of witnesses before it could
    /// tell.
    #[inline(never)]
    pub(super) fn crossing(
        &mut self,
        k: usize,
        w0: WitnessValue,
        (w1, v1): (WitnessValue, f64),
        h: f64,
    ) -> Option<Crossing> {
        let pair = self.slots[k].pair;
        let p0 = Probe::new(pair, 0.0, &self.state, &self.radius, &w0);
        let p1 = Probe::with_speed(pair, h, &w1, v1);
        // A cheap first guess for a dip of a grazing pair (apart at the
        // start: a pair just reset, within the root band, is searched from
        // where it is apart, `opened`).
        let eps = POSITIVE * self.settings.sim_event_distance_tol;
        let dip = if w0.distance > eps && w1.distance > 0.0 {
            self.grazing_dip(w0, w1, h, k)
        } else {
            None
        };
        let found = match dip {
            Some(hi) => Search::Bracket(p0, hi),
            None => {
                let start = self.opened(k, p0, h);
                self.search(k, start, p1, true, h)
            }
        };
        let (mut lo, mut hi, mut model) = match found {
            Search::Clear => return None,
            Search::Sinking { quad, ball } => return Some(Crossing::Resting { quad, ball }),
            Search::Cut(t) => return Some(Crossing::Cut(t)),
            Search::Bracket(lo, hi) => {
                // The Hermite model of the whole step seeds the root finder.
                let whole = dip.is_none() && lo.s == 0.0 && hi == h;
                (lo, hi, whole.then_some([w0, w1]))
            }
        };
        // The root found must be the first: the part before it is checked
        // again (a bracket may hold several roots), a few times at most.
        for _ in 0..8 {
            let s = self.isolate(k, (lo.s, lo.d), hi, h, model.take());
            let w = self.dense_witness(k, s);
            let at = Probe::new(pair, s, &self.interp, &self.radius, &w);
            match self.search(k, lo, at, false, h) {
                Search::Clear => return Some(Crossing::Contact { t: s, pair: k }),
                Search::Sinking { quad, ball } => return Some(Crossing::Resting { quad, ball }),
                Search::Cut(t) => return Some(Crossing::Cut(t)),
                Search::Bracket(l, hh) => (lo, hi) = (l, hh),
            }
        }
        let s = self.isolate(k, (lo.s, lo.d), hi, h, None);
        Some(Crossing::Contact { t: s, pair: k })
    }

    /// The start probe of a step's search: `p0` itself, or, for a pair
    /// touching there and opening (just reset), the first probe at
    /// `sim_event_time_tol · 2ⁿ` where it is apart, so that a new contact
    /// later in the step is searched from a positive distance (the part
    /// before is the reset's contact opening).
    fn opened(&mut self, k: usize, p0: Probe, h: f64) -> Probe {
        let eps = POSITIVE * self.settings.sim_event_distance_tol;
        // Opening: the rate is positive (`back − fwd = 2ḋ`).
        if !(p0.d <= eps && p0.back > p0.fwd) {
            return p0;
        }
        let pair = self.slots[k].pair;
        let mut s = self.settings.sim_event_time_tol;
        while s < h {
            let w = self.dense_witness(k, s);
            if w.distance > eps {
                return Probe::new(pair, s, &self.interp, &self.radius, &w);
            }
            s *= 2.0;
        }
        p0
    }

    /// Looks for the first contact of pair `k` between the probes `p` and
    /// `q` of the last step (of length `h`): `Clear` when the
    /// time-of-impact bounds from the probes (first-order, or for a
    /// quad–ball pair the second-order bound of the step's
    /// [`Simulator::curvature`] where it lasts longer) cover the interval
    /// (halved at witnesses of the dense
    /// output, earliest half first, until they do), `Bracket(a, b)` with
    /// `d(a) > 0 ≥ d(b)` at the first sign change found, `Cut(t)` when the
    /// witness budget ran out with everything before `t` checked. With
    /// `q_may_bracket` false, `q` is a root already found and only earlier
    /// ones count.
    fn search(&mut self, k: usize, p: Probe, q: Probe, q_may_bracket: bool, h: f64) -> Search {
        let slot = &self.slots[k];
        let (pair, a) = (slot.pair, slot.accel);
        let (margin, tol) = (self.skip.margin, self.settings.sim_event_distance_tol);
        let width = self.settings.sim_event_time_tol;
        let end = q.s;
        // Positive: beyond the band in which `isolate` takes a point for
        // the root (a pair just reset may sit inside it, opening).
        let eps = POSITIVE * tol;
        // Forwards from `p` and backwards from `q`: the first-order bounds,
        // then, where they fall short, the second-order ones if longer
        // (their curvature bound taken once, when first needed).
        let mut curv: Option<Option<Curvature>> = None;
        let mut clear = |this: &Self, p: &Probe, q: &Probe| {
            let gap = q.s - p.s;
            let (fp, fq) = (
                p.clear_for(p.fwd, a, margin, tol),
                q.clear_for(q.back, a, margin, tol),
            );
            fp + fq >= gap
                || curv
                    .get_or_insert_with(|| this.curvature(pair, h))
                    .is_some_and(|c| {
                        let (d_p, d_q) = (p.d - c.distance, q.d - c.distance);
                        let sp = clearance(d_p, -p.rate + c.speed, c.z, margin, tol);
                        let sq = clearance(d_q, q.rate + c.speed, c.z, margin, tol);
                        fp.max(sp) + fq.max(sq) >= gap
                    })
        };
        // A ball touching its quad that gets deeper than the tolerance
        // inside it without getting apart has come to rest on it.
        let rests = match pair {
            Pair::QuadBall { quad, ball } => Some(Search::Sinking { quad, ball }),
            _ => None,
        };
        let sinks = |p: &Probe, q: &Probe| rests.filter(|_| p.d <= eps && q.d < -tol);
        let mut stack: SmallVec<[(Probe, Probe); 32]> = smallvec![(p, q)];
        let mut probes = 0;
        while let Some((p, q)) = stack.pop() {
            if p.d > eps && q.d <= eps && (q_may_bracket || q.s < end) {
                return Search::Bracket(p, q.s);
            }
            if let Some(sinking) = sinks(&p, &q).filter(|_| q_may_bracket || q.s < end) {
                return sinking;
            }
            if q.s - p.s <= width || clear(self, &p, &q) {
                continue;
            }
            if probes == SEARCH_PROBES {
                // Everything before `p` is checked: go on from there.
                return if p.s > 0.0 {
                    Search::Cut(p.s)
                } else {
                    Search::Clear
                };
            }
            probes += 1;
            let s = 0.5 * (p.s + q.s);
            let w = self.dense_witness(k, s);
            let m = Probe::new(pair, s, &self.interp, &self.radius, &w);
            if m.d <= eps && p.d > eps {
                return Search::Bracket(p, s);
            }
            if let Some(sinking) = sinks(&p, &m) {
                return sinking;
            }
            stack.push((m, q));
            if m.d > eps {
                stack.push((p, m));
            }
            // (With both `p` and `m` touching, `[p, m]` is the contact
            // that `p` is in, being resolved or opening.)
        }
        Search::Clear
    }

    /// The second-order bound of a quad–ball pair over the last step `[0,
    /// h]` (module documentation, "Tunnelling and the first contact");
    /// `None` for the other pairs (or a non-finite bound). Out of line: the
    /// search needs it only where the first-order bound falls short.
    #[inline(never)]
    fn curvature(&self, pair: Pair, h: f64) -> Option<Curvature> {
        let Pair::QuadBall { quad, ball } = pair else {
            return None;
        };
        let (q, b, u) = (
            &self.state.quads[quad],
            &self.state.balls[ball],
            self.thrust[quad],
        );
        let (sigma, alpha) = (u.sigma.abs(), u.alpha.abs());
        // θ̇ is linear in time over the step.
        let w = q[5].abs().max((q[5] + u.alpha * h).abs());
        // The quadrature error of the flight over any part of the step:
        // Gauss–Legendre's `τ⁷ / 2016000` times the sixth derivative of the
        // integrand, per component (hence √2), with the derivatives of
        // `e^{iθ(s)}` bounded from the Taylor series of `e^{i(θ̇ t + α t²/2)}`.
        let hb = 0.5 * alpha;
        let (w2, w3) = (w * w, w * w * w);
        let g5 = w2 * w3 + 20.0 * w3 * hb + 60.0 * w * hb * hb;
        let g6 = w3 * w3 + 30.0 * w2 * w2 * hb + 180.0 * w2 * hb * hb + 120.0 * hb * hb * hb;
        let h7 = h * h * h * h * h * h * h;
        let scale = std::f64::consts::SQRT_2 * sigma * h7 / 2_016_000.0;
        let (err_v, err_p) = (scale * g6, scale * (h * g6 + 6.0 * g5));
        // |r|, |ṙ| of the centres at the step's start, then their bounds
        // over the step (`|r̈| = σ`), for trajectories from the computed
        // states too.
        let (rx, ry) = (b[0] - q[0], b[1] - q[1]);
        let (vx, vy) = (b[2] - q[3], b[3] - q[4]);
        let v0 = (vx * vx + vy * vy).sqrt();
        let r = (rx * rx + ry * ry).sqrt() + h * (v0 + 0.5 * sigma * h) + err_p + err_v * h;
        let v = v0 + sigma * h + err_v;
        let z = sigma + 2.0 * w * v + (alpha + w2) * r;
        let c = Curvature {
            z,
            distance: 2.0 * err_p,
            speed: err_v,
        };
        (z.is_finite() && c.distance.is_finite() && c.speed.is_finite()).then_some(c)
    }

    /// The full witness (distance and rate) of pair `k` at time `s` of the
    /// last step, on the dense output; its bodies' states are left in
    /// `interp`.
    pub(super) fn dense_witness(&mut self, k: usize, s: f64) -> WitnessValue {
        let pair = self.slots[k].pair;
        let g = self.model.world.gravity;
        let world = &self.model.world;
        if let Pair::QuadBall { quad: i, ball: j } = pair {
            // The common case, without the generic walk over the bodies.
            let (xq, aq) =
                held_input_flight(g, &self.state.quads[i], &self.axes[i], self.thrust[i], s);
            let xb = ball_flight(world, &self.state.balls[j], s);
            (
                self.interp.quads[i],
                self.interp_axes[i],
                self.interp.balls[j],
            ) = (xq, aq, xb);
            return quad_ball_witness(self.model, (i, &xq, &aq), (j, &xb));
        }
        let (x, y) = bodies(pair);
        for body in [x, y].into_iter().flatten() {
            match body {
                Body::Quad(i) => {
                    (self.interp.quads[i], self.interp_axes[i]) = held_input_flight(
                        g,
                        &self.state.quads[i],
                        &self.axes[i],
                        self.thrust[i],
                        s,
                    );
                }
                Body::Ball(j) => self.interp.balls[j] = ball_flight(world, &self.state.balls[j], s),
            }
        }
        witness(
            self.model,
            &self.interp,
            &self.interp_axes,
            &self.radius,
            pair,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry;
    use crate::hybrid::{Controller, SimSettings};
    use crate::model::{BallParams, Model, QuadParams, World};
    use crate::state::QuadInput;
    use nalgebra::{Vector4, Vector6};

    /// Holds the same input on every quad.
    struct Held(f64, f64);

    impl Controller for Held {
        fn control(&mut self, _t: f64, _s: &SceneState, inputs: &mut [QuadInput]) {
            inputs
                .iter_mut()
                .for_each(|u| *u = QuadInput::new(self.0, self.1));
        }
    }

    #[test]
    fn the_second_order_bound_holds_on_the_dense_output() {
        // Drawn quad–ball states, steps of 5 ms to 100 ms (control rates
        // down to 10 Hz), spins up to 300 rad/s, held inputs from none to
        // full differential thrust. From every probe of a grid over the
        // step's dense output, the computed distance at every other grid
        // point must be at least the bound `d − distance + (ḋ ∓ speed) τ −
        // Z τ²/2` of `Simulator::curvature` (to rounding). Without the
        // allowance for the quadrature error, long steps of fast-spinning
        // quads broke it by up to 2e-4 m (review case).
        let model = Model {
            world: World::default(),
            quads: vec![QuadParams::default()],
            balls: vec![BallParams::default()],
        };
        let inputs = [(0.0, 0.0), (2.4, 2.4), (6.0, 6.0), (6.0, 0.0), (3.0, 1.8)];
        let mut seed = 31u64;
        let mut uniform = move || {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut checked, mut used) = (0usize, 0usize);
        for n in 0..400 {
            let h = [0.005, 0.02, 0.05, 0.1][n % 4];
            let spin = [0.0, 30.0, 100.0, 300.0][(n / 4) % 4] * (2.0 * uniform() - 1.0);
            let angle = std::f64::consts::TAU * uniform();
            let reach = 0.1 + 0.3 * uniform();
            let quad = Vector6::new(
                0.0,
                1.0,
                uniform() - 0.5,
                4.0 * uniform() - 2.0,
                4.0 * uniform() - 2.0,
                spin,
            );
            let (speed, heading) = (12.0 * uniform(), std::f64::consts::TAU * uniform());
            let ball = Vector4::new(
                reach * angle.cos(),
                1.0 + reach * angle.sin(),
                speed * heading.cos(),
                speed * heading.sin(),
            );
            let start = SceneState {
                quads: vec![quad],
                balls: vec![ball],
            };
            if !geometry::overlaps(&model, &start).is_empty() {
                continue;
            }
            let mut sim = Simulator::new(&model, start, 1.0 / h, SimSettings::default())
                .expect("valid settings");
            let (u1, u2) = inputs[n % inputs.len()];
            sim.sample(&mut Held(u1, u2)).expect("finite inputs");
            let pair = Pair::QuadBall { quad: 0, ball: 0 };
            assert_eq!(sim.slots[0].pair, pair);
            let Some(c) = sim.curvature(pair, h) else {
                continue;
            };
            // From probes across the step, to points at geometrically
            // spaced offsets (h down to 1e-6 h) on either side.
            for i in 0..=100 {
                let s = h * f64::from(i) / 100.0;
                let w = sim.dense_witness(0, s);
                for k in 0..=24 {
                    let tau = h * 10f64.powf(-f64::from(k) / 4.0);
                    for (s2, rate) in [(s + tau, w.rate), (s - tau, -w.rate)] {
                        if !(0.0..=h).contains(&s2) {
                            continue;
                        }
                        let d2 = sim.dense_witness(0, s2).distance;
                        let bound = w.distance - c.distance + (rate - c.speed) * tau
                            - 0.5 * c.z * tau * tau;
                        assert!(
                            d2 >= bound - 1e-12,
                            "case {n}: h {h}, spin {spin}, from s {s} to {s2}: {d2} < {bound} ({c:?})"
                        );
                        checked += 1;
                    }
                }
            }
            used += usize::from(c.distance < 1e-6);
        }
        assert!(checked > 500_000, "{checked} checks");
        assert!(used > 100, "only {used} cases with a useful allowance");
    }
}
