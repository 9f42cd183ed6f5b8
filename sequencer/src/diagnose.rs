//! Why the search proposed nothing: which ball, and which limit binds.
//!
//! A deletion filter over the abstract model, as an irreducible
//! infeasible subsystem is found constraint by constraint, but at the
//! level a user can act on: balls and named limits. First each ball alone
//! (a ball no quad can serve by itself is the reason), then each ball left
//! out (the ball whose removal lets the others be served), then, on the
//! smallest failing task, each [`Limit`] relaxed on its own: the first
//! whose relaxation lets the search find a candidate is the binding one.
//! Every probe is the graph search of [`crate::propose`] (with its
//! fallback to the finer model) on a copy of the task or of the settings.
//! The MILP is left out of the probes: CBC can take seconds to prove a
//! model without a solution infeasible (6 s for one ball of the paper's
//! two-by-two task with a budget of one impact), while the graph search is
//! bounded by work, so a diagnosis is the same on a busy or an idle
//! machine. A probe can therefore miss what only the MILP would find (the
//! one-quad, one-ball tasks); it is run only after both failed on the
//! whole task.

use crate::watch::Watch;
use crate::{search_refining, Proposals, SequencerError, SequencerSettings};
use serde::{Deserialize, Serialize};
use std::fmt;
use task::Task;

/// A limit of the abstract model that a diagnosis can relax.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    /// The task's time window, `duration_max` (relaxed: doubled).
    Time,
    /// The time a quad needs between two hits, `quad_gap` (relaxed: a
    /// third), and a ball between two impacts, `impact_gap` (relaxed: a half).
    HitGap,
    /// The slot grid's resolution, `slot` (relaxed: halved, with twice the slots).
    Slots,
    /// The quads' speed bound, `quad_speed_max` (relaxed: tripled).
    Speed,
    /// The quads' thrust: `thrust_fraction` (relaxed: 1) and each quad's
    /// `thrust_max` (relaxed: doubled).
    Thrust,
    /// The quads' tilt: `cone_fraction` (relaxed: 1) and each quad's
    /// `pitch_max` (relaxed: 1.5×, below 1.45 rad).
    Tilt,
    /// The impact budgets, `max_impacts` and `max_impacts_per_ball` (relaxed: doubled).
    Budget,
    /// The apex cap and the arena, `apex_margin` and `arena_margin` (relaxed: tripled).
    Space,
}

impl Limit {
    /// Every limit, in the order they are tried.
    pub const ALL: [Limit; 8] = [
        Limit::Time,
        Limit::HitGap,
        Limit::Slots,
        Limit::Speed,
        Limit::Thrust,
        Limit::Tilt,
        Limit::Budget,
        Limit::Space,
    ];

    /// The task and settings with this limit relaxed.
    fn relax(self, task: &Task, set: &SequencerSettings) -> (Task, SequencerSettings) {
        let (mut task, mut set) = (task.clone(), set.clone());
        match self {
            Limit::Time => task.duration_max *= 2.0,
            Limit::HitGap => {
                set.quad_gap /= 3.0;
                set.impact_gap /= 2.0;
            }
            Limit::Slots => {
                set.slot /= 2.0;
                set.max_slots *= 2;
            }
            Limit::Speed => set.quad_speed_max *= 3.0,
            Limit::Thrust => {
                set.thrust_fraction = 1.0;
                for q in &mut task.model.quads {
                    q.thrust_max *= 2.0;
                }
            }
            Limit::Tilt => {
                set.cone_fraction = 1.0;
                for q in &mut task.model.quads {
                    q.pitch_max = (q.pitch_max * 1.5).min(1.45);
                }
            }
            Limit::Budget => {
                set.max_impacts *= 2;
                set.max_impacts_per_ball *= 2;
            }
            Limit::Space => {
                set.apex_margin *= 3.0;
                set.arena_margin *= 3.0;
            }
        }
        (task, set)
    }

    /// What the limit is, in the words of the settings a user can change.
    pub fn describe(self) -> &'static str {
        match self {
            Limit::Time => "time: the task's duration_max",
            Limit::HitGap => "time between hits: a quad's quad_gap, a ball's impact_gap",
            Limit::Slots => "the slot grid: impacts fall on slots `slot` apart",
            Limit::Speed => "speed: quad_speed_max",
            Limit::Thrust => "thrust: the quads' thrust_max (the model uses thrust_fraction of it)",
            Limit::Tilt => "tilt: the quads' pitch_max (kicks within cone_fraction of it)",
            Limit::Budget => "the impact budget: max_impacts",
            Limit::Space => "space: the apex cap (apex_margin) and the arena (arena_margin)",
        }
    }
}

/// Which balls a diagnosis blames.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind", content = "balls")]
pub enum Culprit {
    /// These balls cannot be served by any quad, each on its own.
    Alone(Vec<usize>),
    /// Every ball can be served alone, but not all together; leaving out
    /// any one of these lets the others be served.
    Together(Vec<usize>),
    /// Every ball can be served alone, and leaving out any single ball
    /// does not help.
    All,
}

/// Why [`crate::propose`] found no graph or MILP candidate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Diagnosis {
    /// Which balls are to blame.
    pub culprit: Culprit,
    /// The limits whose relaxation, each on its own, lets the search serve
    /// the failing balls (empty: no single limit does).
    pub binding: Vec<Limit>,
    /// Whether the clock cut a probe before it found a candidate: its
    /// answer is unknown, so it blamed no ball and named no limit.
    pub cut_by_time: bool,
}

impl fmt::Display for Diagnosis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let list = |b: &[usize]| {
            b.iter()
                .map(|b| format!("ball {b}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        match &self.culprit {
            Culprit::Alone(b) => write!(f, "no quad can serve {} even alone", list(b))?,
            Culprit::Together(b) => write!(
                f,
                "every ball can be served alone, but not all together: leaving out any one of {} lets the others be served",
                list(b)
            )?,
            Culprit::All => write!(
                f,
                "every ball can be served alone, but no ball left out lets the others be served"
            )?,
        }
        if self.binding.is_empty() {
            write!(f, "; no single limit relaxed on its own helps")?;
        } else {
            let limits: Vec<&str> = self.binding.iter().map(|l| l.describe()).collect();
            write!(f, "; the binding limit: {}", limits.join("; or "))?;
        }
        if self.cut_by_time {
            write!(f, " (some probes ran out of time)")?;
        }
        Ok(())
    }
}

/// The task with only the balls in `keep` (in their order).
fn only_balls(task: &Task, keep: &[usize]) -> Task {
    let mut t = task.clone();
    t.model.balls = keep.iter().map(|&b| task.model.balls[b]).collect();
    t.start.balls = keep.iter().map(|&b| task.start.balls[b]).collect();
    t.ball_goals = keep.iter().map(|&b| task.ball_goals[b].clone()).collect();
    t
}

/// Whether the graph search finds a candidate within `limit` seconds:
/// `None` when the clock cut it before it found one (unknown).
fn found(task: &Task, set: &SequencerSettings, limit: f64) -> Result<Option<bool>, SequencerError> {
    let mut set = set.clone();
    set.candidates = 1;
    set.time_limit = limit;
    let watch = Watch::new(limit);
    let found = !search_refining(task, &set, &watch, &mut Proposals::default(), true)?.is_empty();
    Ok((found || !watch.cut()).then_some(found))
}

/// Why the search finds nothing for `task`: the balls to blame and the
/// binding limits (see the module docs). Each probe is bounded by the
/// search's work limits like [`crate::propose`]; as a safety net, the
/// probes together end by `settings.time_limit`, each by a quarter of it.
/// A probe the clock cut before it found a candidate counts as unknown:
/// it blames no ball and names no limit, and `cut_by_time` says so.
///
/// # Errors
/// As [`crate::propose`].
pub fn diagnose(task: &Task, settings: &SequencerSettings) -> Result<Diagnosis, SequencerError> {
    settings.validate()?;
    let nb = task.model.balls.len();
    let total = Watch::new(settings.time_limit);
    let mut cut = false;
    let mut probe = |t: &Task, s: &SequencerSettings| -> Result<Option<bool>, SequencerError> {
        let limit = total.left().min(settings.time_limit / 4.0);
        let ok = if limit > 0.05 {
            found(t, s, limit)?
        } else {
            None
        };
        cut |= ok.is_none();
        Ok(ok)
    };
    let mut alone = Vec::new();
    for b in 0..nb {
        if probe(&only_balls(task, &[b]), settings)? == Some(false) {
            alone.push(b);
        }
    }
    let (culprit, failing) = if alone.is_empty() {
        let mut together = Vec::new();
        for b in 0..nb {
            let rest: Vec<usize> = (0..nb).filter(|&k| k != b).collect();
            if nb > 1 && probe(&only_balls(task, &rest), settings)? == Some(true) {
                together.push(b);
            }
        }
        if together.is_empty() {
            (Culprit::All, task.clone())
        } else {
            (Culprit::Together(together), task.clone())
        }
    } else {
        let first = only_balls(task, &alone[..1]);
        (Culprit::Alone(alone), first)
    };
    let mut binding = Vec::new();
    for l in Limit::ALL {
        let (t, s) = l.relax(&failing, settings);
        if probe(&t, &s)? == Some(true) {
            binding.push(l);
        }
    }
    Ok(Diagnosis {
        culprit,
        binding,
        cut_by_time: cut,
    })
}
