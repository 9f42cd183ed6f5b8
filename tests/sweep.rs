//! End-to-end: `volley sweep` (shared/spec/sweep-format.md) without a
//! scheduler: the task list and its shards, bad manifests, a sweep run
//! whole and as two shards (one by `--shard`, one by Slurm's array
//! variables) merging to the same table, a finished shard skipping
//! everything, and a merge that reports a missing task.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn scratch(name: &str) -> PathBuf {
    static N: AtomicUsize = AtomicUsize::new(0);
    let n = N.fetch_add(1, Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("volley-sweep-{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create scratch dir");
    dir
}

/// `volley ARGS` with no shard variables from the test's own environment.
fn volley(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_volley"));
    cmd.args(args);
    for k in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
        "SLURM_CPUS_PER_TASK",
    ] {
        cmd.env_remove(k);
    }
    cmd.envs(env.iter().copied());
    cmd.output().expect("run volley")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn scenario(name: &str) -> String {
    repo()
        .join("scenarios")
        .join(format!("{name}.toml"))
        .display()
        .to_string()
}

fn write(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, body).expect("write manifest");
    path
}

/// The 4-task sweep: the fastest scenario, two perturbed trials, seeds 1–4.
fn tiny_manifest(dir: &Path) -> PathBuf {
    write(
        dir,
        "tiny.toml",
        &format!(
            "name = \"tiny\"\nscenarios = [{:?}]\n[grid]\n\"robustness.trials\" = [2]\n\
             \"plan.time_limit\" = [30]\n\"robustness.seed\" = [1, 2, 3, 4]\n",
            scenario("paper-single-ball")
        ),
    )
}

/// `--list`'s lines as (number, key).
fn listed(out: &Output) -> Vec<(usize, String)> {
    assert_eq!(out.status.code(), Some(0), "stderr: {}", text(&out.stderr));
    text(&out.stdout)
        .lines()
        .map(|l| {
            let (n, k) = l.split_once('\t').expect("NUMBER\\tKEY");
            (n.parse().expect("a number"), k.to_owned())
        })
        .collect()
}

#[test]
fn tasks_are_ordered_and_shards_cover_each_once() {
    let dir = scratch("list");
    // The second scenario is given first: tasks are sorted by scenario name.
    let m = write(
        &dir,
        "grid.toml",
        &format!(
            "name = \"grid\"\nscenarios = [{:?}, {:?}]\n[grid]\n\"robustness.seed\" = [1, 2, 3]\n\
             \"plan.goal_weight\" = [0.0, 1.0]\n",
            scenario("paper-two-by-two"),
            scenario("paper-single-ball"),
        ),
    );
    let m = m.to_str().expect("utf-8 path");
    let all = listed(&volley(&["sweep", m, "--list"], &[]));
    assert_eq!(all.len(), 12);
    assert_eq!(
        all[0],
        (
            0,
            "paper-single-ball__robustness.seed=1__plan.goal_weight=0".to_owned()
        )
    );
    assert_eq!(
        all[1].1,
        "paper-single-ball__robustness.seed=1__plan.goal_weight=1"
    );
    assert_eq!(
        all[11],
        (
            11,
            "paper-two-by-two__robustness.seed=3__plan.goal_weight=1".to_owned()
        )
    );
    let mut union = Vec::new();
    for i in 0..3 {
        let shard = format!("{i}/3");
        let part = listed(&volley(&["sweep", m, "--list", "--shard", &shard], &[]));
        assert!(part.iter().all(|(n, _)| n % 3 == i), "{shard}: {part:?}");
        union.extend(part);
    }
    union.sort();
    assert_eq!(union, all, "shards 0/3, 1/3, 2/3 together");
    // The same shards from Slurm's and Kubernetes' variables.
    let slurm = listed(&volley(
        &["sweep", m, "--list"],
        &[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ],
    ));
    assert_eq!(
        slurm,
        listed(&volley(&["sweep", m, "--list", "--shard", "1/3"], &[]))
    );
    let k8s = listed(&volley(
        &["sweep", m, "--list", "--shard-count", "3"],
        &[("JOB_COMPLETION_INDEX", "2")],
    ));
    assert_eq!(
        k8s,
        listed(&volley(&["sweep", m, "--list", "--shard", "2/3"], &[]))
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Asserts exit 2, one line `error: MESSAGE` on standard error, nothing on
/// standard output, and nothing written.
fn assert_bad(out: &Output, message: &str, never: &Path) {
    assert_eq!(out.status.code(), Some(2), "stderr: {}", text(&out.stderr));
    assert_eq!(text(&out.stderr), format!("error: {message}\n"));
    assert!(out.stdout.is_empty(), "stdout: {}", text(&out.stdout));
    assert!(!never.exists(), "{} was written", never.display());
}

#[test]
fn bad_manifests_exit_2_naming_the_field() {
    let dir = scratch("bad");
    let out = dir.join("never");
    let o = out.to_str().expect("utf-8 path");
    let psb = scenario("paper-single-ball");
    let run = |name: &str, body: &str| {
        let m = write(&dir, name, body);
        volley(&["sweep", m.to_str().expect("utf-8 path"), "--out", o], &[])
    };
    let m = |name: &str| dir.join(name).display().to_string();

    let unknown = run(
        "unknown.toml",
        &format!("name = \"x\"\nscenarios = [{psb:?}]\nseeds = [1]\n"),
    );
    assert_bad(
        &unknown,
        &format!(
            "{}: unknown key `seeds` at the top level; expected one of `name`, `command`, \
             `scenarios`, `plans`, `grid`",
            m("unknown.toml")
        ),
        &out,
    );

    let glob = run(
        "glob.toml",
        "name = \"x\"\nscenarios = [\"no-such-folder/*.toml\"]\n",
    );
    assert_bad(
        &glob,
        &format!(
            "{0}: scenarios[0] = \"no-such-folder/*.toml\": matches no file \
             ({1}/no-such-folder/*.toml relative to the manifest)",
            m("glob.toml"),
            dir.display()
        ),
        &out,
    );

    let range = run(
        "range.toml",
        &format!("name = \"x\"\nscenarios = [{psb:?}]\n[grid]\n\"plan.time_limit\" = [10, -1]\n"),
    );
    assert_bad(
        &range,
        &format!(
            "{}: grid.\"plan.time_limit\"[1] = -1 in scenario paper-single-ball ({psb}): \
             plan.time_limit = -1.0: expected a number in (0, 86400] s",
            m("range.toml")
        ),
        &out,
    );

    let key = run(
        "key.toml",
        &format!("name = \"x\"\nscenarios = [{psb:?}]\n[grid]\n\"plan.knot\" = [40]\n"),
    );
    let stderr = text(&key.stderr);
    assert_eq!(key.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.starts_with(&format!(
            "error: {}: grid.\"plan.knot\"[0] = 40 in scenario paper-single-ball ({psb}): \
             unknown key `knot` in table [plan]; expected one of `knots`,",
            m("key.toml")
        )),
        "{stderr}"
    );

    let shard = run(
        "shard.toml",
        &format!("name = \"x\"\nscenarios = [{psb:?}]\n"),
    );
    assert_eq!(shard.status.code(), Some(0), "{}", text(&shard.stderr));
    let _ = std::fs::remove_dir_all(&out);
    let m = dir.join("shard.toml");
    let bad = volley(
        &[
            "sweep",
            m.to_str().expect("utf-8"),
            "--out",
            o,
            "--shard",
            "2/2",
        ],
        &[],
    );
    assert_bad(
        &bad,
        "--shard = 2/2: expected I/N with integers 0 <= I < N (e.g. 0/4)",
        &out,
    );
    let k8s = volley(
        &["sweep", m.to_str().expect("utf-8"), "--out", o],
        &[("JOB_COMPLETION_INDEX", "1")],
    );
    assert_bad(
        &k8s,
        "JOB_COMPLETION_INDEX = 1: expected --shard-count N beside it (the indexed Job's \
         completions)",
        &out,
    );
    let not_a_sweep = volley(&["sweep", "--merge", dir.to_str().expect("utf-8")], &[]);
    assert_eq!(not_a_sweep.status.code(), Some(2));
    let _ = std::fs::remove_dir_all(&dir);
}

/// sweep.csv without its `seconds` column.
fn csv_without_seconds(dir: &Path) -> Vec<String> {
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).expect("sweep.csv");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(
        lines[0],
        "key,scenario,robustness.trials,plan.time_limit,robustness.seed,exit_status,achieved,\
         trials,rate,lower_bound,seconds"
    );
    lines
        .iter()
        .map(|l| l.rsplit_once(',').expect("columns").0.to_owned())
        .collect()
}

fn summary_line(out: &Output) -> String {
    assert_eq!(out.status.code(), Some(0), "stderr: {}", text(&out.stderr));
    text(&out.stdout)
}

#[test]
fn sharded_runs_merge_like_one_run_and_rerun_skips() {
    let dir = scratch("run");
    let m = tiny_manifest(&dir);
    let m = m.to_str().expect("utf-8 path");
    let whole = dir.join("whole");
    let parts = dir.join("parts");
    let (w, p) = (
        whole.to_str().expect("utf-8"),
        parts.to_str().expect("utf-8"),
    );

    let out = volley(&["sweep", m, "--out", w], &[]);
    assert!(
        summary_line(&out)
            .starts_with("sweep tiny: 4 tasks: 4 ran, 0 done before, 0 could not run"),
        "{}",
        text(&out.stdout)
    );
    let merged = volley(&["sweep", "--merge", w], &[]);
    assert_eq!(merged.status.code(), Some(0), "{}", text(&merged.stderr));

    let first = volley(&["sweep", m, "--out", p, "--shard", "0/2"], &[]);
    assert!(summary_line(&first).starts_with("sweep tiny shard 0/2: 2 tasks: 2 ran"));
    let second = volley(
        &["sweep", m, "--out", p],
        &[
            ("SLURM_ARRAY_TASK_ID", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "2"),
        ],
    );
    assert!(summary_line(&second).starts_with("sweep tiny shard 1/2: 2 tasks: 2 ran"));
    let merged = volley(&["sweep", "--merge", p], &[]);
    assert_eq!(merged.status.code(), Some(0), "{}", text(&merged.stderr));
    let rows = csv_without_seconds(&parts);
    assert_eq!(rows.len(), 5, "a header and 4 rows");
    assert_eq!(rows, csv_without_seconds(&whole));
    assert_eq!(
        rows[1],
        "paper-single-ball__robustness.trials=2__plan.time_limit=30__robustness.seed=1,\
         paper-single-ball,2,30,1,0,true,2,1,0.3423802275066531"
    );
    for f in ["sweep.json", "sweep.svg"] {
        assert!(parts.join(f).is_file(), "{f}");
    }
    let json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(parts.join("sweep.json")).expect("sweep.json"),
    )
    .expect("JSON");
    assert_eq!(json["format"], "volley-sweep/1");
    assert_eq!(json["tasks"].as_array().map(Vec::len), Some(4));
    // No partial folder is left behind.
    let names: Vec<String> = std::fs::read_dir(parts.join("tasks"))
        .expect("tasks/")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(names.len(), 4, "{names:?}");
    assert!(names.iter().all(|n| !n.starts_with('.')), "{names:?}");

    // A finished shard run again skips everything, quickly.
    let t = Instant::now();
    let again = volley(&["sweep", m, "--out", p, "--shard", "0/2"], &[]);
    let seconds = t.elapsed().as_secs_f64();
    assert!(
        summary_line(&again).starts_with("sweep tiny shard 0/2: 2 tasks: 0 ran, 2 done before"),
        "{}",
        text(&again.stdout)
    );
    assert!(seconds < 2.0, "a finished shard took {seconds:.2} s");
    eprintln!("a finished shard run again: {seconds:.3} s");

    // A deleted task is reported by the merge: exit 1, number and key.
    let key = "paper-single-ball__robustness.trials=2__plan.time_limit=30__robustness.seed=3";
    std::fs::remove_dir_all(parts.join("tasks").join(key)).expect("delete a task");
    let merged = volley(&["sweep", "--merge", p], &[]);
    let stderr = text(&merged.stderr);
    assert_eq!(merged.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("missing 1 of 4 tasks:\n"), "{stderr}");
    assert!(stderr.contains(&format!("\n  2 {key}\n")), "{stderr}");
    assert!(
        stderr.contains("missing task numbers (--array): 2\n"),
        "{stderr}"
    );
    assert!(
        stderr.contains("their shards of 2 (--array, with --shard-count 2): 0\n"),
        "{stderr}"
    );
    let csv = std::fs::read_to_string(parts.join("sweep.csv")).expect("sweep.csv");
    assert!(
        csv.contains(&format!("{key},paper-single-ball,2,30,3,,,,,,\n")),
        "{csv}"
    );
    // Rerunning its shard runs only it.
    let rerun = volley(&["sweep", m, "--out", p, "--shard", "0/2"], &[]);
    assert!(summary_line(&rerun).starts_with("sweep tiny shard 0/2: 2 tasks: 1 ran, 1 done before"));
    let merged = volley(&["sweep", "--merge", p], &[]);
    assert_eq!(merged.status.code(), Some(0), "{}", text(&merged.stderr));
    assert_eq!(csv_without_seconds(&parts), csv_without_seconds(&whole));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_folder_keeps_one_sweep() {
    let dir = scratch("other");
    let psb = scenario("paper-single-ball");
    let a = write(
        &dir,
        "a.toml",
        &format!("name = \"a\"\nscenarios = [{psb:?}]\n[grid]\n\"plan.time_limit\" = [0.001]\n"),
    );
    let b = write(
        &dir,
        "b.toml",
        &format!("name = \"b\"\nscenarios = [{psb:?}]\n[grid]\n\"plan.time_limit\" = [0.001]\n"),
    );
    let out = dir.join("out");
    let o = out.to_str().expect("utf-8");
    let first = volley(&["sweep", a.to_str().expect("utf-8"), "--out", o], &[]);
    assert_eq!(first.status.code(), Some(0), "{}", text(&first.stderr));
    let other = volley(&["sweep", b.to_str().expect("utf-8"), "--out", o], &[]);
    assert_eq!(other.status.code(), Some(2), "{}", text(&other.stderr));
    assert!(text(&other.stderr).contains("holds another sweep's tasks"));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_evaluate_sweep_runs_a_former_sweeps_plans() {
    let dir = scratch("evaluate");
    let psb = scenario("paper-single-ball");
    let plans = write(
        &dir,
        "plans.toml",
        &format!("name = \"plans\"\nscenarios = [{psb:?}]\n"),
    );
    let runs = dir.join("plans");
    let r = runs.to_str().expect("utf-8");
    let out = volley(&["sweep", plans.to_str().expect("utf-8"), "--out", r], &[]);
    assert!(summary_line(&out).starts_with("sweep plans: 1 task: 1 ran"));
    let eval = write(
        &dir,
        "eval.toml",
        &format!(
            "name = \"eval\"\ncommand = \"evaluate\"\nplans = \"plans/tasks\"\n\
             scenarios = [{psb:?}]\n[grid]\n\"robustness.trials\" = [2]\n\
             \"robustness.seed\" = [1, 2]\n"
        ),
    );
    let e = dir.join("eval");
    let eo = e.to_str().expect("utf-8");
    let out = volley(&["sweep", eval.to_str().expect("utf-8"), "--out", eo], &[]);
    assert!(summary_line(&out).starts_with("sweep eval: 2 tasks: 2 ran"));
    let merged = volley(&["sweep", "--merge", eo, "--markdown"], &[]);
    assert_eq!(merged.status.code(), Some(0), "{}", text(&merged.stderr));
    let table = text(&merged.stdout);
    assert!(
        table.starts_with(
            "| scenario | robustness.trials | robustness.seed | exit | achieved | trials achieved \
             | lower bound | time |\n"
        ),
        "{table}"
    );
    assert_eq!(table.lines().count(), 4, "{table}");
    let key = "paper-single-ball__robustness.trials=2__robustness.seed=2";
    assert!(e.join("tasks").join(key).join("evaluation.json").is_file());
    // A plan folder that is not there is a bad manifest.
    let missing = write(
        &dir,
        "missing.toml",
        &format!(
            "name = \"m\"\ncommand = \"evaluate\"\nplans = \"nowhere\"\nscenarios = [{psb:?}]\n"
        ),
    );
    let never = dir.join("never");
    let out = volley(
        &[
            "sweep",
            missing.to_str().expect("utf-8"),
            "--out",
            never.to_str().expect("utf-8"),
        ],
        &[],
    );
    assert_bad(
        &out,
        &format!(
            "{}: plans: no plan for scenario `paper-single-ball`: expected {}/nowhere/paper-single-ball/plan.json",
            missing.display(),
            dir.display()
        ),
        &never,
    );
    // --out must be a directory.
    let file = write(&dir, "a-file", "");
    let out = volley(
        &[
            "sweep",
            plans.to_str().expect("utf-8"),
            "--out",
            file.to_str().expect("utf-8"),
        ],
        &[],
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out.stderr));
    assert_eq!(
        text(&out.stderr),
        format!(
            "error: --out = {}: expected a directory (it exists and is not one)\n",
            file.display()
        )
    );
    let _ = std::fs::remove_dir_all(&dir);
}
