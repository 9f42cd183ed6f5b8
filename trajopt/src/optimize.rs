//! Solving the collocation NLP for a fixed impact sequence, from a
//! physics-based guess, the sequencer's abstract solution or a warm start
//! ([`Start`]), with the outer loop that adds clearance groups
//! ([`crate::clearance`]) where the plan comes near what it must avoid.

use crate::clearance::{self, Group, Pair, ACTIVATION_BAND, MAX_ROUNDS};
use crate::guess::{clearing_guess, sequence_guess};
use crate::ipopt::{solve, IpoptSettings, Solution, SolveStatus};
use crate::layout::Layout;
use crate::nlp::Nlp;
use crate::problem::{
    CollocationSettings, ContactMode, Impact, SequenceGuess, Task, TrajoptError,
};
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
/// The outer loop of [`crate::clearance`] (its module documentation):
///
/// 1. **Seeding.** From the physics guess (a fixed sequence: with free
///    contacts, the guess whose offsets clear best,
///    [`crate::guess::clearing_guess`]) every group whose pair comes
///    within [`ACTIVATION_BAND`] of its margin along the guess, except a
///    quad and ball planned to touch that are not in conflict there; from
///    the sequencer's guess or a warm start, the groups of a warm start
///    and the band's groups of each pair in conflict at the start. Each
///    new line starts along the pair's separating direction at the point.
/// 2. **Rounds.** After each solve, if a pair outside the problem comes
///    closer than its margin and bound, every outside group within the band
///    is added (the rows of every round are kept) and the problem is solved
///    again from the solution (multipliers kept, the new rows' at 0).
/// 3. **Continuation.** When a solve with clearance rows does not converge,
///    the margins are continued from [`CONTINUATION`]'s first fraction up
///    to the asked ones, each stage from the last; the rounds go on at each
///    stage.
/// 4. **Budget.** The rounds share the solve's time budget
///    (`ipopt_max_cpu_time`, a wall-clock deadline): each gets what the
///    earlier ones left, and the loop ends when it is spent (without a
///    budget, after [`MAX_ROUNDS`] solves).
///
/// The outcome is the last solve's, or, when that one did not converge,
/// the last that did (its groups and point). Its status is
/// [`SolveStatus::ClearanceUnmet`] when IPOPT converged but a row at the
/// asked margins, or the interval check of a pair outside the problem, is
/// still unmet ([`Outcome::worst_clearance`], [`Outcome::unmet`]).
/// `solution.iterations` and `solution.seconds` are the sums over the
/// solves.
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
    let base = Layout::new(
        settings.knots,
        task.model.quads.len(),
        task.model.balls.len(),
        impacts,
    );
    let candidates = clearance::candidates(task, &base.impacts, settings);
    let physics = || (clearing_guess(task, &base, settings, &candidates), true);
    let ((mut x, from_guess), mut groups, mut duals) = match start {
        Start::Physics => (physics(), Vec::new(), None),
        Start::Sequence(guess) => {
            validate_guess(impacts, guess)?;
            // The layout sorts the impacts by knot (stably): the same order.
            let mut order: Vec<usize> = (0..impacts.len()).collect();
            order.sort_by_key(|&m| impacts[m].knot);
            let guesses: Vec<_> = order.iter().map(|&m| guess.impacts[m]).collect();
            let x = sequence_guess(task, &base, settings, &guesses, guess.final_time);
            ((x, false), Vec::new(), None)
        }
        Start::Warm(w) => match restrict(&base, w, &candidates, settings) {
            Some((x, groups, duals)) => ((x, false), groups, duals),
            None => (physics(), Vec::new(), None),
        },
    };
    let near = outside(task, settings, &base, &groups, &candidates, &x);
    let seed = if from_guess {
        near_the_guess(&base, &near)
    } else {
        conflicts(&near)
    };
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
    // The rounds share the wall-clock budget of `ipopt`: each gets what the
    // earlier ones left, and the loop ends when nothing is left.
    let mut round_ipopt = ipopt.clone();
    // The fraction of the asked margins this stage solves for (1 unless
    // continued), and the stages still to come.
    let mut scale = 1.0;
    let mut stages: &[f64] = &[];
    let mut continued = false;
    // The last converged round, kept for when a later one fails.
    let mut last_good: Option<Outcome> = None;
    loop {
        let stage = scaled(settings, scale);
        let mut nlp = Transcription::with_groups(task, impacts, &stage, &groups, x.clone());
        let warm = duals.clone();
        if let Some((l, zl, zu)) = warm {
            nlp.set_warm_start(l, zl, zu);
        }
        let solution = solve(&mut nlp, &round_ipopt)?;
        let spent: f64 = rounds.iter().map(|r| r.seconds).sum::<f64>() + solution.seconds;
        let budget_left = ipopt.ipopt_max_cpu_time.map(|t| t - spent);
        round_ipopt.ipopt_max_cpu_time = budget_left.map(|t| t.max(1e-3));
        rounds.push(Round {
            status: solution.status,
            iterations: solution.iterations,
            seconds: solution.seconds,
            groups: groups.len(),
            rows: nlp.layout.groups().iter().map(Group::rows).sum(),
            margin_scale: scale,
        });
        if std::env::var_os("VOLLEY_DEBUG_ROUNDS").is_some() {
            eprintln!("round {:?} {} {}", rounds.last(), solution.status_name, solution.objective);
        }
        let out_of_time = budget_left.is_some_and(|t| t <= 0.0)
            || (ipopt.ipopt_max_cpu_time.is_none() && rounds.len() >= MAX_ROUNDS);
        let converged = solution.status.is_solved();
        if !converged {
            // A failed solve with clearance rows: continue the margins from
            // small, from this solve's start, unless already continuing.
            if !groups.is_empty() && !continued && !out_of_time {
                continued = true;
                scale = CONTINUATION[0];
                stages = &CONTINUATION[1..];
                continue;
            }
            let outcome = match last_good.take() {
                Some(good) => good,
                None => finish(task, impacts, settings, &base, &candidates, &groups, nlp, solution),
            };
            return Ok(totals(outcome, rounds));
        }
        // At this stage's margins: the pairs outside the problem too close.
        let near = outside(task, &stage, &base, &groups, &candidates, &solution.x);
        let violated = near.iter().any(|(_, slack)| *slack < 0.0);
        let next_stage = !violated && scale < 1.0;
        if (!violated && !next_stage) || out_of_time {
            let outcome = finish(task, impacts, settings, &base, &candidates, &groups, nlp, solution);
            return Ok(totals(outcome, rounds));
        }
        x = solution.x.clone();
        duals = Some((
            solution.lambda.clone(),
            solution.z_lower.clone(),
            solution.z_upper.clone(),
        ));
        last_good = Some(finish(task, impacts, settings, &base, &candidates, &groups, nlp, solution));
        if next_stage {
            // Rows met and nothing outside too close at this fraction: the next one.
            scale = stages.first().copied().unwrap_or(1.0);
            stages = stages.get(1..).unwrap_or(&[]);
            continue;
        }
        let new: Vec<Group> = near
            .iter()
            .filter(|(_, slack)| *slack < ACTIVATION_BAND)
            .map(|(g, _)| *g)
            .collect();
        add_groups(task, settings, &base, &mut groups, &new, &mut x, &mut duals);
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

/// The outcome of a solve of the problem with `groups` (`nlp`, at any
/// stage's margins), judged at the asked margins of `settings`: its
/// worst clearance (the groups' rows and the pairs outside the problem)
/// and, when IPOPT converged and one is unmet, the status
/// [`SolveStatus::ClearanceUnmet`].
#[allow(clippy::too_many_arguments)]
fn finish(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    base: &Layout,
    candidates: &[Group],
    groups: &[Group],
    nlp: Transcription<'_>,
    mut solution: Solution,
) -> Outcome {
    let near = outside(task, settings, base, groups, candidates, &solution.x);
    // The rows at the asked margins (the solve's own when it had them).
    let mut full = Transcription::with_groups(task, impacts, settings, groups, solution.x.clone());
    let mut rows = vec![0.0; full.num_constraints()];
    full.constraints(&solution.x, &mut rows);
    let worst = worst_clearance(&full, &rows, &near);
    let trajectory = extract(&full.layout, &solution.x);
    let mut worst_constraint = solution
        .worst_constraint
        .filter(|_| solution.max_violation > 0.0)
        .map(|row| nlp.describe_row(row));
    let unmet = worst.map(|(what, group, short)| {
        let k = group.interval;
        let t = (trajectory.t[k], trajectory.t[(k + 1).min(trajectory.t.len() - 1)]);
        Unmet {
            advice: advice(&group, impacts, settings),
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
    }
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
