//! `volley::plots::write_plots`: the five SVGs and the replay page, read
//! back as a reader would (elements, attributes, numbers), not merely
//! checked to exist.
//!
//! NOTE: the tests run the optimizer (IPOPT) and the closed loop on the
//! paper's two-by-two scenario once, the way `volley plan` does; run them in
//! release mode (`cargo test --release -p volley --test plots`), where it
//! takes about a second. The files are left in
//! `target/tmp/plots-two-by-two{,-plan-only}/` for a look.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use volley::plan::FixedRun;
use volley::plots::{write_plots, PlotError, PlotInput, PlotRun, PLOT_FILES};
use volley::scenario::Scenario;

#[path = "support/svg_reader.rs"]
mod svg_reader;
use svg_reader::{from_px, hue_gap, to_px, El, Svg};

fn scenario() -> &'static Scenario {
    static S: OnceLock<Scenario> = OnceLock::new();
    S.get_or_init(|| {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-two-by-two.toml");
        volley::scenario::load(&path).expect("the scenario loads")
    })
}

/// `volley plan`'s run of the two-by-two task (the library's `run_fixed`).
fn fixed() -> &'static FixedRun {
    static RUN: OnceLock<FixedRun> = OnceLock::new();
    RUN.get_or_init(|| {
        let s = scenario();
        let seq = s.sequence.clone().expect("a fixed sequence");
        let run = volley::plan::run_fixed(
            s,
            &seq,
            &trajopt::IpoptSettings::default(),
            false,
            std::time::Instant::now(),
        )
        .expect("the NLP and the closed loop run");
        assert!(run.outcome.solved(), "{:?}", run.doc.failure);
        assert!(run.run.is_some(), "a closed-loop run");
        run
    })
}

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The figures of the full run, written once.
fn figures() -> &'static (PathBuf, Vec<PathBuf>) {
    static FILES: OnceLock<(PathBuf, Vec<PathBuf>)> = OnceLock::new();
    FILES.get_or_init(|| {
        let dir = out_dir("plots-two-by-two");
        let input = PlotInput::of_fixed(&scenario().task, fixed());
        let files = write_plots(&input, &dir).expect("the plots are written");
        (dir, files)
    })
}

fn figure(name: &str) -> Svg {
    let (dir, _) = figures();
    Svg::parse(&read(&dir.join(name)))
}

// ---------------------------------------------------------------------------

#[test]
fn files_are_written_in_order() {
    let (dir, files) = figures();
    let expected: Vec<PathBuf> = PLOT_FILES.iter().map(|f| dir.join(f)).collect();
    assert_eq!(files, &expected);
    for f in files {
        assert!(f.is_file(), "{} missing", f.display());
    }
    for name in PLOT_FILES.iter().filter(|f| f.ends_with(".svg")) {
        // Parses, balanced, every number finite.
        let svg = figure(name);
        assert!(!svg.all("polyline", "").is_empty(), "{name}: no lines");
    }
    let leftovers: Vec<_> = std::fs::read_dir(dir)
        .expect("the directory")
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().ends_with(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
}

#[test]
fn ball_paths_hold_the_simulated_samples_to_a_thousandth_of_a_pixel() {
    let svg = figure("ball_paths.svg");
    let sim = fixed().doc.simulation.as_ref().expect("a simulation");
    for j in 0..scenario().task.model.balls.len() {
        let line = svg
            .plotted("polyline", "simulated")
            .into_iter()
            .find(|e| e.has_class(&format!("ball-{j}")))
            .expect("a simulated path");
        let (sx, sy) = line.scales();
        let pts = line.points();
        // Every sample is a vertex, in order, to 0.0006 px (three decimals).
        let mut k = 0;
        for x in &sim.balls[j] {
            let want = (to_px(&sx, x[0]), to_px(&sy, x[1]));
            while k < pts.len()
                && ((pts[k].0 - want.0).abs() > 6e-4 || (pts[k].1 - want.1).abs() > 6e-4)
            {
                k += 1;
            }
            assert!(
                k < pts.len(),
                "ball {j}: sample {x:?} not on its path at {want:?}"
            );
        }
        // Not rounded to whole pixels (a ball may fall straight down, at
        // one x throughout: either coordinate counts).
        let fractional = pts
            .iter()
            .filter(|p| p.0.fract() != 0.0 || p.1.fract() != 0.0)
            .count();
        assert!(
            fractional * 10 > pts.len() * 9,
            "coordinates rounded to pixels"
        );
    }
}

/// Planned and simulated lines differ in dash and in width (greyscale).
fn check_line_kinds(svg: &Svg, name: &str) {
    let plan = svg.plotted("polyline", "plan");
    let sim = svg.plotted("polyline", "simulated");
    assert!(!plan.is_empty() && !sim.is_empty(), "{name}: both kinds");
    for p in &plan {
        assert!(
            !p.attr("stroke-dasharray").is_empty(),
            "{name}: a plan line is dashed"
        );
    }
    for s in &sim {
        assert!(
            s.attr("stroke-dasharray").is_empty(),
            "{name}: a simulated line is solid"
        );
    }
    let pw = plan
        .iter()
        .map(|e| e.num("stroke-width"))
        .fold(0.0, f64::max);
    let sw = sim
        .iter()
        .map(|e| e.num("stroke-width"))
        .fold(f64::INFINITY, f64::min);
    assert!(
        sw >= 2.0 * pw,
        "{name}: simulated ({sw}) wider than planned ({pw})"
    );
    // The plan is drawn over the simulation, so its dashes show.
    let first_plan = svg
        .els
        .iter()
        .position(|e| e.has_class("plan") && e.frame.is_some());
    let last_sim = svg
        .els
        .iter()
        .rposition(|e| e.has_class("simulated") && e.frame.is_some());
    if let (Some(p), Some(s)) = (first_plan, last_sim) {
        if name == "ball_paths.svg" {
            assert!(p > s, "{name}: planned lines under the simulated ones");
        }
    }
    // The legend shows both, with the same patterns.
    let keys = svg.all("polyline", "key");
    assert!(keys
        .iter()
        .any(|k| k.attr("stroke-dasharray") == plan[0].attr("stroke-dasharray")));
    assert!(keys.iter().any(|k| k.attr("stroke-dasharray").is_empty()
        && k.num("stroke-width") == sim[0].num("stroke-width")));
}

#[test]
fn planned_and_simulated_differ_in_dash_and_width() {
    for name in ["ball_paths.svg", "quad_states.svg", "inputs.svg"] {
        check_line_kinds(&figure(name), name);
    }
    // After re-plans, the reference followed has a third pattern.
    let states = figure("quad_states.svg");
    let followed = states.plotted("polyline", "followed");
    let replans = fixed().run.as_ref().map_or(0, |r| r.replans.len());
    assert!(replans > 0, "the paper task re-plans");
    assert_eq!(
        followed.len(),
        2 * 3 * (replans + 1),
        "a segment per plan per panel"
    );
    let plan = states.plotted("polyline", "plan");
    assert_ne!(
        followed[0].attr("stroke-dasharray"),
        plan[0].attr("stroke-dasharray")
    );
}

#[test]
fn each_agent_has_one_colour_family_everywhere() {
    let paths = figure("ball_paths.svg");
    let n_balls = scenario().task.model.balls.len();
    // The stroke of the first plotted element with both classes.
    let stroke = |svg: &Svg, a: &str, b: &str| -> String {
        svg.els
            .iter()
            .find(|e| e.frame.is_some() && e.has_class(a) && e.has_class(b))
            .map(|e| e.attr("stroke").to_owned())
            .unwrap_or_else(|| panic!("an element of classes {a} {b}"))
    };
    let quad0 = paths.plotted("polygon", "quad-0")[0]
        .attr("stroke")
        .to_owned();
    let quad1 = paths.plotted("polygon", "quad-1")[0]
        .attr("stroke")
        .to_owned();
    assert!(
        hue_gap(&quad0, &quad1) > 60.0,
        "quads {quad0} and {quad1} apart"
    );
    let replay = read(&figures().0.join("replay.html"));
    let data = replay_data(&replay);
    for j in 0..n_balls {
        let ball = stroke(&paths, &format!("ball-{j}"), "simulated");
        let planned = stroke(&paths, &format!("ball-{j}"), "plan");
        let goal = paths
            .one("rect", &format!("goal-{j}"))
            .attr("stroke")
            .to_owned();
        assert_eq!(
            ball, planned,
            "ball {j}: one colour for plan and simulation"
        );
        assert_eq!(goal, ball, "goal {j} in ball {j}'s colour");
        // In the two-by-two task quad j carries ball j.
        let quad = [&quad0, &quad1][j];
        assert!(
            hue_gap(&ball, quad) < 12.0,
            "ball {j} {ball} in quad {j}'s family {quad}"
        );
        assert_ne!(&ball, quad, "a lighter shade than its quad");
        // The same colours in the other figures and the replay.
        let strobe = figure("strobe.svg");
        assert_eq!(stroke(&strobe, &format!("ball-{j}"), "path"), ball);
        let tracking = figure("tracking.svg");
        assert_eq!(stroke(&tracking, &format!("ball-{j}"), "error"), ball);
        assert_eq!(data["balls"][j]["color"], ball.as_str());
        assert_eq!(data["goals"][j]["color"], ball.as_str());
    }
    assert_eq!(data["quads"][0]["color"], quad0.as_str());
    let states = figure("quad_states.svg");
    assert_eq!(stroke(&states, "quad-1", "simulated"), quad1);
    // The legend names each agent's family.
    for j in 0..n_balls {
        assert!(paths
            .texts()
            .iter()
            .any(|t| t.text == format!("quad {j}, ball {j}, goal {j}")));
    }
}

#[test]
fn labels_overlap_no_goal_box() {
    // Ball 1 starts inside goal 0's box in this task.
    let svg = figure("ball_paths.svg");
    let boxes: Vec<(f64, f64, f64, f64)> = svg
        .plotted("rect", "goal")
        .iter()
        .map(|r| {
            let (x, y) = (r.num("x"), r.num("y"));
            (x, y, x + r.num("width"), y + r.num("height"))
        })
        .collect();
    let labels: Vec<&El> = svg
        .texts()
        .into_iter()
        .filter(|t| {
            t.frame.is_some() && (t.text.starts_with("ball ") || t.text.starts_with("goal "))
        })
        .collect();
    assert_eq!(
        labels.len(),
        2 * boxes.len(),
        "every ball and goal labelled"
    );
    let bbox = |t: &El| {
        let size = t.num("font-size");
        let (x, y) = (t.num("x"), t.num("y"));
        (
            x,
            y - 0.8 * size,
            x + t.text.chars().count() as f64 * size * 0.55,
            y,
        )
    };
    for t in &labels {
        let a = bbox(t);
        for b in &boxes {
            let overlap = a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
            assert!(
                !overlap,
                "label {:?} at {a:?} overlaps the goal box {b:?}",
                t.text
            );
        }
        for u in &labels {
            if std::ptr::eq(*t, *u) {
                continue;
            }
            let b = bbox(u);
            let overlap = a.0 < b.2 && b.0 < a.2 && a.1 < b.3 && b.1 < a.3;
            assert!(!overlap, "labels {:?} and {:?} overlap", t.text, u.text);
        }
    }
}

#[test]
fn inputs_axes_fit_the_data_and_keep_the_steps_visible() {
    let svg = figure("inputs.svg");
    let q = &scenario().task.model.quads[0];
    let panels = svg.all("g", "panel");
    assert_eq!(panels.len(), 4, "u1, u2 of two quads");
    for p in panels {
        let y: Vec<f64> = p
            .attr("data-y")
            .split(' ')
            .map(|v| v.parse().expect("y"))
            .collect();
        assert!(
            y[1] - y[0] < 0.5 * q.thrust_max,
            "the y axis {y:?} spans the data, not the bound"
        );
    }
    // No knot dots hide the held steps.
    assert!(
        svg.plotted("circle", "").is_empty(),
        "no markers on the lines"
    );
    // The held input is a staircase: consecutive vertices share x or y.
    let sim = svg.plotted("polyline", "simulated");
    let pts = sim[0].points();
    let stairs = pts
        .windows(2)
        .all(|w| (w[0].0 - w[1].0).abs() < 1e-9 || (w[0].1 - w[1].1).abs() < 1e-9);
    assert!(stairs, "the simulated input is held");
}

#[test]
fn impacts_and_replans_are_marked_apart() {
    let f = fixed();
    let run = f.run.as_ref().expect("a run");
    let svg = figure("quad_states.svg");
    let panels = svg.all("g", "panel").len();
    let planned = svg.plotted("polygon", "planned-impact");
    let replans = svg.plotted("polygon", "replan");
    let simulated = svg.plotted("polyline", "simulated-impact");
    // Each quad's three impacts in each of its three panels.
    assert_eq!(simulated.len(), 3 * 6, "simulated impacts");
    assert_eq!(planned.len(), 3 * 6, "planned impacts");
    assert_eq!(replans.len(), panels * run.replans.len(), "re-plans");
    // Triangles on the top edge, diamonds on the bottom edge: never on top
    // of each other, however close in time.
    for m in &planned {
        let (_, sy) = m.scales();
        let top = sy[3];
        assert!(
            m.points().iter().all(|p| p.1 - top < 12.0),
            "planned impact at the top"
        );
    }
    for m in &replans {
        let (_, sy) = m.scales();
        let bottom = sy[2];
        assert!(
            m.points().iter().all(|p| bottom - p.1 < 12.0),
            "re-plan at the bottom"
        );
    }
    // The legend glyphs are the plot's shapes.
    let keys = svg.all("polygon", "key");
    assert!(keys.len() >= 2, "triangle and diamond in the legend");
}

#[test]
fn tracking_error_restarts_at_each_replan_that_took_effect() {
    let f = fixed();
    let run = f.run.as_ref().expect("a run");
    let svg = figure("tracking.svg");
    let (nq, nb) = (
        scenario().task.model.quads.len(),
        scenario().task.model.balls.len(),
    );
    assert_eq!(svg.all("g", "panel").len(), 3 * nq + 2 * nb);
    let solved = run
        .replans
        .iter()
        .filter(|r| r.trajectory.is_some())
        .count();
    for i in 0..nq {
        let segs: Vec<&El> = svg
            .plotted("polyline", "error")
            .into_iter()
            .filter(|e| e.has_class(&format!("quad-{i}")))
            .collect();
        assert_eq!(
            segs.len(),
            3 * (solved + 1),
            "quad {i}: a segment per plan, per panel"
        );
        for s in segs {
            let (sx, sy) = s.scales();
            let (t, v) = s.points()[0];
            let (t, v) = (from_px(&sx, t), from_px(&sy, v));
            // Each plan starts at the simulated state: zero error (mm) at
            // its start, to the drawing's precision.
            let tol = 2e-3 * (sy[1] - sy[0]).abs() / (sy[3] - sy[2]).abs() + 1e-6;
            assert!(v.abs() < tol.max(1e-3), "quad {i}: error {v} mm at t = {t}");
        }
        // Beside it, simulated minus the first plan, which does not restart.
        let first = svg
            .plotted("polyline", "error-first")
            .into_iter()
            .filter(|e| e.has_class(&format!("quad-{i}")))
            .count();
        assert_eq!(first, 3);
    }
    assert!(svg.text.contains("Δθ [mrad]") && svg.text.contains("ball 1: y"));
}

#[test]
fn strobe_shows_every_impact_and_regular_poses() {
    let f = fixed();
    let sim = f.doc.simulation.as_ref().expect("a simulation");
    let svg = figure("strobe.svg");
    let poses = svg.all("g", "pose");
    let group = &svg.all("g", "poses")[0];
    assert_eq!(group.num("data-count") as usize, poses.len());
    let step = group.num("data-step");
    let impacts: Vec<f64> = sim
        .events
        .iter()
        .filter(|e| e.kind == sim::hybrid::EventKind::QuadBall)
        .map(|e| e.t)
        .collect();
    let at_impacts: Vec<f64> = poses
        .iter()
        .filter(|p| p.has_class("impact"))
        .map(|p| p.num("data-t"))
        .collect();
    assert_eq!(at_impacts.len(), impacts.len());
    for t in &impacts {
        assert!(
            at_impacts.iter().any(|a| (a - t).abs() < 1e-12),
            "a pose at the impact at {t}"
        );
    }
    let regular: Vec<f64> = poses
        .iter()
        .filter(|p| p.has_class("interval"))
        .map(|p| p.num("data-t"))
        .collect();
    let t_end = sim.t.last().copied().unwrap_or(0.0);
    let expected = (0..=((t_end / step).floor() as usize))
        .map(|k| k as f64 * step)
        .filter(|t| impacts.iter().all(|i| (i - t).abs() > 0.3 * step))
        .count();
    assert_eq!(regular.len(), expected, "a pose every {step} s");
    assert!(
        (3..=14).contains(&regular.len()),
        "{} regular poses",
        regular.len()
    );
    // Every pose shows every body, fading in with time.
    let n = scenario().task.model.quads.len();
    let opacity: Vec<f64> = svg
        .all("polygon", "quad-0")
        .iter()
        .filter(|e| e.groups.iter().any(|g| g.contains("pose")))
        .map(|e| {
            e.attrs
                .get("stroke-opacity")
                .map_or(1.0, |v| v.parse().expect("opacity"))
        })
        .collect();
    assert_eq!(opacity.len(), poses.len());
    assert!(
        opacity.windows(2).all(|w| w[1] >= w[0]),
        "later poses darker"
    );
    assert!(opacity[0] < 0.5);
    assert_eq!(svg.all("polygon", "quad").len(), n * poses.len());
}

/// The replay page's embedded data.
fn replay_data(html: &str) -> serde_json::Value {
    let open = r#"<script type="application/json" id="replay-data">"#;
    let start = html.find(open).expect("embedded data") + open.len();
    let len = html[start..].find("</script>").expect("end of the data");
    serde_json::from_str(&html[start..start + len]).expect("the data is JSON")
}

#[test]
fn the_replay_is_one_self_contained_page_with_the_run_to_a_micrometre() {
    let f = fixed();
    let sim = f.doc.simulation.as_ref().expect("a simulation");
    let html = read(&figures().0.join("replay.html"));
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "nothing fetched"
    );
    assert!(
        !html.contains("<script src") && !html.contains("<link"),
        "self-contained"
    );
    let data = replay_data(&html);
    assert_eq!(data["source"], "simulation");
    assert_eq!(data["dt"], 1.0 / scenario().plan.control_rate);
    let t = data["frames"]["t"].as_array().expect("frames.t");
    assert_eq!(t.len(), sim.t.len(), "one frame per sample");
    for (j, series) in data["frames"]["balls"]
        .as_array()
        .expect("balls")
        .iter()
        .enumerate()
    {
        for (k, x) in series.as_array().expect("a series").iter().enumerate() {
            for c in 0..2 {
                let v = x[c].as_f64().expect("a number");
                assert!(
                    (v - sim.balls[j][k][c]).abs() <= 5.1e-7,
                    "ball {j} frame {k}"
                );
            }
        }
    }
    let ghosts = data["frames"]["ghosts"].as_array().expect("ghosts");
    assert_eq!(ghosts.len(), 2, "a planned quad per quad");
    assert_eq!(
        data["replans"].as_array().map(Vec::len),
        f.run.as_ref().map(|r| r.replans.len())
    );
    // The page itself: legend, units, the step and loop controls.
    for needle in [
        "id=\"legend\"",
        "x [m]",
        "y [m]",
        "id=\"loop\"",
        "ArrowRight",
        "replaceState",
        "devicePixelRatio",
    ] {
        assert!(html.contains(needle), "the page has {needle}");
    }
}

#[test]
fn plan_only_figures_show_the_plan() {
    let s = scenario();
    let f = fixed();
    let input = PlotInput {
        run: None,
        achieved: None,
        ..PlotInput::of_fixed(&s.task, f)
    };
    let dir = out_dir("plots-two-by-two-plan-only");
    let files = write_plots(&input, &dir).expect("plan-only plots");
    let paths = Svg::parse(&read(&files[0]));
    assert!(paths.plotted("polyline", "simulated").is_empty());
    assert_eq!(
        paths.plotted("polyline", "plan").len(),
        s.task.model.balls.len()
    );
    assert!(paths.text.contains("plan only"));
    let tracking = read(&files[3]);
    assert!(tracking.contains("No closed-loop run"));
    let strobe = Svg::parse(&read(&files[4]));
    assert!(
        !strobe.all("g", "impact").is_empty(),
        "poses at the planned impacts"
    );
    let data = replay_data(&read(&files[5]));
    assert_eq!(data["source"], "plan");
    let t_end = f
        .doc
        .trajectory
        .as_ref()
        .and_then(|t| t.t.last().copied())
        .expect("T");
    let frames = data["frames"]["t"].as_array().map_or(0, Vec::len);
    assert_eq!(
        frames,
        (t_end / 0.005).ceil() as usize + 1,
        "frames at the control period"
    );
}

#[test]
fn an_input_with_neither_plan_nor_run_is_refused() {
    let s = scenario();
    let input = PlotInput {
        name: "empty",
        task: &s.task,
        plan: None,
        run: None,
        achieved: Some(false),
        failure: Some("nothing"),
    };
    let dir = out_dir("plots-empty");
    match write_plots(&input, &dir) {
        Err(PlotError::Empty) => {}
        other => panic!("expected PlotError::Empty, got {other:?}"),
    }
    assert!(!dir.exists());
}

#[test]
fn a_ragged_trajectory_is_refused_by_name() {
    let s = scenario();
    let mut plan = fixed().doc.trajectory.clone().expect("a trajectory");
    plan.balls[1].pop();
    let input = PlotInput {
        name: "ragged",
        task: &s.task,
        plan: Some(&plan),
        run: None,
        achieved: None,
        failure: None,
    };
    let dir = out_dir("plots-ragged");
    match write_plots(&input, &dir) {
        Err(PlotError::Shape { field, .. }) => assert_eq!(field, "trajectory.balls[1]"),
        other => panic!("expected PlotError::Shape, got {other:?}"),
    }
    assert!(!dir.exists(), "nothing written");
}

/// Issue 17: plotting looped forever in the axis-tick computation on huge
/// values (gravity 1e308). Every figure of a run scaled to ±1e300 must be
/// written promptly, with finite numbers only.
#[test]
fn plotting_huge_values_ends_with_finite_files() {
    let s = scenario();
    let f = fixed();
    let mut task = s.task.clone();
    task.model.world.gravity = 1e308;
    task.model.world.ground = -1e308;
    let mut plan = f.doc.trajectory.clone().expect("a trajectory");
    for b in plan.balls.iter_mut().flatten() {
        b[0] *= 1e300;
    }
    let mut run = f.run.clone().expect("a run");
    for q in run.log.quads.iter_mut().flatten() {
        q[1] *= 1e300;
    }
    for u in run.log.inputs.iter_mut().flatten() {
        u[0] = f64::MAX;
    }
    let settings = control::LoopSettings::default();
    let (tx, rx) = std::sync::mpsc::channel();
    let dir = out_dir("plots-huge");
    let worker = dir.clone();
    std::thread::spawn(move || {
        let input = PlotInput {
            name: "huge",
            task: &task,
            plan: Some(&plan),
            run: Some(PlotRun {
                run: &run,
                settings: &settings,
            }),
            achieved: Some(false),
            failure: None,
        };
        let _ = tx.send(write_plots(&input, &worker).map(|f| f.len()));
    });
    let written = rx
        .recv_timeout(std::time::Duration::from_secs(60))
        .expect("plotting ends")
        .expect("plots written");
    assert_eq!(written, PLOT_FILES.len());
    for name in PLOT_FILES.iter().filter(|f| f.ends_with(".svg")) {
        Svg::parse(&read(&dir.join(name)));
    }
}
