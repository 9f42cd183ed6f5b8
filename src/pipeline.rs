//! The candidate pipeline: every proposed impact sequence is optimized,
//! run in closed loop, tried under perturbation, and ranked.
//!
//! A [`Proposal`] is a sequence with where it came from (a scenario's fixed
//! `[sequence]`, the sequencer's MILP or graph search, the round-robin
//! baseline), the sequencer's cost of it and its abstract solution (the
//! NLP's initial guess). [`evaluate`] takes them concurrently on every core
//! (rayon; each IPOPT solve owns its state, `trajopt::ipopt`), within one
//! wall-clock deadline for the whole run: a candidate whose turn comes
//! after the deadline is listed as cut off, with why; a solve running at
//! the deadline is stopped by its wall-clock deadline (the IPOPT settings'
//! `ipopt_max_cpu_time`, which Volley checks as wall-clock time inside
//! iterations, not IPOPT's own CPU-time limit) and a closed loop by its
//! deadline, and reported as such.
//!
//! # Ranking
//!
//! Candidates are ranked, best first, by
//!
//! 1. achieved in closed loop (the nominal world) first; among the
//!    achieved, the sequencer's (and a fixed sequence) before the
//!    round-robin baseline, which is there to compare against and is
//!    chosen only when no other candidate achieved the task; then the
//!    candidates whose closed loop failed; then, with the failed NLPs,
//!    first those whose NLP converged but left a clearance unmet
//!    (`clearance_unmet`: their closed loop is still run and recorded, but
//!    they get no trials, whatever the loop did), then those that did not
//!    converge, could not run or were cut off;
//! 2. with `[robustness] trials > 0`, the Wilson 95 % lower bound of the
//!    success rate over the perturbed trials (larger first; only achieved
//!    candidates get trials);
//! 3. the smallest margin of any ball inside its goal box at the final
//!    time (`control::Verdict::goal_margin`, larger first), in whole
//!    millimetres: plans that aim at the same place (the shrunk box's
//!    edge without goal centring, near the centre with it) differ by
//!    tenths of a millimetre of tracking error, which must not outrank the
//!    objective;
//! 4. the NLP objective (smaller first);
//!
//! and then by the order they were proposed. A candidate's `score` is its
//! primary key as one number, lower better: for an achieved candidate
//! `−lower_bound` when trials ran, else `−goal_margin` (m); for one whose
//! closed loop failed `1000 + ` how far its worst ball ended outside its
//! box (m); for an NLP that did not solve `1000 + ` its worst violation
//! (for `clearance_unmet`, its clearance shortfall, m);
//! `1001` for one that could not run or was cut off.

use std::time::{Duration, Instant};

use control::race::{race, RaceSettings};
use control::robustness::{book_around, trials_in, Plant, Robustness, Trial};
use control::{ActivePlan, AheadBook, LoopProblem, LoopRun, LoopSettings, RobustnessSettings};
use rayon::prelude::*;
use task::{Impact, SequenceGuess, Task};
use trajopt::{
    optimize::{optimize_from, Start},
    CollocationSettings, IpoptSettings, Outcome,
};

/// Where a sequence came from (the one source type, re-exported).
pub use task::Source;

/// A sequence to evaluate: a scenario's fixed `[sequence]` or a
/// sequencer's candidate ([`From<sequencer::Candidate>`]), with where it
/// came from and, for the sequencer's, its abstract cost and solution.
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
    /// How the achieved candidates race through their trials.
    pub race: RaceSettings,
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
        /// The nominal closed-loop run, when the NLP converged (solved, or
        /// with its clearance unmet).
        run: Option<Box<LoopRun>>,
        /// The trials' summary, when they ran.
        robustness: Option<Robustness>,
    },
}

impl From<sequencer::Candidate> for Proposal {
    fn from(c: sequencer::Candidate) -> Self {
        Proposal {
            sequence: c.sequence,
            source: c.source,
            abstract_cost: Some(c.abstract_cost),
            guess: Some(c.guess),
        }
    }
}

/// A proposal after the pipeline: how far it got, why it failed and its
/// ranking key (plan.json's `candidates[]`).
#[derive(Debug, Clone)]
pub struct Ranked {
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

impl Ranked {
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

    /// Whether its NLP converged with its clearance unmet
    /// (`clearance_unmet`): ranked with the failed NLPs, its closed loop
    /// run and recorded, no trials.
    pub fn clearance_unmet(&self) -> bool {
        self.outcome()
            .is_some_and(|o| o.solution.status == trajopt::SolveStatus::ClearanceUnmet)
    }

    /// Where it ranks before the finer keys: 0 achieved (a sequencer's or
    /// fixed sequence), 1 the achieved round-robin baseline, 2 a closed loop
    /// that failed, 3 an NLP whose clearance is unmet (closed loop achieved
    /// or not), 4 an NLP that did not converge, could not run or was cut off.
    fn tier(&self) -> u8 {
        if self.clearance_unmet() {
            3
        } else if self.achieved() {
            u8::from(self.proposal.source == Source::RoundRobin)
        } else if self.run().is_some() {
            2
        } else {
            4
        }
    }

    /// The sort key: (tier, −lower bound, −goal margin in whole
    /// millimetres, objective, order).
    fn key(&self) -> (u8, f64, f64, f64, usize) {
        let margin = self
            .run()
            .map_or(f64::NEG_INFINITY, |r| margin_mm(r.verdict.goal_margin));
        let objective = self
            .outcome()
            .map(|o| o.solution.objective)
            .filter(|v| v.is_finite())
            .unwrap_or(f64::INFINITY);
        let bound = self.robustness().map_or(0.0, |r| r.lower_bound);
        (self.tier(), -bound, -margin, objective, self.order)
    }
}

/// A goal margin (m) in whole millimetres, rounded down, as ranked.
pub fn margin_mm(margin: f64) -> f64 {
    (margin * 1e3).floor()
}

/// Told of the pipeline's progress (no-op by default), e.g. by a progress bar.
pub trait Progress: Sync {
    /// Candidate `k` is done (evaluated, failed or cut off).
    fn finished(&self, _k: usize, _candidate: &Ranked) {}
}

impl Progress for () {}

/// Evaluates every proposal and returns the candidates ranked best first
/// (module documentation), in two phases within the time limit:
///
/// 1. every candidate's NLP and nominal closed loop, concurrently; an NLP
///    gets at most its share of half the budget (`time_limit · threads /
///    (2 · candidates)`), so that one slow solve cannot starve the others;
/// 2. the perturbed trials of the achieved candidates, raced
///    ([`control::race`]) until the deadline, each batch on every core:
///    the leader (at first the best nominal) runs all its trials first,
///    then the others in turn; a candidate whose Wilson upper bound falls
///    below the leader's lower bound is stopped, its remaining trials
///    counted in `robustness.stopped`.
pub fn evaluate(
    task: &Task,
    proposals: Vec<Proposal>,
    settings: &PipelineSettings,
    started: Instant,
    progress: &dyn Progress,
) -> Vec<Ranked> {
    let deadline = started + Duration::from_secs_f64(settings.time_limit);
    let n = proposals.len().max(1);
    let threads = rayon::current_num_threads().max(1);
    let nlp_share = settings.time_limit * threads.min(n) as f64 / (2.0 * n as f64);
    let mut candidates: Vec<(Ranked, Option<ActivePlan>)> = proposals
        .into_par_iter()
        .enumerate()
        .map(|(k, proposal)| nominal(task, proposal, k, settings, deadline, nlp_share))
        .collect();
    sort(&mut candidates, |c| &c.0);
    add_trials(task, &mut candidates, settings, deadline);
    for (k, (c, _)) in candidates.iter().enumerate() {
        progress.finished(k, c);
    }
    let mut candidates: Vec<Ranked> = candidates.into_iter().map(|(c, _)| c).collect();
    sort(&mut candidates, |c| c);
    candidates
}

/// Sorts by the ranking key (module documentation).
fn sort<T>(items: &mut [T], candidate: impl Fn(&T) -> &Ranked) {
    items.sort_by(|a, b| {
        let (ka, kb) = (candidate(a).key(), candidate(b).key());
        ka.0.cmp(&kb.0)
            .then(ka.1.total_cmp(&kb.1))
            .then(ka.2.total_cmp(&kb.2))
            .then(ka.3.total_cmp(&kb.3))
            .then(ka.4.cmp(&kb.4))
    });
}

/// The closed loop of a candidate of `task` in its own world, until `deadline`.
fn loop_problem<'a>(
    task: &'a Task,
    settings: &'a PipelineSettings,
    deadline: Instant,
) -> LoopProblem<'a> {
    LoopProblem {
        deadline: Some(deadline),
        ..LoopProblem::new(
            task,
            &settings.collocation,
            &settings.ipopt,
            &settings.closed_loop,
        )
    }
}

/// Races the achieved candidates (those with a plan to track and no unmet
/// clearance) through their perturbed trials until `deadline`, and sets
/// their robustness and score.
fn add_trials(
    task: &Task,
    candidates: &mut [(Ranked, Option<ActivePlan>)],
    settings: &PipelineSettings,
    deadline: Instant,
) {
    if settings.robustness.trials == 0 {
        return;
    }
    let entrants: Vec<usize> = (0..candidates.len())
        .filter(|&k| {
            let (c, first) = &candidates[k];
            first.is_some() && c.achieved() && !c.clearance_unmet()
        })
        .collect();
    let problem = loop_problem(task, settings, deadline);
    let nominal = Plant::nominal(task);
    // Only each trial's verdict is kept (not its samples): memory stays
    // bounded with 10,000 trials.
    let mut kept: Vec<Option<Vec<Trial>>> = vec![Some(Vec::new()); entrants.len()];
    // Each lane's shared solves ahead, made at its first batch.
    let mut books: Vec<Option<AheadBook>> = vec![None; entrants.len()];
    let tiers: Vec<u8> = entrants.iter().map(|&k| candidates[k].0.tier()).collect();
    let lanes = race(
        &tiers,
        settings.robustness.trials,
        &settings.race,
        |lane, range| {
            let Some(first) = candidates[entrants[lane]].1.as_ref() else {
                return Vec::new();
            };
            if books[lane].is_none() {
                match book_around(problem, &nominal, first) {
                    Ok(b) => books[lane] = Some(b),
                    // A closed loop that cannot run at all: no robustness.
                    Err(_) => {
                        kept[lane] = None;
                        return Vec::new();
                    }
                }
            }
            let ran = trials_in(
                LoopProblem {
                    book: books[lane].as_ref(),
                    ..problem
                },
                &nominal,
                first,
                &settings.robustness,
                range,
                Trial::without_samples,
            );
            match ran {
                Ok(trials) => {
                    let results = trials
                        .iter()
                        .map(|t| {
                            t.run
                                .out_of_time
                                .is_none()
                                .then_some(t.run.verdict.achieved)
                        })
                        .collect();
                    if let Some(all) = kept[lane].as_mut() {
                        all.extend(trials);
                    }
                    results
                }
                // A closed loop that cannot run at all: no robustness.
                Err(_) => {
                    kept[lane] = None;
                    Vec::new()
                }
            }
        },
    );
    for ((lane, trials), &k) in lanes.iter().zip(kept).zip(&entrants) {
        let c = &mut candidates[k].0;
        // The race's count of cut-off trials: those after the first one
        // the deadline cut were never asked for.
        let robustness = trials.map(|t| Robustness {
            stopped: lane.stopped,
            cut_off: lane.cut_off,
            ..Robustness::of(&t)
        });
        if let Stage::Evaluated { robustness: r, .. } = &mut c.stage {
            *r = robustness;
        }
        if let Some(r) = robustness {
            c.score = -r.lower_bound;
        }
    }
}

/// A candidate that stopped before the end of its evaluation.
fn stopped(proposal: Proposal, order: usize, stage: Stage, failure: String, score: f64) -> Ranked {
    Ranked {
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

/// `"; re-plans at t = … s stopped by their time limit …"` when a re-plan
/// of `run` ran out of its own wall-clock budget (`replan_time_limit`):
/// the one wall-clock limit of a closed loop that its verdict does not
/// already name, and so the one way its result could depend on the load
/// beside it without saying so. Empty when none did.
fn replans_cut(run: &LoopRun, budget: f64) -> String {
    let cut: Vec<String> = run
        .replans
        .iter()
        .filter(|r| {
            r.status == trajopt::SolveStatus::IterationLimit && r.seconds >= budget * (1.0 - 1e-3)
        })
        .map(|r| format!("{:.3}", r.t))
        .collect();
    if cut.is_empty() {
        String::new()
    } else {
        format!(
            "; the re-plan(s) at t = {} s stopped at their time limit (replan_time_limit = {budget} s), \
             and the plan before was kept",
            cut.join(", ")
        )
    }
}

/// The score of a candidate that could not run or was cut off.
const NOT_RUN: f64 = 1e3 + 1.0;

/// Phase 1 of a candidate: its NLP (within `nlp_share` s and the
/// deadline) and its nominal closed loop; with the first plan to try under
/// perturbation when the loop ran.
fn nominal(
    task: &Task,
    proposal: Proposal,
    order: usize,
    settings: &PipelineSettings,
    deadline: Instant,
    nlp_share: f64,
) -> (Ranked, Option<ActivePlan>) {
    let left = deadline.saturating_duration_since(Instant::now());
    if left.is_zero() {
        let why = format!(
            "cut off: the time limit ({} s) ran out before its NLP started",
            settings.time_limit
        );
        return (stopped(proposal, order, Stage::CutOff, why, NOT_RUN), None);
    }
    let budget = left.as_secs_f64().min(nlp_share.max(1e-3));
    let mut ipopt = settings.ipopt.clone();
    ipopt.ipopt_max_cpu_time = Some(
        ipopt
            .ipopt_max_cpu_time
            .map_or(budget, |t| t.min(budget))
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
            let c = stopped(proposal, order, Stage::Error(e.to_string()), why, NOT_RUN);
            return (c, None);
        }
    };
    if !outcome.converged() {
        let why = crate::plan::nlp_failure(&outcome);
        let violation = outcome.solution.max_violation;
        let score = 1e3
            + if violation.is_finite() {
                violation.min(1e6)
            } else {
                1e6
            };
        return (
            stopped(proposal, order, nlp_only(outcome), why, score),
            None,
        );
    }
    let problem = loop_problem(task, settings, deadline);
    let first = ActivePlan::new(&outcome, &proposal.sequence, 0.0);
    let run = match control::closed_loop::run(problem, first.clone()) {
        Ok(r) => r,
        Err(e) => {
            let why = format!("the closed loop could not run: {e}");
            return (
                stopped(proposal, order, nlp_only(outcome), why, NOT_RUN),
                None,
            );
        }
    };
    // A plan whose clearance is unmet ranks with the failed NLPs: its
    // score is 1000 + its shortfall, and its closed loop is recorded.
    let unmet = outcome.unmet.as_ref().filter(|_| !outcome.solved());
    let score = match unmet {
        Some(u) => 1e3 + u.short.min(1e6),
        None if run.verdict.achieved => -run.verdict.goal_margin,
        None => 1e3 + (-run.verdict.goal_margin).clamp(0.0, 1e3),
    };
    let cut = replans_cut(&run, settings.closed_loop.replan_time_limit);
    let failure = match (unmet, &run.verdict.failure) {
        (Some(_), Some(f)) => Some(format!(
            "{}; in closed loop: {f}{cut}",
            crate::plan::nlp_failure(&outcome)
        )),
        (Some(_), None) => Some(format!(
            "{}; its closed loop achieved the task nonetheless",
            crate::plan::nlp_failure(&outcome)
        )),
        (None, f) => f
            .clone()
            .map(|f| f + &crate::plan::clearance_failure(&outcome) + &cut),
    };
    let c = Ranked {
        failure,
        proposal,
        stage: Stage::Evaluated {
            outcome: Box::new(outcome),
            run: Some(Box::new(run)),
            robustness: None,
        },
        score,
        order,
    };
    (c, Some(first))
}

#[cfg(test)]
mod tests {
    use super::*;
    use control::{ReplanRecord, Verdict};
    use sim::hybrid::{SimLog, SimStatus};

    fn replan(t: f64, seconds: f64, status: trajopt::SolveStatus) -> ReplanRecord {
        ReplanRecord::new(t, seconds, status, 3)
    }

    #[test]
    fn replans_cut_by_their_budget_are_named() {
        use trajopt::SolveStatus::{IterationLimit, Solved};
        let run = LoopRun {
            log: SimLog::default(),
            status: SimStatus::ReachedEnd,
            replans: vec![
                replan(0.5, 0.02, Solved),
                replan(0.9, 5.001, IterationLimit),
                replan(1.2, 0.3, IterationLimit),
            ],
            impacts: Vec::new(),
            verdict: Verdict {
                achieved: false,
                failure: None,
                ball_errors: Vec::new(),
                goal_margin: 0.0,
            },
            out_of_time: None,
            plan: None,
        };
        assert_eq!(
            replans_cut(&run, 5.0),
            "; the re-plan(s) at t = 0.900 s stopped at their time limit (replan_time_limit = 5 \
             s), and the plan before was kept"
        );
        assert_eq!(replans_cut(&run, 10.0), "");
    }
}
