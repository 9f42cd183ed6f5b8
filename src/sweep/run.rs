//! Running a shard's tasks.
//!
//! Each task is a child process of the running binary (`volley plan
//! scenario.toml --out TMP`, or `volley evaluate PLAN --scenario
//! scenario.toml --out TMP --trials T`), on the task's scenario with its
//! overrides set (written to `TMP/scenario.toml`). Child processes, not
//! threads of this one: each `plan` keeps its own time limit and its own
//! rayon pool (the pipeline sizes its NLP budgets by its thread count),
//! one task's crash cannot take the shard down, the command's exit status
//! is the task's, and a scheduler's signal to the job's process group
//! (Slurm's `scancel`, proctrack/pgid) stops the children too.
//!
//! Up to `jobs` tasks run at a time (default: the cores, or Slurm's
//! `SLURM_CPUS_PER_TASK`), each child with `RAYON_NUM_THREADS` = cores /
//! tasks running (unless the variable is set). A task writes into
//! `DIR/tasks/.KEY.partial-PID/` and, when its command has written its
//! document, adds `task.json` and renames the folder to `DIR/tasks/KEY/`:
//! a task whose `task.json` exists is done and skipped; a partial folder
//! left by a killed run is removed when the task runs again.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use super::doc::{Figures, TaskDoc, TaskEntry, TasksDoc, TASK_FORMAT};
use super::manifest::{Manifest, SweepCommand, Task};
use super::shard::Shard;
use super::SweepError;
use crate::output;

/// The task list's file in the output folder.
pub const TASKS_FILE: &str = "sweep-tasks.json";
/// The folder of the task folders.
pub const TASKS_DIR: &str = "tasks";
/// A task's document.
pub const TASK_FILE: &str = "task.json";
/// The command's standard output and error, in the task's folder.
pub const LOG_FILE: &str = "volley.log";

/// How a shard's run went.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RunSummary {
    /// Tasks of the shard.
    pub selected: usize,
    /// Tasks already done (skipped).
    pub skipped: usize,
    /// Tasks that ran now.
    pub ran: usize,
    /// Tasks that could not run (their keys).
    pub failed: Vec<String>,
}

/// The cores a shard may use: Slurm's `SLURM_CPUS_PER_TASK` when set,
/// else the threads this process may run on.
pub fn cores() -> usize {
    std::env::var("SLURM_CPUS_PER_TASK")
        .ok()
        .and_then(|v| v.trim().parse::<usize>().ok())
        .filter(|&n| n >= 1)
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
}

/// Whether the task's folder holds its `task.json`.
pub fn is_done(out: &Path, key: &str) -> bool {
    out.join(TASKS_DIR).join(key).join(TASK_FILE).is_file()
}

fn io_error(path: &Path, error: std::io::Error) -> SweepError {
    SweepError::Io {
        path: path.to_path_buf(),
        error,
    }
}

/// Writes `DIR/sweep-tasks.json`, or checks that the one there is this
/// manifest's (a folder holds one sweep).
pub fn prepare(manifest: &Manifest, out: &Path) -> Result<(), SweepError> {
    if out.exists() && !out.is_dir() {
        return Err(SweepError::Usage {
            flag: "--out".to_owned(),
            value: out.display().to_string(),
            expected: "a directory (it exists and is not one)".to_owned(),
        });
    }
    let tasks_dir = out.join(TASKS_DIR);
    std::fs::create_dir_all(&tasks_dir).map_err(|e| io_error(&tasks_dir, e))?;
    let doc = TasksDoc::of(manifest);
    let path = out.join(TASKS_FILE);
    if let Ok(text) = std::fs::read_to_string(&path) {
        let same = serde_json::from_str::<TasksDoc>(&text).is_ok_and(|old| old == doc);
        if !same {
            return Err(SweepError::Usage {
                flag: "--out".to_owned(),
                value: out.display().to_string(),
                expected: format!(
                    "a new folder, or one of this manifest's sweep ({} there holds another \
                     sweep's tasks)",
                    path.display()
                ),
            });
        }
        return Ok(());
    }
    // Shards start together: each writes its own temporary file (the
    // same content) and renames it over the list.
    output::check_finite(&doc)?;
    let mut text = serde_json::to_string(&doc)
        .map_err(|e| SweepError::Output(output::OutputError::Serialize(e.to_string())))?;
    text.push('\n');
    let tmp = out.join(format!(".{TASKS_FILE}.{}.tmp", std::process::id()));
    let written = std::fs::write(&tmp, text).and_then(|()| std::fs::rename(&tmp, &path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(io_error(&path, e));
    }
    Ok(())
}

/// What one task's run gave.
enum Ran {
    /// It ran: its document.
    Done(Box<TaskDoc>),
    /// Another run finished it first.
    AlreadyDone,
}

/// The folder inside a task's partial folder that its command writes as
/// `--out`.
const RUN_OUT: &str = "out";

/// Moves the files of the command's `--out` (`run_out`, if it was written)
/// into the task's folder `dir`, and removes it and its lock.
fn move_outputs(run_out: &Path, dir: &Path) -> Result<(), String> {
    if let Ok(entries) = std::fs::read_dir(run_out) {
        for entry in entries.flatten() {
            let to = dir.join(entry.file_name());
            std::fs::rename(entry.path(), &to).map_err(|e| {
                format!(
                    "cannot move {} to {}: {e}",
                    entry.path().display(),
                    to.display()
                )
            })?;
        }
        let _ = std::fs::remove_dir(run_out);
    }
    let _ = std::fs::remove_file(dir.join(format!(".{RUN_OUT}.volley.lock")));
    Ok(())
}

/// Removes the partial folders a killed run of this task left.
fn remove_partials(tasks_dir: &Path, key: &str) {
    let prefix = format!(".{key}.partial-");
    let Ok(entries) = std::fs::read_dir(tasks_dir) else {
        return;
    };
    for e in entries.flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}

/// The last `n` lines of a file, indented, for an error.
fn tail(path: &Path, n: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.len().saturating_sub(n);
    lines[start..]
        .iter()
        .map(|l| format!("\n    {l}"))
        .collect()
}

/// The summary figures of a command's document (plan.json or
/// evaluation.json), read loosely: a figure that is not there is `null`.
fn figures(command: SweepCommand, doc: &serde_json::Value) -> Figures {
    let num = |v: &serde_json::Value| v.as_f64();
    let count = |v: &serde_json::Value| v.as_u64().and_then(|n| usize::try_from(n).ok());
    let failure = doc["failure"].as_str().map(str::to_owned);
    match command {
        SweepCommand::Plan => {
            let chosen = doc["chosen"]
                .as_u64()
                .and_then(|k| doc["candidates"].get(usize::try_from(k).ok()?));
            let r = chosen.map(|c| &c["robustness"]);
            Figures {
                achieved: doc["achieved"].as_bool().unwrap_or(false),
                trials: r.and_then(|r| count(&r["trials"])),
                trials_achieved: r.and_then(|r| count(&r["achieved"])),
                rate: r.and_then(|r| num(&r["rate"])),
                lower_bound: r.and_then(|r| num(&r["lower_bound"])),
                failure,
            }
        }
        SweepCommand::Evaluate => {
            let all = doc["trials"].as_array().map_or(0, Vec::len);
            let cut = count(&doc["cut_off"]).unwrap_or(0);
            let trials = all.saturating_sub(cut);
            let achieved = count(&doc["achieved"]);
            Figures {
                achieved: achieved == Some(all) && all > 0,
                trials: Some(trials),
                trials_achieved: achieved,
                rate: num(&doc["rate"]),
                lower_bound: num(&doc["lower_bound"]),
                failure: doc["trials"].as_array().and_then(|ts| {
                    ts.iter()
                        .find_map(|t| t["failure"].as_str().map(str::to_owned))
                }),
            }
        }
    }
}

/// Runs one task (module documentation).
fn run_task(
    exe: &Path,
    manifest: &Manifest,
    task: &Task,
    out: &Path,
    threads: usize,
    shard: Option<Shard>,
) -> Result<Ran, String> {
    let tasks_dir = out.join(TASKS_DIR);
    let done = tasks_dir.join(&task.key);
    remove_partials(&tasks_dir, &task.key);
    if done.exists() && !done.join(TASK_FILE).is_file() {
        // A folder without its task.json is not a result (nor ours to keep).
        std::fs::remove_dir_all(&done)
            .map_err(|e| format!("cannot remove {}: {e}", done.display()))?;
    }
    let tmp = tasks_dir.join(format!(".{}.partial-{}", task.key, std::process::id()));
    std::fs::create_dir_all(&tmp).map_err(|e| format!("cannot create {}: {e}", tmp.display()))?;
    let scenario = tmp.join("scenario.toml");
    std::fs::write(&scenario, &task.text)
        .map_err(|e| format!("cannot write {}: {e}", scenario.display()))?;
    let log_path = tmp.join(LOG_FILE);
    let log = std::fs::File::create(&log_path)
        .map_err(|e| format!("cannot write {}: {e}", log_path.display()))?;
    let log_err = log
        .try_clone()
        .map_err(|e| format!("cannot write {}: {e}", log_path.display()))?;
    // The command's `--out` is a folder of its own (a run replaces its
    // `--out` as a whole and holds only its outputs); its files are moved
    // beside the scenario and the log once it has run.
    let run_out = tmp.join(RUN_OUT);
    let mut cmd = Command::new(exe);
    let document = match manifest.command {
        SweepCommand::Plan => {
            cmd.arg("plan").arg(&scenario).arg("--out").arg(&run_out);
            "plan.json"
        }
        SweepCommand::Evaluate => {
            let plan = task.plan.as_deref().unwrap_or(Path::new("plan.json"));
            let trials = task.loaded.robustness.trials.max(1);
            cmd.arg("evaluate")
                .arg(plan)
                .arg("--scenario")
                .arg(&scenario)
                .arg("--out")
                .arg(&run_out)
                .arg("--trials")
                .arg(trials.to_string());
            "evaluation.json"
        }
    };
    if std::env::var_os("RAYON_NUM_THREADS").is_none() {
        cmd.env("RAYON_NUM_THREADS", threads.to_string());
    }
    cmd.stdin(Stdio::null())
        .stdout(Stdio::from(log))
        .stderr(Stdio::from(log_err));
    let started = Instant::now();
    let status = cmd
        .status()
        .map_err(|e| format!("cannot start {}: {e}", exe.display()))?;
    let seconds = started.elapsed().as_secs_f64();
    move_outputs(&run_out, &tmp)?;
    let doc_path = tmp.join(document);
    let code = status.code();
    let text = match (code, std::fs::read_to_string(&doc_path)) {
        (Some(0 | 1), Ok(text)) => text,
        (code, _) => {
            let how = code.map_or("was killed by a signal".to_owned(), |c| {
                format!("exited with status {c}")
            });
            let why = format!(
                "volley {} {how} without its {document}; the end of its output:{}",
                manifest.command.as_str(),
                tail(&log_path, 5)
            );
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(why);
        }
    };
    let value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| format!("{}: not JSON: {e}", doc_path.display()))?;
    let doc = TaskDoc {
        format: TASK_FORMAT.to_owned(),
        task: TaskEntry::of(task),
        command: manifest.command.as_str().to_owned(),
        exit_status: code.unwrap_or(1),
        seconds,
        shard: shard.map(|s| s.to_string()),
        figures: figures(manifest.command, &value),
    };
    output::write_json(&tmp.join(TASK_FILE), &doc).map_err(|e| e.to_string())?;
    match std::fs::rename(&tmp, &done) {
        Ok(()) => Ok(Ran::Done(Box::new(doc))),
        Err(_) if done.join(TASK_FILE).is_file() => {
            let _ = std::fs::remove_dir_all(&tmp);
            Ok(Ran::AlreadyDone)
        }
        Err(e) => {
            let _ = std::fs::remove_dir_all(&tmp);
            Err(format!(
                "cannot rename {} to {}: {e}",
                tmp.display(),
                done.display()
            ))
        }
    }
}

/// One line about a finished task.
fn line(task: &Task, doc: &TaskDoc) -> String {
    let f = &doc.figures;
    let trials = match (f.trials_achieved, f.trials) {
        (Some(k), Some(n)) => format!(", trials {k}/{n}"),
        _ => String::new(),
    };
    format!(
        "task {} {}: exit {}, {}{trials}, {:.1} s",
        task.number,
        task.key,
        doc.exit_status,
        if f.achieved {
            "achieved"
        } else {
            "not achieved"
        },
        doc.seconds
    )
}

/// Runs the tasks of `shard` (all without one) that are not done, up to
/// `jobs` at a time, with a progress bar over them on standard error
/// (one line per task instead where standard error is not a terminal).
pub fn run(
    manifest: &Manifest,
    out: &Path,
    shard: Option<Shard>,
    jobs: Option<usize>,
) -> Result<RunSummary, SweepError> {
    let exe: PathBuf = std::env::current_exe().map_err(|e| io_error(Path::new("volley"), e))?;
    prepare(manifest, out)?;
    let selected: Vec<&Task> = manifest
        .tasks
        .iter()
        .filter(|t| shard.is_none_or(|s| s.holds(t.number)))
        .collect();
    let todo: Vec<&Task> = selected
        .iter()
        .copied()
        .filter(|t| !is_done(out, &t.key))
        .collect();
    let cores = cores();
    let jobs = jobs.unwrap_or(cores).clamp(1, todo.len().max(1));
    let threads = (cores / jobs).max(1);
    let mut summary = RunSummary {
        selected: selected.len(),
        skipped: selected.len() - todo.len(),
        ..RunSummary::default()
    };
    eprintln!(
        "sweep {}{}: {} of {} tasks, {} done before, {} to run, {} at a time",
        manifest.name,
        shard.map_or(String::new(), |s| format!(" shard {s}")),
        selected.len(),
        manifest.tasks.len(),
        summary.skipped,
        todo.len(),
        if todo.is_empty() { 0 } else { jobs }
    );
    if todo.is_empty() {
        return Ok(summary);
    }
    let bar = indicatif::ProgressBar::new(todo.len() as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} tasks  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let next = AtomicUsize::new(0);
    let results: Mutex<(usize, usize, Vec<String>)> = Mutex::new((0, 0, Vec::new()));
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| loop {
                let k = next.fetch_add(1, Ordering::SeqCst);
                let Some(task) = todo.get(k) else { break };
                let outcome = run_task(&exe, manifest, task, out, threads, shard);
                let message = match &outcome {
                    Ok(Ran::Done(doc)) => line(task, doc),
                    Ok(Ran::AlreadyDone) => {
                        format!("task {} {}: done by another run", task.number, task.key)
                    }
                    Err(why) => format!("task {} {}: could not run: {why}", task.number, task.key),
                };
                bar.suspend(|| eprintln!("{message}"));
                bar.set_message(format!("{} done", task.key));
                bar.inc(1);
                if let Ok(mut r) = results.lock() {
                    match outcome {
                        Ok(Ran::Done(_)) => r.0 += 1,
                        Ok(Ran::AlreadyDone) => r.1 += 1,
                        Err(_) => r.2.push(task.key.clone()),
                    }
                }
            });
        }
    });
    bar.finish_and_clear();
    let (ran, late, failed) = results.into_inner().unwrap_or_default();
    summary.ran = ran;
    summary.skipped += late;
    summary.failed = failed;
    Ok(summary)
}
