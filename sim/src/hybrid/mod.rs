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
//! A ground contact or a quad–quad contact ends the run as a failure
//! ([`SimStatus::Terminated`]); the run otherwise reaches its end
//! ([`SimStatus::ReachedEnd`]), as Drake's `SimulatorStatus` reports.
//!
//! # Where things are
//!
//! Each part's module documentation carries the derivations its code
//! relies on (`cargo doc --document-private-items` renders them):
//!
//! * `settings`: [`SimSettings`] and their ranges, [`SimError`];
//! * `events`: what a run records and how it ends: [`Event`],
//!   [`EventKind`], [`Body`], [`EventState`], [`Termination`],
//!   [`SimStatus`], [`SimLog`];
//! * `controller`: the [`Controller`] trait and open-loop [`Hover`];
//! * `simulator`: the [`Simulator`], its control periods and steps, a
//!   step cut short at an event, and what keeps a step cheap ("Cost");
//! * `witness`: the pairs of bodies and their witness functions at a
//!   state, with the cache of their values;
//! * `broad_phase`: the time-of-impact bounds that skip a pair while it
//!   provably stays apart, and the watch list of the pairs that may be
//!   due ("Time-of-impact skipping");
//! * `search`: the rigorous contact search of a step ("Tunnelling and
//!   the first contact"), with the second-order bound of a quad–ball pair
//!   and the quadrature error it allows for, and the resting ball;
//! * `isolate`: event isolation, the root finder on the dense output
//!   seeded by the cubic Hermite model, and a grazing pair's dip;
//! * `resolve`: the resets of the touching pairs that approach (the
//!   simultaneous events, one after the other) and what each one makes
//!   stale.

mod broad_phase;
mod controller;
mod events;
mod isolate;
mod resolve;
mod search;
mod settings;
mod simulator;
mod witness;

pub use controller::{Controller, Hover};
pub use events::{Body, Event, EventKind, EventState, SimLog, SimStatus, Termination};
pub use settings::{SimError, SimSettings};
pub use simulator::Simulator;
