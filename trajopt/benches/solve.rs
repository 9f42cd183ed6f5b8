//! Cold solves of the seed paper's tasks (criterion). `volley bench` prints
//! the same figures with iterations and the growth with N and balls.

use criterion::{criterion_group, criterion_main, Criterion};
use trajopt::bench::{solve_batch, Job};
use trajopt::{optimize, CollocationSettings, IpoptSettings};

#[path = "../tests/common.rs"]
mod common;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("cold_solve");
    group.sample_size(10);
    for (name, (task, impacts)) in [
        ("paper-single-ball", common::single_ball(0.05)),
        ("paper-two-by-two", common::two_by_two(0.05)),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let out = optimize(
                    &task,
                    &impacts,
                    &CollocationSettings::default(),
                    &IpoptSettings::default(),
                    None,
                )
                .expect("runs");
                assert!(out.solved());
            })
        });
    }
    group.finish();
    // K = 4 candidates (paper-two-by-two) on every core against one by one.
    let (task, impacts) = common::two_by_two(0.05);
    let jobs: Vec<Job> = (0..4)
        .map(|_| Job {
            task: task.clone(),
            impacts: impacts.clone(),
            settings: CollocationSettings::default(),
        })
        .collect();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut group = c.benchmark_group("four_candidates");
    group.sample_size(10);
    for (name, threads) in [("one_by_one", 1), ("all_cores", cores)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let (_, solved) = solve_batch(&jobs, &IpoptSettings::default(), threads);
                assert_eq!(solved, jobs.len());
            })
        });
    }
    group.finish();
}

/// The criterion group (private: it needs no documentation).
mod group {
    use super::*;
    criterion_group!(benches, bench);
}

criterion_main!(group::benches);
