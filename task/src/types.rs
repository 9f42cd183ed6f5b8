//! The task types: what is to be planned, as every algorithm crate sees it
//! (no file format): bodies, starts, goals, the time window, impacts and
//! the sequencer's abstract solution as an initial guess.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use sim::{Model, QuadState, SceneState};

/// Where a ball must be at the final time: a box around `position` (and,
/// where given, a box around `velocity`). The task is achieved when the
/// ball ends inside the full boxes; plans aim for boxes shrunk by
/// [`CollocationSettings::goal_margin`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BallGoal {
    /// Centre of the goal box, m.
    pub position: Vector2<f64>,
    /// Half-width of the goal box, m (scenario default 0.05).
    pub tolerance: f64,
    /// Centre of the velocity box, m/s, if any.
    pub velocity: Option<Vector2<f64>>,
    /// Half-width of the velocity box, m/s (scenario default 0.5; unused without `velocity`).
    pub velocity_tolerance: f64,
    /// The box holds the apex of the flight after each of this ball's
    /// planned impacts instead of its final state (a juggle window's
    /// station, `volley juggle`): the NLP puts every such apex, `x⁺ +
    /// ẋ⁺ẏ⁺/g` and `y⁺ + ẏ⁺²/2g` from the post-impact state, inside the box
    /// with `ẏ⁺ ≥ 0`, and leaves the final state free; `velocity`'s x
    /// component and `velocity_tolerance` then bound the flight's `ẋ⁺`
    /// (its y is unused). Default false; scenarios never set it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub apex: bool,
}

impl BallGoal {
    /// How far the position `p` is inside the goal box, m: the smallest
    /// distance to the box's edge per axis, `tolerance − max(|Δx|, |Δy|)`
    /// (negative outside).
    pub fn margin(&self, p: Vector2<f64>) -> f64 {
        let d = p - self.position;
        self.tolerance - d[0].abs().max(d[1].abs())
    }
}

/// A planning task: bodies, start, goals and the time window.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Task {
    /// Physical model.
    pub model: Model,
    /// State at `t = 0`.
    pub start: SceneState,
    /// Exact final state per quad, or `None` for free.
    pub quad_goals: Vec<Option<QuadState>>,
    /// Goal box per ball (the full boxes: the verdict's).
    pub ball_goals: Vec<BallGoal>,
    /// Lower bound on the final time, s.
    pub duration_min: f64,
    /// Upper bound on the final time, s.
    pub duration_max: f64,
}

/// One planned impact: quad `quad` hits ball `ball` at knot `knot`
/// (a scenario's `[sequence]` entry, and an entry of a candidate's
/// `sequence` in `plan.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Impact {
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
    /// Knot index (an interior knot, `1 ≤ knot ≤ N − 1`).
    pub knot: usize,
    /// Where the contact point is pinned along the quad's top face, in the
    /// quad's body x, m (0 = the centre); `None` leaves it to the plan's
    /// contact mode.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset: Option<f64>,
}

impl Impact {
    /// Quad `quad` hits ball `ball` at knot `knot`, the contact point left
    /// to the plan's contact mode.
    pub fn new(quad: usize, ball: usize, knot: usize) -> Self {
        Self {
            quad,
            ball,
            knot,
            offset: None,
        }
    }
}

/// A planned impact as an impact-sequence search sees it (the
/// `sequencer`'s abstract model), for the NLP's initial guess: where and
/// when the quad meets the ball, and how the ball leaves.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImpactGuess {
    /// Time of the impact, s.
    pub t: f64,
    /// The quad's centre at the impact, m.
    pub quad_position: Vector2<f64>,
    /// The quad's velocity just before the impact, m/s.
    pub quad_velocity: Vector2<f64>,
    /// The quad's pitch at the impact, rad.
    pub pitch: f64,
    /// Where the ball meets the top face, in the quad's body x, m.
    pub offset: f64,
    /// The ball's position at the impact (its centre), m.
    pub ball_position: Vector2<f64>,
    /// The ball's velocity just after the impact, m/s.
    pub ball_velocity_after: Vector2<f64>,
}

/// An abstract solution of a candidate sequence, handed to the NLP as its
/// initial guess (issue: warm start from the sequencer): one
/// [`ImpactGuess`] per impact of the sequence, in the sequence's order, and
/// the final time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceGuess {
    /// The final time T, s.
    pub final_time: f64,
    /// Per impact of the sequence, in its order.
    pub impacts: Vec<ImpactGuess>,
}

/// Where a ball may meet a quad's top face at a planned impact.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ContactMode {
    /// Anywhere on the top face, at least `contact_margin` inside its ends:
    /// the offset along the face is a decision variable (the default).
    #[default]
    Free,
    /// At the face's centre, offset 0 (the seed paper's central impacts).
    Center,
}

/// Where a candidate impact sequence came from (plan-format.md, a
/// candidate's `source`): the one source type of the sequencer, the
/// pipeline and the plan document.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// The scenario's own `[sequence]` (never proposed by the sequencer).
    Fixed,
    /// The sequencer's MILP.
    Milp,
    /// The sequencer's graph search.
    Graph,
    /// The seed paper's round-robin rule (the baseline).
    RoundRobin,
}

impl Source {
    /// The name `plan.json` uses: `fixed`, `milp`, `graph`, `round-robin`.
    pub fn name(self) -> &'static str {
        match self {
            Source::Fixed => "fixed",
            Source::Milp => "milp",
            Source::Graph => "graph",
            Source::RoundRobin => "round-robin",
        }
    }
}
