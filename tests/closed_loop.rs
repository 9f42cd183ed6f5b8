//! `volley plan` end to end: the seed paper's tasks are achieved in closed
//! loop, robustly to perturbed starts, and failures are reported.
//! These run the optimizer: use `--release`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_volley")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("volley-closed-loop-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn plan(scenario: &Path, out: &Path) -> (i32, Value, String) {
    let o = Command::new(bin())
        .arg("plan")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&o.stdout).to_string();
    let text = std::fs::read_to_string(out.join("plan.json")).expect("plan.json written");
    let doc: Value = serde_json::from_str(&text).expect("valid JSON");
    assert_honest(&doc);
    (o.status.code().unwrap_or(-1), doc, stdout)
}

/// No candidate is "solved" (or "solved_acceptable") while a clearance or
/// separation of its plan is unmet (issue 25): such a plan is
/// `clearance_unmet`, with its shortfall.
fn assert_honest(doc: &Value) {
    for c in doc["candidates"].as_array().expect("candidates") {
        let nlp = &c["nlp"];
        let status = nlp["status"].as_str().unwrap_or("not run");
        let short = &nlp["clearance_shortfall"];
        if status == "solved" || status == "solved_acceptable" {
            assert!(
                short.is_null(),
                "{status} with a clearance short by {short}: {c}"
            );
        }
        if status == "clearance_unmet" {
            assert!(f(short) > 0.0, "{c}");
        }
    }
}

fn f(v: &Value) -> f64 {
    v.as_f64().expect("number")
}

fn state(v: &Value) -> Vec<f64> {
    v.as_array().expect("array").iter().map(f).collect()
}

/// Checks the run of a plan document against physics.md and the scenario's
/// goals (recomputed here), and returns the final ball errors.
fn check_run(doc: &Value, goals: &[(f64, f64, f64)], planned: usize) -> Vec<f64> {
    let sim = &doc["simulation"];
    let events = sim["events"].as_array().expect("events");
    let (mq, iq, mb) = (0.486, 0.00383, 0.05);
    let mut impacts = 0;
    for e in events {
        assert_eq!(
            e["kind"], "quad-ball",
            "only planned quad-ball contacts: {e}"
        );
        impacts += 1;
        let (q0, b0) = (state(&e["pre"][0]), state(&e["pre"][1]));
        let (q1, b1) = (state(&e["post"][0]), state(&e["post"][1]));
        let p = |q: &[f64], b: &[f64]| (mq * q[3] + mb * b[2], mq * q[4] + mb * b[3]);
        let l = |q: &[f64], b: &[f64]| {
            mq * (q[0] * q[4] - q[1] * q[3]) + iq * q[5] + mb * (b[0] * b[3] - b[1] * b[2])
        };
        let ke = |q: &[f64], b: &[f64]| {
            0.5 * mq * (q[3] * q[3] + q[4] * q[4])
                + 0.5 * iq * q[5] * q[5]
                + 0.5 * mb * (b[2] * b[2] + b[3] * b[3])
        };
        let (pa, pb) = (p(&q0, &b0), p(&q1, &b1));
        assert!(
            (pa.0 - pb.0).abs() < 1e-9 && (pa.1 - pb.1).abs() < 1e-9,
            "momentum at {e}"
        );
        assert!((l(&q0, &b0) - l(&q1, &b1)).abs() < 1e-9, "angular momentum");
        assert!(
            (ke(&q0, &b0) - ke(&q1, &b1)).abs() < 1e-9 * ke(&q0, &b0),
            "energy"
        );
        assert!(f(&e["distance"]).abs() < 1e-8);
    }
    assert_eq!(impacts, planned, "every planned impact happened, no other");
    let balls = sim["balls"].as_array().expect("balls");
    let mut errors = Vec::new();
    for (j, ball) in balls.iter().enumerate() {
        let last = state(ball.as_array().expect("samples").last().expect("sample"));
        let (gx, gy, tol) = goals[j];
        assert!(
            (last[0] - gx).abs() <= tol && (last[1] - gy).abs() <= tol,
            "ball {j} ends at {last:?}"
        );
        errors.push(((last[0] - gx).powi(2) + (last[1] - gy).powi(2)).sqrt());
        let reported = f(&sim["ball_errors"][j]);
        assert!((reported - errors[j]).abs() < 1e-9);
    }
    // Inputs within the rotor limits at every sample.
    for quad in sim["inputs"].as_array().expect("inputs") {
        for u in quad.as_array().expect("samples") {
            for v in state(u) {
                assert!((0.0..=6.0).contains(&v));
            }
        }
    }
    errors
}

#[test]
fn paper_single_ball_is_achieved_in_closed_loop() {
    let out = tmp("single");
    let (code, doc, stdout) = plan(Path::new("scenarios/paper-single-ball.toml"), &out);
    assert_eq!(code, 0, "{stdout}");
    assert_eq!(doc["format"], "volley-plan/1");
    assert_eq!(doc["achieved"], true);
    assert_eq!(doc["candidates"][0]["achieved"], true);
    assert_eq!(doc["candidates"][0]["source"], "fixed");
    assert!(doc["failure"].is_null());
    check_run(&doc, &[(1.5, 1.0, 0.05)], 3);
    let replans = doc["simulation"]["replans"].as_array().expect("replans");
    assert!(!replans.is_empty(), "round re-planning happened");
    assert!(replans.iter().all(|r| r["status"] == "solved"));
}

#[test]
fn paper_two_by_two_is_achieved_in_closed_loop() {
    let out = tmp("two");
    let (code, doc, stdout) = plan(Path::new("scenarios/paper-two-by-two.toml"), &out);
    assert_eq!(code, 0, "{stdout}");
    assert_eq!(doc["achieved"], true);
    check_run(&doc, &[(0.0, 1.0, 0.05), (1.5, 1.0, 0.05)], 6);
}

fn perturbed(dx: f64, dy: f64, replan: &str, margin: f64) -> String {
    let text = std::fs::read_to_string("scenarios/paper-single-ball.toml").expect("scenario");
    let text = text.replace(
        "start = [-1.5, 1.0, 0.0, 0.0]",
        &format!("start = [{}, {}, 0.0, 0.0]", -1.5 + dx, 1.0 + dy),
    );
    text.replace(
        "[plan]",
        &format!("[plan]\nreplan = \"{replan}\"\ngoal_margin = {margin}"),
    )
}

/// Seeded 2 cm perturbations of the ball's start (a fixed pseudo-random draw).
fn draws(n: usize) -> Vec<(f64, f64)> {
    let mut s: u64 = 0x5eed;
    (0..n)
        .map(|_| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let a = (s >> 11) as f64 / (1u64 << 53) as f64 * std::f64::consts::TAU;
            (0.02 * a.cos(), 0.02 * a.sin())
        })
        .collect()
}

#[test]
fn perturbed_ball_start_is_still_achieved_with_round_replanning() {
    for (k, (dx, dy)) in draws(3).into_iter().enumerate() {
        let dir = tmp(&format!("perturbed-{k}"));
        let path = dir.join("s.toml");
        std::fs::write(&path, perturbed(dx, dy, "round", 0.25)).expect("write");
        let (code, doc, stdout) = plan(&path, &dir.join("out"));
        assert_eq!(code, 0, "draw {k} ({dx:+.4}, {dy:+.4}): {stdout}");
        check_run(&doc, &[(1.5, 1.0, 0.05)], 3);
    }
}

/// The study behind the issue note: how often `never` and `goal_margin = 0`
/// achieve the perturbed task. Prints rates; run with `--ignored --nocapture`.
#[test]
#[ignore = "study, prints rates (slow)"]
fn perturbation_study() {
    for (replan, margin) in [
        ("round", 0.25),
        ("never", 0.25),
        ("round", 0.0),
        ("never", 0.0),
    ] {
        let mut ok = 0;
        let n = 6;
        for (k, (dx, dy)) in draws(n).into_iter().enumerate() {
            let dir = tmp(&format!("study-{replan}-{margin}-{k}"));
            let path = dir.join("s.toml");
            std::fs::write(&path, perturbed(dx, dy, replan, margin)).expect("write");
            let (code, _, _) = plan(&path, &dir.join("out"));
            ok += usize::from(code == 0);
        }
        println!("replan = {replan}, goal_margin = {margin}: achieved {ok}/{n}");
    }
}

#[test]
fn an_unsolvable_plan_is_reported_with_exit_1() {
    let dir = tmp("unsolvable");
    let path = dir.join("s.toml");
    let text = std::fs::read_to_string("scenarios/paper-single-ball.toml").expect("scenario");
    std::fs::write(
        &path,
        text.replace("goal = [1.5, 1.0]", "goal = [30.0, 1.0]"),
    )
    .expect("write");
    let o = Command::new(bin())
        .args(["plan"])
        .arg(&path)
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--ipopt", "max_iter=200"])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(1));
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("out/plan.json")).expect("written"))
            .expect("json");
    assert_eq!(doc["achieved"], false);
    let failure = doc["failure"].as_str().expect("a failure sentence");
    assert!(failure.contains("IPOPT status"), "{failure}");
    assert_ne!(doc["candidates"][0]["nlp"]["status"], "solved");
}

/// `--realtime` end to end: the re-plans are recorded with their measured
/// latency (that the delay is applied sample by sample is checked from the
/// library: trajopt/tests/closed_loop.rs).
#[test]
fn realtime_replanning_is_recorded_with_its_latency() {
    let out = tmp("realtime");
    let o = Command::new(bin())
        .args([
            "plan",
            "scenarios/paper-single-ball.toml",
            "--realtime",
            "--out",
        ])
        .arg(&out)
        .output()
        .expect("runs");
    // Re-plans of this task take milliseconds: delayed by their solve
    // time, they still arrive long before the next impact.
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).expect("written"))
            .expect("json");
    assert_eq!(doc["achieved"], true);
    let replans = doc["simulation"]["replans"].as_array().expect("replans");
    assert_eq!(replans.len(), 3, "one re-plan per round of the 3 impacts");
    for r in replans {
        assert_eq!(r["status"], "solved", "{r}");
        assert!(f(&r["seconds"]) > 0.0, "its latency is measured: {r}");
    }
}

#[test]
fn per_segment_steps_achieve_both_paper_tasks() {
    for (name, goals, planned) in [
        ("paper-single-ball", vec![(1.5, 1.0, 0.05)], 3),
        (
            "paper-two-by-two",
            vec![(0.0, 1.0, 0.05), (1.5, 1.0, 0.05)],
            6,
        ),
    ] {
        let out = tmp(&format!("segment-{name}"));
        let o = Command::new(bin())
            .arg("plan")
            .arg(format!("scenarios/{name}.toml"))
            .args(["--steps", "per-segment", "--out"])
            .arg(&out)
            .output()
            .expect("runs");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stdout)
        );
        let doc: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).expect("written"))
                .expect("json");
        check_run(&doc, &goals, planned);
    }
}

#[test]
fn a_rejected_ipopt_option_is_bad_input() {
    let out = tmp("bad-option");
    let target = out.join("out");
    for cmd in ["optimize", "plan"] {
        let o = Command::new(bin())
            .args([
                cmd,
                "scenarios/paper-single-ball.toml",
                "--ipopt",
                "no_such_option=1",
                "--out",
            ])
            .arg(&target)
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(2), "{cmd}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("--ipopt") && err.contains("no_such_option"),
            "{err}"
        );
        assert!(!target.exists(), "nothing written");
    }
}

/// Where Volley's KKT solver cannot be loaded (its stub is written to the
/// temporary directory first), `optimize` says so and names the way out,
/// exits 1 (a broken environment, not bad input) and writes nothing; with
/// MUMPS the same run solves.
#[test]
fn an_unloadable_kkt_solver_is_reported_and_mumps_still_works() {
    let out = tmp("no-tmpdir");
    let target = out.join("out");
    let run = |extra: &[&str]| {
        Command::new(bin())
            .env("TMPDIR", "/nonexistent/volley-test")
            .args(["optimize", "scenarios/paper-single-ball.toml"])
            .args(extra)
            .arg("--out")
            .arg(&target)
            .output()
            .expect("runs")
    };
    let o = run(&[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("could not be loaded")
            && err.contains("/nonexistent/volley-test")
            && err.contains("--ipopt linear_solver=mumps"),
        "{err}"
    );
    assert!(!target.exists(), "nothing written");
    let o = run(&["--ipopt", "linear_solver=mumps"]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(target.join("plan.json").exists());
}

/// Without a `[sequence]` the sequencer proposes the sequences: the
/// paper's single-ball task is achieved with a sequence the MILP or the
/// graph search found (not the round-robin baseline), every candidate is
/// listed in rank order with its source and cost, the baseline among them,
/// and the chosen run passes the same physics checks as a fixed sequence's.
#[test]
fn the_sequencer_finds_a_sequence_for_the_single_ball_task() {
    let dir = tmp("sequencer-single");
    let text = std::fs::read_to_string("scenarios/paper-single-ball.toml").expect("scenario");
    let free = text.split("[sequence]").next().expect("text").replace(
        "contact = \"center\"",
        "contact = \"center\"\n[robustness]\ntrials = 0",
    );
    let path = dir.join("single-free.toml");
    std::fs::write(&path, free).expect("write");
    let (code, doc, stdout) = plan(&path, &dir.join("out"));
    assert_eq!(code, 0, "{stdout}");
    let candidates = doc["candidates"].as_array().expect("candidates");
    assert!(candidates.len() >= 2, "{stdout}");
    let chosen = &candidates[0];
    let source = chosen["source"].as_str().expect("source");
    assert!(source == "milp" || source == "graph", "{source}");
    assert!(chosen["abstract_cost"].as_f64().is_some());
    assert_eq!(chosen["achieved"], true);
    assert!(
        candidates.iter().any(|c| c["source"] == "round-robin"),
        "the baseline is evaluated too"
    );
    // Ranked: achieved candidates first (a `clearance_unmet` one ranks with
    // the failed NLPs whatever its closed loop did), then by score.
    let achieved: Vec<bool> = candidates
        .iter()
        .map(|c| c["achieved"] == true && c["nlp"]["status"] != "clearance_unmet")
        .collect();
    assert!(achieved.windows(2).all(|w| w[0] || !w[1]), "{achieved:?}");
    let planned = chosen["sequence"].as_array().expect("sequence").len();
    check_run(&doc, &[(1.5, 1.0, 0.05)], planned);
}

/// A scenario of `scenarios/` with a hand-fixed `[sequence]` of `(quad,
/// ball, knot)` impacts and no perturbed trials, written into `dir`.
fn fixed_sequence(dir: &Path, scenario: &str, impacts: &[(usize, usize, usize)]) -> PathBuf {
    let text = std::fs::read_to_string(format!("scenarios/{scenario}.toml")).expect("scenario");
    let text = text.split("[sequence]").next().expect("text").to_owned();
    let list: Vec<String> = impacts
        .iter()
        .map(|(q, b, k)| format!("{{ quad = {q}, ball = {b}, knot = {k} }}"))
        .collect();
    let path = dir.join(format!("{scenario}-fixed.toml"));
    let text = format!(
        "{text}\n[robustness]\ntrials = 0\n\n[sequence]\nimpacts = [ {} ]\n",
        list.join(", ")
    );
    std::fs::write(&path, text).expect("write");
    path
}

/// The goals `(x, y, tolerance)` of a plan document's task.
fn goals(doc: &Value) -> Vec<(f64, f64, f64)> {
    doc["planning"]["task"]["ball_goals"]
        .as_array()
        .expect("goals")
        .iter()
        .map(|g| {
            (
                f(&g["position"][0]),
                f(&g["position"][1]),
                f(&g["tolerance"]),
            )
        })
        .collect()
}

/// Hand-fixed crossing sequences (issue 25), planned from the physics
/// guess as a user's `[sequence]` is: balls exchanged between two quads by
/// lob and catch (swap-2x2's balls, each caught by the other quad at knot
/// 60), two quads starting far from their balls, which they reach at one
/// knot, and one quad serving two balls (off-centre contacts free). Each
/// is planned clean (`solved`, no clearance short) and achieved in closed
/// loop with no contact the plan did not have (`check_run`: only quad–ball
/// events, each a planned impact, momentum and energy by physics.md).
#[test]
fn hand_fixed_crossing_sequences_are_planned_clean_in_closed_loop() {
    let dir = tmp("crossing");
    for (scenario, impacts) in [
        (
            "swap-2x2",
            &[
                (0, 0, 18),
                (1, 1, 23),
                (0, 0, 40),
                (1, 1, 40),
                (0, 1, 60),
                (1, 0, 60),
            ][..],
        ),
        ("far-starts", &[(0, 0, 50), (1, 1, 50)][..]),
        (
            "one-quad-two-balls",
            &[(0, 0, 19), (0, 1, 31), (0, 0, 57)][..],
        ),
    ] {
        let path = fixed_sequence(&dir, scenario, impacts);
        let (code, doc, stdout) = plan(&path, &dir.join(scenario));
        println!("{stdout}");
        assert_eq!(code, 0, "{scenario}: {stdout}");
        let c = &doc["candidates"][0];
        assert_eq!(c["nlp"]["status"], "solved", "{scenario}: {c}");
        assert_eq!(doc["achieved"], true, "{scenario}: {}", doc["failure"]);
        check_run(&doc, &goals(&doc), impacts.len());
    }
}

/// A crossing that cannot be made clean (clearance-ball-swap with both
/// lobs at knot 8: the balls' relative flight is then one straight line
/// between the two goals): the NLP converges but is reported
/// `clearance_unmet`, never `solved`, naming the pair, the interval and
/// the shortfall and what to change; the closed loop still runs and is
/// recorded; exit status 1.
#[test]
fn an_unclearable_crossing_is_reported_clearance_unmet_with_its_pair() {
    let dir = tmp("unclearable");
    let path = fixed_sequence(&dir, "clearance-ball-swap", &[(0, 0, 8), (1, 1, 8)]);
    let (code, doc, stdout) = plan(&path, &dir.join("out"));
    println!("{stdout}");
    assert_eq!(code, 1, "{stdout}");
    let c = &doc["candidates"][0];
    assert_eq!(c["nlp"]["status"], "clearance_unmet", "{c}");
    assert_eq!(c["nlp"]["ipopt_status"], "Solve_Succeeded", "{c}");
    let worst = c["nlp"]["worst_constraint"].as_str().expect("a sentence");
    assert!(worst.starts_with("clearance of balls 0 and 1 "), "{worst}");
    assert!(
        worst.contains("short by") && worst.contains("another knot"),
        "{worst}"
    );
    assert!(f(&c["nlp"]["clearance_shortfall"]) > 0.01, "{c}");
    assert!(f(&c["score"]) > 1000.0);
    let failure = doc["failure"].as_str().expect("a failure");
    assert!(
        failure.contains("clearance_unmet") && failure.contains("balls 0 and 1"),
        "{failure}"
    );
    assert!(doc["simulation"].is_object(), "the closed loop is recorded");
    assert!(c.get("robustness").is_none());
}

/// `volley sequence --json` on a task it proposes nothing for says why,
/// naming the balls and the binding limit; on one quad with three balls
/// arriving 0.11–0.14 s apart (the finer fallback models) it proposes a
/// graph or MILP candidate and has nothing to explain.
#[test]
fn sequence_says_why_nothing_was_proposed() {
    let dir = tmp("sequence-why");
    let path = dir.join("budget.toml");
    std::fs::write(
        &path,
        "name = \"budget\"\n\
         [[quads]]\nstart = [-1.0, 0.5, 0.0, 0.0, 0.0, 0.0]\n\
         [[quads]]\nstart = [1.0, 0.5, 0.0, 0.0, 0.0, 0.0]\n\
         [[balls]]\nstart = [-1.0, 1.2, 0.0, 0.0]\ngoal = [-1.0, 1.3]\ntolerance = 0.1\n\
         [[balls]]\nstart = [1.0, 1.2, 0.0, 0.0]\ngoal = [1.0, 1.3]\ntolerance = 0.1\n\
         [task]\nduration_max = 3.0\n[plan]\nmax_impacts = 1\n",
    )
    .expect("write");
    let json = |p: &Path| -> Value {
        let o = Command::new(bin())
            .args(["sequence", "--json"])
            .arg(p)
            .output()
            .expect("runs");
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        serde_json::from_slice(&o.stdout).expect("json")
    };
    let doc = json(&path);
    let sources: Vec<&str> = doc["candidates"]
        .as_array()
        .expect("candidates")
        .iter()
        .filter_map(|c| c["source"].as_str())
        .collect();
    assert!(sources.iter().all(|&s| s == "round-robin"), "{sources:?}");
    assert_eq!(
        doc["why"],
        "the sequencer proposed no MILP or graph candidate: every ball can be served alone, \
         but not all together: leaving out any one of ball 0, ball 1 lets the others be served; \
         the binding limit: the impact budget: max_impacts"
    );
    let doc = json(Path::new("scenarios/one-quad-three-balls.toml"));
    assert!(doc.get("why").is_none(), "{doc}");
    assert!(doc["candidates"]
        .as_array()
        .expect("candidates")
        .iter()
        .any(|c| c["source"] == "graph" || c["source"] == "milp"));
}
