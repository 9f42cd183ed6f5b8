//! The `[plan]` keys that the scenario, the NLP (`trajopt`) and the
//! sequencer share: one default and one range check each. The scenario
//! reader checks a key with its [`NumKey::rule`] (or [`IntKey`]'s bounds)
//! and fills in its [`NumKey::default`]; `trajopt::CollocationSettings` and
//! `sequencer::SequencerSettings` take their defaults from here and check
//! the same ranges in their `validate`, so that the three cannot drift.

use crate::ranges::{self, Rule};
use crate::types::ContactMode;
use crate::TaskError;

/// A real-valued key: its name, default and range.
#[derive(Debug, Clone, Copy)]
pub struct NumKey {
    /// The key's name in `[plan]` and in the settings structs.
    pub name: &'static str,
    /// The default value.
    pub default: f64,
    /// The range.
    pub rule: Rule,
}

impl NumKey {
    /// `v` if it is in range, else the error naming the key.
    pub fn check(&self, v: f64) -> Result<f64, TaskError> {
        if self.rule.holds(v) {
            Ok(v)
        } else {
            Err(TaskError::invalid(
                self.name,
                ranges::fmt_num(v),
                self.rule.expected(),
            ))
        }
    }
}

/// An integer key: its name, default and inclusive bounds.
#[derive(Debug, Clone, Copy)]
pub struct IntKey {
    /// The key's name in `[plan]` and in the settings structs.
    pub name: &'static str,
    /// The default value.
    pub default: usize,
    /// The smallest value.
    pub min: usize,
    /// The largest value.
    pub max: usize,
}

impl IntKey {
    /// Whether `v` is within the bounds.
    pub fn holds(&self, v: usize) -> bool {
        (self.min..=self.max).contains(&v)
    }

    /// `v` if it is within the bounds, else the error naming the key.
    pub fn check(&self, v: usize) -> Result<usize, TaskError> {
        if self.holds(v) {
            Ok(v)
        } else {
            Err(TaskError::invalid(
                self.name,
                v.to_string(),
                self.expected(),
            ))
        }
    }

    /// What the key expects, in words: `an integer in 2..=2000`.
    pub fn expected(&self) -> String {
        format!("an integer in {}..={}", self.min, self.max)
    }
}

/// N, the number of knot intervals of the collocation (and the sequencer's
/// slot → knot map): at least 2 (one interior knot for an impact).
pub const KNOTS: IntKey = IntKey {
    name: "knots",
    default: 80,
    min: 2,
    max: 2000,
};
/// Largest `knots × (quads + balls)`: paper-single-ball at N = 640 and
/// paper-two-by-two at N = 320 (both 1280) solve in 11 s and 9 s on the
/// project's 2-core machine; beyond, a solve takes minutes.
pub const MAX_KNOT_BODIES: usize = 1280;
/// Checks `knots × (quads + balls)` against [`MAX_KNOT_BODIES`].
pub fn check_grid_size(knots: usize, bodies: usize) -> Result<(), TaskError> {
    if knots.saturating_mul(bodies) > MAX_KNOT_BODIES {
        return Err(TaskError::invalid(
            KNOTS.name,
            knots.to_string(),
            format!(
                "knots × bodies (quads + balls = {bodies}) <= {MAX_KNOT_BODIES}, got {}",
                knots.saturating_mul(bodies)
            ),
        ));
    }
    Ok(())
}

/// Lower bound on each time step, s.
pub const H_MIN: NumKey = NumKey {
    name: "h_min",
    default: 0.005,
    rule: ranges::STEP,
};
/// Upper bound on each time step, s.
pub const H_MAX: NumKey = NumKey {
    name: "h_max",
    default: 0.08,
    rule: ranges::STEP,
};
/// Fraction of each goal (and velocity) tolerance that plans keep clear of
/// the box edge.
pub const GOAL_MARGIN: NumKey = NumKey {
    name: "goal_margin",
    default: 0.25,
    rule: ranges::FRACTION,
};
/// Where planned impacts meet the top face.
pub const CONTACT: ContactMode = ContactMode::Free;
/// With a free contact, how far inside the top face's ends it stays, m.
pub const CONTACT_MARGIN: NumKey = NumKey {
    name: "contact_margin",
    default: 0.05,
    rule: ranges::MARGIN,
};
/// Between its planned impacts, how far a ball stays from every quad and
/// every other ball, m (0 = off).
pub const CLEARANCE: NumKey = NumKey {
    name: "clearance",
    default: 0.02,
    rule: ranges::MARGIN,
};
/// How far apart the planned quad rectangles stay, m (0 = off).
pub const QUAD_SEPARATION: NumKey = NumKey {
    name: "quad_separation",
    default: 0.05,
    rule: ranges::MARGIN,
};
/// Clearance of every body above the ground, m (not a scenario key; the
/// NLP's and the sequencer's).
pub const GROUND_CLEARANCE: NumKey = NumKey {
    name: "ground_clearance",
    default: 0.05,
    rule: ranges::MARGIN,
};
/// Weight of the NLP's robustness term, 1/s².
pub const ROBUSTNESS_WEIGHT: NumKey = NumKey {
    name: "robustness_weight",
    default: 0.0,
    rule: ranges::ROBUSTNESS_WEIGHT,
};
/// Weight of the NLP's goal-centring cost (dimensionless).
pub const GOAL_WEIGHT: NumKey = NumKey {
    name: "goal_weight",
    default: 1.0,
    rule: ranges::GOAL_WEIGHT,
};
/// The sequencer's impact budget.
pub const MAX_IMPACTS: IntKey = IntKey {
    name: "max_impacts",
    default: 8,
    min: 0,
    max: 64,
};
/// How many structurally distinct candidate sequences the sequencer returns.
pub const CANDIDATES: IntKey = IntKey {
    name: "candidates",
    default: 5,
    min: 1,
    max: 64,
};

/// The grid keys shared by the NLP and the sequencer, checked together:
/// `knots`, `h_min ≤ h_max`, `goal_margin`, `contact_margin`, `clearance`,
/// `quad_separation` and `ground_clearance` in their ranges.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    /// N, knot intervals.
    pub knots: usize,
    /// Lower step bound, s.
    pub h_min: f64,
    /// Upper step bound, s.
    pub h_max: f64,
    /// Goal margin fraction.
    pub goal_margin: f64,
    /// Contact margin, m.
    pub contact_margin: f64,
    /// Ball clearance, m.
    pub clearance: f64,
    /// Quad separation, m.
    pub quad_separation: f64,
    /// Ground clearance, m.
    pub ground_clearance: f64,
}

impl Grid {
    /// Checks every key's range, and `h_min ≤ h_max`.
    pub fn validate(&self) -> Result<(), TaskError> {
        KNOTS.check(self.knots)?;
        H_MIN.check(self.h_min)?;
        H_MAX.check(self.h_max)?;
        if self.h_min > self.h_max {
            return Err(TaskError::invalid(
                "h_min",
                ranges::fmt_num(self.h_min),
                format!("<= h_max = {}", ranges::fmt_num(self.h_max)),
            ));
        }
        GOAL_MARGIN.check(self.goal_margin)?;
        CONTACT_MARGIN.check(self.contact_margin)?;
        CLEARANCE.check(self.clearance)?;
        QUAD_SEPARATION.check(self.quad_separation)?;
        GROUND_CLEARANCE.check(self.ground_clearance)?;
        Ok(())
    }
}
