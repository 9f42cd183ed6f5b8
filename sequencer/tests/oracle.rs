//! Item 4's oracle: a brute-force enumerator of the same abstract model on
//! small instances (≤ 2 quads, ≤ 2 balls, ≤ 4 impacts, a coarse slot grid,
//! seeded random starts and goals). It enumerates every valid discrete
//! choice (impacts and end slot), solves the continuous rest of each as an
//! LP (`choice_cost`), and keeps the best per structure. The MILP's best
//! cost must equal the enumerator's, and its top K must be the K best
//! distinct structures.

mod common;

use sequencer::{
    choice_cost, grid, is_valid, Choice, Milp, SequencerSettings, SlotImpact, Structure,
};
use std::collections::HashMap;
use task::Task;

/// A small deterministic generator (64-bit LCG).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.next()
    }
}

fn instance(seed: u64) -> (Task, SequencerSettings) {
    let mut r = Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) ^ 0xD1B54A32D192ED03);
    let nq = 1 + (seed % 2) as usize;
    let nb = 1 + ((seed / 2) % 2) as usize;
    let quads: Vec<(f64, f64)> = (0..nq)
        .map(|i| (-1.0 + 1.6 * i as f64 + r.range(-0.1, 0.1), 0.4))
        .collect();
    let balls: Vec<[f64; 4]> = (0..nb)
        .map(|j| {
            let q = quads[j % nq];
            [
                q.0 + r.range(-0.1, 0.1),
                r.range(0.9, 1.3),
                r.range(-0.2, 0.2),
                0.0,
            ]
        })
        .collect();
    let goals: Vec<(f64, f64)> = balls
        .iter()
        .map(|b| (b[0] + r.range(-0.5, 0.5), r.range(0.8, 1.2)))
        .collect();
    let mut task = common::task(&quads, &balls, &goals, 0.1, 2.1);
    for b in &mut task.model.balls {
        b.restitution = r.range(0.85, 1.0);
    }
    let set = SequencerSettings {
        slot: 0.3,
        max_slots: 8,
        impact_gap: 0.3,
        max_impacts: if nq * nb >= 4 { 3 } else { 4 },
        max_impacts_per_ball: 3,
        candidates: 3,
        time_limit: 60.0,
        // The oracle needs proofs: no node bound to speak of.
        milp_nodes: 10_000_000,
        keep_apart: false,
        ..Default::default()
    };
    (task, set)
}

/// Every valid choice, by recursion over slots (each quad: nothing or one ball).
fn enumerate(task: &Task, set: &SequencerSettings) -> Vec<Choice> {
    let Some(g) = grid(task, set).expect("grid") else {
        return Vec::new();
    };
    let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
    let mut out = Vec::new();
    for end in g.end_min..=g.end_max {
        let mut stack: Vec<(usize, Vec<SlotImpact>)> = vec![(1, Vec::new())];
        while let Some((s, imps)) = stack.pop() {
            if s >= end {
                let c = Choice { impacts: imps, end }.normalized();
                if is_valid(task, set, &c).expect("valid") {
                    out.push(c);
                }
                continue;
            }
            // Options at slot s: per quad none or a ball (distinct balls).
            let mut options: Vec<Vec<SlotImpact>> = vec![Vec::new()];
            for q in 0..nq {
                let mut next = Vec::new();
                for o in &options {
                    next.push(o.clone());
                    for b in 0..nb {
                        if o.iter().any(|m| m.ball == b) {
                            continue;
                        }
                        let mut o2 = o.clone();
                        o2.push(SlotImpact {
                            slot: s,
                            quad: q,
                            ball: b,
                        });
                        next.push(o2);
                    }
                }
                options = next;
            }
            for o in options {
                let mut v = imps.clone();
                v.extend(o);
                if v.len() > set.max_impacts {
                    continue;
                }
                // Prune early: the partial choice must already obey the gaps.
                let partial = Choice {
                    impacts: v.clone(),
                    end,
                }
                .normalized();
                let ok = is_valid(task, set, &Choice { end, ..partial });
                if ok.expect("valid") {
                    stack.push((s + 1, v));
                }
            }
        }
    }
    out
}

#[test]
fn milp_matches_brute_force_on_small_instances() {
    let mut agree_best = 0;
    let mut agree_topk = 0;
    let mut instances = 0;
    let mut feasible_instances = 0;
    for seed in 0..8u64 {
        let (task, set) = instance(seed);
        let choices = enumerate(&task, &set);
        let mut best: HashMap<Structure, f64> = HashMap::new();
        for c in &choices {
            if let Some(cost) = choice_cost(&task, &set, c).expect("lp") {
                let st = c.structure(task.model.balls.len());
                let e = best.entry(st).or_insert(f64::INFINITY);
                *e = e.min(cost);
            }
        }
        let mut ranked: Vec<(f64, Structure)> = best.into_iter().map(|(s, c)| (c, s)).collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        let (cands, report) = Milp.run(&task, &set, &[]).expect("milp");
        instances += 1;
        println!(
            "seed {seed}: {}x{}, {} choices, {} feasible structures, MILP {} candidates, solves {:?}",
            task.model.quads.len(),
            task.model.balls.len(),
            choices.len(),
            ranked.len(),
            cands.len(),
            report.solves.iter().map(|s| (s.seconds, s.optimal)).collect::<Vec<_>>()
        );
        assert!(
            report.solves.iter().all(|s| s.optimal),
            "seed {seed}: a solve hit its node or time limit"
        );
        let k = set.candidates.min(ranked.len());
        assert_eq!(
            cands.len(),
            k,
            "seed {seed}: MILP found {} of {k}",
            cands.len()
        );
        if ranked.is_empty() {
            continue;
        }
        feasible_instances += 1;
        let tol = |a: f64| 1e-5 * a.abs().max(1.0);
        assert!(
            (cands[0].abstract_cost - ranked[0].0).abs() <= tol(ranked[0].0),
            "seed {seed}: MILP best {} vs brute force {}",
            cands[0].abstract_cost,
            ranked[0].0
        );
        agree_best += 1;
        let nb = task.model.balls.len();
        for i in 0..k {
            let (c, st) = &ranked[i];
            assert!(
                (cands[i].abstract_cost - c).abs() <= tol(*c),
                "seed {seed}: {i}-th MILP {} vs brute force {c}",
                cands[i].abstract_cost
            );
            // Structures agree unless tied in cost.
            let tied = ranked
                .iter()
                .filter(|(c2, _)| (c2 - c).abs() <= tol(*c))
                .any(|(_, s2)| *s2 == cands[i].structure(nb));
            assert!(
                tied || cands[i].structure(nb) == *st,
                "seed {seed}: {i}-th structure differs"
            );
        }
        agree_topk += 1;
    }
    println!("oracle: {instances} instances, {feasible_instances} feasible, best agrees {agree_best}, top-K agrees {agree_topk}");
    assert!(
        feasible_instances >= 4,
        "too few feasible instances to be a test"
    );
}

/// More balls than quads: one quad, three balls dropped close together at
/// staggered heights (seeded jitter), one impact per ball, their first
/// contacts 0.1–0.2 s apart. On a model with a quad's hits `quad_gap` =
/// 0.05 s apart (the finer models' value), wherever the enumerator finds a
/// feasible choice the MILP's best has its cost and
/// [`sequencer::propose`] proposes a MILP or graph candidate. On the
/// default gap (0.15 s) the enumerator finds none on some instances, and
/// the MILP agrees; `propose` still proposes one there, from its finer
/// fallback models.
#[test]
fn one_quad_three_balls_match_brute_force() {
    let mut feasible = 0;
    let mut rescued = 0;
    for seed in 0..4u64 {
        let mut r = Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) ^ 0x2545F4914F6CDD1D);
        let balls: Vec<[f64; 4]> = (0..3)
            .map(|j| {
                let j = j as f64;
                [
                    -0.2 + 0.2 * j + r.range(-0.05, 0.05),
                    1.0 + 0.6 * j + r.range(-0.1, 0.1),
                    0.0,
                    0.0,
                ]
            })
            .collect();
        let goals: Vec<(f64, f64)> = balls
            .iter()
            .map(|b| (2.0 * b[0] + r.range(-0.1, 0.1), r.range(0.9, 1.2)))
            .collect();
        let task = common::task(&[(0.0, 0.4)], &balls, &goals, 0.15, 2.1);
        for quad_gap in [0.05, 0.15] {
            let set = SequencerSettings {
                slot: 0.3,
                max_slots: 5,
                max_impacts: 3,
                max_impacts_per_ball: 1,
                quad_gap,
                candidates: 1,
                time_limit: 60.0,
                milp_nodes: 10_000_000,
                keep_apart: false,
                ..Default::default()
            };
            let best = enumerate(&task, &set)
                .iter()
                .filter_map(|c| choice_cost(&task, &set, c).expect("lp"))
                .fold(f64::INFINITY, f64::min);
            let (cands, report) = Milp.run(&task, &set, &[]).expect("milp");
            assert!(
                report.solves.iter().all(|s| s.optimal),
                "seed {seed}: a solve hit its limit"
            );
            let found = sequencer::propose(&task, &set)
                .expect("runs")
                .candidates
                .iter()
                .any(|c| matches!(c.source, sequencer::Source::Milp | sequencer::Source::Graph));
            let milp = cands.first().map(|c| c.abstract_cost);
            println!("seed {seed}, quad_gap {quad_gap}: brute force {best}, MILP {milp:?}, proposed {found}");
            if best.is_finite() {
                let milp = milp.unwrap_or(f64::INFINITY);
                assert!(
                    (milp - best).abs() <= 1e-5 * best.abs().max(1.0),
                    "seed {seed}: MILP {milp} vs brute force {best}"
                );
                assert!(found, "seed {seed}: the oracle has a choice, propose none");
                feasible += usize::from(quad_gap < 0.1);
            } else {
                assert!(
                    milp.is_none(),
                    "seed {seed}: the MILP found what the oracle did not"
                );
                rescued += usize::from(found);
            }
        }
    }
    assert!(
        feasible >= 2,
        "only {feasible} feasible instances at 0.05 s: not a test"
    );
    assert!(
        rescued >= 1,
        "no instance needed the finer fallback: not a test of it"
    );
}
