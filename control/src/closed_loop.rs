//! The closed loop: TVLQR tracking in the hybrid simulator, with re-planning
//! after impacts (the seed paper's low-frequency MPC).
//!
//! Re-plan rules ([`ReplanRule`]): `round` re-plans right after the impact
//! that completes a round — every ball hit at most once since the last
//! re-plan, and the next planned impact would hit a ball of the round
//! again; `impact` re-plans after every planned impact; `never` tracks the
//! first plan to the end. A re-plan starts from the simulated state, keeps
//! the remaining impacts (their knots shifted), shrinks the horizon and is
//! warm-started from the previous plan's remaining knots
//! ([`crate::replan::shift`]). A re-plan that does not solve is recorded
//! (with its error, if it could not even run) and the previous plan is
//! kept. A re-plan whose IPOPT solve converged but whose clearance is
//! unmet (`clearance_unmet`, the shortfall in its `worst_constraint`) is
//! recorded as such and *is* tracked: it starts from the measured state,
//! so it predicts the balls' flights as they now are and meets every
//! other constraint, whereas the previous plan's clearance was established
//! from a state the world has left; the retries below (a wider final goal
//! box, soft goals) are for goals that can no longer be reached, not for
//! clearance, and are not run for it. (With the outer loop's rounds under
//! the re-plan's time budget this is rare.) With `realtime`, a new plan takes effect only once its measured
//! solve time has elapsed in simulated time.
//!
//! The run is judged by [`crate::verdict::judge`] against the task, and
//! also fails when a planned impact did not happen or a contact happened
//! that the plan did not have (a quad–ball impact not planned, a ball–ball
//! collision).

use crate::estimate::RestitutionEstimate;
use crate::replan::{shift, ActivePlan};
use crate::robustness::{noise_rng, Noisy, Plant};
use crate::tvlqr::{Tracker, TvlqrSettings};
use crate::verdict::{judge, Verdict};
use crate::ControlError;
use serde::{Deserialize, Serialize};
use sim::hybrid::{Body, Controller, EventKind, SimLog, SimSettings, SimStatus, Simulator};
use trajopt::ipopt::{IpoptOption, IpoptSettings, LinearSolver, OptionValue, SolveStatus};
use trajopt::optimize::optimize;
use trajopt::{CollocationSettings, Task, TerminalMode};

/// When the closed loop re-plans (`[plan] replan`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReplanRule {
    /// After every round of impacts (the seed paper's rule; the default).
    #[default]
    Round,
    /// After every impact.
    Impact,
    /// Never: track the first plan to the end.
    Never,
}

impl ReplanRule {
    /// The scenario format's name: `round`, `impact` or `never`.
    pub fn as_str(self) -> &'static str {
        match self {
            ReplanRule::Round => "round",
            ReplanRule::Impact => "impact",
            ReplanRule::Never => "never",
        }
    }
}

/// Settings of a closed-loop run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LoopSettings {
    /// TVLQR update rate, Hz (default 200): inputs are held for `1 / control_rate`.
    pub control_rate: f64,
    /// When to re-plan (default [`ReplanRule::Round`]).
    pub replan: ReplanRule,
    /// Delay each new plan by its measured solve time (default false).
    pub realtime: bool,
    /// Wall-clock budget of one re-plan, s (default 5): a re-plan that
    /// runs out of it (IPOPT `Time_Limit_Exceeded`) is recorded and the
    /// plan being tracked is kept, as an online re-planner must. Perturbed
    /// worlds can give IPOPT a restoration phase whose KKT matrices delay
    /// their pivots front after front: seconds per factorization (one
    /// re-plan of rotation-3x3 took 18 s in 4 iterations).
    pub replan_time_limit: f64,
    /// Re-plan (and re-compute the gains) with each ball's restitution as
    /// identified from its impacts so far ([`crate::estimate`]) instead of
    /// the task's (default true).
    pub estimate_restitution: bool,
    /// TVLQR weights.
    pub tvlqr: TvlqrSettings,
    /// Simulator settings.
    pub sim: SimSettings,
}

impl Default for LoopSettings {
    fn default() -> Self {
        Self {
            control_rate: 200.0,
            replan: ReplanRule::Round,
            realtime: false,
            replan_time_limit: 5.0,
            estimate_restitution: true,
            tvlqr: TvlqrSettings::default(),
            sim: SimSettings::default(),
        }
    }
}

/// One re-planning of a closed-loop run (plan-format.md, `simulation.replans`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplanRecord {
    /// Time at which the re-plan started, s.
    pub t: f64,
    /// Wall-clock time of the whole re-plan, s: warm start, NLP set-up,
    /// IPOPT and the new TVLQR gains.
    pub seconds: f64,
    /// How the solve ended (`clearance_unmet`: converged, a clearance
    /// unmet, tracked all the same; module documentation).
    pub status: SolveStatus,
    /// IPOPT iterations of the re-plan (extra key).
    pub iterations: usize,
    /// Why the re-plan could not run at all (extra key; absent when it ran).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// The worst violated constraint of a re-plan that did not solve, in
    /// words (extra key); for `clearance_unmet`, the unmet clearance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub worst_constraint: Option<String>,
    /// The re-plan's trajectory (its times from `t`), when it converged
    /// (solved, or `clearance_unmet`) and was tracked from then on (plan-format.md: the same layout as the
    /// plan's `trajectory`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trajectory: Option<trajopt::optimize::Trajectory>,
    /// Whether it was solved with soft goals (extra key, absent when
    /// false): the boxes could not all be reached any more, and the plan
    /// minimises the balls' squared distances to their goals instead.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub soft_goals: bool,
}

/// How a planned impact went in the simulation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImpactOutcome {
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
    /// When it happened, s.
    pub t: f64,
    /// When the plan in effect had it, s.
    pub planned_t: f64,
    /// How far the ball's velocity after it was from the plan's, m/s.
    pub velocity_error: f64,
}

/// The record of a closed-loop run.
#[derive(Debug, Clone)]
pub struct LoopRun {
    /// Samples and events.
    pub log: SimLog,
    /// How the run ended.
    pub status: SimStatus,
    /// Every re-plan, in time order.
    pub replans: Vec<ReplanRecord>,
    /// Every planned impact that happened, in time order.
    pub impacts: Vec<ImpactOutcome>,
    /// The verdict: the task's goals, and the planned contacts.
    pub verdict: Verdict,
    /// When the run was stopped at its deadline ([`LoopProblem::deadline`])
    /// before its end, the time it had reached, s; `None` if it was not.
    pub out_of_time: Option<f64>,
}

/// IPOPT settings of a warm-started re-plan, from those of the run (the
/// user's extra options, applied last, still override them): start close
/// to the central path of the previous solution, skip MUMPS's matrix
/// scalings if MUMPS is the linear solver (their analysis cost 19 of the
/// first re-plan's 55 ms on paper-two-by-two, for no fewer iterations;
/// Volley's own solver, the default, has none), and stop at feasibility
/// 1e-6 (defects, resets, guards: the plan's dynamics stay exact to that)
/// with a scaled optimality error of 1e-5 instead of the cold solve's 1e-8,
/// as an MPC step does: the next re-plan replaces the plan after the next
/// impacts anyway. On paper-two-by-two this (with `mu_init` 1e-7 instead of
/// 1e-6) takes the re-plans from 9 and 7 iterations to 3 and 3, with the
/// same closed-loop ball errors to 0.1 mm. (The cold solve keeps MUMPS's
/// scalings: without them it needs 54–82 iterations instead of 49–52.)
pub fn replan_ipopt(run: &IpoptSettings) -> IpoptSettings {
    let mut s = run.clone();
    // A re-plan is an MPC step: one that needs more than this is not worth
    // waiting for (the previous plan is kept).
    s.ipopt_max_iter = s.ipopt_max_iter.min(REPLAN_MAX_ITER);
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

/// Most IPOPT iterations of a re-plan (warm-started re-plans of the paper
/// tasks take 3–16).
const REPLAN_MAX_ITER: usize = 100;

/// The goal margin of a final re-plan's second try: after the last impact
/// the balls fly freely and exactly as measured, so a plan that ends with
/// them anywhere inside their boxes achieves the task.
const FINAL_GOAL_MARGIN: f64 = 0.02;

/// Weight of the soft goals of a re-plan's last try, 1/m² (a 1 cm miss
/// costs about what a paper task's whole effort does).
const SOFT_GOAL_WEIGHT: f64 = 1e4;

/// What a closed loop needs besides the first plan: the task, how it was
/// planned, and how to run.
#[derive(Debug, Clone, Copy)]
pub struct LoopProblem<'a> {
    /// The task (its start is the run's start).
    pub task: &'a Task,
    /// The collocation settings of the first plan (re-plans shrink its grid).
    pub collocation: &'a CollocationSettings,
    /// The IPOPT settings of the first plan (re-plans use [`replan_ipopt`] of them).
    pub ipopt: &'a IpoptSettings,
    /// How to run.
    pub settings: &'a LoopSettings,
    /// When the run must stop (its share of the caller's wall-clock
    /// budget), if ever: re-plans get `ipopt_max_cpu_time` from what is
    /// left, and a run still going at the deadline ends there, not achieved.
    pub deadline: Option<std::time::Instant>,
    /// The world the run happens in, when it is not the task's (its true
    /// model, start and rotor noise, [`crate::robustness`]); the planner
    /// still plans with the task's model, from the measured state.
    pub plant: Option<&'a Plant>,
}

impl<'a> LoopProblem<'a> {
    /// A run of `task` in its own world with no deadline (set `deadline`
    /// and `plant` by struct update where wanted).
    pub fn new(
        task: &'a Task,
        collocation: &'a CollocationSettings,
        ipopt: &'a IpoptSettings,
        settings: &'a LoopSettings,
    ) -> Self {
        Self {
            task,
            collocation,
            ipopt,
            settings,
            deadline: None,
            plant: None,
        }
    }
}

/// Runs the closed loop from `first`, a solved plan from time 0
/// ([`ActivePlan::new`]).
///
/// # Errors
/// [`ControlError::Simulator`] when the simulator cannot start (settings
/// out of range, a start state that does not match the model), and
/// [`ControlError::Invalid`] for invalid loop settings. A run that fails
/// its task is an `Ok` whose verdict says why.
pub fn run(problem: LoopProblem<'_>, first: ActivePlan) -> Result<LoopRun, ControlError> {
    let LoopProblem {
        task,
        collocation,
        ipopt,
        settings,
        deadline,
        plant,
    } = problem;
    let rate = settings.control_rate;
    if !(rate.is_finite() && rate > 0.0) {
        return Err(ControlError::Invalid {
            name: "control_rate".into(),
            value: rate.to_string(),
            expected: "a finite rate > 0 Hz".into(),
        });
    }
    let budget = settings.replan_time_limit;
    if !(budget.is_finite() && budget > 0.0 && budget <= 86_400.0) {
        return Err(ControlError::Invalid {
            name: "replan_time_limit".into(),
            value: budget.to_string(),
            expected: "a finite budget in (0, 86400] s".into(),
        });
    }
    settings.tvlqr.validate()?;
    let dt = 1.0 / rate;
    // The planner's model: the task's, with the balls' restitution as
    // identified so far (when estimated).
    let mut planning = task.clone();
    let mut estimate = RestitutionEstimate::new(task.model.balls.len());
    let (world, start) = match plant {
        Some(p) => (&p.model, p.start.clone()),
        None => (&task.model, task.start.clone()),
    };
    // A world that starts elsewhere than the plan did (a perturbed or
    // another start) is measured and re-planned from at the first control
    // step, as an MPC's first solve starts from the measured state; in the
    // task's own start nothing changes.
    let mut initial_replan = settings.replan != ReplanRule::Never && start != task.start;
    let mut sim = Simulator::new(world, start, rate, settings.sim.clone())?;
    let mut noise = plant
        .and_then(|p| p.thrust_noise)
        .map(|n| (noise_rng(&n), n.sigma));
    let thrust_max: Vec<f64> = world.quads.iter().map(|q| q.thrust_max).collect();
    let mut outcomes: Vec<ImpactOutcome> = Vec::new();
    let mut cur = first;
    let mut tracker = Tracker::new(&task.model, &cur.trajectory, 0.0, dt, &settings.tvlqr);
    let mut pending: Option<(f64, Tracker, ActivePlan)> = None;
    let mut replans = Vec::new();
    let mut unplanned: Vec<String> = Vec::new();
    let mut round_balls: Vec<usize> = Vec::new();
    let mut seen_events = 0;
    let mut status = SimStatus::ReachedEnd;
    let mut step = 0u64;
    let mut out_of_time = None;
    loop {
        let t_end = pending.as_ref().map_or(cur.end(), |(_, _, c)| c.end());
        let now = sim.time();
        if now >= t_end - 1e-9 {
            break;
        }
        if deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            out_of_time = Some(now);
            break;
        }
        step += 1;
        let target = (step as f64 * dt).min(t_end);
        status = match &mut noise {
            Some((rng, sigma)) => sim.advance_to(
                target,
                &mut Noisy {
                    inner: &mut tracker,
                    rng,
                    sigma: *sigma,
                    thrust_max: &thrust_max,
                },
            ),
            None => sim.advance_to(target, &mut tracker),
        };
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
                            tr.on_event(e);
                        }
                    }
                }
                tracker = tr;
                cur = c;
            }
        }
        // New events: match them to planned impacts.
        let mut replan_due = std::mem::take(&mut initial_replan);
        let events = &sim.log().events;
        for e in &events[seen_events..] {
            match (e.kind, &e.bodies[..]) {
                (EventKind::QuadBall, [Body::Quad(i), Body::Ball(j)]) => match cur.claim(*i, *j) {
                    Some(m) => {
                        outcomes.push(impact_outcome(&cur, m, e));
                        if settings.estimate_restitution {
                            estimate.observe(&task.model, e);
                        }
                        match settings.replan {
                            ReplanRule::Impact => replan_due = true,
                            ReplanRule::Round => {
                                round_balls.push(*j);
                                match cur.remaining().next() {
                                    Some(next) if round_balls.contains(&next.ball) => {
                                        replan_due = true;
                                    }
                                    Some(_) => {}
                                    // The last impact: a final re-plan times the end.
                                    None => replan_due = true,
                                }
                            }
                            ReplanRule::Never => {}
                        }
                    }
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
        if replan_due {
            round_balls.clear();
            let t_r = sim.time();
            let clock = std::time::Instant::now();
            estimate.apply(&mut planning.model);
            let model = &planning.model;
            let Some(next) = shift(&cur, t_r, sim.state(), &planning, collocation) else {
                continue;
            };
            // This re-plan's deadline: its own budget, within the run's;
            // each try below gets what is left of it.
            let budget = std::time::Duration::from_secs_f64(settings.replan_time_limit);
            let replan_deadline = deadline.map_or(clock + budget, |d| d.min(clock + budget));
            let attempt = |tried: &CollocationSettings| {
                let mut ip = replan_ipopt(ipopt);
                let left = replan_deadline.saturating_duration_since(std::time::Instant::now());
                ip.ipopt_max_cpu_time = Some(left.as_secs_f64().max(1e-3));
                optimize(&next.task, &next.impacts, tried, &ip, Some(&next.warm))
            };
            let mut tried = next.settings.clone();
            let mut solved = attempt(&tried);
            if next.impacts.is_empty() && solved.as_ref().is_ok_and(|o| !o.converged()) {
                // The final re-plan: the balls' free flights may miss the
                // shrunk boxes at every end time the quads can make, and
                // still pass through the full ones.
                tried.goal_margin = FINAL_GOAL_MARGIN;
                solved = attempt(&tried);
            }
            // A ball past its last impact, or one whose impacts cannot
            // make up for what the world did to it, may no longer reach its
            // box: the hard boxes are then infeasible and the old plan would
            // be tracked on for every ball. The last try makes the goals
            // soft, so the others are still re-planned from where they are.
            let mut soft_goals = false;
            if solved
                .as_ref()
                .is_ok_and(|o| !o.converged() && !o.timed_out())
            {
                tried.terminal = TerminalMode::Quadratic {
                    weight: SOFT_GOAL_WEIGHT,
                };
                solved = attempt(&tried);
                soft_goals = true;
            }
            match solved {
                Ok(out) => {
                    // Latency: the whole re-plan (warm start, NLP set-up,
                    // IPOPT, extraction) and, when it is used, the new
                    // plan's gains; not IPOPT alone.
                    // A re-plan whose clearance is unmet is tracked too
                    // (module documentation).
                    let next_tracker = out
                        .converged()
                        .then(|| Tracker::new(model, &out.trajectory, t_r, dt, &settings.tvlqr));
                    let latency = clock.elapsed().as_secs_f64();
                    replans.push(ReplanRecord {
                        t: t_r,
                        seconds: latency,
                        status: out.solution.status,
                        iterations: out.solution.iterations,
                        error: None,
                        worst_constraint: (!out.solved())
                            .then(|| out.worst_constraint.clone())
                            .flatten(),
                        trajectory: next_tracker.is_some().then(|| out.trajectory.clone()),
                        soft_goals,
                    });
                    if let Some(next_tracker) = next_tracker {
                        let plan = ActivePlan::new(&out, &next.impacts, t_r);
                        let delay = if settings.realtime { latency } else { 0.0 };
                        if delay <= 0.0 {
                            tracker = next_tracker;
                            cur = plan;
                        } else {
                            pending = Some((t_r + delay, next_tracker, plan));
                        }
                    }
                }
                Err(e) => replans.push(ReplanRecord {
                    t: t_r,
                    seconds: clock.elapsed().as_secs_f64(),
                    status: SolveStatus::Error,
                    iterations: 0,
                    error: Some(e.to_string()),
                    worst_constraint: None,
                    trajectory: None,
                    soft_goals,
                }),
            }
        }
    }
    let state = sim.state().clone();
    let t_now = sim.time();
    let mut log = sim.into_log();
    if log.t.is_empty() {
        // Stopped before its first step (the deadline had passed): the
        // start is the run's only sample, so that the verdict has a final
        // state (and finite ball errors) to judge.
        log.t.push(t_now);
        for (xs, x) in log.quads.iter_mut().zip(&state.quads) {
            xs.push(*x);
        }
        for us in &mut log.inputs {
            us.push(sim::QuadInput::zeros());
        }
        for (xs, x) in log.balls.iter_mut().zip(&state.balls) {
            xs.push(*x);
        }
    }
    let mut verdict = judge(task, &log, &status);
    let missed = cur.remaining().map(|m| {
        format!(
            "the planned impact of quad {} on ball {} did not happen",
            m.quad, m.ball
        )
    });
    let missed: Vec<String> = missed.collect();
    let late = out_of_time
        .map(|t| format!("the time limit ran out at t = {t:.3} s of the run, before its end"));
    verdict.fail_with(late.into_iter().chain(unplanned).chain(missed));
    if !verdict.achieved {
        if let Some(worst) = outcomes
            .iter()
            .max_by(|a, b| a.velocity_error.total_cmp(&b.velocity_error))
            .filter(|w| w.velocity_error > 1e-3)
        {
            verdict.fail_with([format!(
                "the impact that went most wrong: quad {} on ball {} at t = {:.3} s (planned \
                 {:.3} s), the ball left {:.3} m/s off its planned velocity",
                worst.quad, worst.ball, worst.t, worst.planned_t, worst.velocity_error
            )]);
        }
    }
    Ok(LoopRun {
        log,
        status,
        replans,
        impacts: outcomes,
        verdict,
        out_of_time,
    })
}

/// How planned impact `m` of `plan` went at event `e`: its time against the
/// plan's, and the ball's velocity after it against the plan's.
fn impact_outcome(plan: &ActivePlan, m: usize, e: &sim::hybrid::Event) -> ImpactOutcome {
    let imp = &plan.impacts[m];
    let planned = plan.trajectory.impacts.get(m);
    let velocity_error = match (planned, e.post.get(1)) {
        (Some(p), Some(post)) if post.len() == 4 => {
            (post[2] - p.ball_post[2]).hypot(post[3] - p.ball_post[3])
        }
        _ => 0.0,
    };
    ImpactOutcome {
        quad: imp.quad,
        ball: imp.ball,
        t: e.t,
        planned_t: planned.map_or(e.t, |p| plan.t0 + p.t),
        velocity_error,
    }
}
