//! `volley evaluate`: a saved plan run in another world. The nominal world
//! reproduces `plan`'s own run bit for bit; a world the plan was not made
//! for (restitution 0.8) fails and says which impact went wrong; seeded
//! trials are reproducible; bad plans and mismatched bodies are bad input.
//! These run the optimizer: use `--release`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("volley-evaluate-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn volley(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volley"))
        .args(args)
        .output()
        .expect("volley runs")
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("written")).expect("JSON")
}

/// `volley plan` of a paper scenario into `dir/plan`; the plan document.
fn planned(dir: &Path, scenario: &str) -> (PathBuf, Value) {
    planned_from(dir, Path::new(&format!("scenarios/{scenario}.toml")))
}

/// `volley plan` of the scenario file `scenario` into `dir/plan`, which
/// must achieve it; the plan document.
fn planned_from(dir: &Path, scenario: &Path) -> (PathBuf, Value) {
    let out = dir.join("plan");
    let o = volley(&[
        "plan",
        scenario.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let path = out.join("plan.json");
    let doc = json(&path);
    (path, doc)
}

fn evaluate(plan: &Path, scenario: &Path, out: &Path, trials: usize) -> (Option<i32>, String) {
    evaluate_with(plan, scenario, out, trials, &[])
}

fn evaluate_with(
    plan: &Path,
    scenario: &Path,
    out: &Path,
    trials: usize,
    extra: &[&str],
) -> (Option<i32>, String) {
    let trials = trials.to_string();
    let mut args = vec![
        "evaluate",
        plan.to_str().expect("utf-8"),
        "--scenario",
        scenario.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
        "--trials",
        &trials,
    ];
    args.extend_from_slice(extra);
    let o = volley(&args);
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr),
    )
}

#[test]
fn the_nominal_world_reproduces_plans_own_closed_loop_run() {
    let dir = tmp("nominal");
    for name in ["paper-single-ball", "paper-two-by-two"] {
        let (plan, doc) = planned(&dir.join(name), name);
        let out = dir.join(name).join("eval");
        let (code, text) = evaluate(&plan, Path::new(&format!("scenarios/{name}.toml")), &out, 1);
        assert_eq!(code, Some(0), "{text}");
        let ev = json(&out.join("evaluation.json"));
        assert_eq!(ev["format"], "volley-evaluation/1");
        assert_eq!(ev["plan"], name);
        assert_eq!(ev["achieved"], 1);
        let t = &ev["trials"][0];
        assert_eq!(t["achieved"], true);
        // Bit for bit: the same ball errors, the same impacts.
        assert_eq!(t["ball_errors"], doc["simulation"]["ball_errors"]);
        let impacts = doc["simulation"]["events"]
            .as_array()
            .expect("events")
            .iter()
            .filter(|e| e["kind"] == "quad-ball")
            .count();
        assert_eq!(t["impacts"], impacts);
    }
}

/// Re-planning blind (with the restitution the plan was made for), a
/// world with restitution 0.8 fails and names the impact that went most
/// wrong; with the restitution identified from the ball's first impact
/// (the default), the same world is achieved.
#[test]
fn a_world_with_restitution_0_8_fails_and_says_which_impact_went_wrong() {
    let dir = tmp("e08");
    let (plan, _) = planned(&dir, "paper-single-ball");
    let text = std::fs::read_to_string("scenarios/paper-single-ball.toml").expect("scenario");
    let world = dir.join("e08.toml");
    std::fs::write(
        &world,
        text.replace("[task]", "[ball_defaults]\nrestitution = 0.8\n\n[task]"),
    )
    .expect("write");
    let out = dir.join("eval");
    let (code, text) = evaluate_with(&plan, &world, &out, 1, &["--blind"]);
    assert_eq!(code, Some(1), "{text}");
    let ev = json(&out.join("evaluation.json"));
    let failure = ev["trials"][0]["failure"].as_str().expect("a failure");
    assert!(
        failure.contains("the impact that went most wrong: quad 0 on ball 0 at t = "),
        "{failure}"
    );
    assert!(failure.contains("off its planned velocity"), "{failure}");
    let identified = dir.join("identified");
    let (code, text) = evaluate(&plan, &world, &identified, 1);
    assert_eq!(code, Some(0), "{text}");
    let ev = json(&identified.join("evaluation.json"));
    assert_eq!(ev["trials"][0]["achieved"], true);
}

/// `v` without its `seconds` keys, at any depth.
fn without_seconds(v: &serde_json::Value) -> serde_json::Value {
    match v {
        serde_json::Value::Object(m) => serde_json::Value::Object(
            m.iter()
                .filter(|(k, _)| k.as_str() != "seconds")
                .map(|(k, v)| (k.clone(), without_seconds(v)))
                .collect(),
        ),
        serde_json::Value::Array(a) => {
            serde_json::Value::Array(a.iter().map(without_seconds).collect())
        }
        other => other.clone(),
    }
}

#[test]
fn seeded_trials_are_reproducible_and_seeds_differ() {
    let dir = tmp("seeds");
    let (plan, _) = planned(&dir, "paper-single-ball");
    let text = std::fs::read_to_string("scenarios/paper-single-ball.toml").expect("scenario");
    let run = |seed: u64, tag: &str| {
        let world = dir.join(format!("{tag}.toml"));
        std::fs::write(&world, format!("{text}\n[robustness]\nseed = {seed}\n")).expect("write");
        let out = dir.join(tag);
        let (code, text) = evaluate(&plan, &world, &out, 6);
        let doc = json(&out.join("evaluation.json"));
        // The exit status is the document's verdict: 0 only when every
        // trial achieved the task.
        let all = doc["achieved"].as_u64() == Some(6);
        assert_eq!(code, Some(if all { 0 } else { 1 }), "{text}");
        doc
    };
    let (a, b, c) = (run(11, "a"), run(11, "b"), run(12, "c"));
    // Wall-clock seconds (each trial's, each re-plan's) are measured, not
    // drawn: everything else is the same.
    assert_eq!(
        without_seconds(&a["trials"]),
        without_seconds(&b["trials"]),
        "the same seed, the same outcomes"
    );
    let seeds: Vec<u64> = a["trials"]
        .as_array()
        .expect("trials")
        .iter()
        .map(|t| t["seed"].as_u64().expect("seed"))
        .collect();
    assert_eq!(seeds, (11..17).collect::<Vec<_>>());
    assert_ne!(
        a["trials"][0]["ball_errors"], c["trials"][0]["ball_errors"],
        "different seeds, different worlds"
    );
    // Trial k of seed s is the world of seed s + k: any trial re-runs alone.
    assert_eq!(
        without_seconds(&a["trials"][1]),
        without_seconds(&c["trials"][0])
    );
    let n = a["trials"].as_array().map_or(0, Vec::len);
    let k = a["achieved"].as_u64().expect("achieved") as usize;
    assert!((a["rate"].as_f64().expect("rate") - k as f64 / n as f64).abs() < 1e-15);
}

#[test]
fn bad_plans_and_mismatched_bodies_are_bad_input() {
    let dir = tmp("bad");
    let (plan, _) = planned(&dir, "paper-single-ball");
    let out = dir.join("never");
    // Not a plan.
    let notes = dir.join("notes.json");
    std::fs::write(&notes, "{\"format\": \"volley-simulation/1\"}").expect("write");
    let (code, text) = evaluate(
        &notes,
        Path::new("scenarios/paper-single-ball.toml"),
        &out,
        1,
    );
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("notes.json: not a volley plan: format = \"volley-simulation/1\""),
        "{text}"
    );
    let garbage = dir.join("garbage.json");
    std::fs::write(&garbage, "[1, 2").expect("write");
    let (code, text) = evaluate(
        &garbage,
        Path::new("scenarios/paper-single-ball.toml"),
        &out,
        1,
    );
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("garbage.json: not a volley plan: not JSON"),
        "{text}"
    );
    // Other bodies.
    let (code, text) = evaluate(&plan, Path::new("scenarios/paper-two-by-two.toml"), &out, 1);
    assert_eq!(code, Some(2), "{text}");
    assert!(
        text.contains("its bodies do not match")
            && text.contains("the plan has 1 quads and 1 balls, the scenario 2 and 2"),
        "{text}"
    );
    assert!(!out.exists(), "nothing written");
}

/// Regression: `evaluate` refused every plan whose solve had added
/// clearance groups ("its trajectory, point and sequence do not fit its
/// planning settings"): their separating lines are part of the point.
#[test]
fn a_plan_with_clearance_groups_is_evaluated() {
    let dir = tmp("groups");
    let text = std::fs::read_to_string("scenarios/clearance-ball-swap.toml").expect("scenario");
    let scenario = dir.join("swap.toml");
    std::fs::write(&scenario, format!("{text}\n[robustness]\ntrials = 0\n")).expect("write");
    let (plan, doc) = planned_from(&dir, &scenario);
    let groups = doc["point"]["groups"].as_array().map_or(0, Vec::len);
    assert!(groups > 0, "the plan has clearance groups");
    let eval = dir.join("eval");
    let (code, text) = evaluate(&plan, &scenario, &eval, 1);
    assert_eq!(code, Some(0), "{text}");
    let ev = json(&eval.join("evaluation.json"));
    assert_eq!(
        ev["trials"][0]["ball_errors"],
        doc["simulation"]["ball_errors"]
    );
}
