//! Scenario files (TOML, `shared/spec/scenario-format.md`).
//!
//! A scenario is a task: the bodies, where they start, where the balls must
//! end up, the time limits, optional solver knobs ([`PlanSettings`]), how
//! candidates are tried under perturbation ([`RobustnessSettings`]) and an
//! optional fixed impact sequence. [`load`] / [`parse`] read the file in
//! three passes:
//!
//! 1. the toml crate parses it into a document whose keys and values carry
//!    their spans (a syntax error, or a key or table given twice, is an
//!    error at its line and column);
//! 2. [`reader`] walks the document table by table into its raw shape
//!    ([`raw`]): unknown keys, missing
//!    keys and wrong types are errors that name the field path
//!    (`quads[0].mass`), the value as written and the line;
//! 3. [`validate`] checks every number's range and the values against each
//!    other, and builds the typed [`Scenario`], or returns one
//!    [`ScenarioError`] that names the file, the field, the value and what
//!    was expected.
//!
//! Parameters are resolved with this precedence: a key given in a
//! `[[quads]]` / `[[balls]]` table, else the same key in `[quad_defaults]` /
//! `[ball_defaults]`, else the defaults of `shared/spec/physics.md`
//! ([`sim::Model::default`] and friends).

mod raw;
mod reader;
mod validate;

use std::path::{Path, PathBuf};

use control::{LoopSettings, ReplanRule, RobustnessSettings};
use serde::Serialize;
use task::{ContactMode, Impact, Task};
use toml::de::DeTable;
use trajopt::{CollocationSettings, StepMode};

use reader::{line_column, Source};
use task::keys;

pub use task::keys::MAX_KNOT_BODIES;
pub use task::ranges::MAX_CONTROL_RATE;
pub use task::{MAX_BALLS, MAX_QUADS};
/// Largest `plan.knots` ([`task::keys::KNOTS`]).
pub const MAX_KNOTS: usize = task::keys::KNOTS.max;
/// Largest `plan.max_impacts` ([`task::keys::MAX_IMPACTS`]).
pub const MAX_IMPACTS: usize = task::keys::MAX_IMPACTS.max;
/// Largest `plan.candidates` ([`task::keys::CANDIDATES`]).
pub const MAX_CANDIDATES: usize = task::keys::CANDIDATES.max;
/// Largest number of control samples of a plan's horizon,
/// `task.duration_max × plan.control_rate`: TVLQR keeps a gain (and a
/// Riccati matrix) per sample and quad, 384 bytes each, so 10⁵ samples
/// hold 38 MB per quad.
pub const MAX_CONTROL_SAMPLES: f64 = 100_000.0;
/// Largest number of logged numbers of a `simulate` run, `--duration ×
/// plan.control_rate × (8 quads + 4 balls)` (a state and an input per quad,
/// a state per ball, per sample): 10⁷ numbers are 80 MB in memory and
/// about 200 MB of JSON.
pub const MAX_LOG_NUMBERS: f64 = 10_000_000.0;
/// Largest scenario file [`load`] reads, bytes (1 MiB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// A validated scenario: the task, solver knobs and an optional sequence.
#[derive(Debug, Clone, Serialize)]
pub struct Scenario {
    /// The file it was read from, as given.
    pub path: PathBuf,
    /// Its name: non-empty, letters, digits, `-` and `_`.
    pub name: String,
    /// Free text, if given.
    pub description: Option<String>,
    /// The task: physics (physics.md defaults, then `[world]`,
    /// `[quad_defaults]` / `[ball_defaults]`, then per-body keys), the start
    /// (no bodies overlapping, none touching the ground), the goals and the
    /// duration window.
    pub task: Task,
    /// Solver knobs.
    pub plan: PlanSettings,
    /// How candidates are tried under perturbation.
    pub robustness: RobustnessSettings,
    /// A fixed impact sequence (the seed paper's mode); `None` = the
    /// sequencer chooses.
    pub sequence: Option<Vec<Impact>>,
    /// The `[juggle]` table (`volley juggle`; defaults when absent).
    pub juggle: control::JuggleSettings,
}

/// Solver knobs (`[plan]`), all optional in the file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PlanSettings {
    /// N, the number of knot intervals of the collocation (default 80, 2..=2000: at least one interior knot for an impact).
    pub knots: usize,
    /// Lower bound on each time step, s (default 0.005).
    pub h_min: f64,
    /// Upper bound on each time step, s (default 0.08).
    pub h_max: f64,
    /// Impact budget of the sequencer (default 8, ≤ 64).
    pub max_impacts: usize,
    /// K, how many impact sequences are tried and ranked (default 5, 1..=64).
    pub candidates: usize,
    /// TVLQR update rate in simulation, Hz (default 200, ≤ 100 000).
    pub control_rate: f64,
    /// When to replan (default [`ReplanRule::Round`]).
    pub replan: ReplanRule,
    /// Fraction of each goal (and velocity) tolerance that plans keep clear
    /// of the box edge, in [0, 1) (default 0.25).
    pub goal_margin: f64,
    /// Where planned impacts meet the top face (default [`ContactMode::Free`]).
    pub contact: ContactMode,
    /// A free contact point stays this far inside the face's ends, m (default 0.05).
    pub contact_margin: f64,
    /// Planned quad rectangles stay at least this far apart, m (default 0.05; 0 = off).
    pub quad_separation: f64,
    /// Between its planned impacts a ball stays this far from every quad and
    /// every other ball, m (default 0.02; 0 = off).
    pub clearance: f64,
    /// Wall-clock budget of the whole `plan`, s (default 120).
    pub time_limit: f64,
    /// Weight of the NLP's robustness term (the squared final free flights
    /// of the balls), 1/s² (default 0 = off). Not in
    /// `shared/spec/scenario-format.md` yet: see the README.
    pub robustness_weight: f64,
    /// Weight of the NLP's goal-centring cost (each ball's squared final
    /// distance from its goal's centre over its tolerance squared;
    /// dimensionless). Not in `shared/spec/scenario-format.md`: see the README.
    pub goal_weight: f64,
    /// Time-step freedom of the collocation. Not a file key (the format
    /// has none): the command line's `--steps` sets it (default: one step
    /// per interval, the seed paper's).
    pub steps: StepMode,
}

impl Default for PlanSettings {
    fn default() -> Self {
        Self {
            knots: keys::KNOTS.default,
            h_min: keys::H_MIN.default,
            h_max: keys::H_MAX.default,
            max_impacts: keys::MAX_IMPACTS.default,
            candidates: keys::CANDIDATES.default,
            control_rate: 200.0,
            replan: ReplanRule::Round,
            goal_margin: keys::GOAL_MARGIN.default,
            contact: keys::CONTACT,
            contact_margin: keys::CONTACT_MARGIN.default,
            quad_separation: keys::QUAD_SEPARATION.default,
            clearance: keys::CLEARANCE.default,
            time_limit: 120.0,
            robustness_weight: keys::ROBUSTNESS_WEIGHT.default,
            goal_weight: keys::GOAL_WEIGHT.default,
            steps: StepMode::PerInterval,
        }
    }
}

impl PlanSettings {
    /// The collocation settings these knobs give.
    pub fn collocation(&self) -> CollocationSettings {
        CollocationSettings {
            knots: self.knots,
            h_min: self.h_min,
            h_max: self.h_max,
            goal_margin: self.goal_margin,
            contact: self.contact,
            contact_margin: self.contact_margin,
            clearance: self.clearance,
            quad_separation: self.quad_separation,
            robustness_weight: self.robustness_weight,
            goal_weight: self.goal_weight,
            steps: self.steps,
            ..CollocationSettings::default()
        }
    }

    /// The closed-loop settings these knobs give (`realtime` off).
    pub fn closed_loop(&self) -> LoopSettings {
        LoopSettings {
            control_rate: self.control_rate,
            replan: self.replan,
            ..LoopSettings::default()
        }
    }
}

/// Why a scenario could not be loaded. Every variant renders as one line
/// that starts with the file name.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ScenarioError {
    /// The file could not be read.
    #[error("{}: cannot read: {error}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is larger than [`MAX_FILE_BYTES`].
    #[error("{}: cannot read: larger than {limit} bytes: expected a scenario file of at most 1 MiB", .path.display())]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// The limit, bytes.
        limit: u64,
    },
    /// The text is not TOML.
    #[error("{}: TOML syntax error at line {line}, column {column}: {message}", .path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column (characters).
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// The TOML does not have the scenario's shape: unknown key, missing
    /// key, wrong type.
    #[error("{}: {message}{}", .path.display(), location(*.line, *.column))]
    Schema {
        /// The file.
        path: PathBuf,
        /// Field path of the offending key or value, e.g. `quads[0].speed`.
        field: String,
        /// What is wrong.
        message: String,
        /// 1-based line, when known.
        line: Option<usize>,
        /// 1-based column, when known.
        column: Option<usize>,
    },
    /// A value is out of its range or inconsistent with another.
    #[error("{}: {field}{}: expected {expected}", .path.display(), value_suffix(.value))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// Field path, e.g. `quads[0].thrust_max`.
        field: String,
        /// The offending value as written back, if there is one.
        value: Option<String>,
        /// What was expected (and, where useful, what was found).
        expected: String,
    },
    /// Two bodies (or a body and the ground) overlap at the start.
    #[error("{}: {first} and {second} overlap (signed distance {distance:.4} m): expected {expected}", .path.display())]
    Overlap {
        /// The file.
        path: PathBuf,
        /// First body, e.g. `quads[0].start`.
        first: String,
        /// Second body, e.g. `balls[0].start` or `the ground (world.ground = 0.0)`.
        second: String,
        /// Their signed distance (≤ 0), m.
        distance: f64,
        /// What was expected.
        expected: String,
    },
}

fn location(line: Option<usize>, column: Option<usize>) -> String {
    match (line, column) {
        (Some(l), Some(c)) => format!(" (line {l}, column {c})"),
        _ => String::new(),
    }
}

fn value_suffix(value: &Option<String>) -> String {
    value
        .as_ref()
        .map(|v| format!(" = {v}"))
        .unwrap_or_default()
}

/// Reads and validates the scenario file at `path`.
pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
    let read_err = |error| ScenarioError::Read {
        path: path.to_path_buf(),
        error,
    };
    // Only a regular file, never more than the cap, never blocking (a FIFO).
    let text = match crate::input::read_capped(path, MAX_FILE_BYTES, "scenario") {
        Ok(text) => text,
        Err(crate::input::InputError::Io(error)) => return Err(read_err(error)),
        Err(crate::input::InputError::TooLarge { .. }) => {
            return Err(ScenarioError::TooLarge {
                path: path.to_path_buf(),
                limit: MAX_FILE_BYTES,
            })
        }
        Err(e) => return Err(read_err(std::io::Error::other(e.to_string()))),
    };
    parse(&text, path)
}

/// Validates the scenario `text`; `path` names it in errors and in
/// [`Scenario::path`].
pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
    let doc = DeTable::parse(text).map_err(|e| {
        let span = e.span();
        let (line, column) = span
            .as_ref()
            .and_then(|s| line_column(text, s.start))
            .unwrap_or((1, 1));
        // A key or table given twice: name it (from the error's span).
        let message = match span.as_ref().and_then(|s| reader::duplicate(text, s)) {
            Some((_, what)) if e.message().starts_with("duplicate key") => what,
            _ => one_line(e.message()),
        };
        ScenarioError::Syntax {
            path: path.to_path_buf(),
            line,
            column,
            message,
        }
    })?;
    let src = Source { text, path };
    let raw = raw::read(src, doc.get_ref())?;
    validate::Validator { path }.scenario(raw)
}

fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

impl Scenario {
    /// The model of the scenario's bodies.
    pub fn model(&self) -> &sim::Model {
        &self.task.model
    }

    /// One line: name, bodies, impacts, time limit and grid, e.g.
    /// `paper-single-ball: 1 quad, 1 ball, 3 fixed impacts, T <= 4 s, N = 80`.
    pub fn summary(&self) -> String {
        let plural =
            |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
        let impacts = match &self.sequence {
            Some(seq) => plural(seq.len(), "fixed impact", "fixed impacts"),
            None => format!(
                "up to {} (sequencer, K = {})",
                plural(self.plan.max_impacts, "impact", "impacts"),
                self.plan.candidates
            ),
        };
        let time = if self.task.duration_min > 0.0 {
            format!(
                "{} <= T <= {} s",
                self.task.duration_min, self.task.duration_max
            )
        } else {
            format!("T <= {} s", self.task.duration_max)
        };
        format!(
            "{}: {}, {}, {}, {}, N = {}",
            self.name,
            plural(self.task.model.quads.len(), "quad", "quads"),
            plural(self.task.model.balls.len(), "ball", "balls"),
            impacts,
            time,
            self.plan.knots
        )
    }
}

#[cfg(test)]
mod tests;
