//! Sequencer time against quads, balls and impact budget (graph search),
//! the MILP on small tasks, the brute-force enumeration where it finishes,
//! and the whole of `propose_all` on the tests' 1×1×8, 2×2×8 and 3×3×12
//! tasks (the target: 3 quads × 3 balls × 12 impacts, top 5, in
//! ≤ 2 s).
#![allow(missing_docs)]

#[path = "../tests/common/mod.rs"]
mod common;

use criterion::{criterion_group, criterion_main, Criterion};
use sequencer::bench::transport_task;
use sequencer::{
    choice_cost, grid, is_valid, propose_all, Choice, GraphSearch, Milp, SequencerSettings,
    SlotImpact,
};

fn settings(imp: usize) -> SequencerSettings {
    SequencerSettings {
        max_impacts: imp,
        max_impacts_per_ball: imp,
        ..Default::default()
    }
}

fn graph(c: &mut Criterion) {
    let mut g = c.benchmark_group("graph");
    g.sample_size(10);
    for (nq, nb, imp) in [
        (1, 1, 4),
        (1, 1, 8),
        (2, 2, 8),
        (2, 3, 8),
        (3, 3, 6),
        (3, 3, 12),
    ] {
        let task = transport_task(nq, nb, 4.0);
        let set = settings(imp);
        g.bench_function(format!("{nq}x{nb}x{imp}"), |b| {
            b.iter(|| GraphSearch.run(&task, &set))
        });
    }
    g.finish();
}

fn milp(c: &mut Criterion) {
    let mut g = c.benchmark_group("milp");
    g.sample_size(10);
    for (nq, nb, imp) in [(1, 1, 4), (2, 1, 4)] {
        let task = transport_task(nq, nb, 2.1);
        let set = SequencerSettings {
            slot: 0.3,
            max_slots: 8,
            candidates: 3,
            time_limit: 30.0,
            ..settings(imp)
        };
        g.bench_function(format!("{nq}x{nb}x{imp}-coarse"), |b| {
            b.iter(|| Milp.run(&task, &set, &[]))
        });
    }
    g.finish();
}

/// The brute force of the oracle test: every valid choice's LP.
fn brute_force(task: &task::Task, set: &SequencerSettings) -> usize {
    let Ok(Some(gr)) = grid(task, set) else {
        return 0;
    };
    let nq = task.model.quads.len();
    let mut feasible = 0;
    for end in gr.end_min..=gr.end_max {
        let mut stack: Vec<(usize, Vec<SlotImpact>)> = vec![(1, Vec::new())];
        while let Some((s, imps)) = stack.pop() {
            if s >= end {
                let c = Choice { impacts: imps, end }.normalized();
                if choice_cost(task, set, &c).ok().flatten().is_some() {
                    feasible += 1;
                }
                continue;
            }
            stack.push((s + 1, imps.clone()));
            for q in 0..nq {
                let mut v = imps.clone();
                v.push(SlotImpact {
                    slot: s,
                    quad: q,
                    ball: 0,
                });
                let c = Choice {
                    impacts: v.clone(),
                    end,
                }
                .normalized();
                if is_valid(task, set, &c).unwrap_or(false) {
                    stack.push((s + 1, v));
                }
            }
        }
    }
    feasible
}

fn brute(c: &mut Criterion) {
    let mut g = c.benchmark_group("brute-force");
    g.sample_size(10);
    for (nq, imp) in [(1, 4), (2, 4)] {
        let task = transport_task(nq, 1, 2.1);
        let set = SequencerSettings {
            slot: 0.3,
            max_slots: 8,
            keep_apart: false,
            ..settings(imp)
        };
        g.bench_function(format!("{nq}x1x{imp}-coarse"), |b| {
            b.iter(|| brute_force(&task, &set))
        });
    }
    g.finish();
}

/// The whole sequencer (graph search, MILP where it runs, round robin) on
/// the tests' tasks.
fn propose(c: &mut Criterion) {
    let mut g = c.benchmark_group("propose_all");
    g.sample_size(10);
    for (name, task, imp) in [
        ("1x1x8", common::single_ball(), 8),
        ("2x2x8", common::two_by_two(), 8),
        ("3x3x12", common::rotation(), 12),
    ] {
        let set = settings(imp);
        g.bench_function(name, |b| b.iter(|| propose_all(&task, &set)));
    }
    g.finish();
}

criterion_group!(benches, graph, milp, brute, propose);
criterion_main!(benches);
