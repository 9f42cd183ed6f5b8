//! The simulator: its state, the runs of control periods and the steps
//! they are made of, cut short at the events.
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
//! * the pairs whose time-of-impact bound (`broad_phase`) ends within a
//!   few steps are kept in a watch list, with copies of their bounds, so a
//!   step scans only those.

use super::broad_phase::{bounding_radii, pair_accels, slots, SkipParams, Slot, SKIP_MARGIN};
use super::search::Crossing;
use super::witness::{all_pairs, pairs_of_bodies};
use super::{Controller, SimError, SimLog, SimSettings, SimStatus, Termination};
use crate::flight::{held_input_flight, Thrust};
use crate::geometry::{quad_axes, Axes};
use crate::model::Model;
use crate::state::{BallState, QuadInput, SceneState};

/// Crossings in a row that move time by at most `1e-3 sim_event_time_tol`
/// and make no event before a run is stopped as Zeno-like.
const MAX_STALLS: u32 = 1000;

/// How many control periods the axes are carried by angle addition before
/// they are recomputed from `θ` (the rounding of each addition, ~1 ulp,
/// would otherwise random-walk).
const ANCHOR_PERIODS: u32 = 8;

/// The hybrid simulator of a scene.
pub struct Simulator<'m> {
    pub(super) model: &'m Model,
    pub(super) settings: SimSettings,
    control_rate: f64,
    period: f64,
    pub(super) t: f64,
    samples: u64,
    pub(super) state: SceneState,
    inputs: Vec<QuadInput>,
    /// Per pair (in the order of [`Slot`]'s doc), its witness caches and
    /// time-of-impact bound.
    pub(super) slots: Vec<Slot>,
    /// Which of each slot's two caches is at `state` (the other is at `next`).
    pub(super) cur: usize,
    /// Per quad, the radius of its rectangle's bounding circle.
    pub(super) radius: Vec<f64>,
    /// The constants of the time-of-impact bounds.
    pub(super) skip: SkipParams,
    /// The nominal step, s.
    pub(super) h_nominal: f64,
    // Caches and scratch (allocated once).
    /// Body axes of each quad at `state` / `next` / `interp`.
    pub(super) axes: Vec<Axes>,
    pub(super) next_axes: Vec<Axes>,
    pub(super) interp_axes: Vec<Axes>,
    pub(super) next: SceneState,
    /// Per quad, the held input as `(s / m, r (u1 − u2) / I)`.
    pub(super) thrust: Vec<Thrust>,
    /// Control periods left before the axes are recomputed from `θ` by libm
    /// (they are otherwise carried along by angle addition).
    anchor_in: u32,
    /// Identities of the states `state` and `next` (every new state gets
    /// a new one from `last_id`), which the witness caches are stamped with.
    pub(super) state_id: u64,
    pub(super) next_id: u64,
    last_id: u64,
    /// The pairs that may be due before `watch_until`, in index order:
    /// every pair whose `safe_until` is not `>= watch_until` is in it
    /// (its slot's `in_watch` marks it), so the others need no look on a
    /// step whose horizon is within `watch_until`.
    pub(super) watch: Vec<usize>,
    /// The `safe_until` of each pair of `watch`, in the same order (a copy
    /// that the step's scan reads without touching the slots).
    pub(super) watch_t: Vec<f64>,
    pub(super) watch_until: f64,
    /// False when no pair can be due at `state` (every pair is either
    /// proven apart or its cached distance exceeds the tolerance).
    near: bool,
    /// The same for `next`, from the last step's checks.
    pub(super) near_next: bool,
    /// Per body (quads, then balls), the indices of the pairs it is in.
    pub(super) pairs_of: Vec<Vec<usize>>,
    pub(super) interp: SceneState,
    pub(super) log: SimLog,
}

impl<'m> Simulator<'m> {
    /// A simulator starting at `t = 0` from `start`, with control period `1 / control_rate`.
    pub fn new(
        model: &'m Model,
        start: SceneState,
        control_rate: f64,
        settings: SimSettings,
    ) -> Result<Self, SimError> {
        check_set_up(model, &start, control_rate, &settings)?;
        let nq = model.quads.len();
        let nb = model.balls.len();
        let pairs = all_pairs(nq, nb);
        let radius = bounding_radii(model);
        let accel = pair_accels(model, &pairs, &radius);
        let np = pairs.len();
        let axes: Vec<Axes> = start.quads.iter().map(|x| quad_axes(x[2])).collect();
        let h_nominal = nominal_step(control_rate, &settings);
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
            slots: slots(&pairs, &accel),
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
            pairs_of: pairs_of_bodies(nq, nb, &pairs),
            log: empty_log(nq, nb),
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

    pub(super) fn sample(&mut self, controller: &mut dyn Controller) -> Result<(), Termination> {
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
}

/// The checks of [`Simulator::new`]: the settings' ranges, the control
/// rate, and the state's bodies against the model's.
fn check_set_up(
    model: &Model,
    start: &SceneState,
    control_rate: f64,
    settings: &SimSettings,
) -> Result<(), SimError> {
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
    Ok(())
}

/// The nominal step at `control_rate`: the control period in equal steps,
/// at least `sim_substeps` and none over `sim_max_step` (a period within
/// rounding of a multiple of it is that multiple).
fn nominal_step(control_rate: f64, settings: &SimSettings) -> f64 {
    let period = 1.0 / control_rate;
    let steps = (period / settings.sim_max_step * (1.0 - 1e-12))
        .ceil()
        .max(settings.sim_substeps as f64);
    period / steps
}

/// An empty log with a list per body of `nq` quads and `nb` balls.
fn empty_log(nq: usize, nb: usize) -> SimLog {
    SimLog {
        quads: vec![Vec::new(); nq],
        inputs: vec![Vec::new(); nq],
        balls: vec![Vec::new(); nb],
        ..SimLog::default()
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
