//! The integrator's settings, their ranges, and the errors of a
//! simulator's set-up.

use serde::{Deserialize, Serialize};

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
    /// evaluated nor checked until then (module documentation of
    /// `hybrid::broad_phase`). It changes no result, only the work done;
    /// `false` evaluates every witness on every step.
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
