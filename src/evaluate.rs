//! `volley evaluate`: a saved plan run in another world.
//!
//! The chosen plan of a `plan.json` (its sequence, trajectory and
//! primal–dual point, and how it was made: `planning`) is tracked in the
//! world a scenario describes: the scenario's bodies (their masses,
//! restitutions, ...) and starts are the truth, while the planner keeps
//! the plan's own task and settings for every re-plan, as `plan` did. With
//! `--trials N > 1`, N worlds are drawn around the scenario's per its
//! `[robustness]` table ([`control::robustness`]). The document is
//! plan-format.md's `volley-evaluation/1`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use control::robustness::{trials_with, Plant, Robustness, Trial};
use control::ControlError;
use control::{ActivePlan, LoopProblem};
use serde::Serialize;
use sim::hybrid::EventKind;
use task::Impact;

use crate::plan::PlanningDoc;
use crate::scenario::Scenario;

/// The `format` key of an evaluation document.
pub const EVALUATION_FORMAT: &str = "volley-evaluation/1";

pub use crate::plan_file::MAX_PLAN_BYTES;

/// Why a plan file cannot be evaluated (bad input: exit 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluateError {
    /// The file could not be read (or is not a regular file).
    #[error("{}: cannot read: {error}", .path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The file is not a plan document Volley wrote.
    #[error("{}: not a volley plan: {reason}", .path.display())]
    NotAPlan {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A field of the plan is out of its range or inconsistent with another.
    #[error("{}: {field} = {value}: expected {expected}", .path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The field's JSON path, e.g. `planning.closed_loop.control_rate`.
        field: String,
        /// Its value as read.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// The plan's bodies are not the scenario's.
    #[error("{}: its bodies do not match {}: {what}", .plan.display(), .scenario.display())]
    Mismatch {
        /// The plan file.
        plan: PathBuf,
        /// The scenario file.
        scenario: PathBuf,
        /// How they differ.
        what: String,
    },
}

/// A saved plan, checked and ready to run.
#[derive(Debug, Clone)]
pub struct LoadedPlan {
    /// The plan's scenario name.
    pub name: String,
    /// How it was made.
    pub planning: PlanningDoc,
    /// The chosen candidate's sequence.
    pub sequence: Vec<Impact>,
    /// The chosen plan, from time 0.
    pub first: ActivePlan,
}

/// Reads and checks the plan document at `path`: every field the run uses
/// is range-checked as a scenario's would be ([`crate::plan_file`]).
///
/// # Errors
/// A file that cannot be read, is not a regular file, is too large, is not
/// JSON, is not a `volley-plan/1` document, or has a field out of range or
/// inconsistent with the others.
pub fn load_plan(path: &Path) -> Result<LoadedPlan, EvaluateError> {
    crate::plan_file::load(path)
}

/// Checks that the scenario has the plan's bodies (as many quads and balls).
///
/// # Errors
/// [`EvaluateError::Mismatch`] saying how they differ.
pub fn check_bodies(
    plan: &LoadedPlan,
    plan_path: &Path,
    scenario: &Scenario,
) -> Result<(), EvaluateError> {
    let (pq, pb) = (
        plan.planning.task.model.quads.len(),
        plan.planning.task.model.balls.len(),
    );
    let (sq, sb) = (
        scenario.task.model.quads.len(),
        scenario.task.model.balls.len(),
    );
    if (pq, pb) != (sq, sb) {
        return Err(EvaluateError::Mismatch {
            plan: plan_path.to_path_buf(),
            scenario: scenario.path.clone(),
            what: format!("the plan has {pq} quads and {pb} balls, the scenario {sq} and {sb}"),
        });
    }
    Ok(())
}

/// One trial of an evaluation (plan-format.md).
#[derive(Debug, Clone, Serialize)]
pub struct TrialDoc {
    /// The trial's seed (the scenario's `[robustness] seed` for the world as given).
    pub seed: u64,
    /// Whether the task was achieved in it.
    pub achieved: bool,
    /// Why not.
    pub failure: Option<String>,
    /// Per ball, its distance from its goal at the final time, m.
    pub ball_errors: Vec<f64>,
    /// Quad–ball impacts that happened.
    pub impacts: usize,
    /// Whether the time limit stopped it before its end (an extra key,
    /// absent when false): such a trial is not counted in the rate.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub cut_off: bool,
    /// Wall-clock seconds of its closed loop (an extra key).
    pub seconds: f64,
    /// Its re-plans, where the time went (an extra key).
    pub replans: Vec<ReplanTime>,
}

/// Where a re-plan's time went (an extra key of a trial).
#[derive(Debug, Clone, Serialize)]
pub struct ReplanTime {
    /// Simulated time of the re-plan, s.
    pub t: f64,
    /// How it was made: `"sensitivity"`, `"warm"` or `"cold"`.
    pub path: control::ReplanPath,
    /// IPOPT iterations (0 for a sensitivity correction).
    pub iterations: usize,
    /// Wall-clock seconds at the re-plan instant.
    pub seconds: f64,
    /// Why a correction solved ahead was not taken, when one was refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

impl TrialDoc {
    fn of(trial: &Trial) -> Self {
        let run = &trial.run;
        Self {
            seed: trial.seed,
            seconds: trial.seconds,
            replans: run
                .replans
                .iter()
                .map(|r| ReplanTime {
                    t: r.t,
                    path: r.path,
                    iterations: r.iterations,
                    seconds: r.seconds,
                    refused: r.refused.clone(),
                })
                .collect(),
            achieved: run.verdict.achieved,
            failure: run.verdict.failure.clone(),
            ball_errors: run.verdict.ball_errors.clone(),
            impacts: run
                .log
                .events
                .iter()
                .filter(|e| e.kind == EventKind::QuadBall)
                .count(),
            cut_off: run.out_of_time.is_some(),
        }
    }
}

/// The evaluation document (plan-format.md, `volley-evaluation/1`).
#[derive(Debug, Clone, Serialize)]
pub struct EvaluationDoc {
    /// [`EVALUATION_FORMAT`].
    pub format: &'static str,
    /// The plan's scenario name.
    pub plan: String,
    /// The scenario it was run in.
    pub scenario: String,
    /// Every trial, in order.
    pub trials: Vec<TrialDoc>,
    /// Trials achieved.
    pub achieved: usize,
    /// `achieved` over the trials that ran to their end.
    pub rate: f64,
    /// The Wilson 95 % lower bound of the rate.
    pub lower_bound: f64,
    /// Trials the time limit stopped before their end (an extra key,
    /// absent when 0).
    #[serde(skip_serializing_if = "is_zero")]
    pub cut_off: usize,
    /// Why a re-plan of some trial could not run for a reason of the
    /// environment (IPOPT or Volley's KKT solver not available), if one
    /// could not ([`environment_failure`]); not written.
    #[serde(skip)]
    pub environment: Option<String>,
}

/// The error texts of a re-plan that could not run because the
/// environment is broken, not because of the plan or the world: the KKT
/// solver's stub did not load, or IPOPT could not make a problem.
const ENVIRONMENT_ERRORS: [&str; 2] = [
    "KKT solver could not be loaded",
    "IPOPT could not create the problem",
];

/// Why the evaluation does not stand for the plan because the environment
/// broke under it (a re-plan failed for a reason of the machine, not of
/// the plan): the command must then fail (exit 1) rather than report the
/// trials.
pub fn environment_failure(doc: &EvaluationDoc) -> Option<&str> {
    doc.environment.as_deref()
}

/// The first re-plan error of `runs` that is the environment's.
fn environment_error(runs: &[Trial]) -> Option<String> {
    runs.iter()
        .flat_map(|t| &t.run.replans)
        .filter_map(|r| r.error.as_deref())
        .find(|e| ENVIRONMENT_ERRORS.iter().any(|needle| e.contains(needle)))
        .map(str::to_owned)
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// How an evaluation's closed loop may differ from the plan's own
/// settings (`volley evaluate`'s flags).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Overrides {
    /// Every re-plan keeps the restitution the plan was made for, instead
    /// of the one each ball's impacts show ([`control::estimate`]).
    pub blind: bool,
    /// Re-plans are solved at their instant, never ahead and corrected
    /// ([`control::LoopSettings::advanced_step`] off).
    pub no_advanced_step: bool,
    /// A re-plan takes effect only after its measured time
    /// ([`control::LoopSettings::realtime`] on).
    pub realtime: bool,
}

/// Runs `plan` in the scenario's world (`trials = 1`) or in `trials` worlds
/// drawn around it, concurrently; the run ends by the scenario's time limit
/// after `started`; the plan's closed-loop settings as `overrides` change
/// them.
///
/// # Errors
/// A closed loop that cannot run at all.
pub fn evaluate(
    plan: &LoadedPlan,
    scenario: &Scenario,
    trials_wanted: usize,
    started: Instant,
    overrides: Overrides,
) -> Result<EvaluationDoc, ControlError> {
    let p = &plan.planning;
    let loop_settings = control::LoopSettings {
        estimate_restitution: p.closed_loop.estimate_restitution && !overrides.blind,
        advanced_step: p.closed_loop.advanced_step && !overrides.no_advanced_step,
        realtime: p.closed_loop.realtime || overrides.realtime,
        ..p.closed_loop.clone()
    };
    let deadline = started + std::time::Duration::from_secs_f64(scenario.plan.time_limit);
    let world = Plant {
        model: scenario.task.model.clone(),
        start: scenario.task.start.clone(),
        thrust_noise: None,
    };
    let problem = LoopProblem {
        task: &p.task,
        collocation: &p.collocation,
        ipopt: &p.ipopt,
        settings: &loop_settings,
        deadline: Some(deadline),
        plant: Some(&world),
        lead: 0.0,
        stop: None,
        book: None,
    };
    let runs: Vec<Trial> = if trials_wanted <= 1 {
        let clock = std::time::Instant::now();
        let run = control::closed_loop::run(problem, plan.first.clone())?;
        vec![Trial {
            seed: scenario.robustness.seed,
            run,
            seconds: clock.elapsed().as_secs_f64(),
        }]
    } else {
        let settings = control::RobustnessSettings {
            trials: trials_wanted,
            ..scenario.robustness
        };
        // Each trial's samples are dropped as soon as it has run: 10,000
        // trials hold their verdicts, not their logs.
        trials_with(
            problem,
            &world,
            &plan.first,
            &settings,
            Trial::without_samples,
        )?
    };
    let summary = Robustness::of(&runs);
    Ok(EvaluationDoc {
        format: EVALUATION_FORMAT,
        plan: plan.name.clone(),
        scenario: scenario.name.clone(),
        trials: runs.iter().map(TrialDoc::of).collect(),
        achieved: summary.achieved,
        rate: summary.rate,
        lower_bound: summary.lower_bound,
        cut_off: summary.cut_off,
        environment: environment_error(&runs),
    })
}
