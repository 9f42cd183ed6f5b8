//! The closed loop: TVLQR tracking in the hybrid simulator, with re-planning
//! after impacts (the seed paper's low-frequency MPC).
//!
//! Re-plan rules (`[plan] replan`): `round` re-plans right after the impact
//! that completes a round — every ball hit at most once since the last
//! re-plan, and the next planned impact would hit a ball of the round again;
//! `impact` re-plans after every planned impact; `never` tracks the first
//! plan to the end. A re-plan starts from the simulated state, keeps the
//! remaining impacts (their knots shifted), shrinks the horizon and is
//! warm-started from the previous plan's remaining knots (primal point). A
//! re-plan that does not solve is recorded and the previous plan is kept.
//! With `realtime`, a new plan takes effect only once its measured solve
//! time has elapsed in simulated time.

use crate::output::{judge, Replan, Verdict};
use crate::plan::{collocation_of, task_of};
use crate::scenario::Scenario;
use sim::hybrid::{Body, EventKind, SimLog, SimSettings, SimStatus, Simulator};
use trajopt::layout::Layout;
use trajopt::{
    optimize, Impact, IpoptOption, IpoptSettings, LinearSolver, OptionValue, Outcome, SolveStatus,
    Tracker, Trajectory, TvlqrSettings, WarmStart,
};

/// IPOPT settings of a warm-started re-plan, from those of the run (the
/// user's `--ipopt` options, applied last, still override them): start
/// close to the central path of the previous solution, skip MUMPS's matrix
/// scalings if MUMPS is the linear solver (their analysis cost 19 of the
/// first re-plan's 55 ms on paper-two-by-two, for no fewer iterations;
/// Volley's own solver, the default, has none), and stop at feasibility 1e-6
/// (defects, resets, guards: the plan's dynamics stay exact to that) with a
/// scaled optimality error of 1e-5 instead of the cold solve's 1e-8, as an
/// MPC step does: the next re-plan replaces the plan after the next impacts
/// anyway. On paper-two-by-two this (with `mu_init` 1e-7 instead of 1e-6)
/// takes the re-plans from 9 and 7 iterations to 3 and 3, with the same
/// closed-loop ball errors to 0.1 mm. (The cold solve keeps MUMPS's
/// scalings: without them it needs 54–82 iterations instead of 49–52.)
pub fn replan_ipopt(run: &IpoptSettings) -> IpoptSettings {
    let mut s = run.clone();
    s.ipopt_tol = 1e-5;
    s.ipopt_constr_viol_tol = 1e-6;
    s.ipopt_mu_strategy = "monotone".to_owned();
    let mumps = s.linear_solver() == Some(LinearSolver::Mumps);
    let extra = [
        ("mumps_permuting_scaling", OptionValue::Int(0), mumps),
        ("mumps_scaling", OptionValue::Int(0), mumps),
        ("mu_init", OptionValue::Num(1e-7), true),
        ("warm_start_bound_push", OptionValue::Num(1e-6), true),
        ("warm_start_mult_bound_push", OptionValue::Num(1e-6), true),
        ("warm_start_slack_bound_push", OptionValue::Num(1e-6), true),
    ];
    let given: Vec<String> = s.ipopt_options.iter().map(|o| o.key.clone()).collect();
    let ours = extra
        .into_iter()
        .filter(|(key, _, applies)| *applies && !given.iter().any(|g| g == key))
        .map(|(key, value, _)| IpoptOption {
            key: key.to_owned(),
            value,
        });
    s.ipopt_options = ours.chain(std::mem::take(&mut s.ipopt_options)).collect();
    s
}

/// Options of a closed-loop run.
#[derive(Debug, Clone, Default)]
pub struct LoopOptions {
    /// TVLQR weights.
    pub tvlqr: TvlqrSettings,
    /// Delay each new plan by its measured solve time.
    pub realtime: bool,
    /// Simulator settings.
    pub sim: SimSettings,
}

/// The record of a closed-loop run.
#[derive(Debug, Clone)]
pub struct LoopRun {
    /// Samples and events.
    pub log: SimLog,
    /// How the run ended.
    pub status: SimStatus,
    /// Every re-plan.
    pub replans: Vec<Replan>,
    /// The verdict (scenario goals, plus planned-contact checks).
    pub verdict: Verdict,
}

struct Current {
    trajectory: Trajectory,
    x: Vec<f64>,
    lambda: Vec<f64>,
    z_lower: Vec<f64>,
    z_upper: Vec<f64>,
    impacts: Vec<Impact>,
    /// Which of `impacts` have happened.
    done: Vec<bool>,
    t0: f64,
}

impl Current {
    /// Marks the first planned impact of quad `quad` on ball `ball` that
    /// has not happened yet as done; `None` if the plan has none (an
    /// unplanned contact).
    fn claim(&mut self, quad: usize, ball: usize) -> Option<usize> {
        let m = (0..self.impacts.len()).find(|&m| {
            !self.done[m] && self.impacts[m].quad == quad && self.impacts[m].ball == ball
        })?;
        self.done[m] = true;
        Some(m)
    }

    fn end(&self) -> f64 {
        self.t0 + self.trajectory.t[self.trajectory.t.len() - 1]
    }
}

/// Runs the closed loop from the first plan `first` of the fixed sequence.
pub fn run(
    s: &Scenario,
    impacts: &[Impact],
    first: &Outcome,
    ipopt: &IpoptSettings,
    opts: &LoopOptions,
) -> LoopRun {
    let model = &s.model;
    let dt = 1.0 / s.plan.control_rate;
    let mut sorted = impacts.to_vec();
    sorted.sort_by_key(|m| m.knot);
    let mut cur = Current {
        trajectory: first.trajectory.clone(),
        x: first.solution.x.clone(),
        lambda: first.solution.lambda.clone(),
        z_lower: first.solution.z_lower.clone(),
        z_upper: first.solution.z_upper.clone(),
        done: vec![false; sorted.len()],
        impacts: sorted,
        t0: 0.0,
    };
    let mut tracker = Tracker::new(model, &cur.trajectory, 0.0, dt, &opts.tvlqr);
    let mut pending: Option<(f64, Tracker, Current)> = None;
    let mut replans = Vec::new();
    let mut unplanned: Vec<String> = Vec::new();
    let mut round_balls: Vec<usize> = Vec::new();
    let mut sim = match Simulator::new(
        model,
        s.start.clone(),
        s.plan.control_rate,
        opts.sim.clone(),
    ) {
        Ok(sim) => sim,
        Err(e) => {
            let log = SimLog::default();
            let status = SimStatus::ReachedEnd;
            let mut verdict = judge(s, &log, &status);
            verdict.achieved = false;
            verdict.failure = Some(format!("the simulator could not start: {e}"));
            return LoopRun {
                log,
                status,
                replans,
                verdict,
            };
        }
    };
    let mut seen_events = 0;
    let mut status = SimStatus::ReachedEnd;
    let mut step = 0u64;
    loop {
        let t_end = pending.as_ref().map_or(cur.end(), |(_, _, c)| c.end());
        let now = sim.time();
        if now >= t_end - 1e-9 {
            break;
        }
        step += 1;
        let target = (step as f64 * dt).min(t_end);
        status = sim.advance_to(target, &mut tracker);
        if matches!(status, SimStatus::Terminated { .. }) {
            break;
        }
        // Swap in a pending plan whose delay has elapsed.
        if pending
            .as_ref()
            .is_some_and(|(t_on, _, _)| sim.time() >= *t_on - 1e-12)
        {
            if let Some((_, mut tr, mut c)) = pending.take() {
                // Impacts during the delay belong to the new plan too.
                let t0 = c.t0;
                for e in sim.log().events.iter().filter(|e| e.t >= t0) {
                    if let (EventKind::QuadBall, [Body::Quad(i), Body::Ball(j)]) =
                        (e.kind, &e.bodies[..])
                    {
                        if c.claim(*i, *j).is_some() {
                            sim::hybrid::Controller::on_event(&mut tr, e);
                        }
                    }
                }
                tracker = tr;
                cur = c;
            }
        }
        // New events: match them to planned impacts.
        let mut replan_due = false;
        let events = &sim.log().events;
        for e in &events[seen_events..] {
            match (e.kind, &e.bodies[..]) {
                (EventKind::QuadBall, [Body::Quad(i), Body::Ball(j)]) => match cur.claim(*i, *j) {
                    Some(_) => match s.plan.replan {
                        crate::scenario::Replan::Impact => replan_due = true,
                        crate::scenario::Replan::Round => {
                            round_balls.push(*j);
                            let next = (0..cur.impacts.len()).find(|&m| !cur.done[m]);
                            if let Some(n) = next {
                                if round_balls.contains(&cur.impacts[n].ball) {
                                    replan_due = true;
                                }
                            }
                        }
                        crate::scenario::Replan::Never => {}
                    },
                    None => unplanned.push(format!(
                        "quad {i} hit ball {j} at t = {:.3} s, which the plan did not have",
                        e.t
                    )),
                },
                (EventKind::BallBall, [Body::Ball(a), Body::Ball(b)]) => unplanned.push(format!(
                    "balls {a} and {b} collided at t = {:.3} s, which the plan did not have",
                    e.t
                )),
                _ => {}
            }
        }
        seen_events = events.len();
        if replan_due && (0..cur.done.len()).any(|m| !cur.done[m]) {
            round_balls.clear();
            let t_r = sim.time();
            let clock = std::time::Instant::now();
            match replan(s, &cur, t_r, sim.state(), ipopt) {
                Ok((out, next)) => {
                    // Latency: the whole re-plan (warm start, NLP set-up,
                    // IPOPT, extraction) and, when it is used, the new
                    // plan's gains; not IPOPT alone.
                    let next_tracker = out
                        .solved()
                        .then(|| Tracker::new(model, &next.trajectory, t_r, dt, &opts.tvlqr));
                    let latency = clock.elapsed().as_secs_f64();
                    replans.push(Replan {
                        t: t_r,
                        seconds: latency,
                        status: out.solution.status,
                        iterations: out.solution.iterations,
                    });
                    if let Some(next_tracker) = next_tracker {
                        let delay = if opts.realtime { latency } else { 0.0 };
                        let t_on = t_r + delay;
                        if delay <= 0.0 {
                            tracker = next_tracker;
                            cur = next;
                        } else {
                            pending = Some((t_on, next_tracker, next));
                        }
                    }
                }
                Err(Some(r)) => replans.push(r),
                Err(None) => {}
            }
        }
    }
    let log = sim.into_log();
    let mut verdict = judge(s, &log, &status);
    let mut failures: Vec<String> = verdict.failure.take().into_iter().collect();
    failures.extend(unplanned);
    let missed: Vec<String> = (0..cur.impacts.len())
        .filter(|&m| !cur.done[m])
        .map(|m| {
            let i = cur.impacts[m];
            format!(
                "the planned impact of quad {} on ball {} did not happen",
                i.quad, i.ball
            )
        })
        .collect();
    failures.extend(missed);
    verdict.achieved = failures.is_empty();
    verdict.failure = (!failures.is_empty()).then(|| failures.join("; "));
    LoopRun {
        log,
        status,
        replans,
        verdict,
    }
}

/// Re-plans from `state` at time `t_r`: the remaining impacts, a shorter
/// grid, warm-started from the remaining knots of the current plan.
/// `Err(None)` when no re-plan is possible (too close to the next impact or
/// the end), `Err(Some(record))` when the NLP could not even run.
fn replan(
    s: &Scenario,
    cur: &Current,
    t_r: f64,
    state: &sim::SceneState,
    ipopt: &IpoptSettings,
) -> Result<(Outcome, Current), Option<Replan>> {
    let tr = &cur.trajectory;
    let n = tr.t.len() - 1;
    let rel = t_r - cur.t0;
    let k_r = tr.t.partition_point(|&t| t <= rel + 1e-9);
    if k_r >= n {
        return Err(None);
    }
    let remaining: Vec<Impact> = (0..cur.impacts.len())
        .filter(|&m| !cur.done[m])
        .map(|m| cur.impacts[m])
        .collect();
    if remaining.iter().any(|m| m.knot <= k_r) {
        return Err(None);
    }
    let shifted: Vec<Impact> = remaining
        .iter()
        .map(|m| Impact {
            knot: m.knot - k_r,
            ..*m
        })
        .collect();
    let n_new = n - k_r;
    let mut settings = collocation_of(s);
    settings.knots = n_new;
    if n_new < 2 {
        return Err(None);
    }
    let mut task = task_of(s);
    task.start = state.clone();
    task.duration_max = s.task.duration_max - t_r;
    task.duration_min = (s.task.duration_min - t_r).max(0.0);
    if task.duration_max < n_new as f64 * settings.h_min {
        return Err(None);
    }
    // Primal–dual warm start: the remaining knots of the current plan, with
    // their multipliers; knot 0 is the measured state.
    let nq = s.model.quads.len();
    let nb = s.model.balls.len();
    let tie = settings.steps == trajopt::StepMode::PerSegment;
    let old = Layout::new(n, nq, nb, &cur.impacts).with_step_ties(tie);
    let new = Layout::new(n_new, nq, nb, &shifted).with_step_ties(tie);
    let (var_map, row_map) = new.shift_map(&old, k_r);
    let pick = |v: &[f64], map: &[Option<usize>]| -> Vec<f64> {
        map.iter()
            .map(|o| o.and_then(|i| v.get(i).copied()).unwrap_or(0.0))
            .collect()
    };
    let mut x = pick(&cur.x, &var_map);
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
        lambda: pick(&cur.lambda, &row_map),
        z_lower: pick(&cur.z_lower, &var_map),
        z_upper: pick(&cur.z_upper, &var_map),
    };
    let ipopt = &replan_ipopt(ipopt);
    match optimize(&task, &shifted, &settings, ipopt, Some(&warm)) {
        Ok(out) => {
            let next = Current {
                trajectory: out.trajectory.clone(),
                x: out.solution.x.clone(),
                lambda: out.solution.lambda.clone(),
                z_lower: out.solution.z_lower.clone(),
                z_upper: out.solution.z_upper.clone(),
                done: vec![false; new.impacts.len()],
                impacts: new.impacts.clone(),
                t0: t_r,
            };
            Ok((out, next))
        }
        Err(_) => Err(Some(Replan {
            t: t_r,
            seconds: 0.0,
            status: SolveStatus::Error,
            iterations: 0,
        })),
    }
}
