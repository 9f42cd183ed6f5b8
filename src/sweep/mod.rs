//! `volley sweep`: many `plan` (or `evaluate`) runs, the scenarios of a
//! manifest × a grid of overrides of their keys, on one machine or split
//! into shards that a cluster's scheduler runs (`shared/spec/sweep-format.md`).
//!
//! * [`manifest`] reads the manifest and makes the tasks: deterministic
//!   keys and numbers, every override validated by the scenario loader
//!   before anything is written.
//! * [`shard`] picks the run's tasks: `--shard I/N`, Slurm's array
//!   variables, a Kubernetes indexed Job's `JOB_COMPLETION_INDEX`.
//! * [`run`] runs them, concurrently, each as a child process writing its
//!   own folder atomically; finished tasks are skipped.
//! * [`merge`] joins the finished tasks into `sweep.json`, `sweep.csv` and
//!   `sweep.svg`, and lists what is missing.
//!
//! Exit status: 0 when every task of the shard ran or was done before
//! (whatever each task's own status), 1 when one could not run (or, for
//! `--merge`, when one is missing), 2 for a bad manifest or usage (named
//! field, nothing written).

pub mod doc;
pub mod manifest;
pub mod merge;
pub mod run;
pub mod shard;

use std::path::PathBuf;
use std::process::ExitCode;

pub use manifest::{Manifest, ManifestError, SweepCommand, Task};
pub use shard::Shard;

/// The command line of `volley sweep`.
#[derive(Debug, Clone, clap::Args)]
pub struct SweepArgs {
    /// The sweep manifest (TOML, see shared/spec/sweep-format.md).
    #[arg(required_unless_present = "merge", conflicts_with = "merge")]
    pub manifest: Option<PathBuf>,
    /// Output directory: DIR/tasks/KEY/ per task (created if missing).
    #[arg(long, value_name = "DIR", required_unless_present_any = ["merge", "list"])]
    pub out: Option<PathBuf>,
    /// Run the tasks whose number is I modulo N (0 <= I < N). Without it:
    /// SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT, or
    /// JOB_COMPLETION_INDEX of --shard-count; else every task.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// N for JOB_COMPLETION_INDEX (a Kubernetes indexed Job's
    /// completions), or for SLURM_ARRAY_TASK_ID instead of
    /// SLURM_ARRAY_TASK_COUNT (a resubmitted part of an array).
    #[arg(long, value_name = "N")]
    pub shard_count: Option<usize>,
    /// Print the (shard's) task numbers and keys; run nothing.
    #[arg(long)]
    pub list: bool,
    /// Tasks run at a time (default: the cores, or SLURM_CPUS_PER_TASK).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Merge the finished tasks of DIR into DIR/sweep.json, sweep.csv and
    /// sweep.svg; exit 1 when tasks are missing (listed).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["out", "shard", "shard_count", "list", "jobs"])]
    pub merge: Option<PathBuf>,
    /// With --merge: also print the table as Markdown on standard output.
    #[arg(long, requires = "merge")]
    pub markdown: bool,
}

/// Why a sweep could not run.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SweepError {
    /// A bad manifest (exit 2).
    #[error(transparent)]
    Manifest(#[from] ManifestError),
    /// A command-line value or environment variable out of its range (exit 2).
    #[error("{flag} = {value}: expected {expected}")]
    Usage {
        /// The flag or variable.
        flag: String,
        /// Its value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A file or folder could not be read or written (exit 1).
    #[error("{}: {error}", .path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// A document could not be written (exit 1).
    #[error(transparent)]
    Output(#[from] crate::output::OutputError),
    /// The CSV could not be written (exit 1).
    #[error("sweep.csv: {0}")]
    Csv(String),
}

impl SweepError {
    /// The exit status of the error: 2 for bad input, else 1.
    pub fn exit_status(&self) -> u8 {
        match self {
            SweepError::Manifest(_) | SweepError::Usage { .. } => 2,
            _ => 1,
        }
    }
}

/// Prints a line on standard output; a closed pipe ends the output quietly.
fn say(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stdout().lock(), "{line}");
}

/// `volley sweep`: runs, lists or merges; prints its own errors
/// (`error: …`, one line) and returns the exit status.
pub fn main(args: &SweepArgs) -> ExitCode {
    match sweep(args) {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_status())
        }
    }
}

fn sweep(args: &SweepArgs) -> Result<u8, SweepError> {
    if let Some(dir) = &args.merge {
        return merge_dir(dir, args.markdown);
    }
    let Some(path) = &args.manifest else {
        return Err(SweepError::Usage {
            flag: "MANIFEST".to_owned(),
            value: String::new(),
            expected: "a manifest file, or --merge DIR".to_owned(),
        });
    };
    if args.jobs == Some(0) {
        return Err(SweepError::Usage {
            flag: "--jobs".to_owned(),
            value: "0".to_owned(),
            expected: "an integer >= 1".to_owned(),
        });
    }
    let shard = shard::select(args.shard.as_deref(), args.shard_count, &|k| {
        std::env::var(k).ok()
    })?;
    let manifest = manifest::load(path)?;
    if args.list {
        for t in manifest
            .tasks
            .iter()
            .filter(|t| shard.is_none_or(|s| s.holds(t.number)))
        {
            say(&format!("{}\t{}", t.number, t.key));
        }
        return Ok(0);
    }
    let Some(out) = &args.out else {
        return Err(SweepError::Usage {
            flag: "--out".to_owned(),
            value: String::new(),
            expected: "an output directory".to_owned(),
        });
    };
    let started = std::time::Instant::now();
    let summary = run::run(&manifest, out, shard, args.jobs)?;
    say(&format!(
        "sweep {}{}: {} task{}: {} ran, {} done before, {} could not run, in {:.1} s; {}",
        manifest.name,
        shard.map_or(String::new(), |s| format!(" shard {s}")),
        summary.selected,
        if summary.selected == 1 { "" } else { "s" },
        summary.ran,
        summary.skipped,
        summary.failed.len(),
        started.elapsed().as_secs_f64(),
        out.display()
    ));
    for key in &summary.failed {
        say(&format!("  could not run: {key}"));
    }
    Ok(if summary.failed.is_empty() { 0 } else { 1 })
}

/// `volley sweep --merge DIR`.
fn merge_dir(dir: &std::path::Path, markdown: bool) -> Result<u8, SweepError> {
    let merged = merge::collect(dir)?;
    merge::write(dir, &merged)?;
    if markdown {
        print!("{}", merge::markdown(&merged.doc));
    }
    let doc = &merged.doc;
    let done = doc.tasks.len() - doc.missing.len();
    let achieved = merged
        .tasks
        .iter()
        .flatten()
        .filter(|t| t.figures.achieved)
        .count();
    let files: Vec<String> = merge::MERGED_FILES
        .iter()
        .map(|f| dir.join(f).display().to_string())
        .collect();
    eprintln!(
        "sweep {}: {done} of {} tasks done ({achieved} achieved); wrote {}",
        doc.name,
        doc.tasks.len(),
        files.join(", ")
    );
    if doc.missing.is_empty() {
        return Ok(0);
    }
    eprintln!(
        "missing {} of {} tasks:",
        doc.missing.len(),
        doc.tasks.len()
    );
    for e in doc.tasks.iter().filter(|e| e.status == "missing") {
        eprintln!("  {} {}", e.task.number, e.task.key);
    }
    eprintln!("missing task numbers (--array): {}", doc.missing_array);
    // The shards that hold them, when the finished tasks ran in shards of one count.
    let counts: Vec<usize> = merged
        .tasks
        .iter()
        .flatten()
        .filter_map(|t| t.shard.as_deref())
        .filter_map(|s| shard::parse(s).ok().map(|s| s.count))
        .collect();
    if let Some(&n) = counts.first() {
        if counts.iter().all(|&c| c == n) {
            let mut shards: Vec<usize> = doc
                .tasks
                .iter()
                .filter(|e| e.status == "missing")
                .map(|e| e.task.number % n)
                .collect();
            shards.sort_unstable();
            shards.dedup();
            eprintln!(
                "their shards of {n} (--array, with --shard-count {n}): {}",
                doc::array_expression(&shards)
            );
        }
    }
    Ok(1)
}
