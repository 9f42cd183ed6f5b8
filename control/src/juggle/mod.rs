//! The endurance mode (`volley juggle`): keep balls in the air, every
//! apex inside its station, by receding-horizon windows.
//!
//! **Windows** (one ball; several: [`many`]). Each window plans the ball's next impact and ends at the
//! apex after it: a [`Task`] from the window's start state whose ball goal
//! is the station box with a velocity box around rest (`vy = 0` is the
//! apex, `vx = 0` the next fall straight down), each quad back home at the end (hovering, level, where the task started
//! it), the final time free within `[juggle] horizon`. The impact goes to the
//! quad that can be under the ball soonest (the nearest one in x); its knot
//! splits the window's knots in proportion to the ball's fall to it and
//! its rise to the station. The window is tracked by the closed loop
//! ([`crate::closed_loop::run_prepared`]: TVLQR, the re-plan after the impact by the
//! advanced step, restitution identified from the impact), in real time:
//! its re-plans take effect after their measured solve time.
//!
//! **Ahead.** The next window's plan is made while the current one runs,
//! as soon as the window's last impact has happened: its quads from the
//! state the plan in effect predicts at the window's end, its balls from
//! their flights measured after that impact ([`predicted_end`]). Its
//! *slack* is the time from its being ready (the first sample after the
//! impact, or the last re-plan's taking effect, plus its measured solve
//! time) to the window's end, when it must take over. A *backup* of it is
//! planned at the window's start, from what the window's own plan
//! predicts at its end: the plan after the impact is warm-started from
//! it, and the backup takes over when that plan would be late
//! ([`WindowPlan::backup`]); with neither in time, the run fails, named as
//! such. Each plan made ahead is *prepared*:
//! its own solution is the solve ahead of the correction at its start, so
//! only its sensitivity is factored (its time counted in the plan's). The
//! next window's closed loop starts from the measured state and corrects
//! the plan to it at `t = 0` by that factor (or, when the correction is
//! refused, re-plans by IPOPT, in real time).
//!
//! **The rules** (scenario-format.md, `[juggle]`): the run holds while no
//! body touches the ground, no contact happens that the plan in effect did
//! not have, every body stays inside the arena, and every apex (from each
//! impact's `ball_post`: `x + vx·vy/g`, `y + vy²/2g`) lies inside its
//! station box. [`check_window`] applies them to a window's log.
//!
//! **Several balls** ([`many`]): a window that ended at one ball's apex
//! would leave the others' apexes outside it, so with two or more balls a
//! window plans the next impact of every ball with the NLP's apex rows
//! ([`task::BallGoal::apex`]) and is kept only up to its switch, between
//! its first impacts and the next (a receding horizon). The rules and the
//! real-time accounting are the same.

use crate::ahead::Ahead;
use crate::closed_loop::{self, LoopProblem, LoopRun, ReplanRecord};
use crate::robustness::{Plant, ThrustNoise};
use crate::tvlqr::Tracker;
use crate::{ActivePlan, ControlError, LoopSettings};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use sim::hybrid::{Body, EventKind, SimLog};
use sim::SceneState;
use task::{BallGoal, Impact, Task};
use trajopt::{optimize, CollocationSettings, IpoptSettings, Outcome};

pub mod many;

/// The `[juggle]` table: how far each window looks, and the arena.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct JuggleSettings {
    /// How far ahead each window's plan looks, s (default 1.5): its final
    /// time is at most this.
    pub horizon: f64,
    /// The x range every quad and ball must stay inside, m (default [−3, 3]).
    pub arena: [f64; 2],
    /// Speed tolerance of the apex at a window's end, m/s (default 0.3):
    /// the window's ball goal has velocity `(0, 0)` within it.
    pub apex_speed: f64,
    /// With several balls, the bound on each flight's `ẋ` after an impact,
    /// m/s (default 0.1): a ball that drifts less across its station
    /// stays clear of its neighbours.
    pub drift_speed: f64,
    /// With several balls, seconds of juggling in the task's own world
    /// before the clock starts (default 3, not in real time): only the
    /// warm starts of the windows it solves are kept, so that the first
    /// windows of the run are not solved cold. 0 turns it off.
    pub warmup: f64,
    /// Knot intervals of a window's NLP (default 32).
    pub knots: usize,
    /// Real time (default true, as `volley juggle` always runs): a plan
    /// takes effect after its measured solve time, and a window's plan
    /// not ready by its window's start is a failure. Off, plans take
    /// effect at once and slack is only recorded, so that a run does not
    /// depend on the machine's load (the tests).
    pub realtime: bool,
}

impl Default for JuggleSettings {
    fn default() -> Self {
        Self {
            horizon: 1.5,
            arena: [-3.0, 3.0],
            apex_speed: 0.3,
            drift_speed: 0.1,
            warmup: 3.0,
            knots: 32,
            realtime: true,
        }
    }
}

/// One impact of a juggle, as `juggle.json` has it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JuggleImpact {
    /// Time, s.
    pub t: f64,
    /// Quad index.
    pub quad: usize,
    /// Ball index.
    pub ball: usize,
    /// Contact point along the quad's top face, m (body x).
    pub offset: f64,
    /// The ball's state just after it, `[x, y, ẋ, ẏ]`.
    pub ball_post: [f64; 4],
    /// The apex of the flight after it, `[x, y]` (`None` when the ball
    /// leaves downwards: it has none).
    pub apex: Option<[f64; 2]>,
}

/// A window's plan timing: when it was known, how long it took, its slack.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WindowPlan {
    /// When the window it plans begins, s.
    pub t: f64,
    /// Its measured solve time, s.
    pub seconds: f64,
    /// From its being ready to its use, s (> 0 is real time).
    pub slack: f64,
    /// IPOPT iterations.
    pub iterations: usize,
    /// Whether it was the backup, planned at the start of the window
    /// before it, because the plan made after that window's impacts was
    /// not ready in time (or not planned).
    #[serde(default)]
    pub backup: bool,
}

/// The record of a juggle.
#[derive(Debug, Clone)]
pub struct JuggleRun {
    /// Asked duration, s.
    pub duration: f64,
    /// Time held: until the end or the first failure, s.
    pub held: f64,
    /// What failed first (which body, what, when), or `None` when completed.
    pub failure: Option<String>,
    /// Every impact, in time order.
    pub impacts: Vec<JuggleImpact>,
    /// Every window's plan made ahead.
    pub windows: Vec<WindowPlan>,
    /// Every re-plan inside the windows (times on the juggle's clock).
    pub replans: Vec<ReplanRecord>,
    /// The whole run's samples and events (every `thin`-th sample kept).
    pub log: SimLog,
}

impl JuggleRun {
    /// Whether it held for the whole duration.
    pub fn completed(&self) -> bool {
        self.failure.is_none()
    }
}

/// What a juggle needs: the task (bodies, start, each ball's station as
/// its goal), the world it runs in, and how to plan and track.
#[derive(Debug, Clone, Copy)]
pub struct JuggleProblem<'a> {
    /// The task: its start, and each ball's goal box as its station.
    pub task: &'a Task,
    /// The true world (its model and start; its rotor noise's σ and seed,
    /// the seed advanced per window).
    pub plant: &'a Plant,
    /// Collocation settings of the windows (their knots are `juggle.knots`).
    pub collocation: &'a CollocationSettings,
    /// IPOPT settings.
    pub ipopt: &'a IpoptSettings,
    /// Closed-loop settings (`realtime` is the juggle's).
    pub settings: &'a LoopSettings,
    /// The `[juggle]` table.
    pub juggle: &'a JuggleSettings,
    /// How long to hold, s.
    pub duration: f64,
    /// Keep every this-many-th sample in the run's log (≥ 1).
    pub thin: usize,
}

/// The apex of a ball's flight from `x` in `world` (`None` when it is
/// not rising): [`sim::dynamics::ball_apex`], the NLP's apex rows' own.
pub fn apex(world: &sim::World, x: &[f64; 4]) -> Option<[f64; 2]> {
    (x[3] > 0.0 && world.gravity > 0.0).then(|| sim::dynamics::ball_apex(world.gravity, x).0)
}

/// A quad's home: hovering level and at rest where it started (a window
/// ends there, so every window is the same problem from nearly the same
/// state, and the next window's plan warm-starts from the last's).
pub(crate) fn home(start: &sim::QuadState) -> sim::QuadState {
    sim::QuadState::new(start[0], start[1], 0.0, 0.0, 0.0, 0.0)
}

/// The window task from `start`: the one ball's goal is its station box
/// with a velocity box around rest; each quad ends at its home
/// ([`home`]); the final time within the horizon.
fn window_task(task: &Task, start: &SceneState, juggle: &JuggleSettings) -> Task {
    Task {
        start: start.clone(),
        quad_goals: task.start.quads.iter().map(|q| Some(home(q))).collect(),
        ball_goals: task
            .ball_goals
            .iter()
            .map(|g| BallGoal {
                velocity: Some(Vector2::zeros()),
                velocity_tolerance: juggle.apex_speed,
                ..g.clone()
            })
            .collect(),
        duration_min: 0.0,
        duration_max: juggle.horizon,
        model: task.model.clone(),
    }
}

/// The window's impact: the quad nearest the ball in x, at the knot that
/// splits the window in proportion to the ball's fall to that quad's
/// contact height and its rise from there to the station. `None` when the
/// ball never comes down to the quad or the window is too short for both.
fn window_impact(task: &Task, juggle: &JuggleSettings) -> Result<Impact, String> {
    let ball = task.start.balls[0];
    let quad = (0..task.model.quads.len())
        .min_by(|&a, &b| {
            let d = |q: usize| (task.start.quads[q][0] - ball[0]).abs();
            d(a).total_cmp(&d(b))
        })
        .ok_or("no quad")?;
    let q = &task.model.quads[quad];
    let b = &task.model.balls[0];
    let yc = sim::geometry::contact_height(q, task.start.quads[quad][1], b);
    let world = &task.model.world;
    let fall = sim::dynamics::ball_time_to_height(world, &ball, yc)
        .ok_or_else(|| format!("ball 0 never comes down to quad {quad}'s contact height"))?;
    let rise_h = (task.ball_goals[0].position[1] - yc).max(0.0);
    let rise = (2.0 * rise_h / world.gravity).sqrt();
    if fall + rise > juggle.horizon {
        return Err(format!(
            "the horizon ({} s) is shorter than ball 0's fall to quad {quad} and rise to its station ({:.2} s)",
            juggle.horizon,
            fall + rise
        ));
    }
    let n = juggle.knots;
    let knot = ((n as f64 * fall / (fall + rise)).round() as usize).clamp(3, n - 3);
    Ok(Impact::new(quad, 0, knot))
}

/// The most IPOPT iterations of a window's warm-started solve before the
/// cold one: in the default perturbed world most warm windows take 3–50,
/// and one that went astray ran 468 to its limit in 1.5 s, where the cold
/// solve from the physics guess took 41. At 100 a window cut there and
/// solved cold took 0.40 s, past its 0.39 s slack; at 50 a 400 s run held
/// (546 impacts, slowest window 0.31 s).
pub const WARM_MAX_ITER: usize = 50;

/// The shortest window that counts as progress, s: a window ends at the
/// apex after an impact, so one shorter than this has none, and the loop
/// stops rather than spin.
const MIN_WINDOW: f64 = 0.05;

/// A window's plan: the state it was made from, its outcome and impacts,
/// its solve time, and where it hands over to the next window.
pub struct Planned {
    /// The window's task (what its re-plans solve too), from the state it
    /// was planned from.
    pub task: Task,
    /// The NLP's outcome.
    pub outcome: Outcome,
    /// Its impacts.
    pub impacts: Vec<Impact>,
    /// Its measured solve time, s.
    pub seconds: f64,
    /// When the next window takes over, s from its start (`None`: at its
    /// end).
    pub stop: Option<f64>,
}

/// The last state of per-body sample lists (a plan's trajectory, a log).
fn last_state(quads: &[Vec<sim::QuadState>], balls: &[Vec<sim::BallState>]) -> Option<SceneState> {
    Some(SceneState {
        quads: quads
            .iter()
            .map(|xs| xs.last().copied())
            .collect::<Option<_>>()?,
        balls: balls
            .iter()
            .map(|xs| xs.last().copied())
            .collect::<Option<_>>()?,
    })
}

/// Plans a window from `start`: warm-started from the last window's
/// solution (`last`: the same layout, one bounce cycle earlier), then from
/// the first window's (`first`: the orbit before any drift), each cut at
/// [`WARM_MAX_ITER`], and last from the physics guess.
fn plan_window(
    problem: &JuggleProblem<'_>,
    start: &SceneState,
    collocation: &CollocationSettings,
    last: Option<&Planned>,
    first: Option<&trajopt::WarmStart>,
) -> Result<Planned, String> {
    let task = window_task(problem.task, start, problem.juggle);
    // The first window's knot for all: every window is then the same
    // layout, and warm-starts from the last.
    let impact = match last.and_then(|p| p.impacts.first()) {
        Some(m) => {
            // Still checked: the ball must come down, within the horizon.
            window_impact(&task, problem.juggle)?;
            *m
        }
        None => window_impact(&task, problem.juggle)?,
    };
    let clock = std::time::Instant::now();
    // A warm start that goes astray is cut at WARM_MAX_ITER iterations for
    // the cold solve, which then has the time.
    let warm_ipopt = IpoptSettings {
        ipopt_max_iter: WARM_MAX_ITER.min(problem.ipopt.ipopt_max_iter),
        ..problem.ipopt.clone()
    };
    let solve = |warm: Option<&trajopt::WarmStart>| {
        let ipopt = if warm.is_some() {
            &warm_ipopt
        } else {
            problem.ipopt
        };
        optimize(&task, &[impact], collocation, ipopt, warm)
            .map_err(|e| format!("the window's NLP could not run: {e}"))
    };
    let mut outcome = None;
    let warms = last
        .map(|p| p.outcome.point())
        .into_iter()
        .chain(first.cloned());
    for warm in warms {
        let o = solve(Some(&warm))?;
        if o.solved() {
            outcome = Some(o);
            break;
        }
    }
    let outcome = match outcome {
        Some(o) => o,
        None => solve(None)?,
    };
    let seconds = clock.elapsed().as_secs_f64();
    if !outcome.solved() {
        return Err(format!(
            "the window's NLP did not solve ({}, worst constraint {})",
            outcome.solution.status.as_str(),
            outcome.worst_constraint.as_deref().unwrap_or("none")
        ));
    }
    Ok(Planned {
        task,
        outcome,
        impacts: vec![impact],
        seconds,
        stop: None,
    })
}

/// The first failure of a window's log against the rules, with its time
/// on the juggle's clock (`t0` + the log's): a ground or quad–quad or
/// ball–ball contact, a quad–ball contact not in `planned` (the plan's
/// `(quad, ball)` impacts, each good once), a body outside `arena`, or an
/// apex outside its station. `impacts` receives the window's impacts.
pub fn check_window(
    task: &Task,
    log: &SimLog,
    t0: f64,
    planned: &[(usize, usize)],
    arena: [f64; 2],
    impacts: &mut Vec<JuggleImpact>,
) -> Option<(f64, String)> {
    let world = &task.model.world;
    let mut left = planned.to_vec();
    let mut first: Option<(f64, String)> = None;
    let mut fail = |t: f64, why: String| {
        if first.as_ref().is_none_or(|(t1, _)| t < *t1) {
            first = Some((t, why));
        }
    };
    for e in &log.events {
        let t = t0 + e.t;
        let name = |b: &Body| match b {
            Body::Quad(q) => format!("quad {q}"),
            Body::Ball(b) => format!("ball {b}"),
        };
        match (e.kind, &e.bodies[..]) {
            (EventKind::Ground, [b]) => {
                fail(t, format!("{} touched the ground at t = {t:.3} s", name(b)));
            }
            (EventKind::QuadBall, [Body::Quad(q), Body::Ball(b)]) => {
                if let Some(i) = left.iter().position(|&p| p == (*q, *b)) {
                    left.swap_remove(i);
                } else {
                    fail(
                        t,
                        format!("unplanned contact of quad {q} and ball {b} at t = {t:.3} s"),
                    );
                }
                let at = |v: &[sim::hybrid::EventState], body: usize, i: usize| {
                    v.get(body)
                        .and_then(|x| x.get(i))
                        .copied()
                        .unwrap_or(f64::NAN)
                };
                let post: [f64; 4] = std::array::from_fn(|i| at(&e.post, 1, i));
                let pre_q = sim::QuadState::from_fn(|i, _| at(&e.pre, 0, i));
                let pre_b = sim::BallState::from_fn(|i, _| at(&e.pre, 1, i));
                let offset = sim::geometry::face_offset(&pre_q, &pre_b);
                let top = apex(world, &post);
                let station = &task.ball_goals[*b];
                match top {
                    Some(a) if station.margin(Vector2::new(a[0], a[1])) >= 0.0 => {}
                    Some(a) => fail(
                        t,
                        format!(
                            "ball {b}'s apex after its impact at t = {t:.3} s, ({:.3}, {:.3}), is outside its station ({:.3} ± {:.3}, {:.3} ± {:.3})",
                            a[0], a[1], station.position[0], station.tolerance, station.position[1], station.tolerance
                        ),
                    ),
                    None => fail(t, format!("ball {b} leaves its impact at t = {t:.3} s downwards: no apex")),
                }
                impacts.push(JuggleImpact {
                    t,
                    quad: *q,
                    ball: *b,
                    offset,
                    ball_post: post,
                    apex: top,
                });
            }
            (kind, bodies) => {
                let names: Vec<String> = bodies.iter().map(name).collect();
                fail(
                    t,
                    format!(
                        "{} contact of {} at t = {t:.3} s",
                        kind.as_str(),
                        names.join(" and ")
                    ),
                );
            }
        }
    }
    let outside = |x: f64| x < arena[0] || x > arena[1];
    for (k, &t) in log.t.iter().enumerate() {
        let quads = log
            .quads
            .iter()
            .enumerate()
            .map(|(i, xs)| (format!("quad {i}"), xs.get(k).map(|x| x[0])));
        let balls = log
            .balls
            .iter()
            .enumerate()
            .map(|(i, xs)| (format!("ball {i}"), xs.get(k).map(|x| x[0])));
        if let Some((who, x)) = quads
            .chain(balls)
            .find_map(|(w, x)| x.filter(|&x| outside(x)).map(|x| (w, x)))
        {
            fail(
                t0 + t,
                format!(
                    "{who} left the arena [{}, {}] at t = {:.3} s (x = {x:.3})",
                    arena[0],
                    arena[1],
                    t0 + t
                ),
            );
            break;
        }
    }
    first
}

/// Appends `window` (on its own clock from 0) to `all` at `t0`, keeping
/// every `thin`-th sample.
fn append_log(all: &mut SimLog, window: &SimLog, t0: f64, thin: usize) {
    let skip_first = usize::from(!all.t.is_empty());
    for k in (skip_first..window.t.len()).step_by(thin.max(1)) {
        all.t.push(t0 + window.t[k]);
        for (dst, src) in all.quads.iter_mut().zip(&window.quads) {
            dst.push(src[k]);
        }
        for (dst, src) in all.inputs.iter_mut().zip(&window.inputs) {
            if let Some(u) = src.get(k) {
                dst.push(*u);
            }
        }
        for (dst, src) in all.balls.iter_mut().zip(&window.balls) {
            dst.push(src[k]);
        }
    }
    all.events
        .extend(window.events.iter().cloned().map(|mut e| {
            e.t += t0;
            e
        }));
}

/// Checks what [`juggle`] can run: a ball, the horizon and the knots.
fn check_problem(problem: &JuggleProblem<'_>) -> Result<(), ControlError> {
    let invalid = |name: &str, value: String, expected: &str| ControlError::Invalid {
        name: name.into(),
        value,
        expected: expected.into(),
    };
    let balls = problem.task.model.balls.len();
    if balls == 0 || problem.task.model.quads.is_empty() {
        return Err(invalid(
            "balls",
            balls.to_string(),
            "at least one ball and one quad",
        ));
    }
    let j = problem.juggle;
    let rule = task::ranges::JUGGLE_HORIZON;
    if !rule.holds(j.horizon) {
        return Err(invalid(
            "juggle.horizon",
            j.horizon.to_string(),
            &rule.expected(),
        ));
    }
    if !(8..=400).contains(&j.knots) {
        return Err(invalid("juggle.knots", j.knots.to_string(), "in 8..=400"));
    }
    Ok(())
}

/// An empty run of `problem`.
fn empty_run(problem: &JuggleProblem<'_>) -> JuggleRun {
    let nq = problem.task.model.quads.len();
    JuggleRun {
        duration: problem.duration,
        held: 0.0,
        failure: None,
        impacts: Vec::new(),
        windows: Vec::new(),
        replans: Vec::new(),
        log: SimLog {
            quads: vec![Vec::new(); nq],
            inputs: vec![Vec::new(); nq],
            balls: vec![Vec::new(); problem.task.model.balls.len()],
            ..SimLog::default()
        },
    }
}

/// How a window is run: its planning task (the restitution identified so
/// far), the plan made ahead for it, the true state at its start, the
/// lead of that plan, and the window's index (its rotor-noise stream).
struct WindowRun<'a> {
    planned: &'a Planned,
    /// Its plan, as tracked from the window's start.
    first: ActivePlan,
    truth: &'a SceneState,
    lead: f64,
    index: u64,
}

/// Tracks one window in closed loop in the true world, from its true start.
fn track_window(
    problem: &JuggleProblem<'_>,
    w: WindowRun<'_>,
    prepared: Option<Ahead>,
    (collocation, settings): (&CollocationSettings, &LoopSettings),
) -> Result<LoopRun, ControlError> {
    let wtask = &w.planned.task;
    let plant = Plant {
        model: problem.plant.model.clone(),
        start: w.truth.clone(),
        thrust_noise: problem.plant.thrust_noise.map(|n| ThrustNoise {
            seed: n.seed.wrapping_add(w.index),
            ..n
        }),
    };
    let lp = LoopProblem {
        plant: Some(&plant),
        lead: w.lead,
        stop: w.planned.stop,
        ..LoopProblem::new(wtask, collocation, problem.ipopt, settings)
    };
    closed_loop::run_prepared(lp, w.first, prepared)
}

/// The advanced step of a window's start, made with its plan (its time
/// added to the plan's): the window's closed loop corrects the plan to
/// the measured start at `t = 0` ([`closed_loop::run_prepared`]) instead
/// of solving the problem of its first control step again. `None`
/// without the advanced step, or when the factorization fails (the
/// first control step's re-plan is then solved as before).
fn prepare(
    planned: &mut Planned,
    collocation: &CollocationSettings,
    settings: &LoopSettings,
) -> Option<Ahead> {
    if !settings.advanced_step {
        return None;
    }
    let clock = std::time::Instant::now();
    let plan = ActivePlan::new(&planned.outcome, &planned.impacts, 0.0);
    let dt = 1.0 / settings.control_rate;
    let model = &planned.task.model;
    let track = |tr: &trajopt::Trajectory| Tracker::new(model, tr, 0.0, dt, &settings.tvlqr);
    let ahead = Ahead::of_plan(&plan, &planned.task, collocation, &planned.outcome, track);
    planned.seconds += clock.elapsed().as_secs_f64();
    ahead
}

/// Records a window that began at `t0` into `run` (impacts, samples,
/// re-plans) and returns its first failure, if any, with the time held.
fn record_window(
    problem: &JuggleProblem<'_>,
    run: &mut JuggleRun,
    window: &LoopRun,
    planned: &[(usize, usize)],
    t0: f64,
) -> Option<(f64, String)> {
    let end = window.log.t.last().copied().unwrap_or(0.0);
    let failure = check_window(
        problem.task,
        &window.log,
        t0,
        planned,
        problem.juggle.arena,
        &mut run.impacts,
    );
    append_log(&mut run.log, &window.log, t0, problem.thin);
    run.replans
        .extend(window.replans.iter().cloned().map(|mut r| {
            r.t += t0;
            r
        }));
    if failure.is_some() {
        return failure;
    }
    if let sim::hybrid::SimStatus::Terminated { t, reason } = &window.status {
        return Some((
            t0 + t,
            format!(
                "the window from t = {t0:.3} s ended early at t = {:.3} s: {reason:?}",
                t0 + t
            ),
        ));
    }
    (end < MIN_WINDOW).then(|| {
        (
            t0,
            format!("the window from t = {t0:.3} s ended after {end:.3} s, before its impact"),
        )
    })
}

/// The state the next window is planned from: the window's end (`end`)
/// as predicted at `known` (s into the window, [`known_at`]). Each quad
/// is where the plan in effect at the end (its last re-plan's, else the
/// window's own plan's) has it; each ball flies freely from its state
/// measured at the log's sample `sample` (the first after the window's
/// last impact), which after that impact is its exact prediction. `None`
/// when the window has no plan or no such sample.
fn predicted_end(
    model: &sim::Model,
    window: &LoopRun,
    end: f64,
    sample: usize,
) -> Option<SceneState> {
    let mut state = window.plan.as_ref()?.state_at(model, end);
    let ts = *window.log.t.get(sample)?;
    for (b, x) in state.balls.iter_mut().enumerate() {
        let measured = window.log.balls.get(b)?.get(sample)?;
        *x = sim::dynamics::ball_flight(&model.world, measured, end - ts);
    }
    Some(state)
}

/// When what the next window's prediction rests on is known, s into
/// `window` (which ended at `end`), and the log's sample that measures the
/// balls: the first sample after the window's last impact (its start when
/// it had none), or when the last re-plan that was tracked took effect
/// (its measured time and any wait for its solve ahead included),
/// whichever is later. A re-plan that took effect after the end never
/// did, and the plan it would have replaced is the one predicting.
fn known_at(window: &LoopRun, end: f64) -> (f64, usize) {
    let last_impact = window.impacts.last().map_or(f64::NEG_INFINITY, |m| m.t);
    let sample = window.log.t.partition_point(|&t| t <= last_impact);
    let measured = window.log.t.get(sample).copied().unwrap_or(end);
    let took_effect = window
        .replans
        .iter()
        .filter(|r| r.trajectory.is_some())
        .map(|r| {
            let wait = r.ahead.map_or(0.0, |a| (-a.slack).max(0.0));
            r.t + r.seconds + wait
        })
        .filter(|&t| t <= end);
    let known = took_effect.fold(measured, f64::max);
    (known, sample)
}

/// How the windows are planned: one ball's apex-to-apex windows (warm from
/// the last window, then the first), or several balls' ([`many`]).
enum Planner {
    One {
        first: Option<trajopt::WarmStart>,
    },
    Many {
        cache: many::WarmCache,
        learned: many::Learned,
    },
}

impl Planner {
    fn plan(
        &mut self,
        problem: &JuggleProblem<'_>,
        start: &SceneState,
        collocation: &CollocationSettings,
        last: Option<&Planned>,
    ) -> Result<Planned, String> {
        match self {
            Self::One { first } => {
                let p = plan_window(problem, start, collocation, last, first.as_ref())?;
                first.get_or_insert_with(|| p.outcome.point());
                Ok(p)
            }
            Self::Many { cache, learned } => {
                many::plan_window(problem, start, collocation, cache, learned)
            }
        }
    }

    /// The warm starts the next plans will use (several balls': the
    /// cache; one ball's come with each call).
    fn warm_starts(&self) -> Option<many::WarmCache> {
        match self {
            Self::One { .. } => None,
            Self::Many { cache, .. } => Some(cache.clone()),
        }
    }

    /// Puts back warm starts taken by [`Planner::warm_starts`].
    fn restore(&mut self, warm: Option<many::WarmCache>) {
        if let (Self::Many { cache, .. }, Some(w)) = (self, warm) {
            *cache = w;
        }
    }

    /// Learns from a window's impacts (`done`) against its plan.
    fn observe(&mut self, planned: &Planned, done: &[JuggleImpact], world: &sim::World) {
        if let Self::Many { learned, .. } = self {
            learned.observe(&planned.outcome.trajectory, done, world);
        }
    }
}

/// Runs the juggle: windows planned ahead and tracked in closed loop, in
/// real time, until `duration` or the first failure (module docs).
/// `progress` is told the held time and the impact count after each window.
///
/// # Errors
/// [`ControlError::Invalid`] for a task without a ball or a quad, or
/// settings out of range; the simulator's errors. A juggle that drops the
/// ball is an `Ok` whose `failure` says so.
pub fn juggle(
    problem: &JuggleProblem<'_>,
    progress: &mut dyn FnMut(f64, usize),
) -> Result<JuggleRun, ControlError> {
    check_problem(problem)?;
    let mut planner = if problem.task.model.balls.len() > 1 {
        Planner::Many {
            cache: many::WarmCache::new(),
            learned: many::Learned::default(),
        }
    } else {
        Planner::One { first: None }
    };
    let warmup = problem.juggle.warmup.min(problem.duration);
    if warmup > 0.0 && matches!(planner, Planner::Many { .. }) {
        // Before the clock starts: the task's own world, not in real
        // time, only for the warm starts it leaves (what it learned of
        // the balls is the nominal world's, and is forgotten).
        let nominal = Plant::nominal(problem.task);
        let juggle = JuggleSettings {
            realtime: false,
            ..problem.juggle.clone()
        };
        let dry = JuggleProblem {
            plant: &nominal,
            juggle: &juggle,
            duration: warmup,
            thin: usize::MAX,
            ..*problem
        };
        run_windows(&dry, &mut planner, &mut |_, _| {})?;
        if let Planner::Many { learned, .. } = &mut planner {
            *learned = many::Learned::default();
        }
    }
    run_windows(problem, &mut planner, progress)
}

/// A window's plan made ahead: the plan, its prepared advanced step
/// ([`prepare`]), and when it was ready (s from the start of the window
/// before it).
struct Ready {
    planned: Planned,
    prepared: Option<Ahead>,
    ready: f64,
}

impl Ready {
    /// A plan whose solve could start at `start` (s into the window
    /// before it), prepared.
    fn new(
        planned: Result<Planned, String>,
        start: f64,
        collocation: &CollocationSettings,
        settings: &LoopSettings,
    ) -> Result<Self, String> {
        let mut planned = planned?;
        let prepared = prepare(&mut planned, collocation, settings);
        Ok(Self {
            ready: start + planned.seconds,
            planned,
            prepared,
        })
    }
}

/// When a plan made ahead is ready, s into the window before its own,
/// and its measured solve time.
trait ReadyAt {
    fn ready_at(&self) -> (f64, f64);
}

impl ReadyAt for Ready {
    fn ready_at(&self) -> (f64, f64) {
        (self.ready, self.planned.seconds)
    }
}

/// Which plan the next window, due at `end`, takes over with: the one
/// planned after the window's impacts (`refined`) when it is ready in
/// time, else the backup planned at the window's start, else none (the
/// failure, in words). Off real time, the refined plan whenever it was
/// planned. Returns the plan and whether it was the backup.
fn choose<R: ReadyAt>(
    refined: Result<R, String>,
    backup: Option<R>,
    (t0, end, realtime): (f64, f64, bool),
) -> Result<(R, bool), String> {
    let in_time = |r: &R| r.ready_at().0 < end;
    match (refined, backup) {
        (Ok(r), _) if !realtime || in_time(&r) => Ok((r, false)),
        (_, Some(b)) if !realtime || in_time(&b) => Ok((b, true)),
        (Ok(r), _) => {
            let (ready, seconds) = r.ready_at();
            Err(format!(
                "the window from t = {t0:.3} s was not ready in time: its plan took {seconds:.3} s, {:.3} s after it was due",
                ready - end
            ))
        }
        (Err(why), backup) => {
            let late = backup.map_or(String::new(), |b| {
                format!(
                    " (its backup was ready {:.3} s after it was due)",
                    b.ready_at().0 - end
                )
            });
            Err(format!(
                "the window from t = {t0:.3} s was not planned: {why}{late}"
            ))
        }
    }
}

/// The windows of a juggle, planned by `planner` (module docs).
///
/// **Backups.** Each window's successor is planned twice by one planner,
/// one solve after the other: at the window's start, from the state its
/// own plan predicts at its end (the backup), and after the window's last
/// impact (or once the backup is in, if later), from the state predicted
/// then ([`predicted_end`]), warm-started from the backup. The latter takes over
/// when it is ready in time; otherwise the backup does, its prediction's
/// error corrected at the window's start like any other. The window's own
/// re-plans run beside the planner (the closed loop's).
fn run_windows(
    problem: &JuggleProblem<'_>,
    planner: &mut Planner,
    progress: &mut dyn FnMut(f64, usize),
) -> Result<JuggleRun, ControlError> {
    let (task, j) = (problem.task, problem.juggle);
    let collocation = CollocationSettings {
        knots: j.knots,
        ..problem.collocation.clone()
    };
    let settings = LoopSettings {
        realtime: j.realtime,
        ..problem.settings.clone()
    };
    let mut run = empty_run(problem);
    let mut truth = problem.plant.start.clone();
    let mut t0 = 0.0;
    // The restitution identified from every impact so far: each window is
    // planned with it (the closed loop identifies within a window too).
    let mut estimate = crate::estimate::RestitutionEstimate::new(task.model.balls.len());
    let mut planning = task.clone();
    // The juggle's clock starts once the first window is planned, from
    // the world's measured start.
    let mut next = match planner.plan(problem, &problem.plant.start, &collocation, None) {
        // The first window starts where it was planned from: nothing to
        // correct, so not prepared.
        Ok(planned) => Ready {
            ready: planned.seconds,
            planned,
            prepared: None,
        },
        Err(why) => {
            run.failure = Some(format!("the first window was not planned: {why}"));
            return Ok(run);
        }
    };
    run.windows.push(WindowPlan {
        t: 0.0,
        seconds: next.planned.seconds,
        slack: f64::INFINITY,
        iterations: next.planned.outcome.solution.iterations,
        backup: false,
    });
    let mut index: u64 = 0;
    while t0 < problem.duration {
        let Ready {
            planned, prepared, ..
        } = next;
        let first = ActivePlan::new(&planned.outcome, &planned.impacts, 0.0);
        // The backup of the next window, planned at this one's start from
        // what its plan predicts at its switch.
        let backup = {
            let stop = planned.stop.unwrap_or_else(|| first.end());
            let predicted = first.state_at(&planning.model, stop);
            let ahead = JuggleProblem {
                task: &planning,
                ..*problem
            };
            let b = planner.plan(&ahead, &predicted, &collocation, Some(&planned));
            Ready::new(b, 0.0, &collocation, &settings).ok()
        };
        let w = WindowRun {
            planned: &planned,
            first,
            truth: &truth,
            lead: run.windows.last().map_or(0.0, |w| w.slack.min(1e3)),
            index,
        };
        let window = track_window(problem, w, prepared, (&collocation, &settings))?;
        let pairs: Vec<(usize, usize)> = planned.impacts.iter().map(|m| (m.quad, m.ball)).collect();
        let before = run.impacts.len();
        if let Some((t, why)) = record_window(problem, &mut run, &window, &pairs, t0) {
            run.held = t.max(0.0);
            run.failure = Some(why);
            break;
        }
        planner.observe(&planned, &run.impacts[before..], &task.model.world);
        let end = window.log.t.last().copied().unwrap_or(0.0);
        let (impact_t, sample) = known_at(&window, end);
        t0 += end;
        run.held = t0.min(problem.duration);
        progress(run.held, run.impacts.len());
        if t0 >= problem.duration {
            break;
        }
        if settings.estimate_restitution {
            for e in &window.log.events {
                estimate.observe(&task.model, e);
            }
            planning = task.clone();
            estimate.apply(&mut planning.model);
        }
        let Some(state) = last_state(&window.log.quads, &window.log.balls) else {
            run.failure = Some(format!(
                "the window ending at t = {t0:.3} s has no final state"
            ));
            break;
        };
        truth = state;
        // The next window, planned ahead from the state this window's plan
        // predicted at its end, its balls' flights measured after this
        // window's last impact.
        let predicted =
            predicted_end(&planning.model, &window, end, sample).unwrap_or_else(|| truth.clone());
        let ahead = JuggleProblem {
            task: &planning,
            ..*problem
        };
        // One planner: the plan made after the impact starts once the
        // backup is in (the backup runs to its end), warm-started from it.
        let warm = backup.as_ref().map_or(&planned, |b| &b.planned);
        let start = backup.as_ref().map_or(impact_t, |b| b.ready.max(impact_t));
        let before_main = planner.warm_starts();
        let refined = planner.plan(&ahead, &predicted, &collocation, Some(warm));
        let refined = Ready::new(refined, start, &collocation, &settings);
        let chosen = choose(refined, backup, (t0, end, j.realtime));
        if matches!(chosen, Ok((_, true))) {
            // The plan made after the impact was late: its solution is not
            // there for the next window's backup, at that window's start.
            planner.restore(before_main);
        }
        let (chosen, was_backup) = match chosen {
            Ok(c) => c,
            Err(why) => {
                run.failure = Some(why);
                break;
            }
        };
        run.windows.push(WindowPlan {
            t: t0,
            seconds: chosen.planned.seconds,
            slack: end - chosen.ready,
            iterations: chosen.planned.outcome.solution.iterations,
            backup: was_backup,
        });
        next = chosen;
        index += 1;
    }
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::{choose, ReadyAt};

    /// A plan made ahead, as `choose` sees it: ready at, seconds.
    #[derive(Debug, PartialEq)]
    struct At(f64, f64);

    impl ReadyAt for At {
        fn ready_at(&self) -> (f64, f64) {
            (self.0, self.1)
        }
    }

    #[test]
    fn a_late_plan_gives_way_to_the_backup_and_both_late_is_named() {
        let w = (2.0, 0.5, true);
        // In time: the refined plan, though a backup is ready earlier.
        let r = choose(Ok(At(0.45, 0.1)), Some(At(0.1, 0.1)), w);
        assert_eq!(r, Ok((At(0.45, 0.1), false)));
        // Late: the backup.
        let r = choose(Ok(At(0.6, 0.3)), Some(At(0.2, 0.2)), w);
        assert_eq!(r, Ok((At(0.2, 0.2), true)));
        // Not planned: the backup.
        let r = choose(Err("infeasible".into()), Some(At(0.2, 0.2)), w);
        assert_eq!(r, Ok((At(0.2, 0.2), true)));
        // Both late: the refined plan's lateness, named.
        let r = choose(Ok(At(0.6, 0.3)), Some(At(0.55, 0.55)), w);
        assert_eq!(
            r,
            Err("the window from t = 2.000 s was not ready in time: its plan took 0.300 s, 0.100 s after it was due".into())
        );
        let r = choose(Ok(At(0.6, 0.3)), None, w);
        assert!(r.is_err());
        // Not planned, its backup late: both named.
        let r = choose(Err("infeasible".into()), Some(At(0.6, 0.6)), w);
        assert_eq!(
            r,
            Err("the window from t = 2.000 s was not planned: infeasible (its backup was ready 0.100 s after it was due)".into())
        );
        // Neither planned.
        let r = choose::<At>(Err("infeasible".into()), None, w);
        assert_eq!(
            r,
            Err("the window from t = 2.000 s was not planned: infeasible".into())
        );
        // Off real time: the refined plan whenever it was planned.
        let r = choose(Ok(At(0.9, 0.9)), Some(At(0.1, 0.1)), (2.0, 0.5, false));
        assert_eq!(r, Ok((At(0.9, 0.9), false)));
    }
}
