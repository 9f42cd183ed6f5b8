//! The range of every number of a task and of the scenario format (README,
//! "Input ranges"): beyond them a task is not a physical task this planner
//! is for, and its numbers could make the solvers run without end. The
//! scenario reader, [`crate::Task::validate`] (the NLP's and the
//! sequencer's check) and the plan reader use these same rules.

/// Highest control rate of a closed loop, Hz.
pub const MAX_CONTROL_RATE: f64 = 100_000.0;

/// The range of one number of the format: bounds, open or closed, and a
/// unit. Every number of a scenario has one (README, "Ranges"): beyond
/// them a task is not a physical task this planner is for, and its numbers
/// could make the solvers run without end.
#[derive(Debug, Clone, Copy)]
pub struct Rule {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
    unit: &'static str,
}

impl Rule {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
            hi_open: false,
            unit,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
            hi_open: false,
            unit,
        }
    }

    /// `[lo, hi)`.
    pub const fn below(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: false,
            hi,
            hi_open: true,
            unit,
        }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64, unit: &'static str) -> Self {
        Self {
            lo,
            lo_open: true,
            hi,
            hi_open: true,
            unit,
        }
    }

    /// Whether `v` is finite and inside the range.
    pub fn holds(self, v: f64) -> bool {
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

    /// What the range expects, in words: `a number in (0, 100] m/s²`.
    pub fn expected(self) -> String {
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
pub const GRAVITY: Rule = Rule::above(0.0, 100.0, "m/s²");
/// Positions (starts, goals, the ground), per axis.
pub const COORDINATE: Rule = Rule::closed(-1e3, 1e3, "m");
/// Velocities, per axis.
pub const SPEED: Rule = Rule::closed(-1e2, 1e2, "m/s");
/// A quad's pitch.
pub const ANGLE: Rule = Rule::closed(-PI, PI, "rad");
/// A quad's rate of pitch.
pub const ANGULAR_SPEED: Rule = Rule::closed(-1e2, 1e2, "rad/s");
/// Masses of quads and balls.
pub const MASS: Rule = Rule::closed(1e-3, 1e3, "kg");
/// A quad's moment of inertia.
pub const INERTIA: Rule = Rule::closed(1e-6, 1e3, "kg·m²");
/// Arms, half-widths, half-heights and radii.
pub const SIZE: Rule = Rule::closed(1e-3, 10.0, "m");
/// A rotor's thrust bound.
pub const THRUST: Rule = Rule::above(0.0, 1e3, "N");
/// A quad's pitch bound: below π/2, where the thrust has no vertical part.
pub const PITCH_MAX: Rule = Rule::open(0.0, PI / 2.0, "rad");
/// A ball's coefficient of restitution.
pub const RESTITUTION: Rule = Rule::above(0.0, 1.0, "");
/// Half-width of a goal box.
pub const TOLERANCE: Rule = Rule::above(0.0, 1e3, "m");
/// Half-width of a goal velocity box.
pub const VELOCITY_TOLERANCE: Rule = Rule::above(0.0, 1e2, "m/s");
/// The longest final time.
pub const DURATION: Rule = Rule::above(0.0, 600.0, "s");
/// The shortest final time.
pub const DURATION_MIN: Rule = Rule::closed(0.0, 600.0, "s");
/// Bounds on a collocation time step.
pub const STEP: Rule = Rule::closed(1e-4, 10.0, "s");
/// A closed loop's control rate.
pub const CONTROL_RATE: Rule = Rule::closed(1.0, MAX_CONTROL_RATE, "Hz");
/// A fraction of a tolerance (`goal_margin`).
pub const FRACTION: Rule = Rule::below(0.0, 1.0, "");
/// Contact margin, clearance, quad separation.
pub const MARGIN: Rule = Rule::closed(0.0, 1.0, "m");
/// A command's wall-clock budget.
pub const TIME_LIMIT: Rule = Rule::above(0.0, 86_400.0, "s");
/// The NLP's robustness weight.
pub const ROBUSTNESS_WEIGHT: Rule = Rule::closed(0.0, 100.0, "1/s²");
/// The NLP's goal-centring weight.
pub const GOAL_WEIGHT: Rule = Rule::closed(0.0, 100.0, "");
/// A perturbed world's start-position σ.
pub const SIGMA_POSITION: Rule = Rule::closed(0.0, 1.0, "m");
/// A perturbed world's start-velocity σ.
pub const SIGMA_VELOCITY: Rule = Rule::closed(0.0, 10.0, "m/s");
/// A perturbed world's relative σ (restitution, thrust).
pub const SIGMA_RELATIVE: Rule = Rule::closed(0.0, 1.0, "");
/// `[juggle] horizon`: how far ahead a juggle window looks.
pub const JUGGLE_HORIZON: Rule = Rule::closed(0.1, 60.0, "s");
/// A pinned contact offset along a top face.
pub const OFFSET: Rule = Rule::closed(-10.0, 10.0, "m");

/// The ranges of a quad state `[x, y, θ, ẋ, ẏ, θ̇]`.
pub const QUAD_STATE: [Rule; 6] = [COORDINATE, COORDINATE, ANGLE, SPEED, SPEED, ANGULAR_SPEED];
/// The ranges of a ball state `[x, y, ẋ, ẏ]`.
pub const BALL_STATE: [Rule; 4] = [COORDINATE, COORDINATE, SPEED, SPEED];

/// A bound as a person writes it: `1000`, `0.001`, `1e-6`, `1.5707963`.
pub fn short(v: f64) -> String {
    if v == v.trunc() && v.abs() < 1e6 {
        format!("{}", v as i64)
    } else if v.abs() < 1e-3 || v.abs() >= 1e6 {
        format!("{v:e}")
    } else {
        let t = format!("{v:.7}");
        t.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A number as a file would write it (`nan`, `inf`, `-1.0`, `0.005`).
pub fn fmt_num(v: f64) -> String {
    if v.is_nan() {
        "nan".to_string()
    } else if v.is_infinite() {
        if v > 0.0 { "inf" } else { "-inf" }.to_string()
    } else {
        format!("{v:?}")
    }
}
