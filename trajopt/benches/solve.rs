//! Cold solves of the seed paper's tasks (criterion), and the cost of the
//! clearance rows: the same tasks and a 3×3 rotation with `clearance` and
//! `quad_separation` at their defaults against both at 0. `volley bench`
//! prints the paper figures with iterations and the growth with N and balls;
//! `cargo test --release -p trajopt --test clearance cost_of_clearance --
//! --ignored --nocapture` prints the clearance figures with iterations,
//! solves and rows.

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
                    &common::settings(80, true),
                    &IpoptSettings::default(),
                    None,
                )
                .expect("runs");
                assert!(out.solved());
            })
        });
    }
    group.finish();
    let mut group = c.benchmark_group("clearance");
    group.sample_size(10);
    for (name, knots, (task, impacts)) in [
        ("paper-two-by-two", 80, common::two_by_two(0.05)),
        ("three-by-three", 80, common::three_by_three()),
        ("three-by-three-rotation", 40, common::rotation()),
    ] {
        for on in [false, true] {
            let label = format!("{name}/{}", if on { "on" } else { "off" });
            let s = common::settings(knots, on);
            group.bench_function(label, |b| {
                b.iter(|| {
                    let out = optimize(&task, &impacts, &s, &IpoptSettings::default(), None)
                        .expect("runs");
                    assert!(out.solved());
                })
            });
        }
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
