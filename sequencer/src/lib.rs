//! Impact-sequence search for Volley: which quad hits which ball when.
//!
//! The seed paper fixes the impact sequence by hand; brute force is
//! `O((quads·balls)^impacts)`. This crate proposes ranked, structurally
//! distinct candidate sequences for the collocation NLP of `trajopt`, each
//! with an abstract solution (ball flights, quad positions, impact times,
//! offsets) as the NLP's initial guess: a [`Candidate`] is one such
//! proposal (an impact sequence on the NLP's knot grid, where it came
//! from, its abstract cost and the guess). The `volley` pipeline turns each
//! into its own `Proposal` (which a fixed `[sequence]` can also be); its
//! `pipeline::Ranked` is something else, a proposal planned by the NLP and
//! ranked. One trait, [`Sequencer`], two
//! implementations: [`Milp`] (good_lp + CBC) and [`GraphSearch`]
//! (petgraph); [`round_robin`] is the seed-style baseline, and
//! [`propose_all`] merges them.
//!
//! # The abstract model
//!
//! Every approximation below trades exactness for linearity; the NLP, which
//! starts from the model's solution, restores the exact physics
//! (`sim::dynamics`, `sim::reset`).
//!
//! **Time.** Impacts fall on slots `0 = t_0 < t_1 < … < t_S ≤ min(duration_max, N·h_max)`:
//! a uniform grid of `δ = max(slot, duration_max / max_slots)` (long tasks
//! get a coarser grid), plus each ball's free-fall time to each quad's
//! starting contact height (`y_q0 + h + R`; without it a coarse grid can
//! miss every first contact of a ball dropped from rest), points closer
//! than `δ/4` merged. The final time is a decision: one end slot `T = t_e`
//! among the slots with `t ≥ duration_min`, chosen by binaries `e_s`
//! (`Σ e_s = 1`); impacts happen at slots `1 ≤ s < e`.
//!
//! **Balls.** Between slots a ball is exactly ballistic (the flight of
//! `sim::dynamics::ball_flight`, linear in the state for fixed slot times):
//! `p(s+1) = p(s) + δ_s v⁺(s) − (0, g δ_s²/2)`, `v(s+1) = v⁺(s) − (0, g δ_s)`,
//! `v⁺ = v + Σ_q Δv_{q,b,s}`. The dynamics hold over the whole horizon (after
//! the end too), so nothing is relaxed by the end choice. The ground needs
//! no rows: a flight is concave in time, so it stays above the lower of its
//! two ends — the start, an impact (on a quad, above its floor) or the goal
//! box. Apexes stay below `y_cap` = highest start or goal + `apex_margin`:
//! `y + (v⁺)²/(2g) ≤ y_cap` by tangent rows.
//!
//! **The impact** of quad q on ball b at slot s (indicator `z_{qbs}`),
//! with relative approach speed `w = ẏ_q − v_b ≥ approach_speed_min`. The
//! exact reset (physics.md) with the impulse along the quad's normal
//! `n = (−sin θ, cos θ)`, a central contact and a ball falling relative to
//! the quad gives `Δv_b = c w cos θ · n`, `c = (1 + e) m_q / (m_q + m_b)`:
//! the finite-mass law, linear in the velocities (no heavy-quad
//! approximation). So `Δv_y = c w cos²θ`, `Δv_x = −c w sin θ cos θ`,
//! `|Δv_x| / Δv_y = tan θ`. With the *tilt loss* `ξ = c w sin²θ = Δv_x²/Δv_y`:
//!
//! ```text
//! Δv_y + ξ = c w                        (vertical law: the quad's upward speed adds to the rebound)
//! |Δv_x| ≤ tan(cone_fraction · pitch_max) Δv_y          (cone tied to the attitude bound)
//! ξ ≥ ±2 r_i Δv_x − r_i² Δv_y,  ξ ≤ tan² Δv_y           (tangents of Δv_x²/Δv_y, 4 slopes r_i)
//! Δv_q = −(m_b / m_q) Δv_b                               (recoil)
//! ```
//!
//! `ξ` is charged in the cost, so it sits on its lower envelope: a kick near
//! the cone's edge costs the vertical impulse that tilting costs in
//! reality (≈ cos²θ). Neglected: the relative horizontal speed of ball and
//! quad in `v_n` (a term `∝ sin θ`), the quad's spin, and the angular term
//! `k²/I_q` of an off-centre contact, which weakens the impulse by the
//! factor `(1/m_b + 1/m_q) / (1/m_b + 1/m_q + s²/I_q)`: the model keeps
//! `|s| ≤ offset_max` (0.1 m: at most ~11 % for the default bodies).
//!
//! **Contact.** At an impact the ball sits on the top face:
//! `y_b − y_q = h + R` (the face at θ = 0) and `|x_b − x_q| ≤ s_max`,
//! `s_max = min(offset_max, half_width − contact_margin)` with
//! `contact = "free"`, `0` with `"center"`.
//!
//! **Quads** are double integrators: acceleration constant over each half
//! of a slot interval (`a₁`, `a₂`: one per interval cannot dip and rise
//! before an early impact), `x(s+1) = x + δ ẋ⁺ + (3a₁ + a₂) δ²/8`,
//! `ẋ(s+1) = ẋ⁺ + (a₁ + a₂) δ/2`. Their
//! thrust `U ≤ U_max = 2 thrust_max · thrust_fraction` along the normal
//! makes the reachable `(a_x, a_y + g)` the circular sector
//! `{(U/m)(sin θ, cos θ) : U ≤ U_max, |θ| ≤ pitch_max}`, convex (its angle is
//! below π), so the polygon inscribed in it is an inner approximation: the
//! cone `|a_x| ≤ tan(pitch_max)(a_y + g)` and four chords of the arc,
//! `a_x sin φ_i + (a_y + g) cos φ_i ≤ (U_max/m) cos(pitch_max/4)` at the
//! chords' middle angles `φ_i`. It keeps 99 % of the thrust in every
//! direction and all of it straight up. (The inscribed triangle
//! `a_y + g ≤ (U_max/m) cos(pitch_max)` kept 83 % of the vertical thrust,
//! a third of the quad's margin over gravity: with heavy lossy balls, which
//! push the quad down by `m_b/m_q` of each kick and give back only `e` of
//! it, every choice was infeasible.)
//! Velocities `|ẋ|, |ẏ| ≤ quad_speed_max`; lowest corner above
//! `ground + ground_clearance` at the tilt bound; x within the starts' and
//! goals' range ± `arena_margin`.
//!
//! **Other constraints.** Balls end inside their goal boxes (and velocity
//! boxes) shrunk by `1 − goal_margin` at the end slot; quads with a goal
//! end on it. A quad serves at most one ball per slot and its impacts are
//! `quad_gap` apart (0.15 s: time to swing between its tilt bounds, about
//! 0.11 s bang-bang at the default bodies, and settle); a ball's impacts
//! are `impact_gap` apart (0.3 s, its shortest flight). One gap for both
//! (0.3 s) made one quad keeping two balls up infeasible whenever their
//! first contacts come less than 0.3 s apart. Quads keep their left-to-right
//! start order, `x_j − x_i ≥ w_i + w_j + quad_separation` at every slot
//! (a fixed order needs no binaries; pairs that start too close in x or
//! whose goals swap them get no order row but a lazy keep-apart
//! disjunction, below). Issue 14 item 4: at an impact slot no other ball
//! is inside the impacting quad's rectangle grown by the ball's radius and
//! `clearance`, and no two quads overlap: these four-sided disjunctions
//! are added lazily, only where a solution violates them (with binaries
//! in the MILP, the nearest side in an LP), in at most four rounds.
//!
//! **Cost.** What makes a plan fragile, not a constant per impact (which
//! drives the optimum to one long lob at the cone's edge):
//!
//! ```text
//! J = cost_impact · #impacts
//!   + cost_flight · Σ (2/3) (v⁺)³ / g      (= ∫ v_y² dt of the flight after each impact: τ³ growth, apex, flight time)
//!   + cost_tilt   · Σ ξ                    (closeness to the cone's edge)
//!   + cost_hit    · Σ w                    (impact speed)
//!   + cost_goal_speed · Σ_b |v_x(T)| + |v_y(T)|  (speed at the goal)
//!   + cost_travel · Σ_q ∫ |ẋ| + |ẏ| dt      (quad travel)
//! ```
//!
//! (`(v⁺)³` by tangents in perspective form.) The tilt loss is convex in the
//! kick, so carrying a ball across by several small kicks is cheaper than
//! by one large one.
//!
//! **Disjunctions: convex hull, not big-M.** A weak big-M relaxation
//! stalls CBC with 50 % gaps. Each possible impact `(q, b, s)` has its own
//! copies of the ball's and the quad's states at `s`, scaled by `z`
//! (`lo·z ≤ x¹ ≤ hi·z`), on which every impact row is homogeneous; the
//! states are the sum of the copies and of a no-impact copy scaled by
//! `1 − Σ z` (the hull of "impact by one of the quads, or none"). The end
//! slot's goal rows are in the same hull form. The few remaining big-M
//! (lazy keep-apart rows) take `M` from the bounds of the expression they
//! relax, so each is as small as the task's bounds allow.
//!
//! # The MILP ([`Milp`])
//!
//! Binaries `x_{b,k,q,s}`: ball b's k-th impact is by quad q at slot s
//! (`z_{qbs} = Σ_k x_{b,k,q,s}`), with rank rows "rank k by slot s only if
//! rank k−1 by the latest slot `impact_gap` earlier". The ranks make the
//! structure linear: `u_{b,k,q} = Σ_s x_{b,k,q,s}`.
//!
//! **Top K structurally distinct.** The structure of a sequence is, per
//! ball, the list of its servers in time order ([`Structure`]): two
//! candidates are distinct when they differ in which quad serves which
//! ball in which order, not in timing. After each solve the structure
//! `L` found is cut off by the no-good
//! `Σ_b Σ_{k<|L_b|} u_{b,k,L_b[k]} − Σ_b a_{b,|L_b|} ≤ Σ_b |L_b| − 1`
//! (`a_{b,k}` = ball b has a k-th impact), which removes exactly that
//! structure (every timing of it) and nothing else — unlike cuts on impact
//! counts, which remove every order of the same counts. The next solve is
//! offered the best remaining graph-search solution as a MIP start (warm
//! start). Each CBC solve may spend `milp_nodes` branch-and-bound nodes;
//! one that spends them all (rather than proving its optimum) ends the
//! loop. Each solution found is polished by the LP of its choice.
//!
//! # The graph search ([`GraphSearch`])
//!
//! For each end slot (up to `graph_end_slots`, evenly spread; by default
//! all) and each ball, a layered DAG (petgraph) of feasible `(quad, slot)`
//! impacts: edges are vertical flights, exactly
//! ballistic between the quads' starting contact heights, checked for the
//! apex bound, the quad's vertical speed and approach speed at each kick,
//! and the quad's reach of the ball's nominal (straight-line) x. A
//! dynamic programme keeps the best `graph_paths` labels per node; each
//! complete path gets the horizontal channel that carries the ball to its
//! goal with the least tilt loss (`Δv_x,k ∝ Δv_y,k (T − t_k)`, inside the
//! cone). A best-first merge of the balls' path lists (a heap over index
//! tuples, at most `graph_expansions` pops) keeps the combinations free of
//! quad conflicts (a quad needed at two places or too soon: the
//! multi-agent path-finding conflict), and the most promising ones are
//! solved exactly by the abstract model's LP, one feasible solution per
//! structure, at most `graph_evaluations` LPs. Its costs are therefore the
//! same model's costs as the MILP's.
//!
//! # More balls than quads: finer models, and why nothing was found
//!
//! A model that yields no candidate is searched again on finer ones
//! ([`SequencerSettings::refinements`]): a third of `quad_gap`, slots half
//! and then a quarter as long. One quad alternating between balls whose
//! first contacts come 0.11–0.14 s apart (`scenarios/one-quad-three-balls`,
//! `two-quads-four-balls`, `three-quads-five-balls`) has no sequence on the
//! default model and one on the finer ones. When even they yield nothing,
//! [`diagnose`] says which ball is to blame and which limit binds, by
//! relaxing balls and limits one at a time.
//!
//! # Slots to knots
//!
//! [`knots_for_times`]: the N knot intervals are shared among the segments
//! between consecutive distinct impact times (and 0, T) in proportion to
//! their durations, then moved so that each segment has at least
//! `knots_per_segment_min` intervals and a step `duration / intervals` in
//! `[h_min, h_max]`; an impact's knot is the sum of the intervals before it.
//!
//! # Measured limits of the MILP
//!
//! Even in hull form the time-indexed relaxation is weak on real grids:
//! fractional impacts spread small kicks over many slots, so CBC's bound
//! stays far below the incumbent (gaps above 90 % after 2 s on the 2×2 and
//! 3×3 tasks; 1×1 with ~120 binaries improves on the graph search's best
//! within its limit but does not prove it). On the oracle's coarse grids
//! it proves optimality in well under 3 s. [`propose_all`] therefore runs
//! the MILP only up to `milp_max_binaries` (300) and always offers it the
//! graph search's solutions as MIP starts. CBC runs with its cut generators
//! off (slower here, measured), its primal heuristics off when a MIP start
//! is given, and its preprocessing off when a MIP start is given (CBC
//! 2.10's preprocessing segfaults on some starts of the 3×3 rotation).
//!
//! # Work bounds, not the wall clock
//!
//! Every search is bounded by work: the graph search by `graph_expansions`
//! heap pops and `graph_evaluations` LPs, the MILP by `milp_nodes`
//! branch-and-bound nodes per CBC solve (CBC's `maxNodes`; CBC is
//! deterministic for a given model and limits), an LP by nothing but its
//! own simplex. So the same task and settings give the same candidates on
//! an idle machine and on a busy one, alone or beside other searches.
//! `time_limit` is only a safety net: a search still running when it
//! passes stops, and [`propose`]'s [`Proposals::cut_by_time`] (and the
//! reports' `cut_by_time`) say so, for the caller to report; only then do
//! the candidates depend on the machine.
//!
//! # Solver and threads
//!
//! CBC through good_lp (`coin_cbc`) with the `singlethread-cbc` feature:
//! Debian's libcbc is not built thread-safe, and the feature puts every CBC
//! call behind one global lock (coin_cbc's docs), so the sequencer may be
//! called from several threads (rayon workers) at once: their CBC solves
//! queue, everything else runs in parallel. Waiting for the lock counts
//! against the safety net only.
#![forbid(unsafe_code)]
#![warn(missing_docs)]

pub mod bench;
mod candidate;
mod diagnose;
mod error;
mod eval;
mod graph;
mod milp;
mod model;
mod program;
mod round_robin;
mod settings;
mod watch;

pub use candidate::{knots_for_times, Candidate, Source};
pub use diagnose::{diagnose, Culprit, Diagnosis, Limit};
pub use error::SequencerError;
pub use graph::{GraphReport, GraphSearch};
pub use milp::{Milp, MilpReport, MilpSolve};
pub use model::{Choice, SlotImpact, Structure};
pub use round_robin::{
    round_robin, round_robin_servers, ROUND_ROBIN_INFEASIBLE_COST, ROUND_ROBIN_PERIOD,
    ROUND_ROBIN_TAIL,
};
pub use settings::SequencerSettings;

use std::collections::HashSet;
use task::Task;
use watch::Watch;

/// The slot grid of the abstract model for a task: slot times, the range
/// of end slots, and the most impacts per ball.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// Slot times `t_0 = 0 < … < t_S`, s.
    pub times: Vec<f64>,
    /// Smallest end slot.
    pub end_min: usize,
    /// Largest end slot.
    pub end_max: usize,
    /// At most this many impacts on one ball.
    pub ranks: usize,
}

/// The abstract model's slot grid for `task`, or `None` when it has no
/// room for a plan.
pub fn grid(task: &Task, settings: &SequencerSettings) -> Result<Option<Grid>, SequencerError> {
    Ok(model::Ctx::new(task, settings)?.map(|c| Grid {
        times: c.times.clone(),
        end_min: c.end_min,
        end_max: c.end_max,
        ranks: c.ranks,
    }))
}

/// Whether `choice` obeys the abstract model's combinatorial rules (slots
/// `1 ≤ s < end`, the impact budgets, `quad_gap` between a quad's and
/// `impact_gap` between a ball's impacts).
pub fn is_valid(
    task: &Task,
    settings: &SequencerSettings,
    choice: &Choice,
) -> Result<bool, SequencerError> {
    Ok(model::Ctx::new(task, settings)?.is_some_and(|c| c.valid(choice)))
}

/// The abstract cost of a fixed choice (its LP), or `None` when the choice
/// is invalid or infeasible (or its LP ran past `time_limit`, at least 1 s).
pub fn choice_cost(
    task: &Task,
    settings: &SequencerSettings,
    choice: &Choice,
) -> Result<Option<f64>, SequencerError> {
    let Some(ctx) = model::Ctx::new(task, settings)? else {
        return Ok(None);
    };
    let watch = Watch::new(settings.time_limit.max(1.0));
    Ok(eval::evaluate(&ctx, &choice.clone().normalized(), &watch, true).map(|s| s.cost))
}

/// A sequencer: proposes candidate impact sequences for a task.
pub trait Sequencer {
    /// Up to `settings.candidates` structurally distinct candidates, best
    /// (lowest abstract cost) first; empty when none is feasible.
    fn propose(
        &self,
        task: &Task,
        settings: &SequencerSettings,
    ) -> Result<Vec<Candidate>, SequencerError>;
}

/// What [`propose`] found, and whether the wall clock cut it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Proposals {
    /// The candidates, as [`propose_all`] returns them.
    pub candidates: Vec<Candidate>,
    /// Whether the wall clock (`time_limit`, the safety net) cut any part
    /// of the run before its work bounds did (the graph search, the MILP,
    /// or the round-robin baseline's LP, or the MILP was skipped for want
    /// of time): then the candidates depend on the machine's speed and
    /// load, and a caller should say so. `false`: the candidates are those
    /// of the work bounds alone, the same on any machine.
    pub cut_by_time: bool,
    /// What the graph search did.
    pub graph: GraphReport,
    /// What the MILP did (`None` when it did not run: too many binaries,
    /// no time left, or no room for a plan).
    pub milp: Option<MilpReport>,
}

/// Everything the sequencer proposes, with what it did: the graph
/// search's and (when its model has at most `milp_max_binaries` binaries)
/// the MILP's candidates, warm-started from the graph's, within the safety
/// net `time_limit` together; merged, one per structure (the cheaper), the
/// best `candidates` by abstract cost; then the round-robin baseline, last.
/// When the model yields no graph or MILP candidate, the search runs again
/// on the finer models of [`SequencerSettings::refinements`], in turn.
pub fn propose(task: &Task, settings: &SequencerSettings) -> Result<Proposals, SequencerError> {
    settings.validate()?;
    let watch = Watch::new(settings.time_limit);
    let mut out = Proposals::default();
    let mut all = search_refining(task, settings, &watch, &mut out, false)?;
    all.sort_by(|a, b| a.abstract_cost.total_cmp(&b.abstract_cost));
    let nb = task.model.balls.len();
    let mut seen = HashSet::new();
    out.candidates = all
        .into_iter()
        .filter(|c| seen.insert(c.structure(nb)))
        .take(settings.candidates)
        .collect();
    let rr_watch = Watch::new(settings.time_limit);
    if let Some(rr) = round_robin::round_robin_in(task, settings, &rr_watch)? {
        out.candidates.push(rr);
    }
    out.cut_by_time = watch.cut() || rr_watch.cut();
    Ok(out)
}

/// The graph search's and the MILP's candidates on `settings`' model,
/// with their reports in `out`; with `graph_only`, the graph search's
/// alone (a diagnosis's probes: see [`diagnose`]).
fn search(
    task: &Task,
    settings: &SequencerSettings,
    watch: &Watch,
    out: &mut Proposals,
    graph_only: bool,
) -> Result<Vec<Candidate>, SequencerError> {
    let mut all = Vec::new();
    if let Some(ctx) = model::Ctx::new(task, settings)? {
        let (graph, report) = GraphSearch.run_in(&ctx, watch);
        out.graph = report;
        all.clone_from(&graph);
        if graph_only {
            return Ok(all);
        }
        if Milp::binaries_of(&ctx) <= settings.milp_max_binaries {
            if watch.left() > 0.05 {
                let (milp, report) = Milp.run_in(&ctx, &graph, watch)?;
                all.extend(milp);
                out.milp = Some(report);
            } else {
                watch.mark();
            }
        }
    }
    Ok(all)
}

/// [`search`] on `settings`' model and, while it yields nothing and time
/// is left, on the finer models of [`SequencerSettings::refinements`].
pub(crate) fn search_refining(
    task: &Task,
    settings: &SequencerSettings,
    watch: &Watch,
    out: &mut Proposals,
    graph_only: bool,
) -> Result<Vec<Candidate>, SequencerError> {
    let mut all = search(task, settings, watch, out, graph_only)?;
    for finer in settings.refinements() {
        if !all.is_empty() || watch.left() <= 0.05 {
            break;
        }
        all = search(task, &finer, watch, out, graph_only)?;
    }
    Ok(all)
}

/// The candidates of [`propose`] alone.
pub fn propose_all(
    task: &Task,
    settings: &SequencerSettings,
) -> Result<Vec<Candidate>, SequencerError> {
    Ok(propose(task, settings)?.candidates)
}
