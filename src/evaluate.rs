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

use control::robustness::{trials, Plant, Robustness, Trial};
use control::ControlError;
use control::{ActivePlan, LoopProblem, LoopRun};
use serde::{Deserialize, Serialize};
use sim::hybrid::EventKind;
use task::Impact;
use trajopt::{Trajectory, WarmStart};

use crate::plan::{PlanningDoc, PLAN_FORMAT};
use crate::scenario::Scenario;

/// The `format` key of an evaluation document.
pub const EVALUATION_FORMAT: &str = "volley-evaluation/1";

/// Largest plan file `evaluate` reads, bytes (256 MiB).
pub const MAX_PLAN_BYTES: u64 = 256 << 20;

/// Why a plan file cannot be evaluated (bad input: exit 2).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EvaluateError {
    /// The file could not be read.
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

#[derive(Deserialize)]
struct SavedCandidate {
    sequence: Vec<Impact>,
}

/// The parts of plan.json that `evaluate` needs (other keys are ignored).
#[derive(Deserialize)]
struct SavedPlan {
    format: String,
    scenario: String,
    chosen: Option<usize>,
    candidates: Vec<SavedCandidate>,
    trajectory: Option<Trajectory>,
    planning: Option<PlanningDoc>,
    point: Option<WarmStart>,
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

/// Reads and checks the plan document at `path`.
///
/// # Errors
/// A file that cannot be read, is not JSON, is not a `volley-plan/1`
/// document, or lacks or has inconsistent chosen-plan data.
pub fn load_plan(path: &Path) -> Result<LoadedPlan, EvaluateError> {
    use std::io::Read as _;
    let read_err = |error| EvaluateError::Read {
        path: path.to_path_buf(),
        error,
    };
    let not = |reason: String| EvaluateError::NotAPlan {
        path: path.to_path_buf(),
        reason,
    };
    let file = std::fs::File::open(path).map_err(read_err)?;
    let mut text = String::new();
    file.take(MAX_PLAN_BYTES + 1)
        .read_to_string(&mut text)
        .map_err(read_err)?;
    if text.len() as u64 > MAX_PLAN_BYTES {
        return Err(not("larger than 256 MiB".into()));
    }
    let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
        not(format!(
            "not JSON ({e}, line {}, column {})",
            e.line(),
            e.column()
        ))
    })?;
    match value.get("format").and_then(|f| f.as_str()) {
        Some(PLAN_FORMAT) => {}
        Some(other) => return Err(not(format!("format = {other:?}, expected {PLAN_FORMAT:?}"))),
        None => return Err(not(format!("no \"format\": {PLAN_FORMAT:?} key"))),
    }
    let saved: SavedPlan =
        serde_json::from_value(value).map_err(|e| not(format!("malformed ({e})")))?;
    debug_assert_eq!(saved.format, PLAN_FORMAT);
    let chosen = saved
        .chosen
        .ok_or_else(|| not("no chosen plan (\"chosen\" is null)".into()))?;
    let sequence = saved
        .candidates
        .get(chosen)
        .ok_or_else(|| not(format!("chosen = {chosen}, but there is no such candidate")))?
        .sequence
        .clone();
    let trajectory = saved
        .trajectory
        .ok_or_else(|| not("no trajectory".into()))?;
    let planning = saved
        .planning
        .ok_or_else(|| not("no \"planning\" (written by an older volley?)".into()))?;
    let point = saved.point.ok_or_else(|| not("no \"point\"".into()))?;
    let (nq, nb) = (
        planning.task.model.quads.len(),
        planning.task.model.balls.len(),
    );
    let n = planning.collocation.knots;
    // The point's layout: its clearance groups' separating lines and, with
    // per-segment steps, the step ties are part of it.
    let layout = trajopt::layout::Layout::new(n, nq, nb, &sequence)
        .with_step_ties(planning.collocation.steps == trajopt::StepMode::PerSegment)
        .with_groups(&point.groups);
    let fits = trajectory.t.len() == n + 1
        && trajectory.quads.len() == nq
        && trajectory.balls.len() == nb
        && trajectory.quads.iter().all(|q| q.len() == n + 1)
        && trajectory.inputs.iter().all(|u| u.len() == n + 1)
        && trajectory.balls.iter().all(|b| b.len() == n + 1)
        && trajectory.impacts.len() == sequence.len()
        && point.x.len() == layout.len()
        && point.z_lower.len() == layout.len()
        && point.z_upper.len() == layout.len()
        && sequence
            .iter()
            .all(|m| m.quad < nq && m.ball < nb && (1..n).contains(&m.knot));
    if !fits {
        return Err(not(
            "its trajectory, point and sequence do not fit its planning settings".into(),
        ));
    }
    let first = ActivePlan::from_parts(trajectory, point, &sequence, 0.0);
    Ok(LoadedPlan {
        name: saved.scenario,
        planning,
        sequence,
        first,
    })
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
}

impl TrialDoc {
    fn of(seed: u64, run: &LoopRun) -> Self {
        Self {
            seed,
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
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// Runs `plan` in the scenario's world (`trials = 1`) or in `trials` worlds
/// drawn around it, concurrently; the run ends by the scenario's time limit
/// after `started`. With `blind`, every re-plan keeps the restitution the
/// plan was made for, instead of the one each ball's impacts show
/// ([`control::estimate`]).
///
/// # Errors
/// A closed loop that cannot run at all.
pub fn evaluate(
    plan: &LoadedPlan,
    scenario: &Scenario,
    trials_wanted: usize,
    started: Instant,
    blind: bool,
) -> Result<EvaluationDoc, ControlError> {
    let p = &plan.planning;
    let loop_settings = control::LoopSettings {
        estimate_restitution: p.closed_loop.estimate_restitution && !blind,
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
    };
    let runs: Vec<Trial> = if trials_wanted <= 1 {
        let run = control::closed_loop::run(problem, plan.first.clone())?;
        vec![Trial {
            seed: scenario.robustness.seed,
            run,
        }]
    } else {
        let settings = control::RobustnessSettings {
            trials: trials_wanted,
            ..scenario.robustness
        };
        trials(problem, &world, &plan.first, &settings)?
    };
    let summary = Robustness::of(&runs);
    Ok(EvaluationDoc {
        format: EVALUATION_FORMAT,
        plan: plan.name.clone(),
        scenario: scenario.name.clone(),
        trials: runs.iter().map(|t| TrialDoc::of(t.seed, &t.run)).collect(),
        achieved: summary.achieved,
        rate: summary.rate,
        lower_bound: summary.lower_bound,
        cut_off: summary.cut_off,
    })
}
