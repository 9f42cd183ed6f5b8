//! Simulator throughput: 3 quads and 3 balls for 10 s of simulated time at
//! 200 Hz control, balls bouncing on quads held up by a PD controller.
//! Real-time factor = 10 s / wall time of one run.
//!
//! Two ways to run it repeatedly: `restarted` runs one simulator again and
//! again ([`Simulator::restart`], the log's memory kept), `fresh` builds a
//! new simulator for every run. They do the same simulation; `fresh` also
//! pays for allocating the log (about 0.6 MB) anew, which on glibc includes
//! the page faults of memory that the allocator handed back to the OS when
//! the previous log was freed.

use criterion::{criterion_group, Criterion};
use sim::bench::{median_run_time, Hold, Repeat};
use sim::hybrid::{SimStatus, Simulator};
use sim::{Model, SceneState};

/// The bench scene: every ball starts above its quad's centre.
fn scene() -> (Model, SceneState) {
    sim::bench::scene([0.0; 3])
}

fn simulator<'m>(model: &'m Model, start: &SceneState) -> Simulator<'m> {
    sim::bench::simulator(model, start).expect("valid")
}

/// One run of `sim` from `start` to 10 s; returns its number of events.
fn run(sim: &mut Simulator, model: &Model, start: &SceneState) -> usize {
    let (status, events) = sim::bench::run(sim, model, start).expect("valid");
    assert_eq!(
        status,
        SimStatus::ReachedEnd,
        "the bench scene must run to the end"
    );
    events
}

/// One run with a new simulator.
fn run_fresh(model: &Model, start: &SceneState) -> usize {
    run(&mut simulator(model, start), model, start)
}

fn bench(c: &mut Criterion) {
    let (model, start) = scene();
    let mut sim = simulator(&model, &start);
    let events = run(&mut sim, &model, &start);
    assert!(events >= 20, "the bench scene must have impacts ({events})");
    for (how, repeat) in [("restarted", Repeat::Restarted), ("fresh", Repeat::Fresh)] {
        let (wall, _) = median_run_time(&model, &start, 200, repeat).expect("valid");
        println!(
            "3 quads + 3 balls, 10 s at 200 Hz, {how}: {events} events, median {:.3} ms per run, real-time factor {:.0}x",
            wall * 1e3,
            10.0 / wall
        );
    }
    c.bench_function("sim_3x3_10s_200hz", |b| {
        b.iter(|| run(&mut sim, &model, &start))
    });
    c.bench_function("sim_3x3_10s_200hz_fresh", |b| {
        b.iter(|| run_fresh(&model, &start))
    });
}

/// `SIM_BENCH_EVENTS=1`: prints the bench scene's events (time, kind,
/// bodies, distance, post-impact states) and final state, for before/after
/// comparisons of the simulator.
fn print_events(model: &Model, start: &SceneState) {
    let mut sim = simulator(model, start);
    let mut ctl = Hold::new(model, start);
    sim.advance_to(10.0, &mut ctl);
    for e in &sim.log().events {
        println!(
            "{:.17e} {} {:?} {:.17e} {:?}",
            e.t,
            e.kind.as_str(),
            e.bodies,
            e.distance,
            e.post
        );
    }
    let last = sim.state();
    println!("final {:?} {:?}", last.quads, last.balls);
}

/// The criterion group (private: it needs no documentation).
mod group {
    use super::*;
    criterion_group!(benches, bench);
}

/// `SIM_BENCH_RUNS=n`: run the scene `n` times and exit, without criterion
/// (for instruction counts under `valgrind --tool=callgrind`), with one
/// simulator restarted, or a new one each time with `SIM_BENCH_FRESH=1`.
fn main() {
    if let Some(n) = std::env::var("SIM_BENCH_RUNS")
        .ok()
        .and_then(|v| v.parse::<usize>().ok())
    {
        let (model, start) = scene();
        let fresh = std::env::var_os("SIM_BENCH_FRESH").is_some();
        let mut sim = simulator(&model, &start);
        let mut events = 0;
        for _ in 0..n {
            events = if fresh {
                run_fresh(&model, &start)
            } else {
                run(&mut sim, &model, &start)
            };
            std::hint::black_box(events);
        }
        println!("{n} runs, {events} events each");
        return;
    }
    if std::env::var_os("SIM_BENCH_EVENTS").is_some() {
        let (model, start) = scene();
        print_events(&model, &start);
        return;
    }
    group::benches();
    Criterion::default().configure_from_args().final_summary();
}
