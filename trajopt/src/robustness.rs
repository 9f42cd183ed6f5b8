//! Perturbed worlds for judging a plan's robustness (`[robustness]`).
//!
//! A trial re-runs the closed loop of a plan in a world drawn from a seeded
//! generator: ball start positions and velocities, restitution, and a
//! multiplicative noise on every rotor's thrust drawn every control period.

use serde::{Deserialize, Serialize};

/// How candidates are tried under perturbation (scenario-format.md, `[robustness]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustnessSettings {
    /// Seeded perturbed closed-loop runs per candidate (default 20; 0 = off).
    pub trials: usize,
    /// Seed of the generator: the same seed gives the same worlds (default 1).
    pub seed: u64,
    /// σ of each ball's start position, per axis, m (default 0.02).
    pub start_position: f64,
    /// σ of each ball's start velocity, per axis, m/s (default 0.05).
    pub start_velocity: f64,
    /// Relative σ of each ball's restitution, clamped to (0, 1] (default 0.05).
    pub restitution: f64,
    /// Relative σ of the multiplicative noise on each rotor's thrust, drawn
    /// afresh every control period (default 0.02).
    pub thrust: f64,
}

impl Default for RobustnessSettings {
    fn default() -> Self {
        Self {
            trials: 20,
            seed: 1,
            start_position: 0.02,
            start_velocity: 0.05,
            restitution: 0.05,
            thrust: 0.02,
        }
    }
}
