//! Light benchmark rows for `volley bench`: sequencer time against quads,
//! balls and impact budget, on generated transport tasks.

use crate::{GraphSearch, Milp, SequencerSettings};
use nalgebra::{Vector2, Vector4, Vector6};
use sim::{BallParams, Model, QuadParams, SceneState, World};
use std::time::Instant;
use task::{BallGoal, Task};

/// A transport task: `nq` quads 1.5 m apart at y = 0.4, `nb` balls at
/// rest 0.6 m above quads (ball j above quad `j mod nq`), each carried to
/// the next quad's place (cyclically; for one quad, 3 m to the right).
pub fn transport_task(nq: usize, nb: usize, duration_max: f64) -> Task {
    let nq = nq.max(1);
    let x = |i: usize| -1.5 + 1.5 * i as f64;
    Task {
        model: Model {
            world: World::default(),
            quads: vec![QuadParams::default(); nq],
            balls: vec![BallParams::default(); nb],
        },
        start: SceneState {
            quads: (0..nq)
                .map(|i| Vector6::new(x(i), 0.4, 0.0, 0.0, 0.0, 0.0))
                .collect(),
            balls: (0..nb)
                .map(|j| {
                    Vector4::new(
                        x(j % nq) + 0.1 * (j / nq) as f64,
                        1.0 + 0.3 * (j / nq) as f64,
                        0.0,
                        0.0,
                    )
                })
                .collect(),
        },
        quad_goals: vec![None; nq],
        ball_goals: (0..nb)
            .map(|j| BallGoal {
                position: Vector2::new(if nq == 1 { 1.5 } else { x((j + 1) % nq) }, 1.0),
                tolerance: 0.05,
                velocity: None,
                velocity_tolerance: 0.5,
                apex: false,
            })
            .collect(),
        duration_min: 0.0,
        duration_max,
    }
}

/// Rows `(name, seconds, note)`: the graph search's time on 1×1×4, 2×2×8 and 3×3×12, and the MILP's on 1×1×4
/// (bounded by `milp_nodes` per solve) on `q×b×impacts` transport tasks.
/// Light: a few seconds in all.
pub fn rows() -> Vec<(String, f64, String)> {
    let mut out = Vec::new();
    for (nq, nb, imp) in [(1, 1, 4), (2, 2, 8), (3, 3, 12)] {
        let task = transport_task(nq, nb, 4.0);
        let set = SequencerSettings {
            max_impacts: imp,
            max_impacts_per_ball: imp,
            ..Default::default()
        };
        let t = Instant::now();
        let g = GraphSearch.run(&task, &set);
        let secs = t.elapsed().as_secs_f64();
        let note = match &g {
            Ok((c, r)) => format!(
                "{} candidates, best {:.3}, {} LPs",
                c.len(),
                c.first().map_or(f64::NAN, |c| c.abstract_cost),
                r.evaluations
            ),
            Err(e) => format!("error: {e}"),
        };
        out.push((format!("sequencer graph {nq}x{nb}x{imp}"), secs, note));
        if nq * nb == 1 {
            let warm = g.map(|x| x.0).unwrap_or_default();
            let t = Instant::now();
            let m = Milp.run(&task, &set, &warm);
            let secs = t.elapsed().as_secs_f64();
            let note = match &m {
                Ok((c, r)) => format!(
                    "{} candidates, best {:.3}, {} binaries, worst gap {:.1} %",
                    c.len(),
                    c.first().map_or(f64::NAN, |c| c.abstract_cost),
                    r.binaries,
                    100.0 * r.solves.iter().map(|s| s.gap()).fold(0.0, f64::max)
                ),
                Err(e) => format!("error: {e}"),
            };
            out.push((format!("sequencer milp {nq}x{nb}x{imp}"), secs, note));
        }
    }
    out
}
