//! The MILP sequencer: the abstract model with rank binaries, solved by
//! CBC (good_lp) within a node bound (`milp_nodes`; the wall clock only as
//! a safety net); the top K structurally distinct solutions by no-good
//! cuts on the structure.

use crate::candidate::{from_solution, Candidate, Source};
use crate::eval::{evaluate, violations, APART_ROUNDS};
use crate::model::{build, AbstractSolution, Choice, Ctx, Layout, Mode, SlotImpact, Structure};
use crate::program::{Aff, Ended, Limits, NoSolution, Program};
use crate::watch::Watch;
use crate::{Sequencer, SequencerError, SequencerSettings};
use std::collections::HashSet;
use std::time::Instant;
use task::Task;

/// The MILP sequencer (see the crate docs for the formulation).
#[derive(Debug, Clone, Copy, Default)]
pub struct Milp;

/// One CBC solve of the top-K loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MilpSolve {
    /// Wall-clock time of the solve, s.
    pub seconds: f64,
    /// Objective of the incumbent.
    pub objective: f64,
    /// CBC's best bound.
    pub bound: f64,
    /// Whether CBC proved it optimal (else it stopped at the node or the time limit).
    pub optimal: bool,
    /// Whether CBC stopped at its node bound (`milp_nodes`).
    pub node_limit: bool,
    /// Whether CBC stopped at the wall clock (the safety net).
    pub time_limit: bool,
    /// Simplex iterations of the solve (all nodes).
    pub iterations: usize,
    /// Whether it only added keep-apart disjunctions (no candidate).
    pub lazy: bool,
}

impl MilpSolve {
    /// Relative optimality gap `(objective − bound) / max(1, |objective|)`.
    pub fn gap(&self) -> f64 {
        ((self.objective - self.bound) / self.objective.abs().max(1.0)).max(0.0)
    }
}

/// What a MILP run did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MilpReport {
    /// Binaries of the model (before lazy rows).
    pub binaries: usize,
    /// Columns of the model.
    pub columns: usize,
    /// Rows of the model.
    pub rows: usize,
    /// Time to build the model, s.
    pub build_seconds: f64,
    /// Every solve, in order.
    pub solves: Vec<MilpSolve>,
    /// Total wall-clock time, s.
    pub seconds: f64,
    /// Whether the wall clock (`time_limit`, the safety net) cut the run
    /// before its work bounds did: then its candidates depend on the
    /// machine's speed and load.
    pub cut_by_time: bool,
}

impl Sequencer for Milp {
    fn propose(
        &self,
        task: &Task,
        settings: &SequencerSettings,
    ) -> Result<Vec<Candidate>, SequencerError> {
        Ok(self.run(task, settings, &[])?.0)
    }
}

/// The no-good cut excluding structure `st`: with `u_{b,k,q}` "ball b's
/// k-th impact is by q" and `a_{b,k}` "ball b has a k-th impact",
/// `Σ_b Σ_{k<m_b} u_{b,k,L_b[k]} − Σ_{b: m_b<R} a_{b,m_b} ≤ Σ_b m_b − 1`.
fn no_good(p: &mut Program, lay: &Layout, st: &Structure) {
    let mut r = Aff::default();
    let mut total = 0.0;
    for (b, list) in st.0.iter().enumerate() {
        let ranks = &lay.rank[b];
        for (k, &q) in list.iter().enumerate() {
            total += 1.0;
            if let Some(rk) = ranks.get(k) {
                for c in rk[q].iter().flatten() {
                    r.add(*c, 1.0);
                }
            }
        }
        if let Some(rk) = ranks.get(list.len()) {
            for rq in rk {
                for c in rq.iter().flatten() {
                    r.add(*c, -1.0);
                }
            }
        }
    }
    r.add_c(-(total - 1.0));
    p.le0(&r);
}

/// The choice a MILP solution encodes.
fn decode_choice(ctx: &Ctx, lay: &Layout, x: &[f64]) -> Choice {
    let mut impacts = Vec::new();
    for (b, rb) in lay.rank.iter().enumerate() {
        for rk in rb {
            for (q, rq) in rk.iter().enumerate() {
                for (s, c) in rq.iter().enumerate() {
                    if let Some(c) = c {
                        if x[*c] > 0.5 {
                            impacts.push(SlotImpact {
                                slot: s,
                                quad: q,
                                ball: b,
                            });
                        }
                    }
                }
            }
        }
    }
    let end = lay
        .end
        .iter()
        .enumerate()
        .filter_map(|(s, c)| c.map(|c| (s, x[c])))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(s, _)| s)
        .unwrap_or(ctx.end_max);
    Choice { impacts, end }.normalized()
}

/// A MIP start holding `choice`: the MILP with its rank and end binaries
/// fixed to the choice, solved (an LP but for any lazy disjunctions).
fn milp_start(
    p: &Program,
    lay: &Layout,
    choice: &Choice,
    watch: &Watch,
    nodes: usize,
) -> Option<Vec<f64>> {
    let mut fixed = p.clone();
    for rb in &lay.rank {
        for rk in rb {
            for rq in rk {
                for c in rq.iter().flatten() {
                    fixed.cols[*c].lo = 0.0;
                    fixed.cols[*c].hi = 0.0;
                }
            }
        }
    }
    for c in lay.end.iter().flatten() {
        fixed.cols[*c].lo = 0.0;
        fixed.cols[*c].hi = 0.0;
    }
    let mut per_ball = vec![0usize; lay.rank.len()];
    for m in &choice.impacts {
        let k = *per_ball.get(m.ball)?;
        per_ball[m.ball] += 1;
        let c = (*lay.rank.get(m.ball)?.get(k)?.get(m.quad)?.get(m.slot)?)?;
        fixed.cols[c].lo = 1.0;
        fixed.cols[c].hi = 1.0;
    }
    let c = (*lay.end.get(choice.end)?)?;
    fixed.cols[c].lo = 1.0;
    fixed.cols[c].hi = 1.0;
    let limits = Limits {
        seconds: watch.left(),
        nodes: Some(nodes),
    };
    let s = match fixed.solve(limits, None) {
        Ok(s) => s,
        Err(NoSolution::NoIncumbent(Ended::TimeLimit)) => {
            watch.mark();
            return None;
        }
        Err(_) => return None,
    };
    if s.ended == Ended::TimeLimit {
        watch.mark();
    }
    (p.violation(&s.x) < 1e-6).then_some(s.x)
}

impl Milp {
    /// The number of binaries of the MILP of `task` (before lazy rows), or 0
    /// when the time grid has no room for a plan.
    pub fn binaries(task: &Task, settings: &SequencerSettings) -> Result<usize, SequencerError> {
        Ok(Ctx::new(task, settings)?.map_or(0, |ctx| Self::binaries_of(&ctx)))
    }

    /// The number of binaries of the MILP of `ctx` (before lazy rows).
    pub(crate) fn binaries_of(ctx: &Ctx) -> usize {
        let per_rank: usize = ctx
            .earliest
            .iter()
            .map(|&e| ctx.slots.saturating_sub(e))
            .sum();
        ctx.nb * ctx.nq * per_rank + (ctx.end_max + 1 - ctx.end_min)
    }

    /// Runs the top-K loop; `warm` candidates (e.g. the graph search's) are
    /// offered to CBC as MIP starts where their structure is not yet cut off.
    pub fn run(
        &self,
        task: &Task,
        settings: &SequencerSettings,
        warm: &[Candidate],
    ) -> Result<(Vec<Candidate>, MilpReport), SequencerError> {
        let watch = Watch::new(settings.time_limit);
        let Some(ctx) = Ctx::new(task, settings)? else {
            return Ok((Vec::new(), MilpReport::default()));
        };
        self.run_in(&ctx, warm, &watch)
    }

    /// [`Milp::run`] on a built model under the safety net `watch`.
    ///
    /// Each CBC solve may use `milp_nodes` branch-and-bound nodes; a solve
    /// that spends them all ends the loop (the budget is spent), as one that
    /// proves its optimum lets the next structure be searched.
    pub(crate) fn run_in(
        &self,
        ctx: &Ctx,
        warm: &[Candidate],
        watch: &Watch,
    ) -> Result<(Vec<Candidate>, MilpReport), SequencerError> {
        let t0 = Instant::now();
        let settings = &ctx.set;
        let (mut p, lay) = build(ctx, &Mode::Milp);
        let mut report = MilpReport {
            binaries: p.binaries(),
            columns: p.cols.len(),
            rows: p.rows.len(),
            build_seconds: t0.elapsed().as_secs_f64(),
            ..Default::default()
        };
        // Warm starts: the warm candidates' choices, solved as LPs of this grid.
        let mut starts: Vec<AbstractSolution> = warm
            .iter()
            .filter_map(|c| crate::graph::choice_of(ctx, c))
            .filter_map(|ch| evaluate(ctx, &ch, watch, false))
            .collect();
        starts.sort_by(|a, b| a.cost.total_cmp(&b.cost));

        let k_wanted = settings.candidates;
        let mut found: Vec<AbstractSolution> = Vec::new();
        let mut cut: HashSet<Structure> = HashSet::new();
        let mut lazy_rounds = 0;
        // Bounded: every round either cuts a structure or adds keep-apart rows.
        for _ in 0..(k_wanted + APART_ROUNDS * k_wanted + 2) {
            if found.len() >= k_wanted {
                break;
            }
            if watch.left() <= 0.01 {
                watch.mark();
                break;
            }
            let start = starts
                .iter()
                .find(|s| !cut.contains(&s.choice.structure(ctx.nb)))
                .and_then(|s| milp_start(&p, &lay, &s.choice, watch, settings.milp_nodes));
            let ts = Instant::now();
            let limits = Limits {
                seconds: watch.left(),
                nodes: Some(settings.milp_nodes),
            };
            let solved = match p.solve(limits, start.as_deref()) {
                Ok(s) => s,
                Err(NoSolution::Infeasible) | Err(NoSolution::NoIncumbent(Ended::NodeLimit)) => {
                    break
                }
                Err(NoSolution::NoIncumbent(_)) => {
                    watch.mark();
                    break;
                }
                Err(NoSolution::Failed(e)) => {
                    if found.is_empty() {
                        return Err(SequencerError::Milp(e));
                    }
                    break;
                }
            };
            if solved.ended == Ended::TimeLimit {
                watch.mark();
            }
            let choice = decode_choice(ctx, &lay, &solved.x);
            let mut sol =
                AbstractSolution::decode(ctx, &lay, choice.clone(), &solved.x, solved.objective);
            let v = violations(ctx, &sol);
            let lazy = !v.is_empty() && lazy_rounds < APART_ROUNDS * k_wanted;
            report.solves.push(MilpSolve {
                seconds: ts.elapsed().as_secs_f64(),
                objective: solved.objective,
                bound: solved.bound,
                optimal: solved.ended == Ended::Optimal,
                node_limit: solved.ended == Ended::NodeLimit,
                time_limit: solved.ended == Ended::TimeLimit,
                iterations: solved.iterations,
                lazy,
            });
            if lazy {
                lazy_rounds += 1;
                for a in &v {
                    a.add_disjunction(ctx, &mut p, &lay);
                }
            } else {
                let st = choice.structure(ctx.nb);
                // Polish: the exact LP of the choice (the same rows with the
                // binaries fixed) gives the continuous rest and the cost.
                let grace = watch.with_grace(1.0);
                if let Some(polished) = evaluate(ctx, &choice, &grace, true) {
                    sol = polished;
                }
                watch.absorb(&grace);
                no_good(&mut p, &lay, &st);
                if cut.insert(st) && violations(ctx, &sol).is_empty() {
                    found.push(sol);
                }
            }
            if solved.ended != Ended::Optimal {
                // The node bound (or the safety net) is spent.
                break;
            }
        }
        found.sort_by(|a, b| a.cost.total_cmp(&b.cost));
        let out = found
            .iter()
            .filter_map(|s| from_solution(ctx, s, Source::Milp))
            .collect();
        report.seconds = t0.elapsed().as_secs_f64();
        report.cut_by_time = watch.cut();
        Ok((out, report))
    }
}
