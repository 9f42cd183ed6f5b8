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
//! the re-plan's time budget this is rare.) With `realtime`, a new plan
//! takes effect only once its measured solve time has elapsed in simulated
//! time.
//!
//! The run is judged by [`crate::verdict::judge`] against the task, and
//! also fails when a planned impact did not happen or a contact happened
//! that the plan did not have (a quad–ball impact not planned, a ball–ball
//! collision).

use crate::ahead::{Ahead, AheadBook, Corrected, Due};
use crate::estimate::RestitutionEstimate;
pub use crate::loop_settings::{replan_ipopt, LoopSettings, ReplanRule};
use crate::loop_settings::{FINAL_GOAL_MARGIN, SOFT_GOAL_WEIGHT};
use crate::replan::{shift, ActivePlan, Shift};
use crate::robustness::{noise_rng, Noisy, Plant};
use crate::tvlqr::Tracker;
use crate::verdict::{judge, Verdict};
use crate::ControlError;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use sim::geometry::Pair;
use sim::hybrid::{Controller as _, SimLog, SimStatus, Simulator};
use trajopt::ipopt::{IpoptSettings, SolveStatus};
use trajopt::optimize::{optimize, Outcome, WarmStart};
use trajopt::{CollocationSettings, Task, TerminalMode, TrajoptError};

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
    /// How it was found (extra key): the advanced step's correction, or an
    /// IPOPT solve, warm-started or cold.
    #[serde(default)]
    pub path: ReplanPath,
    /// Why the advanced step's correction was not taken, when it was tried
    /// (extra key).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
    /// The advanced step's solve ahead, when one was made (extra key): its
    /// wall-clock seconds (solve and factorization) and IPOPT iterations,
    /// and its slack, s: from the moment its solve could start (the plan's
    /// adoption) plus its seconds to the re-plan instant; > 0 is real time;
    /// `shared` when it came from the trials' book ([`AheadBook`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ahead: Option<AheadRecord>,
}

impl ReplanRecord {
    /// The record of a re-plan at `t` that took `seconds` and ended with
    /// `status` after `iterations` IPOPT iterations, warm-started, with
    /// no error, trajectory, soft goals, refusal or solve ahead.
    pub fn new(t: f64, seconds: f64, status: SolveStatus, iterations: usize) -> Self {
        Self {
            t,
            seconds,
            status,
            iterations,
            error: None,
            worst_constraint: None,
            trajectory: None,
            soft_goals: false,
            path: ReplanPath::Warm,
            refused: None,
            ahead: None,
        }
    }
}

/// How a re-plan was found (a re-plan record's `path`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplanPath {
    /// The advanced step: the plan solved ahead for the predicted state,
    /// corrected to the measured one by one back-solve of its factored
    /// sensitivity; no IPOPT iteration at the re-plan instant.
    Sensitivity,
    /// IPOPT from a warm start (the refused correction's point, or the
    /// plan being tracked, shifted).
    #[default]
    Warm,
    /// IPOPT from the physics guess: the warm start did not fit.
    Cold,
}

impl ReplanPath {
    /// The name in a re-plan record.
    pub fn as_str(self) -> &'static str {
        match self {
            ReplanPath::Sensitivity => "sensitivity",
            ReplanPath::Warm => "warm",
            ReplanPath::Cold => "cold",
        }
    }
}

/// The advanced step's solve ahead of a re-plan (a re-plan record's `ahead`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AheadRecord {
    /// Wall-clock seconds of its solve and factorization.
    pub seconds: f64,
    /// Its IPOPT iterations.
    pub iterations: usize,
    /// From its solve's possible start plus its seconds to the re-plan
    /// instant, s (simulated time against wall-clock time): > 0 is real
    /// time.
    pub slack: f64,
    /// Whether it is a solve ahead shared by the runs of one plan, made
    /// for the nominal world before the run ([`AheadBook`]; absent when
    /// false): the run corrected it to its measured state. Its `slack`
    /// then counts from the run's start (less its lead): it was ready
    /// before.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub shared: bool,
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
    /// The plan being tracked at the end (what it predicts beyond the
    /// end is what a juggle's next window is planned from); `None` for a
    /// run that never started.
    pub plan: Option<ActivePlan>,
}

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
    /// How long before `t = 0` the first plan was ready, s (default 0):
    /// the first control step's solve made ahead (a world that starts
    /// elsewhere than the plan) could start that much earlier, and its
    /// slack counts from then. A juggle's window, planned at the last
    /// window's impact, has that plan's slack as its lead.
    pub lead: f64,
    /// When the run ends if before its plan's end, s (default `None`): a
    /// juggle window's switch to the next window, whose plan then takes
    /// over.
    pub stop: Option<f64>,
    /// Solves ahead made for the nominal world and shared by the runs of
    /// the same first plan ([`book`]; default `None`): a re-plan that fits
    /// one corrects it first, and makes its own solve ahead only when that
    /// correction is refused.
    pub book: Option<&'a AheadBook>,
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
            lead: 0.0,
            stop: None,
            book: None,
        }
    }
}

/// Runs the closed loop from `first`, a solved plan from time 0
/// ([`ActivePlan::new`]).
///
/// Each control period is one pass of small steps: [`Loop::measure`] (the
/// world advances under the tracker, with rotor noise in a perturbed
/// world), [`Loop::swap_pending`] (a delayed plan takes effect),
/// [`Loop::match_events`] (new contacts against the planned impacts,
/// which says whether a re-plan is due) and [`Loop::replan`]; at the end
/// [`Loop::judge`].
///
/// # Errors
/// [`ControlError::Simulator`] when the simulator cannot start (settings
/// out of range, a start state that does not match the model), and
/// [`ControlError::Invalid`] for invalid loop settings. A run that fails
/// its task is an `Ok` whose verdict says why.
pub fn run(problem: LoopProblem<'_>, first: ActivePlan) -> Result<LoopRun, ControlError> {
    run_prepared(problem, first, None)
}

/// [`run`], with `prepared`: the advanced step of `first`'s own start
/// ([`Ahead::of_plan`], its seconds already counted in the plan's lead).
/// When the world starts elsewhere than the plan did, it is corrected to
/// the measured start at `t = 0`, before the first control step, instead
/// of a re-plan solved for the first control step.
pub(crate) fn run_prepared(
    problem: LoopProblem<'_>,
    first: ActivePlan,
    prepared: Option<Ahead>,
) -> Result<LoopRun, ControlError> {
    problem.settings.validate()?;
    let mut lp = Loop::new(problem, first)?;
    if let Some(a) = prepared.filter(|_| lp.initial_replan && problem.settings.advanced_step) {
        lp.initial_replan = false;
        // Its lead counts its seconds already: the record's slack, from
        // `from` plus the seconds, is the lead.
        let lead = problem.lead + a.seconds;
        lp.due = Some(Due::first_step(&lp.cur, problem.task, 0.0, lead));
        lp.prepared = Some(a);
        lp.replan();
    }
    lp.run_to_end();
    Ok(lp.judge())
}

/// The solves ahead that the runs of `first` in worlds drawn around
/// `problem`'s (its plant, or the task's) can share ([`AheadBook`]): the
/// first control step's (every run that starts elsewhere than the plan
/// would make the same one) and those of the run in `problem`'s world,
/// which is run here for them. Empty without the advanced step or without
/// re-plans.
///
/// # Errors
/// As [`run`]'s.
pub fn book(problem: LoopProblem<'_>, first: &ActivePlan) -> Result<AheadBook, ControlError> {
    let settings = problem.settings;
    settings.validate()?;
    if !settings.advanced_step || settings.replan == ReplanRule::Never {
        return Ok(AheadBook::default());
    }
    let nominal = LoopProblem {
        book: None,
        ..problem
    };
    let mut lp = Loop::new(nominal, first.clone())?;
    // A world that starts elsewhere makes this one itself, at its first step.
    let entries: Vec<Ahead> = if lp.initial_replan {
        Vec::new()
    } else {
        let due = Due::first_step(first, problem.task, lp.dt, problem.lead);
        lp.solve_ahead(&due, lp.solve_deadline())
            .into_iter()
            .collect()
    };
    let tracker = lp.tracker.clone();
    lp.record = Some(entries);
    lp.run_to_end();
    let entries = lp.record.take().unwrap_or_default();
    Ok(AheadBook::new(entries, first.trajectory.clone(), tracker))
}

/// A plan solved ahead of its use: it takes effect at `t_on`.
struct Pending {
    t_on: f64,
    tracker: Tracker,
    plan: ActivePlan,
}

/// The state of a closed-loop run between its steps.
struct Loop<'a> {
    problem: LoopProblem<'a>,
    /// Control period, s.
    dt: f64,
    /// The planner's task: the task's, with the balls' restitution as
    /// identified so far (when estimated).
    planning: Task,
    estimate: RestitutionEstimate,
    sim: Simulator<'a>,
    /// Rotor noise of a perturbed world: its generator and σ.
    noise: Option<(ChaCha8Rng, f64)>,
    thrust_max: Vec<f64>,
    /// The plan being tracked, and its tracker.
    cur: ActivePlan,
    tracker: Tracker,
    pending: Option<Pending>,
    /// The next re-plan as the plan being tracked predicts it (the
    /// advanced step's).
    due: Option<Due>,
    /// The advanced step of the first plan's start, made with it
    /// ([`run_prepared`]): used by the re-plan at `t = 0`.
    prepared: Option<Ahead>,
    /// The run's own solves ahead, kept for a book ([`book`]) when set.
    record: Option<Vec<Ahead>>,
    replans: Vec<ReplanRecord>,
    outcomes: Vec<ImpactOutcome>,
    unplanned: Vec<String>,
    /// Balls hit since the last re-plan (the `round` rule).
    round_balls: Vec<usize>,
    /// Events of the log already matched.
    seen_events: usize,
    /// A re-plan at the first control step: the world starts elsewhere
    /// than the plan did.
    initial_replan: bool,
    status: SimStatus,
    step: u64,
    out_of_time: Option<f64>,
}

impl<'a> Loop<'a> {
    fn new(problem: LoopProblem<'a>, first: ActivePlan) -> Result<Self, ControlError> {
        let LoopProblem {
            task,
            settings,
            plant,
            ..
        } = problem;
        let rate = settings.control_rate;
        let dt = 1.0 / rate;
        let (world, start) = match plant {
            Some(p) => (&p.model, p.start.clone()),
            None => (&task.model, task.start.clone()),
        };
        // A world that starts elsewhere than the plan did (a perturbed or
        // another start) is measured and re-planned from at the first
        // control step, as an MPC's first solve starts from the measured
        // state; in the task's own start nothing changes.
        let initial_replan = settings.replan != ReplanRule::Never && start != task.start;
        let sim = Simulator::new(world, start, rate, settings.sim.clone())?;
        let noise = plant
            .and_then(|p| p.thrust_noise)
            .map(|n| (noise_rng(&n), n.sigma));
        let thrust_max = world.quads.iter().map(|q| q.thrust_max).collect();
        // A book made for this plan has its gains (the same for every run).
        let tracker = problem
            .book
            .and_then(|b| b.tracker_of(&first.trajectory))
            .filter(|_| first.t0 == 0.0)
            .cloned()
            .unwrap_or_else(|| {
                Tracker::new(&task.model, &first.trajectory, 0.0, dt, &settings.tvlqr)
            });
        let due = if initial_replan {
            Some(Due::first_step(&first, task, dt, problem.lead))
        } else {
            Due::of(&first, task, (settings.replan, &[]), dt, 0.0)
        };
        Ok(Self {
            problem,
            dt,
            planning: task.clone(),
            estimate: RestitutionEstimate::new(task.model.balls.len()),
            sim,
            noise,
            thrust_max,
            cur: first,
            tracker,
            pending: None,
            due,
            prepared: None,
            record: None,
            replans: Vec::new(),
            outcomes: Vec::new(),
            unplanned: Vec::new(),
            round_balls: Vec::new(),
            seen_events: 0,
            initial_replan,
            status: SimStatus::ReachedEnd,
            step: 0,
            out_of_time: None,
        })
    }

    /// The re-plan `next` at `t_r` made by correcting the book's entry
    /// that fits it ([`LoopProblem::book`]), when there is one, `due` is
    /// set (the advanced step) and the correction is taken. Otherwise why
    /// the correction was refused, if it was tried, and whether the entry
    /// was made for `due`'s own predicted start (then the run's own solve
    /// ahead would be the same, refused again).
    fn correct_shared(
        &self,
        due: Option<&Due>,
        next: &Shift,
        t_r: f64,
    ) -> Result<(Made, AheadRecord), SharedRefusal> {
        let none = || SharedRefusal {
            why: None,
            again: false,
            nearest: None,
        };
        let (Some(due), Some(book)) = (due, self.problem.book) else {
            return Err(none());
        };
        let Some(a) = book.fitting(next) else {
            return Err(none());
        };
        match a.correct(next) {
            Corrected::Taken(out) => {
                // Made before the run: ready at its start (or its lead
                // before), however long it took.
                let record = AheadRecord {
                    seconds: a.seconds,
                    iterations: a.iterations,
                    slack: t_r + self.problem.lead,
                    shared: true,
                };
                let made = Made {
                    solved: Ok(*out),
                    soft_goals: a.soft_goals,
                    path: ReplanPath::Sensitivity,
                    refused: None,
                    wait: 0.0,
                    ahead_tracker: Some(a.tracker.clone()),
                };
                Ok((made, record))
            }
            Corrected::Refused(why, nearest) => Err(SharedRefusal {
                why: Some(format!("the shared solve ahead: {why}")),
                again: a.made_for(due),
                nearest,
            }),
        }
    }

    /// Runs control periods to the end (measure, swap, match, re-plan).
    fn run_to_end(&mut self) {
        while !self.finished() {
            if let SimStatus::Terminated { .. } = self.measure() {
                break;
            }
            self.swap_pending();
            if self.match_events() {
                self.replan();
            }
        }
    }

    /// A re-plan solve's deadline from now: its own budget, within the
    /// run's.
    fn solve_deadline(&self) -> std::time::Instant {
        let budget = std::time::Duration::from_secs_f64(self.problem.settings.replan_time_limit);
        let clock = std::time::Instant::now();
        self.problem
            .deadline
            .map_or(clock + budget, |d| d.min(clock + budget))
    }

    /// The solve ahead of `due` (the loop's re-plan tries, and its tracker),
    /// until `deadline`.
    fn solve_ahead(&self, due: &Due, deadline: std::time::Instant) -> Option<Ahead> {
        let (ipopt, dt, tvlqr) = (self.problem.ipopt, self.dt, &self.problem.settings.tvlqr);
        Ahead::solve(
            due,
            self.problem.collocation,
            |next| {
                let (solved, soft, tried) = solve_replan(next, ipopt, deadline);
                (solved.ok(), soft, tried)
            },
            |tr| Tracker::new(&due.task.model, tr, due.t, dt, tvlqr),
        )
    }

    /// The end of the plan that will be tracked last, s.
    fn t_end(&self) -> f64 {
        let end = self
            .pending
            .as_ref()
            .map_or(self.cur.end(), |p| p.plan.end());
        self.problem.stop.map_or(end, |s| s.min(end))
    }

    /// Whether the run is over: its plan's end reached, or its deadline
    /// passed (then `out_of_time` records when).
    fn finished(&mut self) -> bool {
        let now = self.sim.time();
        if now >= self.t_end() - 1e-9 {
            return true;
        }
        if self
            .problem
            .deadline
            .is_some_and(|d| std::time::Instant::now() >= d)
        {
            self.out_of_time = Some(now);
            return true;
        }
        false
    }

    /// Advances the world by one control period under the tracker (with
    /// the world's rotor noise).
    fn measure(&mut self) -> SimStatus {
        self.step += 1;
        let target = (self.step as f64 * self.dt).min(self.t_end());
        self.status = match &mut self.noise {
            Some((rng, sigma)) => self.sim.advance_to(
                target,
                &mut Noisy {
                    inner: &mut self.tracker,
                    rng,
                    sigma: *sigma,
                    thrust_max: &self.thrust_max,
                },
            ),
            None => self.sim.advance_to(target, &mut self.tracker),
        };
        self.status.clone()
    }

    /// Swaps in a pending plan whose delay has elapsed.
    fn swap_pending(&mut self) {
        if !self
            .pending
            .as_ref()
            .is_some_and(|p| self.sim.time() >= p.t_on - 1e-12)
        {
            return;
        }
        let Some(Pending {
            mut tracker,
            mut plan,
            ..
        }) = self.pending.take()
        else {
            return;
        };
        // Impacts during the delay belong to the new plan too.
        let t0 = plan.t0;
        for e in self.sim.log().events.iter().filter(|e| e.t >= t0) {
            if let Some(Pair::QuadBall { quad, ball }) = e.pair() {
                if plan.claim(quad, ball).is_some() {
                    tracker.on_event(e);
                }
            }
        }
        self.tracker = tracker;
        self.cur = plan;
        self.set_due();
    }

    /// The next re-plan as the plan being tracked predicts it, from now.
    fn set_due(&mut self) {
        self.due = Due::of(
            &self.cur,
            &self.planning,
            (self.problem.settings.replan, &self.round_balls),
            self.dt,
            self.sim.time(),
        );
    }

    /// Matches the log's new events to the planned impacts: a planned one
    /// is recorded (and observed for the restitution estimate), anything
    /// else is an unplanned contact. Returns whether a re-plan is due.
    fn match_events(&mut self) -> bool {
        let settings = self.problem.settings;
        let mut replan_due = std::mem::take(&mut self.initial_replan);
        let events = &self.sim.log().events;
        for e in &events[self.seen_events..] {
            match e.pair() {
                Some(Pair::QuadBall { quad, ball }) => match self.cur.claim(quad, ball) {
                    Some(m) => {
                        self.outcomes.push(impact_outcome(&self.cur, m, e));
                        if settings.estimate_restitution {
                            self.estimate.observe(&self.problem.task.model, e);
                        }
                        replan_due |= replan_due_after(
                            settings.replan,
                            &self.cur,
                            &mut self.round_balls,
                            ball,
                        );
                    }
                    None => self.unplanned.push(format!(
                        "quad {quad} hit ball {ball} at t = {:.3} s, which the plan did not have",
                        e.t
                    )),
                },
                Some(Pair::BallBall { a, b }) => self.unplanned.push(format!(
                    "balls {a} and {b} collided at t = {:.3} s, which the plan did not have",
                    e.t
                )),
                _ => {}
            }
        }
        self.seen_events = events.len();
        replan_due
    }

    /// Re-plans from the measured state, records it, and tracks the new
    /// plan when it converged (at once, or, with `realtime`, after its
    /// latency and any wait for the solve ahead).
    ///
    /// With the advanced step ([`LoopSettings::advanced_step`],
    /// `crate::ahead`) the problem the plan predicted for this instant is
    /// solved ahead and corrected to the measured state; when that does not
    /// fit or is refused, or without it, the shifted problem is solved by
    /// IPOPT ([`solve_replan`]), warm-started from the refused correction
    /// or from the plan being tracked. With a book of shared solves ahead
    /// ([`LoopProblem::book`]), the entry that fits is corrected first; the
    /// run's own solve ahead is made only when that is refused, and its
    /// time is not charged at the instant (it is made during the flight).
    fn replan(&mut self) {
        self.round_balls.clear();
        let settings = self.problem.settings;
        let t_r = self.sim.time();
        let ipopt = self.problem.ipopt;
        let due = self.due.take().filter(|_| settings.advanced_step);
        let prepared = self.prepared.take();
        // The re-plan at its instant starts here.
        let clock = std::time::Instant::now();
        let deadline = self.solve_deadline();
        self.estimate.apply(&mut self.planning.model);
        let Some(next) = shift(
            &self.cur,
            t_r,
            self.sim.state(),
            &self.planning,
            self.problem.collocation,
        ) else {
            return;
        };
        let shared = due.as_ref().filter(|_| prepared.is_none());
        let (made, record, ahead_seconds) = match self.correct_shared(shared, &next, t_r) {
            Ok((made, record)) => (made, Some(record), 0.0),
            Err(SharedRefusal {
                why: refused,
                again,
                nearest,
            }) => {
                // The run's own solve ahead, made during the flight (not
                // charged at the instant): not when the book's entry was
                // made for this very start, whose correction was refused.
                let own = std::time::Instant::now();
                let ahead = due.as_ref().filter(|_| !again).and_then(|due| {
                    prepared.or_else(|| self.solve_ahead(due, self.solve_deadline()))
                });
                let ahead_seconds = own.elapsed().as_secs_f64();
                let record = ahead
                    .as_ref()
                    .zip(due.as_ref())
                    .map(|(a, due)| AheadRecord {
                        seconds: a.seconds,
                        iterations: a.iterations,
                        slack: t_r - (due.from + a.seconds),
                        shared: false,
                    });
                let mut made = make(
                    (ahead.as_ref(), record.as_ref()),
                    &next,
                    nearest,
                    ipopt,
                    deadline,
                );
                made.refused = match (made.refused, refused) {
                    (Some(own), Some(shared)) => Some(format!("{own}; {shared}")),
                    (own, shared) => own.or(shared),
                };
                if let (Some(book), Some(a)) = (self.record.as_mut(), ahead) {
                    book.push(a);
                }
                (made, record, ahead_seconds)
            }
        };
        let Made {
            solved,
            soft_goals,
            path,
            refused,
            wait,
            ahead_tracker,
        } = made;
        let out = match solved {
            Ok(out) => out,
            Err(e) => {
                self.replans.push(ReplanRecord {
                    error: Some(e.to_string()),
                    soft_goals,
                    path,
                    refused,
                    ahead: record,
                    ..ReplanRecord::new(
                        t_r,
                        clock.elapsed().as_secs_f64() - ahead_seconds,
                        SolveStatus::Error,
                        0,
                    )
                });
                self.set_due();
                return;
            }
        };
        // Latency: the whole re-plan at its instant (warm start, NLP
        // set-up, IPOPT or the correction, extraction) and, when it is
        // used, the new plan's gains; not IPOPT alone.
        // A re-plan whose clearance is unmet is tracked too (module
        // documentation).
        // A corrected plan reuses the gains computed ahead for the plan it
        // corrects ([`Tracker::with_gains_of`]).
        let tracker = out.converged().then(|| {
            ahead_tracker
                .and_then(|a| {
                    Tracker::with_gains_of(&a, &self.planning.model, &out.trajectory, t_r)
                })
                .unwrap_or_else(|| {
                    Tracker::new(
                        &self.planning.model,
                        &out.trajectory,
                        t_r,
                        self.dt,
                        &settings.tvlqr,
                    )
                })
        });
        let latency = clock.elapsed().as_secs_f64() - ahead_seconds;
        self.replans.push(ReplanRecord {
            worst_constraint: (!out.solved())
                .then(|| out.worst_constraint.clone())
                .flatten(),
            trajectory: tracker.is_some().then(|| out.trajectory.clone()),
            soft_goals,
            path,
            refused,
            ahead: record,
            ..ReplanRecord::new(t_r, latency, out.solution.status, out.solution.iterations)
        });
        let Some(tracker) = tracker else {
            // The plan being tracked is kept: its next re-plan, from now.
            self.set_due();
            return;
        };
        let plan = ActivePlan::new(&out, &next.impacts, t_r);
        let delay = if settings.realtime {
            wait + latency
        } else {
            0.0
        };
        if delay <= 0.0 {
            self.tracker = tracker;
            self.cur = plan;
            self.set_due();
        } else {
            self.pending = Some(Pending {
                t_on: t_r + delay,
                tracker,
                plan,
            });
        }
    }

    /// The record of the run and its verdict: the task's goals, the
    /// deadline, unplanned contacts and planned impacts that did not
    /// happen, and the impact that went most wrong.
    fn judge(self) -> LoopRun {
        let state = self.sim.state().clone();
        let t_now = self.sim.time();
        let mut log = self.sim.into_log();
        if log.t.is_empty() {
            // Stopped before its first step (the deadline had passed): the
            // start is the run's only sample, so that the verdict has a
            // final state (and finite ball errors) to judge.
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
        let mut verdict = judge(self.problem.task, &log, &self.status);
        let missed: Vec<String> = self
            .cur
            .remaining()
            .map(|m| {
                format!(
                    "the planned impact of quad {} on ball {} did not happen",
                    m.quad, m.ball
                )
            })
            .collect();
        let late = self
            .out_of_time
            .map(|t| format!("the time limit ran out at t = {t:.3} s of the run, before its end"));
        verdict.fail_with(late.into_iter().chain(self.unplanned).chain(missed));
        if !verdict.achieved {
            if let Some(worst) = self
                .outcomes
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
        LoopRun {
            log,
            status: self.status,
            replans: self.replans,
            impacts: self.outcomes,
            verdict,
            out_of_time: self.out_of_time,
            plan: Some(self.cur),
        }
    }
}

/// Whether `rule` asks for a re-plan after a planned impact on `ball` of
/// `plan` (`round_balls`: the balls hit since the last re-plan).
pub(crate) fn replan_due_after(
    rule: ReplanRule,
    plan: &ActivePlan,
    round_balls: &mut Vec<usize>,
    ball: usize,
) -> bool {
    match rule {
        ReplanRule::Impact => true,
        ReplanRule::Round => {
            round_balls.push(ball);
            match plan.remaining().next() {
                Some(next) => round_balls.contains(&next.ball),
                // The last impact: a final re-plan times the end.
                None => true,
            }
        }
        ReplanRule::Never => false,
    }
}

/// A re-plan made at its instant ([`make`]).
struct Made {
    /// The outcome (or why there is none).
    solved: Result<Outcome, TrajoptError>,
    /// Whether its goals were soft.
    soft_goals: bool,
    /// How it was made.
    path: ReplanPath,
    /// Why a correction was refused, if one was.
    refused: Option<String>,
    /// Simulated seconds waited for a solve ahead not ready in time.
    wait: f64,
    /// The tracker of the plan solved ahead, when its correction was taken.
    ahead_tracker: Option<Tracker>,
}

/// Makes the re-plan `next` at its instant: the correction of the plan
/// solved ahead when it is `next`'s problem and the correction is taken
/// (waiting, under `record`'s slack, for one not ready in time), else a
/// warm IPOPT solve by [`solve_replan`] until `deadline`, from the nearest
/// point a refused correction reached (its own, else `nearest`, the shared
/// one's), else from the shifted plan.
fn make(
    (ahead, record): (Option<&Ahead>, Option<&AheadRecord>),
    next: &Shift,
    nearest: Option<Box<WarmStart>>,
    ipopt: &IpoptSettings,
    deadline: std::time::Instant,
) -> Made {
    let solve = |refused: Option<String>, wait: f64, from: Option<Box<WarmStart>>| {
        let (solved, soft_goals, _) = match from {
            Some(w) => {
                let mut from = next.clone();
                from.warm = *w;
                solve_replan(&from, ipopt, deadline)
            }
            None => solve_replan(next, ipopt, deadline),
        };
        Made {
            path: path_of(&solved),
            solved,
            soft_goals,
            refused,
            wait,
            ahead_tracker: None,
        }
    };
    match ahead {
        Some(a) if a.fits(next) => {
            // A solve ahead that is not ready by now is waited for.
            let wait = record.map_or(0.0, |r| (-r.slack).max(0.0));
            match a.correct(next) {
                Corrected::Taken(out) => Made {
                    solved: Ok(*out),
                    soft_goals: a.soft_goals,
                    path: ReplanPath::Sensitivity,
                    refused: None,
                    wait,
                    ahead_tracker: Some(a.tracker.clone()),
                },
                Corrected::Refused(why, own) => solve(Some(why), wait, own.or(nearest)),
            }
        }
        _ => solve(None, 0.0, nearest),
    }
}

/// A correction of the shared book's entry that was not taken.
struct SharedRefusal {
    /// Why, when one was tried.
    why: Option<String>,
    /// Whether the entry was made for the run's own predicted start (its
    /// own solve ahead would be the same).
    again: bool,
    /// The nearest point the refused correction reached.
    nearest: Option<Box<WarmStart>>,
}

/// Solves a re-plan by up to three tries, each with what is left of
/// `deadline`: the shifted problem; for the final re-plan (no impacts
/// left) that does not solve, again with the goal margin of
/// [`FINAL_GOAL_MARGIN`]; and one that still does not solve (and did not
/// run out of time) with soft goals. Returns the last try's result,
/// whether its goals were soft, and its collocation settings.
fn solve_replan(
    next: &Shift,
    ipopt: &IpoptSettings,
    deadline: std::time::Instant,
) -> (Result<Outcome, TrajoptError>, bool, CollocationSettings) {
    let attempt = |tried: &CollocationSettings| {
        let mut ip = replan_ipopt(ipopt);
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        ip.ipopt_max_cpu_time = Some(left.as_secs_f64().max(1e-3));
        optimize(&next.task, &next.impacts, tried, &ip, Some(&next.warm))
    };
    let mut tried = next.settings.clone();
    let mut solved = attempt(&tried);
    if next.impacts.is_empty() && solved.as_ref().is_ok_and(|o| !o.converged()) {
        // The final re-plan: the balls' free flights may miss the shrunk
        // boxes at every end time the quads can make, and still pass
        // through the full ones.
        tried.goal_margin = FINAL_GOAL_MARGIN;
        solved = attempt(&tried);
    }
    // A ball past its last impact, or one whose impacts cannot make up for
    // what the world did to it, may no longer reach its box: the hard
    // boxes are then infeasible and the old plan would be tracked on for
    // every ball. The last try makes the goals soft, so the others are
    // still re-planned from where they are.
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
    (solved, soft_goals, tried)
}

/// The path of a re-plan solved by IPOPT: cold when its solve started from
/// the physics guess.
fn path_of(solved: &Result<Outcome, TrajoptError>) -> ReplanPath {
    match solved {
        Ok(o) if o.cold => ReplanPath::Cold,
        _ => ReplanPath::Warm,
    }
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
