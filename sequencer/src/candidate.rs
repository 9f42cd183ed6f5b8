//! Candidates: a sequence on the NLP's knot grid, its source, its abstract
//! cost and the abstract solution as the NLP's initial guess; and the
//! slot→knot mapping.

use crate::model::{AbstractSolution, Ctx, Structure};
use crate::SequencerSettings;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use task::{ContactMode, Impact, ImpactGuess, SequenceGuess};

/// Where a candidate came from (the workspace's one source type; the
/// sequencer's candidates are never [`Source::Fixed`]).
pub use task::Source;

/// A proposed impact sequence: what the sequencer hands the NLP. The
/// impacts on the NLP's knot grid, where they came from ([`Source`]), their
/// cost in the abstract model (the ranking), and the abstract solution as
/// the NLP's initial guess. It is not yet a plan: the `volley` pipeline
/// turns it into a `Proposal` (as it does a scenario's fixed `[sequence]`)
/// and plans it with the NLP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Candidate {
    /// The impacts on the NLP's N-knot grid, sorted by knot (then quad,
    /// ball); `offset` is left `None` (the plan's contact mode decides;
    /// the guess carries the model's offset).
    pub sequence: Vec<Impact>,
    /// Where it came from.
    pub source: Source,
    /// Its cost in the abstract model (lower is better; finite).
    pub abstract_cost: f64,
    /// The abstract solution, for the NLP's initial guess: one entry per
    /// impact of `sequence`, in its order.
    pub guess: SequenceGuess,
}

impl Candidate {
    /// For each ball, the quads that serve it in time order: what makes two
    /// candidates structurally distinct.
    pub fn structure(&self, balls: usize) -> Structure {
        let mut s = vec![Vec::new(); balls];
        let mut order: Vec<(usize, usize, usize)> = self
            .sequence
            .iter()
            .map(|m| (m.knot, m.quad, m.ball))
            .collect();
        order.sort_unstable();
        for (_, q, b) in order {
            if let Some(l) = s.get_mut(b) {
                l.push(q);
            }
        }
        Structure(s)
    }
}

/// The slot→knot mapping. `times` are the distinct impact times, sorted,
/// in `(0, final_time)`. The N knot intervals are shared out among the
/// segments between consecutive times (and 0, T) in proportion to their
/// durations (largest remainders), then moved so that every segment has
/// at least `knots_per_segment_min` intervals and its step
/// `duration / intervals` lies in `[h_min, h_max]`. Returns the knot index
/// of each time, or `None` when no such split exists.
pub fn knots_for_times(
    times: &[f64],
    final_time: f64,
    set: &SequencerSettings,
) -> Option<Vec<usize>> {
    let n = set.knots;
    if !(final_time.is_finite() && final_time > 0.0) {
        return None;
    }
    let mut bounds = Vec::with_capacity(times.len() + 2);
    bounds.push(0.0);
    for &t in times {
        let prev = bounds.last().copied().unwrap_or(0.0);
        if !(t > prev && t < final_time) {
            return None;
        }
        bounds.push(t);
    }
    bounds.push(final_time);
    let d: Vec<f64> = bounds.windows(2).map(|w| w[1] - w[0]).collect();
    let m = d.len();
    let lo: Vec<usize> = d
        .iter()
        .map(|&dj| {
            ((dj / set.h_max - 1e-9).ceil() as usize)
                .max(set.knots_per_segment_min)
                .max(1)
        })
        .collect();
    let hi: Vec<usize> = d
        .iter()
        .map(|&dj| (dj / set.h_min + 1e-9).floor() as usize)
        .collect();
    if lo.iter().zip(&hi).any(|(l, h)| l > h)
        || lo.iter().sum::<usize>() > n
        || hi.iter().sum::<usize>() < n
    {
        return None;
    }
    // Proportional share with largest remainders.
    let ideal: Vec<f64> = d.iter().map(|dj| dj / final_time * n as f64).collect();
    let mut k: Vec<usize> = ideal.iter().map(|x| x.floor() as usize).collect();
    let mut rest = n.saturating_sub(k.iter().sum());
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| (ideal[b] - ideal[b].floor()).total_cmp(&(ideal[a] - ideal[a].floor())));
    for &j in order.iter().cycle().take(m * 2) {
        if rest == 0 {
            break;
        }
        k[j] += 1;
        rest -= 1;
    }
    for j in 0..m {
        k[j] = k[j].clamp(lo[j], hi[j]);
    }
    // Move intervals until they sum to N (bounded: each pass moves one).
    for _ in 0..(4 * n + 4 * m) {
        let total: usize = k.iter().sum();
        if total == n {
            break;
        }
        if total < n {
            // Add where the step is longest.
            let j = (0..m)
                .filter(|&j| k[j] < hi[j])
                .max_by(|&a, &b| (d[a] / k[a] as f64).total_cmp(&(d[b] / k[b] as f64)))?;
            k[j] += 1;
        } else {
            let j = (0..m)
                .filter(|&j| k[j] > lo[j])
                .min_by(|&a, &b| (d[a] / k[a] as f64).total_cmp(&(d[b] / k[b] as f64)))?;
            k[j] -= 1;
        }
    }
    if k.iter().sum::<usize>() != n {
        return None;
    }
    let mut out = Vec::with_capacity(times.len());
    let mut acc = 0;
    for kj in k.iter().take(times.len()) {
        acc += kj;
        out.push(acc);
    }
    Some(out)
}

/// The distinct times of sorted `ts`.
fn distinct(ts: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = Vec::with_capacity(ts.len());
    for &t in ts {
        if v.last().is_none_or(|&l| t - l > 1e-9) {
            v.push(t);
        }
    }
    v
}

/// Places the impacts `(time, quad, ball, guess)` on the knot grid.
pub(crate) fn place(
    mut items: Vec<(f64, usize, usize, ImpactGuess)>,
    final_time: f64,
    source: Source,
    cost: f64,
    set: &SequencerSettings,
) -> Option<Candidate> {
    items.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let ts: Vec<f64> = items.iter().map(|i| i.0).collect();
    let dts = distinct(&ts);
    let knots = knots_for_times(&dts, final_time, set)?;
    let mut sequence = Vec::with_capacity(items.len());
    let mut impacts = Vec::with_capacity(items.len());
    for (t, q, b, g) in items {
        let j = dts.iter().position(|&x| (x - t).abs() <= 1e-9)?;
        sequence.push(Impact::new(q, b, knots[j]));
        impacts.push(g);
    }
    let all_finite = impacts.iter().all(|g| {
        g.t.is_finite()
            && g.quad_position.iter().all(|v| v.is_finite())
            && g.quad_velocity.iter().all(|v| v.is_finite())
            && g.pitch.is_finite()
            && g.offset.is_finite()
            && g.ball_position.iter().all(|v| v.is_finite())
            && g.ball_velocity_after.iter().all(|v| v.is_finite())
    });
    if !all_finite || !cost.is_finite() {
        return None;
    }
    Some(Candidate {
        sequence,
        source,
        abstract_cost: cost,
        guess: SequenceGuess {
            final_time,
            impacts,
        },
    })
}

/// The candidate of an abstract solution.
pub(crate) fn from_solution(
    ctx: &Ctx,
    sol: &AbstractSolution,
    source: Source,
) -> Option<Candidate> {
    let mut items = Vec::with_capacity(sol.impacts.len());
    for m in &sol.impacts {
        let (q, b, s) = (m.at.quad, m.at.ball, m.at.slot);
        let qs = sol.quads[q][s];
        let bs = sol.balls[b][s];
        let pitch_max = ctx.quads[q].tan_cone.atan();
        let pitch = if m.dv[1] > 1e-12 {
            (-m.dv[0]).atan2(m.dv[1]).clamp(-pitch_max, pitch_max)
        } else {
            0.0
        };
        let offset = match ctx.set.contact {
            ContactMode::Center => 0.0,
            ContactMode::Free => (bs[0] - qs[0]).clamp(-ctx.offset_max, ctx.offset_max),
        };
        items.push((
            ctx.t(s),
            q,
            b,
            ImpactGuess {
                t: ctx.t(s),
                quad_position: Vector2::new(qs[0], qs[1]),
                quad_velocity: Vector2::new(qs[2], qs[3]),
                pitch,
                offset,
                ball_position: Vector2::new(bs[0], bs[1]),
                ball_velocity_after: Vector2::new(bs[2] + m.dv[0], bs[3] + m.dv[1]),
            },
        ));
    }
    place(items, ctx.t(sol.choice.end), source, sol.cost, &ctx.set)
}
