//! The round-robin rule, settings, serde names, the slot→knot mapping,
//! concurrency, and no panic on odd tasks.

mod common;

use proptest::prelude::*;
use sequencer::{
    knots_for_times, propose, propose_all, round_robin, round_robin_servers, Candidate,
    GraphSearch, Milp, Proposals, Sequencer, SequencerError, SequencerSettings, Source,
    ROUND_ROBIN_PERIOD,
};

#[test]
fn round_robin_servers_follow_the_rule() {
    // n_q ≥ n_b: quad i serves ball i mod n_b.
    assert_eq!(round_robin_servers(3, 2, 0), vec![0, 2]);
    assert_eq!(round_robin_servers(3, 2, 1), vec![1]);
    assert_eq!(round_robin_servers(2, 2, 1), vec![1]);
    // n_q < n_b: ball j served by quad j mod n_q.
    assert_eq!(round_robin_servers(2, 3, 2), vec![0]);
    assert_eq!(round_robin_servers(1, 2, 1), vec![0]);
}

#[test]
fn round_robin_timing_follows_the_rule() {
    let task = common::single_ball();
    let set = SequencerSettings::default();
    let c = round_robin(&task, &set).expect("runs").expect("a sequence");
    assert_eq!(c.source, Source::RoundRobin);
    // Free fall from 1.0 to the contact height 0.4 + 0.025 + 0.05.
    let t1 = (2.0 * (1.0 - 0.475) / 9.81f64).sqrt();
    let times: Vec<f64> = c.guess.impacts.iter().map(|g| g.t).collect();
    assert!(
        (times[0] - t1).abs() < 1e-9,
        "first impact {} vs {t1}",
        times[0]
    );
    for w in times.windows(2) {
        assert!((w[1] - w[0] - ROUND_ROBIN_PERIOD).abs() < 1e-9);
    }
    assert!(*times.last().expect("impacts") <= 4.0 - 0.3 + 1e-9);
    assert!(times.last().expect("impacts") + ROUND_ROBIN_PERIOD > 4.0 - 0.3);
    assert!(c.abstract_cost.is_finite());
    // The budget caps it.
    let few = SequencerSettings {
        max_impacts: 2,
        ..Default::default()
    };
    let c2 = round_robin(&task, &few).expect("runs").expect("a sequence");
    assert_eq!(c2.sequence.len(), 2);
}

#[test]
fn round_robin_cycles_servers() {
    // Three quads, two balls: ball 0 alternates quads 0 and 2.
    let task = common::task(
        &[(-1.5, 0.4), (0.0, 0.4), (1.5, 0.4)],
        &[[-1.5, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
        &[(0.0, 1.0), (1.5, 1.0)],
        0.05,
        4.0,
    );
    let c = round_robin(&task, &SequencerSettings::default())
        .expect("runs")
        .expect("a sequence");
    let ball0: Vec<usize> = c
        .sequence
        .iter()
        .filter(|m| m.ball == 0)
        .map(|m| m.quad)
        .collect();
    assert_eq!(&ball0[..4], &[0, 2, 0, 2]);
    assert!(c
        .sequence
        .iter()
        .filter(|m| m.ball == 1)
        .all(|m| m.quad == 1));
}

#[test]
fn settings_out_of_range_are_refused() {
    assert!(SequencerSettings::default().validate().is_ok());
    for bad in [
        SequencerSettings {
            candidates: 0,
            ..Default::default()
        },
        SequencerSettings {
            h_min: 0.1,
            h_max: 0.05,
            ..Default::default()
        },
        SequencerSettings {
            goal_margin: 1.0,
            ..Default::default()
        },
        SequencerSettings {
            time_limit: f64::NAN,
            ..Default::default()
        },
        SequencerSettings {
            cone_fraction: 0.0,
            ..Default::default()
        },
        SequencerSettings {
            slot: 0.001,
            ..Default::default()
        },
    ] {
        assert!(
            matches!(
                bad.validate(),
                Err(SequencerError::Invalid { .. } | SequencerError::Task(_))
            ),
            "{bad:?}"
        );
        assert!(propose_all(&common::single_ball(), &bad).is_err());
    }
}

#[test]
fn settings_and_sources_serialise() {
    let s = SequencerSettings::default();
    let j = serde_json::to_string(&s).expect("serialises");
    let back: SequencerSettings = serde_json::from_str(&j).expect("deserialises");
    assert_eq!(back, s);
    let partial: SequencerSettings =
        serde_json::from_str(r#"{"candidates": 3}"#).expect("defaults");
    assert_eq!(partial.candidates, 3);
    assert!(serde_json::from_str::<SequencerSettings>(r#"{"nope": 1}"#).is_err());
    for (src, name) in [
        (Source::Milp, "milp"),
        (Source::Graph, "graph"),
        (Source::RoundRobin, "round-robin"),
    ] {
        assert_eq!(
            serde_json::to_string(&src).expect("ok"),
            format!("\"{name}\"")
        );
        assert_eq!(src.name(), name);
    }
    let c = round_robin(&common::single_ball(), &s)
        .expect("runs")
        .expect("a sequence");
    let j = serde_json::to_string(&c).expect("ok");
    let back: Candidate = serde_json::from_str(&j).expect("ok");
    assert_eq!(back.sequence, c.sequence);
    assert_eq!(back.source, c.source);
    assert!(j.contains("\"source\":\"round-robin\""));
}

#[test]
fn knots_share_the_grid_in_proportion() {
    let set = SequencerSettings::default();
    // Seed paper: impacts at 1.0, 2.25, 3.5 s of 4 s on 80 knots: 20, 45, 70.
    assert_eq!(
        knots_for_times(&[1.0, 2.25, 3.5], 4.0, &set),
        Some(vec![20, 45, 70])
    );
    // Steps stay within bounds; too many segments for N fail.
    let k = knots_for_times(&[0.3, 0.6, 0.9], 1.2, &set).expect("fits");
    assert!(k
        .windows(2)
        .all(|w| w[1] >= w[0] + set.knots_per_segment_min));
    let many: Vec<f64> = (1..40).map(|i| i as f64 * 0.1).collect();
    assert_eq!(knots_for_times(&many, 4.0, &set), None);
    assert_eq!(knots_for_times(&[2.0, 1.0], 4.0, &set), None);
    assert_eq!(
        knots_for_times(&[], 10.0, &set),
        None,
        "10 s does not fit 80 steps of 0.08 s"
    );
}

#[test]
fn concurrent_sequencing_is_safe() {
    // CBC sits behind coin_cbc's global lock (singlethread-cbc): several
    // scenarios sequenced at once from rayon workers give the same answers
    // as one at a time. The searches are bounded by work, not by the wall
    // clock, so waiting for the lock changes nothing (it used to: a graph
    // search beside others returned 4 impacts instead of 2).
    use rayon::prelude::*;
    // A safety net far beyond the work: CBC's global lock makes a search
    // wait for every other test's solves in this process.
    let set = SequencerSettings {
        candidates: 2,
        time_limit: 600.0,
        ..Default::default()
    };
    let tasks = vec![
        common::single_ball(),
        common::two_by_two(),
        common::single_ball(),
        common::two_by_two(),
    ];
    let graph = |t: &task::Task| {
        let (c, r) = GraphSearch.run(t, &set).expect("runs");
        assert!(!r.cut_by_time, "the safety net cut a graph search: {r:?}");
        c
    };
    let alone: Vec<Vec<Candidate>> = tasks.iter().map(graph).collect();
    let together: Vec<Vec<Candidate>> = tasks.par_iter().map(graph).collect();
    assert_eq!(alone, together);
    assert!(alone.iter().all(|c| !c.is_empty()));
    // The MILP (the 1×1 task; the 2×2's model is beyond milp_max_binaries).
    let milp = |t: &task::Task| {
        let (c, r) = Milp.run(t, &set, &[]).expect("runs");
        assert!(!r.cut_by_time, "the safety net cut a MILP: {r:?}");
        c
    };
    let one = vec![common::single_ball(); 3];
    let alone: Vec<Vec<Candidate>> = one.iter().map(milp).collect();
    let together: Vec<Vec<Candidate>> = one.par_iter().map(milp).collect();
    assert_eq!(alone, together);
    assert!(alone.iter().all(|c| !c.is_empty()));
}

#[test]
fn busy_threads_beside_the_sequencer_change_no_candidate() {
    // Issue 22 item 5: the same task sequenced on an idle machine and
    // beside two spinning threads gives identical candidates (the graph
    // search, the MILP warm-started from it, the round-robin baseline),
    // and the wall clock cuts neither run.
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let set = SequencerSettings {
        candidates: 3,
        time_limit: 600.0,
        ..Default::default()
    };
    let tasks = [common::single_ball(), common::two_by_two()];
    let run = || -> Vec<Proposals> {
        tasks
            .iter()
            .map(|t| propose(t, &set).expect("runs"))
            .collect()
    };
    let idle = run();
    let stop = Arc::new(AtomicBool::new(false));
    let spinners: Vec<_> = (0..2)
        .map(|_| {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
                x
            })
        })
        .collect();
    let busy = run();
    stop.store(true, Ordering::Relaxed);
    for s in spinners {
        s.join().expect("a spinner");
    }
    for (i, b) in idle.iter().zip(&busy) {
        assert!(!i.cut_by_time && !b.cut_by_time, "the safety net cut a run");
        assert!(i.candidates.len() >= 2, "{:?}", i.candidates);
        assert_eq!(i.candidates, b.candidates);
        assert_eq!(i.graph.expansions, b.graph.expansions);
        assert_eq!(i.graph.evaluations, b.graph.evaluations);
    }
    // The MILP ran on the 1×1 task, within its node bound.
    let milp = idle[0].milp.as_ref().expect("the MILP ran on 1×1");
    assert!(!milp.solves.is_empty());
    assert!(milp.solves.iter().all(|s| !s.time_limit));
}

#[test]
fn a_safety_net_that_cuts_says_so() {
    // A time limit far below the work bounds' needs: the run stops and
    // says so, in the graph search's report and in the proposals.
    let set = SequencerSettings {
        time_limit: 1e-6,
        ..Default::default()
    };
    let task = common::two_by_two();
    let (_, report) = GraphSearch.run(&task, &set).expect("runs");
    assert!(report.cut_by_time);
    let all = propose(&task, &set).expect("runs");
    assert!(all.cut_by_time);
    let ok = propose(&task, &SequencerSettings::default()).expect("runs");
    assert!(!ok.cut_by_time);
}

#[test]
fn an_unreachable_goal_gives_no_candidate_not_an_error() {
    let task = common::task(
        &[(-1.5, 0.4)],
        &[[-1.5, 1.0, 0.0, 0.0]],
        &[(30.0, 1.0)],
        0.05,
        2.0,
    );
    let set = SequencerSettings {
        time_limit: 0.5,
        ..Default::default()
    };
    assert!(GraphSearch.propose(&task, &set).expect("runs").is_empty());
    assert!(Milp.propose(&task, &set).expect("runs").is_empty());
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, .. ProptestConfig::default() })]
    /// Odd tasks never panic, and whatever comes out is finite.
    #[test]
    fn odd_tasks_do_not_panic(
        qx in -3.0..3.0f64, qy in -0.5..2.0f64, by in -0.2..4.0f64, bvx in -8.0..8.0f64,
        bvy in -8.0..8.0f64, gx in -5.0..5.0f64, gy in -1.0..3.0f64, tol in 0.0..0.3f64,
        t_max in 0.01..8.0f64, e in 0.0..1.2f64, mass in 0.001..2.0f64, nq in 1usize..3, nb in 1usize..3,
    ) {
        let quads: Vec<(f64, f64)> = (0..nq).map(|i| (qx + i as f64 * 0.7, qy)).collect();
        let balls: Vec<[f64; 4]> = (0..nb).map(|j| [qx + j as f64 * 0.3, by, bvx, bvy]).collect();
        let goals: Vec<(f64, f64)> = (0..nb).map(|j| (gx - j as f64 * 0.2, gy)).collect();
        let mut task = common::task(&quads, &balls, &goals, tol, t_max);
        for b in &mut task.model.balls {
            b.restitution = e;
            b.mass = mass;
        }
        let set = SequencerSettings { time_limit: 0.3, candidates: 2, max_impacts: 4, ..Default::default() };
        for cands in [propose_all(&task, &set), GraphSearch.propose(&task, &set)].into_iter().flatten() {
            {
                for c in cands {
                    prop_assert!(c.abstract_cost.is_finite());
                    prop_assert!(c.guess.final_time.is_finite());
                    prop_assert!(c.guess.impacts.iter().all(|g| g.t.is_finite() && g.ball_velocity_after.iter().all(|v| v.is_finite())));
                    prop_assert!(c.sequence.iter().all(|m| m.knot >= 1 && m.knot < set.knots));
                }
            }
        }
    }
}
