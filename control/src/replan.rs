//! Re-planning from a plan in progress: the warm-start shift.
//!
//! A re-plan at time `t_r`, inside the current plan's interval
//! `[t_s, t_{s+1})`, keeps the impacts that have not happened, starts from
//! the measured state at `t_r` in place of knot `s` (its grid shrinks to
//! `N − s` intervals, every remaining impact knot moves down by `s`), and
//! is warm-started from the current plan's primal–dual point: new knot
//! `j ≥ 1` takes old knot `s + j` ([`Layout::shift_map`]) and the first
//! step spans from `t_r` to old knot `s + 1`. No time is lost: the new
//! grid reaches every old knot after `t_r`, at its time — except that a
//! first step under `h_min` is not allowed, so when `t_r` is that close to
//! `t_{s+1}`, knot `s + 1` is the one replaced (and the first step reaches
//! `t_{s+2}`).

use sim::SceneState;
use trajopt::clearance::Group;
use trajopt::layout::Layout;
use trajopt::optimize::{Outcome, Trajectory, WarmStart};
use trajopt::{CollocationSettings, Impact, StepMode, Task};

/// A plan being tracked: its trajectory and primal–dual point, its impacts
/// (in knot order) and which of them have happened, and when it started.
#[derive(Debug, Clone)]
pub struct ActivePlan {
    /// The optimized trajectory (its times from the plan's start).
    pub trajectory: Trajectory,
    /// The primal–dual point of its solve.
    pub point: WarmStart,
    /// Its impacts, in knot order (the layout's order).
    pub impacts: Vec<Impact>,
    /// Which of `impacts` have happened.
    pub done: Vec<bool>,
    /// Simulated time at which the plan starts, s.
    pub t0: f64,
}

impl ActivePlan {
    /// The plan of a solve of `impacts` that starts at time `t0`.
    pub fn new(outcome: &Outcome, impacts: &[Impact], t0: f64) -> Self {
        Self::from_parts(outcome.trajectory.clone(), outcome.point(), impacts, t0)
    }

    /// A plan from its parts: a trajectory, the primal–dual point it came
    /// from, its impacts, and its start time.
    pub fn from_parts(
        trajectory: Trajectory,
        point: WarmStart,
        impacts: &[Impact],
        t0: f64,
    ) -> Self {
        let mut sorted = impacts.to_vec();
        sorted.sort_by_key(|m| m.knot);
        Self {
            trajectory,
            point,
            done: vec![false; sorted.len()],
            impacts: sorted,
            t0,
        }
    }

    /// Marks the first planned impact of quad `quad` on ball `ball` that
    /// has not happened yet as done; `None` if the plan has none (an
    /// unplanned contact).
    pub fn claim(&mut self, quad: usize, ball: usize) -> Option<usize> {
        let m = (0..self.impacts.len()).find(|&m| {
            !self.done[m] && self.impacts[m].quad == quad && self.impacts[m].ball == ball
        })?;
        self.done[m] = true;
        Some(m)
    }

    /// The impacts that have not happened, in knot order.
    pub fn remaining(&self) -> impl Iterator<Item = &Impact> {
        self.impacts
            .iter()
            .zip(&self.done)
            .filter(|(_, done)| !**done)
            .map(|(m, _)| m)
    }

    /// Simulated time at which the plan ends, s.
    pub fn end(&self) -> f64 {
        self.t0 + self.trajectory.t[self.trajectory.t.len() - 1]
    }

    /// The state the plan predicts at simulated time `t` (clamped to its
    /// span): each quad on the reference branch planned then
    /// ([`crate::reference`]: the collocation's Hermite spline), each ball
    /// in free flight from the last knot at or before `t` (its post-impact
    /// state at its impact knots).
    pub fn state_at(&self, model: &sim::Model, t: f64) -> SceneState {
        let tr = &self.trajectory;
        let tau = (t - self.t0).clamp(0.0, tr.t[tr.t.len() - 1]);
        let quads = model
            .quads
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let r = crate::reference::QuadReference::new(tr, i, p, &model.world, 0.0);
                let b = r.planned_branch(tau).min(r.branches.len() - 1);
                r.branches[b].eval(tau).0
            })
            .collect();
        let k = tr.t.partition_point(|&tk| tk <= tau).saturating_sub(1);
        let balls = (0..model.balls.len())
            .map(|j| {
                sim::dynamics::ball_flight(&model.world, &tr.ball_leaving(j, k), tau - tr.t[k])
            })
            .collect();
        SceneState { quads, balls }
    }
}

/// A re-planning problem: the shifted task, impacts and grid, and the warm start.
#[derive(Debug, Clone)]
pub struct Shift {
    /// The knot `s` of the current plan that the measured state at `t_r`
    /// replaces (the last knot at or before `t_r`; the new plan's knot `j`
    /// is the old knot `s + j`).
    pub knot: usize,
    /// The task from `t_r`: the measured start, the duration window shortened by `t_r`.
    pub task: Task,
    /// The remaining impacts with their knots shifted down by `knot`.
    pub impacts: Vec<Impact>,
    /// The collocation settings with `N − knot` intervals.
    pub settings: CollocationSettings,
    /// The warm start from the current plan.
    pub warm: WarmStart,
}

/// The re-planning problem at simulated time `t_r` from the measured
/// `state`, for a plan of `task` and `settings`; `None` when no re-plan is
/// possible (too close to the next remaining impact or to the end).
pub fn shift(
    plan: &ActivePlan,
    t_r: f64,
    state: &SceneState,
    task: &Task,
    settings: &CollocationSettings,
) -> Option<Shift> {
    let tr = &plan.trajectory;
    let n = tr.t.len() - 1;
    let rel = t_r - plan.t0;
    // The first knot after t_r, and the one before it, which the measured
    // state replaces; or, when t_r is less than h_min before that first
    // knot, the first knot itself (the new first step then reaches the
    // knot after it: a step under h_min is not allowed).
    let k_r = tr.t.partition_point(|&t| t <= rel + 1e-9);
    if k_r >= n {
        return None;
    }
    let s = if tr.t[k_r] - rel >= settings.h_min {
        k_r - 1
    } else {
        k_r
    };
    let remaining: Vec<Impact> = plan.remaining().copied().collect();
    if remaining.iter().any(|m| m.knot <= s) {
        return None;
    }
    let shifted: Vec<Impact> = remaining
        .iter()
        .map(|m| Impact {
            knot: m.knot - s,
            ..*m
        })
        .collect();
    if s >= n {
        return None;
    }
    let n_new = n - s;
    let mut settings = settings.clone();
    settings.knots = n_new;
    if n_new < 2 {
        return None;
    }
    let mut task = task.clone();
    task.start = state.clone();
    task.duration_max -= t_r;
    task.duration_min = (task.duration_min - t_r).max(0.0);
    if task.duration_max < n_new as f64 * settings.h_min {
        return None;
    }
    let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
    let tie = settings.steps == StepMode::PerSegment;
    let old = Layout::of_task(&task, n, &plan.impacts)
        .with_step_ties(tie)
        .with_groups(&plan.point.groups);
    // The clearance groups of the intervals that remain, moved down by s.
    let groups: Vec<Group> = plan
        .point
        .groups
        .iter()
        .filter(|g| g.interval >= s)
        .map(|g| Group {
            interval: g.interval - s,
            ..*g
        })
        .collect();
    let new = Layout::of_task(&task, n_new, &shifted)
        .with_step_ties(tie)
        .with_groups(&groups);
    let (var_map, row_map) = new.shift_map(&old, s);
    let pick = |v: &[f64], map: &[Option<usize>]| -> Vec<f64> {
        map.iter()
            .map(|o| o.and_then(|i| v.get(i).copied()).unwrap_or(0.0))
            .collect()
    };
    let mut x = pick(&plan.point.x, &var_map);
    // New knot j ≥ 1 stands for old knot s + j: the first step spans from
    // now to that knot's time.
    if let Some(&t1) = tr.t.get(s + 1) {
        x[new.step(0)] = (t1 - rel).clamp(settings.h_min, settings.h_max);
    }
    for i in 0..nq {
        x[new.quad_x(0, i)..new.quad_x(0, i) + 6].copy_from_slice(state.quads[i].as_slice());
    }
    for b in 0..nb {
        x[new.ball_x(0, b)..new.ball_x(0, b) + 4].copy_from_slice(state.balls[b].as_slice());
    }
    let warm = WarmStart {
        x,
        lambda: pick(&plan.point.lambda, &row_map),
        z_lower: pick(&plan.point.z_lower, &var_map),
        z_upper: pick(&plan.point.z_upper, &var_map),
        groups,
    };
    Some(Shift {
        knot: s,
        task,
        impacts: new.impacts.clone(),
        settings,
        warm,
    })
}
