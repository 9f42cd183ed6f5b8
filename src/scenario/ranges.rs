//! The range of every number of the scenario format (README, "Ranges"):
//! beyond them a task is not a physical task this planner is for, and its
//! numbers could make the solvers run without end.

use super::MAX_CONTROL_RATE;

/// The range of one number of the format: bounds, open or closed, and a
/// unit. Every number of a scenario has one (README, "Ranges"): beyond
/// them a task is not a physical task this planner is for, and its numbers
/// could make the solvers run without end.
#[derive(Debug, Clone, Copy)]
pub(super) struct Rule {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
    unit: &'static str,
}

impl Rule {
    /// `[lo, hi]`.
    const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
            hi_open: false,
            unit,
        }
    }

    /// `(lo, hi]`.
    const fn above(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
            hi_open: false,
            unit,
        }
    }

    /// `[lo, hi)`.
    const fn below(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
            hi_open: true,
            unit,
        }
    }

    /// `(lo, hi)`.
    const fn open(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
            hi_open: true,
            unit,
        }
    }

    pub(super) fn holds(self, v: f64) -> bool {
        let low = if self.lo_open {
            v > self.lo
        } else {
            v >= self.lo
        };
        let high = if self.hi_open {
            v < self.hi
        } else {
            v <= self.hi
        };
        v.is_finite() && low && high
    }

    pub(super) fn expected(self) -> String {
        let unit = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!(
            "a number in {}{}, {}{}{unit}",
            if self.lo_open { "(" } else { "[" },
            short(self.lo),
            short(self.hi),
            if self.hi_open { ")" } else { "]" }
        )
    }
}

const PI: f64 = std::f64::consts::PI;

/// Gravity must be > 0: a planner for bouncing balls needs them to come
/// back down (with g = 0 there is no hover thrust and no ballistic arc).
pub(super) const GRAVITY: Rule = Rule::above(0.0, 100.0, "m/s²");
/// Positions (starts, goals, the ground), per axis.
pub(super) const COORDINATE: Rule = Rule::closed(-1e3, 1e3, "m");
/// Velocities, per axis.
pub(super) const SPEED: Rule = Rule::closed(-1e2, 1e2, "m/s");
/// A quad's pitch.
pub(super) const ANGLE: Rule = Rule::closed(-PI, PI, "rad");
/// A quad's rate of pitch.
pub(super) const ANGULAR_SPEED: Rule = Rule::closed(-1e2, 1e2, "rad/s");
pub(super) const MASS: Rule = Rule::closed(1e-3, 1e3, "kg");
pub(super) const INERTIA: Rule = Rule::closed(1e-6, 1e3, "kg·m²");
/// Arms, half-widths, half-heights and radii.
pub(super) const SIZE: Rule = Rule::closed(1e-3, 10.0, "m");
pub(super) const THRUST: Rule = Rule::above(0.0, 1e3, "N");
pub(super) const PITCH_MAX: Rule = Rule::open(0.0, PI / 2.0, "rad");
pub(super) const RESTITUTION: Rule = Rule::above(0.0, 1.0, "");
pub(super) const TOLERANCE: Rule = Rule::above(0.0, 1e3, "m");
pub(super) const VELOCITY_TOLERANCE: Rule = Rule::above(0.0, 1e2, "m/s");
pub(super) const DURATION: Rule = Rule::above(0.0, 600.0, "s");
pub(super) const DURATION_MIN: Rule = Rule::closed(0.0, 600.0, "s");
pub(super) const STEP: Rule = Rule::closed(1e-4, 10.0, "s");
pub(super) const CONTROL_RATE: Rule = Rule::closed(1.0, MAX_CONTROL_RATE, "Hz");
pub(super) const FRACTION: Rule = Rule::below(0.0, 1.0, "");
/// Contact margin, clearance, quad separation.
pub(super) const MARGIN: Rule = Rule::closed(0.0, 1.0, "m");
pub(super) const TIME_LIMIT: Rule = Rule::above(0.0, 86_400.0, "s");
pub(super) const ROBUSTNESS_WEIGHT: Rule = Rule::closed(0.0, 100.0, "1/s²");
pub(super) const GOAL_WEIGHT: Rule = Rule::closed(0.0, 100.0, "");
pub(super) const SIGMA_POSITION: Rule = Rule::closed(0.0, 1.0, "m");
pub(super) const SIGMA_VELOCITY: Rule = Rule::closed(0.0, 10.0, "m/s");
pub(super) const SIGMA_RELATIVE: Rule = Rule::closed(0.0, 1.0, "");
pub(super) const OFFSET: Rule = Rule::closed(-10.0, 10.0, "m");

/// The ranges of a quad state `[x, y, θ, ẋ, ẏ, θ̇]`.
pub(super) const QUAD_STATE: [Rule; 6] =
    [COORDINATE, COORDINATE, ANGLE, SPEED, SPEED, ANGULAR_SPEED];
/// The ranges of a ball state `[x, y, ẋ, ẏ]`.
pub(super) const BALL_STATE: [Rule; 4] = [COORDINATE, COORDINATE, SPEED, SPEED];

/// A bound as a person writes it: `1000`, `0.001`, `1e-6`, `1.5707963`.
pub(super) fn short(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e6 {
        format!("{}", v as i64)
    } else if v.abs() < 1e-3 || v.abs() >= 1e6 {
        format!("{v:e}")
    } else {
        let t = format!("{v:.7}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}
