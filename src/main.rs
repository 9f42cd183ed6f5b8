//! The `volley` command-line tool.
//!
//! Exit status: 0 on success, 2 when the input is bad (a scenario that does
//! not load, a usage error), 1 for any other failure. `simulate` exits 1
//! when the task was not achieved (its document is still written).
#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use sim::hybrid::{Hover, SimSettings, Simulator};
use volley::outdir::{self, OutDir, OutDirError};
use volley::output::{self, SimulationDoc, SimulationFile};
use volley::scenario::{self, ScenarioError, MAX_LOG_NUMBERS};

/// Longest run `simulate` accepts, s.
const MAX_DURATION: f64 = 3600.0;

/// Plans for teams of planar quadrotors that bounce balls to goals.
#[derive(Debug, Parser)]
#[command(name = "volley", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Load and validate a scenario file, then print its one-line summary.
    Check {
        /// The scenario (TOML, see shared/spec/scenario-format.md).
        scenario: PathBuf,
    },
    /// Simulate the scenario from its start under open-loop hover (every
    /// quad holds m g / 2 on each rotor) and write DIR/simulation.json.
    ///
    /// Exit status: 0 when the task was achieved, 1 when not (the document
    /// is still written), 2 for bad input (nothing written).
    Simulate {
        /// The scenario (TOML, see shared/spec/scenario-format.md).
        scenario: PathBuf,
        /// Final time of the run, s (finite, > 0 and <= 3600).
        #[arg(long, value_name = "T", allow_negative_numbers = true)]
        duration: f64,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Optimize the scenario's fixed impact sequence (direct collocation,
    /// IPOPT) and write DIR/plan.json (`achieved` and `simulation` are null
    /// until the closed loop runs).
    ///
    /// Exit status: 0 when the NLP solved, 1 when not (the document is
    /// still written, `failure` says why), 2 for bad input (nothing written).
    Optimize {
        /// The scenario (TOML, with a [sequence]).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// An IPOPT option `key=value`, passed through (repeatable).
        #[arg(long = "ipopt", value_name = "KEY=VALUE")]
        ipopt: Vec<String>,
        /// Time steps: one per interval (the seed paper's) or one per
        /// segment between impact knots (fewer iterations, a different optimum).
        #[arg(long, value_enum, default_value_t = Steps::PerInterval)]
        steps: Steps,
    },
    /// Plan the scenario: its fixed [sequence], or the sequencer's candidate
    /// sequences (MILP, graph search and the round-robin baseline), each
    /// optimized, tracked with TVLQR in the hybrid simulator (re-planning
    /// per `[plan] replan`) and tried in perturbed worlds (`[robustness]`);
    /// the candidates are ranked, the best is chosen; write DIR/plan.json
    /// and the plots.
    ///
    /// Exit status: 0 when the task was achieved in closed loop, 1 when not
    /// (the document is still written), 2 for bad input (nothing written).
    Plan {
        /// The scenario (TOML; without a [sequence] the sequencer proposes them).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// An IPOPT option `key=value`, passed through (repeatable).
        #[arg(long = "ipopt", value_name = "KEY=VALUE")]
        ipopt: Vec<String>,
        /// A re-plan takes effect only after its measured solve time.
        #[arg(long)]
        realtime: bool,
        /// Time steps, as for `optimize`.
        #[arg(long, value_enum, default_value_t = Steps::PerInterval)]
        steps: Steps,
    },
    /// Propose impact sequences for the scenario (MILP and graph search,
    /// and the round-robin baseline) and print them with their abstract
    /// costs, without solving any NLP.
    Sequence {
        /// The scenario (TOML).
        scenario: PathBuf,
        /// Print `{"candidates": [{"sequence", "source", "abstract_cost"}]}`.
        #[arg(long)]
        json: bool,
    },
    /// Keep the scenario's balls in the air for T seconds, every apex inside
    /// its station (its goal box), by receding-horizon windows planned
    /// ahead and tracked in closed loop in real time; write DIR/juggle.json,
    /// DIR/juggle.svg (apex heights and slack over time) and the plots of
    /// the run.
    ///
    /// Exit status: 0 when it held for T, 1 when not (the document is still
    /// written, `failure` names which body, what, when), 2 for bad input.
    Juggle {
        /// The scenario (TOML, with an optional [juggle] table).
        scenario: PathBuf,
        /// How long to hold, s (finite, > 0 and <= 3600).
        #[arg(long, value_name = "T", allow_negative_numbers = true)]
        duration: f64,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Run the world as given (no start noise, restitution as given, no
        /// rotor noise) instead of one drawn per [robustness].
        #[arg(long)]
        nominal: bool,
        /// An IPOPT option `key=value`, passed through (repeatable).
        #[arg(long = "ipopt", value_name = "KEY=VALUE")]
        ipopt: Vec<String>,
    },
    /// Run the chosen plan of a plan.json in the world a scenario describes
    /// (its bodies and starts; the planner keeps the plan's own task and
    /// settings), or in N worlds drawn around it per its [robustness]
    /// table, and write DIR/evaluation.json.
    ///
    /// Exit status: 0 when every trial achieved the task, 1 when one did
    /// not, 2 for bad input (a plan or scenario that does not load, bodies
    /// that do not match; nothing written).
    Evaluate {
        /// A plan document written by `volley plan`.
        plan: PathBuf,
        /// The world to run it in (TOML).
        #[arg(long, value_name = "S.toml")]
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Perturbed worlds to draw (1: the world as given).
        #[arg(long, default_value_t = 1, value_name = "N")]
        trials: usize,
        /// Re-plan with the restitution the plan was made for, not the one
        /// each ball's impacts show.
        #[arg(long)]
        blind: bool,
        /// Solve each re-plan at its instant (warm-started IPOPT), not
        /// ahead of time and corrected by its sensitivity.
        #[arg(long)]
        no_advanced_step: bool,
        /// A re-plan takes effect only after its measured time (the
        /// correction's, with the advanced step).
        #[arg(long)]
        realtime: bool,
    },
    /// Measure the planner: cold solves of the paper tasks, growth with N
    /// and with the number of balls, the clearance rows' cost, re-plan
    /// latency, candidates solved side by side, the sequencer, the whole
    /// plan without a sequence, and the simulator; prints a table.
    Bench {
        /// Repetitions of each cold solve (the median is reported).
        #[arg(long, default_value_t = 5)]
        reps: usize,
    },
    /// Run a sweep: the scenarios of a manifest × its grid of overrides,
    /// one `plan` (or `evaluate`) per task, the shard's tasks concurrently
    /// on every core, each into DIR/tasks/KEY/ (a finished task is
    /// skipped); or merge a sweep's tasks (shared/spec/sweep-format.md).
    ///
    /// Exit status: 0 when every task of the shard ran, 1 when one could
    /// not (--merge: when one is missing), 2 for a bad manifest.
    Sweep(volley::sweep::SweepArgs),
}

/// `--steps`: the collocation's time-step freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Steps {
    /// One free step per knot interval.
    PerInterval,
    /// One free step per segment between impact knots.
    PerSegment,
}

impl From<Steps> for trajopt::StepMode {
    fn from(s: Steps) -> Self {
        match s {
            Steps::PerInterval => trajopt::StepMode::PerInterval,
            Steps::PerSegment => trajopt::StepMode::PerSegment,
        }
    }
}

/// A command-line value out of its range (exit status 2, like a bad scenario).
#[derive(Debug, thiserror::Error)]
#[error("{flag} = {value}: expected {expected}")]
struct UsageError {
    flag: &'static str,
    value: String,
    expected: String,
}

fn main() -> ExitCode {
    // clap prints usage errors itself and exits with status 2.
    let cli = Cli::parse();
    let result = run(cli).and_then(|code| {
        finish_stdout()?;
        Ok(code)
    });
    match result {
        Ok(code) => code,
        Err(err) => {
            // Whatever went wrong, the output written so far is flushed
            // (quietly: a failure to write it is what may be reported).
            let _ = finish_stdout();
            tell(&format!("error: {err:#}"));
            ExitCode::from(exit_status(&err))
        }
    }
}

/// Standard output could not be written (exit 1). A closed pipe is not
/// this: the output then ends quietly ([`say`]).
#[derive(Debug, thiserror::Error)]
#[error("cannot write to standard output: {0}")]
struct StdoutError(std::io::Error);

/// Set once standard output's reader has gone (`EPIPE`): nothing more is
/// written to it, and that is not an error.
static STDOUT_CLOSED: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Prints a line on standard output. A closed pipe (`volley plan … |
/// head`) ends the output quietly; any other write error (a full disk) is
/// a [`StdoutError`], never a panic.
fn say(line: &str) -> Result<()> {
    use std::io::Write as _;
    use std::sync::atomic::Ordering;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return Ok(());
    }
    let mut out = std::io::stdout().lock();
    match writeln!(out, "{line}").and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
            STDOUT_CLOSED.store(true, Ordering::Relaxed);
            Ok(())
        }
        Err(e) => Err(StdoutError(e).into()),
    }
}

/// Flushes standard output at the end of a command ([`say`]'s rules).
fn finish_stdout() -> Result<()> {
    use std::io::Write as _;
    use std::sync::atomic::Ordering;
    if STDOUT_CLOSED.load(Ordering::Relaxed) {
        return Ok(());
    }
    match std::io::stdout().lock().flush() {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(StdoutError(e).into()),
        _ => Ok(()),
    }
}

/// Prints a line on standard error; if even that fails there is nowhere
/// left to say so, and the exit status still tells.
fn tell(line: &str) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Check { scenario } => {
            let scenario = scenario::load(&scenario)?;
            say(&format!("ok: {}", scenario.summary()))?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Simulate {
            scenario,
            duration,
            out,
        } => simulate(&scenario, duration, &out),
        Command::Optimize {
            scenario,
            out,
            ipopt,
            steps,
        } => optimize(&scenario, &out, &ipopt, steps.into()),
        Command::Plan {
            scenario,
            out,
            ipopt,
            realtime,
            steps,
        } => plan(&scenario, &out, &ipopt, realtime, steps.into()),
        Command::Sequence { scenario, json } => sequence(&scenario, json),
        Command::Juggle {
            scenario,
            duration,
            out,
            nominal,
            ipopt,
        } => juggle(&scenario, duration, &out, nominal, &ipopt),
        Command::Evaluate {
            plan,
            scenario,
            out,
            trials,
            blind,
            no_advanced_step,
            realtime,
        } => evaluate(
            &plan,
            &scenario,
            &out,
            trials,
            volley::evaluate::Overrides {
                blind,
                no_advanced_step,
                realtime,
            },
        ),
        Command::Bench { reps } => {
            let reps = reps.clamp(1, 100);
            let rows = volley::bench::run_all(Path::new(env!("CARGO_MANIFEST_DIR")), reps)?;
            say(volley::bench::table(&rows).trim_end())?;
            Ok(ExitCode::SUCCESS)
        }
        Command::Sweep(args) => Ok(volley::sweep::main(&args)),
    }
}

/// IPOPT settings from `--ipopt key=value` options.
/// Each option is parsed and then checked against IPOPT itself (IPOPT's
/// own complaint, one line, names what is wrong), before any work.
fn ipopt_settings(options: &[String]) -> Result<trajopt::IpoptSettings> {
    let mut settings = trajopt::IpoptSettings::default();
    for text in options {
        let option = trajopt::IpoptOption::parse(text).map_err(|e| UsageError {
            flag: "--ipopt",
            value: text.clone(),
            expected: format!("key=value ({e})"),
        })?;
        settings.ipopt_options.push(option);
    }
    trajopt::ipopt::check_options(&settings).map_err(|e| {
        UsageError {
            flag: "--ipopt",
            value: options.join(" "),
            expected: format!("options IPOPT accepts ({e})"),
        }
        .into()
    })
}

/// `--out DIR` checked before any work ([`outdir::check`]): a path too
/// long for the system, a dangling symbolic link, an existing
/// non-directory, a directory holding files that are not Volley's
/// outputs, a place under `/proc`, `/sys` or `/dev`, or one whose parent
/// cannot be written is bad input (exit 2). Nothing is created here.
fn output_dir(out: &Path) -> Result<outdir::Target> {
    Ok(outdir::check(out)?)
}

/// Takes `--out`'s lock and opens its staging directory (after every
/// input check, before the work).
fn open_out(target: outdir::Target) -> Result<OutDir> {
    Ok(target.open()?)
}

/// Checks that the linear solver of `ipopt` can run (Volley's KKT solver:
/// its stub written to the temporary directory and loaded), before any
/// work: a broken environment is exit 1 for every command that solves.
fn check_environment(ipopt: &trajopt::IpoptSettings) -> Result<()> {
    trajopt::ipopt::check_linear_solver(ipopt)
        .map_err(|e| anyhow::Error::new(e).context("the trajectory optimizer cannot run"))
}

/// An error of the trajectory optimizer: bad input (an `--ipopt` option
/// IPOPT rejects, a malformed one) is a [`UsageError`] (exit 2); anything
/// else (IPOPT cannot be created, the KKT solver cannot be loaded, an
/// internal inconsistency) is an environment failure (exit 1) with its own
/// message.
fn trajopt_error(e: trajopt::TrajoptError, options: &[String]) -> anyhow::Error {
    if e.is_bad_option() {
        UsageError {
            flag: "--ipopt",
            value: options.join(" "),
            expected: format!("options IPOPT accepts ({e})"),
        }
        .into()
    } else {
        anyhow::Error::new(e).context("the trajectory optimizer could not run")
    }
}

/// Loads a scenario with its fixed sequence for `optimize` and `plan`.
/// Bad input (scenario, `--ipopt`, no `[sequence]`) is a [`UsageError`] or
/// a scenario error: exit 2, nothing written.
fn load_fixed(
    path: &Path,
    out: &Path,
    options: &[String],
    steps: trajopt::StepMode,
) -> Result<(
    scenario::Scenario,
    trajopt::IpoptSettings,
    Vec<task::Impact>,
    outdir::Target,
)> {
    let mut scenario = scenario::load(path)?;
    scenario.plan.steps = steps;
    let mut ipopt = ipopt_settings(options)?;
    // The whole run's budget bounds each solve too.
    ipopt.ipopt_max_cpu_time = Some(scenario.plan.time_limit);
    let Some(sequence) = scenario.sequence.clone() else {
        return Err(UsageError {
            flag: "scenario",
            value: path.display().to_string(),
            expected: "a [sequence] table (the sequencer is not available yet)".into(),
        }
        .into());
    };
    let target = output_dir(out)?;
    check_environment(&ipopt)?;
    Ok((scenario, ipopt, sequence, target))
}

/// Loads a scenario for `plan`: the scenario, the IPOPT settings (checked
/// against IPOPT, bounded by the time limit), `--out` checked.
fn load_for_plan(
    path: &Path,
    out: &Path,
    options: &[String],
    steps: trajopt::StepMode,
) -> Result<(scenario::Scenario, trajopt::IpoptSettings, outdir::Target)> {
    let mut scenario = scenario::load(path)?;
    scenario.plan.steps = steps;
    let mut ipopt = ipopt_settings(options)?;
    ipopt.ipopt_max_cpu_time = Some(scenario.plan.time_limit);
    let target = output_dir(out)?;
    check_environment(&ipopt)?;
    Ok((scenario, ipopt, target))
}

/// A progress bar over the candidates (on standard error, drawn only when
/// it is a terminal).
struct Bar(indicatif::ProgressBar);

impl volley::pipeline::Progress for Bar {
    fn finished(&self, _k: usize, c: &volley::pipeline::Ranked) {
        let what = if c.achieved() {
            "achieved"
        } else {
            "not achieved"
        };
        self.0
            .set_message(format!("{} candidate {what}", c.proposal.source.name()));
        self.0.inc(1);
    }
}

/// `volley plan`: the proposals (the fixed `[sequence]`, or the
/// sequencer's), each optimized, run in closed loop and tried under
/// perturbation, ranked; write plan.json and the plots of the best.
fn plan(
    path: &Path,
    out: &Path,
    options: &[String],
    realtime: bool,
    steps: trajopt::StepMode,
) -> Result<ExitCode> {
    let (scenario, ipopt, target) = load_for_plan(path, out, options, steps)?;
    let dir = open_out(target)?;
    // The time limit runs from here: after the inputs are checked and
    // `--out`'s lock is held (a wait for another run does not count).
    let started = std::time::Instant::now();
    let volley::plan::Proposals {
        list: proposals,
        cut_by_time,
        why,
    } = volley::plan::proposals(&scenario).context("the sequencer could not run")?;
    let sequenced = started.elapsed().as_secs_f64();
    let bar = Bar(indicatif::ProgressBar::new(proposals.len() as u64));
    bar.0.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} candidates  {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let volley::plan::PlanRun {
        mut doc,
        candidates,
    } = volley::plan::run_proposals(&scenario, proposals, &ipopt, realtime, started, &bar);
    doc.sequencer_cut_by_time = cut_by_time;
    if let Some(why) = &why {
        if doc.achieved != Some(true) {
            doc.failure = Some(match &doc.failure {
                Some(f) => format!("{f}; {why}"),
                None => why.clone(),
            });
        }
    }
    bar.0.finish_and_clear();
    output::write_json(&dir.dir().join("plan.json"), &doc)?;
    let best_run = candidates.first().and_then(volley::pipeline::Ranked::run);
    let plots = volley::plots::PlotInput::of_plan(&scenario.task, &doc, best_run);
    if plots.plan.is_some() || plots.run.is_some() {
        volley::plots::write_plots(&plots, dir.dir()).context("writing the plots")?;
    }
    dir.commit()?;
    say(&format!(
        "{}: {} candidate(s) in {:.2} s (sequencer {:.2} s)",
        scenario.name,
        candidates.len(),
        started.elapsed().as_secs_f64(),
        sequenced
    ))?;
    if cut_by_time {
        let settings = volley::plan::sequencer_settings(&scenario);
        say(&format!(
            "  {}",
            volley::plan::sequencer_cut_warning(&settings)
        ))?;
    }
    for (rank, c) in candidates.iter().enumerate() {
        say(&candidate_line(rank, c))?;
    }
    if let Some(sim) = &doc.simulation {
        let errors: Vec<String> = sim.ball_errors.iter().map(|e| format!("{e:.4}")).collect();
        say(&format!(
            "  chosen: candidate 0; ball errors [{}] m; re-plans {}",
            errors.join(", "),
            sim.replans.len()
        ))?;
    }
    say(&format!("  achieved: {}", doc.achieved.unwrap_or(false)))?;
    if let Some(f) = &doc.failure {
        say(&format!("  failure: {f}"))?;
    }
    Ok(if doc.achieved == Some(true) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// One line per ranked candidate: source, impacts, NLP, verdict, trials.
fn candidate_line(rank: usize, c: &volley::pipeline::Ranked) -> String {
    let nlp = c.outcome().map_or("NLP not run".to_owned(), |o| {
        format!(
            "NLP {} ({} it, {:.3} s)",
            o.solution.status.as_str(),
            o.solution.iterations,
            o.solution.seconds
        )
    });
    let trials = c.robustness().map_or(String::new(), |r| {
        let mut cut = if r.cut_off > 0 {
            format!("; {} cut off by the time limit", r.cut_off)
        } else {
            String::new()
        };
        if r.stopped > 0 {
            cut.push_str(&format!(
                "; {} stopped by the race: it cannot be the best",
                r.stopped
            ));
        }
        format!(
            ", trials {}/{} (lower bound {:.2}{cut})",
            r.achieved, r.trials, r.lower_bound
        )
    });
    let cost = c
        .proposal
        .abstract_cost
        .map_or(String::new(), |v| format!(", cost {v:.2}"));
    format!(
        "  {rank}. {} ({} impacts{cost}): {nlp}, {}{trials}",
        c.proposal.source.name(),
        c.proposal.sequence.len(),
        if c.achieved() {
            "achieved"
        } else {
            "not achieved"
        },
    )
}

/// `volley sequence`: the sequencer's candidates and their abstract costs,
/// no NLP.
fn sequence(path: &Path, json: bool) -> Result<ExitCode> {
    let started = std::time::Instant::now();
    let scenario = scenario::load(path)?;
    let settings = volley::plan::sequencer_settings(&scenario);
    let proposed =
        sequencer::propose(&scenario.task, &settings).context("the sequencer could not run")?;
    let found = &proposed.candidates;
    let why = volley::plan::nothing_proposed(&scenario.task, &settings, found)
        .context("the sequencer's diagnosis could not run")?;
    if json {
        #[derive(serde::Serialize)]
        struct Entry<'a> {
            sequence: &'a [task::Impact],
            source: &'static str,
            abstract_cost: f64,
        }
        #[derive(serde::Serialize)]
        struct Doc<'a> {
            candidates: Vec<Entry<'a>>,
            cut_by_time: bool,
            #[serde(skip_serializing_if = "Option::is_none")]
            why: Option<&'a str>,
        }
        let doc = Doc {
            candidates: found
                .iter()
                .map(|c| Entry {
                    sequence: &c.sequence,
                    source: c.source.name(),
                    abstract_cost: c.abstract_cost,
                })
                .collect(),
            cut_by_time: proposed.cut_by_time,
            why: why.as_deref(),
        };
        output::check_finite(&doc)?;
        say(&serde_json::to_string(&doc).context("serialising the candidates")?)?;
    } else {
        say(&format!(
            "{}: {} candidate(s) in {:.3} s",
            scenario.name,
            found.len(),
            started.elapsed().as_secs_f64()
        ))?;
        if proposed.cut_by_time {
            say(&volley::plan::sequencer_cut_warning(&settings))?;
        }
        for (k, c) in found.iter().enumerate() {
            let impacts: Vec<String> = c
                .sequence
                .iter()
                .map(|m| format!("q{}b{}@{}", m.quad, m.ball, m.knot))
                .collect();
            say(&format!(
                "  {k}. {} cost {:.3}: {}",
                c.source.name(),
                c.abstract_cost,
                impacts.join(" ")
            ))?;
        }
        if let Some(why) = &why {
            say(&format!("  {why}"))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `--duration`: finite, > 0 and at most [`MAX_DURATION`].
fn check_duration(duration: f64) -> Result<()> {
    if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION) {
        return Err(UsageError {
            flag: "--duration",
            value: format!("{duration:?}"),
            expected: format!("a finite time > 0 and <= {MAX_DURATION} s"),
        }
        .into());
    }
    Ok(())
}

/// `volley juggle`: the run, juggle.json and the plots.
fn juggle(
    path: &Path,
    duration: f64,
    out: &Path,
    nominal: bool,
    options: &[String],
) -> Result<ExitCode> {
    check_duration(duration)?;
    let scenario = scenario::load(path)?;
    let mut ipopt = ipopt_settings(options)?;
    ipopt.ipopt_max_cpu_time = Some(scenario.juggle.horizon);
    check_environment(&ipopt)?;
    let target = output_dir(out)?;
    let dir = open_out(target)?;
    let started = std::time::Instant::now();
    let bar = indicatif::ProgressBar::new((duration * 1000.0) as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{bar:30} held {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let run = volley::juggle::run(&scenario, &ipopt, duration, nominal, &mut |held, n| {
        bar.set_position((held * 1000.0) as u64);
        bar.set_message(format!("{held:.1} s, {n} impacts"));
    })
    .context("the juggle could not run")?;
    bar.finish_and_clear();
    let doc = volley::juggle::JuggleDoc::of(&scenario.name, scenario.task.model.balls.len(), &run);
    output::write_json(&dir.dir().join("juggle.json"), &doc)?;
    let loop_run = control::LoopRun {
        log: run.log.clone(),
        status: sim::hybrid::SimStatus::ReachedEnd,
        replans: Vec::new(),
        impacts: Vec::new(),
        verdict: control::Verdict {
            achieved: run.completed(),
            failure: run.failure.clone(),
            ball_errors: Vec::new(),
            goal_margin: 0.0,
        },
        out_of_time: None,
        plan: None,
    };
    let settings = scenario.plan.closed_loop();
    let plots = volley::plots::PlotInput {
        name: &scenario.name,
        task: &scenario.task,
        plan: None,
        run: Some(volley::plots::PlotRun {
            run: &loop_run,
            settings: &settings,
        }),
        achieved: Some(run.completed()),
        failure: run.failure.as_deref(),
    };
    // A juggle whose first window was not planned has no samples to plot.
    if !run.log.t.is_empty() {
        volley::plots::write_plots(&plots, dir.dir()).context("writing the plots")?;
    }
    let over_time = volley::plots::juggle::JugglePlot {
        name: scenario.name.clone(),
        stations: scenario
            .task
            .ball_goals
            .iter()
            .map(|g| (g.position[1], g.tolerance))
            .collect(),
        apexes: run
            .impacts
            .iter()
            .filter_map(|m| m.apex.map(|a| (m.t, m.ball, a[1])))
            .collect(),
        slack: run
            .windows
            .iter()
            .filter(|w| w.slack.is_finite())
            .map(|w| (w.t, w.slack))
            .collect(),
        held: run.held,
    };
    output::write_atomic(
        &dir.dir().join("juggle.svg"),
        volley::plots::juggle::juggle_svg(&over_time).as_bytes(),
    )?;
    dir.commit()?;
    let wall = started.elapsed().as_secs_f64();
    let r = &doc.replans;
    say(&format!(
        "{}: held {:.2} of {duration} s, {} impacts, re-plans median {:.4} s p95 {:.4} s max {:.4} s, worst slack {}, wall {wall:.1} s",
        scenario.name,
        doc.held,
        doc.impacts.len(),
        r.median_s,
        r.p95_s,
        r.max_s,
        r.worst_slack_s.map_or("-".to_owned(), |s| format!("{s:.3} s")),
    ))?;
    if let Some(f) = &doc.failure {
        say(&format!("  failure: {f}"))?;
    }
    Ok(if doc.completed {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `volley optimize`: load, optimize the fixed sequence, write plan.json.
fn optimize(
    path: &Path,
    out: &Path,
    options: &[String],
    steps: trajopt::StepMode,
) -> Result<ExitCode> {
    let (scenario, ipopt, sequence, target) = load_fixed(path, out, options, steps)?;
    let dir = open_out(target)?;
    let outcome = trajopt::optimize(
        &scenario.task,
        &sequence,
        &scenario.plan.collocation(),
        &ipopt,
        None,
    )
    .map_err(|e| trajopt_error(e, options))?;
    let planning = volley::plan::PlanningDoc {
        task: scenario.task.clone(),
        collocation: scenario.plan.collocation(),
        closed_loop: scenario.plan.closed_loop(),
        ipopt: ipopt.clone(),
    };
    let doc = volley::plan::fixed_plan_doc(&scenario.name, &sequence, &outcome, planning);
    output::write_json(&dir.dir().join("plan.json"), &doc)?;
    dir.commit()?;
    let s = &outcome.solution;
    say(&format!(
        "{}: {} ({}) in {} iterations, {:.3} s, objective {:.4}, max violation {:.2e}",
        scenario.name,
        s.status.as_str(),
        s.status_name,
        s.iterations,
        s.seconds,
        s.objective,
        s.max_violation
    ))?;
    if let Some(f) = &doc.failure {
        say(&format!("failure: {f}"))?;
    }
    Ok(if outcome.solved() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// Most trials `evaluate` draws.
const MAX_TRIALS: usize = 10_000;

/// `volley evaluate`: load the plan and the scenario, check their bodies,
/// run the trials, write evaluation.json.
fn evaluate(
    plan_path: &Path,
    scenario_path: &Path,
    out: &Path,
    trials: usize,
    overrides: volley::evaluate::Overrides,
) -> Result<ExitCode> {
    if !(1..=MAX_TRIALS).contains(&trials) {
        return Err(UsageError {
            flag: "--trials",
            value: trials.to_string(),
            expected: format!("an integer in 1..={MAX_TRIALS}"),
        }
        .into());
    }
    let plan = volley::evaluate::load_plan(plan_path)?;
    let scenario = scenario::load(scenario_path)?;
    volley::evaluate::check_bodies(&plan, plan_path, &scenario)?;
    let target = output_dir(out)?;
    if target.holds(plan_path) {
        return Err(UsageError {
            flag: "--out",
            value: out.display().to_string(),
            expected: format!(
                "a directory other than the one of the plan evaluated ({}): a run replaces \
                 its --out as a whole",
                plan_path.display()
            ),
        }
        .into());
    }
    check_environment(&plan.planning.ipopt)?;
    let dir = open_out(target)?;
    let started = std::time::Instant::now();
    let doc = volley::evaluate::evaluate(&plan, &scenario, trials, started, overrides)
        .context("the closed loop could not run")?;
    if let Some(why) = volley::evaluate::environment_failure(&doc) {
        return Err(anyhow::anyhow!(
            "a re-plan could not run, so the evaluation is not the plan's: {why}"
        ));
    }
    output::write_json(&dir.dir().join("evaluation.json"), &doc)?;
    dir.commit()?;
    let target = out.join("evaluation.json");
    let cut = if doc.cut_off > 0 {
        format!(", {} more cut off by the time limit", doc.cut_off)
    } else {
        String::new()
    };
    say(&format!(
        "{} in {}: {} of {} trials achieved (rate {:.3}, Wilson 95 % lower bound {:.3}{cut}); wrote {}",
        doc.plan,
        doc.scenario,
        doc.achieved,
        doc.trials.len() - doc.cut_off,
        doc.rate,
        doc.lower_bound,
        target.display()
    ))?;
    for (k, t) in doc.trials.iter().enumerate().filter(|(_, t)| !t.achieved) {
        if let Some(f) = &t.failure {
            say(&format!("  trial {k} (seed {}): {f}", t.seed))?;
        }
    }
    Ok(if doc.achieved == doc.trials.len() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// `volley simulate`: validate, load, run hover, judge, write, summarise.
fn simulate(path: &Path, duration: f64, out: &Path) -> Result<ExitCode> {
    check_duration(duration)?;
    let scenario = scenario::load(path)?;
    let rate = scenario.plan.control_rate;
    let task = &scenario.task;
    let per_sample = (8 * task.model.quads.len() + 4 * task.model.balls.len()) as f64;
    if duration * rate * per_sample > MAX_LOG_NUMBERS {
        return Err(UsageError {
            flag: "--duration",
            value: format!("{duration:?}"),
            expected: format!(
                "--duration × plan.control_rate ({rate:?} Hz) × {per_sample} logged numbers per \
                 sample <= {MAX_LOG_NUMBERS:e}"
            ),
        }
        .into());
    }
    let target = output_dir(out)?;
    let dir = open_out(target)?;
    let mut sim = Simulator::new(
        &task.model,
        task.start.clone(),
        rate,
        SimSettings::default(),
    )
    .context("cannot set up the simulator")?;
    let mut controller = Hover::new(&task.model);
    let status = sim.advance_to(duration, &mut controller);
    let log = sim.into_log();
    let verdict = control::judge(task, &log, &status);
    let doc = SimulationDoc::new(&log, &verdict);
    let file = SimulationFile::new(&scenario.name, "hover", duration, doc);

    let target = out.join("simulation.json");
    let cannot = || format!("cannot write {}", target.display());
    output::write_json(&dir.dir().join("simulation.json"), &file).with_context(cannot)?;
    dir.commit()?;

    let sim = &file.simulation;
    say(&summary_line(&file, &target))?;
    Ok(if sim.achieved {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    })
}

/// One line: scenario, final time, events by kind, verdict, ball errors, file.
fn summary_line(file: &SimulationFile, target: &Path) -> String {
    let sim = &file.simulation;
    let mut kinds: Vec<(&str, usize)> = Vec::new();
    for e in &sim.events {
        let kind = e.kind.as_str();
        match kinds.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, n)) => *n += 1,
            None => kinds.push((kind, 1)),
        }
    }
    let events = if kinds.is_empty() {
        "0 events".to_owned()
    } else {
        let parts: Vec<String> = kinds.iter().map(|(k, n)| format!("{n} {k}")).collect();
        format!(
            "{} {} ({})",
            sim.events.len(),
            if sim.events.len() == 1 {
                "event"
            } else {
                "events"
            },
            parts.join(", ")
        )
    };
    let errors: Vec<String> = sim.ball_errors.iter().map(|e| format!("{e:.3}")).collect();
    let verdict = match &sim.failure {
        None => "achieved: yes".to_owned(),
        Some(why) => format!("achieved: no ({why})"),
    };
    let t_end = sim.t.last().copied().unwrap_or(0.0);
    format!(
        "{}: {} to t = {t_end:.3} s: {events}; {verdict}; ball errors [{}] m; wrote {}",
        file.scenario,
        file.controller,
        errors.join(", "),
        target.display()
    )
}

/// 2 when the error (or one of its causes) is bad input, else 1.
fn exit_status(err: &anyhow::Error) -> u8 {
    let bad_input = err.chain().any(|cause| {
        cause.is::<ScenarioError>()
            || cause.is::<UsageError>()
            || cause.is::<volley::evaluate::EvaluateError>()
            || cause
                .downcast_ref::<OutDirError>()
                .is_some_and(OutDirError::is_bad_input)
    });
    if bad_input {
        2
    } else {
        1
    }
}
