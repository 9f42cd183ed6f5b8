//! Windows for two or more balls.
//!
//! **Who serves which ball.** Each ball keeps one quad for the whole run
//! ([`assignment`]): the balls, sorted by their station's x, are dealt to
//! the quads, sorted by their start's x, in contiguous blocks of at most
//! `⌈balls / quads⌉`, split where the stations lie closest to their quads
//! (three balls on two quads: the two nearer the left quad go to it, or
//! the two nearer the right one to that one). A quad then juggles its
//! block side by side, the balls' stations apart in x.
//!
//! **A window** plans, from its start, the next impact of each ball in
//! order of arrival ([`arrivals`]) while it can be hit and followed by
//! half the [`TAIL`] before the window must end ([`window_impacts`]): each
//! ball's goal is its station as an apex box ([`task::BallGoal::apex`]:
//! the apex of the flight after its impact inside the station, the
//! flight's `ẋ` within `drift_speed`), each quad ends hovering at home,
//! the final time free within the horizon and before any ball comes back
//! down (the balls it hits, after their rise to the station and fall back;
//! the balls it does not hit, at their arrival) less [`RETURN_MARGIN`].
//! The impact knots split the window in proportion to the predicted
//! arrivals. A window that does not solve so is tried once more with only
//! its first impact ([`plan_window`]).
//!
//! **The phase** ([`steer_phase`]): the first ball a quad hits in a window
//! aims its apex so that the quad's balls come down evenly spaced. What
//! each ball's impacts show is learned ([`Learned`]): where it is really
//! hit (the period is reckoned from there) and its apex bias, which moves
//! its apex box.
//!
//! **The switch.** Only the window's first impacts are kept, as a
//! receding horizon does: the window is tracked until its *switch*,
//! [`SWITCH`] of the way into the first gap between its impacts at least
//! [`GOOD_GAP`] long (else the longest; after the last impact the gap
//! runs to the window's end), at least [`SWITCH_LEAD`] before the gap's
//! end unless that is past halfway. The impacts before it are kept; the
//! rest of the window (the other balls' impacts, the quads' way home) is
//! the look-ahead that keeps the next window feasible. The next window is
//! planned from the state the plan in effect predicts at the switch, as
//! soon as the kept impacts have happened.
//!
//! **Warm starts** ([`WarmCache`]): from the last window with the same
//! impact pairs, cut at [`MANY_WARM_MAX_ITER`], else cold.

use super::{JuggleProblem, Planned};
use nalgebra::Vector2;
use sim::SceneState;
use std::collections::HashMap;
use std::sync::Arc;
use task::{BallGoal, Impact, Task};
use trajopt::optimize::WarmStart;
use trajopt::{optimize, CollocationSettings, IpoptSettings};

/// Time a window keeps after its last impact, s: for the quads to get home.
pub const TAIL: f64 = 0.3;

/// How long before a ball's next arrival at its quad a window must end, s.
pub const RETURN_MARGIN: f64 = 0.1;

/// Where in the gap after a window's first impact its switch falls (0..1):
/// late, so that the next window has time to be planned after the impact.
pub const SWITCH: f64 = 0.7;

/// The least time from a switch to the next impact, s (unless that is
/// more than half the gap): the next window's first knots.
pub const SWITCH_LEAD: f64 = 0.1;

/// The most IPOPT iterations of a warm-started window before the cold
/// solve: in a perturbed 60 s run of one quad with two balls, 158 of 163
/// warm windows solved within 40 (at 25, 71 of 84: each failure costs the
/// cut iterations and a cold solve of 30–75, 0.1–0.2 s).
pub const MANY_WARM_MAX_ITER: usize = 40;

/// A gap between impacts long enough for a switch, s: a window keeps its
/// impacts up to the first such gap (two quads hitting nearly at once are
/// kept together), so that the next window has time to be planned.
pub const GOOD_GAP: f64 = 0.25;

/// Ball `j`'s quad, per ball (module docs): the balls in order of their
/// station's x are split into contiguous blocks, at most one per quad in
/// order of its start's x (so quads never cross to serve; a quad far from
/// every station may get none), no block longer than `⌈balls / quads⌉`,
/// and of those splits the one with the least total distance in x from
/// each station to its quad's start (the first such in order, on a tie).
pub fn assignment(task: &Task) -> Vec<usize> {
    let (nq, nb) = (task.start.quads.len(), task.ball_goals.len());
    let mut quads: Vec<usize> = (0..nq).collect();
    quads.sort_by(|&a, &b| task.start.quads[a][0].total_cmp(&task.start.quads[b][0]));
    let mut balls: Vec<usize> = (0..nb).collect();
    balls.sort_by(|&a, &b| {
        task.ball_goals[a].position[0].total_cmp(&task.ball_goals[b].position[0])
    });
    if nq == 0 || nb == 0 {
        return vec![0; nb];
    }
    let most = nb.div_ceil(nq);
    let distance = |rank: usize, q: usize| {
        let d = (task.ball_goals[balls[rank]].position[0] - task.start.quads[quads[q]][0]).abs();
        // Finite, so that some split is always the least (a checked
        // scenario has finite positions).
        if d.is_finite() {
            d
        } else {
            f64::MAX / 16.0
        }
    };
    // Dynamic programming over (ball rank, its quad, its block's length so
    // far): the least distance of balls 0..=rank, and where it came from.
    let index = |q: usize, len: usize| q * most + (len - 1);
    let mut cost = vec![vec![f64::INFINITY; nq * most]; nb];
    let mut from = vec![vec![usize::MAX; nq * most]; nb];
    for q in 0..nq {
        cost[0][index(q, 1)] = distance(0, q);
    }
    for rank in 1..nb {
        for q in 0..nq {
            for len in 1..=most {
                let c = cost[rank - 1][index(q, len)];
                if !c.is_finite() {
                    continue;
                }
                // The next ball to the same quad, or to a later one.
                let moves = (len < most)
                    .then_some((q, len + 1))
                    .into_iter()
                    .chain((q + 1..nq).map(|n| (n, 1)));
                for (n, l) in moves {
                    let total = c + distance(rank, n);
                    if total < cost[rank][index(n, l)] - 1e-12 {
                        cost[rank][index(n, l)] = total;
                        from[rank][index(n, l)] = index(q, len);
                    }
                }
            }
        }
    }
    let mut at = (0..nq * most)
        .min_by(|&a, &b| cost[nb - 1][a].total_cmp(&cost[nb - 1][b]))
        .unwrap_or(0);
    let mut split = vec![0; nb];
    for rank in (0..nb).rev() {
        split[rank] = at / most;
        at = from[rank][at];
    }
    let mut out = vec![0; nb];
    for (rank, &j) in balls.iter().enumerate() {
        out[j] = quads.get(split[rank]).copied().unwrap_or(0);
    }
    out
}

/// The window task from `start`: every ball's station as its apex box
/// with the flight's `ẋ` within `drift_speed` of 0, every quad home at the
/// end, the final time within the horizon.
pub fn window_task(task: &Task, start: &SceneState, duration_max: f64, drift_speed: f64) -> Task {
    Task {
        start: start.clone(),
        quad_goals: task
            .start
            .quads
            .iter()
            .map(|q| Some(super::home(q)))
            .collect(),
        ball_goals: task
            .ball_goals
            .iter()
            .map(|g| BallGoal {
                velocity: Some(Vector2::zeros()),
                velocity_tolerance: drift_speed,
                apex: true,
                ..g.clone()
            })
            .collect(),
        duration_min: 0.0,
        duration_max,
        model: task.model.clone(),
    }
}

/// The window's impacts and its longest duration: in order of arrival,
/// each ball that comes down to its quad's contact height early enough
/// to be hit and followed by at least half the [`TAIL`] before the window
/// must end; the window ends before any ball's next arrival (module
/// docs), the balls it does not hit included. The knots are in
/// proportion to the predicted times, at least two apart, within
/// `3..=N − 3`.
///
/// # Errors
/// A sentence when no ball can be hit in the window or the knots do not
/// fit.
pub fn window_impacts(
    task: &Task,
    quad_of: &[usize],
    learned: &Learned,
    horizon: f64,
    knots: usize,
) -> Result<(Vec<Impact>, f64), String> {
    window_impacts_upto(task, quad_of, learned, (horizon, knots), usize::MAX)
}

/// [`window_impacts`] with at most `limit` impacts (the balls left out end
/// the window before they arrive); `grid` is the horizon and the knots.
///
/// # Errors
/// As [`window_impacts`].
pub fn window_impacts_upto(
    task: &Task,
    quad_of: &[usize],
    learned: &Learned,
    grid: (f64, usize),
    limit: usize,
) -> Result<(Vec<Impact>, f64), String> {
    let (horizon, knots) = grid;
    let mut end = horizon;
    let mut hit: Vec<(f64, usize, usize)> = Vec::new();
    for a in arrivals(task, quad_of, learned) {
        let (t, q, j, back) = (a.t, a.quad, a.ball, a.t + a.period - RETURN_MARGIN);
        let fits = t + 0.5 * TAIL <= end.min(horizon - 0.5 * TAIL) && back > t + 0.5 * TAIL;
        if fits && hit.len() < limit {
            hit.push((t, q, j));
            end = end.min(back);
        } else {
            end = end.min(t - RETURN_MARGIN);
        }
    }
    // A ball left out may end the window before an earlier one's tail.
    while hit.last().is_some_and(|h| h.0 + 0.5 * TAIL > end) {
        if let Some((t, _, _)) = hit.pop() {
            end = end.min(t - RETURN_MARGIN);
        }
    }
    let last = hit.last().map(|a| a.0).ok_or_else(|| {
        format!("no ball can be hit and followed by {:.2} s before the horizon ({horizon} s) or another ball's arrival", 0.5 * TAIL)
    })?;
    let span = (last + TAIL).min(end);
    let mut out: Vec<Impact> = Vec::with_capacity(hit.len());
    for &(t, q, j) in &hit {
        let want = (knots as f64 * t / span).round() as usize;
        let knot = out.last().map_or(want.max(3), |m| want.max(m.knot + 2));
        if knot + 3 > knots {
            return Err(format!(
                "{knots} knots do not fit the window's {} impacts (each two knots apart, three at either end)",
                hit.len()
            ));
        }
        out.push(Impact::new(q, j, knot));
    }
    Ok((out, end))
}

/// A ball's next arrival at its quad.
#[derive(Debug, Clone, Copy)]
pub struct Arrival {
    /// When it comes down to where its quad hits it, s.
    pub t: f64,
    /// Its quad.
    pub quad: usize,
    /// The ball.
    pub ball: usize,
    /// Where its quad hits it: the ball's height at its impacts so far
    /// ([`Learned`]), else its quad's contact height at home, m.
    pub contact: f64,
    /// Its nominal bounce period there: up to its station's centre and
    /// back, s.
    pub period: f64,
}

/// Every ball's next arrival at its quad (in flight from `task.start`), in
/// time order; a ball that never comes down to it has none.
pub fn arrivals(task: &Task, quad_of: &[usize], learned: &Learned) -> Vec<Arrival> {
    let world = &task.model.world;
    let mut out: Vec<Arrival> = quad_of
        .iter()
        .enumerate()
        .filter_map(|(j, &q)| {
            let home_y = task.quad_goals[q].map_or(task.start.quads[q][1], |g| g[1]);
            let yc = learned.contact(j).unwrap_or_else(|| {
                sim::geometry::contact_height(&task.model.quads[q], home_y, &task.model.balls[j])
            });
            let t = sim::dynamics::ball_time_to_height(world, &task.start.balls[j], yc)?;
            let rise = (task.ball_goals[j].position[1] - yc).max(0.0);
            Some(Arrival {
                t,
                quad: q,
                ball: j,
                contact: yc,
                period: 2.0 * (2.0 * rise / world.gravity).sqrt(),
            })
        })
        .collect();
    out.sort_by(|a, b| a.t.total_cmp(&b.t));
    out
}

/// How much of a phase error one window corrects (0..1).
pub const PHASE_GAIN: f64 = 0.5;

/// How far a window may move a ball's aim, as a fraction of its station's
/// half-width: the rest is margin for what is not known yet (a
/// restitution off by its σ moves the apex by about twice that fraction
/// of the rise).
pub const STEER_REACH: f64 = 0.3;

/// How much of an apex error one impact corrects (0..1).
pub const BIAS_GAIN: f64 = 0.5;

/// What the run has learned of each ball from its impacts, as running
/// estimates with [`BIAS_GAIN`]:
/// - its *apex bias*, how much higher its apexes come out than the window
///   plans had them, m (tracking errors at the hit, a quad a little late
///   or slow, bias them the same way every bounce; the windows aim that
///   much the other way, as the restitution estimate corrects the model);
/// - its *contact*, the height at which its quad hits it, m (the quads
///   rise to meet their balls: arrivals, periods and the phase are
///   reckoned there).
#[derive(Debug, Clone, Default)]
pub struct Learned {
    bias: Vec<f64>,
    contact: Vec<Option<f64>>,
}

impl Learned {
    /// Learns from the impacts a window made (`done`) against its plan.
    pub fn observe(
        &mut self,
        plan: &trajopt::optimize::Trajectory,
        done: &[super::JuggleImpact],
        world: &sim::World,
    ) {
        for m in done {
            if self.bias.len() <= m.ball {
                self.bias.resize(m.ball + 1, 0.0);
                self.contact.resize(m.ball + 1, None);
            }
            let y = m.ball_post[1];
            let c = &mut self.contact[m.ball];
            *c = Some(c.map_or(y, |c| c + BIAS_GAIN * (y - c)));
            let Some(p) = plan
                .impacts
                .iter()
                .find(|p| p.ball == m.ball && p.quad == m.quad)
            else {
                continue;
            };
            let planned = super::apex(world, &p.ball_post.into());
            if let (Some(a), Some(b)) = (m.apex, planned) {
                self.bias[m.ball] += BIAS_GAIN * (a[1] - b[1] - self.bias[m.ball]);
            }
        }
    }

    /// Ball `j`'s apex bias, m.
    pub fn bias(&self, j: usize) -> f64 {
        self.bias.get(j).copied().unwrap_or(0.0)
    }

    /// The height at which ball `j` is hit, once known, m.
    pub fn contact(&self, j: usize) -> Option<f64> {
        self.contact.get(j).copied().flatten()
    }
}

/// Steers the phase of each quad's balls toward even spacing: the first
/// ball a quad hits in the window (`impacts`) aims its apex (the centre of
/// the apex box, which shrinks to stay inside the station; the aim moves
/// by at most [`STEER_REACH`] of it) so that it comes back `P/n` after the
/// last of the quad's other `n − 1` balls arrives, `P` its period from its
/// contact height ([`Learned`]); a window corrects [`PHASE_GAIN`] of the
/// error. The flight from contact height `y_c` to an
/// apex `h` above and back lasts `2√(2h/g)`. Every ball's box is then
/// moved down by its apex bias ([`Learned`], at most its half-width): it
/// is where the plan's apex must be for the world's to be in the station.
pub fn steer_phase(task: &mut Task, quad_of: &[usize], impacts: &[Impact], learned: &Learned) {
    let all = arrivals(task, quad_of, learned);
    let g = task.model.world.gravity;
    let mut seen: Vec<usize> = Vec::new();
    for m in impacts {
        let first = !seen.contains(&m.quad);
        seen.push(m.quad);
        let goal_y = task.ball_goals[m.ball].position[1];
        let phase = all
            .iter()
            .find(|a| a.ball == m.ball)
            .filter(|_| first)
            .and_then(|a| {
                let others: Vec<&Arrival> = all
                    .iter()
                    .filter(|o| o.quad == m.quad && o.ball != m.ball)
                    .collect();
                let last = others.iter().map(|o| o.t).reduce(f64::max)?;
                let n = (others.len() + 1) as f64;
                let want = a.period + PHASE_GAIN * ((last - a.t) + a.period / n - a.period);
                Some(a.contact + g * want.max(0.0).powi(2) / 8.0 - goal_y)
            })
            .unwrap_or(0.0);
        let goal = &mut task.ball_goals[m.ball];
        let reach = STEER_REACH * goal.tolerance;
        let shift = phase.clamp(-reach, reach);
        let bias = learned.bias(m.ball).clamp(-goal.tolerance, goal.tolerance);
        goal.position[1] += shift - bias;
        goal.tolerance -= shift.abs();
    }
}

/// The switch of a window's plan (module docs), s from its start: in the
/// first gap between its impacts (or after the last, to its end) at
/// least [`GOOD_GAP`] long, else in the longest.
pub fn switch_time(tr: &trajopt::optimize::Trajectory) -> f64 {
    let end = tr.t.last().copied().unwrap_or(0.0);
    let mut times: Vec<f64> = tr.impacts.iter().map(|m| m.t).collect();
    times.sort_by(f64::total_cmp);
    if times.is_empty() {
        return end;
    }
    times.push(end);
    let gaps: Vec<(f64, f64)> = times.windows(2).map(|w| (w[0], w[1] - w[0])).collect();
    let (first, gap) = gaps
        .iter()
        .copied()
        .find(|g| g.1 >= GOOD_GAP)
        .or_else(|| gaps.iter().copied().max_by(|a, b| a.1.total_cmp(&b.1)))
        .unwrap_or((end, 0.0));
    first + (SWITCH * gap).min(gap - SWITCH_LEAD).max(0.5 * gap)
}

/// The windows' warm starts, by their impact pairs in order: the knots
/// and the primal–dual point of the last window solved with those pairs
/// (shared, so that a copy of the cache, kept to undo a solve, is cheap).
pub type WarmCache = HashMap<Vec<(usize, usize)>, Arc<(Vec<Impact>, WarmStart)>>;

/// A window solved: its task (the phase steered), impacts and outcome.
struct Solved {
    task: Task,
    impacts: Vec<Impact>,
    outcome: trajopt::Outcome,
}

/// One try at a window from `start` with at most `limit` impacts:
/// warm-started from the last window with the same impact pairs (its
/// knots, cut at [`MANY_WARM_MAX_ITER`]), else cold from the physics guess
/// with fresh knots. A solved window's point joins the cache.
fn try_window(
    problem: &JuggleProblem<'_>,
    start: &SceneState,
    collocation: &CollocationSettings,
    (cache, learned): (&mut WarmCache, &Learned),
    limit: usize,
) -> Result<Solved, String> {
    let j = problem.juggle;
    let draft = window_task(problem.task, start, j.horizon, j.drift_speed);
    let quad_of = assignment(problem.task);
    let grid = (j.horizon, collocation.knots);
    let (fresh, end) = window_impacts_upto(&draft, &quad_of, learned, grid, limit)?;
    let mut task = Task {
        duration_max: end,
        ..draft
    };
    steer_phase(&mut task, &quad_of, &fresh, learned);
    let key: Vec<(usize, usize)> = fresh.iter().map(|m| (m.quad, m.ball)).collect();
    let solve = |impacts: &[Impact], warm: Option<&WarmStart>, ipopt: &IpoptSettings| {
        optimize(&task, impacts, collocation, ipopt, warm)
            .map_err(|e| format!("the window's NLP could not run: {e}"))
    };
    let mut done = None;
    if let Some((impacts, point)) = cache.get(&key).map(|e| &**e) {
        let warm_ipopt = IpoptSettings {
            ipopt_max_iter: MANY_WARM_MAX_ITER.min(problem.ipopt.ipopt_max_iter),
            ..problem.ipopt.clone()
        };
        let o = solve(impacts, Some(point), &warm_ipopt)?;
        if o.solved() {
            done = Some((impacts.clone(), o));
        }
    }
    let (impacts, outcome) = match done {
        Some(d) => d,
        None => (fresh.clone(), solve(&fresh, None, problem.ipopt)?),
    };
    if outcome.solved() {
        cache.insert(key, Arc::new((impacts.clone(), outcome.point())));
    }
    Ok(Solved {
        task,
        impacts,
        outcome,
    })
}

/// Plans a window from `start` (warm, else cold); when it does not solve
/// with every ball's next impact, once more with only the first (no
/// look-ahead: the window ends before the next ball arrives).
///
/// # Errors
/// A sentence when the window cannot be set up or its NLP does not solve.
pub fn plan_window(
    problem: &JuggleProblem<'_>,
    start: &SceneState,
    collocation: &CollocationSettings,
    cache: &mut WarmCache,
    learned: &Learned,
) -> Result<Planned, String> {
    let clock = std::time::Instant::now();
    let mut w = try_window(problem, start, collocation, (cache, learned), usize::MAX)?;
    if !w.outcome.solved() && w.impacts.len() > 1 {
        if let Ok(one) = try_window(problem, start, collocation, (cache, learned), 1) {
            if one.outcome.solved() {
                w = one;
            }
        }
    }
    let seconds = clock.elapsed().as_secs_f64();
    if !w.outcome.solved() {
        return Err(format!(
            "the window's NLP did not solve ({}, worst constraint {})",
            w.outcome.solution.status.as_str(),
            w.outcome.worst_constraint.as_deref().unwrap_or("none")
        ));
    }
    let stop = switch_time(&w.outcome.trajectory);
    Ok(Planned {
        task: w.task,
        outcome: w.outcome,
        impacts: w.impacts,
        seconds,
        stop: Some(stop),
    })
}
