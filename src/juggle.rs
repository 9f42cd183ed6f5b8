//! `volley juggle`: the run of [`control::juggle`] in one world, and its
//! document `juggle.json` (plan-format.md, "Juggle output").

use crate::output::SimulationDoc;
use crate::scenario::Scenario;
use control::juggle::{JuggleImpact, JuggleRun};
use control::{JuggleProblem, Plant, Verdict};
use serde::Serialize;
use trajopt::IpoptSettings;

/// The `format` of `juggle.json`.
pub const JUGGLE_FORMAT: &str = "volley-juggle/1";

/// At most this many samples are kept in `juggle.json`'s simulation (the
/// rest thinned evenly).
pub const MAX_SAMPLES: usize = 20_000;

/// Re-plan latency and slack, over the windows' plans made ahead and the
/// re-plans inside the windows.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplanSummary {
    /// How many.
    pub count: usize,
    /// Median seconds.
    pub median_s: f64,
    /// 95th percentile, s.
    pub p95_s: f64,
    /// Largest, s.
    pub max_s: f64,
    /// Smallest slack, s (from a plan being ready to its use; > 0 is real
    /// time); `None` when no plan was made ahead.
    pub worst_slack_s: Option<f64>,
}

/// A window's plan in `juggle.json`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct WindowDoc {
    /// When its window began, s.
    pub t: f64,
    /// Solve seconds.
    pub seconds: f64,
    /// From its being ready to its use, s; `None` for the first window.
    pub slack: Option<f64>,
    /// IPOPT iterations.
    pub iterations: usize,
    /// Whether the window took over with its backup, planned at the start
    /// of the window before it, because the plan made after that window's
    /// impacts was not ready in time.
    pub backup: bool,
}

/// `juggle.json`.
#[derive(Debug, Clone, Serialize)]
pub struct JuggleDoc {
    /// [`JUGGLE_FORMAT`].
    pub format: &'static str,
    /// The scenario's name.
    pub scenario: String,
    /// Asked for, s.
    pub duration: f64,
    /// Until the end or the first failure, s.
    pub held: f64,
    /// `held == duration`.
    pub completed: bool,
    /// Which body, what, when; `None` when completed.
    pub failure: Option<String>,
    /// Every impact.
    pub impacts: Vec<JuggleImpact>,
    /// Impacts per ball.
    pub impacts_per_ball: Vec<usize>,
    /// Re-plan latency and slack.
    pub replans: ReplanSummary,
    /// Every window's plan made ahead: when its window began, its solve
    /// seconds, slack and IPOPT iterations (extra key; the first window's
    /// slack, planned before the clock starts, is null).
    pub windows: Vec<WindowDoc>,
    /// The run (samples thinned to at most [`MAX_SAMPLES`]).
    pub simulation: SimulationDoc,
}

/// The `q`-quantile of sorted `v` (nearest rank); 0 when empty.
fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let k = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[k]
}

impl JuggleDoc {
    /// The document of a run.
    pub fn of(name: &str, balls: usize, run: &JuggleRun) -> Self {
        let mut seconds: Vec<f64> = run
            .windows
            .iter()
            .map(|w| w.seconds)
            .chain(run.replans.iter().map(|r| r.seconds))
            .collect();
        seconds.sort_by(f64::total_cmp);
        let slacks = run
            .windows
            .iter()
            .skip(1)
            .map(|w| w.slack)
            .chain(run.replans.iter().filter_map(|r| r.ahead.map(|a| a.slack)));
        let worst_slack_s = slacks.fold(None, |m: Option<f64>, s| Some(m.map_or(s, |m| m.min(s))));
        let mut per_ball = vec![0; balls];
        for m in &run.impacts {
            if let Some(n) = per_ball.get_mut(m.ball) {
                *n += 1;
            }
        }
        let verdict = Verdict {
            achieved: run.completed(),
            failure: run.failure.clone(),
            ball_errors: Vec::new(),
            goal_margin: 0.0,
        };
        let mut simulation = SimulationDoc::new(&run.log, &verdict);
        simulation.replans = run.replans.clone();
        for r in &mut simulation.replans {
            r.trajectory = None;
        }
        Self {
            format: JUGGLE_FORMAT,
            scenario: name.to_owned(),
            duration: run.duration,
            held: run.held,
            completed: run.completed(),
            failure: run.failure.clone(),
            impacts: run.impacts.clone(),
            impacts_per_ball: per_ball,
            windows: run
                .windows
                .iter()
                .map(|w| WindowDoc {
                    t: w.t,
                    seconds: w.seconds,
                    slack: w.slack.is_finite().then_some(w.slack),
                    iterations: w.iterations,
                    backup: w.backup,
                })
                .collect(),
            replans: ReplanSummary {
                count: seconds.len(),
                median_s: quantile(&seconds, 0.5),
                p95_s: quantile(&seconds, 0.95),
                max_s: seconds.last().copied().unwrap_or(0.0),
                worst_slack_s,
            },
            simulation,
        }
    }
}

/// Runs the juggle of `scenario` for `duration` seconds: in the world as
/// given with `nominal`, else in one world drawn per `[robustness]` (its
/// seed's first trial). `progress` gets the held time and the impacts.
///
/// # Errors
/// [`control::ControlError`] for settings out of range.
pub fn run(
    scenario: &Scenario,
    ipopt: &IpoptSettings,
    duration: f64,
    nominal: bool,
    progress: &mut dyn FnMut(f64, usize),
) -> Result<JuggleRun, control::ControlError> {
    let task = &scenario.task;
    let base = Plant::nominal(task);
    let plant = if nominal {
        base
    } else {
        let r = &scenario.robustness;
        Plant::perturbed(&base, r, r.trial_seed(0))
    };
    let settings = scenario.plan.closed_loop();
    let samples = duration * settings.control_rate;
    let thin = (samples / MAX_SAMPLES as f64).ceil().max(1.0) as usize;
    let problem = JuggleProblem {
        task,
        plant: &plant,
        collocation: &scenario.plan.collocation(),
        ipopt,
        settings: &settings,
        juggle: &scenario.juggle,
        duration,
        thin,
    };
    control::juggle(&problem, progress)
}
