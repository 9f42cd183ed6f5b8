//! Perturbed worlds for judging a plan's robustness (`[robustness]`).
//!
//! A trial runs a plan's closed loop in a world drawn from a seeded
//! generator: each ball's start position and velocity (normal, σ per
//! axis), each ball's restitution (relative normal, clamped to (0, 1]) and
//! a multiplicative noise on every rotor's thrust, `u ← u (1 + σ ξ)`
//! clamped to `[0, thrust_max]`, drawn afresh every control period. The
//! planner does not know the world: it plans and re-plans with the task's
//! nominal model from the measured state, as a real system would.
//!
//! Trial `k` of a run with seed `s` uses the seed `s + k`: the world is
//! drawn from ChaCha8 seeded with it (stream 0) and the thrust noise from
//! the same seed's stream 1, so the same seed gives the same worlds on
//! every machine, and any one trial can be re-run alone. A drawn start
//! that overlaps another body or the ground is drawn again (at most 16
//! times, then the nominal start is kept).
//!
//! The success rate of `n` trials with `k` achieved is reported with its
//! Wilson score interval's lower bound at 95 % ([`wilson_lower_bound`]),
//! which the robust ranking sorts by.

use rand::{RngExt as _, SeedableRng as _};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sim::hybrid::{Controller, Event, SimLog, SimStatus};
use sim::{Model, QuadInput, SceneState};

use crate::closed_loop::{run, LoopProblem, LoopRun};
use crate::replan::ActivePlan;
use crate::ControlError;
use trajopt::Task;

/// How candidates are tried under perturbation (scenario-format.md, `[robustness]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobustnessSettings {
    /// Seeded perturbed closed-loop runs per candidate (default 20; 0 = off).
    pub trials: usize,
    /// Seed of the generator: the same seed gives the same worlds (default 1).
    pub seed: u64,
    /// σ of each ball's start position, per axis, m (default 0.02).
    pub start_position: f64,
    /// σ of each ball's start velocity, per axis, m/s (default 0.05).
    pub start_velocity: f64,
    /// Relative σ of each ball's restitution, clamped to (0, 1] (default 0.05).
    pub restitution: f64,
    /// Relative σ of the multiplicative noise on each rotor's thrust, drawn
    /// afresh every control period (default 0.02).
    pub thrust: f64,
}

impl Default for RobustnessSettings {
    fn default() -> Self {
        Self {
            trials: 20,
            seed: 1,
            start_position: 0.02,
            start_velocity: 0.05,
            restitution: 0.05,
            thrust: 0.02,
        }
    }
}

impl RobustnessSettings {
    /// Checks that every σ is finite and `>= 0`.
    ///
    /// # Errors
    /// [`ControlError::Invalid`] naming the first bad field.
    pub fn validate(&self) -> Result<(), ControlError> {
        for (name, v) in [
            ("start_position", self.start_position),
            ("start_velocity", self.start_velocity),
            ("restitution", self.restitution),
            ("thrust", self.thrust),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(ControlError::Invalid {
                    name: format!("robustness.{name}"),
                    value: v.to_string(),
                    expected: "a finite σ >= 0".into(),
                });
            }
        }
        Ok(())
    }

    /// The seed of trial `k`.
    pub fn trial_seed(&self, k: usize) -> u64 {
        self.seed.wrapping_add(k as u64)
    }
}

/// A multiplicative noise on every rotor's thrust, drawn every control period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThrustNoise {
    /// Relative σ.
    pub sigma: f64,
    /// Seed of its generator (ChaCha8, stream 1).
    pub seed: u64,
}

/// The world a closed loop runs in, when it is not the task's own: the
/// bodies' true parameters, the true start, and the rotors' noise.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plant {
    /// The true physical model (same bodies as the task's).
    pub model: Model,
    /// The true start.
    pub start: SceneState,
    /// The rotors' thrust noise, if any.
    pub thrust_noise: Option<ThrustNoise>,
}

impl Plant {
    /// The task's own world: its model, its start, no noise.
    pub fn nominal(task: &Task) -> Self {
        Self {
            model: task.model.clone(),
            start: task.start.clone(),
            thrust_noise: None,
        }
    }

    /// The world of trial seed `seed`, drawn around `nominal` (module
    /// documentation).
    pub fn perturbed(nominal: &Plant, settings: &RobustnessSettings, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(0);
        let mut normal = || -> f64 { rng.sample(StandardNormal) };
        let mut model = nominal.model.clone();
        for b in &mut model.balls {
            let e = b.restitution * (1.0 + settings.restitution * normal());
            b.restitution = e.clamp(1e-3, 1.0);
        }
        let mut start = nominal.start.clone();
        for _ in 0..16 {
            let mut drawn = nominal.start.clone();
            for x in &mut drawn.balls {
                for a in 0..2 {
                    x[a] += settings.start_position * normal();
                    x[2 + a] += settings.start_velocity * normal();
                }
            }
            if sim::geometry::overlaps(&model, &drawn).is_empty() {
                start = drawn;
                break;
            }
        }
        let thrust_noise = (settings.thrust > 0.0).then_some(ThrustNoise {
            sigma: settings.thrust,
            seed,
        });
        Self {
            model,
            start,
            thrust_noise,
        }
    }
}

/// A controller's inputs with the rotors' noise on them.
pub(crate) struct Noisy<'a, C: Controller> {
    pub inner: &'a mut C,
    pub rng: &'a mut ChaCha8Rng,
    pub sigma: f64,
    pub thrust_max: &'a [f64],
}

/// The generator of a thrust noise.
pub(crate) fn noise_rng(noise: &ThrustNoise) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(noise.seed);
    rng.set_stream(1);
    rng
}

impl<C: Controller> Controller for Noisy<'_, C> {
    fn control(&mut self, t: f64, state: &SceneState, inputs: &mut [QuadInput]) {
        self.inner.control(t, state, inputs);
        for (u, &max) in inputs.iter_mut().zip(self.thrust_max) {
            for v in u.iter_mut() {
                let xi: f64 = self.rng.sample(StandardNormal);
                *v = (*v * (1.0 + self.sigma * xi)).clamp(0.0, max);
            }
        }
    }

    fn on_event(&mut self, event: &Event) {
        self.inner.on_event(event);
    }
}

/// The normal quantile of the ranking's Wilson lower bound (two-sided 95 %).
pub const RANK_Z: f64 = 1.959_963_984_540_054;

/// The lower bound of the Wilson score interval of `k` successes in `n`
/// trials at 95 % (`z = 1.96`); 0 for `n = 0`.
pub fn wilson_lower_bound(k: usize, n: usize) -> f64 {
    wilson_interval(k, n, RANK_Z).0
}

/// The Wilson score interval `(lower, upper)` of `k` successes in `n`
/// trials at normal quantile `z` (`(0, 1)` for `n = 0`).
pub fn wilson_interval(k: usize, n: usize, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = p + z2 / (2.0 * n);
    let spread = z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    let scale = 1.0 + z2 / n;
    (
        ((centre - spread) / scale).max(0.0),
        ((centre + spread) / scale).min(1.0),
    )
}

/// One perturbed closed-loop run.
#[derive(Debug, Clone)]
pub struct Trial {
    /// Its seed.
    pub seed: u64,
    /// Its run.
    pub run: LoopRun,
    /// Wall-clock seconds of its run (0 for one cut off at its start).
    pub seconds: f64,
}

impl Trial {
    /// The trial without its samples (the log's states and inputs, and the
    /// re-plans' trajectories), keeping its events, re-plan records,
    /// impacts and verdict: what a summary of many trials needs, in a
    /// bounded size (10,000 trials of 10⁵ samples would hold tens of GB).
    #[must_use]
    pub fn without_samples(mut self) -> Self {
        let log = &mut self.run.log;
        log.t = Vec::new();
        log.quads.iter_mut().for_each(|v| *v = Vec::new());
        log.inputs.iter_mut().for_each(|v| *v = Vec::new());
        log.balls.iter_mut().for_each(|v| *v = Vec::new());
        for r in &mut self.run.replans {
            r.trajectory = None;
        }
        self
    }
}

/// The success rate of some trials (plan-format.md, a candidate's
/// `robustness`). A trial that the caller's deadline stopped before its
/// end is neither a success nor a failure of the plan: it is counted in
/// `cut_off` (an extra key, absent when 0), not in `trials`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Robustness {
    /// Trials run to their end.
    pub trials: usize,
    /// Trials achieved.
    pub achieved: usize,
    /// `achieved / trials`.
    pub rate: f64,
    /// The Wilson 95 % lower bound of the rate.
    pub lower_bound: f64,
    /// Trials stopped by the deadline before their end (not counted).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub cut_off: usize,
    /// Trials a race stopped because the candidate could no longer be the
    /// best ([`crate::race`]; never run, not counted; an extra key, absent
    /// when 0).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stopped: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

impl Robustness {
    /// The summary of `trials`: those the deadline stopped are set apart.
    pub fn of(trials: &[Trial]) -> Self {
        let (ended, cut): (Vec<&Trial>, Vec<&Trial>) =
            trials.iter().partition(|t| t.run.out_of_time.is_none());
        let n = ended.len();
        let k = ended.iter().filter(|t| t.run.verdict.achieved).count();
        Self {
            trials: n,
            achieved: k,
            rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
            lower_bound: wilson_lower_bound(k, n),
            cut_off: cut.len(),
            stopped: 0,
        }
    }
}

/// Runs `settings.trials` perturbed closed loops of `first` around the
/// world `nominal` (the problem's own plant, or the task's), concurrently
/// on every core (re-plans included), in trial order. A trial whose turn
/// comes after the problem's deadline is not set up at all (no world
/// drawn, no simulator, no gains): it is recorded as cut off at its start
/// ([`cut_off_at_start`]), so that the trials the deadline cut cost
/// nothing, however many were asked for.
///
/// # Errors
/// The first trial whose closed loop could not run at all.
pub fn trials(
    problem: LoopProblem<'_>,
    nominal: &Plant,
    first: &ActivePlan,
    settings: &RobustnessSettings,
) -> Result<Vec<Trial>, ControlError> {
    trials_with(problem, nominal, first, settings, |t| t)
}

/// [`trials`], each trial passed through `keep` as soon as it has run
/// (e.g. [`Trial::without_samples`]), so that only what is kept of each
/// stays in memory. Unless `problem` has one, the trials share a book of
/// solves ahead ([`crate::closed_loop::book`], made once here in the
/// `nominal` world) when there is more than one.
///
/// # Errors
/// The first trial whose closed loop could not run at all.
pub fn trials_with<T: Send>(
    problem: LoopProblem<'_>,
    nominal: &Plant,
    first: &ActivePlan,
    settings: &RobustnessSettings,
    keep: impl Fn(Trial) -> T + Sync,
) -> Result<Vec<T>, ControlError> {
    let book = if problem.book.is_none() && settings.trials > 1 {
        Some(book_around(problem, nominal, first)?)
    } else {
        None
    };
    let problem = LoopProblem {
        book: book.as_ref().or(problem.book),
        ..problem
    };
    trials_in(problem, nominal, first, settings, 0..settings.trials, keep)
}

/// The book of solves ahead that trials of `first` in worlds drawn around
/// `nominal` share ([`crate::closed_loop::book`], run in `nominal`).
///
/// # Errors
/// When the closed loop cannot run at all.
pub fn book_around(
    problem: LoopProblem<'_>,
    nominal: &Plant,
    first: &ActivePlan,
) -> Result<crate::AheadBook, ControlError> {
    let world = LoopProblem {
        plant: Some(nominal),
        ..problem
    };
    crate::closed_loop::book(world, first)
}

/// [`trials_with`] for the trials of indices `range` only (their seeds
/// are [`RobustnessSettings::trial_seed`] of each index, as in the full
/// set): a race runs its lanes' trials in batches.
///
/// # Errors
/// The first trial whose closed loop could not run at all.
pub fn trials_in<T: Send>(
    problem: LoopProblem<'_>,
    nominal: &Plant,
    first: &ActivePlan,
    settings: &RobustnessSettings,
    range: std::ops::Range<usize>,
    keep: impl Fn(Trial) -> T + Sync,
) -> Result<Vec<T>, ControlError> {
    settings.validate()?;
    range
        .into_par_iter()
        .map(|k| {
            let seed = settings.trial_seed(k);
            if problem
                .deadline
                .is_some_and(|d| std::time::Instant::now() >= d)
            {
                return Ok(keep(Trial {
                    seed,
                    run: cut_off_at_start(problem.task, &nominal.start),
                    seconds: 0.0,
                }));
            }
            let clock = std::time::Instant::now();
            let plant = Plant::perturbed(nominal, settings, seed);
            let run = run(
                LoopProblem {
                    plant: Some(&plant),
                    ..problem
                },
                first.clone(),
            )?;
            let seconds = clock.elapsed().as_secs_f64();
            Ok(keep(Trial { seed, run, seconds }))
        })
        .collect()
}

/// The record of a trial the deadline cut off before it started: the
/// start as its only sample, judged, and failed for the time limit (as a
/// closed loop stopped before its first step is), `out_of_time` at 0.
pub fn cut_off_at_start(task: &Task, start: &SceneState) -> LoopRun {
    let log = SimLog {
        t: vec![0.0],
        quads: start.quads.iter().map(|x| vec![*x]).collect(),
        inputs: start
            .quads
            .iter()
            .map(|_| vec![QuadInput::zeros()])
            .collect(),
        balls: start.balls.iter().map(|x| vec![*x]).collect(),
        events: Vec::new(),
    };
    let status = SimStatus::ReachedEnd;
    let mut verdict = crate::verdict::judge(task, &log, &status);
    verdict.fail_with(["the time limit ran out before the trial started".to_owned()]);
    LoopRun {
        log,
        status,
        replans: Vec::new(),
        impacts: Vec::new(),
        verdict,
        out_of_time: Some(0.0),
        plan: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::{BallParams, QuadParams};

    fn plant() -> Plant {
        Plant {
            model: Model {
                quads: vec![QuadParams::default()],
                balls: vec![BallParams::default(); 2],
                ..Model::default()
            },
            start: SceneState {
                quads: vec![sim::QuadState::new(0.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
                balls: vec![
                    sim::BallState::new(-1.0, 1.0, 0.0, 0.0),
                    sim::BallState::new(1.0, 1.0, 0.0, 0.0),
                ],
            },
            thrust_noise: None,
        }
    }

    #[test]
    fn the_same_seed_draws_the_same_world_and_another_seed_another() {
        let s = RobustnessSettings::default();
        let a = Plant::perturbed(&plant(), &s, 7);
        let b = Plant::perturbed(&plant(), &s, 7);
        let c = Plant::perturbed(&plant(), &s, 8);
        assert_eq!(a, b);
        assert_ne!(a.start, c.start);
        assert_ne!(a.model.balls[0].restitution, c.model.balls[0].restitution);
        // The draws have the configured spread: over 400 seeds the start
        // positions' standard deviation is within 10 % of σ = 2 cm, and
        // restitutions stay in (0, 1].
        let dx: Vec<f64> = (0..400)
            .map(|k| Plant::perturbed(&plant(), &s, k).start.balls[0][0] + 1.0)
            .collect();
        let sd = (dx.iter().map(|d| d * d).sum::<f64>() / dx.len() as f64).sqrt();
        assert!((sd - 0.02).abs() < 0.002, "σ = {sd}");
        assert!((0..400).all(|k| {
            let e = Plant::perturbed(&plant(), &s, k).model.balls[1].restitution;
            e > 0.0 && e <= 1.0
        }));
        assert_eq!(a.thrust_noise.map(|n| n.sigma), Some(0.02));
    }

    #[test]
    fn wilson_lower_bounds() {
        // 19 of 20: 0.7639 (the classic value); 0 of n: 0; n of n < 1.
        assert!((wilson_lower_bound(19, 20) - 0.7639).abs() < 1e-4);
        assert_eq!(wilson_lower_bound(0, 10), 0.0);
        assert!((wilson_lower_bound(1, 1) - 0.2065).abs() < 1e-4);
        assert!(wilson_lower_bound(100, 100) < 1.0);
        assert_eq!(wilson_lower_bound(0, 0), 0.0);
    }

    #[test]
    fn thrust_noise_is_seeded_and_clamped() {
        struct Fixed;
        impl Controller for Fixed {
            fn control(&mut self, _: f64, _: &SceneState, inputs: &mut [QuadInput]) {
                inputs.fill(QuadInput::new(3.0, 5.99));
            }
        }
        let draw = |seed: u64| {
            let mut rng = noise_rng(&ThrustNoise { sigma: 0.02, seed });
            let mut inner = Fixed;
            let mut c = Noisy {
                inner: &mut inner,
                rng: &mut rng,
                sigma: 0.02,
                thrust_max: &[6.0],
            };
            let state = plant().start;
            (0..200)
                .map(|k| {
                    let mut u = [QuadInput::zeros()];
                    c.control(k as f64 * 0.005, &state, &mut u);
                    u[0]
                })
                .collect::<Vec<_>>()
        };
        let (a, b, c) = (draw(3), draw(3), draw(4));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert!(a.iter().all(|u| u[0] > 2.5 && u[0] < 3.5 && u[1] <= 6.0));
        let mean = a.iter().map(|u| u[0]).sum::<f64>() / a.len() as f64;
        assert!((mean - 3.0).abs() < 0.02, "mean {mean}");
    }
}
