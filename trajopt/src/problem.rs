//! The optimization task, as the algorithm crates see it (no file format).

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

/// How the ball goals enter the NLP.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TerminalMode {
    /// Hard box constraints on the final ball positions (the default).
    Box,
    /// A quadratic cost `weight · |p_N − goal|²` instead (the seed paper's alternative).
    Quadratic {
        /// Weight of the cost, 1/m².
        weight: f64,
    },
}

/// Settings of the collocation transcription.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CollocationSettings {
    /// Number of knot intervals N (default 80).
    pub knots: usize,
    /// Lower bound on each time step, s (default 0.005).
    pub h_min: f64,
    /// Upper bound on each time step, s (default 0.08).
    pub h_max: f64,
    /// Minimum approach speed at a planned impact, m/s (default 0.2): the
    /// guard `v_n ≤ −approach_speed_min` makes every planned impact a real one.
    pub approach_speed_min: f64,
    /// Clearance of every body above the ground at every knot, m (default 0.05).
    pub ground_clearance: f64,
    /// Fraction of each ball's goal (and velocity) tolerance that plans keep
    /// clear of the box edge, in `[0, 1)` (default 0.25): the NLP's boxes
    /// are the task's shrunk by `1 − goal_margin`.
    pub goal_margin: f64,
    /// Where planned impacts meet the top face (default [`ContactMode::Free`]).
    pub contact: ContactMode,
    /// With [`ContactMode::Free`], how far inside the top face's ends the
    /// contact point stays, m (default 0.05).
    pub contact_margin: f64,
    /// Between its planned impacts, how far a ball stays from every quad and
    /// every other ball, m (default 0.02; 0 = off, the seed paper's
    /// formulation): rows of [`crate::clearance`].
    pub clearance: f64,
    /// How far apart the planned quad rectangles stay, m (default 0.05; 0 =
    /// off): separating-line rows of [`crate::clearance`].
    pub quad_separation: f64,
    /// Weight of the robustness term `ρ Σ_j τ_j²` (1/s²), `τ_j` ball `j`'s
    /// final free flight from its last impact to the end (default 0: off;
    /// measured: no gain on the paper tasks). See [`crate::objective`].
    pub robustness_weight: f64,
    /// Weight of the goal-centring cost `c Σ_j |p_N,j − goal_j|² / tol_j²`
    /// (dimensionless; default 1; 0 = off, the seed paper's pure effort).
    /// Measured with 20 perturbed worlds: three-drops-two-quads 13/20 at 0,
    /// 20/20 at 1 and at 10; two-quads-three-balls 9/20, 16/20, 17/20. See
    /// [`crate::objective`].
    pub goal_weight: f64,
    /// How the ball goals enter the problem (default: hard boxes).
    pub terminal: TerminalMode,
    /// Time-step freedom (default: one free step per interval).
    pub steps: StepMode,
}

/// How free the time steps are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StepMode {
    /// Every interval has its own step `h_k ∈ [h_min, h_max]` (the seed paper).
    PerInterval,
    /// One step per segment between consecutive impact knots (of any body):
    /// the steps are still variable and bounded, but equal inside a segment.
    PerSegment,
}

impl Default for CollocationSettings {
    fn default() -> Self {
        Self {
            knots: 80,
            h_min: 0.005,
            h_max: 0.08,
            approach_speed_min: 0.2,
            ground_clearance: 0.05,
            goal_margin: 0.25,
            contact: ContactMode::Free,
            contact_margin: 0.05,
            clearance: 0.02,
            quad_separation: 0.05,
            robustness_weight: 0.0,
            goal_weight: 1.0,
            terminal: TerminalMode::Box,
            steps: StepMode::PerInterval,
        }
    }
}

/// Errors: the problem cannot be built.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum TrajoptError {
    /// A setting or task field is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Invalid {
        /// Field name.
        name: String,
        /// Its value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// IPOPT could not run.
    #[error(transparent)]
    Ipopt(#[from] crate::ipopt::IpoptError),
    /// The simulator of a closed loop could not start.
    #[error("the simulator could not start: {0}")]
    Simulator(#[from] sim::hybrid::SimError),
}

impl TrajoptError {
    /// Whether the error is a user's IPOPT option that is refused (bad
    /// input); every other error is an environment or internal failure.
    pub fn is_bad_option(&self) -> bool {
        matches!(self, TrajoptError::Ipopt(e) if e.is_bad_option())
    }
}

impl CollocationSettings {
    /// Checks the ranges of the settings.
    pub fn validate(&self) -> Result<(), TrajoptError> {
        let bad = |name: &str, value: String, expected: &str| {
            Err(TrajoptError::Invalid {
                name: name.into(),
                value,
                expected: expected.into(),
            })
        };
        if self.knots < 2 || self.knots > 2000 {
            return bad("knots", self.knots.to_string(), "2 to 2000");
        }
        if !(self.h_min > 0.0 && self.h_min <= self.h_max && self.h_max.is_finite()) {
            return bad(
                "h_min/h_max",
                format!("{}/{}", self.h_min, self.h_max),
                "0 < h_min ≤ h_max",
            );
        }
        if !(self.approach_speed_min >= 0.0 && self.approach_speed_min.is_finite()) {
            return bad(
                "approach_speed_min",
                self.approach_speed_min.to_string(),
                "≥ 0",
            );
        }
        if !(self.ground_clearance >= 0.0 && self.ground_clearance.is_finite()) {
            return bad("ground_clearance", self.ground_clearance.to_string(), "≥ 0");
        }
        for (name, v) in [
            ("contact_margin", self.contact_margin),
            ("clearance", self.clearance),
            ("quad_separation", self.quad_separation),
            ("robustness_weight", self.robustness_weight),
            ("goal_weight", self.goal_weight),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(name, v.to_string(), "≥ 0");
            }
        }
        if !(0.0..1.0).contains(&self.goal_margin) {
            return bad("goal_margin", self.goal_margin.to_string(), "in [0, 1)");
        }
        if let TerminalMode::Quadratic { weight } = self.terminal {
            if !(weight > 0.0 && weight.is_finite()) {
                return bad("terminal.weight", weight.to_string(), "> 0");
            }
        }
        Ok(())
    }
}
