//! Hostile plans and hostile environments (issue 22), end to end: every
//! case asserts the exit status, the exact message, and that nothing else
//! changed (the victim file, the earlier outputs). These run the
//! optimizer: use `--release`.

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

const SCENARIO: &str = "scenarios/paper-single-ball.toml";

fn bin() -> &'static str {
    env!("CARGO_BIN_EXE_volley")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("volley-hostile-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn volley(args: &[&str]) -> Output {
    Command::new(bin())
        .args(args)
        .output()
        .expect("volley runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// One `volley plan` of the paper's single-ball task for the whole test
/// binary: its plan.json.
fn planned() -> &'static Path {
    static PLAN: OnceLock<PathBuf> = OnceLock::new();
    PLAN.get_or_init(|| {
        let out = tmp("planned").join("plan");
        let o = volley(&["plan", SCENARIO, "--out", out.to_str().expect("utf-8")]);
        assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
        out.join("plan.json")
    })
}

fn plan_doc() -> Value {
    serde_json::from_str(&std::fs::read_to_string(planned()).expect("plan.json")).expect("JSON")
}

/// The value at `path` (`candidates[0].sequence[0].knot`) of `doc`.
fn at<'a>(doc: &'a mut Value, path: &str) -> &'a mut Value {
    let mut cur = doc;
    for part in path.split('.') {
        let (key, indices) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if !key.is_empty() {
            cur = cur
                .get_mut(key)
                .unwrap_or_else(|| panic!("test bug: no {key} in {path}"));
        }
        for index in indices.split('[').filter(|s| !s.is_empty()) {
            let i: usize = index
                .trim_end_matches(']')
                .parse()
                .expect("test bug: index");
            cur = cur
                .get_mut(i)
                .unwrap_or_else(|| panic!("test bug: no [{i}] in {path}"));
        }
    }
    cur
}

/// The planned document with `path` set to `value`.
fn mutated(path: &str, value: Value) -> Value {
    let mut doc = plan_doc();
    *at(&mut doc, path) = value;
    doc
}

/// `volley evaluate PLAN --scenario SCENARIO --out OUT`.
fn evaluate(plan: &Path, out: &Path) -> Output {
    volley(&[
        "evaluate",
        plan.to_str().expect("utf-8"),
        "--scenario",
        SCENARIO,
        "--out",
        out.to_str().expect("utf-8"),
    ])
}

/// Writes `doc` to `dir/case.json`, evaluates it, and asserts a bad-input
/// exit with exactly `error: <file>: <message>`, nothing on standard
/// output and no output directory.
fn refused(case: &str, doc: &Value, message: &str) {
    let dir = tmp(case);
    let file = dir.join(format!("{case}.json"));
    std::fs::write(&file, doc.to_string()).expect("write");
    let out = dir.join("out");
    let o = evaluate(&file, &out);
    let stderr = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{case}: {stderr}");
    assert_eq!(
        stderr,
        format!("error: {}: {message}\n", file.display()),
        "{case}"
    );
    assert!(o.stdout.is_empty(), "{case}: {}", text(&o.stdout));
    assert!(!out.exists(), "{case}: {} was created", out.display());
    let _ = std::fs::remove_dir_all(&dir);
}

// ----- a plan.json trusts nothing ---------------------------------------------

#[test]
fn out_of_range_indices_and_knots_are_refused_not_a_panic() {
    refused(
        "seq_knot",
        &mutated("candidates[0].sequence[0].knot", 500.into()),
        "candidates[0].sequence[0].knot = 500: expected an interior knot in 1..=79 (knots = 80)",
    );
    refused(
        "seq_quad",
        &mutated("candidates[0].sequence[0].quad", 5.into()),
        "candidates[0].sequence[0].quad = 5: expected a quad index in 0..=0",
    );
    refused(
        "seq_negative",
        &mutated("candidates[0].sequence[1].ball", (-1).into()),
        "candidates[0].sequence[1].ball = -1: expected an integer >= 0",
    );
    refused(
        "traj_knot",
        &mutated("trajectory.impacts[0].knot", 500.into()),
        "trajectory.impacts[0].knot = 500: expected 20, the knot of impact 0 (in knot order) of \
         the chosen sequence candidates[0].sequence",
    );
    refused(
        "chosen",
        &mutated("chosen", 3.into()),
        "chosen = 3: expected an index into candidates, 0..=0 (1 listed)",
    );
    refused(
        "group",
        &mutated(
            "point.groups",
            serde_json::json!([{"pair": {"quad_ball": {"quad": 3, "ball": 0}}, "interval": 2}]),
        ),
        "point.groups[0].pair = {\"quad_ball\":{\"ball\":0,\"quad\":3}}: expected two distinct \
         bodies of planning.task (quad < 1, ball < 1, a < b), not the ground",
    );
}

#[test]
fn settings_that_would_exhaust_memory_or_time_are_refused() {
    let cl = "planning.closed_loop";
    for (case, path, value, message) in [
        (
            "rate_1e9",
            "control_rate",
            Value::from(1e9),
            "control_rate = 1000000000.0: expected a number in [1, 100000] Hz",
        ),
        (
            "rate_0",
            "control_rate",
            Value::from(0.0),
            "control_rate = 0.0: expected a number in [1, 100000] Hz",
        ),
        (
            "rate_samples",
            "control_rate",
            Value::from(50_000.0),
            "control_rate = 50000.0: expected planning.task.duration_max × \
             planning.closed_loop.control_rate <= 100000 samples, got 200000",
        ),
        (
            "replan_limit",
            "replan_time_limit",
            Value::from(1e9),
            "replan_time_limit = 1000000000.0: expected a number in (0, 86400] s",
        ),
        (
            "max_step",
            "sim.sim_max_step",
            Value::from(1e-15),
            "sim.sim_max_step = 1e-15: expected a number in [1e-6, 1] s",
        ),
        (
            "substeps",
            "sim.sim_substeps",
            Value::from(1_000_000_000u64),
            "sim.sim_substeps = 1000000000: expected an integer in 1..=10000",
        ),
        (
            "substeps_rate",
            "sim.sim_substeps",
            Value::from(10_000u64),
            "sim.sim_substeps = 10000: expected sim_substeps × control_rate <= 1e6 integration \
             steps per second, got 2e6",
        ),
        (
            "tvlqr_q",
            "tvlqr.tvlqr_q[0]",
            Value::from(-1.0),
            "tvlqr.tvlqr_q[0] = -1.0: expected a number in (0, 1e9]",
        ),
    ] {
        refused(
            case,
            &mutated(&format!("{cl}.{path}"), value),
            &format!("{cl}.{message}"),
        );
    }
}

#[test]
fn the_planning_task_and_trajectory_are_range_checked() {
    refused(
        "gravity",
        &mutated("planning.task.model.world.gravity", (-9.81).into()),
        "planning.task.model.world.gravity = -9.81: expected a number in (0, 100] m/s²",
    );
    refused(
        "duration",
        &mutated("planning.task.duration_max", 1e7.into()),
        "planning.task.duration_max = 10000000.0: expected a number in (0, 600] s",
    );
    refused(
        "start",
        &mutated("planning.task.start.quads[0][1]", 1e9.into()),
        "planning.task.start.quads[0][1] = 1000000000.0: expected a number in [-1000, 1000] m",
    );
    refused(
        "knots",
        &mutated("planning.collocation.knots", 2001.into()),
        "planning.collocation.knots = 2001: expected an integer in 2..=2000",
    );
    let mut doc = plan_doc();
    let reversed: Vec<Value> = at(&mut doc, "trajectory.t")
        .as_array()
        .expect("t")
        .iter()
        .rev()
        .cloned()
        .collect();
    let last = reversed[0].as_f64().expect("t_N");
    *at(&mut doc, "trajectory.t") = reversed.into();
    refused(
        "t_reversed",
        &doc,
        &format!("trajectory.t[0] = {last:?}: expected 0"),
    );
    refused(
        "t_back",
        &mutated("trajectory.t[1]", (-0.5).into()),
        "trajectory.t[1] = -0.5: expected increasing knot times, > trajectory.t[0] = 0.0",
    );
    refused(
        "thrust",
        &mutated("trajectory.inputs[0][3][1]", 100.0.into()),
        "trajectory.inputs[0][3][1] = 100.0: expected a thrust in [0, thrust_max = 6.0] N",
    );
    let mut doc = plan_doc();
    at(&mut doc, "trajectory.balls[0]")
        .as_array_mut()
        .expect("ball")
        .pop();
    refused(
        "short",
        &doc,
        "trajectory.balls[0] = 80 entries: expected one per knot (81)",
    );
}

/// An IPOPT option stored in a plan can write no file: `output_file`
/// (which truncated any file the user could write) and `file_print_level`
/// are refused, and the victim file is untouched; an unknown option is
/// refused (it used to be ignored, with every re-plan silently failing).
#[test]
fn ipopt_options_in_a_plan_are_allow_listed_and_never_files() {
    let dir = tmp("victim");
    let victim = dir.join("victim.txt");
    std::fs::write(&victim, "precious\n").expect("write");
    let expected = "expected an IPOPT option a plan may carry: a numeric solver option (tol, \
                    constr_viol_tol, max_iter, mu_init, bound_push, ...) or one of linear_solver, \
                    mu_strategy, warm_start_init_point, mehrotra_algorithm, linear_system_scaling; \
                    never an option that reads or writes a file";
    let options = "planning.ipopt.ipopt_options";
    for (case, key, value) in [
        (
            "output_file",
            "output_file",
            Value::from(victim.to_str().expect("utf-8")),
        ),
        ("file_print_level", "file_print_level", Value::from(12)),
        ("option_file", "option_file_name", Value::from("victim.txt")),
        ("bogus", "bogus", Value::from(1)),
    ] {
        let doc = mutated(options, serde_json::json!([{ "key": key, "value": value }]));
        let shown = serde_json::json!({ "key": key, "value": value }).to_string();
        refused(case, &doc, &format!("{options}[0] = {shown}: {expected}"));
    }
    refused(
        "linear_solver",
        &mutated(
            options,
            serde_json::json!([{"key": "linear_solver", "value": "ma57"}]),
        ),
        &format!(
            "{options}[0] = {{\"key\":\"linear_solver\",\"value\":\"ma57\"}}: expected one of \
             \"ma27\", \"mumps\" for `linear_solver`"
        ),
    );
    assert_eq!(
        std::fs::read_to_string(&victim).expect("victim"),
        "precious\n",
        "the victim file is untouched"
    );
    // An allowed option with a value IPOPT refuses is reported too.
    let doc = mutated(options, serde_json::json!([{"key": "tol", "value": -1.0}]));
    let file = dir.join("tol.json");
    std::fs::write(&file, doc.to_string()).expect("write");
    let out = dir.join("out");
    let o = evaluate(&file, &out);
    let err = text(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.starts_with(&format!(
            "error: {}: {options} = tol=-1e0: expected options IPOPT accepts (IPOPT rejected \
             option `tol` = `-1e0`: ",
            file.display()
        )),
        "{err}"
    );
    assert!(!out.exists());
}

/// A 200 MB plan is refused from its size, before a byte is read (it used
/// to take 1.46 GB); a FIFO, as a plan or a scenario, is refused at once
/// (it used to block for ever).
#[test]
fn huge_files_and_fifos_are_refused_at_once() {
    let dir = tmp("files");
    let big = dir.join("big.json");
    std::fs::copy(planned(), &big).expect("copy");
    std::fs::OpenOptions::new()
        .write(true)
        .open(&big)
        .and_then(|f| f.set_len(200 << 20))
        .expect("a sparse 200 MB file");
    let out = dir.join("out");
    let o = evaluate(&big, &out);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr),
        format!(
            "error: {}: not a volley plan: 209715200 bytes: expected a plan file of at most 64 \
             MiB (67108864 bytes)\n",
            big.display()
        )
    );
    // Under the cap, a section larger than any plan's is refused before
    // it is parsed (a point of 33 MB of zeros would be held as 16 M
    // numbers).
    let mut doc = plan_doc();
    doc["point"]["lambda"] = Value::from(vec![0; 17 << 20]);
    let huge = dir.join("huge.json");
    std::fs::write(&huge, doc.to_string()).expect("write");
    let size = doc["point"].to_string().len();
    let o = evaluate(&huge, &out);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr),
        format!(
            "error: {}: point = {size} bytes of JSON: expected at most 33554432 bytes (no plan's \
             point is larger)\n",
            huge.display()
        )
    );
    let fifo = dir.join("fifo");
    let made = Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
    assert!(made.success());
    let f = fifo.to_str().expect("utf-8");
    for (args, what) in [
        (
            vec!["evaluate", f, "--scenario", SCENARIO, "--out", "never"],
            "plan",
        ),
        (vec!["check", f], "scenario"),
        (
            vec![
                "evaluate",
                planned().to_str().expect("utf-8"),
                "--scenario",
                f,
                "--out",
                "never",
            ],
            "scenario",
        ),
    ] {
        let started = Instant::now();
        let o = timed(Command::new(bin()).args(&args), Duration::from_secs(20));
        assert!(
            started.elapsed() < Duration::from_secs(10),
            "{args:?} blocked"
        );
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert_eq!(
            text(&o.stderr),
            format!(
                "error: {f}: cannot read: not a regular file (a FIFO): expected a {what} file\n"
            ),
            "{args:?}"
        );
    }
    assert!(!out.exists() && !Path::new("never").exists());
}

/// Runs `command`, killed after `limit` if still running.
fn timed(command: &mut Command, limit: Duration) -> Output {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    let started = Instant::now();
    while child.try_wait().expect("wait").is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    child.wait_with_output().expect("output")
}

// ----- the environment --------------------------------------------------------

/// With the temporary directory missing (or a file), Volley's KKT solver
/// cannot be loaded: `evaluate` (which exited 0 while every re-plan
/// silently failed) and `plan` exit 1 before any work, say why and how to
/// use MUMPS instead, and write nothing.
#[test]
fn a_broken_temporary_directory_is_exit_1_for_every_solving_command() {
    let dir = tmp("tmpdir");
    let file = dir.join("a-file");
    std::fs::write(&file, "").expect("write");
    let plan = planned().to_str().expect("utf-8");
    for broken in [Path::new("/nonexistent/volley-test"), file.as_path()] {
        for args in [
            vec!["evaluate", plan, "--scenario", SCENARIO],
            vec!["plan", SCENARIO],
            vec!["optimize", SCENARIO],
        ] {
            let out = dir.join("out");
            let o = Command::new(bin())
                .env("TMPDIR", broken)
                .args(&args)
                .arg("--out")
                .arg(&out)
                .output()
                .expect("runs");
            let err = text(&o.stderr);
            assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
            assert!(
                err.starts_with(
                    "error: the trajectory optimizer cannot run: Volley's KKT solver could not \
                     be loaded (cannot write "
                ) && err.contains(&broken.display().to_string())
                    && err.trim_end().ends_with(
                        "`ipopt_linear_solver = mumps` (`--ipopt linear_solver=mumps`) uses MUMPS"
                    ),
                "{args:?}: {err}"
            );
            assert!(o.stdout.is_empty(), "{args:?}");
            assert!(!out.exists(), "{args:?}: nothing written");
        }
    }
}

/// A stray `ipopt.opt` in the working directory (`max_iter 2`) no longer
/// turns every solve into an iteration limit: IPOPT reads no option file.
#[test]
fn ipopt_opt_in_the_working_directory_is_not_read() {
    let dir = tmp("ipopt-opt");
    std::fs::write(dir.join("ipopt.opt"), "max_iter 2\n").expect("write");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENARIO);
    let o = Command::new(bin())
        .current_dir(&dir)
        .args([
            "optimize",
            scenario.to_str().expect("utf-8"),
            "--out",
            "out",
        ])
        .output()
        .expect("runs");
    let stdout = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}{}", text(&o.stderr));
    assert!(
        stdout.starts_with("paper-single-ball: solved (Solve_Succeeded) in "),
        "{stdout}"
    );
    let doc: Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("out/plan.json")).expect("plan.json"),
    )
    .expect("JSON");
    let iterations = doc["candidates"][0]["nlp"]["iterations"]
        .as_u64()
        .expect("iterations");
    assert!(iterations > 2, "{iterations} iterations");
    assert_eq!(
        doc["planning"]["ipopt"]["ipopt_options"],
        serde_json::json!([])
    );
}

/// A full disk on standard output is exit 1 with a message (it panicked,
/// or `sequence --json` exited 0 with the output lost); a closed pipe ends
/// quietly.
#[test]
fn write_errors_on_standard_output_are_exit_1_and_a_closed_pipe_is_quiet() {
    let full = || {
        std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .expect("/dev/full")
    };
    for args in [
        vec!["sequence", "scenarios/thrown-in.toml", "--json"],
        vec!["sequence", "scenarios/thrown-in.toml"],
        vec!["check", SCENARIO],
    ] {
        let o = Command::new(bin())
            .args(&args)
            .stdout(full())
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(1), "{args:?}");
        assert_eq!(
            text(&o.stderr),
            "error: cannot write to standard output: No space left on device (os error 28)\n",
            "{args:?}"
        );
    }
    // The reader goes away before the first line (the sequencer takes
    // seconds): no panic, no message, the command's own status.
    let mut child = Command::new(bin())
        .args(["sequence", "scenarios/thrown-in.toml"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn");
    drop(child.stdout.take());
    let o = child.wait_with_output().expect("output");
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(text(&o.stderr), "");
}

// ----- outputs as one set -----------------------------------------------------

/// The files of a directory and their bytes.
fn snapshot(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| {
            let e = e.expect("entry");
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read"),
            )
        })
        .collect();
    files.sort();
    files
}

fn names(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

const PLAN_SET: [&str; 7] = [
    "ball_paths.svg",
    "inputs.svg",
    "plan.json",
    "quad_states.svg",
    "replay.html",
    "strobe.svg",
    "tracking.svg",
];

/// A second command into the same directory replaces the first one's set
/// as a whole: no stale plot stays beside the new plan.json; a bad-input
/// run leaves the earlier set byte for byte.
#[test]
fn a_second_run_replaces_the_set_and_a_failed_one_leaves_it() {
    let dir = tmp("set");
    let out = dir.join("out");
    let o_str = out.to_str().expect("utf-8");
    let o = volley(&["plan", SCENARIO, "--out", o_str]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(names(&out), PLAN_SET);
    let before = snapshot(&out);
    let o = volley(&[
        "optimize",
        SCENARIO,
        "--ipopt",
        "no_such_option=1",
        "--out",
        o_str,
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(snapshot(&out), before, "a refused run leaves the set");
    let o = volley(&["optimize", SCENARIO, "--out", o_str]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    assert_eq!(names(&out), ["plan.json"], "no stale plots");
    // Beside it: the lock, and no staging directory.
    let mut siblings = names(&dir);
    siblings.retain(|n| n != "out");
    assert_eq!(siblings, [".out.volley.lock"]);
}

/// `kill -9` while a run is writing leaves the earlier set whole (no new
/// plan.json with old plots, no `.strobe.svg.tmp`); the next run removes
/// what the killed one staged.
#[test]
fn a_killed_run_leaves_the_earlier_set_whole() {
    let dir = tmp("kill");
    let out = dir.join("out");
    let o_str = out.to_str().expect("utf-8");
    let o = volley(&["plan", SCENARIO, "--out", o_str]);
    assert_eq!(o.status.code(), Some(0), "{}", text(&o.stderr));
    let before = snapshot(&out);
    for delay in [300, 1500, 3000] {
        let mut child = Command::new(bin())
            .args(["plan", SCENARIO, "--out", o_str])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn");
        std::thread::sleep(Duration::from_millis(delay));
        let _ = child.kill();
        let _ = child.wait();
        let now = snapshot(&out);
        // Either the earlier set, or (if it had finished) a whole new one.
        let whole = names(&out) == PLAN_SET;
        assert!(
            now == before || whole,
            "after {delay} ms: {:?}",
            names(&out)
        );
    }
    let o = volley(&["optimize", SCENARIO, "--out", o_str]);
    assert_eq!(o.status.code(), Some(0));
    let mut siblings = names(&dir);
    siblings.retain(|n| n != "out");
    assert_eq!(siblings, [".out.volley.lock"], "staging removed");
}

/// Two `plan`s on one `--out`: the second waits for the first (and says
/// so), both succeed, and the directory holds one whole set.
#[test]
fn two_runs_on_one_out_are_serialised() {
    let dir = tmp("two");
    let out = dir.join("out");
    let spawn = || {
        Command::new(bin())
            .args(["plan", SCENARIO, "--out"])
            .arg(&out)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn")
    };
    let (a, b) = (spawn(), spawn());
    let (a, b) = (
        a.wait_with_output().expect("a"),
        b.wait_with_output().expect("b"),
    );
    assert_eq!(a.status.code(), Some(0), "{}", text(&a.stderr));
    assert_eq!(b.status.code(), Some(0), "{}", text(&b.stderr));
    let notes = [&a, &b]
        .iter()
        .filter(|o| {
            text(&o.stderr)
                == format!(
                    "note: another volley run is writing {}; waiting for it to finish\n",
                    out.display()
                )
        })
        .count();
    let quiet = [&a, &b].iter().filter(|o| o.stderr.is_empty()).count();
    assert_eq!(
        (notes, quiet),
        (1, 1),
        "{}\n{}",
        text(&a.stderr),
        text(&b.stderr)
    );
    assert_eq!(names(&out), PLAN_SET);
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).expect("plan"))
            .expect("JSON");
    assert_eq!(doc["achieved"], true);
}

/// `--out` is checked before any work: a dangling link, a component over
/// 255 bytes, a path over 4095 bytes, a directory of someone else's files
/// and the directory of the plan being evaluated are bad input, named.
#[test]
fn bad_out_paths_are_refused_before_any_work() {
    let dir = tmp("out-paths");
    let dangling = dir.join("dangling");
    std::os::unix::fs::symlink(dir.join("nowhere"), &dangling).expect("symlink");
    let long_name = dir.join("a".repeat(300));
    let long_path = dir.join(vec!["abcdefghij".repeat(9); 55].join("/"));
    let foreign = dir.join("foreign");
    std::fs::create_dir_all(&foreign).expect("mkdir");
    std::fs::write(foreign.join("notes.txt"), "mine").expect("write");
    let expected = |out: &Path, why: &str| {
        let shown = out.display().to_string();
        let shown = if shown.len() > 200 {
            format!("{}...", &shown[..100])
        } else {
            shown
        };
        format!(
            "error: --out = {shown}: expected a directory Volley can create and write ({why})\n"
        )
    };
    for (out, why) in [
        (
            &dangling,
            format!(
                "{} is a symbolic link to {}, which does not exist",
                dangling.display(),
                dir.join("nowhere").display()
            ),
        ),
        (
            &long_name,
            "a component of it (aaaaaaaaaaaaaaaaaaaa...) is 300 bytes long, longer than the \
             system's 255"
                .to_owned(),
        ),
        (
            &long_path,
            format!(
                "the path is {} bytes long, longer than the system's 4095",
                long_path.as_os_str().len()
            ),
        ),
        (
            &foreign,
            "it holds `notes.txt`, which is not one of Volley's outputs; a run replaces the \
             whole directory: name a new one or an earlier run's"
                .to_owned(),
        ),
    ] {
        let started = Instant::now();
        let o = Command::new(bin())
            .args(["plan", SCENARIO, "--out"])
            .arg(out)
            .output()
            .expect("runs");
        assert_eq!(o.status.code(), Some(2), "{why}");
        assert_eq!(text(&o.stderr), expected(out, &why));
        assert!(
            started.elapsed() < Duration::from_secs(2),
            "before any work"
        );
    }
    assert_eq!(
        std::fs::read_to_string(foreign.join("notes.txt")).expect("kept"),
        "mine"
    );
    assert_eq!(names(&foreign), ["notes.txt"]);
    // The working directory itself (empty, so only that is wrong).
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENARIO);
    let o = Command::new(bin())
        .current_dir(&empty)
        .args(["optimize", scenario.to_str().expect("utf-8"), "--out", "."])
        .output()
        .expect("runs");
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr),
        expected(
            Path::new("."),
            "it is the working directory or holds it; a run replaces the whole directory"
        )
    );
    assert!(empty.is_dir() && names(&empty).is_empty());
    // The directory of the plan evaluated would be replaced: refused.
    let plan_dir = planned().parent().expect("dir");
    let before = snapshot(plan_dir);
    let o = evaluate(planned(), plan_dir);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr),
        format!(
            "error: --out = {}: expected a directory other than the one of the plan evaluated \
             ({}): a run replaces its --out as a whole\n",
            plan_dir.display(),
            planned().display()
        )
    );
    assert_eq!(snapshot(plan_dir), before);
}

// ----- limits that hold -------------------------------------------------------

/// `time_limit = 2` with 10,000 trials: the whole command within 10 % + 1
/// s (it took 25.8 s: every cut-off trial was set up, 2.4 ms each).
#[test]
fn the_time_limit_bounds_the_whole_plan_with_10000_trials() {
    let dir = tmp("limit");
    let text_of = std::fs::read_to_string(SCENARIO).expect("scenario");
    let scenario = dir.join("limit.toml");
    std::fs::write(
        &scenario,
        text_of.replacen("[plan]", "[plan]\ntime_limit = 2", 1)
            + "\n[robustness]\ntrials = 10000\n",
    )
    .expect("write");
    let out = dir.join("out");
    let started = Instant::now();
    let o = Command::new(bin())
        .args(["plan", scenario.to_str().expect("utf-8"), "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    let took = started.elapsed().as_secs_f64();
    let stdout = text(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout}{}", text(&o.stderr));
    assert!(took <= 2.0 * 1.1 + 1.0, "took {took:.2} s");
    let doc: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("plan.json")).expect("plan"))
            .expect("JSON");
    let r = &doc["candidates"][0]["robustness"];
    let (ran, cut) = (
        r["trials"].as_u64().expect("n"),
        r["cut_off"].as_u64().expect("cut"),
    );
    assert_eq!(ran + cut, 10_000, "{r}");
    assert!(
        cut > 0 && stdout.contains(&format!("{cut} cut off by the time limit")),
        "{stdout}"
    );
}

// ----- random mutations never panic -------------------------------------------

mod mutations {
    use super::*;
    use proptest::prelude::*;

    /// Every leaf path of `v` (arrays: their first three entries only, so
    /// that the settings are not drowned by the point's thousand numbers).
    fn leaves(v: &Value, path: String, out: &mut Vec<String>) {
        match v {
            Value::Object(map) => {
                for (k, child) in map {
                    let p = if path.is_empty() {
                        k.clone()
                    } else {
                        format!("{path}.{k}")
                    };
                    leaves(child, p, out);
                }
            }
            Value::Array(items) => {
                for (i, child) in items.iter().enumerate().take(3) {
                    leaves(child, format!("{path}[{i}]"), out);
                }
            }
            _ => out.push(path),
        }
    }

    fn hostile() -> Vec<Value> {
        serde_json::from_str(
            r#"[0, -1, 1, 2, 500, 1e9, -1e9, 1e300, -1e-300, 0.5, 1e-15, 18446744073709551615,
                "x", "", null, true, [], {}, [1, 2, 3], {"key": "output_file", "value": "v"}]"#,
        )
        .expect("values")
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

        /// A valid plan with one or two leaves replaced by hostile values
        /// is refused with a message, or loads and runs in closed loop;
        /// neither panics.
        #[test]
        fn random_mutations_of_a_valid_plan_never_panic(
            picks in proptest::collection::vec((any::<prop::sample::Index>(), any::<prop::sample::Index>()), 1..3)
        ) {
            let mut doc = plan_doc();
            let mut paths = Vec::new();
            leaves(&doc, String::new(), &mut paths);
            let values = hostile();
            for (p, v) in &picks {
                let path = &paths[p.index(paths.len())];
                *at(&mut doc, path) = values[v.index(values.len())].clone();
            }
            let file = Path::new("mutated.json");
            match volley::plan_file::parse(&doc.to_string(), file) {
                Err(e) => {
                    let message = e.to_string();
                    prop_assert!(message.starts_with("mutated.json: "), "{}", message);
                }
                Ok(plan) => {
                    let mut scenario = volley::scenario::load(Path::new(SCENARIO)).expect("scenario");
                    scenario.plan.time_limit = 1.0;
                    let started = Instant::now();
                    if volley::evaluate::check_bodies(&plan, file, &scenario).is_ok() {
                        let doc = volley::evaluate::evaluate(&plan, &scenario, 1, started, Default::default());
                        prop_assert!(doc.is_ok(), "{:?}", doc.err());
                        prop_assert!(started.elapsed() < Duration::from_secs(5));
                    }
                }
            }
        }
    }
}
