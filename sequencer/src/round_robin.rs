//! The seed-style round-robin baseline (issue 13, item 8).

use crate::candidate::{place, Candidate, Source};
use crate::eval::evaluate;
use crate::model::{Choice, Ctx, SlotImpact};
use crate::watch::Watch;
use crate::{SequencerError, SequencerSettings};
use nalgebra::Vector2;
use sim::dynamics::ball_time_to_height;
use sim::geometry::{contact_gap, contact_height};
use task::{ImpactGuess, Task};

/// Time between a ball's impacts after its first, s.
pub const ROUND_ROBIN_PERIOD: f64 = 0.6;
/// No impact later than this before `duration_max`, s.
pub const ROUND_ROBIN_TAIL: f64 = 0.3;
/// The abstract cost reported for a round-robin sequence that the abstract
/// model finds infeasible (finite, above any feasible cost).
pub const ROUND_ROBIN_INFEASIBLE_COST: f64 = 1e6;

/// The servers of ball `j`: quad `i` serves ball `i mod n_b` when
/// `n_q ≥ n_b`; otherwise ball `j` is served by quad `j mod n_q`.
pub fn round_robin_servers(nq: usize, nb: usize, j: usize) -> Vec<usize> {
    if nq >= nb {
        (0..nq).filter(|i| i % nb == j).collect()
    } else {
        vec![j % nq]
    }
}

/// The round-robin baseline, the rule a person following the seed paper
/// would use:
///
/// * **Who**: [`round_robin_servers`]; a ball with several servers cycles
///   through them.
/// * **When**: a ball's first impact at its free-fall time to its (first)
///   server's contact height (the server's start height plus its
///   half-height and the ball's radius); then one every
///   [`ROUND_ROBIN_PERIOD`] until [`ROUND_ROBIN_TAIL`] before
///   `duration_max`; at most `max_impacts` in all (the earliest kept).
/// * The final time is `duration_max` (at most `knots · h_max`); times map
///   to knots by [`crate::knots_for_times`]. Where the rule puts one quad
///   on two balls at one knot, the later ball's impact moves to the next
///   free knot (the NLP needs one ball per quad and knot).
///
/// Its `abstract_cost` is the abstract model's cost of the same impacts
/// (times moved to the nearest slots) where that is feasible, else
/// [`ROUND_ROBIN_INFEASIBLE_COST`]. Its guess keeps the rule's own times:
/// the ball flies exactly ballistic from its start to each impact, at the
/// server's contact height and at x spaced evenly towards the goal, and on
/// to its goal at the final time. `None` when the rule gives no impact
/// that fits the knot grid. The LP of its cost runs under the safety net
/// `time_limit` (cut by it, the cost is [`ROUND_ROBIN_INFEASIBLE_COST`]).
pub fn round_robin(
    task: &Task,
    settings: &SequencerSettings,
) -> Result<Option<Candidate>, SequencerError> {
    round_robin_in(task, settings, &Watch::new(settings.time_limit))
}

/// The rule's impacts `(time, quad, ball)`, sorted by time, the earliest
/// `max_impacts` (see [`round_robin`]).
fn rule_impacts(task: &Task, settings: &SequencerSettings, t_end: f64) -> Vec<(f64, usize, usize)> {
    let model = &task.model;
    let (nq, nb) = (model.quads.len(), model.balls.len());
    let last = task.duration_max - ROUND_ROBIN_TAIL;
    let mut imps: Vec<(f64, usize, usize)> = Vec::new();
    for j in 0..nb {
        let servers = round_robin_servers(nq, nb, j);
        let Some(&q0) = servers.first() else { continue };
        let b = task.start.balls[j];
        let y = contact_height(&model.quads[q0], task.start.quads[q0][1], &model.balls[j]);
        let Some(t1) = ball_time_to_height(&model.world, &b, y) else {
            continue;
        };
        let mut k = 0usize;
        let mut t = t1;
        while t <= last + 1e-9 && t < t_end && k < 1000 {
            if t > 0.0 {
                imps.push((t, servers[k % servers.len()], j));
            }
            k += 1;
            t = t1 + k as f64 * ROUND_ROBIN_PERIOD;
        }
    }
    imps.sort_by(|a, b| a.0.total_cmp(&b.0));
    imps.truncate(settings.max_impacts);
    imps
}

/// [`round_robin`] under the safety net `watch`, which records a cut.
pub(crate) fn round_robin_in(
    task: &Task,
    settings: &SequencerSettings,
    watch: &Watch,
) -> Result<Option<Candidate>, SequencerError> {
    let ctx = Ctx::new(task, settings)?;
    let model = &task.model;
    let nb = model.balls.len();
    let g = model.world.gravity;
    let t_end = task
        .duration_max
        .min(settings.knots as f64 * settings.h_max);
    let imps = rule_impacts(task, settings, t_end);
    if imps.is_empty() {
        return Ok(None);
    }

    // The abstract model's cost of the same impacts on its grid, where feasible.
    let mut cost = ROUND_ROBIN_INFEASIBLE_COST;
    if let Some(ctx) = ctx.as_ref() {
        let impacts: Vec<SlotImpact> = imps
            .iter()
            .map(|&(t, q, b)| SlotImpact {
                slot: ctx.slot_of(t),
                quad: q,
                ball: b,
            })
            .collect();
        let ch = Choice {
            impacts,
            end: ctx.slot_of(t_end),
        }
        .normalized();
        if let Some(sol) = evaluate(ctx, &ch, watch, true) {
            cost = sol.cost;
        }
    }

    // Ballistic guess at the rule's own times.
    let mut items = Vec::with_capacity(imps.len());
    for j in 0..nb {
        let mine: Vec<(f64, usize)> = imps
            .iter()
            .filter(|i| i.2 == j)
            .map(|i| (i.0, i.1))
            .collect();
        if mine.is_empty() {
            continue;
        }
        let b = task.start.balls[j];
        let goal = task.ball_goals[j].position;
        let pos: Vec<Vector2<f64>> = mine
            .iter()
            .enumerate()
            .map(|(k, &(t, q))| {
                let y = contact_height(&model.quads[q], task.start.quads[q][1], &model.balls[j]);
                let x = if k == 0 {
                    b[0] + b[2] * t
                } else {
                    let x1 = b[0] + b[2] * mine[0].0;
                    x1 + (goal[0] - x1) * k as f64 / mine.len() as f64
                };
                if k == 0 {
                    Vector2::new(x, b[1] + b[3] * t - 0.5 * g * t * t)
                } else {
                    Vector2::new(x, y)
                }
            })
            .collect();
        let mut v_in = Vector2::new(b[2], b[3] - g * mine[0].0);
        for (k, &(t, q)) in mine.iter().enumerate() {
            let (t2, p2) = match mine.get(k + 1) {
                Some(&(t2, _)) => (t2, pos[k + 1]),
                None => (t_end, goal),
            };
            let tau = (t2 - t).max(1e-6);
            let v_after = Vector2::new(
                (p2[0] - pos[k][0]) / tau,
                (p2[1] - pos[k][1]) / tau + 0.5 * g * tau,
            );
            let dv = v_after - v_in;
            let pm = model.quads[q].pitch_max;
            let pitch = if dv[1] > 1e-9 {
                (-dv[0]).atan2(dv[1]).clamp(-pm, pm)
            } else {
                0.0
            };
            let hr = contact_gap(&model.quads[q], &model.balls[j]);
            items.push((
                t,
                q,
                j,
                ImpactGuess {
                    t,
                    quad_position: Vector2::new(pos[k][0], pos[k][1] - hr),
                    quad_velocity: Vector2::zeros(),
                    pitch,
                    offset: 0.0,
                    ball_position: pos[k],
                    ball_velocity_after: v_after,
                },
            ));
            v_in = Vector2::new(v_after[0], v_after[1] - g * tau);
        }
    }
    let mut c = match place(items.clone(), t_end, Source::RoundRobin, cost, settings) {
        Some(c) => c,
        None => return Ok(None),
    };
    // One ball per quad and knot.
    let n = settings.knots;
    for i in 0..c.sequence.len() {
        for _ in 0..n {
            let clash = c.sequence[..i]
                .iter()
                .any(|m| m.quad == c.sequence[i].quad && m.knot == c.sequence[i].knot);
            if !clash || c.sequence[i].knot + 1 >= n {
                break;
            }
            c.sequence[i].knot += 1;
        }
    }
    Ok(Some(c))
}
