//! The optimization task, as the algorithm crates see it (no file format).

use serde::{Deserialize, Serialize};
use task::keys;
pub use task::{BallGoal, ContactMode, Impact, ImpactGuess, SequenceGuess, Task, TaskError};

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
            knots: keys::KNOTS.default,
            h_min: keys::H_MIN.default,
            h_max: keys::H_MAX.default,
            approach_speed_min: 0.2,
            ground_clearance: keys::GROUND_CLEARANCE.default,
            goal_margin: keys::GOAL_MARGIN.default,
            contact: keys::CONTACT,
            contact_margin: keys::CONTACT_MARGIN.default,
            clearance: keys::CLEARANCE.default,
            quad_separation: keys::QUAD_SEPARATION.default,
            robustness_weight: keys::ROBUSTNESS_WEIGHT.default,
            goal_weight: keys::GOAL_WEIGHT.default,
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
    /// The task, the sequence or a shared setting is out of range.
    #[error(transparent)]
    Task(#[from] TaskError),
    /// IPOPT could not run.
    #[error(transparent)]
    Ipopt(#[from] crate::ipopt::IpoptError),
}

impl TrajoptError {
    /// Whether the error is a user's IPOPT option that is refused (bad
    /// input); every other error is an environment or internal failure.
    pub fn is_bad_option(&self) -> bool {
        matches!(self, TrajoptError::Ipopt(e) if e.is_bad_option())
    }
}

impl CollocationSettings {
    /// The grid keys it shares with the scenario and the sequencer.
    pub fn grid(&self) -> keys::Grid {
        keys::Grid {
            knots: self.knots,
            h_min: self.h_min,
            h_max: self.h_max,
            goal_margin: self.goal_margin,
            contact_margin: self.contact_margin,
            clearance: self.clearance,
            quad_separation: self.quad_separation,
            ground_clearance: self.ground_clearance,
        }
    }

    /// Checks the ranges of the settings: the shared keys by
    /// [`keys::Grid::validate`] and the weights by their [`keys`], the
    /// NLP's own here.
    pub fn validate(&self) -> Result<(), TrajoptError> {
        self.grid().validate()?;
        keys::ROBUSTNESS_WEIGHT.check(self.robustness_weight)?;
        keys::GOAL_WEIGHT.check(self.goal_weight)?;
        let bad = |name: &str, value: String, expected: &str| {
            Err(TrajoptError::Invalid {
                name: name.into(),
                value,
                expected: expected.into(),
            })
        };
        if !(self.approach_speed_min >= 0.0 && self.approach_speed_min.is_finite()) {
            return bad(
                "approach_speed_min",
                self.approach_speed_min.to_string(),
                "≥ 0",
            );
        }
        if let TerminalMode::Quadratic { weight } = self.terminal {
            if !(weight > 0.0 && weight.is_finite()) {
                return bad("terminal.weight", weight.to_string(), "> 0");
            }
        }
        Ok(())
    }
}
