//! End-to-end: `volley check` on malformed scenarios exits 2 with one clear
//! message naming the file, the field and the offending value; on the paper
//! scenarios it exits 0 with a summary.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// A valid single-ball scenario; cases replace one of its lines.
const BASE: &str = r#"name = "base"
[world]
gravity = 9.81
[[quads]]
start = [-1.5, 0.4, 0.0, 0.0, 0.0, 0.0]
goal = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0]
mass = 0.486
[[balls]]
start = [-1.5, 1.0, 0.0, 0.0]
goal = [1.5, 1.0]
radius = 0.05
[task]
duration_max = 4.0
[plan]
knots = 80
h_min = 0.005
h_max = 0.08
[sequence]
impacts = [{ quad = 0, ball = 0, knot = 20 }, { quad = 0, ball = 0, knot = 45 }]
"#;

/// `BASE` with `from` (which must occur) replaced by `to`.
fn base_with(from: &str, to: &str) -> String {
    assert!(BASE.contains(from), "test bug: {from:?} not in BASE");
    BASE.replacen(from, to, 1)
}

fn scratch_dir() -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("volley-bad-input-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

fn check(path: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volley"))
        .arg("check")
        .arg(path)
        .output()
        .expect("run volley")
}

/// Writes `text` to `<case>.toml`, runs `volley check` on it and asserts a
/// bad-input failure whose message holds the file name and every `needles`.
fn bad(case: &str, text: &str, needles: &[&str]) {
    let dir = scratch_dir();
    let path = dir.join(format!("{case}.toml"));
    std::fs::write(&path, text).expect("write scenario");
    let out = check(&path);
    let _ = std::fs::remove_dir_all(&dir);
    assert_bad(case, &out, &format!("{case}.toml"), needles);
}

fn assert_bad(case: &str, out: &Output, file: &str, needles: &[&str]) {
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{case}: exit status; stderr: {stderr}"
    );
    assert!(stdout.is_empty(), "{case}: stdout not empty: {stdout}");
    assert!(!stderr.contains("panicked"), "{case}: panic: {stderr}");
    assert!(stderr.starts_with("error: "), "{case}: {stderr}");
    assert_eq!(
        stderr.trim_end().lines().count(),
        1,
        "{case}: not one line: {stderr}"
    );
    assert!(
        stderr.contains(file),
        "{case}: file name {file:?} missing: {stderr}"
    );
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{case}: {needle:?} missing: {stderr}"
        );
    }
}

// ----- schema: unknown keys, types, arrays ---------------------------------

#[test]
fn unknown_top_level_key() {
    bad(
        "unknown_top",
        &format!("speed = 3\n{BASE}"),
        &[
            "unknown key `speed` at the top level",
            "expected one of",
            "`name`",
            "line 1, column 1",
        ],
    );
}

#[test]
fn unknown_key_in_quads() {
    bad(
        "unknown_quad",
        &base_with("mass = 0.486\n", "mass = 0.486\nspeed = 2.0\n"),
        &[
            "unknown key `speed` in table [[quads]] (quads[0])",
            "`thrust_max`",
            "line 8, column 1",
        ],
    );
}

#[test]
fn unknown_key_in_plan() {
    bad(
        "unknown_plan",
        &base_with("knots = 80\n", "knots = 80\nknotz = 3\n"),
        &["unknown key `knotz` in table [plan]", "`knots`"],
    );
}

#[test]
fn unknown_key_in_world() {
    bad(
        "unknown_world",
        &base_with("gravity = 9.81\n", "gravity = 9.81\nwind = 1.0\n"),
        &["unknown key `wind` in table [world]", "`gravity`"],
    );
}

#[test]
fn wrong_array_length() {
    bad(
        "short_start",
        &base_with("start = [-1.5, 1.0, 0.0, 0.0]", "start = [-1.5, 1.0, 0.0]"),
        &[
            "balls[0].start = [-1.5, 1.0, 0.0]",
            "expected 4 numbers [x, y, ẋ, ẏ], got 3",
        ],
    );
    bad(
        "long_quad_goal",
        &base_with(
            "goal = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0]",
            "goal = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0]",
        ),
        &[
            "quads[0].goal = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0, 1.0]",
            "expected 6 numbers",
            "got 7",
        ],
    );
    bad(
        "ball_goal_3",
        &base_with("goal = [1.5, 1.0]", "goal = [1.5, 1.0, 2.0]"),
        &[
            "balls[0].goal = [1.5, 1.0, 2.0]",
            "expected 2 numbers",
            "got 3",
        ],
    );
}

#[test]
fn string_where_number_expected() {
    bad(
        "string_mass",
        &base_with("mass = 0.486", "mass = \"heavy\""),
        &["quads[0].mass = \"heavy\": expected a number, got a string (line 7, column 8)"],
    );
    bad(
        "string_in_array",
        &base_with(
            "start = [-1.5, 1.0, 0.0, 0.0]",
            "start = [-1.5, \"up\", 0.0, 0.0]",
        ),
        &["balls[0].start[1]", "\"up\""],
    );
}

#[test]
fn nan_is_rejected() {
    bad(
        "nan_mass",
        &base_with("mass = 0.486", "mass = nan"),
        &["quads[0].mass = nan: expected a number in [0.001, 1000] kg"],
    );
    bad(
        "nan_start",
        &base_with(
            "start = [-1.5, 1.0, 0.0, 0.0]",
            "start = [-1.5, 1.0, nan, 0.0]",
        ),
        &["balls[0].start[2] = nan: expected a number in [-100, 100] m/s"],
    );
}

#[test]
fn inf_is_rejected() {
    bad(
        "inf_duration",
        &base_with("duration_max = 4.0", "duration_max = inf"),
        &["task.duration_max = inf: expected a number in (0, 600] s"],
    );
    bad(
        "neg_inf_ground",
        &base_with("gravity = 9.81\n", "gravity = 9.81\nground = -inf\n"),
        &["world.ground = -inf: expected a number in [-1000, 1000] m"],
    );
}

// ----- ranges of body parameters -------------------------------------------

#[test]
fn negative_mass() {
    bad(
        "neg_mass",
        &base_with("mass = 0.486", "mass = -0.5"),
        &["quads[0].mass = -0.5: expected a number in [0.001, 1000] kg"],
    );
}

#[test]
fn negative_mass_in_defaults() {
    bad(
        "neg_default_thrust",
        &base_with("[[quads]]", "[quad_defaults]\nthrust_max = -1\n[[quads]]"),
        &["quad_defaults.thrust_max = -1.0: expected a number in (0, 1000] N"],
    );
}

#[test]
fn zero_radius() {
    bad(
        "zero_radius",
        &base_with("radius = 0.05", "radius = 0.0"),
        &["balls[0].radius = 0.0: expected a number in [0.001, 10] m"],
    );
}

#[test]
fn restitution_out_of_range() {
    bad(
        "restitution_0",
        &base_with("radius = 0.05", "radius = 0.05\nrestitution = 0.0"),
        &["balls[0].restitution = 0.0: expected a number in (0, 1]"],
    );
    bad(
        "restitution_1_5",
        &base_with("[[quads]]", "[ball_defaults]\nrestitution = 1.5\n[[quads]]"),
        &["ball_defaults.restitution = 1.5: expected a number in (0, 1]"],
    );
}

#[test]
fn pitch_max_too_large() {
    bad(
        "pitch_max",
        &base_with("mass = 0.486", "mass = 0.486\npitch_max = 2.0"),
        &["quads[0].pitch_max = 2.0: expected a number in (0, 1.5707963) rad"],
    );
}

#[test]
fn zero_gravity() {
    bad(
        "zero_gravity",
        &base_with("gravity = 9.81", "gravity = 0"),
        &["world.gravity = 0.0: expected a number in (0, 100] m/s²"],
    );
}

// ----- [task] and [plan] -------------------------------------------------------

#[test]
fn h_min_above_h_max() {
    bad(
        "h_min_gt_h_max",
        &base_with("h_min = 0.005", "h_min = 0.1"),
        &["plan.h_min = 0.1: expected <= plan.h_max = 0.08"],
    );
}

#[test]
fn knots_out_of_range() {
    bad(
        "knots_0",
        &base_with("knots = 80", "knots = 0"),
        &["plan.knots = 0: expected an integer in 2..=2000"],
    );
    // One knot interval has no interior knot for an impact: the NLP and
    // the sequencer refuse it, so the scenario does too.
    bad(
        "knots_1",
        &base_with("knots = 80", "knots = 1"),
        &["plan.knots = 1: expected an integer in 2..=2000"],
    );
    bad(
        "knots_5000",
        &base_with("knots = 80", "knots = 5000"),
        &["plan.knots = 5000: expected an integer in 2..=2000"],
    );
    bad(
        "knots_neg",
        &base_with("knots = 80", "knots = -3"),
        &["plan.knots = -3: expected an integer in 2..=2000"],
    );
    bad(
        "knots_huge",
        &base_with("knots = 80", "knots = 99999999999999999999"),
        &["plan.knots", "99999999999999999999"],
    );
    bad(
        "knots_float",
        &base_with("knots = 80", "knots = 80.5"),
        &["plan.knots = 80.5: expected an integer, got a float (line 15, column 9)"],
    );
}

#[test]
fn grid_cannot_reach_duration_window() {
    bad(
        "grid_too_short",
        &base_with(
            "duration_max = 4.0",
            "duration_max = 4.0\nduration_min = 3.0",
        )
        .replace("knots = 80", "knots = 30"),
        &[
            "plan.knots, plan.h_max = 30, 0.08",
            "task.duration_min = 3.0",
        ],
    );
    bad(
        "grid_too_long",
        &base_with("h_min = 0.005", "h_min = 0.06"),
        &[
            "plan.knots, plan.h_min = 80, 0.06",
            "task.duration_max = 4.0",
        ],
    );
}

#[test]
fn max_impacts_too_large() {
    bad(
        "max_impacts",
        &base_with("knots = 80", "knots = 80\nmax_impacts = 100"),
        &["plan.max_impacts = 100: expected an integer in 0..=64"],
    );
}

#[test]
fn candidates_zero() {
    bad(
        "candidates",
        &base_with("knots = 80", "knots = 80\ncandidates = 0"),
        &["plan.candidates = 0: expected an integer in 1..=64"],
    );
}

#[test]
fn control_rate_out_of_range() {
    bad(
        "control_rate",
        &base_with("knots = 80", "knots = 80\ncontrol_rate = 1e6"),
        &[
            "plan.control_rate = 1000000.0",
            "expected a number in [1, 100000] Hz",
        ],
    );
}

#[test]
fn replan_unknown_variant() {
    bad(
        "replan",
        &base_with("knots = 80", "knots = 80\nreplan = \"sometimes\""),
        &["plan.replan = \"sometimes\": expected one of \"round\", \"impact\", \"never\""],
    );
}

#[test]
fn goal_margin_one() {
    bad(
        "goal_margin",
        &base_with("knots = 80", "knots = 80\ngoal_margin = 1.0"),
        &["plan.goal_margin = 1.0: expected a number in [0, 1)"],
    );
}

#[test]
fn missing_task() {
    bad(
        "missing_task",
        &base_with("[task]\nduration_max = 4.0\n", ""),
        &["task: required table [task] is missing"],
    );
}

#[test]
fn duration_min_above_max() {
    bad(
        "duration_min",
        &base_with(
            "duration_max = 4.0",
            "duration_max = 4.0\nduration_min = 5.0",
        ),
        &["task.duration_min = 5.0: expected <= task.duration_max = 4.0"],
    );
}

// ----- [sequence] ----------------------------------------------------------

#[test]
fn sequence_quad_out_of_range() {
    bad(
        "seq_quad",
        &base_with("{ quad = 0, ball = 0, knot = 45 }", "{ quad = 3, ball = 0, knot = 45 }"),
        &["sequence.impacts[1].quad = 3: expected a quad index in 0..=0 (the scenario has 1 quad)"],
    );
}

#[test]
fn sequence_knot_not_interior() {
    bad(
        "seq_knot_end",
        &base_with("knot = 45", "knot = 80"),
        &["sequence.impacts[1].knot = 80: expected an interior knot in 1..=79 (plan.knots = 80)"],
    );
    bad(
        "seq_knot_zero",
        &base_with("knot = 20", "knot = 0"),
        &["sequence.impacts[0].knot = 0: expected an interior knot"],
    );
}

#[test]
fn sequence_duplicate_ball_knot() {
    bad(
        "seq_dup",
        &base_with("knot = 45", "knot = 20"),
        &[
            "sequence.impacts[1] = { quad = 0, ball = 0, knot = 20 }",
            "at most one impact per (ball, knot)",
            "sequence.impacts[0]",
        ],
    );
}

#[test]
fn sequence_over_budget() {
    bad(
        "seq_budget",
        &base_with("knots = 80", "knots = 80\nmax_impacts = 1"),
        &["sequence.impacts: expected at most plan.max_impacts = 1 impacts, got 2"],
    );
}

#[test]
fn sequence_unknown_key_in_impact() {
    bad(
        "seq_unknown",
        &base_with("knot = 20 }", "knot = 20, when = 1.0 }"),
        &["unknown key `when` in sequence.impacts[0]"],
    );
}

// ----- top level ----------------------------------------------------------------

#[test]
fn missing_balls() {
    let text = base_with(
        "[[balls]]\nstart = [-1.5, 1.0, 0.0, 0.0]\ngoal = [1.5, 1.0]\nradius = 0.05\n",
        "",
    );
    bad(
        "no_balls",
        &text,
        &["balls: expected between 1 and 16 balls", "got 0"],
    );
}

#[test]
fn too_many_quads() {
    let mut text = BASE.to_string();
    for i in 0..16 {
        text.push_str(&format!(
            "[[quads]]\nstart = [{}, 3.0, 0.0, 0.0, 0.0, 0.0]\n",
            i as f64
        ));
    }
    bad(
        "many_quads",
        &text,
        &[
            "quads: expected between 1 and 16 quads",
            "at most 16",
            "got 17",
        ],
    );
}

#[test]
fn missing_name() {
    bad(
        "no_name",
        &base_with("name = \"base\"\n", ""),
        &["name: required key is missing at the top level"],
    );
}

#[test]
fn bad_name() {
    bad(
        "bad_name",
        &base_with("name = \"base\"", "name = \"a b\""),
        &["name = \"a b\": expected a non-empty name of letters, digits, '-' and '_'"],
    );
}

#[test]
fn missing_required_key_in_ball() {
    bad(
        "no_ball_goal",
        &base_with("goal = [1.5, 1.0]\n", ""),
        &["balls[0].goal: required key is missing in table [[balls]] (balls[0])"],
    );
}

// ----- start state and goals -------------------------------------------------

#[test]
fn two_balls_overlapping() {
    bad(
        "balls_overlap",
        &base_with(
            "[task]",
            "[[balls]]\nstart = [-1.45, 1.0, 0.0, 0.0]\ngoal = [0.0, 1.0]\n[task]",
        ),
        &[
            "balls[0].start and balls[1].start overlap (signed distance -0.0500 m)",
            "expected the bodies apart",
        ],
    );
}

#[test]
fn ball_inside_quad() {
    bad(
        "ball_in_quad",
        &base_with(
            "start = [-1.5, 1.0, 0.0, 0.0]",
            "start = [-1.5, 0.4, 0.0, 0.0]",
        ),
        &["quads[0].start and balls[0].start overlap (signed distance"],
    );
}

#[test]
fn ball_below_ground() {
    bad(
        "ball_ground",
        &base_with("start = [-1.5, 1.0, 0.0, 0.0]", "start = [1.0, -0.2, 0.0, 0.0]"),
        &["balls[0].start and the ground (world.ground = 0.0) overlap (signed distance -0.2500 m)"],
    );
}

#[test]
fn quad_below_ground() {
    bad(
        "quad_ground",
        &base_with("start = [-1.5, 0.4, 0.0, 0.0, 0.0, 0.0]", "start = [-1.5, 0.01, 0.0, 0.0, 0.0, 0.0]"),
        &["quads[0].start and the ground (world.ground = 0.0) overlap (signed distance -0.0150 m)"],
    );
}

#[test]
fn goals_below_ground() {
    bad(
        "quad_goal_ground",
        &base_with(
            "goal = [1.5, 0.4, 0.0, 0.0, 0.0, 0.0]",
            "goal = [1.5, 0.0, 0.0, 0.0, 0.0, 0.0]",
        ),
        &[
            "quads[0].goal = [1.5, 0.0, 0.0, 0.0, 0.0, 0.0]",
            "above the ground (world.ground = 0.0)",
        ],
    );
    bad(
        "ball_goal_ground",
        &base_with("goal = [1.5, 1.0]", "goal = [1.5, 0.02]"),
        &[
            "balls[0].goal = [1.5, 0.02]",
            "world.ground + radius = 0.05",
        ],
    );
}

// ----- files ------------------------------------------------------------------

#[test]
fn non_existent_file() {
    let path = scratch_dir().join("does-not-exist.toml");
    let out = check(&path);
    assert_bad(
        "missing_file",
        &out,
        "does-not-exist.toml",
        &["cannot read: No such file or directory"],
    );
}

#[test]
fn toml_syntax_error() {
    bad(
        "syntax",
        &base_with("knots = 80", "knots = = 80"),
        &["TOML syntax error at line 15, column 9"],
    );
    bad(
        "unterminated",
        "name = \"abc\n",
        &["TOML syntax error at line 1"],
    );
}

// ----- the paper scenarios load ------------------------------------------------

fn good(file: &str, needles: &[&str]) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(file);
    let out = check(&path);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{file}: {stderr}");
    assert!(stdout.starts_with("ok: "), "{file}: {stdout}");
    for needle in needles {
        assert!(
            stdout.contains(needle),
            "{file}: {needle:?} missing: {stdout}"
        );
    }
}

#[test]
fn paper_single_ball_checks() {
    good(
        "paper-single-ball.toml",
        &["ok: paper-single-ball: 1 quad, 1 ball, 3 fixed impacts, T <= 4 s, N = 80"],
    );
}

#[test]
fn paper_two_by_two_checks() {
    good(
        "paper-two-by-two.toml",
        &["ok: paper-two-by-two: 2 quads, 2 balls, 6 fixed impacts, T <= 4 s, N = 80"],
    );
}

// ----- keys and tables given twice, tables of the wrong shape ------------------

#[test]
fn duplicate_key_names_the_key_and_its_table() {
    bad(
        "dup_knots",
        &base_with("knots = 80\n", "knots = 80\nknots = 90\n"),
        &[
            "line 16, column 1",
            "key `knots` is given twice in table [plan]",
        ],
    );
    bad(
        "dup_gravity",
        &base_with("gravity = 9.81\n", "gravity = 9.81\ngravity = 3.0\n"),
        &["key `gravity` is given twice in table [world]"],
    );
}

#[test]
fn a_table_defined_twice_is_named() {
    bad(
        "dup_task",
        &format!("{BASE}[task]\nduration_max = 3.0\n"),
        &["table [task] is defined twice"],
    );
}

#[test]
fn an_array_of_tables_where_a_table_is_expected() {
    bad(
        "world_array",
        &base_with("[world]", "[[world]]"),
        &["world = [[world]]: expected a table [world], got an array of tables (line 2, column 1)"],
    );
}

// ----- the sequencer's and the clearance issue's keys --------------------------

#[test]
fn contact_mode_and_margins() {
    bad(
        "contact_edge",
        &base_with("knots = 80", "knots = 80\ncontact = \"edge\""),
        &["plan.contact = \"edge\": expected one of \"free\", \"center\""],
    );
    bad(
        "contact_margin_wide",
        &base_with("knots = 80", "knots = 80\ncontact_margin = 0.3"),
        &["plan.contact_margin = 0.3: expected less than every quad's half_width (quads[0].half_width = 0.25)"],
    );
    bad(
        "clearance_negative",
        &base_with("knots = 80", "knots = 80\nclearance = -0.01"),
        &["plan.clearance = -0.01: expected a number in [0, 1] m"],
    );
    bad(
        "time_limit_zero",
        &base_with("knots = 80", "knots = 80\ntime_limit = 0"),
        &["plan.time_limit = 0.0: expected a number in (0, 86400] s"],
    );
}

#[test]
fn sequence_offset_off_the_face() {
    bad(
        "seq_offset",
        &base_with("knot = 20 }", "knot = 20, offset = 0.3 }"),
        &["sequence.impacts[0].offset = 0.3: expected a point on quad 0's top face, |offset| <= its half_width = 0.25 m"],
    );
}

#[test]
fn robustness_ranges() {
    bad(
        "trials_negative",
        &format!("{BASE}[robustness]\ntrials = -1\n"),
        &["robustness.trials = -1: expected an integer in 0..=10000"],
    );
    bad(
        "robustness_unknown",
        &format!("{BASE}[robustness]\nwind = 1.0\n"),
        &["unknown key `wind` in table [robustness]", "`trials`"],
    );
}

// ----- physical ranges -------------------------------------------------------

/// Numbers far outside the physical ranges are refused with the field, the
/// value written compactly and the range (README, "Ranges").
#[test]
fn numbers_beyond_their_physical_ranges() {
    for (case, from, to, needle) in [
        (
            "gravity_huge",
            "gravity = 9.81",
            "gravity = 1e308",
            "world.gravity = 1e308: expected a number in (0, 100] m/s²",
        ),
        (
            "ground_deep",
            "gravity = 9.81\n",
            "gravity = 9.81\nground = -1e308\n",
            "world.ground = -1e308: expected a number in [-1000, 1000] m",
        ),
        (
            "thrust_huge",
            "mass = 0.486",
            "mass = 0.486\nthrust_max = 1e300",
            "quads[0].thrust_max = 1e300: expected a number in (0, 1000] N",
        ),
        (
            "ball_far",
            "start = [-1.5, 1.0, 0.0, 0.0]",
            "start = [1e300, 1.0, 0.0, 0.0]",
            "balls[0].start[0] = 1e300: expected a number in [-1000, 1000] m",
        ),
        (
            "ball_fast",
            "start = [-1.5, 1.0, 0.0, 0.0]",
            "start = [-1.5, 1.0, 1e200, 0.0]",
            "balls[0].start[2] = 1e200: expected a number in [-100, 100] m/s",
        ),
        (
            "duration_huge",
            "duration_max = 4.0",
            "duration_max = 1e300",
            "task.duration_max = 1e300: expected a number in (0, 600] s",
        ),
        (
            "mass_tiny",
            "mass = 0.486",
            "mass = 1e-9",
            "quads[0].mass = 1e-9: expected a number in [0.001, 1000] kg",
        ),
    ] {
        bad(case, &base_with(from, to), &[needle]);
    }
}

/// The collocation's size is capped: `knots × (quads + balls) <= 1280`.
#[test]
fn knots_times_bodies_is_capped() {
    bad(
        "knots_2000",
        &base_with("knots = 80", "knots = 2000").replace("h_min = 0.005", "h_min = 0.001"),
        &["plan.knots = 2000: expected plan.knots × bodies (quads + balls = 2) <= 1280, got 4000"],
    );
}

/// A pinned offset on the face but outside `contact_margin` (0.24 on a
/// 0.25 half-width with margin 0.1) is refused by `check`: the NLP keeps
/// contacts that far inside the ends, and ran 3 s to `Infeasible`.
#[test]
fn sequence_offset_outside_the_contact_margin() {
    bad(
        "seq_offset_margin",
        &base_with("knot = 20 }", "knot = 20, offset = 0.24 }")
            .replace("knots = 80", "knots = 80\ncontact_margin = 0.1"),
        &["sequence.impacts[0].offset = 0.24: expected a point at least plan.contact_margin = 0.1 m inside the ends of quad 0's top face, |offset| <= half_width − contact_margin = 0.15 m"],
    );
    // Inside the margin it loads.
    let dir = scratch_dir();
    let path = dir.join("inside.toml");
    std::fs::write(
        &path,
        base_with("knot = 20 }", "knot = 20, offset = -0.15 }")
            .replace("knots = 80", "knots = 80\ncontact_margin = 0.1"),
    )
    .expect("write");
    let out = check(&path);
    let _ = std::fs::remove_dir_all(&dir);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A FIFO, a directory or a device given as the scenario is refused at
/// once (a FIFO used to block for ever).
#[test]
fn non_regular_files_are_refused() {
    let dir = scratch_dir();
    let out = check(&dir);
    assert_bad(
        "directory",
        &out,
        &dir.display().to_string(),
        &["cannot read: not a regular file (a directory): expected a scenario file"],
    );
    let out = check(Path::new("/dev/zero"));
    assert_bad(
        "device",
        &out,
        "/dev/zero",
        &["cannot read: not a regular file (a character device): expected a scenario file"],
    );
    let _ = std::fs::remove_dir_all(&dir);
}

// ----- [juggle] ---------------------------------------------------------------

#[test]
fn juggle_horizon_out_of_range() {
    bad(
        "juggle_horizon",
        &format!("{BASE}\n[juggle]\nhorizon = 0.0\n"),
        &["juggle.horizon = 0.0: expected a number in [0.1, 60] s"],
    );
}

#[test]
fn juggle_arena_reversed() {
    bad(
        "juggle_arena",
        &format!("{BASE}\n[juggle]\narena = [2.0, -2.0]\n"),
        &["juggle.arena = [2.0, -2.0]: expected [x_min, x_max] with x_min < x_max"],
    );
}

#[test]
fn juggle_unknown_key() {
    bad(
        "juggle_key",
        &format!("{BASE}\n[juggle]\nstations = 2\n"),
        &["unknown key `stations`"],
    );
}
