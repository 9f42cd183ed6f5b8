//! The plan document (`plan-format.md`) and its parts, built from the
//! typed results of the algorithm crates.

use serde::Serialize;
use trajopt::{Impact, Outcome, SolveStatus, Trajectory};

use crate::output::SimulationDoc;

/// The `format` key of a plan document.
pub const PLAN_FORMAT: &str = "volley-plan/1";

/// The NLP part of a candidate.
#[derive(Debug, Clone, Serialize)]
pub struct NlpDoc {
    /// `solved` | `solved_acceptable` | `infeasible` | `iteration_limit` | `error`.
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
    /// The constraint with the worst violation, in words (extra key).
    pub worst_constraint: Option<String>,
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
    /// What the ranking sorted by (lower is better).
    pub score: f64,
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
}

/// Score of an NLP outcome alone: the objective when solved, else a large
/// finite penalty growing with the violation (lower is better).
pub fn nlp_score(out: &Outcome) -> f64 {
    let s = &out.solution;
    let finite = |v: f64, d: f64| if v.is_finite() { v } else { d };
    if s.status.is_solved() {
        finite(s.objective, 1e12)
    } else {
        1e12 + finite(s.max_violation, 1e12).min(1e12)
    }
}

/// A sentence saying why an NLP did not solve: IPOPT's status, and the
/// worst violated constraint with its violation.
pub fn nlp_failure(out: &Outcome) -> String {
    let s = &out.solution;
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
fn clearance_failure(out: &Outcome) -> String {
    out.worst_clearance
        .as_ref()
        .map_or(String::new(), |(row, short)| {
            format!("; worst clearance: {row}, short by {short:.3} m")
        })
}

/// The document of a fixed sequence's optimization (no closed loop:
/// `achieved` and `simulation` are `null`).
pub fn fixed_plan_doc(name: &str, sequence: &[Impact], out: &Outcome) -> PlanDoc {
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
            score: nlp_score(out),
        }],
        chosen: Some(0),
        trajectory: Some(out.trajectory.clone()),
        simulation: None,
    }
}

/// A fixed sequence planned and, when its NLP solved, run in closed loop.
#[derive(Debug, Clone)]
pub struct FixedRun {
    /// The plan document (`simulation` set when the closed loop ran).
    pub doc: PlanDoc,
    /// The first plan's NLP outcome.
    pub outcome: Outcome,
    /// The closed-loop run, when the first plan solved.
    pub run: Option<trajopt::LoopRun>,
}

/// Optimizes the scenario's fixed `sequence` and, if it solved, tracks it
/// in closed loop (`realtime`: each re-plan takes effect after its measured
/// solve time); the document records both.
///
/// # Errors
/// Only when the optimizer or the closed loop could not run at all.
pub fn run_fixed(
    scenario: &crate::scenario::Scenario,
    sequence: &[Impact],
    ipopt: &trajopt::IpoptSettings,
    realtime: bool,
) -> Result<FixedRun, trajopt::TrajoptError> {
    let collocation = scenario.plan.collocation();
    let outcome = trajopt::optimize(&scenario.task, sequence, &collocation, ipopt, None)?;
    let mut doc = fixed_plan_doc(&scenario.name, sequence, &outcome);
    if !outcome.solved() {
        doc.achieved = Some(false);
        doc.candidates[0].achieved = Some(false);
        return Ok(FixedRun {
            doc,
            outcome,
            run: None,
        });
    }
    let settings = trajopt::LoopSettings {
        realtime,
        ..scenario.plan.closed_loop()
    };
    let problem = trajopt::LoopProblem {
        task: &scenario.task,
        collocation: &collocation,
        ipopt,
        settings: &settings,
    };
    let run = trajopt::closed_loop::run(problem, sequence, &outcome)?;
    doc.achieved = Some(run.verdict.achieved);
    doc.failure = run
        .verdict
        .failure
        .clone()
        .map(|f| f + &clearance_failure(&outcome));
    doc.candidates[0].achieved = Some(run.verdict.achieved);
    doc.candidates[0].failure = run.verdict.failure.clone();
    doc.simulation = Some(SimulationDoc::of_loop(&run));
    Ok(FixedRun {
        doc,
        outcome,
        run: Some(run),
    })
}
