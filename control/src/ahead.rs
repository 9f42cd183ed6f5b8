//! The advanced step of the closed loop's re-plans (Zavala & Biegler's
//! advanced-step NMPC, with sIPOPT's correction).
//!
//! When a plan starts being tracked, the loop knows when its next re-plan
//! is due ([`Due`]: under the re-plan rule, the first control step at or
//! after the planned impact that makes one due) and the state the plan
//! predicts for that moment ([`predicted_state`]: each quad's reference on
//! its planned branch, each ball's ballistic flight from its last knot).
//! The re-plan of that predicted state is solved ahead ([`Ahead::solve`]),
//! and the sensitivity of its optimum to the start state is factored
//! ([`trajopt::sensitivity`]). At the re-plan instant, the measured state
//! differs from the predicted one by `dp`; the corrected point (one
//! back-solve, with the active-set changes the step makes, module
//! [`trajopt::sensitivity`]) is taken when it meets the measured problem's
//! constraints within the correction's tolerance ([`Ahead::correct`]);
//! otherwise the re-plan is an IPOPT solve warm-started from the shifted
//! plan.
//!
//! The ahead solve depends only on the plan, the planner's model as it was
//! when the plan started and the predicted time: it is the same whether it
//! runs at the plan's start (overlapped with the flight, as on a real
//! system) or, as here, just before the re-plan instant; `--realtime`
//! charges it against the flight (its slack: from the plan's start plus
//! its seconds to the re-plan instant) and only the correction at the
//! instant. The restitution identified at the round's impacts is not a
//! parameter of the step: a change of it shows as a violation of the
//! measured problem's reset rows, and the re-plan then falls back to the
//! warm solve.

use crate::closed_loop::{replan_due_after, ReplanRule};
use crate::reference::QuadReference;
use crate::replan::{shift, ActivePlan, Shift};
use crate::tvlqr::Tracker;
use sim::dynamics::ball_flight;
use sim::SceneState;
use trajopt::layout::Layout;
use trajopt::optimize::{outcome_at, Outcome, WarmStart};
use trajopt::sensitivity::{Point, Sensitivity, SensitivitySettings};
use trajopt::transcription::Transcription;
use trajopt::Trajectory;
use trajopt::{CollocationSettings, Group, Impact, Task};

/// The next re-plan as a plan predicts it: when it is due, the plan with
/// the impacts planned before then marked done, and the planner's task as
/// it was when the plan started.
#[derive(Debug, Clone)]
pub(crate) struct Due {
    /// Simulated time of the re-plan, s (a control step).
    pub t: f64,
    /// The plan at that time, as planned.
    pub plan: ActivePlan,
    /// The planner's task (its identified restitution) when this was known.
    pub task: Task,
    /// Simulated time from which this was known (the plan's adoption, or a
    /// failed re-plan's time), s: the ahead solve can start then.
    pub from: f64,
}

impl Due {
    /// The next re-plan of `plan` under `rule` at control period `dt`
    /// (`round_balls`: the balls hit since the last re-plan), planned with
    /// `task`, known from simulated time `from`; `None` when the plan has
    /// no re-plan left.
    pub fn of(
        plan: &ActivePlan,
        task: &Task,
        (rule, round_balls): (ReplanRule, &[usize]),
        dt: f64,
        from: f64,
    ) -> Option<Self> {
        let mut p = plan.clone();
        let mut balls = round_balls.to_vec();
        let order: Vec<usize> = (0..p.impacts.len()).filter(|&m| !p.done[m]).collect();
        for m in order {
            p.done[m] = true;
            let ball = p.impacts[m].ball;
            if replan_due_after(rule, &p, &mut balls, ball) {
                let t_imp = p.t0 + p.trajectory.impacts.get(m)?.t;
                // The first control step at or after the impact.
                let t = ((t_imp / dt) - 1e-9).ceil() * dt;
                return Some(Self {
                    t,
                    plan: p,
                    task: task.clone(),
                    from,
                });
            }
        }
        None
    }

    /// The re-plan at time `t` (the first control step, or a prepared
    /// plan's start): the world starts elsewhere than the plan did, which
    /// the plan predicts as its own start; its solve ahead could start
    /// `lead` seconds before `t = 0`.
    pub fn first_step(plan: &ActivePlan, task: &Task, t: f64, lead: f64) -> Self {
        Self {
            t,
            plan: plan.clone(),
            task: task.clone(),
            from: -lead.max(0.0),
        }
    }
}

/// The state `plan` predicts at simulated time `t`: each quad's reference
/// on the branch planned at `t`, each ball's flight from the last knot at
/// or before `t` (its post-impact state when it was hit there).
pub(crate) fn predicted_state(plan: &ActivePlan, task: &Task, t: f64) -> SceneState {
    let tr = &plan.trajectory;
    let world = &task.model.world;
    let rel = t - plan.t0;
    let quads = (0..task.model.quads.len())
        .map(|i| {
            let r = QuadReference::new(tr, i, &task.model.quads[i], world, plan.t0);
            let b = r.planned_branch(t).min(r.branches.len() - 1);
            r.branches[b].eval(t).0
        })
        .collect();
    let k =
        tr.t.partition_point(|&tk| tk <= rel + 1e-12)
            .saturating_sub(1);
    let balls = (0..task.model.balls.len())
        .map(|b| {
            let x = tr
                .impacts
                .iter()
                .find(|m| m.ball == b && m.knot == k)
                .map_or(tr.balls[b][k], |m| m.ball_post);
            ball_flight(world, &x, rel - tr.t[k])
        })
        .collect();
    SceneState { quads, balls }
}

/// The start state's variables in a problem's layout (the parameters of
/// the sensitivity), quads then balls.
fn parameters(layout: &Layout, nq: usize, nb: usize) -> Vec<usize> {
    let quads = (0..nq).flat_map(|i| (0..6).map(move |j| layout.quad_x(0, i) + j));
    let balls = (0..nb).flat_map(|b| (0..4).map(move |j| layout.ball_x(0, b) + j));
    quads.chain(balls).collect()
}

/// A state's values in the order of [`parameters`].
fn values(state: &SceneState) -> Vec<f64> {
    let quads = state.quads.iter().flat_map(|x| x.iter().copied());
    let balls = state.balls.iter().flat_map(|x| x.iter().copied());
    quads.chain(balls).collect()
}

/// A re-plan solved ahead, for the predicted state, with its factored
/// sensitivity.
#[derive(Clone)]
pub(crate) struct Ahead {
    /// The knot of the plan its start replaces, and its impacts (shifted).
    knot: usize,
    impacts: Vec<Impact>,
    /// The predicted start, in the order of [`parameters`].
    predicted: Vec<f64>,
    /// The task it was solved for (the predicted start, the planner's
    /// model of then).
    task: Task,
    /// The solution's clearance groups and primal–dual point.
    groups: Vec<Group>,
    point: Point,
    /// The collocation settings it was solved with (a final re-plan's
    /// wider goal margin, or soft goals).
    pub settings: CollocationSettings,
    /// Whether its goals were soft.
    pub soft_goals: bool,
    sens: Sensitivity,
    /// Wall-clock seconds of the solve and the factorization.
    pub seconds: f64,
    /// IPOPT iterations of the solve.
    pub iterations: usize,
    /// The tracker of its solution (its gain schedule, computed ahead:
    /// a corrected plan on the same grid reuses it).
    pub tracker: Tracker,
}

/// Solves ahead made once, for the nominal world, and shared read-only by
/// every run of the same first plan (its perturbed trials): a run's
/// re-plan whose problem one of them fits (the same knot replaced and the
/// same impacts left) first corrects that one to its measured state, and
/// makes its own solve ahead only when the correction is refused
/// ([`crate::closed_loop::book`] makes one).
///
/// Its entries are the first control step's solve ahead (the same for
/// every run that starts elsewhere than the plan, so that each would
/// solve the same problem) and the nominal run's own solves ahead. A
/// correction from an entry is an advanced step like a run's own: its
/// solve was ready before the run started, and only the correction is
/// charged at the re-plan instant.
#[derive(Clone, Default)]
pub struct AheadBook {
    entries: std::sync::Arc<Vec<Ahead>>,
    /// The first plan's trajectory and its tracker (the gains every run
    /// of it starts with).
    first: Option<std::sync::Arc<(Trajectory, Tracker)>>,
}

impl std::fmt::Debug for AheadBook {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AheadBook")
            .field("entries", &self.entries.len())
            .finish()
    }
}

impl AheadBook {
    /// A book of `entries`, for runs of the plan of trajectory `first`
    /// whose tracker at its start is `tracker`.
    pub(crate) fn new(entries: Vec<Ahead>, first: Trajectory, tracker: Tracker) -> Self {
        Self {
            entries: std::sync::Arc::new(entries),
            first: Some(std::sync::Arc::new((first, tracker))),
        }
    }

    /// The tracker at the start of a plan of trajectory `first`, when the
    /// book was made for that plan.
    pub(crate) fn tracker_of(&self, first: &Trajectory) -> Option<&Tracker> {
        self.first
            .as_deref()
            .filter(|(t, _)| t == first)
            .map(|(_, tracker)| tracker)
    }

    /// Its solves ahead.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether it has none.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The first entry that `next` fits (corrected read-only: runs share
    /// its factor).
    pub(crate) fn fitting(&self, next: &Shift) -> Option<&Ahead> {
        self.entries.iter().find(|a| a.fits(next))
    }
}

/// What a correction gave.
pub(crate) enum Corrected {
    /// The corrected plan, kept: its outcome.
    Taken(Box<Outcome>),
    /// Refused: why, in words, and the nearest point the correction
    /// reached, as a warm start for the fallback solve (`None`: the
    /// fallback warm-starts from the shifted plan, as a re-plan without the
    /// advanced step does).
    Refused(String, Option<Box<WarmStart>>),
}

impl Ahead {
    /// Solves the re-plan `due` predicts, with `solve` (the loop's re-plan
    /// tries, returning the outcome, whether its goals were soft and the
    /// settings of its last try), and computes its tracker with `track`;
    /// `None` when there is nothing to re-plan
    /// at that time, or the solve or the factorization fails.
    pub fn solve(
        due: &Due,
        collocation: &CollocationSettings,
        solve: impl FnOnce(&Shift) -> (Option<Outcome>, bool, CollocationSettings),
        track: impl FnOnce(&Trajectory) -> Tracker,
    ) -> Option<Self> {
        let clock = std::time::Instant::now();
        let predicted = predicted_state(&due.plan, &due.task, due.t);
        let next = shift(&due.plan, due.t, &predicted, &due.task, collocation)?;
        let (out, soft_goals, settings) = solve(&next);
        let out = out.filter(Outcome::solved)?;
        Self::factored(next, &predicted, &out, (settings, soft_goals), track, clock)
    }

    /// The advanced step of a plan's own start, made from the plan itself:
    /// `out` was solved for the start `plan` predicts at its time 0 (a
    /// juggle's window, planned ahead from the state the last window
    /// predicted), so it is already the solve ahead of a correction at
    /// that instant, and only its sensitivity is factored. `None` when
    /// the plan cannot be shifted or the factorization fails.
    pub fn of_plan(
        plan: &ActivePlan,
        task: &Task,
        collocation: &CollocationSettings,
        out: &Outcome,
        track: impl FnOnce(&Trajectory) -> Tracker,
    ) -> Option<Self> {
        let clock = std::time::Instant::now();
        let predicted = predicted_state(plan, task, plan.t0);
        let next = shift(plan, plan.t0, &predicted, task, collocation)?;
        let settings = (collocation.clone(), false);
        Self::factored(next, &predicted, out, settings, track, clock)
    }

    /// The sensitivity of `out`, the solution of `next` (solved with
    /// `settings`, its goals soft or not), factored; its seconds counted
    /// from `clock`.
    fn factored(
        next: Shift,
        predicted: &SceneState,
        out: &Outcome,
        (settings, soft_goals): (CollocationSettings, bool),
        track: impl FnOnce(&Trajectory) -> Tracker,
        clock: std::time::Instant,
    ) -> Option<Self> {
        let point = Point {
            x: out.solution.x.clone(),
            lambda: out.solution.lambda.clone(),
            z_lower: out.solution.z_lower.clone(),
            z_upper: out.solution.z_upper.clone(),
        };
        let mut nlp = Transcription::with_groups(
            &next.task,
            &next.impacts,
            &settings,
            &out.groups,
            point.x.clone(),
        );
        let (nq, nb) = (next.task.model.quads.len(), next.task.model.balls.len());
        let params = parameters(&nlp.layout, nq, nb);
        let steps: Vec<usize> = (0..nlp.layout.knots).map(|k| nlp.layout.step(k)).collect();
        let sens = Sensitivity::holding(
            &mut nlp,
            &point,
            &params,
            &steps,
            &SensitivitySettings::default(),
        )
        .ok()?;
        let tracker = track(&out.trajectory);
        Some(Self {
            knot: next.knot,
            impacts: next.impacts,
            predicted: values(predicted),
            task: next.task,
            groups: out.groups.clone(),
            point,
            settings,
            soft_goals,
            sens,
            seconds: clock.elapsed().as_secs_f64(),
            iterations: out.solution.iterations,
            tracker,
        })
    }

    /// Whether it was solved for the start `due` predicts (then a run's
    /// own solve ahead of `due` would be this one again).
    pub fn made_for(&self, due: &Due) -> bool {
        self.task.model == due.task.model
            && self.predicted == values(&predicted_state(&due.plan, &due.task, due.t))
    }

    /// Whether it is the measured re-plan `next`'s problem: the same knot
    /// replaced and the same impacts left.
    pub fn fits(&self, next: &Shift) -> bool {
        self.knot == next.knot && self.impacts == next.impacts
    }

    /// Corrects it to the measured re-plan `next` (which it fits): one
    /// back-solve for the measured start, checked on `next`'s problem (its
    /// constraints, bounds and clearance).
    pub fn correct(&self, next: &Shift) -> Corrected {
        let clock = std::time::Instant::now();
        let measured = values(&next.task.start);
        let dp: Vec<f64> = measured
            .iter()
            .zip(&self.predicted)
            .map(|(m, p)| m - p)
            .collect();
        let mut nlp = Transcription::with_groups(
            &next.task,
            &next.impacts,
            &self.settings,
            &self.groups,
            self.point.x.clone(),
        );
        let (corrected, nearest) = self.sens.correct_or_nearest(&mut nlp, &dp);
        let why = match corrected {
            Ok(c) => match outcome_at(
                &next.task,
                &next.impacts,
                &self.settings,
                &mut nlp,
                &c.point,
                c.violation,
                clock.elapsed().as_secs_f64(),
            ) {
                Ok(o) if o.solved() => return Corrected::Taken(Box::new(o)),
                Ok(o) => format!(
                    "the corrected plan leaves a clearance unmet: {}",
                    o.worst_constraint.unwrap_or_default()
                ),
                Err(e) => e.to_string(),
            },
            Err(r) => nlp.explain(&r),
        };
        let warm = nearest.map(|p| Box::new(WarmStart::at(p, self.groups.clone())));
        Corrected::Refused(why, warm)
    }
}
