//! Cold solves of the seed paper's tasks (criterion). `volley bench` prints
//! the same figures with iterations and the growth with N and balls.

use criterion::{criterion_group, criterion_main, Criterion};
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
                    &CollocationSettings {
                        contact: trajopt::ContactMode::Center,
                        ..CollocationSettings::default()
                    },
                    &IpoptSettings::default(),
                    None,
                )
                .expect("runs");
                assert!(out.solved());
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
