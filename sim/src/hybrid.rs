//! The hybrid integrator: continuous flight, witness functions, impact resets.
//!
//! Inputs are held over each control period (`1 / control_rate`), one
//! step at 200 Hz by default (`sim_substeps` divides the period, and so
//! does a period longer than `sim_max_step`, 5 ms, into steps of at most
//! that); over a step a quad flies
//! with its attitude exact and its centre by three-point Gauss–Legendre
//! quadrature ([`crate::flight`], order 6: more accurate at one 5 ms step
//! than classical RK4 at two), and a ball exactly (ballistic flight is a
//! polynomial in time). The flight over any part of a step is the dense
//! output. Every witness function (see [`crate::geometry`]) is watched on
//! every step:
//!
//! 1. a sign change `d > 0 → d ≤ 0` between the ends of a step, or a dip
//!    below zero of the cubic Hermite model of `d(t)` built from the values
//!    and rates `ḋ` (the normal relative velocity) at both ends — this
//!    catches fast balls that would cross the 5 cm quad inside one step
//!    and grazing contacts;
//! 2. the bracket is refined by the Illinois method on the dense output
//!    (the two bodies' flights to the trial time: a closed form of the
//!    step's start, not a re-integration from the bracket's ends), to
//!    `sim_event_time_tol` in time or `sim_event_distance_tol` in distance;
//! 3. the state is advanced to the earliest event by a step of that
//!    length (the same function, so the event's state is the root finder's
//!    last point), every pair that touches there
//!    (`d ≤ sim_event_distance_tol`) while approaching (`ḋ < 0`) is reset,
//!    and the step goes on from there. Simultaneous events are all applied, one after the other in
//!    pair order, each with the reset of physics.md on the state the previous
//!    one left, until no touching pair approaches: every event is then an
//!    exact two-body impact (momenta, and energy for `e = 1`, conserved per
//!    event). The outcome of truly simultaneous impacts on one body depends
//!    on that order, as with any sequential-impulse scheme.
//!
//! # Cost
//!
//! The work per step is kept small without changing what is computed:
//!
//! * witness values at the end of a step are those at the start of the
//!   next (no body moves in between, and inputs do not enter witnesses);
//!   they are invalidated when a step is cut short by an event, and a reset
//!   invalidates the rates (not the distances: it moves no body) of the pairs
//!   sharing a body with it;
//! * each quad's body axes (`cos θ`, `sin θ`) are carried with its state, and
//!   the flight takes the sines and cosines of its node and end angles from
//!   them by angle addition ([`crate::flight`]); the axes are recomputed from
//!   `θ` by libm every few control periods so that rounding cannot drift
//!   (the witnesses cached at that state are then dropped, so that every
//!   pair sees the same axes);
//! * the pairs whose time-of-impact bound (below) ends within a few steps
//!   are kept in a watch list, with copies of their bounds, so a step
//!   scans only those.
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
//! # Tunnelling and the first contact
//!
//! A pair's distance at the ends of a step says little about what happens
//! in between: a ball fast enough to cross the quad inside a step (30 m/s
//! crosses the 15 cm of quad and ball in one 5 ms step), one clipping a
//! corner, a quad spinning at hundreds of rad/s over the ground, a ball
//! that leaves its quad and is hit again within the step. The cubic
//! Hermite model of `d(t)` sees a dip only where `d` is smooth (a central
//! pass makes it V-shaped). So every examined pair's step is searched with
//! the same bounds, evaluated at probes (witnesses of the dense output):
//! from a probe, `d` provably stays positive forwards for the bound's time
//! from `(d − margin, V)`, and backwards for the time from
//! `(d − margin, V_back)`, `V_back` the closing speed with the witness's
//! rate reversed (within the margin, from `(max(d, 0), V)`: a pair just
//! reset and opening, a root seen from after it, or one about to touch).
//! Between two probes whose spans cover the interval it is clear;
//! otherwise it is halved at a new probe, earliest half first, down to
//! `sim_event_time_tol`. The first probe with `d ≤ 0` after one with
//! `d > 0` brackets the contact for the root finder (with both touching,
//! the part between is the contact already being resolved). The root found
//! is then checked to be the first: the part before it is searched again.
//! A search that runs out of its 64 probes cuts the step where it got to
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
//! ([`Termination::Resting`]) rather than letting it sink.
//!
//! Inside a step a quad–ball pair has a second, sharper bound, used where
//! the first falls short. In the quad's body frame the ball's centre is
//! `z = R(θ)ᵀ r` (`r` from the quad's centre to the ball's), and the
//! distance is `φ(z) − r_b` with `φ` the signed distance to the fixed
//! rectangle: a convex function, so `φ(z(s')) ≥ φ(z(s)) + ∇φ·(z(s') −
//! z(s))`, where `∇φ·ż` is the witness's rate `ḋ` (the normal velocity of
//! the contact point). With `z̈ = Rᵀ (r̈ − 2 θ̇ J ṙ − θ̈ J r − θ̇² r)` and
//! `|z̈| ≤ Z` over the step, the distance from a probe is at least
//! `d + ḋ τ − Z τ²/2` forwards (and `d − ḋ τ − Z τ²/2` backwards): the
//! bound of above with `V = −ḋ` and `A = Z`. Over a step the input is held
//! and known, so `|r̈| = σ` (the ball falls freely, the quad's thrust is
//! `σ` along its axis), `|θ̈| = |α|`, `|θ̇|` is largest at an end of the
//! step and `|r|`, `|ṙ|` grow from their start values by at most what
//! `σ` allows: `Z = σ + 2 |θ̇| |ṙ| + (|α| + θ̇²) |r|`
//! ([`Simulator::curvature`]). Near a contact `|r|` is a few cm and `Z`
//! is of the order of `σ`, where the first-order bound adds `2 |θ̇| ρ` to
//! the closing speed and the worst-case rotation `r T_max ρ / I` to `A`:
//! for a slow contact on a turning quad (a ball meeting it at cm/s, the
//! quad turning at 1 rad/s or more) the search then needs a handful of
//! probes rather than running out of them.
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
//!
//! A ground contact or a quad–quad contact ends the run as a failure
//! ([`SimStatus::Terminated`]); the run otherwise reaches its end
//! ([`SimStatus::ReachedEnd`]), as Drake's `SimulatorStatus` reports.

use crate::dynamics::{ball_derivative, ball_flight};
use crate::flight::{held_input_flight, Thrust};
use crate::geometry::{self, quad_axes, Axes, Pair};
use crate::model::Model;
use crate::reset::{ball_ball_reset, quad_ball_reset};
use crate::state::{BallState, QuadInput, QuadState, SceneState};
use serde::{Deserialize, Serialize};
use smallvec::{smallvec, SmallVec};
use std::fmt;

/// Integrator settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimSettings {
    /// Integration steps per control period at least (default 1: one
    /// order-6 flight, [`crate::flight`], per period).
    pub sim_substeps: usize,
    /// Longest integration step, s (default 0.005, the period at 200 Hz): a
    /// longer control period is split into as many equal steps as this
    /// needs, so the flight's accuracy does not depend on the control rate
    /// (as Drake's `set_maximum_step_size`).
    pub sim_max_step: f64,
    /// Event isolation tolerance in time, s (default 1e-9).
    pub sim_event_time_tol: f64,
    /// Event isolation tolerance in distance, m (default 1e-9).
    pub sim_event_distance_tol: f64,
    /// Events allowed in one run before it is stopped as Zeno-like (default 10000).
    pub sim_max_events: usize,
    /// Conservative time-of-impact skipping (default true): a pair whose
    /// distance cannot reach zero before a proven time bound is neither
    /// evaluated nor checked until then (see the module documentation).
    /// It changes no result, only the work done; `false` evaluates every
    /// witness on every step.
    pub sim_broad_phase: bool,
}

impl Default for SimSettings {
    fn default() -> Self {
        Self {
            sim_substeps: 1,
            sim_max_step: 0.005,
            sim_event_time_tol: 1e-9,
            sim_event_distance_tol: 1e-9,
            sim_max_events: 10_000,
            sim_broad_phase: true,
        }
    }
}

/// Errors of the simulator's set-up (a run that happens returns a status).
#[derive(Debug, thiserror::Error, PartialEq)]
#[non_exhaustive]
pub enum SimError {
    /// A setting is out of its range.
    #[error("invalid setting {name} = {value}: expected {expected}")]
    InvalidSetting {
        /// Setting name.
        name: &'static str,
        /// Its value.
        value: String,
        /// What was expected.
        expected: &'static str,
    },
    /// The state does not match the model.
    #[error(
        "state has {quads} quads and {balls} balls, the model {model_quads} and {model_balls}"
    )]
    Dimension {
        /// Quads in the state.
        quads: usize,
        /// Balls in the state.
        balls: usize,
        /// Quads in the model.
        model_quads: usize,
        /// Balls in the model.
        model_balls: usize,
    },
}

impl SimSettings {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |name, value: String, expected| {
            Err(SimError::InvalidSetting {
                name,
                value,
                expected,
            })
        };
        if self.sim_substeps == 0 || self.sim_substeps > 10_000 {
            return bad("sim_substeps", self.sim_substeps.to_string(), "1 to 10000");
        }
        if !(self.sim_max_step >= 1e-6 && self.sim_max_step <= 1.0) {
            return bad(
                "sim_max_step",
                self.sim_max_step.to_string(),
                "in [1e-6, 1] s",
            );
        }
        if !(self.sim_event_time_tol > 0.0 && self.sim_event_time_tol < 1e-3) {
            return bad(
                "sim_event_time_tol",
                self.sim_event_time_tol.to_string(),
                "in (0, 1e-3) s",
            );
        }
        if !(self.sim_event_distance_tol > 0.0 && self.sim_event_distance_tol < 1e-3) {
            return bad(
                "sim_event_distance_tol",
                self.sim_event_distance_tol.to_string(),
                "in (0, 1e-3) m",
            );
        }
        Ok(())
    }
}

/// What kind of contact an event is (the plan format's `kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EventKind {
    /// Quad–ball impact (reset applied).
    #[serde(rename = "quad-ball")]
    QuadBall,
    /// Ball–ball impact (reset applied).
    #[serde(rename = "ball-ball")]
    BallBall,
    /// Two quads touched: the run fails.
    #[serde(rename = "quad-quad")]
    QuadQuad,
    /// A body touched the ground: the run fails.
    #[serde(rename = "ground")]
    Ground,
}

impl EventKind {
    /// The plan format's name of the kind.
    pub fn as_str(self) -> &'static str {
        match self {
            EventKind::QuadBall => "quad-ball",
            EventKind::BallBall => "ball-ball",
            EventKind::QuadQuad => "quad-quad",
            EventKind::Ground => "ground",
        }
    }
}

/// A body of the scene.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Body {
    /// Quad by index.
    Quad(usize),
    /// Ball by index.
    Ball(usize),
}

impl fmt::Display for Body {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Body::Quad(i) => write!(f, "quad:{i}"),
            Body::Ball(j) => write!(f, "ball:{j}"),
        }
    }
}

impl Serialize for Body {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// A body's state in an [`Event`]: 6 numbers for a quad, 4 for a ball,
/// stored inline (an event allocates nothing).
pub type EventState = SmallVec<[f64; 6]>;

/// One discrete event of a run.
///
/// Its lists hold one or two entries and are stored inline; they read as
/// slices and serialize as arrays.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Event {
    /// Time of the event, s.
    pub t: f64,
    /// Its kind.
    pub kind: EventKind,
    /// The bodies involved (one for a ground contact).
    pub bodies: SmallVec<[Body; 2]>,
    /// State of each body before the event.
    pub pre: SmallVec<[EventState; 2]>,
    /// State of each body after it (equal to `pre` when the run ends).
    pub post: SmallVec<[EventState; 2]>,
    /// Signed distance at the event, m.
    pub distance: f64,
}

/// Why a run ended before its final time.
#[derive(Debug, Clone, PartialEq)]
pub enum Termination {
    /// A body touched the ground (the event is the last of the log).
    Ground,
    /// Two quads touched.
    QuadQuad,
    /// The controller returned a non-finite input.
    NonFiniteInput {
        /// The quad.
        quad: usize,
    },
    /// More events than `sim_max_events`.
    TooManyEvents,
    /// A ball came to rest on a quad: touching it, it sinks into it
    /// without ever getting apart (the end of a Zeno cascade of impacts
    /// with `e < 1`), which an impact model cannot carry on from.
    Resting {
        /// The quad.
        quad: usize,
        /// The ball.
        ball: usize,
    },
}

impl fmt::Display for Termination {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Termination::Ground => write!(f, "a body touched the ground"),
            Termination::QuadQuad => write!(f, "two quads touched"),
            Termination::NonFiniteInput { quad } => {
                write!(
                    f,
                    "the controller returned a non-finite input for quad {quad}"
                )
            }
            Termination::TooManyEvents => write!(f, "too many events (Zeno-like behaviour)"),
            Termination::Resting { quad, ball } => write!(
                f,
                "ball {ball} came to rest on quad {quad} (the end of a Zeno cascade of impacts; \
                 resting contact is beyond the impact model)"
            ),
        }
    }
}

/// How a call to [`Simulator::advance_to`] ended.
#[derive(Debug, Clone, PartialEq)]
pub enum SimStatus {
    /// The requested final time was reached.
    ReachedEnd,
    /// The run ended early.
    Terminated {
        /// Time at which it ended, s.
        t: f64,
        /// Why.
        reason: Termination,
    },
}

/// A feedback law: time and full state in, one input per quad out.
pub trait Controller {
    /// Writes the inputs to hold from time `t` on (one per quad).
    fn control(&mut self, t: f64, state: &SceneState, inputs: &mut [QuadInput]);
    /// Told of every event (impacts included) as it is applied.
    fn on_event(&mut self, _event: &Event) {}
}

/// Open-loop hover: every quad holds `m_q g / 2` on each rotor.
#[derive(Debug, Clone)]
pub struct Hover {
    thrusts: Vec<f64>,
}

impl Hover {
    /// Hover thrusts for the model's quads.
    pub fn new(model: &Model) -> Self {
        Self {
            thrusts: model
                .quads
                .iter()
                .map(|q| q.hover_thrust(&model.world))
                .collect(),
        }
    }
}

impl Controller for Hover {
    fn control(&mut self, _t: f64, _state: &SceneState, inputs: &mut [QuadInput]) {
        for (u, h) in inputs.iter_mut().zip(&self.thrusts) {
            *u = QuadInput::new(*h, *h);
        }
    }
}

/// The record of a run: samples at the control rate and the events.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimLog {
    /// Sample times, s.
    pub t: Vec<f64>,
    /// Per quad, its state at each sample.
    pub quads: Vec<Vec<QuadState>>,
    /// Per quad, the input held from each sample on.
    pub inputs: Vec<Vec<QuadInput>>,
    /// Per ball, its state at each sample.
    pub balls: Vec<Vec<BallState>>,
    /// Every event, in time order.
    pub events: Vec<Event>,
}

impl SimLog {
    /// Empties the record, keeping its per-body lists and their capacity.
    pub fn clear(&mut self) {
        self.t.clear();
        self.quads.iter_mut().for_each(Vec::clear);
        self.inputs.iter_mut().for_each(Vec::clear);
        self.balls.iter_mut().for_each(Vec::clear);
        self.events.clear();
    }
}

/// A witness's value and rate (the contact itself is recomputed, from the
/// same axes, only when a reset needs it).
#[derive(Debug, Clone, Copy)]
struct WitnessValue {
    distance: f64,
    rate: f64,
}

/// A witness cached at a state: `w` is valid when `w_id` is the state's
/// identity, its distance alone (which resets, moving no body, keep) when
/// `d_id` is.
#[derive(Debug, Clone, Copy)]
struct Cache {
    w: WitnessValue,
    w_id: u64,
    d_id: u64,
}

impl Cache {
    const BLANK: Cache = Cache {
        w: WitnessValue {
            distance: f64::INFINITY,
            rate: 0.0,
        },
        w_id: 0,
        d_id: 0,
    };

    /// `w`, valid at the state `id`.
    #[inline]
    fn new(w: WitnessValue, id: u64) -> Self {
        Cache {
            w,
            w_id: id,
            d_id: id,
        }
    }
}

/// Everything kept per pair of bodies (quad–ball pairs, then ball–ball,
/// quad–quad, quad–ground, ball–ground).
#[derive(Debug, Clone, Copy)]
struct Slot {
    pair: Pair,
    /// The bound `A` on the relative acceleration of the pair's closest
    /// points (module documentation, "Time-of-impact skipping").
    accel: f64,
    /// A time up to which the pair's distance provably stays above
    /// `margin` (`-∞` when unknown), and what that bound started from.
    safe_until: f64,
    bound: Bound,
    /// In the simulator's watch list, at `watch_pos`.
    in_watch: bool,
    watch_pos: usize,
    /// The witness at `state` (`cache[cur]`) and at `next` (`cache[cur ^ 1]`).
    cache: [Cache; 2],
}

/// The constants of the time-of-impact bounds.
#[derive(Debug, Clone, Copy)]
struct SkipParams {
    /// `sim_event_distance_tol + SKIP_MARGIN`.
    margin: f64,
    /// The nominal step, s.
    h: f64,
    /// `sim_broad_phase`.
    enabled: bool,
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
fn time_to_cover(room: f64, v: f64, a: f64) -> f64 {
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

/// Crossings in a row that move time by at most `1e-3 sim_event_time_tol`
/// and make no event before a run is stopped as Zeno-like.
const MAX_STALLS: u32 = 1000;

/// A distance above `POSITIVE · sim_event_distance_tol` is apart for the
/// contact search: `isolate` takes a point within that band for a root.
const POSITIVE: f64 = 1e-3;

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
enum Crossing {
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
    fn t(&self) -> f64 {
        match *self {
            Crossing::Contact { t, .. } | Crossing::Cut(t) => t,
            Crossing::Resting { .. } => 0.0,
        }
    }
}

/// Margin of the time-of-impact bound above `sim_event_distance_tol`, m: it
/// absorbs the rounding of the states and of the bound itself.
const SKIP_MARGIN: f64 = 1e-6;

/// Nominal steps past a step's horizon for which the watch list of
/// the time-of-impact skipping is built.
const WATCH_STEPS: f64 = 16.0;

/// The hybrid simulator of a scene.
pub struct Simulator<'m> {
    model: &'m Model,
    settings: SimSettings,
    control_rate: f64,
    period: f64,
    t: f64,
    samples: u64,
    state: SceneState,
    inputs: Vec<QuadInput>,
    /// Per pair (in the order of [`Slot`]'s doc), its witness caches and
    /// time-of-impact bound.
    slots: Vec<Slot>,
    /// Which of each slot's two caches is at `state` (the other is at `next`).
    cur: usize,
    /// Per quad, the radius of its rectangle's bounding circle.
    radius: Vec<f64>,
    /// The constants of the time-of-impact bounds.
    skip: SkipParams,
    /// The nominal step, s.
    h_nominal: f64,
    // Caches and scratch (allocated once).
    /// Body axes of each quad at `state` / `next` / `interp`.
    axes: Vec<Axes>,
    next_axes: Vec<Axes>,
    interp_axes: Vec<Axes>,
    next: SceneState,
    /// Per quad, the held input as `(s / m, r (u1 − u2) / I)`.
    thrust: Vec<Thrust>,
    /// Control periods left before the axes are recomputed from `θ` by libm
    /// (they are otherwise carried along by angle addition).
    anchor_in: u32,
    /// Identities of the states `state` and `next` (every new state gets
    /// a new one from `last_id`), which the witness caches are stamped with.
    state_id: u64,
    next_id: u64,
    last_id: u64,
    /// The pairs that may be due before `watch_until`, in index order:
    /// every pair whose `safe_until` is not `>= watch_until` is in it
    /// (its slot's `in_watch` marks it), so the others need no look on a
    /// step whose horizon is within `watch_until`.
    watch: Vec<usize>,
    /// The `safe_until` of each pair of `watch`, in the same order (a copy
    /// that the step's scan reads without touching the slots).
    watch_t: Vec<f64>,
    watch_until: f64,
    /// False when no pair can be due at `state` (every pair is either
    /// proven apart or its cached distance exceeds the tolerance).
    near: bool,
    /// The same for `next`, from the last step's checks.
    near_next: bool,
    /// Per body (quads, then balls), the indices of the pairs it is in.
    pairs_of: Vec<Vec<usize>>,
    interp: SceneState,
    log: SimLog,
}

impl<'m> Simulator<'m> {
    /// A simulator starting at `t = 0` from `start`, with control period `1 / control_rate`.
    pub fn new(
        model: &'m Model,
        start: SceneState,
        control_rate: f64,
        settings: SimSettings,
    ) -> Result<Self, SimError> {
        settings.validate()?;
        if !(control_rate.is_finite() && control_rate > 0.0) {
            return Err(SimError::InvalidSetting {
                name: "control_rate",
                value: control_rate.to_string(),
                expected: "a finite rate > 0 Hz",
            });
        }
        if start.quads.len() != model.quads.len() || start.balls.len() != model.balls.len() {
            return Err(SimError::Dimension {
                quads: start.quads.len(),
                balls: start.balls.len(),
                model_quads: model.quads.len(),
                model_balls: model.balls.len(),
            });
        }
        let nq = model.quads.len();
        let nb = model.balls.len();
        let mut pairs = Vec::new();
        for quad in 0..nq {
            for ball in 0..nb {
                pairs.push(Pair::QuadBall { quad, ball });
            }
        }
        for a in 0..nb {
            for b in a + 1..nb {
                pairs.push(Pair::BallBall { a, b });
            }
        }
        for a in 0..nq {
            for b in a + 1..nq {
                pairs.push(Pair::QuadQuad { a, b });
            }
        }
        pairs.extend((0..nq).map(|quad| Pair::QuadGround { quad }));
        pairs.extend((0..nb).map(|ball| Pair::BallGround { ball }));
        let radius: Vec<f64> = model
            .quads
            .iter()
            .map(|q| (q.half_width * q.half_width + q.half_height * q.half_height).sqrt())
            .collect();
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
            .zip(&radius)
            .map(|(q, r)| q.arm.abs() * q.thrust_max.abs() / q.inertia * r)
            .collect();
        let g = model.world.gravity.abs();
        let accel: Vec<f64> = pairs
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
            .collect();
        let np = pairs.len();
        let mut pairs_of = vec![Vec::new(); nq + nb];
        let body_index = |b: Body| match b {
            Body::Quad(i) => i,
            Body::Ball(j) => nq + j,
        };
        for (k, pair) in pairs.iter().enumerate() {
            let (a, b) = bodies(*pair);
            for body in [a, b].into_iter().flatten() {
                pairs_of[body_index(body)].push(k);
            }
        }
        let log = SimLog {
            quads: vec![Vec::new(); nq],
            inputs: vec![Vec::new(); nq],
            balls: vec![Vec::new(); nb],
            ..SimLog::default()
        };
        let axes: Vec<Axes> = start.quads.iter().map(|x| quad_axes(x[2])).collect();
        // Equal steps, at least `sim_substeps` and none over `sim_max_step`
        // (a period within rounding of a multiple of it is that multiple).
        let period = 1.0 / control_rate;
        let steps = (period / settings.sim_max_step * (1.0 - 1e-12))
            .ceil()
            .max(settings.sim_substeps as f64);
        let h_nominal = period / steps;
        let slots = pairs
            .iter()
            .zip(&accel)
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
            .collect();
        Ok(Self {
            model,
            skip: SkipParams {
                margin: settings.sim_event_distance_tol + SKIP_MARGIN,
                h: h_nominal,
                enabled: settings.sim_broad_phase,
            },
            h_nominal,
            settings,
            control_rate,
            period: 1.0 / control_rate,
            t: 0.0,
            samples: 0,
            next: start.clone(),
            interp: start.clone(),
            state: start,
            inputs: vec![QuadInput::zeros(); nq],
            slots,
            cur: 0,
            radius,
            next_axes: axes.clone(),
            interp_axes: axes.clone(),
            axes,
            thrust: vec![Thrust::default(); nq],
            anchor_in: 0,
            state_id: 1,
            next_id: 1,
            last_id: 1,
            watch: (0..np).collect(),
            watch_t: vec![f64::NEG_INFINITY; np],
            watch_until: f64::NEG_INFINITY,
            near: true,
            near_next: true,
            pairs_of,
            log,
        })
    }

    /// Starts a new run from `start` at `t = 0`, with the same model,
    /// control rate and settings, as a new simulator would; the log is
    /// cleared but keeps its memory. Repeated runs (Monte Carlo studies,
    /// re-plans, benchmarks) then write their samples into memory already
    /// mapped instead of asking the allocator, and the OS, for it again.
    /// On an error the simulator is left as it was.
    pub fn restart(&mut self, start: SceneState) -> Result<(), SimError> {
        let mut fresh =
            Simulator::new(self.model, start, self.control_rate, self.settings.clone())?;
        std::mem::swap(&mut fresh.log, &mut self.log);
        fresh.log.clear();
        *self = fresh;
        Ok(())
    }

    /// Current time, s.
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Current state.
    pub fn state(&self) -> &SceneState {
        &self.state
    }

    /// The record so far.
    pub fn log(&self) -> &SimLog {
        &self.log
    }

    /// Consumes the simulator, returning its record.
    pub fn into_log(self) -> SimLog {
        self.log
    }

    /// Runs until `t_end`, sampling the controller at the control rate, and
    /// records a final sample at the time the run stops.
    pub fn advance_to(&mut self, t_end: f64, controller: &mut dyn Controller) -> SimStatus {
        let eps = 1e-12 * self.period.max(1.0);
        self.reserve_samples(t_end);
        loop {
            if let Err(reason) = self.sample(controller) {
                return SimStatus::Terminated { t: self.t, reason };
            }
            if self.t >= t_end - eps {
                return SimStatus::ReachedEnd;
            }
            self.samples += 1;
            let mut target = (self.samples as f64 * self.period).min(t_end);
            if target - t_end > -eps {
                target = t_end;
            }
            if let Err(reason) = self.integrate_to(target, controller) {
                let t = self.t;
                // A final sample where the run stopped, unless it stopped
                // right at the sample just recorded.
                if self.log.t.last().is_none_or(|&last| t > last) {
                    self.record_sample();
                }
                return SimStatus::Terminated { t, reason };
            }
        }
    }

    /// Reserves the log for the samples of a run to `t_end`.
    fn reserve_samples(&mut self, t_end: f64) {
        let expected = ((t_end - self.t) / self.period).ceil();
        if !(expected.is_finite() && expected > 0.0) {
            return;
        }
        // Capped: a huge `t_end` must not allocate up front.
        let n = (expected as usize).min(1 << 20) + 2;
        self.log.t.reserve(n);
        for v in &mut self.log.quads {
            v.reserve(n);
        }
        for v in &mut self.log.inputs {
            v.reserve(n);
        }
        for v in &mut self.log.balls {
            v.reserve(n);
        }
    }

    fn sample(&mut self, controller: &mut dyn Controller) -> Result<(), Termination> {
        controller.control(self.t, &self.state, &mut self.inputs);
        for (i, (u, q)) in self.inputs.iter_mut().zip(&self.model.quads).enumerate() {
            if !(u[0].is_finite() && u[1].is_finite()) {
                return Err(Termination::NonFiniteInput { quad: i });
            }
            u[0] = u[0].clamp(0.0, q.thrust_max);
            u[1] = u[1].clamp(0.0, q.thrust_max);
            self.thrust[i] = Thrust {
                sigma: (u[0] + u[1]) / q.mass,
                alpha: q.arm * (u[0] - u[1]) / q.inertia,
            };
        }
        if self.anchor_in == 0 {
            for (a, x) in self.axes.iter_mut().zip(&self.state.quads) {
                *a = quad_axes(x[2]);
            }
            // The witnesses cached at this state saw the carried axes,
            // which may differ from these in the last bit: they are of
            // another state now (every pair then sees the same axes,
            // whether it was skipped or not).
            self.last_id += 1;
            self.state_id = self.last_id;
            self.anchor_in = ANCHOR_PERIODS;
        }
        self.anchor_in -= 1;
        self.record_sample();
        Ok(())
    }

    fn record_sample(&mut self) {
        let log = &mut self.log;
        // A run resumed by another `advance_to` samples again at the time it
        // stopped: the state is the same, only the input may change.
        if log.t.last() == Some(&self.t) {
            for (l, u) in log.inputs.iter_mut().zip(&self.inputs) {
                if let Some(last) = l.last_mut() {
                    *last = *u;
                }
            }
            return;
        }
        push(&mut log.t, self.t);
        let quads = log.quads.iter_mut().zip(log.inputs.iter_mut());
        for ((lx, lu), (x, u)) in quads.zip(self.state.quads.iter().zip(&self.inputs)) {
            push(lx, *x);
            push(lu, *u);
        }
        for (l, x) in log.balls.iter_mut().zip(&self.state.balls) {
            push(l, *x);
        }
    }

    fn integrate_to(
        &mut self,
        target: f64,
        controller: &mut dyn Controller,
    ) -> Result<(), Termination> {
        let h_nominal = self.h_nominal;
        let min_step = 1e-3 * self.settings.sim_event_time_tol;
        if self.near {
            self.resolve_contacts(None, controller)?;
        }
        let mut stalls = 0;
        while target - self.t > min_step {
            let h = h_nominal.min(target - self.t);
            self.step_into_next(h);
            match self.earliest_crossing(h) {
                None => {
                    self.accept_next();
                    // The witnesses at `next` are those of the new state.
                    self.cur ^= 1;
                    self.near = self.near_next;
                    self.t += h;
                    if target - self.t <= min_step {
                        self.t = target;
                    }
                }
                Some(found) => {
                    let (s, pair) = match found {
                        Crossing::Contact { t, pair } => (t, Some(pair)),
                        Crossing::Cut(t) => (t, None),
                        // The run ends where the ball still touched its quad.
                        Crossing::Resting { quad, ball } => {
                            return Err(Termination::Resting { quad, ball })
                        }
                    };
                    let stepped = self.next_id;
                    self.step_into_next(s);
                    self.accept_next();
                    // The cached witnesses are of other states; so are
                    // the bounds just set from them (`earliest_crossing`),
                    // the others still hold along the trajectory.
                    let at_next = self.cur ^ 1;
                    for k in 0..self.slots.len() {
                        if self.slots[k].cache[at_next].w_id == stepped {
                            self.set_safe_until(k, f64::NEG_INFINITY);
                        }
                    }
                    self.t += s;
                    self.near = true;
                    // (A cut, with no pair, resolves what is due there.)
                    let events = self.log.events.len();
                    self.resolve_contacts(pair, controller)?;
                    // A safety net: crossings that neither move time on nor
                    // make an event, over and over, end the run as Zeno-like.
                    if s <= min_step && self.log.events.len() == events {
                        stalls += 1;
                        if stalls > MAX_STALLS {
                            return Err(Termination::TooManyEvents);
                        }
                    } else {
                        stalls = 0;
                    }
                }
            }
        }
        self.t = target;
        Ok(())
    }

    /// `state` ← `next`, with its axes.
    fn accept_next(&mut self) {
        self.state_id = self.next_id;
        std::mem::swap(&mut self.state, &mut self.next);
        std::mem::swap(&mut self.axes, &mut self.next_axes);
    }

    /// `self.next` ← the state after a step of length `h` from `self.state`,
    /// with its axes.
    fn step_into_next(&mut self, h: f64) {
        self.last_id += 1;
        self.next_id = self.last_id;
        let g = self.model.world.gravity;
        // Equal lengths (one per quad / ball): the loops index without checks.
        let n = self.thrust.len();
        let (xs, axes, thrust) = (&self.state.quads[..n], &self.axes[..n], &self.thrust[..n]);
        let (ys, next_axes) = (&mut self.next.quads[..n], &mut self.next_axes[..n]);
        for i in 0..n {
            (ys[i], next_axes[i]) = held_input_flight(g, &xs[i], &axes[i], thrust[i], h);
        }
        // `dynamics::ball_flight`, with its operations in the same order.
        let (fall, dv) = (0.5 * g * h * h, g * h);
        let n = self.state.balls.len();
        let (bs, cs) = (&self.state.balls[..n], &mut self.next.balls[..n]);
        for i in 0..n {
            let b = &bs[i];
            cs[i] = BallState::new(b[0] + b[2] * h, b[1] + b[3] * h - fall, b[2], b[3] - dv);
        }
    }

    /// Dense output at `s ∈ [0, h]` of the last step, for the bodies of pair
    /// `k` only (the quads' flight over `s`, [`held_input_flight`], the
    /// same function the step takes; exact flight for the balls), and the
    /// pair's witness distance there.
    fn interpolated_distance(&mut self, k: usize, s: f64) -> f64 {
        if let Pair::QuadBall { quad: i, ball: j } = self.slots[k].pair {
            // The common case, without the scratch state or the rate.
            let g = self.model.world.gravity;
            let (xq, aq) =
                held_input_flight(g, &self.state.quads[i], &self.axes[i], self.thrust[i], s);
            let xb = ball_flight(&self.model.world, &self.state.balls[j], s);
            return geometry::quad_ball_distance_with_axes(
                &self.model.quads[i],
                &xq,
                &aq,
                &self.model.balls[j],
                &xb,
            );
        }
        self.dense_witness(k, s).distance
    }

    /// Starts pair `k`'s time-of-impact bound at time `t` from a distance
    /// (or a lower bound of it) `d` and closing speed `v` ([`SkipParams::start`]).
    fn start_bound(&mut self, k: usize, t: f64, d: f64, v: f64) {
        let until = self.skip.start(&mut self.slots[k], t, d, v);
        self.set_safe_until(k, until);
    }

    /// Sets `safe_until` of pair `k`, keeping it in the watch list if the
    /// new bound does not reach `watch_until`.
    // `!(until >= ...)`: a NaN bound must count as expired.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    #[inline]
    fn set_safe_until(&mut self, k: usize, until: f64) {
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
    fn earliest_crossing(&mut self, h: f64) -> Option<Crossing> {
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

    /// The earliest contact of pair `k` in the step `(0, h]` (module
    /// documentation, "Tunnelling"), from its witnesses at both ends (and
    /// the [`exact_closing_speed`] at the end): a crossing, or a time to
    /// cut the step at when the check ran out of witnesses before it could
    /// tell.
    #[inline(never)]
    fn crossing(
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
    fn dense_witness(&mut self, k: usize, s: f64) -> WitnessValue {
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

    /// For a witness positive at both ends, the time of a dip below zero of
    /// its cubic Hermite model, confirmed on the dense output.
    // Out of line (as `isolate`): the scan of `earliest_crossing` that
    // calls them then keeps its values in registers.
    #[inline(never)]
    fn grazing_dip(&mut self, w0: WitnessValue, w1: WitnessValue, h: f64, k: usize) -> Option<f64> {
        let (p0, p1) = (w0.distance, w1.distance);
        let (m0, m1) = (w0.rate * h, w1.rate * h);
        if p0.min(p1) - (4.0 / 27.0) * (m0.abs() + m1.abs()) > 0.0 {
            return None;
        }
        let [a, b, m0, p0] = hermite_cubic(w0, w1, h);
        let cubic = |th: f64| ((a * th + b) * th + m0) * th + p0;
        // p'(θ) = 3a θ² + 2b θ + m0.
        let mut candidates = [f64::NAN; 2];
        if a.abs() < 1e-300 {
            if b.abs() > 1e-300 {
                candidates[0] = -m0 / (2.0 * b);
            }
        } else {
            let disc = b * b - 3.0 * a * m0;
            if disc >= 0.0 {
                let r = disc.sqrt();
                candidates = [(-b - r) / (3.0 * a), (-b + r) / (3.0 * a)];
            }
        }
        let mut dip: Option<f64> = None;
        for th in candidates {
            if th > 0.0 && th < 1.0 && cubic(th) <= 0.0 && dip.is_none_or(|d| th < d) {
                dip = Some(th);
            }
        }
        let th = dip?;
        let d = self.interpolated_distance(k, th * h);
        (d <= 0.0).then_some(th * h)
    }

    /// Illinois iteration on the dense output for the root of witness `k` in
    /// `(lo, hi]` (`lo` and its positive distance given). With `model` (the witness at both ends of a step whose
    /// end is inside), the first two trial points come from the cubic
    /// Hermite model of `d(t)` (its root, then a Newton step with its slope),
    /// which the dense output's distance matches to `O(h⁴)`; the bracket
    /// keeps the iteration safe either way.
    #[inline(never)]
    fn isolate(
        &mut self,
        k: usize,
        (mut a, mut fa): (f64, f64),
        hi: f64,
        h: f64,
        model: Option<[WitnessValue; 2]>,
    ) -> f64 {
        let tol_t = self.settings.sim_event_time_tol;
        let tol_d = self.settings.sim_event_distance_tol;
        let mut b = hi;
        let mut fb = self.interpolated_distance(k, b);
        // `fb` is halved by the Illinois rule; `fb_true` is `d(b)`.
        let mut fb_true = fb;
        let mut side = 0i8;
        let mut guess = model.and_then(|[w0, w1]| hermite_root(w0, w1, h));
        // The model's root, then one Newton step from it.
        let mut newton = true;
        for _ in 0..200 {
            // Refine well past the tolerances: Illinois converges
            // superlinearly, and the post-impact velocities inherit the error.
            if b - a <= 1e-3 * tol_t || fb_true.abs() <= POSITIVE * tol_d {
                break;
            }
            let (c, slope) = match guess.take().filter(|&(g, _)| g > a && g < b) {
                Some((g, slope)) => (g, Some(slope)),
                None => ((a * fb - b * fa) / (fb - fa), None),
            };
            let c = if c.is_finite() && c > a && c < b {
                c
            } else {
                0.5 * (a + b)
            };
            let fc = self.interpolated_distance(k, c);
            if fc.abs() <= POSITIVE * tol_d {
                return c;
            }
            // After the model's root, a Newton step with the model's slope.
            if std::mem::take(&mut newton) {
                guess = slope.map(|m| (c - fc / m, m));
            }
            if fc > 0.0 {
                a = c;
                fa = fc;
                if side == 1 {
                    fb *= 0.5;
                }
                side = 1;
            } else {
                b = c;
                fb = fc;
                fb_true = fc;
                if side == -1 {
                    fa *= 0.5;
                }
                side = -1;
            }
        }
        b
    }

    /// Applies every reset due at the current state: the isolated pair
    /// `forced` (an index into `pairs`) if it approaches, and every pair within the distance tolerance
    /// that approaches, until none is left.
    fn resolve_contacts(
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

/// `v.push(x)`, with the growth of `v` out of line: the log is reserved
/// for a run's samples, and the common path then needs no spills around a
/// call.
#[inline(always)]
fn push<T>(v: &mut Vec<T>, x: T) {
    if v.len() < v.capacity() {
        v.push(x);
    } else {
        push_growing(v, x);
    }
}

#[cold]
#[inline(never)]
fn push_growing<T>(v: &mut Vec<T>, x: T) {
    v.push(x);
}

/// The bodies of a pair (the ground is none).
fn bodies(pair: Pair) -> (Option<Body>, Option<Body>) {
    match pair {
        Pair::QuadBall { quad, ball } => (Some(Body::Quad(quad)), Some(Body::Ball(ball))),
        Pair::BallBall { a, b } => (Some(Body::Ball(a)), Some(Body::Ball(b))),
        Pair::QuadQuad { a, b } => (Some(Body::Quad(a)), Some(Body::Quad(b))),
        Pair::QuadGround { quad } => (Some(Body::Quad(quad)), None),
        Pair::BallGround { ball } => (Some(Body::Ball(ball)), None),
    }
}

/// The cubic Hermite model of a witness over a step of length `h` from
/// its values and rates at both ends, in the step's fraction `θ ∈ [0, 1]`:
/// `p(θ) = a θ³ + b θ² + m₀ θ + p₀`, returned as `[a, b, m₀, p₀]`
/// (`p'(θ) = 3a θ² + 2b θ + m₀`).
fn hermite_cubic(w0: WitnessValue, w1: WitnessValue, h: f64) -> [f64; 4] {
    let (p0, p1) = (w0.distance, w1.distance);
    let (m0, m1) = (w0.rate * h, w1.rate * h);
    [
        2.0 * p0 + m0 - 2.0 * p1 + m1,
        -3.0 * p0 - 2.0 * m0 + 3.0 * p1 - m1,
        m0,
        p0,
    ]
}

/// The root in `(0, h)` of the cubic Hermite model of a witness over a
/// step from its values and rates at both ends (`w0` positive, `w1` not),
/// by Newton's method from the secant, and the model's slope there (per
/// second); `None` if Newton leaves the interval or the slope vanishes.
fn hermite_root(w0: WitnessValue, w1: WitnessValue, h: f64) -> Option<(f64, f64)> {
    let [a, b, m0, p0] = hermite_cubic(w0, w1, h);
    let mut th = p0 / (p0 - w1.distance);
    let mut slope = f64::NAN;
    for _ in 0..4 {
        let p = ((a * th + b) * th + m0) * th + p0;
        slope = (3.0 * a * th + 2.0 * b) * th + m0;
        th -= p / slope;
        if !(th > 0.0 && th < 1.0) {
            return None;
        }
    }
    (slope.is_finite() && slope != 0.0).then_some((th * h, slope / h))
}

/// Where a time-of-impact bound started: at time `t`, distance (at least)
/// `d`, closing speed `v` (module documentation).
#[derive(Debug, Clone, Copy, Default)]
struct Bound {
    t: f64,
    d: f64,
    v: f64,
}

/// The closing speed bound `V` of a pair at a state: the relative speed of
/// the centres plus `|θ̇| ρ` for each quad (module documentation).
#[inline(always)]
fn closing_speed(pair: Pair, state: &SceneState, radius: &[f64]) -> f64 {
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
fn exact_closing_speed(pair: Pair, state: &SceneState, radius: &[f64], w: &WitnessValue) -> f64 {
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

/// How many control periods the axes are carried by angle addition before
/// they are recomputed from `θ` (the rounding of each addition, ~1 ulp,
/// would otherwise random-walk).
const ANCHOR_PERIODS: u32 = 8;

/// The quad–ball witness of quad `quad` at `xq` (body axes `axes`) and
/// ball `ball` at `xb`.
#[inline(always)]
fn quad_ball_witness(
    model: &Model,
    (quad, xq, axes): (usize, &QuadState, &Axes),
    (ball, xb): (usize, &BallState),
) -> WitnessValue {
    let c = geometry::quad_ball_with_axes(&model.quads[quad], xq, axes, &model.balls[ball], xb);
    WitnessValue {
        distance: c.distance,
        rate: geometry::quad_ball_normal_velocity(xq, xb, &c),
    }
}

/// A witness function's value, rate (`ḋ`, the normal relative velocity)
/// and contact, for one pair at a state whose quads have body axes `axes`
/// and bounding radii `radius`.
#[inline(always)]
fn witness(
    model: &Model,
    state: &SceneState,
    axes: &[Axes],
    radius: &[f64],
    pair: Pair,
) -> WitnessValue {
    match pair {
        Pair::QuadBall { quad, ball } => quad_ball_witness(
            model,
            (quad, &state.quads[quad], &axes[quad]),
            (ball, &state.balls[ball]),
        ),
        Pair::BallBall { a, b } => {
            let (xa, xb) = (&state.balls[a], &state.balls[b]);
            let c = geometry::ball_ball(&model.balls[a], xa, &model.balls[b], xb);
            WitnessValue {
                distance: c.distance,
                rate: geometry::ball_ball_normal_velocity(xa, xb, &c),
            }
        }
        Pair::QuadQuad { a, b } => {
            let (pa, pb) = (&model.quads[a], &model.quads[b]);
            let (xa, xb) = (&state.quads[a], &state.quads[b]);
            // Broad phase: bounding circles.
            let (ra, rb) = (radius[a], radius[b]);
            let dx = xb[0] - xa[0];
            let dy = xb[1] - xa[1];
            let centre = (dx * dx + dy * dy).sqrt();
            if centre > ra + rb {
                let rate = (dx * (xb[3] - xa[3]) + dy * (xb[4] - xa[4])) / centre
                    - xa[5].abs() * ra
                    - xb[5].abs() * rb;
                return WitnessValue {
                    distance: centre - ra - rb,
                    rate,
                };
            }
            let c = geometry::quad_quad_with_axes(pa, xa, &axes[a], pb, xb, &axes[b]);
            WitnessValue {
                distance: c.distance,
                rate: geometry::quad_quad_normal_velocity(xa, xb, &c),
            }
        }
        Pair::QuadGround { quad } => {
            let (d, rate) = geometry::quad_ground_with_axes(
                &model.world,
                &model.quads[quad],
                &state.quads[quad],
                &axes[quad],
            );
            WitnessValue { distance: d, rate }
        }
        Pair::BallGround { ball } => {
            let x = &state.balls[ball];
            WitnessValue {
                distance: geometry::ball_ground(&model.world, &model.balls[ball], x),
                rate: ball_derivative(&model.world, x)[1],
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{BallParams, QuadParams, World};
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
