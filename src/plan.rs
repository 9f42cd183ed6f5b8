//! The plan document (`plan-format.md`) and its parts, built from the
//! typed results of the algorithm crates.

use control::LoopSettings;
use serde::{Deserialize, Serialize};
use task::{Impact, Task};
use trajopt::{CollocationSettings, IpoptSettings, Outcome, SolveStatus, Trajectory, WarmStart};

use crate::output::SimulationDoc;
use crate::pipeline::{evaluate, PipelineSettings, Progress, Proposal, Ranked, Source, Stage};

/// The `format` key of a plan document.
pub const PLAN_FORMAT: &str = "volley-plan/1";

/// The NLP part of a candidate.
#[derive(Debug, Clone, Serialize)]
pub struct NlpDoc {
    /// `solved` | `solved_acceptable` | `infeasible` | `iteration_limit` |
    /// `error` | `clearance_unmet` (extra value: IPOPT converged, its
    /// `ipopt_status` says how, but a clearance or separation is unmet;
    /// `worst_constraint` names the pair, the interval and the shortfall).
    pub status: SolveStatus,
    /// IPOPT's own name of its exit status (extra key).
    pub ipopt_status: &'static str,
    /// IPOPT iterations.
    pub iterations: usize,
    /// Objective at the final point (`null` when it is not finite; the
    /// candidate's failure then says so).
    pub objective: Option<f64>,
    /// Wall time of the solve, s.
    pub seconds: f64,
    /// Worst violation of a constraint or bound at the final point (`null`
    /// when it is not finite).
    pub max_violation: Option<f64>,
    /// The constraint with the worst violation, in words (extra key); for
    /// `clearance_unmet`, the unmet clearance and what to change.
    pub worst_constraint: Option<String>,
    /// The worst clearance shortfall of the plan, m (extra key; absent when
    /// every clearance and separation is kept): never present with
    /// `solved` or `solved_acceptable`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub clearance_shortfall: Option<f64>,
}

impl NlpDoc {
    /// The NLP summary of an outcome.
    pub fn of(out: &Outcome) -> Self {
        let s = &out.solution;
        let finite = |v: f64| v.is_finite().then_some(v);
        Self {
            status: s.status,
            ipopt_status: s.status_name,
            iterations: s.iterations,
            objective: finite(s.objective),
            seconds: s.seconds,
            max_violation: finite(s.max_violation),
            worst_constraint: out.worst_constraint.clone(),
            clearance_shortfall: out
                .unmet
                .as_ref()
                .map(|u| u.short)
                .filter(|v| v.is_finite()),
        }
    }
}

/// One tried impact sequence.
#[derive(Debug, Clone, Serialize)]
pub struct CandidateDoc {
    /// The impacts.
    pub sequence: Vec<Impact>,
    /// `fixed` | `milp` | `graph` | `round-robin`.
    pub source: &'static str,
    /// The sequencer's cost of it (absent for `fixed`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub abstract_cost: Option<f64>,
    /// How its NLP ended (`null` when it never ran, e.g. cut off by the time limit).
    pub nlp: Option<NlpDoc>,
    /// Its closed-loop verdict (`null` until the closed loop has run).
    pub achieved: Option<bool>,
    /// Why it was not achieved, or not evaluated (extra key).
    pub failure: Option<String>,
    /// Its perturbed trials (absent when `[robustness] trials = 0` or it
    /// was not achieved).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robustness: Option<control::Robustness>,
    /// What the ranking sorted by (lower is better; `crate::pipeline`).
    pub score: f64,
}

/// How the chosen plan was made, so that `volley evaluate` can run it again
/// as `plan` did (extra key `planning` of plan.json): the task it was made
/// for (its model is the planner's in every re-plan), and the settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlanningDoc {
    /// The task, with the full goal boxes.
    pub task: Task,
    /// The collocation settings of the first plan.
    pub collocation: CollocationSettings,
    /// The closed loop's settings.
    pub closed_loop: LoopSettings,
    /// IPOPT's settings (the `--ipopt` options included).
    pub ipopt: IpoptSettings,
}

/// The plan document `volley optimize` / `volley plan` write.
#[derive(Debug, Clone, Serialize)]
pub struct PlanDoc {
    /// Always [`PLAN_FORMAT`].
    pub format: &'static str,
    /// Scenario name.
    pub scenario: String,
    /// The task's closed-loop verdict (`null` while no closed loop ran).
    pub achieved: Option<bool>,
    /// Why the task was not achieved (or the plan not found).
    pub failure: Option<String>,
    /// Every tried sequence, best first.
    pub candidates: Vec<CandidateDoc>,
    /// Index of the chosen candidate.
    pub chosen: Option<usize>,
    /// The chosen candidate's first optimized trajectory.
    pub trajectory: Option<Trajectory>,
    /// The closed-loop run (`null` until it exists).
    pub simulation: Option<SimulationDoc>,
    /// How the chosen plan was made (extra key).
    pub planning: Option<PlanningDoc>,
    /// The chosen plan's primal–dual point, the warm start of its first
    /// re-plan (extra key).
    pub point: Option<WarmStart>,
    /// Whether the sequencer's wall-clock safety net cut its search (extra
    /// key, absent when false): its candidates then depend on the machine.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sequencer_cut_by_time: bool,
}

/// Score of an NLP outcome alone: the objective when solved, else a large
/// finite penalty growing with the violation (lower is better).
pub fn nlp_score(out: &Outcome) -> f64 {
    let s = &out.solution;
    let finite = |v: f64, d: f64| if v.is_finite() { v } else { d };
    if s.status.is_solved() {
        finite(s.objective, 1e12)
    } else {
        let short = out.unmet.as_ref().map_or(0.0, |u| u.short);
        1e12 + finite(s.max_violation.max(short), 1e12).min(1e12)
    }
}

/// A sentence saying why an NLP did not solve: IPOPT's status, and the
/// worst violated constraint with its violation; for `clearance_unmet`,
/// the unmet clearance (pair, interval, times, shortfall) and what to
/// change.
pub fn nlp_failure(out: &Outcome) -> String {
    let s = &out.solution;
    if let (SolveStatus::ClearanceUnmet, Some(u)) = (s.status, &out.unmet) {
        return format!(
            "the trajectory optimization did not keep its clearance (status clearance_unmet): \
             IPOPT converged ({}) after {} iterations in {} solves, but {}",
            s.status_name,
            s.iterations,
            out.rounds.len(),
            u.sentence()
        );
    }
    let violation = if s.max_violation.is_finite() {
        format!("{:.3e}", s.max_violation)
    } else {
        "not finite".to_owned()
    };
    let worst = out.worst_constraint.as_deref().map_or(String::new(), |w| {
        format!("; worst violated constraint: {w} (violation {violation})")
    });
    let objective = if s.objective.is_finite() {
        String::new()
    } else {
        format!("; the objective is not finite ({})", s.objective)
    };
    format!(
        "the trajectory optimization did not converge: IPOPT status {} ({}) after {} iterations{worst}{}{objective}",
        s.status.as_str(),
        s.status_name,
        s.iterations,
        clearance_failure(out)
    )
}

/// `"; worst clearance: … short by … m"` when the plan does not keep every
/// clearance (empty when it does).
pub fn clearance_failure(out: &Outcome) -> String {
    out.worst_clearance
        .as_ref()
        .map_or(String::new(), |(row, short)| {
            format!("; worst clearance: {row}, short by {short:.3} m")
        })
}

/// The document of a fixed sequence's optimization (no closed loop:
/// `achieved` and `simulation` are `null`).
pub fn fixed_plan_doc(
    name: &str,
    sequence: &[Impact],
    out: &Outcome,
    planning: PlanningDoc,
) -> PlanDoc {
    let solved = out.solved();
    PlanDoc {
        format: PLAN_FORMAT,
        scenario: name.to_owned(),
        achieved: None,
        failure: (!solved).then(|| nlp_failure(out)),
        candidates: vec![CandidateDoc {
            sequence: sequence.to_vec(),
            source: "fixed",
            abstract_cost: None,
            nlp: Some(NlpDoc::of(out)),
            achieved: None,
            failure: (!solved).then(|| nlp_failure(out)),
            robustness: None,
            score: nlp_score(out),
        }],
        chosen: Some(0),
        trajectory: Some(out.trajectory.clone()),
        simulation: None,
        planning: Some(planning),
        point: Some(out.point()),
        sequencer_cut_by_time: false,
    }
}

/// The document of a pipeline's ranked candidates: every candidate in
/// rank order, the best chosen, its first trajectory, its closed-loop run
/// and its primal–dual point. `failure` says why the task was not achieved
/// (the best candidate's reason), or that no candidate was evaluated.
pub fn ranked_plan_doc(name: &str, candidates: &[Ranked], planning: PlanningDoc) -> PlanDoc {
    let docs: Vec<CandidateDoc> = candidates.iter().map(candidate_doc).collect();
    let best = candidates.first();
    let outcome = best.and_then(Ranked::outcome);
    let run = best.and_then(Ranked::run);
    let achieved = best.is_some_and(Ranked::achieved);
    let failure = match best {
        None => Some("no candidate sequence was found".to_owned()),
        Some(b) if !achieved => b.failure.clone(),
        Some(_) => None,
    };
    PlanDoc {
        format: PLAN_FORMAT,
        scenario: name.to_owned(),
        achieved: Some(achieved),
        failure,
        candidates: docs,
        chosen: best.map(|_| 0),
        trajectory: outcome.map(|o| o.trajectory.clone()),
        simulation: run.map(SimulationDoc::of_loop),
        planning: Some(planning),
        point: outcome.map(Outcome::point),
        sequencer_cut_by_time: false,
    }
}

/// A candidate's entry in `candidates`.
pub fn candidate_doc(c: &Ranked) -> CandidateDoc {
    let ran = c.run().is_some();
    CandidateDoc {
        sequence: c.proposal.sequence.clone(),
        source: c.proposal.source.name(),
        abstract_cost: c.proposal.abstract_cost,
        nlp: c.outcome().map(NlpDoc::of),
        achieved: Some(ran && c.achieved()),
        failure: c.failure.clone(),
        robustness: c.robustness(),
        score: c.score,
    }
}

/// A plan of ranked candidates: the document, and the candidates.
#[derive(Debug, Clone)]
pub struct PlanRun {
    /// The plan document.
    pub doc: PlanDoc,
    /// The candidates, best first.
    pub candidates: Vec<Ranked>,
}

/// What a scenario's `[plan]` and the command line give the pipeline, and
/// how it is recorded (`planning`).
pub fn pipeline_settings(
    scenario: &crate::scenario::Scenario,
    ipopt: &IpoptSettings,
    realtime: bool,
) -> (PipelineSettings, PlanningDoc) {
    let closed_loop = control::LoopSettings {
        realtime,
        ..scenario.plan.closed_loop()
    };
    let settings = PipelineSettings {
        collocation: scenario.plan.collocation(),
        closed_loop: closed_loop.clone(),
        ipopt: ipopt.clone(),
        robustness: scenario.robustness,
        race: control::RaceSettings::default(),
        time_limit: scenario.plan.time_limit,
    };
    let planning = PlanningDoc {
        task: scenario.task.clone(),
        collocation: settings.collocation.clone(),
        closed_loop,
        ipopt: ipopt.clone(),
    };
    (settings, planning)
}

/// Evaluates `proposals` for the scenario (the pipeline) and builds the
/// plan document; the run ends by `[plan] time_limit` after `started`.
pub fn run_proposals(
    scenario: &crate::scenario::Scenario,
    proposals: Vec<Proposal>,
    ipopt: &IpoptSettings,
    realtime: bool,
    started: std::time::Instant,
    progress: &dyn Progress,
) -> PlanRun {
    let (settings, planning) = pipeline_settings(scenario, ipopt, realtime);
    let candidates = evaluate(&scenario.task, proposals, &settings, started, progress);
    let doc = ranked_plan_doc(&scenario.name, &candidates, planning);
    PlanRun { doc, candidates }
}

/// The sequencer's settings from a scenario's `[plan]`: its impact
/// budget, K, grid, margins and contact mode. Its searches are bounded by
/// work (graph expansions and evaluations, CBC nodes), so the same
/// scenario gets the same candidates on any machine; its wall-clock
/// `time_limit` is only the safety net, a quarter of the run's time limit
/// (0.5 to 30 s), and a run it cuts is reported
/// ([`Proposals::cut_by_time`]).
pub fn sequencer_settings(scenario: &crate::scenario::Scenario) -> sequencer::SequencerSettings {
    let p = &scenario.plan;
    sequencer::SequencerSettings {
        max_impacts: p.max_impacts,
        candidates: p.candidates,
        knots: p.knots,
        h_min: p.h_min,
        h_max: p.h_max,
        goal_margin: p.goal_margin,
        contact: p.contact,
        contact_margin: p.contact_margin,
        quad_separation: p.quad_separation,
        clearance: p.clearance,
        time_limit: (p.time_limit / 4.0).clamp(0.5, 30.0),
        ..sequencer::SequencerSettings::default()
    }
}

/// What is to be planned: the proposals, and whether the sequencer's
/// safety net cut its search.
#[derive(Debug, Clone)]
pub struct Proposals {
    /// The fixed `[sequence]`, or the sequencer's candidates.
    pub list: Vec<Proposal>,
    /// Whether the sequencer's wall clock (its safety net) cut its search
    /// before its work bounds did: the candidates then depend on the
    /// machine's speed and load.
    pub cut_by_time: bool,
    /// When the sequencer proposed no MILP or graph candidate, why
    /// ([`nothing_proposed`]).
    pub why: Option<String>,
}

/// When `candidates` hold no MILP or graph candidate, why the search
/// found none ([`sequencer::diagnose`]: the balls to blame and the binding
/// limit), as a sentence for `sequence`'s output and `plan`'s failure.
///
/// # Errors
/// The diagnosis's probes could not run (CBC failing).
pub fn nothing_proposed(
    task: &task::Task,
    settings: &sequencer::SequencerSettings,
    candidates: &[sequencer::Candidate],
) -> Result<Option<String>, sequencer::SequencerError> {
    if candidates
        .iter()
        .any(|c| matches!(c.source, Source::Milp | Source::Graph))
    {
        return Ok(None);
    }
    let why = sequencer::diagnose(task, settings)?;
    Ok(Some(format!(
        "the sequencer proposed no MILP or graph candidate: {why}"
    )))
}

/// The proposals for a scenario: its fixed `[sequence]`, or the sequencer's
/// candidates (MILP and graph search, then the round-robin baseline).
///
/// # Errors
/// The sequencer could not run (its settings out of range, CBC failing).
pub fn proposals(
    scenario: &crate::scenario::Scenario,
) -> Result<Proposals, sequencer::SequencerError> {
    if let Some(sequence) = &scenario.sequence {
        return Ok(Proposals {
            list: vec![Proposal {
                sequence: sequence.clone(),
                source: Source::Fixed,
                abstract_cost: None,
                guess: None,
            }],
            cut_by_time: false,
            why: None,
        });
    }
    let settings = sequencer_settings(scenario);
    let found = sequencer::propose(&scenario.task, &settings)?;
    let why = nothing_proposed(&scenario.task, &settings, &found.candidates)?;
    Ok(Proposals {
        list: found.candidates.into_iter().map(Proposal::from).collect(),
        cut_by_time: found.cut_by_time,
        why,
    })
}

/// The warning `plan` and `sequence` print when the sequencer's safety net
/// cut its search.
pub fn sequencer_cut_warning(settings: &sequencer::SequencerSettings) -> String {
    format!(
        "warning: the sequencer's safety net (time_limit {} s) cut its search before its work \
         bounds: these candidates depend on the machine's speed and load",
        settings.time_limit
    )
}

/// A fixed sequence planned and, when its NLP solved, run in closed loop.
#[derive(Debug, Clone)]
pub struct FixedRun {
    /// The plan document (`simulation` set when the closed loop ran).
    pub doc: PlanDoc,
    /// The first plan's NLP outcome.
    pub outcome: Outcome,
    /// The closed-loop run, when the first plan solved.
    pub run: Option<control::LoopRun>,
}

/// Optimizes the scenario's fixed `sequence` and, if it solved, tracks it
/// in closed loop (`realtime`: each re-plan takes effect after its measured
/// solve time) and tries it under perturbation (`[robustness]`): the
/// pipeline with the one fixed proposal. The whole run ends by
/// `[plan] time_limit` after `started`.
///
/// # Errors
/// Only when the optimizer could not run at all.
pub fn run_fixed(
    scenario: &crate::scenario::Scenario,
    sequence: &[Impact],
    ipopt: &trajopt::IpoptSettings,
    realtime: bool,
    started: std::time::Instant,
) -> Result<FixedRun, trajopt::TrajoptError> {
    let proposal = Proposal {
        sequence: sequence.to_vec(),
        source: Source::Fixed,
        abstract_cost: None,
        guess: None,
    };
    let PlanRun {
        doc,
        mut candidates,
    } = run_proposals(scenario, vec![proposal], ipopt, realtime, started, &());
    let Some(best) = candidates.pop() else {
        return Err(trajopt::TrajoptError::Invalid {
            name: "candidates".into(),
            value: "none".into(),
            expected: "the fixed sequence evaluated".into(),
        });
    };
    match best.stage {
        Stage::Evaluated { outcome, run, .. } => Ok(FixedRun {
            doc,
            outcome: *outcome,
            run: run.map(|r| *r),
        }),
        Stage::Error(e) => Err(trajopt::TrajoptError::Invalid {
            name: "the fixed sequence".into(),
            value: "its NLP".into(),
            expected: format!("an NLP that runs ({e})"),
        }),
        Stage::CutOff => Err(trajopt::TrajoptError::Invalid {
            name: "plan.time_limit".into(),
            value: scenario.plan.time_limit.to_string(),
            expected: "time for the fixed sequence's NLP".into(),
        }),
    }
}
