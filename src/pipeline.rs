//! The candidate pipeline: every proposed impact sequence is optimized,
//! run in closed loop, tried under perturbation, and ranked.
//!
//! A [`Proposal`] is a sequence with where it came from (a scenario's fixed
//! `[sequence]`, the sequencer's MILP or graph search, the round-robin
//! baseline), the sequencer's cost of it and its abstract solution (the
//! NLP's initial guess). [`evaluate`] takes them concurrently on every core
//! (rayon; each IPOPT solve owns its state, `trajopt::ipopt`), within one
//! wall-clock deadline for the whole run: a candidate whose turn comes
//! after the deadline is listed as cut off, with why; a solve or a closed
//! loop running at the deadline is stopped by IPOPT's CPU-time limit and
//! the loop's deadline, and reported as such.
//!
//! # Ranking
//!
//! Candidates are ranked, best first, by
//!
//! 1. achieved in closed loop (the nominal world) first;
//! 2. with `[robustness] trials > 0`, the Wilson 95 % lower bound of the
//!    success rate over the perturbed trials (larger first; only achieved
//!    candidates get trials);
//! 3. the smallest margin of any ball inside its goal box at the final
//!    time (`trajopt::Verdict::goal_margin`, larger first), in whole
//!    millimetres: every plan ends its balls near the edge of their boxes
//!    shrunk by `goal_margin`, so nominal margins differ by tenths of a
//!    millimetre of tracking error, which must not outrank the objective;
//! 4. the NLP objective (smaller first);
//!
//! and then by the order they were proposed. A candidate's `score` is its
//! primary key as one number, lower better: for an achieved candidate
//! `−lower_bound` when trials ran, else `−goal_margin` (m); for one whose
//! closed loop failed `1000 + ` how far its worst ball ended outside its
//! box (m); for an NLP that did not solve `1000 + ` its worst violation;
//! `1001` for one that could not run or was cut off.

use std::time::{Duration, Instant};

use rayon::prelude::*;
use trajopt::robustness::{trials, Plant, Robustness};
use trajopt::{
    optimize::{optimize_from, Start},
    ActivePlan, CollocationSettings, Impact, IpoptSettings, LoopProblem, LoopRun, LoopSettings,
    Outcome, RobustnessSettings, SequenceGuess, Task,
};

/// Where a sequence came from (plan-format.md, a candidate's `source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The scenario's `[sequence]`.
    Fixed,
    /// The sequencer's MILP.
    Milp,
    /// The sequencer's graph search.
    Graph,
    /// The seed paper's round-robin rule (the baseline).
    RoundRobin,
}

impl Source {
    /// plan-format.md's name.
    pub fn as_str(self) -> &'static str {
        match self {
            Source::Fixed => "fixed",
            Source::Milp => "milp",
            Source::Graph => "graph",
            Source::RoundRobin => "round-robin",
        }
    }
}

/// A sequence to evaluate.
#[derive(Debug, Clone)]
pub struct Proposal {
    /// Its impacts (knots on the collocation grid).
    pub sequence: Vec<Impact>,
    /// Where it came from.
    pub source: Source,
    /// The sequencer's cost of it (`None` for a fixed sequence).
    pub abstract_cost: Option<f64>,
    /// The sequencer's abstract solution, the NLP's initial guess (`None`:
    /// the physics-based guess).
    pub guess: Option<SequenceGuess>,
}

/// What the pipeline runs with.
#[derive(Debug, Clone)]
pub struct PipelineSettings {
    /// The collocation settings of every candidate's NLP.
    pub collocation: CollocationSettings,
    /// The closed loop's settings.
    pub closed_loop: LoopSettings,
    /// IPOPT's settings.
    pub ipopt: IpoptSettings,
    /// The perturbed trials of achieved candidates.
    pub robustness: RobustnessSettings,
    /// The wall-clock budget of the whole evaluation, s.
    pub time_limit: f64,
}

/// How far a candidate got.
#[derive(Debug, Clone)]
pub enum Stage {
    /// Its turn came after the deadline: nothing ran.
    CutOff,
    /// The NLP could not run (the error's sentence).
    Error(String),
    /// The NLP ran; if it solved, the closed loop ran (`run`), and if that
    /// achieved the task, the trials (`robustness`).
    Evaluated {
        /// The NLP's outcome.
        outcome: Box<Outcome>,
        /// The nominal closed-loop run, when the NLP solved.
        run: Option<Box<LoopRun>>,
        /// The trials' summary, when they ran.
        robustness: Option<Robustness>,
    },
}

/// One evaluated candidate.
#[derive(Debug, Clone)]
pub struct Candidate {
    /// What was proposed.
    pub proposal: Proposal,
    /// How far it got.
    pub stage: Stage,
    /// Why it is not achieved (or was not evaluated), if so.
    pub failure: Option<String>,
    /// Its primary ranking key, lower better (module documentation).
    pub score: f64,
    /// Its place in the proposals, the last tie-break.
    pub order: usize,
}

impl Candidate {
    /// Whether its closed loop achieved the task.
    pub fn achieved(&self) -> bool {
        self.run().is_some_and(|r| r.verdict.achieved)
    }

    /// Its NLP outcome, if the NLP ran.
    pub fn outcome(&self) -> Option<&Outcome> {
        match &self.stage {
            Stage::Evaluated { outcome, .. } => Some(outcome),
            _ => None,
        }
    }

    /// Its nominal closed-loop run, if there was one.
    pub fn run(&self) -> Option<&LoopRun> {
        match &self.stage {
            Stage::Evaluated { run, .. } => run.as_deref(),
            _ => None,
        }
    }

    /// Its trials' summary, if they ran.
    pub fn robustness(&self) -> Option<Robustness> {
        match &self.stage {
            Stage::Evaluated { robustness, .. } => *robustness,
            _ => None,
        }
    }

    /// The sort key: (not achieved, −lower bound, −goal margin in whole
    /// millimetres, objective, order).
    fn key(&self) -> (bool, f64, f64, f64, usize) {
        let margin = self
            .run()
            .map_or(f64::NEG_INFINITY, |r| margin_mm(r.verdict.goal_margin));
        let objective = self
            .outcome()
            .map(|o| o.solution.objective)
            .filter(|v| v.is_finite())
            .unwrap_or(f64::INFINITY);
        let bound = self.robustness().map_or(0.0, |r| r.lower_bound);
        (!self.achieved(), -bound, -margin, objective, self.order)
    }
}

/// A goal margin (m) in whole millimetres, rounded down, as ranked.
pub fn margin_mm(margin: f64) -> f64 {
    (margin * 1e3).floor()
}

/// Told of the pipeline's progress (no-op by default), e.g. by a progress bar.
pub trait Progress: Sync {
    /// Candidate `k` is done (evaluated, failed or cut off).
    fn finished(&self, _k: usize, _candidate: &Candidate) {}
}

impl Progress for () {}

/// Evaluates every proposal concurrently and returns the candidates ranked
/// best first (module documentation).
pub fn evaluate(
    task: &Task,
    proposals: Vec<Proposal>,
    settings: &PipelineSettings,
    started: Instant,
    progress: &dyn Progress,
) -> Vec<Candidate> {
    let deadline = started + Duration::from_secs_f64(settings.time_limit);
    let mut candidates: Vec<Candidate> = proposals
        .into_par_iter()
        .enumerate()
        .map(|(k, proposal)| {
            let c = evaluate_one(task, proposal, k, settings, deadline);
            progress.finished(k, &c);
            c
        })
        .collect();
    candidates.sort_by(|a, b| {
        let (ka, kb) = (a.key(), b.key());
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
            .then(ka.4.cmp(&kb.4))
    });
    candidates
}

/// A candidate that stopped before the end of its evaluation.
fn stopped(
    proposal: Proposal,
    order: usize,
    stage: Stage,
    failure: String,
    score: f64,
) -> Candidate {
    Candidate {
        proposal,
        stage,
        failure: Some(failure),
        score,
        order,
    }
}

/// The stage of an NLP that ran, and nothing after it.
fn nlp_only(outcome: Outcome) -> Stage {
    Stage::Evaluated {
        outcome: Box::new(outcome),
        run: None,
        robustness: None,
    }
}

/// The score of a candidate that could not run or was cut off.
const NOT_RUN: f64 = 1e3 + 1.0;

fn evaluate_one(
    task: &Task,
    proposal: Proposal,
    order: usize,
    settings: &PipelineSettings,
    deadline: Instant,
) -> Candidate {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        let why = format!(
            "cut off: the time limit ({} s) ran out before its NLP started",
            settings.time_limit
        );
        return stopped(proposal, order, Stage::CutOff, why, NOT_RUN);
    }
    let mut ipopt = settings.ipopt.clone();
    ipopt.ipopt_max_cpu_time = Some(
        ipopt
            .ipopt_max_cpu_time
            .map_or(left.as_secs_f64(), |t| t.min(left.as_secs_f64()))
            .max(1e-3),
    );
    let start = match &proposal.guess {
        Some(g) => Start::Sequence(g),
        None => Start::Physics,
    };
    let outcome = match optimize_from(
        task,
        &proposal.sequence,
        &settings.collocation,
        &ipopt,
        start,
    ) {
        Ok(o) => o,
        Err(e) => {
            let why = format!("the trajectory optimization could not run: {e}");
            return stopped(proposal, order, Stage::Error(e.to_string()), why, NOT_RUN);
        }
    };
    if !outcome.solved() {
        let why = crate::plan::nlp_failure(&outcome);
        let violation = outcome.solution.max_violation;
        let score = 1e3
            + if violation.is_finite() {
                violation.min(1e6)
            } else {
                1e6
            };
        return stopped(proposal, order, nlp_only(outcome), why, score);
    }
    let problem = LoopProblem {
        task,
        collocation: &settings.collocation,
        ipopt: &settings.ipopt,
        settings: &settings.closed_loop,
        deadline: Some(deadline),
        plant: None,
    };
    let first = ActivePlan::new(&outcome, &proposal.sequence, 0.0);
    let run = match trajopt::closed_loop::run(problem, first.clone()) {
        Ok(r) => r,
        Err(e) => {
            let why = format!("the closed loop could not run: {e}");
            return stopped(proposal, order, nlp_only(outcome), why, NOT_RUN);
        }
    };
    let achieved = run.verdict.achieved;
    let robustness = if achieved && settings.robustness.trials > 0 {
        trials(problem, &Plant::nominal(task), &first, &settings.robustness)
            .ok()
            .map(|t| Robustness::of(&t))
    } else {
        None
    };
    let score = match (achieved, robustness) {
        (true, Some(r)) => -r.lower_bound,
        (true, None) => -run.verdict.goal_margin,
        (false, _) => 1e3 + (-run.verdict.goal_margin).clamp(0.0, 1e3),
    };
    Candidate {
        failure: run
            .verdict
            .failure
            .clone()
            .map(|f| f + &crate::plan::clearance_failure(&outcome)),
        proposal,
        stage: Stage::Evaluated {
            outcome: Box::new(outcome),
            run: Some(Box::new(run)),
            robustness,
        },
        score,
        order,
    }
}
