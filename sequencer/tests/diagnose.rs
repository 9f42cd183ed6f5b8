//! More balls than quads: the finer fallback model, and the diagnosis of
//! a task the search finds nothing for (which ball, which limit).

mod common;

use sequencer::{
    diagnose, propose, Culprit, GraphSearch, Limit, Milp, Sequencer, SequencerSettings, Source,
};

/// `scenarios/one-quad-three-balls.toml`: one quad at (0, 0.5), three
/// balls at x = −0.2, 0, 0.2 dropped from 1.2, 1.8 and 2.4 m, whose first
/// contacts come 0.14 and 0.11 s apart.
fn one_quad_three_balls() -> task::Task {
    common::task(
        &[(0.0, 0.5)],
        &[
            [-0.2, 1.2, 0.0, 0.0],
            [0.0, 1.8, 0.0, 0.0],
            [0.2, 2.4, 0.0, 0.0],
        ],
        &[(-0.6, 1.0), (0.0, 1.3), (0.6, 1.0)],
        0.15,
        4.0,
    )
}

/// The default model (a quad's hits 0.15 s apart) has no sequence for one
/// quad alternating between three balls; the search falls back to the
/// finer model, whose candidates serve every ball with the quad's hits
/// closer than 0.15 s but at least the finer `quad_gap` apart.
#[test]
fn one_quad_alternates_between_three_balls_on_the_finer_model() {
    let task = one_quad_three_balls();
    let set = SequencerSettings::default();
    assert!(GraphSearch.propose(&task, &set).expect("runs").is_empty());
    assert!(Milp.propose(&task, &set).expect("runs").is_empty());
    let found = propose(&task, &set).expect("runs");
    let best = found
        .candidates
        .iter()
        .find(|c| matches!(c.source, Source::Graph | Source::Milp))
        .expect("a graph or MILP candidate on the finer model");
    let mut served: Vec<usize> = best.sequence.iter().map(|m| m.ball).collect();
    served.sort_unstable();
    served.dedup();
    assert_eq!(served, vec![0, 1, 2], "{:?}", best.sequence);
    let mut times: Vec<f64> = best.guess.impacts.iter().map(|g| g.t).collect();
    times.sort_by(f64::total_cmp);
    let closest = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    let fine = set.refinements()[0].quad_gap;
    assert!(
        closest < set.quad_gap && closest >= fine - 1e-9,
        "closest hits {closest} s apart"
    );
}

/// With an impact budget of one, each of two balls (each above its quad,
/// to be kicked straight up into a box above it) can be served alone and
/// either alone lets the other be served: both are named, and the budget
/// is the one limit whose relaxation helps.
#[test]
fn a_budget_of_one_impact_for_two_balls_is_named() {
    let task = common::task(
        &[(-1.0, 0.5), (1.0, 0.5)],
        &[[-1.0, 1.2, 0.0, 0.0], [1.0, 1.2, 0.0, 0.0]],
        &[(-1.0, 1.3), (1.0, 1.3)],
        0.1,
        3.0,
    );
    let set = SequencerSettings {
        max_impacts: 1,
        ..Default::default()
    };
    let found = propose(&task, &set).expect("runs");
    assert!(found
        .candidates
        .iter()
        .all(|c| c.source == Source::RoundRobin));
    // The probes are bounded by work; the clock is only a safety net,
    // generous here so that a loaded machine gives the same diagnosis.
    let generous = SequencerSettings {
        time_limit: 60.0,
        ..set
    };
    let why = diagnose(&task, &generous).expect("runs");
    assert_eq!(why.culprit, Culprit::Together(vec![0, 1]), "{why}");
    assert_eq!(why.binding, vec![Limit::Budget], "{why}");
    assert!(!why.cut_by_time, "{why}");
    assert!(
        why.to_string()
            .contains("leaving out any one of ball 0, ball 1"),
        "{why}"
    );
}

/// A ball whose goal is 30 m away cannot be served even alone, and no
/// single limit relaxed helps (balls fly at most `ball_speed_max`, which
/// no relaxation raises).
#[test]
fn a_ball_no_quad_can_serve_is_named_alone() {
    let task = common::task(
        &[(-1.5, 0.4)],
        &[[-1.5, 1.0, 0.0, 0.0], [-1.0, 1.6, 0.0, 0.0]],
        &[(-1.5, 1.2), (30.0, 1.0)],
        0.1,
        2.0,
    );
    // The probes are bounded by work; the clock is only a safety net,
    // generous here so that a loaded machine (two busy loops beside the
    // suite cut a 4 s net's 1 s probes) gives the same diagnosis.
    let set = SequencerSettings {
        time_limit: 60.0,
        ..Default::default()
    };
    let why = diagnose(&task, &set).expect("runs");
    assert!(!why.cut_by_time, "{why}");
    assert_eq!(why.culprit, Culprit::Alone(vec![1]), "{why}");
    assert!(why.binding.is_empty(), "{why}");
    assert!(
        why.to_string()
            .starts_with("no quad can serve ball 1 even alone"),
        "{why}"
    );
}

/// A diagnosis the clock cuts blames no ball and names no limit on the
/// probes it could not finish, and says it was cut.
#[test]
fn a_cut_diagnosis_blames_nothing_it_did_not_probe() {
    let task = one_quad_three_balls();
    let set = SequencerSettings {
        time_limit: 0.01,
        ..Default::default()
    };
    let why = diagnose(&task, &set).expect("runs");
    assert!(why.cut_by_time, "{why}");
    assert_eq!(why.culprit, Culprit::All, "{why}");
    assert!(why.binding.is_empty(), "{why}");
    assert!(
        why.to_string().ends_with("(some probes ran out of time)"),
        "{why}"
    );
}
