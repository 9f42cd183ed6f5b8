//! Unit tests of scenario loading.

use super::reader::{line_column, render_path, Segment};
use super::validate::fmt_num;
use super::*;
use sim::{BallParams, BallState, QuadParams, QuadState, World};

const BASE: &str = r#"
name = "t"
[[quads]]
start = [-1.5, 0.4, 0.0, 0.0, 0.0, 0.0]
[[balls]]
start = [-1.5, 1.0, 0.0, 0.0]
goal = [1.5, 1.0]
[task]
duration_max = 4.0
"#;

fn ok(text: &str) -> Scenario {
    match parse(text, Path::new("t.toml")) {
        Ok(s) => s,
        Err(e) => panic!("unexpected error: {e}"),
    }
}

fn err(text: &str) -> String {
    match parse(text, Path::new("t.toml")) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn defaults_are_physics_md_and_scenario_format_md() {
    let s = ok(BASE);
    assert_eq!(s.task.model.world, World::default());
    assert_eq!(s.task.model.quads, vec![QuadParams::default()]);
    assert_eq!(s.task.model.balls, vec![BallParams::default()]);
    assert_eq!(s.plan, PlanSettings::default());
    assert_eq!(s.plan.knots, 80);
    assert_eq!(s.plan.replan, ReplanRule::Round);
    assert_eq!(s.plan.contact, ContactMode::Free);
    assert_eq!(s.plan.contact_margin, 0.05);
    assert_eq!(s.plan.quad_separation, 0.05);
    assert_eq!(s.plan.clearance, 0.02);
    assert_eq!(s.plan.time_limit, 120.0);
    assert_eq!(s.robustness, RobustnessSettings::default());
    assert_eq!((s.task.duration_min, s.task.duration_max), (0.0, 4.0));
    assert_eq!(s.task.quad_goals, vec![None]);
    assert_eq!(s.task.ball_goals[0].tolerance, 0.05);
    assert_eq!(s.task.ball_goals[0].velocity_tolerance, 0.5);
    assert_eq!(s.task.ball_goals[0].velocity, None);
    assert!(s.sequence.is_none());
    assert_eq!(
        s.task.start.quads[0],
        QuadState::new(-1.5, 0.4, 0.0, 0.0, 0.0, 0.0)
    );
    assert_eq!(s.task.start.balls[0], BallState::new(-1.5, 1.0, 0.0, 0.0));
}

#[test]
fn per_body_beats_defaults_table_beats_physics_md() {
    let text = r#"
name = "t"
[world]
gravity = 3.7
[quad_defaults]
mass = 1.0
arm = 0.2
[ball_defaults]
radius = 0.04
restitution = 0.9
[[quads]]
start = [-1.5, 0.4, 0.0, 0.0, 0.0, 0.0]
mass = 2.0
[[quads]]
start = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0]
[[balls]]
start = [-1.5, 1.0, 0.0, 0.0]
goal = [1.5, 1.0]
radius = 0.06
[[balls]]
start = [1.5, 1.0, 0.0, 0.0]
goal = [-1.5, 1.0]
[task]
duration_max = 4.0
"#;
    let s = ok(text);
    assert_eq!(s.task.model.world.gravity, 3.7);
    assert_eq!(s.task.model.world.ground, 0.0);
    // per-body > [quad_defaults] > physics.md
    assert_eq!(s.task.model.quads[0].mass, 2.0);
    assert_eq!(s.task.model.quads[1].mass, 1.0);
    assert_eq!(s.task.model.quads[0].arm, 0.2);
    assert_eq!(s.task.model.quads[1].inertia, QuadParams::default().inertia);
    assert_eq!(s.task.model.balls[0].radius, 0.06);
    assert_eq!(s.task.model.balls[1].radius, 0.04);
    assert_eq!(s.task.model.balls[0].restitution, 0.9);
    assert_eq!(s.task.model.balls[1].mass, BallParams::default().mass);
}

#[test]
fn plan_sequence_and_goals_are_read() {
    let text = format!(
        "{BASE}duration_min = 1.0\n[plan]\nknots = 40\nh_max = 0.1\nmax_impacts = 3\ncandidates = 2\n\
         control_rate = 100.0\nreplan = \"never\"\ngoal_margin = 0.0\n\
         [sequence]\nimpacts = [{{ quad = 0, ball = 0, knot = 10 }}, {{ quad = 0, ball = 0, knot = 30 }}]\n"
    );
    let s = ok(&text);
    assert_eq!(s.task.duration_min, 1.0);
    assert_eq!(s.plan.knots, 40);
    assert_eq!(s.plan.h_min, 0.005);
    assert_eq!(s.plan.h_max, 0.1);
    assert_eq!(s.plan.max_impacts, 3);
    assert_eq!(s.plan.candidates, 2);
    assert_eq!(s.plan.replan, ReplanRule::Never);
    assert_eq!(s.plan.goal_margin, 0.0);
    assert_eq!(
        s.sequence,
        Some(vec![Impact::new(0, 0, 10), Impact::new(0, 0, 30)])
    );
    assert_eq!(
        s.summary(),
        "t: 1 quad, 1 ball, 2 fixed impacts, 1 <= T <= 4 s, N = 40"
    );
}

#[test]
fn summary_without_sequence() {
    assert_eq!(
        ok(BASE).summary(),
        "t: 1 quad, 1 ball, up to 8 impacts (sequencer, K = 5), T <= 4 s, N = 80"
    );
}

#[test]
fn errors_name_field_and_value() {
    let e = err(&BASE.replace("[task]", "thrust_max = -1\n[task]"));
    // thrust_max went into [[balls]]: unknown key there.
    assert!(
        e.contains("unknown key `thrust_max` in table [[balls]] (balls[0])"),
        "{e}"
    );
    let e = err(&BASE.replace("[[balls]]", "thrust_max = -1\n[[balls]]"));
    assert_eq!(
        e,
        "t.toml: quads[0].thrust_max = -1.0: expected a number in (0, 1000] N"
    );
    let e = err(&BASE.replace("[-1.5, 1.0, 0.0, 0.0]", "[-1.5, 1.0, 0.0]"));
    assert_eq!(
        e,
        "t.toml: balls[0].start = [-1.5, 1.0, 0.0]: expected 4 numbers [x, y, ẋ, ẏ], got 3"
    );
    let e = err(&BASE.replace("duration_max = 4.0", "duration_max = 4.0\nknots = 3"));
    assert!(
        e.starts_with("t.toml: unknown key `knots` in table [task]; expected"),
        "{e}"
    );
    assert!(e.contains("(line 10, column 1)"), "{e}");
    let e = err(&BASE.replace("name = \"t\"\n", ""));
    assert!(
        e.starts_with("t.toml: name: required key is missing"),
        "{e}"
    );
    let e = err(&BASE.replace("duration_max = 4.0", "duration_min = 1.0"));
    assert!(
        e.starts_with("t.toml: task.duration_max: required key is missing"),
        "{e}"
    );
}

#[test]
fn grid_must_reach_duration_window() {
    let e = err(&format!("{BASE}duration_min = 3.0\n[plan]\nknots = 10\n"));
    assert!(e.contains("plan.knots, plan.h_max = 10, 0.08"), "{e}");
    let e = err(&format!("{BASE}[plan]\nknots = 2000\n"));
    assert!(e.contains("plan.knots, plan.h_min = 2000, 0.005"), "{e}");
    // Exactly reachable windows pass despite rounding.
    ok(&format!("{BASE}[plan]\nknots = 80\nh_min = 0.05\n"));
}

#[test]
fn overlap_names_both_bodies() {
    let e = err(&BASE.replace("[-1.5, 1.0, 0.0, 0.0]", "[-1.5, 0.47, 0.0, 0.0]"));
    assert!(
        e.starts_with(
            "t.toml: quads[0].start and balls[0].start overlap (signed distance -0.0050 m)"
        ),
        "{e}"
    );
    let e = err(&BASE.replace("[-1.5, 0.4, 0.0", "[-1.5, 0.01, 0.0"));
    assert!(
        e.contains("quads[0].start and the ground (world.ground = 0.0) overlap"),
        "{e}"
    );
}

#[test]
fn helpers() {
    assert_eq!(fmt_num(f64::NAN), "nan");
    assert_eq!(fmt_num(f64::NEG_INFINITY), "-inf");
    assert_eq!(fmt_num(0.005), "0.005");
    assert_eq!(line_column("a\nbc\n", 3), Some((2, 2)));
    assert_eq!(line_column("é", 1), None);
    assert_eq!(
        render_path(&[
            Segment::Key("a".into()),
            Segment::Index(2),
            Segment::Key("b".into())
        ]),
        "a[2].b"
    );
}
