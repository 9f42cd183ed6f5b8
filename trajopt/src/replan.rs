//! Re-planning from a plan in progress: the warm-start shift.
//!
//! A re-plan at time `t_r` keeps the impacts that have not happened, starts
//! at the first knot `k_r` of the current plan after `t_r` (its grid
//! shrinks to `N − k_r` intervals, every remaining impact knot moves down
//! by `k_r`), starts from the measured state, and is warm-started from the
//! current plan's primal–dual point: new knot `j ≥ 1` takes old knot
//! `k_r + j` ([`Layout::shift_map`]), the first step spans from `t_r` to
//! old knot `k_r + 1`, and knot 0 is the measured state.

use crate::clearance::Group;
use crate::layout::Layout;
use crate::optimize::{Outcome, Trajectory, WarmStart};
use crate::problem::{CollocationSettings, Impact, StepMode, Task};
use sim::SceneState;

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
        let mut sorted = impacts.to_vec();
        sorted.sort_by_key(|m| m.knot);
        Self {
            trajectory: outcome.trajectory.clone(),
            point: WarmStart {
                x: outcome.solution.x.clone(),
                lambda: outcome.solution.lambda.clone(),
                z_lower: outcome.solution.z_lower.clone(),
                z_upper: outcome.solution.z_upper.clone(),
                groups: outcome.groups.clone(),
            },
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
}

/// A re-planning problem: the shifted task, impacts and grid, and the warm start.
#[derive(Debug, Clone)]
pub struct Shift {
    /// The first knot of the current plan that the new one starts at (the
    /// new plan's knot 0 is the measured state at `t_r`).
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
    let k_r = tr.t.partition_point(|&t| t <= rel + 1e-9);
    if k_r >= n {
        return None;
    }
    let remaining: Vec<Impact> = plan.remaining().copied().collect();
    if remaining.iter().any(|m| m.knot <= k_r) {
        return None;
    }
    let shifted: Vec<Impact> = remaining
        .iter()
        .map(|m| Impact {
            knot: m.knot - k_r,
            ..*m
        })
        .collect();
    let n_new = n - k_r;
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
    let old = Layout::new(n, nq, nb, &plan.impacts)
        .with_step_ties(tie)
        .with_groups(&plan.point.groups);
    // The clearance groups of the intervals that remain, moved down by k_r.
    let groups: Vec<Group> = plan
        .point
        .groups
        .iter()
        .filter(|g| g.interval >= k_r)
        .map(|g| Group {
            interval: g.interval - k_r,
            ..*g
        })
        .collect();
    let new = Layout::new(n_new, nq, nb, &shifted)
        .with_step_ties(tie)
        .with_groups(&groups);
    let (var_map, row_map) = new.shift_map(&old, k_r);
    let pick = |v: &[f64], map: &[Option<usize>]| -> Vec<f64> {
        map.iter()
            .map(|o| o.and_then(|i| v.get(i).copied()).unwrap_or(0.0))
            .collect()
    };
    let mut x = pick(&plan.point.x, &var_map);
    // New knot j ≥ 1 stands for old knot k_r + j: the first step spans from
    // now to that knot's time.
    if let Some(&t1) = tr.t.get(k_r + 1) {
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
        knot: k_r,
        task,
        impacts: new.impacts.clone(),
        settings,
        warm,
    })
}
