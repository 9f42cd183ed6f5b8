//! Plain timings (printed, not asserted: the machine is shared): the
//! issue's target is 3 quads × 3 balls × 12 impacts, top 5, in ≤ 2 s.

mod common;

use sequencer::{propose_all, GraphSearch, Milp, SequencerSettings};
use std::time::Instant;

#[test]
fn print_sequencer_timings() {
    for (name, task, imp) in [
        ("1x1x8", common::single_ball(), 8),
        ("2x2x8", common::two_by_two(), 8),
        ("3x3x12", common::rotation(), 12),
    ] {
        let set = SequencerSettings {
            max_impacts: imp,
            max_impacts_per_ball: imp,
            ..Default::default()
        };
        let t = Instant::now();
        let (g, r) = GraphSearch.run(&task, &set).expect("runs");
        let tg = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let (m, mr) = Milp.run(&task, &set, &g).expect("runs");
        let tm = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let all = propose_all(&task, &set).expect("runs");
        let ta = t.elapsed().as_secs_f64();
        println!(
            "{name}: graph {tg:.3} s ({} cands, best {:.3}, {} LPs, {} feasible); milp {tm:.3} s ({} cands, best {:.3}, {} binaries, gaps {:?}); propose_all {ta:.3} s ({} cands)",
            g.len(),
            g.first().map_or(f64::NAN, |c| c.abstract_cost),
            r.evaluations,
            r.feasible,
            m.len(),
            m.first().map_or(f64::NAN, |c| c.abstract_cost),
            mr.binaries,
            mr.solves.iter().map(|s| (s.seconds * 1000.0).round() / 1000.0).zip(mr.solves.iter().map(|s| (s.gap() * 1000.0).round() / 10.0)).collect::<Vec<_>>(),
            all.len()
        );
    }
}
