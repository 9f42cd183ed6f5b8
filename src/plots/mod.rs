//! Figures and a replay of a plan and its closed-loop run, written next to
//! `plan.json`.
//!
//! [`write_plots`] takes a typed [`PlotInput`] (the task, the first
//! trajectory, the closed-loop run with its log and re-plans) and writes
//! [`PLOT_FILES`] into a directory:
//!
//! * `ball_paths.svg`: every ball's planned path (the knots joined by the
//!   exact ballistic arcs) and simulated path in the x–y plane, to scale,
//!   with the planned impacts (open rings), the simulated impacts (dots),
//!   the quads at the planned impacts, the goal boxes and the ground (the
//!   seed paper's Fig. 5).
//! * `quad_states.svg`: x, y and θ of every quad against time: simulated,
//!   first plan, and after re-plans the reference actually followed
//!   (Fig. 6).
//! * `inputs.svg`: u1 and u2 of every quad: simulated (held from each
//!   sample on), planned (linear between knots), the hover thrust.
//! * `tracking.svg`: simulated minus the reference followed, per quad x,
//!   y, θ and per ball x, y, with simulated minus the first plan faint
//!   behind it.
//! * `strobe.svg`: the quads and balls at the impacts and at regular
//!   intervals, fading from early to late, to scale.
//! * `replay.html`: a self-contained page (`replay.html`, included at build
//!   time) that animates the run to scale; `replay.html#t=0.8` opens it
//!   paused at t = 0.8 s.
//!
//! One colour family per agent everywhere (quad i, its balls and their
//! goals), and planned against simulated told apart by dash and width
//! (`style.rs`). Coordinates are written at 0.001 px. Without a run the
//! figures show the plan alone; without a plan, the run alone.

use std::path::{Path, PathBuf};

use control::{LoopRun, LoopSettings};
use task::Task;
use trajopt::Trajectory;

mod axes;
mod ball_paths;
mod data;
pub mod juggle;
mod legend;
mod replay;
mod series;
mod strobe;
mod style;
mod svg;
pub mod sweep;
mod tracking;
mod world;

use data::Data;

/// The files [`write_plots`] writes, in order.
pub const PLOT_FILES: [&str; 6] = [
    "ball_paths.svg",
    "quad_states.svg",
    "inputs.svg",
    "tracking.svg",
    "strobe.svg",
    "replay.html",
];

/// What the plots are drawn from: typed results, however the plan was found.
#[derive(Debug, Clone, Copy)]
pub struct PlotInput<'a> {
    /// The scenario's name (titles).
    pub name: &'a str,
    /// The task: bodies, start, goals.
    pub task: &'a Task,
    /// The chosen plan's first trajectory, from t = 0.
    pub plan: Option<&'a Trajectory>,
    /// Its closed-loop run.
    pub run: Option<PlotRun<'a>>,
    /// The task's verdict (`None`: not judged).
    pub achieved: Option<bool>,
    /// Why it was not achieved, or the plan not found.
    pub failure: Option<&'a str>,
}

/// A closed-loop run and the settings it ran with (the control period is
/// the replay's frame step; with `realtime`, re-plans took effect after
/// their solve time).
#[derive(Debug, Clone, Copy)]
pub struct PlotRun<'a> {
    /// The run: its log, re-plans (with their trajectories) and verdict.
    pub run: &'a LoopRun,
    /// The settings it ran with.
    pub settings: &'a LoopSettings,
}

impl<'a> PlotInput<'a> {
    /// The input of `volley plan`'s fixed-sequence run: its first
    /// trajectory, closed loop and verdict.
    pub fn of_fixed(task: &'a Task, fixed: &'a crate::plan::FixedRun) -> Self {
        Self::of_plan(task, &fixed.doc, fixed.run.as_ref())
    }

    /// The input of a plan document and the chosen candidate's closed-loop
    /// run (`volley plan`, whatever proposed the sequences).
    pub fn of_plan(
        task: &'a Task,
        doc: &'a crate::plan::PlanDoc,
        run: Option<&'a LoopRun>,
    ) -> Self {
        let settings = doc.planning.as_ref().map(|p| &p.closed_loop);
        Self {
            name: &doc.scenario,
            task,
            plan: doc.trajectory.as_ref(),
            run: run
                .zip(settings)
                .map(|(run, settings)| PlotRun { run, settings }),
            achieved: doc.achieved,
            failure: doc.failure.as_deref(),
        }
    }
}

/// Why the plots could not be written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// Neither a trajectory nor a run with samples.
    #[error("nothing to plot: neither a trajectory nor a simulated run")]
    Empty,
    /// The input does not fit the task, or is ragged.
    #[error("{field}: {problem}")]
    Shape {
        /// Where, e.g. `trajectory.balls[1]`.
        field: String,
        /// What is wrong with it.
        problem: String,
    },
    /// A file could not be written.
    #[error("{}: cannot write: {error}", .path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        error: std::io::Error,
    },
    /// The replay's data could not be serialised.
    #[error("cannot serialise the replay data: {0}")]
    Json(#[from] serde_json::Error),
}

/// Writes [`PLOT_FILES`] into `dir` (created if missing) and returns their
/// paths, in that order. Each file is written atomically.
///
/// # Errors
/// [`PlotError::Empty`] with neither a plan nor a run, [`PlotError::Shape`]
/// for an input that does not fit its task (nothing is written then), and
/// [`PlotError::Write`] when a file cannot be written.
pub fn write_plots(input: &PlotInput<'_>, dir: &Path) -> Result<Vec<PathBuf>, PlotError> {
    let d = Data::new(input)?;
    std::fs::create_dir_all(dir).map_err(|error| PlotError::Write {
        path: dir.to_path_buf(),
        error,
    })?;
    let [paths, states, inputs, tracking, strobe, replay] = PLOT_FILES;
    let files = [
        (paths, ball_paths::draw(&d)),
        (states, series::quad_states(&d)),
        (inputs, series::inputs(&d)),
        (tracking, tracking::draw(&d)),
        (strobe, strobe::draw(&d)),
        (replay, replay::html(&d)?),
    ];
    let mut written = Vec::new();
    for (name, text) in files {
        let path = dir.join(name);
        write_file(&path, &text)?;
        written.push(path);
    }
    Ok(written)
}

/// Written atomically (a temporary sibling renamed over it), so a kill or
/// a full disk never leaves a truncated figure.
fn write_file(path: &Path, text: &str) -> Result<(), PlotError> {
    crate::output::write_atomic(path, text.as_bytes()).map_err(|e| match e {
        crate::output::OutputError::Write { path, error } => PlotError::Write { path, error },
        other => PlotError::Write {
            path: path.to_path_buf(),
            error: std::io::Error::other(other.to_string()),
        },
    })
}

/// A figure's title: the scenario, what it shows, the verdict.
fn title(d: &Data<'_>, what: &str) -> String {
    let verdict = match (d.log.is_some(), d.achieved) {
        (false, Some(false)) => "plan only, not achieved",
        (false, _) => "plan only",
        (true, Some(true)) => "achieved",
        (true, _) => "not achieved",
    };
    format!("{} — {what} ({verdict})", d.name)
}
