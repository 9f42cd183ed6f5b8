//! The broad phase: time-of-impact bounds that prove a pair apart for a
//! while without evaluating its witness, and the watch list of the pairs
//! whose bounds may run out within the next few steps.
//!
//! # Time-of-impact skipping
//!
//! With `sim_broad_phase` (default), a pair whose distance provably stays
//! above `margin = sim_event_distance_tol + 1e-6 m` is neither evaluated nor
//! checked for crossings. The bound: if a pair's distance is `d` at time
//! `t_e`, no point of either body moves by more than
//! `V τ + A τ²/2` relative to the other over the next `τ`, so the distance
//! (1-Lipschitz in the bodies' points) is at least `d − V τ − A τ²/2`, with
//!
//! * `V` = |relative velocity of the centres| `+ |θ̇| ρ` per quad, `ρ` the
//!   radius of its rectangle's bounding circle (a body point at `c + R(θ)ρ`
//!   moves by at most `|Δc| + |Δθ| |ρ|`, since `|R(a) − R(b)| ≤ |a − b|`);
//! * `A` = `2 T_max / m + r T_max ρ / I` per quad (the thrust part of its
//!   acceleration relative to free fall is at most `(u₁ + u₂) / m` with the
//!   inputs clamped to `[0, T_max]`, and `|θ̈| = r |u₁ − u₂| / I ≤ r T_max / I`),
//!   plus `g` against the ground for a quad; a ball falls freely, so gravity
//!   cancels between bodies, two balls have `A = 0` and a ball nears the
//!   ground at most at `max(−ẏ, 0) + g τ`.
//!
//! (`d` may be a lower bound of the distance: the bounding circles', or
//! what an earlier bound still guarantees.)
//!
//! Where the pair's exact distance `d` and its rate `ḋ` (the witness) are
//! known, a second speed bound may replace `V`, negative when the pair
//! opens: the signed distance of a point to a convex set is a convex
//! function of the point, whose gradient outside is the contact normal `n`.
//! In the frame that falls freely and moves with the quad's centre velocity,
//! the ball moves on a straight line, so its distance to the rectangle as it
//! was at `t_e` is at least `d + n·(v_b − v_c) τ`; the rectangle itself
//! strays from there by the `A τ²/2` and `|θ̇| ρ τ` of above. With
//! `n·(v_b − v_c) ≥ ḋ − |θ̇| ρ` (`ḋ` is the normal velocity of the contact
//! point, within `|θ̇| ρ` of the centre's), `V' = −ḋ + 2 |θ̇| ρ` serves for a
//! quad and a ball; the ground (a half-plane: linear in the quad's
//! translation) gives the same for a quad, and `V' = −ḋ` is exact for two
//! balls and for a ball and the ground. A rising ball thus stays skipped
//! until the quad could catch up with it, not until it could have turned
//! round at `|v|`.
//!
//! The same bounds hold for the integrator's states, at the ends of steps
//! and inside them (the event search's dense output): a flight over `τ`
//! from `(x, v)` strays from free fall along `x + v τ` by at most `σ τ²/2`
//! in position and `σ τ` in velocity (positive quadrature weights summing
//! to `τ²/2` and `τ`, [`crate::flight`]), with its attitude exact. A step's
//! start state is within the bound's model from `t_e` (position
//! `A (t − t_e)²/2`, velocity `A (t − t_e)` off the straight line), and
//! `A (t − t_e)²/2 + A (t − t_e)(s − t) + A (s − t)²/2 = A (s − t_e)²/2`. So
//! a bound started with `room = d − margin` holds for every state the
//! search evaluates, and a pair is skipped on the step `[t, t + h]` when its
//! bound reaches `t + h`.
//!
//! A reset at `t` changes velocities: a bound started at `t_b` from
//! `(d, V)` is, from `t` on, the bound from `(d − V e − A e²/2, V + A e)`
//! (`e = t − t_b`), so it is kept for every pair sharing a body whose new
//! closing speed is within `V + A e`, and restarted from that distance
//! with the new closing speed otherwise. Before a full witness
//! is evaluated for a pair coming out of a skip, its bound is first restarted
//! from a cheap lower bound of its distance (bounding circles, or the exact
//! ground and ball–ball distances), then, if that does not reach past the
//! step, from the exact distance of the witness evaluated at the
//! step's start (for a ball near its own quad the bounding circle is
//! useless, the exact distance often suffices). Skipped pairs' cached values are stale
//! and never used. The events are the same as without skipping, only the
//! work differs.
//!
//! # The watch list
//!
//! The pairs whose bound may end before `watch_until`, `WATCH_STEPS`
//! nominal steps past the end of the step that built the list, are kept in
//! a list in index order with copies of their bounds: a step scans only
//! those ([`Simulator::earliest_crossing`]), and a pair whose bound is cut
//! short joins the list ([`Simulator::set_safe_until`]).

use super::search::Crossing;
use super::simulator::Simulator;
use super::witness::{witness, Cache, WitnessValue};
use crate::geometry::{Axes, Pair};
use crate::model::Model;
use crate::state::SceneState;

/// Everything kept per pair of bodies (quad–ball pairs, then ball–ball,
/// quad–quad, quad–ground, ball–ground).
#[derive(Debug, Clone, Copy)]
pub(super) struct Slot {
    pub(super) pair: Pair,
    /// The bound `A` on the relative acceleration of the pair's closest
    /// points (module documentation, "Time-of-impact skipping").
    pub(super) accel: f64,
    /// A time up to which the pair's distance provably stays above
    /// `margin` (`-∞` when unknown), and what that bound started from.
    pub(super) safe_until: f64,
    pub(super) bound: Bound,
    /// In the simulator's watch list, at `watch_pos`.
    pub(super) in_watch: bool,
    pub(super) watch_pos: usize,
    /// The witness at `state` (`cache[cur]`) and at `next` (`cache[cur ^ 1]`).
    pub(super) cache: [Cache; 2],
}

/// The constants of the time-of-impact bounds.
#[derive(Debug, Clone, Copy)]
pub(super) struct SkipParams {
    /// `sim_event_distance_tol + SKIP_MARGIN`.
    pub(super) margin: f64,
    /// The nominal step, s.
    pub(super) h: f64,
    /// `sim_broad_phase`.
    pub(super) enabled: bool,
}

impl SkipParams {
    /// Starts a slot's bound at time `t` from a distance (or a lower bound
    /// of it) `d` and closing speed bound `v` (negative when the pair
    /// provably opens at first), and returns the earliest time the distance
    /// of the states (those of the event search included) could reach
    /// `margin`: the slot's new `safe_until` (`t` itself when that is less
    /// than a step away, `-∞` when `d` leaves no room or skipping is off).
    #[inline]
    fn start(&self, slot: &mut Slot, t: f64, d: f64, v: f64) -> f64 {
        let a = slot.accel;
        let room = d - self.margin;
        if !(self.enabled && room > 0.0) {
            return f64::NEG_INFINITY;
        }
        slot.bound = Bound { t, d, v };
        let h = self.h;
        if room < h * (v + 0.5 * a * h) {
            // Too short to skip a step: not worth a square root.
            t
        } else {
            t + time_to_cover(room, v, a)
        }
    }
}

/// The first `τ > 0` at which `V τ + A τ²/2` reaches `room > 0` (`A ≥ 0`;
/// `V` may be negative), `∞` if never: how long a bound from distance
/// `room` above a level and closing speed `V` keeps the distance above it.
#[inline(always)]
pub(super) fn time_to_cover(room: f64, v: f64, a: f64) -> f64 {
    if v >= 0.0 {
        // The root in its cancellation-free form (`∞` when V = A = 0).
        2.0 * room / (v + (v * v + 2.0 * a * room).sqrt())
    } else if a > 0.0 {
        // An opening pair: the root past the bound's maximum (no
        // cancellation with V < 0).
        (-v + (v * v + 2.0 * a * room).sqrt()) / a
    } else {
        // Two free-falling balls moving apart never meet.
        f64::INFINITY
    }
}

/// Margin of the time-of-impact bound above `sim_event_distance_tol`, m: it
/// absorbs the rounding of the states and of the bound itself.
pub(super) const SKIP_MARGIN: f64 = 1e-6;

/// Nominal steps past a step's horizon for which the watch list of
/// the time-of-impact skipping is built.
const WATCH_STEPS: f64 = 16.0;

/// Where a time-of-impact bound started: at time `t`, distance (at least)
/// `d`, closing speed `v` (module documentation).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct Bound {
    pub(super) t: f64,
    pub(super) d: f64,
    pub(super) v: f64,
}

/// The closing speed bound `V` of a pair at a state: the relative speed of
/// the centres plus `|θ̇| ρ` for each quad (module documentation).
#[inline(always)]
pub(super) fn closing_speed(pair: Pair, state: &SceneState, radius: &[f64]) -> f64 {
    match pair {
        Pair::QuadBall { quad, ball } => {
            let (q, b) = (&state.quads[quad], &state.balls[ball]);
            let (dx, dy) = (b[2] - q[3], b[3] - q[4]);
            (dx * dx + dy * dy).sqrt() + q[5].abs() * radius[quad]
        }
        Pair::BallBall { a, b } => {
            let (xa, xb) = (&state.balls[a], &state.balls[b]);
            let (dx, dy) = (xb[2] - xa[2], xb[3] - xa[3]);
            (dx * dx + dy * dy).sqrt()
        }
        Pair::QuadQuad { a, b } => {
            let (xa, xb) = (&state.quads[a], &state.quads[b]);
            let (dx, dy) = (xb[3] - xa[3], xb[4] - xa[4]);
            (dx * dx + dy * dy).sqrt() + xa[5].abs() * radius[a] + xb[5].abs() * radius[b]
        }
        Pair::QuadGround { quad } => {
            let q = &state.quads[quad];
            q[4].abs() + q[5].abs() * radius[quad]
        }
        // Only falling closes the gap to the ground.
        Pair::BallGround { ball } => (-state.balls[ball][3]).max(0.0),
    }
}

/// The closing speed bound `V` of a pair at a state where its exact
/// witness `w` is known: from the witness's rate, negative when the pair
/// opens (module documentation); [`closing_speed`] for two quads. It
/// exceeds `closing_speed` by at most `2 |θ̇| ρ`, and needs no square root.
#[inline(always)]
pub(super) fn exact_closing_speed(
    pair: Pair,
    state: &SceneState,
    radius: &[f64],
    w: &WitnessValue,
) -> f64 {
    match pair {
        // The rate is the normal velocity of the contact point, which is
        // within `|θ̇| ρ` of the centre's.
        Pair::QuadBall { quad, .. } | Pair::QuadGround { quad } => {
            -w.rate + 2.0 * state.quads[quad][5].abs() * radius[quad]
        }
        Pair::BallBall { .. } | Pair::BallGround { .. } => -w.rate,
        Pair::QuadQuad { .. } => closing_speed(pair, state, radius),
    }
}

/// A cheap lower bound of a pair's distance when one exists that is much
/// cheaper than its witness: bounding circles for the quads, or the exact
/// distance where it is a formula (the ground, two balls).
#[inline]
fn cheap_distance_bound(
    model: &Model,
    pair: Pair,
    state: &SceneState,
    axes: &[Axes],
    radius: &[f64],
) -> Option<f64> {
    let centres = |p: &[f64], q: &[f64]| {
        let (dx, dy) = (q[0] - p[0], q[1] - p[1]);
        (dx * dx + dy * dy).sqrt()
    };
    Some(match pair {
        Pair::QuadBall { quad, ball } => {
            centres(state.quads[quad].as_slice(), state.balls[ball].as_slice())
                - radius[quad]
                - model.balls[ball].radius
        }
        Pair::BallBall { a, b } => {
            centres(state.balls[a].as_slice(), state.balls[b].as_slice())
                - (model.balls[a].radius + model.balls[b].radius)
        }
        Pair::QuadQuad { a, b } => {
            centres(state.quads[a].as_slice(), state.quads[b].as_slice()) - radius[a] - radius[b]
        }
        Pair::QuadGround { quad } => {
            // The lowest corner: y − w |sin θ| − h |cos θ|.
            let (p, x, (ex, _)) = (&model.quads[quad], &state.quads[quad], axes[quad]);
            x[1] - p.half_width * ex[1].abs() - p.half_height * ex[0].abs() - model.world.ground
        }
        Pair::BallGround { .. } => return None, // the witness is as cheap
    })
}

/// Per quad, the radius `ρ` of its rectangle's bounding circle.
pub(super) fn bounding_radii(model: &Model) -> Vec<f64> {
    model
        .quads
        .iter()
        .map(|q| (q.half_width * q.half_width + q.half_height * q.half_height).sqrt())
        .collect()
}

/// Per pair of `pairs`, the bound `A` on the relative acceleration of its
/// closest points (`∞`, no skipping, for odd parameters), with `radius`
/// the quads' [`bounding_radii`].
pub(super) fn pair_accels(model: &Model, pairs: &[Pair], radius: &[f64]) -> Vec<f64> {
    // Bounds of the module documentation: a quad's centre accelerates
    // by at most `s / m ≤ 2 T_max / m` relative to free fall, and any of
    // its points by at most `α_max ρ = (r T_max / I) ρ` more through the
    // rotation (the inputs are clamped to `[0, T_max]`).
    let lin: Vec<f64> = model
        .quads
        .iter()
        .map(|q| 2.0 * q.thrust_max.abs() / q.mass)
        .collect();
    let ang: Vec<f64> = model
        .quads
        .iter()
        .zip(radius)
        .map(|(q, r)| q.arm.abs() * q.thrust_max.abs() / q.inertia * r)
        .collect();
    let g = model.world.gravity.abs();
    pairs
        .iter()
        .map(|pair| {
            let a = match *pair {
                Pair::QuadBall { quad, .. } => lin[quad] + ang[quad],
                Pair::BallBall { .. } => 0.0,
                Pair::QuadQuad { a, b } => lin[a] + ang[a] + lin[b] + ang[b],
                Pair::QuadGround { quad } => lin[quad] + g + ang[quad],
                Pair::BallGround { .. } => g,
            };
            // Anything odd (non-finite or negative parameters): no skipping.
            if a >= 0.0 && a.is_finite() {
                a
            } else {
                f64::INFINITY
            }
        })
        .collect()
}

/// A slot per pair of `pairs`, with its acceleration bound of `accel`, no
/// time-of-impact bound yet, in the watch list and with blank caches.
pub(super) fn slots(pairs: &[Pair], accel: &[f64]) -> Vec<Slot> {
    pairs
        .iter()
        .zip(accel)
        .enumerate()
        .map(|(k, (&pair, &accel))| Slot {
            pair,
            accel,
            safe_until: f64::NEG_INFINITY,
            bound: Bound::default(),
            in_watch: true,
            watch_pos: k,
            cache: [Cache::BLANK; 2],
        })
        .collect()
}

impl Simulator<'_> {
    /// Starts pair `k`'s time-of-impact bound at time `t` from a distance
    /// (or a lower bound of it) `d` and closing speed `v` ([`SkipParams::start`]).
    pub(super) fn start_bound(&mut self, k: usize, t: f64, d: f64, v: f64) {
        let until = self.skip.start(&mut self.slots[k], t, d, v);
        self.set_safe_until(k, until);
    }

    /// Sets `safe_until` of pair `k`, keeping it in the watch list if the
    /// new bound does not reach `watch_until`.
    // `!(until >= ...)`: a NaN bound must count as expired.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    #[inline]
    pub(super) fn set_safe_until(&mut self, k: usize, until: f64) {
        let slot = &mut self.slots[k];
        slot.safe_until = until;
        if slot.in_watch {
            self.watch_t[slot.watch_pos] = until;
        } else if !(until >= self.watch_until) {
            slot.in_watch = true;
            let at = self.watch.partition_point(|&j| j < k);
            self.watch.insert(at, k);
            self.watch_t.insert(at, until);
            for (n, &j) in self.watch.iter().enumerate().skip(at) {
                self.slots[j].watch_pos = n;
            }
        }
    }

    /// Rebuilds the watch list for horizons up to `until`.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn rebuild_watch(&mut self, until: f64) {
        self.watch_until = until;
        self.watch.clear();
        self.watch_t.clear();
        for (k, slot) in self.slots.iter_mut().enumerate() {
            slot.in_watch = !(slot.safe_until >= until);
            if slot.in_watch {
                slot.watch_pos = self.watch.len();
                self.watch.push(k);
                self.watch_t.push(slot.safe_until);
            }
        }
    }

    /// Earliest witness crossing in `(0, h]` of the step `state → next`, and
    /// the index of its pair.
    // `!(until >= horizon)`: a NaN bound must count as expired.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    pub(super) fn earliest_crossing(&mut self, h: f64) -> Option<Crossing> {
        let (t0, t1) = (self.t, self.t + h);
        // A pair is skipped when its bound holds over the whole step (the
        // bound covers the dense output too: module documentation).
        let horizon = t1;
        if !(horizon <= self.watch_until) {
            // Pairs are watched for a few steps at a time.
            self.rebuild_watch(horizon + WATCH_STEPS * self.h_nominal);
        }
        let mut best: Option<Crossing> = None;
        let tol = self.settings.sim_event_distance_tol;
        let mut near = false;
        let (c0, c1) = (self.cur, self.cur ^ 1);
        let skip = self.skip;
        // The loop body only changes pair `k`'s bound, which keeps `k` in
        // the list: the list does not change under it (and `k` being in it,
        // its `safe_until` is set directly).
        for n in 0..self.watch.len() {
            if self.watch_t[n] >= horizon {
                continue;
            }
            let k = self.watch[n];
            let slot = &mut self.slots[k];
            let pair = slot.pair;
            if slot.cache[c0].w_id != self.state_id {
                // Not checked on the last step: first try to extend the
                // bound from a cheap lower bound of the distance now.
                // (A lower bound within the margin cannot extend it.)
                // (Not for a ball that was near a quad, within the quad's
                // bounding circle: there it cannot succeed.)
                let near = matches!(pair, Pair::QuadBall { quad, .. }
                    if slot.bound.d <= self.radius[quad]);
                let cheap = if near {
                    None
                } else {
                    cheap_distance_bound(self.model, pair, &self.state, &self.axes, &self.radius)
                };
                if let Some(d) = cheap.filter(|&d| d > skip.margin) {
                    let v = closing_speed(pair, &self.state, &self.radius);
                    slot.safe_until = skip.start(slot, t0, d, v);
                    self.watch_t[n] = slot.safe_until;
                    if slot.safe_until >= horizon {
                        continue;
                    }
                }
                let w0 = witness(self.model, &self.state, &self.axes, &self.radius, pair);
                slot.cache[c0] = Cache::new(w0, self.state_id);
                // Then from the exact distance (far tighter than the
                // bounding circles for a ball near its quad) and its rate.
                let v = exact_closing_speed(pair, &self.state, &self.radius, &w0);
                slot.safe_until = skip.start(slot, t0, w0.distance, v);
                self.watch_t[n] = slot.safe_until;
                if slot.safe_until >= horizon {
                    continue;
                }
            }
            let w1 = witness(self.model, &self.next, &self.next_axes, &self.radius, pair);
            slot.cache[c1] = Cache::new(w1, self.next_id);
            // The bound from the end of the step (undone if an event
            // shortens the step).
            let v = exact_closing_speed(pair, &self.next, &self.radius, &w1);
            slot.safe_until = skip.start(slot, t1, w1.distance, v);
            self.watch_t[n] = slot.safe_until;
            near |= w1.distance <= tol;
            let w0 = slot.cache[c0].w;
            if let Some(found) = self.crossing(k, w0, (w1, v), h) {
                if best.is_none_or(|b| found.t() < b.t()) {
                    best = Some(found);
                }
            }
        }
        self.near_next = near;
        best
    }
}
