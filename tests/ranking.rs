//! The robust ranking (issue 15, item 7): on a constructed task the
//! pipeline ranks a robust candidate above a cheaper fragile one, and with
//! `[robustness] trials = 0` it falls back to the documented nominal keys.
//! These run the optimizer: use `--release`.

use std::path::Path;
use std::time::Instant;

use task::Impact;
use trajopt::IpoptSettings;
use volley::pipeline::{evaluate, Proposal, Ranked, Source};
use volley::plan::pipeline_settings;
use volley::scenario::{parse, Scenario};

/// The lob task (`scenarios/lob.toml` without its `[sequence]`): a ball
/// tossed in from the left at 1.5 m/s from 1.5 m high, a quad hovering
/// 0.7 m to its right, and a 5 cm box 2.5 m from the ball's start. The
/// quad's final state is free. Twelve perturbed trials with the default
/// σ of `[robustness]` (2 cm, 5 cm/s, 5 % restitution, 2 % thrust).
const LOB_TASK: &str = r#"
name = "lob-ranking"

[[quads]]
start = [-0.8, 0.4, 0.0, 0.0, 0.0, 0.0]

[[balls]]
start = [-1.5, 1.5, 1.5, 0.0]
goal = [1.0, 1.0]
tolerance = 0.05

[task]
duration_max = 3.0

[plan]
knots = 80
contact = "center"

[robustness]
trials = 12
seed = 1
"#;

fn task() -> Scenario {
    match parse(LOB_TASK, Path::new("lob-ranking.toml")) {
        Ok(s) => s,
        Err(e) => panic!("the test's scenario loads: {e}"),
    }
}

/// Quad 0 hits ball 0 at each of `knots`.
fn fixed(knots: &[usize]) -> Proposal {
    Proposal {
        sequence: knots.iter().map(|&k| Impact::new(0, 0, k)).collect(),
        source: Source::Fixed,
        abstract_cost: None,
        guess: None,
    }
}

/// The fragile proposal: one early hit and a long lob to the goal.
fn lob() -> Proposal {
    fixed(&[20])
}

/// The robust proposal: three hits walking the ball to the goal, the last
/// late and close to it.
fn carry() -> Proposal {
    fixed(&[20, 45, 70])
}

/// The pipeline's candidates for the two proposals (lob first, so that
/// the last tie-break, proposal order, would favour it), with `trials`
/// perturbed runs each, every one run (the race off).
fn ranked(trials: usize) -> Vec<Ranked> {
    ranked_raced(trials, false)
}

/// [`ranked`], the candidates raced through their trials when `race`.
fn ranked_raced(trials: usize, race: bool) -> Vec<Ranked> {
    let scenario = task();
    let (mut settings, _) = pipeline_settings(&scenario, &IpoptSettings::default(), false);
    settings.robustness.trials = trials;
    settings.race.enabled = race;
    let candidates = evaluate(
        &scenario.task,
        vec![lob(), carry()],
        &settings,
        Instant::now(),
        &(),
    );
    assert_honest(&candidates);
    candidates
}

/// No candidate is solved while a clearance or separation of its plan is
/// unmet (issue 25): such an NLP is `clearance_unmet`, ranked with the
/// failed NLPs, with no trials, after every candidate that is not.
fn assert_honest(candidates: &[Ranked]) {
    let mut seen_unmet = false;
    for c in candidates {
        let Some(o) = c.outcome() else { continue };
        assert!(
            !(o.solved() && o.worst_clearance.is_some()),
            "solved with an unmet clearance: {:?}",
            o.worst_clearance
        );
        assert_eq!(
            c.clearance_unmet(),
            o.converged() && !o.solved(),
            "{:?}",
            o.solution.status
        );
        if c.clearance_unmet() {
            assert!(c.robustness().is_none() && c.score > 1000.0);
            seen_unmet = true;
        } else if c.run().is_some() {
            assert!(
                !seen_unmet,
                "a clearance_unmet candidate ranked before a converged one"
            );
        }
    }
}

fn objective(c: &Ranked) -> f64 {
    c.outcome().map_or(f64::NAN, |o| o.solution.objective)
}

fn margin(c: &Ranked) -> f64 {
    c.run().map_or(f64::NAN, |r| r.verdict.goal_margin)
}

/// The duration of the ball's final free flight in the plan, s: from its
/// last planned impact to the final time.
fn final_flight(c: &Ranked) -> f64 {
    let Some(o) = c.outcome() else {
        return f64::NAN;
    };
    let t = &o.trajectory;
    let last = t.impacts.iter().map(|m| m.t).fold(f64::NAN, f64::max);
    t.t.last().copied().unwrap_or(f64::NAN) - last
}

/// The candidate of `n` impacts.
fn with_impacts(candidates: &[Ranked], n: usize) -> &Ranked {
    match candidates.iter().find(|c| c.proposal.sequence.len() == n) {
        Some(c) => c,
        None => panic!("a candidate with {n} impacts"),
    }
}

/// Why the lob is fragile: after the ball's last impact nothing corrects
/// it, and its final position is `p⁺ + τ v⁺ − g τ² ŷ / 2`, so an error
/// `δv` of the post-impact velocity moves it by `τ δv` at the final time.
/// The lob's single hit is also its last one, about 0.6 s before the end;
/// the ball leaves it at about 4.7 m/s, so a restitution 5 % off (the σ of
/// `[robustness] restitution`) changes `v⁺` by about 0.2 m/s and the final
/// position by about 12 cm, over twice the 5 cm box. The closed loop
/// identifies the restitution from each impact (`control::estimate`), but
/// only later impacts can use it: for the carry, whose last hit comes
/// about 0.2 s before the end, the same error moves the ball by 4 cm, and
/// its earlier hits' errors are corrected by the re-plans. The start's
/// 2 cm / 5 cm/s and the thrust noise perturb both.
///
/// The NLP's objective (effort) prefers the lob: the incoming ball already
/// has most of the speed it needs, and one hit costs less thrust than
/// following it with three. Ranking by the objective would choose the
/// fragile plan, and the nominal goal margin cannot tell them apart (their
/// tracked margins share a millimetre, asserted below); the Wilson lower
/// bound of the perturbed success rate chooses the robust one.
#[test]
fn the_robust_carry_outranks_the_cheaper_fragile_lob() {
    let candidates = ranked(12);
    assert_eq!(candidates.len(), 2);
    let (lob, carry) = (with_impacts(&candidates, 1), with_impacts(&candidates, 3));
    for c in [lob, carry] {
        assert!(
            c.achieved(),
            "{} impacts: achieved nominally ({:?})",
            c.proposal.sequence.len(),
            c.failure
        );
    }
    // The premise: the lob is cheaper, and its final flight is the long one.
    let (f_lob, f_carry) = (objective(lob), objective(carry));
    assert!(
        f_lob < f_carry,
        "the lob is the cheaper plan: objective {f_lob} vs the carry's {f_carry}"
    );
    let (tau_lob, tau_carry) = (final_flight(lob), final_flight(carry));
    assert!(
        tau_lob > 2.0 * tau_carry,
        "the lob's final flight {tau_lob} s is the long one (the carry's {tau_carry} s)"
    );
    // Both were tried 12 times; the carry is the more robust.
    let (Some(r_lob), Some(r_carry)) = (lob.robustness(), carry.robustness()) else {
        panic!("both achieved candidates were tried under perturbation");
    };
    assert_eq!((r_lob.trials, r_carry.trials), (12, 12));
    assert!(
        r_carry.lower_bound > r_lob.lower_bound,
        "Wilson lower bounds: carry {r_carry:?}, lob {r_lob:?}"
    );
    // And clearly so: most carries succeed, most lobs miss.
    assert!(r_carry.achieved >= 10, "carry {r_carry:?}");
    assert!(r_lob.achieved <= 6, "lob {r_lob:?}");
    // Ranked first, and the score says what was sorted: −lower bound.
    assert_eq!(candidates[0].proposal.sequence.len(), 3, "the carry first");
    for c in &candidates {
        let bound = c.robustness().map_or(f64::NAN, |r| r.lower_bound);
        assert_eq!(c.score, -bound);
    }
    // Raced, the same candidate leads with the same trials (the worlds
    // are the same seeds), and the lob, which cannot rank above it, runs
    // fewer than all of its trials.
    let raced = ranked_raced(12, true);
    assert_eq!(raced[0].proposal.sequence.len(), 3, "the carry first");
    let (Some(c), Some(l)) = (raced[0].robustness(), with_impacts(&raced, 1).robustness()) else {
        panic!("both raced");
    };
    assert_eq!((c.trials, c.achieved), (r_carry.trials, r_carry.achieved));
    assert!(
        l.stopped > 0 && l.trials + l.stopped == 12,
        "lob raced: {l:?}"
    );
    // The trials do not change the nominal evaluation: without them, the
    // same NLP objectives and goal margins, to the last bit.
    let without = ranked(0);
    for c in &candidates {
        let n = c.proposal.sequence.len();
        let w = with_impacts(&without, n);
        assert_eq!(
            objective(w).to_bits(),
            objective(c).to_bits(),
            "{n} impacts"
        );
        assert_eq!(margin(w).to_bits(), margin(c).to_bits(), "{n} impacts");
    }
}

/// With `trials = 0` no candidate is tried under perturbation and the
/// ranking is the sequencer issue's (`volley::pipeline`): achieved, then
/// the nominal goal margin in whole millimetres (larger first), then the
/// objective; the score is `−goal_margin`. The two plans' nominal margins
/// are close (12.6 and 12.5 mm when both ended on the shrunk box's edge;
/// 49.8 and 47.6 mm since the goal centring and the advanced-step
/// re-plans), so the rule is checked as it reads: a larger whole
/// millimetre first, the objective within one.
#[test]
fn without_trials_the_ranking_is_by_goal_margin_then_objective() {
    let candidates = ranked(0);
    assert_eq!(candidates.len(), 2);
    for c in &candidates {
        assert!(c.achieved(), "{:?}", c.failure);
        assert!(c.robustness().is_none(), "no trials ran");
        assert_eq!(c.score, -margin(c), "the score is −goal_margin");
    }
    let (a, b) = (&candidates[0], &candidates[1]);
    assert!(
        (margin(a) - margin(b)).abs() < 5e-3,
        "nominal margins {} and {} m",
        margin(a),
        margin(b)
    );
    let (ma, mb) = (
        volley::pipeline::margin_mm(margin(a)),
        volley::pipeline::margin_mm(margin(b)),
    );
    assert!(ma >= mb, "the larger margin first: {ma} mm, {mb} mm");
    assert!(
        ma > mb || objective(a) <= objective(b),
        "ranked by margin, then objective: {} ({}, {}) before {} ({}, {})",
        a.proposal.sequence.len(),
        margin(a),
        objective(a),
        b.proposal.sequence.len(),
        margin(b),
        objective(b)
    );
}

/// The round-robin baseline is there to compare against: an achieved
/// baseline ranks after every achieved sequencer candidate, even one it
/// ties on the later keys. Here both are the carry (the same sequence, so
/// the same plan, margin and objective), the baseline proposed first so
/// that the proposal order would favour it; the graph's still comes first.
#[test]
fn an_achieved_baseline_ranks_after_the_sequencers_candidates() {
    let scenario = task();
    let (mut settings, _) = pipeline_settings(&scenario, &IpoptSettings::default(), false);
    settings.robustness.trials = 0;
    let baseline = Proposal {
        source: Source::RoundRobin,
        ..carry()
    };
    let graph = Proposal {
        source: Source::Graph,
        abstract_cost: Some(1.0),
        ..carry()
    };
    let candidates = evaluate(
        &scenario.task,
        vec![baseline, graph],
        &settings,
        Instant::now(),
        &(),
    );
    assert_honest(&candidates);
    assert_eq!(candidates.len(), 2);
    assert!(candidates.iter().all(Ranked::achieved));
    assert_eq!(candidates[0].proposal.source, Source::Graph);
    assert_eq!(candidates[1].proposal.source, Source::RoundRobin);
    assert_eq!(objective(&candidates[0]), objective(&candidates[1]));
}
