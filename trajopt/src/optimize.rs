//! Solving the collocation NLP for a fixed impact sequence, from a
//! physics-based guess, the sequencer's abstract solution or a warm start
//! ([`Start`]), with the outer loop that adds clearance groups
//! ([`crate::clearance`]) where the plan comes near what it must avoid.

use crate::clearance::{self, Group, Pair, ACTIVATION_BAND, MAX_ROUNDS};
use crate::guess::{clearing_guess, sequence_guess};
use crate::ipopt::{solve, IpoptSettings, Solution, SolveStatus};
use crate::layout::Layout;
use crate::nlp::Nlp;
use crate::problem::{CollocationSettings, ContactMode, Impact, SequenceGuess, Task, TrajoptError};
use crate::transcription::Transcription;
use serde::{Deserialize, Serialize};
use sim::{BallState, QuadInput, QuadState};

/// One planned impact of an optimized trajectory, with its pre/post states.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImpactRecord {
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
    /// Knot index.
    pub knot: usize,
    /// Knot time, s.
    pub t: f64,
    /// Where the contact point lies along the quad's top face, in the
    /// quad's body x, m (0 = the centre): the NLP's offset variable `σ`
    /// (equal to `(p_b − p_q)·e_x` before the impact, by the guard).
    pub offset: f64,
    /// Quad state before the impact.
    pub quad_pre: QuadState,
    /// Quad state after it.
    pub quad_post: QuadState,
    /// Ball state before the impact.
    pub ball_pre: BallState,
    /// Ball state after it.
    pub ball_post: BallState,
}

/// An optimized trajectory at the knots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Knot times `t_0 = 0, …, t_N`, s.
    pub t: Vec<f64>,
    /// Per quad, its state at each knot (pre-impact at its impact knots).
    pub quads: Vec<Vec<QuadState>>,
    /// Per quad, its input at each knot (linear in between).
    pub inputs: Vec<Vec<QuadInput>>,
    /// Per ball, its state at each knot (pre-impact at its impact knots).
    pub balls: Vec<Vec<BallState>>,
    /// The impacts, in knot order.
    pub impacts: Vec<ImpactRecord>,
}

impl Trajectory {
    /// Ball `j`'s state leaving knot `k`: its post-impact state at its
    /// impact knots, else its knot state.
    pub fn ball_leaving(&self, j: usize, k: usize) -> BallState {
        self.impacts
            .iter()
            .rev()
            .find(|m| m.ball == j && m.knot == k)
            .map_or(self.balls[j][k], |m| m.ball_post)
    }
}

/// The result of one optimization.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// IPOPT's result of the last solve (status, multipliers, ...), with
    /// `iterations` and `seconds` summed over every solve of the outer loop
    /// (see [`Outcome::rounds`]).
    pub solution: Solution,
    /// The trajectory at IPOPT's final point (meaningful when solved).
    pub trajectory: Trajectory,
    /// A description of the worst violated constraint, if any violation.
    pub worst_constraint: Option<String>,
    /// The clearance groups of the last solve, in its layout's order.
    pub groups: Vec<Group>,
    /// Every solve of the outer loop, in order.
    pub rounds: Vec<Round>,
    /// The worst clearance shortfall at the final point, if any: the row
    /// (by bodies and knot, e.g. "clearance of ball 0 and quad 1 at knot
    /// 37") and by how much it falls short, m. It covers the groups in the
    /// problem (their rows, at the asked margins) and the pairs outside it
    /// (their distance along the plan); `None` when the plan is clean.
    pub worst_clearance: Option<(String, f64)>,
    /// The same shortfall in full: its group, the interval's times and
    /// what to change; when IPOPT converged, the status is then
    /// [`SolveStatus::ClearanceUnmet`] and `worst_constraint` its sentence.
    pub unmet: Option<Unmet>,
    /// Whether its solve started from the physics guess (a first plan's
    /// start, or a warm start that did not fit the problem), not from the
    /// warm start or sequence guess it was given.
    pub cold: bool,
}

impl WarmStart {
    /// The warm start of a primal–dual point of a problem with clearance
    /// groups `groups`.
    pub fn at(point: crate::sensitivity::Point, groups: Vec<Group>) -> Self {
        Self {
            x: point.x,
            lambda: point.lambda,
            z_lower: point.z_lower,
            z_upper: point.z_upper,
            groups,
        }
    }
}

impl Outcome {
    /// The primal–dual point of the solve (a warm start of the same structure).
    pub fn point(&self) -> WarmStart {
        WarmStart {
            x: self.solution.x.clone(),
            lambda: self.solution.lambda.clone(),
            z_lower: self.solution.z_lower.clone(),
            z_upper: self.solution.z_upper.clone(),
            groups: self.groups.clone(),
        }
    }

    /// Whether the plan is solved: IPOPT converged (to its tolerances or to
    /// its acceptable ones) and the plan keeps every clearance (a converged
    /// solve whose clearance is unmet is [`SolveStatus::ClearanceUnmet`]).
    pub fn solved(&self) -> bool {
        self.solution.status.is_solved()
    }

    /// Whether IPOPT converged, clearance met or not
    /// ([`SolveStatus::converged`]): every other constraint holds.
    pub fn converged(&self) -> bool {
        self.solution.status.converged()
    }

    /// Whether IPOPT was stopped at its time limit.
    pub fn timed_out(&self) -> bool {
        self.solution.status_name == crate::ipopt::status::TIME_LIMIT
    }

    /// Whether it converged and keeps every clearance (the same as
    /// [`Outcome::solved`]).
    pub fn clean(&self) -> bool {
        self.solved() && self.worst_clearance.is_none()
    }
}

/// One solve of the outer loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Round {
    /// How IPOPT ended.
    pub status: SolveStatus,
    /// Its iterations.
    pub iterations: usize,
    /// Its wall-clock time, s.
    pub seconds: f64,
    /// Clearance groups in the problem it solved.
    pub groups: usize,
    /// Clearance rows in the problem it solved.
    pub rows: usize,
    /// The fraction of the asked margins it solved for (1 unless the
    /// margins were being continued).
    pub margin_scale: f64,
}

/// A warm start: a previous primal–dual point of the same structure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WarmStart {
    /// Primal point.
    pub x: Vec<f64>,
    /// Constraint multipliers.
    pub lambda: Vec<f64>,
    /// Lower-bound multipliers.
    pub z_lower: Vec<f64>,
    /// Upper-bound multipliers.
    pub z_upper: Vec<f64>,
    /// The clearance groups of that point's problem (its line variables
    /// and rows are the last of `x` and `lambda`).
    pub groups: Vec<Group>,
}

/// Where an optimization starts.
#[derive(Debug, Clone, Copy)]
pub enum Start<'a> {
    /// The physics-based guess ([`crate::guess::initial_guess`]).
    Physics,
    /// The sequencer's abstract solution of the sequence
    /// ([`crate::guess::sequence_guess`]): one [`crate::ImpactGuess`] per
    /// impact, in the order of the `impacts` given.
    Sequence(&'a SequenceGuess),
    /// A previous primal–dual point of the same problem (re-planning);
    /// the physics-based guess if its length does not fit.
    Warm(&'a WarmStart),
}

/// Validates a task and impact sequence against the settings: the task by
/// [`Task::validate`], the sequence by [`task::validate_impacts`] (the same
/// checks as the scenario's and the sequencer's), and the grid's size.
pub fn validate(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
) -> Result<(), TrajoptError> {
    settings.validate()?;
    task.validate()?;
    let bodies = task.model.quads.len() + task.model.balls.len();
    task::keys::check_grid_size(settings.knots, bodies)?;
    task::validate_impacts(task, impacts, settings.knots)?;
    Ok(())
}

/// Optimizes a trajectory for a fixed impact sequence, from the physics-based
/// guess or a warm start. `Err` only when the problem cannot be built or
/// IPOPT cannot run; a run that does not converge is an `Ok` with its status.
pub fn optimize(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    ipopt: &IpoptSettings,
    warm: Option<&WarmStart>,
) -> Result<Outcome, TrajoptError> {
    let start = warm.map_or(Start::Physics, Start::Warm);
    optimize_from(task, impacts, settings, ipopt, start)
}

/// Optimizes a trajectory for a fixed impact sequence from `start`.
///
/// The outer loop of [`crate::clearance`] (its module documentation), in
/// up to two passes:
///
/// 1. **Rounds.** The first problem has the groups of a warm start and,
///    for each pair in conflict at the starting point (a group closer than
///    its margin and bound), that pair's groups within [`ACTIVATION_BAND`].
///    After each solve, if a pair outside the problem comes closer than its
///    margin and bound, every outside group within the band is added (the
///    rows of every round are kept) and the problem is solved again from the
///    solution (multipliers kept, the new rows' at 0), until no pair comes
///    too close, a solve does not converge, or the budget is spent.
/// 2. **From the guess, with continuation** (a fixed sequence's physics
///    start, when the first pass did not end clean): again from the guess
///    (with free contacts, the one whose offsets clear best,
///    [`crate::guess::clearing_guess`]), with every group of the first pass
///    and every group whose pair comes within the band of its margin along
///    the guess (but a quad and ball planned to touch only if in conflict
///    there), each line along the pair's separating direction at the
///    guess; the margins are continued through [`CONTINUATION`], from a
///    quarter of the asked ones up, each stage from the last, with the
///    first pass's rounds at each stage.
///
/// The rounds share the solve's time budget (`ipopt_max_cpu_time`, a
/// wall-clock deadline): each gets what the earlier ones left, and the
/// loop ends when it is spent (without a budget, after [`MAX_ROUNDS`]
/// solves). The outcome is a clean pass's, else the converged one with the
/// smaller shortfall, else the first pass's; a pass whose last solve did not
/// converge gives its last converged round, if any (not for a warm start:
/// a re-plan that fails is reported as failed, and the closed loop keeps
/// the plan it tracks). Its status is
/// [`SolveStatus::ClearanceUnmet`] when IPOPT converged but a row at the
/// asked margins, or the interval check of a pair outside the problem, is
/// still unmet ([`Outcome::worst_clearance`], [`Outcome::unmet`]).
/// `solution.iterations` and `solution.seconds` are the sums over every
/// solve, and [`Outcome::rounds`] lists them.
///
/// # Errors
/// When the problem cannot be built (invalid settings, task, sequence or
/// a sequence guess that does not match the sequence) or IPOPT cannot run.
pub fn optimize_from(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    ipopt: &IpoptSettings,
    start: Start<'_>,
) -> Result<Outcome, TrajoptError> {
    validate(task, impacts, settings)?;
    let base = base_layout(task, impacts, settings);
    let candidates = clearance::candidates(task, &base.impacts, settings);
    let physics = || clearing_guess(task, &base, settings, &candidates);
    let (mut x, mut groups, mut duals, from_guess) = match start {
        Start::Physics => (physics(), Vec::new(), None, true),
        Start::Sequence(guess) => {
            validate_guess(impacts, guess)?;
            // The layout sorts the impacts by knot (stably): the same order.
            let mut order: Vec<usize> = (0..impacts.len()).collect();
            order.sort_by_key(|&m| impacts[m].knot);
            let guesses: Vec<_> = order.iter().map(|&m| guess.impacts[m]).collect();
            let x = sequence_guess(task, &base, settings, &guesses, guess.final_time);
            (x, Vec::new(), None, false)
        }
        Start::Warm(w) => match restrict(&base, w, &candidates, settings) {
            Some((x, groups, duals)) => (x, groups, duals, false),
            None => (physics(), Vec::new(), None, true),
        },
    };
    // A re-plan (warm) whose last round does not converge is reported as
    // such, so that the closed loop keeps the plan it tracks (as before
    // issue 25); a first plan gives its last converged round instead.
    let warm = matches!(start, Start::Warm(_)) && !from_guess;
    let ctx = Ctx {
        task,
        impacts,
        settings,
        ipopt,
        base: &base,
        candidates: &candidates,
        keep_last_good: !warm,
        cold: from_guess,
    };
    let guess = x.clone();
    // The pairs in conflict at the start: their groups within the band.
    let near = outside(task, settings, &base, &groups, &candidates, &x);
    let seed = conflicts(&near);
    add_groups(
        task,
        settings,
        &base,
        &mut groups,
        &seed,
        &mut x,
        &mut duals,
    );
    let mut rounds: Vec<Round> = Vec::new();
    let (first, tried) = ctx.rounds(x, groups, duals, &[], &mut rounds)?;
    let budget_left = ipopt
        .ipopt_max_cpu_time
        .map_or(rounds.len() < MAX_ROUNDS, |t| t > spent(&rounds) + 1e-3);
    if first.solved() || !from_guess || !budget_left {
        return Ok(totals(first, rounds));
    }
    // The second pass: from the guess, with every group tried and those
    // near along the guess, the margins continued.
    let mut x = guess;
    let mut groups: Vec<Group> = Vec::new();
    let mut duals = None;
    let near = outside(task, settings, &base, &tried, &candidates, &x);
    let mut all = tried;
    all.extend(near_the_guess(&base, &near));
    if all.is_empty() {
        // No pair near: the second pass would be the first again.
        return Ok(totals(first, rounds));
    }
    add_groups(task, settings, &base, &mut groups, &all, &mut x, &mut duals);
    let (second, _) = ctx.rounds(x, groups, duals, &CONTINUATION, &mut rounds)?;
    let short = |o: &Outcome| o.unmet.as_ref().map_or(f64::INFINITY, |u| u.short);
    let better = second.solved()
        || (second.converged() && (!first.converged() || short(&second) < short(&first)));
    Ok(totals(if better { second } else { first }, rounds))
}

/// The layout of the problem without clearance groups.
fn base_layout(task: &Task, impacts: &[Impact], settings: &CollocationSettings) -> Layout {
    Layout::of_task(task, settings.knots, impacts)
}

/// The outcome of a point that was found without IPOPT (a re-plan's
/// sensitivity correction, [`crate::sensitivity::Sensitivity::correct`])
/// for the problem `nlp` of `task`, `impacts` and `settings` with its
/// clearance groups (the point has their line variables): judged as a solve's last
/// point is, its clearance at the asked margins included
/// ([`SolveStatus::ClearanceUnmet`] when one is unmet, else
/// [`SolveStatus::Solved`]), with 0 iterations, the given `seconds` and
/// `violation` (the corrected point's worst constraint violation, within
/// the correction's tolerance), and IPOPT's status name replaced by
/// [`SENSITIVITY_STATUS`].
///
/// # Errors
/// When the problem cannot be built, or the point does not fit it.
pub fn outcome_at(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    nlp: &mut Transcription,
    point: &crate::sensitivity::Point,
    violation: f64,
    seconds: f64,
) -> Result<Outcome, TrajoptError> {
    validate(task, impacts, settings)?;
    let base = base_layout(task, impacts, settings);
    let candidates = clearance::candidates(task, &base.impacts, settings);
    let ipopt = IpoptSettings::default();
    let ctx = Ctx {
        task,
        impacts,
        settings,
        ipopt: &ipopt,
        base: &base,
        candidates: &candidates,
        keep_last_good: false,
        cold: false,
    };
    let groups = nlp.layout.groups().to_vec();
    let (n, m) = (nlp.num_variables(), nlp.num_constraints());
    if point.x.len() != n || point.lambda.len() != m {
        return Err(TrajoptError::Invalid {
            name: "corrected point".to_owned(),
            value: format!(
                "{} variables and {} multipliers",
                point.x.len(),
                point.lambda.len()
            ),
            expected: format!("{n} variables and {m} multipliers"),
        });
    }
    let mut constraints = vec![0.0; m];
    nlp.constraints(&point.x, &mut constraints);
    let solution = Solution {
        status: SolveStatus::Solved,
        raw_status: 0,
        status_name: SENSITIVITY_STATUS,
        iterations: 0,
        objective: nlp.objective(&point.x),
        x: point.x.clone(),
        lambda: point.lambda.clone(),
        z_lower: point.z_lower.clone(),
        z_upper: point.z_upper.clone(),
        constraints,
        max_violation: violation,
        worst_constraint: None,
        seconds,
    };
    Ok(ctx.finish(&groups, nlp, solution))
}

/// The status name of an [`outcome_at`]: a point corrected by the
/// parametric sensitivity, not returned by IPOPT.
pub const SENSITIVITY_STATUS: &str = "Sensitivity_Correction";

/// What the rounds of [`optimize_from`] share.
struct Ctx<'a> {
    task: &'a Task,
    impacts: &'a [Impact],
    settings: &'a CollocationSettings,
    ipopt: &'a IpoptSettings,
    base: &'a Layout,
    candidates: &'a [Group],
    /// Whether the solves start from the physics guess ([`Outcome::cold`]).
    cold: bool,
    /// Whether a pass whose last solve does not converge gives its last
    /// converged round (else that last solve).
    keep_last_good: bool,
}

/// The seconds of the solves so far.
fn spent(rounds: &[Round]) -> f64 {
    rounds.iter().map(|r| r.seconds).sum()
}

impl Ctx<'_> {
    /// One pass of rounds from `x` with `groups` (their lines in `x`) and
    /// `duals`, at the margins' fractions `stages` (the asked margins when
    /// empty; each next one once the last converged with nothing too close),
    /// appending to `rounds`. Returns the outcome (the last converged round
    /// when the last did not converge) and every group the pass tried.
    fn rounds(
        &self,
        mut x: Vec<f64>,
        mut groups: Vec<Group>,
        mut duals: Option<Duals>,
        stages: &[f64],
        rounds: &mut Vec<Round>,
    ) -> Result<(Outcome, Vec<Group>), TrajoptError> {
        let (task, settings) = (self.task, self.settings);
        let (mut scale, mut stages) = match stages.split_first() {
            Some((first, rest)) => (*first, rest),
            None => (1.0, &[][..]),
        };
        let mut last_good: Option<Outcome> = None;
        loop {
            let stage = scaled(settings, scale);
            let mut round_ipopt = self.ipopt.clone();
            let budget = self.ipopt.ipopt_max_cpu_time;
            round_ipopt.ipopt_max_cpu_time = budget.map(|t| (t - spent(rounds)).max(1e-3));
            let mut nlp =
                Transcription::with_groups(task, self.impacts, &stage, &groups, x.clone());
            if let Some((l, zl, zu)) = duals.take() {
                nlp.set_warm_start(l, zl, zu);
            }
            let solution = solve(&mut nlp, &round_ipopt)?;
            rounds.push(Round {
                status: solution.status,
                iterations: solution.iterations,
                seconds: solution.seconds,
                groups: groups.len(),
                rows: nlp.layout.groups().iter().map(Group::rows).sum(),
                margin_scale: scale,
            });
            let out_of_time = budget.map_or(rounds.len() >= MAX_ROUNDS, |t| spent(rounds) >= t);
            if !solution.status.is_solved() {
                let outcome = match last_good.take().filter(|_| self.keep_last_good) {
                    Some(good) => good,
                    None => self.finish(&groups, &mut nlp, solution),
                };
                return Ok((outcome, groups));
            }
            // At this stage's margins: the pairs outside the problem too close.
            let near = outside(
                task,
                &stage,
                self.base,
                &groups,
                self.candidates,
                &solution.x,
            );
            let violated = near.iter().any(|(_, slack)| *slack < 0.0);
            let next_stage = !violated && scale < 1.0;
            if (!violated && !next_stage) || out_of_time {
                let outcome = self.finish(&groups, &mut nlp, solution);
                return Ok((outcome, groups));
            }
            x = solution.x.clone();
            duals = Some((
                solution.lambda.clone(),
                solution.z_lower.clone(),
                solution.z_upper.clone(),
            ));
            last_good = Some(self.finish(&groups, &mut nlp, solution));
            if next_stage {
                // Rows met and nothing outside too close at this fraction:
                // the next one, from this point.
                scale = stages.first().copied().unwrap_or(1.0);
                stages = stages.get(1..).unwrap_or(&[]);
                continue;
            }
            let new: Vec<Group> = near
                .iter()
                .filter(|(_, slack)| *slack < ACTIVATION_BAND)
                .map(|(g, _)| *g)
                .collect();
            add_groups(
                task,
                settings,
                self.base,
                &mut groups,
                &new,
                &mut x,
                &mut duals,
            );
        }
    }

    /// The outcome of a solve of the problem with `groups` (`nlp`, at any
    /// stage's margins), judged at the asked margins: its worst clearance
    /// (the groups' rows and the pairs outside the problem) and, when IPOPT
    /// converged and one is unmet, the status [`SolveStatus::ClearanceUnmet`].
    fn finish(
        &self,
        groups: &[Group],
        nlp: &mut Transcription<'_>,
        mut solution: Solution,
    ) -> Outcome {
        let (task, settings) = (self.task, self.settings);
        let near = outside(
            task,
            settings,
            self.base,
            groups,
            self.candidates,
            &solution.x,
        );
        // The rows at the asked margins: the solve's own problem when it
        // had them (not built again), else that problem at them.
        let measured = |full: &mut Transcription<'_>| {
            let mut rows = vec![0.0; full.num_constraints()];
            full.constraints(&solution.x, &mut rows);
            let worst = worst_clearance(full, &rows, &near);
            (worst, extract(&full.layout, &solution.x))
        };
        let (worst, trajectory) = if nlp.settings() == settings && nlp.layout.groups() == groups {
            measured(nlp)
        } else {
            measured(&mut Transcription::with_groups(
                task,
                self.impacts,
                settings,
                groups,
                solution.x.clone(),
            ))
        };
        let mut worst_constraint = solution
            .worst_constraint
            .filter(|_| solution.max_violation > 0.0)
            .map(|row| nlp.describe_row(row));
        let unmet = worst.map(|(what, group, short)| {
            let k = group.interval;
            let last = trajectory.t.len().saturating_sub(1);
            let t = (trajectory.t[k.min(last)], trajectory.t[(k + 1).min(last)]);
            Unmet {
                advice: advice(&group, self.impacts, settings),
                what,
                group,
                t,
                short,
            }
        });
        if let Some(u) = unmet.as_ref().filter(|_| solution.status.is_solved()) {
            solution.status = SolveStatus::ClearanceUnmet;
            worst_constraint = Some(u.sentence());
        }
        Outcome {
            worst_clearance: unmet.as_ref().map(|u| (u.what.clone(), u.short)),
            unmet,
            solution,
            trajectory,
            worst_constraint,
            groups: groups.to_vec(),
            rounds: Vec::new(),
            cold: self.cold,
        }
    }
}

/// The fractions of the asked margins a continuation solves for, in order
/// (the last is the asked margins).
pub const CONTINUATION: [f64; 3] = [0.25, 0.6, 1.0];

/// `settings` with the clearance and separation margins scaled by `scale`.
fn scaled(settings: &CollocationSettings, scale: f64) -> CollocationSettings {
    if scale == 1.0 {
        return settings.clone();
    }
    CollocationSettings {
        clearance: settings.clearance * scale,
        quad_separation: settings.quad_separation * scale,
        ..settings.clone()
    }
}

/// `outcome` with the rounds, and its iterations and seconds their sums.
fn totals(mut outcome: Outcome, rounds: Vec<Round>) -> Outcome {
    outcome.solution.iterations = rounds.iter().map(|r| r.iterations).sum();
    outcome.solution.seconds = rounds.iter().map(|r| r.seconds).sum();
    outcome.rounds = rounds;
    outcome
}

/// What to change when `group`'s clearance cannot be met: the pair's
/// impacts nearest its interval at other knots, or off-centre contacts.
fn advice(group: &Group, impacts: &[Impact], settings: &CollocationSettings) -> String {
    let k = group.interval;
    let free = if settings.contact == ContactMode::Free {
        String::new()
    } else {
        ", or off-centre contacts (`contact = \"free\"`)".to_owned()
    };
    // The impact of one of `balls`/`quads` nearest knot k.
    let nearest = |ball: &[usize], quad: &[usize]| {
        impacts
            .iter()
            .filter(|m| ball.contains(&m.ball) || quad.contains(&m.quad))
            .min_by_key(|m| m.knot.abs_diff(k))
            .map(|m| {
                format!(
                    " (e.g. the impact of quad {} on ball {} at knot {})",
                    m.quad, m.ball, m.knot
                )
            })
            .unwrap_or_default()
    };
    match group.pair {
        Pair::BallBall { a, b } => format!(
            "try another knot for an impact of ball {a} or ball {b} near knot {k}{}, so that \
             they do not cross there at once{free}",
            nearest(&[a, b], &[])
        ),
        Pair::QuadBall { quad, ball } => format!(
            "try another knot for an impact of ball {ball} or quad {quad} near knot {k}{}, so \
             that the ball passes the quad elsewhere{free}",
            nearest(&[ball], &[quad])
        ),
        Pair::QuadQuad { a, b } => format!(
            "give quads {a} and {b} more time to pass each other: a later knot for their impacts \
             after knot {k}{} or a longer `duration_max`",
            nearest(&[], &[a, b])
        ),
        Pair::QuadGround { .. } | Pair::BallGround { .. } => String::new(),
    }
}

/// A clearance the plan does not keep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unmet {
    /// The row or interval check, e.g. "clearance of balls 0 and 1 between
    /// knots 37 and 38".
    pub what: String,
    /// Its group (pair and interval).
    pub group: Group,
    /// The interval's times, s.
    pub t: (f64, f64),
    /// By how much it falls short, m.
    pub short: f64,
    /// What to change, in words.
    pub advice: String,
}

impl Unmet {
    /// The shortfall in one sentence: what, when, by how much, and what to
    /// change.
    pub fn sentence(&self) -> String {
        format!(
            "{} (t = {:.3}–{:.3} s), short by {:.3} m; {}",
            self.what, self.t.0, self.t.1, self.short, self.advice
        )
    }
}

/// The groups seeded from a physics guess: every group within
/// [`ACTIVATION_BAND`] of its margin along the guess, except those of a
/// quad and ball planned to touch (the guess has a falling ball near its
/// server before their impact) unless that pair is in conflict.
fn near_the_guess(base: &Layout, near: &[(Group, f64)]) -> Vec<Group> {
    let touching = |p: &Pair| match *p {
        Pair::QuadBall { quad, ball } => base
            .impacts
            .iter()
            .any(|m| m.quad == quad && m.ball == ball),
        _ => false,
    };
    let in_conflict = conflicts(near);
    near.iter()
        .filter(|(g, slack)| {
            *slack < ACTIVATION_BAND && (!touching(&g.pair) || in_conflict.contains(g))
        })
        .map(|(g, _)| *g)
        .collect()
}

/// The groups within [`ACTIVATION_BAND`] of the pairs that have a violated
/// group (negative slack) among `near`.
fn conflicts(near: &[(Group, f64)]) -> Vec<Group> {
    let pairs: Vec<_> = near
        .iter()
        .filter(|(_, slack)| *slack < 0.0)
        .map(|(g, _)| g.pair)
        .collect();
    near.iter()
        .filter(|(g, slack)| *slack < ACTIVATION_BAND && pairs.contains(&g.pair))
        .map(|(g, _)| *g)
        .collect()
}

/// Multipliers of the constraints and of the lower and upper bounds.
type Duals = (Vec<f64>, Vec<f64>, Vec<f64>);

/// A warm start with only its groups that are candidates of this problem
/// (a re-plan's first interval, say, may have lost its rows): the point and
/// (where they fit) multipliers without the others' line variables and
/// rows. `None` when the point does not fit the problem.
fn restrict(
    base: &Layout,
    w: &WarmStart,
    candidates: &[Group],
    settings: &CollocationSettings,
) -> Option<(Vec<f64>, Vec<Group>, Option<Duals>)> {
    let tie = settings.steps == crate::problem::StepMode::PerSegment;
    let old = base.clone().with_step_ties(tie).with_groups(&w.groups);
    if w.x.len() != old.len() {
        return None;
    }
    let kept: Vec<usize> = (0..w.groups.len())
        .filter(|&g| candidates.contains(&w.groups[g]))
        .collect();
    let groups: Vec<Group> = kept.iter().map(|&g| w.groups[g]).collect();
    // Everything before the first line variable and clearance row stays.
    let vars = |v: &[f64]| -> Vec<f64> {
        let mut out = v[..old.line(0)].to_vec();
        for &g in &kept {
            out.extend_from_slice(&v[old.line(g)..old.line(g) + w.groups[g].lines()]);
        }
        out
    };
    let rows = |v: &[f64]| -> Vec<f64> {
        let mut out = v[..old.group_first_row(0)].to_vec();
        for &g in &kept {
            let first = old.group_first_row(g);
            out.extend_from_slice(&v[first..first + w.groups[g].rows()]);
        }
        out
    };
    let fits = w.lambda.len() == old.rows()
        && w.z_lower.len() == old.len()
        && w.z_upper.len() == old.len();
    let duals = fits.then(|| (rows(&w.lambda), vars(&w.z_lower), vars(&w.z_upper)));
    Some((vars(&w.x), groups, duals))
}

/// Checks a sequence guess against its sequence.
fn validate_guess(impacts: &[Impact], guess: &SequenceGuess) -> Result<(), TrajoptError> {
    let bad = |value: String, expected: &str| {
        Err(TrajoptError::Invalid {
            name: "sequence guess".into(),
            value,
            expected: expected.into(),
        })
    };
    if guess.impacts.len() != impacts.len() {
        return bad(
            format!("{} impacts", guess.impacts.len()),
            &format!("one per impact of the sequence ({})", impacts.len()),
        );
    }
    let finite = guess.final_time.is_finite()
        && guess.impacts.iter().all(|g| {
            [g.t, g.pitch, g.offset].iter().all(|v| v.is_finite())
                && [
                    g.quad_position,
                    g.quad_velocity,
                    g.ball_position,
                    g.ball_velocity_after,
                ]
                .iter()
                .all(|v| v.iter().all(|c| c.is_finite()))
        });
    if !finite {
        return bad("a value that is not finite".into(), "finite values");
    }
    Ok(())
}

/// Every candidate group not in `groups`, with its slack at `x` (the
/// pair's distance along the plan minus its margin and bound).
fn outside(
    task: &Task,
    settings: &CollocationSettings,
    base: &Layout,
    groups: &[Group],
    candidates: &[Group],
    x: &[f64],
) -> Vec<(Group, f64)> {
    candidates
        .iter()
        .filter(|g| !groups.contains(g))
        .map(|g| {
            let a = clearance::approach(task, &base.impacts, settings, base, x, g);
            (*g, a.slack)
        })
        .collect()
}

/// Appends `new` to `groups`, their line variables to `x` (initialised from
/// the pairs' closest approach) and zero multipliers to `duals`.
fn add_groups(
    task: &Task,
    settings: &CollocationSettings,
    base: &Layout,
    groups: &mut Vec<Group>,
    new: &[Group],
    x: &mut Vec<f64>,
    duals: &mut Option<Duals>,
) {
    if new.is_empty() {
        return;
    }
    let before = groups.len();
    groups.extend_from_slice(new);
    let layout = base.clone().with_groups(groups);
    x.resize(layout.len(), 0.0);
    for g in before..groups.len() {
        clearance::init_line(task, &base.impacts, settings, &layout, g, x);
    }
    if let Some((lambda, z_lower, z_upper)) = duals {
        let rows: usize = new.iter().map(Group::rows).sum();
        lambda.resize(lambda.len() + rows, 0.0);
        z_lower.resize(layout.len(), 0.0);
        z_upper.resize(layout.len(), 0.0);
    }
}

/// Shortfalls below this (m) count as clean: IPOPT's feasibility is 1e-8
/// at the default tolerances.
const CLEAN: f64 = 1e-6;

/// The worst clearance shortfall: the problem's clearance rows (`rows`,
/// the constraint values of `nlp`) and the pairs outside it, with the
/// group it belongs to.
fn worst_clearance(
    nlp: &Transcription<'_>,
    rows: &[f64],
    outside: &[(Group, f64)],
) -> Option<(String, Group, f64)> {
    let l = &nlp.layout;
    let mut worst: Option<(String, Group, f64)> = None;
    let mut consider = |what: &dyn Fn() -> String, g: Group, short: f64| {
        if short > CLEAN && worst.as_ref().is_none_or(|(_, _, w)| short > *w) {
            worst = Some((what(), g, short));
        }
    };
    for g in 0..l.groups().len() {
        let first = l.group_first_row(g);
        for r in 0..l.groups()[g].rows() {
            if let Some(&v) = rows.get(first + r) {
                let short = if v.is_nan() { f64::INFINITY } else { -v };
                consider(&|| nlp.describe_row(first + r), l.groups()[g], short);
            }
        }
    }
    for (g, slack) in outside {
        consider(&|| g.describe(), *g, -slack);
    }
    worst
}

/// The trajectory stored in a decision vector.
pub fn extract(l: &Layout, x: &[f64]) -> Trajectory {
    let n = l.knots;
    let mut t = vec![0.0; n + 1];
    for k in 0..n {
        t[k + 1] = t[k] + x[l.step(k)];
    }
    let q6 = |at: usize| QuadState::from_column_slice(&x[at..at + 6]);
    let b4 = |at: usize| BallState::from_column_slice(&x[at..at + 4]);
    let quads = (0..l.quads)
        .map(|i| (0..=n).map(|k| q6(l.quad_x(k, i))).collect())
        .collect();
    let inputs = (0..l.quads)
        .map(|i| {
            (0..=n)
                .map(|k| QuadInput::from_column_slice(&x[l.quad_u(k, i)..l.quad_u(k, i) + 2]))
                .collect()
        })
        .collect();
    let balls = (0..l.balls)
        .map(|j| (0..=n).map(|k| b4(l.ball_x(k, j))).collect())
        .collect();
    let impacts = l
        .impacts
        .iter()
        .enumerate()
        .map(|(m, imp)| {
            let quad_pre = q6(l.quad_x(imp.knot, imp.quad));
            let ball_pre = b4(l.ball_x(imp.knot, imp.ball));
            ImpactRecord {
                quad: imp.quad,
                ball: imp.ball,
                knot: imp.knot,
                t: t[imp.knot],
                offset: x[l.offset(m)],
                quad_pre,
                quad_post: q6(l.post(m)),
                ball_pre,
                ball_post: b4(l.post(m) + 6),
            }
        })
        .collect();
    Trajectory {
        t,
        quads,
        inputs,
        balls,
        impacts,
    }
}
