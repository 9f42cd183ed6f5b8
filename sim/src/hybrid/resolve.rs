//! Contact resolution at a state: the reset of every touching pair that
//! approaches, one after the other, and what each reset makes stale.
//!
//! The isolated pair, and every pair within `sim_event_distance_tol`, is
//! reset if it approaches (`ḋ < 0`), in pair order, each on the state the
//! previous reset left, until no touching pair approaches (the module
//! overview's step 3); a ground or quad–quad contact is recorded and ends
//! the run. A reset moves no body: the pairs sharing a body with it keep
//! their cached distances but not their rates, and their time-of-impact
//! bounds are kept or restarted as the `broad_phase` documentation
//! derives ([`Simulator::forget`]).

use super::broad_phase::{closing_speed, exact_closing_speed};
use super::simulator::Simulator;
use super::witness::{bodies, witness, Cache, WitnessValue};
use super::{Body, Controller, Event, EventKind, EventState, Termination};
use crate::geometry::{self, Pair};
use crate::reset::{ball_ball_reset, quad_ball_reset};
use smallvec::{smallvec, SmallVec};

impl Simulator<'_> {
    /// Applies every reset due at the current state: the isolated pair
    /// `forced` (an index into `pairs`) if it approaches, and every pair within the distance tolerance
    /// that approaches, until none is left.
    pub(super) fn resolve_contacts(
        &mut self,
        forced: Option<usize>,
        controller: &mut dyn Controller,
    ) -> Result<(), Termination> {
        let tol = self.settings.sim_event_distance_tol;
        let mut forced = forced.unwrap_or(usize::MAX);
        loop {
            let mut applied = false;
            let c0 = self.cur;
            for k in 0..self.slots.len() {
                let slot = &self.slots[k];
                let cache = &slot.cache[c0];
                if k != forced
                    && (slot.safe_until >= self.t
                        || (cache.d_id == self.state_id && cache.w.distance > tol))
                {
                    // Provably, or known to be, farther than the tolerance: not due.
                    continue;
                }
                let pair = slot.pair;
                let w = if cache.w_id == self.state_id {
                    cache.w
                } else {
                    let w = witness(self.model, &self.state, &self.axes, &self.radius, pair);
                    self.slots[k].cache[c0] = Cache::new(w, self.state_id);
                    let v = exact_closing_speed(pair, &self.state, &self.radius, &w);
                    self.start_bound(k, self.t, w.distance, v);
                    w
                };
                let due = (w.distance <= tol || forced == k) && w.rate < 0.0;
                if !due {
                    continue;
                }
                if forced == k {
                    forced = usize::MAX;
                }
                if self.log.events.len() >= self.settings.sim_max_events {
                    return Err(Termination::TooManyEvents);
                }
                let event = self.apply(pair, &w);
                self.forget(pair);
                controller.on_event(&event);
                let kind = event.kind;
                self.log.events.push(event);
                match kind {
                    EventKind::Ground => return Err(Termination::Ground),
                    EventKind::QuadQuad => return Err(Termination::QuadQuad),
                    _ => applied = true,
                }
            }
            if !applied {
                return Ok(());
            }
        }
    }

    /// Drops what the reset of `pair` made stale: the witnesses (but not
    /// their distances: a reset moves no body) and bounds of every pair
    /// sharing one of its bodies. A bound started at `t_b` from `(d, V)`
    /// is, from the reset at `t` on, the bound from `(d − V e − A e²/2,
    /// V + A e)` (`e = t − t_b`); it is kept when the new closing speed is
    /// within `V + A e`, restarted from that distance otherwise.
    #[inline(never)]
    fn forget(&mut self, pair: Pair) {
        let nq = self.model.quads.len();
        let index = |b: Body| match b {
            Body::Quad(i) => i,
            Body::Ball(j) => nq + j,
        };
        let (x, y) = bodies(pair);
        let (x, y) = (x.map(index), y.map(index));
        for body in [x, y].into_iter().flatten() {
            for n in 0..self.pairs_of[body].len() {
                let k = self.pairs_of[body][n];
                // The pair of both bodies (the reset one) is in both lists:
                // handled with the first.
                let slot = &mut self.slots[k];
                if Some(body) == y && x.is_some() && slot.pair == pair {
                    continue;
                }
                slot.cache[self.cur].w_id = 0;
                // The bound held up to now (the reset is now): restart it
                // from the distance it guarantees now, with the new
                // velocities.
                let (t, b) = (self.t, slot.bound);
                let e = t - b.t;
                if slot.safe_until >= t && e >= 0.0 {
                    let v = closing_speed(slot.pair, &self.state, &self.radius);
                    if v <= b.v + slot.accel * e {
                        // From now on the old bound allows a closing speed
                        // of `b.v + A e` at least, so it still holds.
                        continue;
                    }
                    let d = b.d - e * (b.v + 0.5 * slot.accel * e);
                    self.start_bound(k, t, d, v);
                } else {
                    self.set_safe_until(k, f64::NEG_INFINITY);
                }
            }
        }
    }

    #[inline(never)]
    fn apply(&mut self, pair: Pair, w: &WitnessValue) -> Event {
        let m = self.model;
        let t = self.t;
        type States = SmallVec<[EventState; 2]>;
        let event = |kind, bodies: SmallVec<[Body; 2]>, pre: States, post: States| Event {
            t,
            kind,
            bodies,
            pre,
            post,
            distance: w.distance,
        };
        let v = |s: &[f64]| EventState::from_slice(s);
        match pair {
            Pair::QuadBall { quad, ball } => {
                let (xq, xb) = (self.state.quads[quad], self.state.balls[ball]);
                // The contact the witness saw (same function, same axes).
                let c = geometry::quad_ball_with_axes(
                    &m.quads[quad],
                    &xq,
                    &self.axes[quad],
                    &m.balls[ball],
                    &xb,
                );
                let (q1, b1) = quad_ball_reset(
                    &m.quads[quad],
                    &m.balls[ball],
                    &xq,
                    &xb,
                    &c.normal,
                    &c.point,
                );
                self.state.quads[quad] = q1;
                self.state.balls[ball] = b1;
                event(
                    EventKind::QuadBall,
                    smallvec![Body::Quad(quad), Body::Ball(ball)],
                    smallvec![v(xq.as_slice()), v(xb.as_slice())],
                    smallvec![v(q1.as_slice()), v(b1.as_slice())],
                )
            }
            Pair::BallBall { a, b } => {
                let (xa, xb) = (self.state.balls[a], self.state.balls[b]);
                let c = geometry::ball_ball(&m.balls[a], &xa, &m.balls[b], &xb);
                let (a1, b1) = ball_ball_reset(&m.balls[a], &xa, &m.balls[b], &xb, &c.normal);
                self.state.balls[a] = a1;
                self.state.balls[b] = b1;
                event(
                    EventKind::BallBall,
                    smallvec![Body::Ball(a), Body::Ball(b)],
                    smallvec![v(xa.as_slice()), v(xb.as_slice())],
                    smallvec![v(a1.as_slice()), v(b1.as_slice())],
                )
            }
            Pair::QuadQuad { a, b } => {
                let s: States = smallvec![
                    v(self.state.quads[a].as_slice()),
                    v(self.state.quads[b].as_slice()),
                ];
                event(
                    EventKind::QuadQuad,
                    smallvec![Body::Quad(a), Body::Quad(b)],
                    s.clone(),
                    s,
                )
            }
            Pair::QuadGround { quad } => {
                let s: States = smallvec![v(self.state.quads[quad].as_slice())];
                event(EventKind::Ground, smallvec![Body::Quad(quad)], s.clone(), s)
            }
            Pair::BallGround { ball } => {
                let s: States = smallvec![v(self.state.balls[ball].as_slice())];
                event(EventKind::Ground, smallvec![Body::Ball(ball)], s.clone(), s)
            }
        }
    }
}
