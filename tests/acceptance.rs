//! The scenario reader accepts exactly what the solvers accept: at both
//! ends of `plan.knots` and of a quad's `pitch_max`, the file is loaded by
//! `check` if and only if the NLP (`trajopt::optimize::validate`) and the
//! sequencer (`sequencer::grid`) take the same task and grid. One
//! validation (`task::Task::validate`, `task::keys`) serves all three.

use std::path::Path;

use volley::scenario;

/// A one-quad, one-ball scenario with `plan` keys and a quad `pitch_max`.
fn scenario_text(knots: usize, pitch_max: f64) -> String {
    let pitch = if pitch_max.is_nan() {
        "nan".to_string()
    } else {
        format!("{pitch_max:?}")
    };
    format!(
        r#"name = "acceptance"

[[quads]]
start = [0.0, 0.4, 0.0, 0.0, 0.0, 0.0]
pitch_max = {pitch}

[[balls]]
start = [0.0, 1.0, 0.0, 0.0]
goal = [0.5, 1.0]

[task]
duration_max = 4.0

[plan]
knots = {knots}
"#
    )
}

/// Whether (the scenario, the NLP, the sequencer) accept the task with
/// these values: the solvers get the default scenario's task and grid
/// with the value put in directly (the file is bypassed).
fn accepted(knots: usize, pitch_max: f64) -> (bool, bool, bool) {
    let path = Path::new("acceptance.toml");
    let file = scenario::parse(&scenario_text(knots, pitch_max), path).is_ok();
    let base = scenario::parse(&scenario_text(80, 0.5), path).expect("the base scenario loads");
    let mut task = base.task.clone();
    task.model.quads[0].pitch_max = pitch_max;
    let mut collocation = base.plan.collocation();
    collocation.knots = knots;
    let nlp = trajopt::optimize::validate(&task, &[], &collocation).is_ok();
    let mut seq = volley::plan::sequencer_settings(&base);
    seq.knots = knots;
    let sequencer = sequencer::grid(&task, &seq).is_ok();
    (file, nlp, sequencer)
}

#[test]
fn knots_are_accepted_alike_at_both_ends() {
    // 1 has no interior knot for an impact; 640 × (1 quad + 1 ball) is
    // the largest grid (`task::keys::MAX_KNOT_BODIES` = 1280).
    for (knots, want) in [(1, false), (2, true), (3, true), (640, true), (641, false)] {
        let (file, nlp, seq) = accepted(knots, 0.5);
        assert_eq!(
            (file, nlp, seq),
            (want, want, want),
            "knots = {knots}: (scenario, NLP, sequencer)"
        );
    }
}

#[test]
fn pitch_max_is_accepted_alike_at_both_ends() {
    let half_pi = std::f64::consts::FRAC_PI_2;
    for (pitch, want) in [
        (0.0, false),
        (1e-6, true),
        (1.5, true),
        (half_pi - 1e-6, true),
        (half_pi, false),
        (-0.1, false),
        (f64::NAN, false),
    ] {
        let (file, nlp, seq) = accepted(80, pitch);
        assert_eq!(
            (file, nlp, seq),
            (want, want, want),
            "pitch_max = {pitch}: (scenario, NLP, sequencer)"
        );
    }
}
