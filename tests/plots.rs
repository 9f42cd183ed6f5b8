//! `volley::plots::write_plots`: the three SVGs and the replay page.
//!
//! NOTE: `plots_of_the_two_by_two_plan` runs the optimizer (IPOPT) and the
//! closed loop on the paper's two-by-two scenario, the way `volley plan`
//! does; run it in release mode (`cargo test --release --test plots`), where
//! it takes a few seconds. The files are left in
//! `target/tmp/plots-two-by-two{,-plan-only}/` for a look.

use std::path::{Path, PathBuf};

use volley::plan::PlanDoc;
use volley::plots::{write_plots, PlotError, PLOT_FILES};
use volley::scenario::Scenario;

fn scenario() -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper-two-by-two.toml");
    volley::scenario::load(&path).expect("the scenario loads")
}

/// The plan document of `volley plan` (the library's `run_fixed`).
fn plan_doc(s: &Scenario) -> PlanDoc {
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
    run.doc
}

fn out_dir(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn check_svg(path: &Path) -> String {
    let text = read(path);
    assert!(
        text.trim_start().starts_with("<svg"),
        "{}: not an SVG",
        path.display()
    );
    assert!(
        text.trim_end().ends_with("</svg>"),
        "{}: not closed",
        path.display()
    );
    assert!(
        text.contains("<polyline") || text.contains("<path"),
        "{}: no lines",
        path.display()
    );
    assert!(!text.contains("NaN"), "{}: NaN coordinates", path.display());
    text
}

/// The replay page's embedded data.
fn replay_data(html: &str) -> serde_json::Value {
    let open = r#"<script type="application/json" id="replay-data">"#;
    let start = html.find(open).expect("embedded data") + open.len();
    let len = html[start..].find("</script>").expect("end of the data");
    serde_json::from_str(&html[start..start + len]).expect("the data is JSON")
}

fn check_replay(path: &Path, samples: usize, source: &str) -> serde_json::Value {
    let html = read(path);
    assert!(html.starts_with("<!DOCTYPE html>"));
    assert!(html.contains("<canvas"));
    assert!(
        !html.contains("http://") && !html.contains("https://"),
        "the page must not fetch anything"
    );
    assert!(
        !html.contains("<script src"),
        "the page must be self-contained"
    );
    let data = replay_data(&html);
    assert_eq!(data["source"], source);
    let t = data["frames"]["t"].as_array().expect("frames.t");
    assert_eq!(t.len(), samples, "one frame per sample");
    for body in ["quads", "balls"] {
        for series in data["frames"][body].as_array().expect("frames") {
            assert_eq!(
                series.as_array().expect("a series").len(),
                samples,
                "{body}"
            );
        }
    }
    data
}

#[test]
fn plots_of_the_two_by_two_plan() {
    // Runs the optimizer and the closed loop (release mode: a few seconds).
    let s = scenario();
    let doc = plan_doc(&s);
    let sim = doc.simulation.as_ref().expect("a simulation");
    let n_balls = s.task.model.balls.len();
    let dir = out_dir("plots-two-by-two");
    let files = write_plots(&doc, &s.task, &dir).expect("the plots are written");
    let expected: Vec<PathBuf> = PLOT_FILES.iter().map(|f| dir.join(f)).collect();
    assert_eq!(files, expected);
    for f in &files {
        assert!(f.is_file(), "{} missing", f.display());
    }

    let paths = check_svg(&files[0]);
    // Each ball's simulated path is one polyline in its colour, and its
    // planned path (dashed) many; the goal boxes are rects.
    for color in ["#1F77B4", "#D62728"] {
        let lines = paths.matches(&format!(r#"stroke="{color}""#)).count();
        assert!(lines >= 2, "ball colour {color}: {lines} strokes");
    }
    assert!(
        paths.matches("<rect").count() >= 2 * n_balls,
        "goal rectangles"
    );
    for j in 0..n_balls {
        assert!(paths.contains(&format!("goal {j}")), "goal {j} label");
        assert!(
            paths.contains(&format!("ball {j} planned")),
            "legend: ball {j} planned"
        );
        assert!(
            paths.contains(&format!("ball {j} simulated")),
            "legend: ball {j} simulated"
        );
    }
    assert!(paths.contains("x [m]") && paths.contains("y [m]"));
    let states = check_svg(&files[1]);
    for q in 0..s.task.model.quads.len() {
        for v in ["x", "y", "θ"] {
            assert!(
                states.contains(&format!("quad {q}: {v}")),
                "panel quad {q}: {v}"
            );
        }
    }
    let inputs = check_svg(&files[2]);
    assert!(inputs.contains("quad 1: u2"));

    let data = check_replay(&files[3], sim.t.len(), "simulation");
    assert_eq!(data["goals"].as_array().map(Vec::len), Some(n_balls));
    assert_eq!(
        data["planned_paths"].as_array().map(Vec::len),
        Some(n_balls)
    );

    // Plan only: the same document without its simulation.
    let mut plan_only = doc.clone();
    plan_only.simulation = None;
    plan_only.achieved = None;
    let dir = out_dir("plots-two-by-two-plan-only");
    let files = write_plots(&plan_only, &s.task, &dir).expect("plan-only plots");
    let paths = check_svg(&files[0]);
    assert!(!paths.contains("simulated"));
    let knots = doc.trajectory.as_ref().map_or(0, |t| t.t.len());
    check_replay(&files[3], knots, "plan");
}

#[test]
fn a_document_without_trajectory_or_simulation_is_refused() {
    let s = scenario();
    let doc = PlanDoc {
        format: volley::plan::PLAN_FORMAT,
        scenario: s.name.clone(),
        achieved: Some(false),
        failure: Some("nothing".into()),
        candidates: Vec::new(),
        chosen: None,
        trajectory: None,
        simulation: None,
        planning: None,
        point: None,
    };
    let dir = out_dir("plots-empty");
    match write_plots(&doc, &s.task, &dir) {
        Err(PlotError::Empty) => {}
        other => panic!("expected PlotError::Empty, got {other:?}"),
    }
    assert!(!dir.join("ball_paths.svg").exists());
}
