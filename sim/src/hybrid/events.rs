//! What a run records and how it ends: the events and their bodies, why
//! a run stopped, and the log of samples.

use crate::state::{BallState, QuadInput, QuadState};
use serde::{Deserialize, Serialize};
use smallvec::SmallVec;
use std::fmt;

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

impl Event {
    /// The pair the event concerns ([`crate::geometry::Pair`]), from its
    /// kind and bodies; `None` for a malformed one.
    pub fn pair(&self) -> Option<crate::geometry::Pair> {
        use crate::geometry::Pair;
        Some(match (self.kind, &self.bodies[..]) {
            (EventKind::QuadBall, [Body::Quad(quad), Body::Ball(ball)]) => Pair::QuadBall {
                quad: *quad,
                ball: *ball,
            },
            (EventKind::BallBall, [Body::Ball(a), Body::Ball(b)]) => {
                Pair::BallBall { a: *a, b: *b }
            }
            (EventKind::QuadQuad, [Body::Quad(a), Body::Quad(b)]) => {
                Pair::QuadQuad { a: *a, b: *b }
            }
            (EventKind::Ground, [Body::Quad(quad)]) => Pair::QuadGround { quad: *quad },
            (EventKind::Ground, [Body::Ball(ball)]) => Pair::BallGround { ball: *ball },
            _ => return None,
        })
    }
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

/// How a call to [`Simulator::advance_to`](super::Simulator::advance_to) ended.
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
