//! `volley bench`: a measured summary of the planner's speed.
//!
//! * cold solves of the seed paper's two tasks (median over repetitions,
//!   iterations, time per iteration);
//! * growth with the number of knots N ∈ {40, 80, 160} on paper-single-ball
//!   (impact knots scaled with N) and with 1–3 balls (k quads carrying k
//!   balls side by side, the paper-two-by-two pattern);
//! * the closed loop of paper-two-by-two: re-plan latency (median, max)
//!   and the run's total wall time;
//! * 20 perturbed trials of paper-two-by-two and of four-quad-crossing
//!   (four quads, two balls that cross), with and without the advanced
//!   step: trials per second and re-plan latency (median, p95, max, by
//!   path);
//! * the simulator's real-time factor (3 quads + 3 balls, 10 s at 200 Hz).

use crate::scenario::{self, Scenario};
use control::closed_loop::run;
use control::{LoopProblem, ReplanRule};
use std::path::Path;
use std::time::Instant;
use task::{Impact, Task};
use trajopt::{optimize, CollocationSettings, IpoptSettings, SolveStatus};

/// One row of the summary.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Row {
    /// What was measured.
    pub case: String,
    /// Median wall time, s.
    pub seconds: f64,
    /// IPOPT iterations (of the median run), if a solve.
    pub iterations: Option<usize>,
    /// Extra figures in words.
    pub note: String,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

fn solve_row(
    case: &str,
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    reps: usize,
) -> Row {
    let ipopt = IpoptSettings::default();
    let mut times = Vec::new();
    let mut iterations = None;
    let mut status = SolveStatus::Error;
    for _ in 0..reps {
        match optimize(task, impacts, settings, &ipopt, None) {
            Ok(out) => {
                times.push(out.solution.seconds);
                iterations = Some(out.solution.iterations);
                status = out.solution.status;
            }
            Err(e) => {
                return Row {
                    case: case.into(),
                    seconds: f64::NAN,
                    iterations: None,
                    note: format!("could not run: {e}"),
                }
            }
        }
    }
    let secs = median(&mut times);
    let per = iterations.map_or(String::new(), |it| {
        format!(", {:.1} ms/iteration", 1e3 * secs / it.max(1) as f64)
    });
    Row {
        case: case.into(),
        seconds: secs,
        iterations,
        note: format!("{}{per}", status.as_str()),
    }
}

/// The k-by-k variant of paper-two-by-two: quad i and ball i start at
/// x = 1.5 (i − 1) and move 1.5 m right; impacts at knots 20 + 3i, 45 + 3i, 70 + 3i.
fn k_by_k(base: &Scenario, k: usize) -> (Task, Vec<Impact>) {
    let mut task = base.task.clone();
    let q0 = base.task.model.quads[0];
    let b0 = base.task.model.balls[0];
    task.model.quads = vec![q0; k];
    task.model.balls = vec![b0; k];
    let goal = task.ball_goals[0].clone();
    task.start.quads.clear();
    task.start.balls.clear();
    task.quad_goals.clear();
    task.ball_goals.clear();
    for i in 0..k {
        let x = -1.5 + 1.5 * i as f64;
        task.start
            .quads
            .push(sim::QuadState::new(x, 0.4, 0.0, 0.0, 0.0, 0.0));
        task.start.balls.push(sim::BallState::new(x, 1.0, 0.0, 0.0));
        task.quad_goals
            .push(Some(sim::QuadState::new(x + 1.5, 0.4, 0.0, 0.0, 0.0, 0.0)));
        let mut g = goal.clone();
        g.position = nalgebra::Vector2::new(x + 1.5, 1.0);
        task.ball_goals.push(g);
    }
    let impacts = (0..k)
        .flat_map(|i| [20, 45, 70].map(|knot| Impact::new(i, i, knot + 3 * i)))
        .collect();
    (task, impacts)
}

/// Runs every measurement; `reps` repetitions of each cold solve.
pub fn run_all(root: &Path, reps: usize) -> anyhow::Result<Vec<Row>> {
    let single = scenario::load(&root.join("scenarios/paper-single-ball.toml"))?;
    let two = scenario::load(&root.join("scenarios/paper-two-by-two.toml"))?;
    let seq = |s: &Scenario| s.sequence.clone().unwrap_or_default();
    let mut rows = Vec::new();
    for s in [&single, &two] {
        rows.push(solve_row(
            &format!("cold solve {}", s.name),
            &s.task,
            &seq(s),
            &s.plan.collocation(),
            reps,
        ));
    }
    for n in [40usize, 80, 160] {
        let mut settings = single.plan.collocation();
        settings.knots = n;
        let impacts: Vec<Impact> = seq(&single)
            .iter()
            .map(|m| Impact {
                knot: m.knot * n / 80,
                ..*m
            })
            .collect();
        rows.push(solve_row(
            &format!("paper-single-ball, N = {n}"),
            &single.task,
            &impacts,
            &settings,
            reps.min(3),
        ));
    }
    for k in 1..=3 {
        let (task, impacts) = k_by_k(&two, k);
        rows.push(solve_row(
            &format!("{k} quad(s) + {k} ball(s), N = 80"),
            &task,
            &impacts,
            &two.plan.collocation(),
            reps.min(3),
        ));
    }
    // The clearance rows' cost (issue: within 2x of the unconstrained
    // solve): paper-two-by-two, 3 x 3 side by side, and the 3 x 3 rotation
    // of scenarios/clearance-rotation.toml, with clearance and quad
    // separation off (0, the seed paper's formulation) and on (defaults).
    let rotation = scenario::load(&root.join("scenarios/clearance-rotation.toml"))?;
    let three = k_by_k(&two, 3);
    let cases: [(&str, &Task, &[Impact], CollocationSettings); 3] = [
        (
            "paper-two-by-two",
            &two.task,
            two.sequence.as_deref().unwrap_or(&[]),
            two.plan.collocation(),
        ),
        (
            "3 x 3 side by side",
            &three.0,
            &three.1,
            two.plan.collocation(),
        ),
        (
            "3 x 3 rotation",
            &rotation.task,
            rotation.sequence.as_deref().unwrap_or(&[]),
            rotation.plan.collocation(),
        ),
    ];
    for (name, task, impacts, on) in cases {
        let off = CollocationSettings {
            clearance: 0.0,
            quad_separation: 0.0,
            ..on.clone()
        };
        for (label, settings) in [("off", off), ("on", on)] {
            rows.push(solve_row(
                &format!("{name}, clearance and quad separation {label}"),
                task,
                impacts,
                &settings,
                reps.min(3),
            ));
        }
    }
    for s in [&single, &two] {
        let mut settings = s.plan.collocation();
        settings.steps = trajopt::StepMode::PerSegment;
        rows.push(solve_row(
            &format!("cold solve {}, --steps per-segment", s.name),
            &s.task,
            &seq(s),
            &settings,
            reps,
        ));
    }
    // Closed loop of paper-two-by-two, with re-planning after each impact
    // (5 re-plans) and after each round (the default, 2 re-plans).
    let ipopt = IpoptSettings::default();
    for (steps, replan) in [
        (trajopt::StepMode::PerInterval, ReplanRule::Round),
        (trajopt::StepMode::PerInterval, ReplanRule::Impact),
        (trajopt::StepMode::PerSegment, ReplanRule::Round),
        (trajopt::StepMode::PerSegment, ReplanRule::Impact),
    ] {
        let mut s = two.clone();
        s.plan.steps = steps;
        s.plan.replan = replan;
        let label = format!("{steps:?}, replan = {replan:?}");
        let collocation = s.plan.collocation();
        let Ok(first) = optimize(&s.task, &seq(&s), &collocation, &ipopt, None) else {
            continue;
        };
        let started = Instant::now();
        let problem = LoopProblem {
            task: &s.task,
            collocation: &collocation,
            ipopt: &ipopt,
            settings: &s.plan.closed_loop(),
            deadline: None,
            plant: None,
            lead: 0.0,
            stop: None,
            book: None,
        };
        let r = run(problem, control::ActivePlan::new(&first, &seq(&s), 0.0))?;
        let wall = started.elapsed().as_secs_f64() + first.solution.seconds;
        let mut lat: Vec<f64> = r.replans.iter().map(|p| p.seconds).collect();
        let max = lat.iter().copied().fold(0.0, f64::max);
        let med = median(&mut lat);
        rows.push(Row {
            case: format!("re-plan latency, paper-two-by-two ({label})"),
            seconds: med,
            iterations: None,
            note: format!("median of {} re-plans, max {:.3} s", r.replans.len(), max),
        });
        rows.push(Row {
            case: format!("closed loop paper-two-by-two, total wall time ({label})"),
            seconds: wall,
            iterations: None,
            note: format!(
                "first plan + simulation + re-plans; achieved: {}",
                r.verdict.achieved
            ),
        });
    }
    rows.extend(batch_rows(&two));
    rows.extend(sequencer_rows(&two));
    rows.extend(trial_rows("paper-two-by-two", &two)?);
    let crossing = scenario::load(&root.join("scenarios/four-quad-crossing.toml"))?;
    rows.extend(trial_rows("four-quad-crossing", &crossing)?);
    rows.extend(simulator_rows()?);
    Ok(rows)
}

/// Perturbed closed-loop trials of a task's plan ([robustness] defaults:
/// 2 cm, 5 cm/s, 5 %, 2 %), 20 of them on every core, re-plans included,
/// with the advanced step (re-plans solved ahead and corrected, the
/// trials sharing the nominal world's solves ahead, their making counted) and
/// without it (each re-plan a warm IPOPT solve at its instant): trials
/// per second, success, and re-plan latency (median, p95, max, overall
/// and by path) over every trial's re-plans.
fn trial_rows(name: &str, s: &Scenario) -> anyhow::Result<Vec<Row>> {
    let collocation = s.plan.collocation();
    let ipopt = IpoptSettings::default();
    // The fixed sequence, else the first of the sequencer's candidates
    // whose NLP solves.
    let list = match &s.sequence {
        Some(seq) => vec![seq.clone()],
        None => crate::plan::proposals(s)?
            .list
            .into_iter()
            .map(|p| p.sequence)
            .collect(),
    };
    let Some((impacts, first)) = list.into_iter().find_map(|impacts| {
        optimize(&s.task, &impacts, &collocation, &ipopt, None)
            .ok()
            .filter(trajopt::Outcome::solved)
            .map(|o| (impacts, o))
    }) else {
        return Ok(vec![Row {
            case: format!("perturbed closed-loop trials, {name}"),
            seconds: f64::NAN,
            iterations: None,
            note: "no sequence solved".into(),
        }]);
    };
    let mut rows = Vec::new();
    for advanced_step in [true, false] {
        let settings = control::LoopSettings {
            advanced_step,
            ..s.plan.closed_loop()
        };
        let problem = LoopProblem {
            task: &s.task,
            collocation: &collocation,
            ipopt: &ipopt,
            settings: &settings,
            deadline: None,
            plant: None,
            lead: 0.0,
            stop: None,
            book: None,
        };
        let robustness = control::RobustnessSettings {
            trials: 20,
            ..s.robustness
        };
        let started = Instant::now();
        let trials = control::robustness::trials_with(
            problem,
            &control::Plant::nominal(&s.task),
            &control::ActivePlan::new(&first, &impacts, 0.0),
            &robustness,
            control::robustness::Trial::without_samples,
        )?;
        let wall = started.elapsed().as_secs_f64();
        let r = control::Robustness::of(&trials);
        let label = if advanced_step {
            "advanced step, the solves ahead shared"
        } else {
            "re-plans solved at their instant"
        };
        rows.push(Row {
            case: format!("perturbed closed-loop trials, {name} (20 on every core, {label})"),
            seconds: wall,
            iterations: None,
            note: format!(
                "{:.1} trials/s; {} of {} achieved (Wilson lower bound {:.2})",
                r.trials as f64 / wall.max(1e-12),
                r.achieved,
                r.trials,
                r.lower_bound
            ),
        });
        let replans: Vec<&control::ReplanRecord> =
            trials.iter().flat_map(|t| &t.run.replans).collect();
        let mut paths: Vec<Option<control::ReplanPath>> = vec![None];
        for r in &replans {
            if !paths.contains(&Some(r.path)) {
                paths.push(Some(r.path));
            }
        }
        for path in paths {
            let mut lat: Vec<f64> = replans
                .iter()
                .filter(|r| path.is_none_or(|p| r.path == p))
                .map(|r| r.seconds)
                .collect();
            if lat.is_empty() {
                continue;
            }
            lat.sort_by(f64::total_cmp);
            let n = lat.len();
            let p95 = lat[((n as f64 * 0.95).ceil() as usize).clamp(1, n) - 1];
            let max = lat[n - 1];
            let med = median(&mut lat);
            let which = path.map_or("all".to_owned(), |p| format!("{p:?}").to_lowercase());
            rows.push(Row {
                case: format!("re-plan latency, {name} ({label}; {which})"),
                seconds: med,
                iterations: None,
                note: format!(
                    "median of {n} re-plans of 20 trials; p95 {:.4} s, max {:.4} s",
                    p95, max
                ),
            });
        }
    }
    Ok(rows)
}

/// The sequencer alone (`sequencer::bench::rows`: graph search on 1×1×4,
/// 2×2×8 and 3×3×12 transport tasks, the MILP on 1×1), and the whole plan
/// of paper-two-by-two without its sequence (sequencer, every candidate's
/// NLP and closed loop), with and without the 20 perturbed trials.
fn sequencer_rows(two: &Scenario) -> Vec<Row> {
    let mut rows: Vec<Row> = sequencer::bench::rows()
        .into_iter()
        .map(|(case, seconds, note)| Row {
            case,
            seconds,
            iterations: None,
            note,
        })
        .collect();
    for trials in [0, 20] {
        let mut free = two.clone();
        free.sequence = None;
        free.robustness.trials = trials;
        let started = Instant::now();
        let Ok(crate::plan::Proposals {
            list: proposals, ..
        }) = crate::plan::proposals(&free)
        else {
            continue;
        };
        let n = proposals.len();
        let run = crate::plan::run_proposals(
            &free,
            proposals,
            &IpoptSettings::default(),
            false,
            started,
            &(),
        );
        let achieved = run.candidates.iter().filter(|c| c.achieved()).count();
        rows.push(Row {
            case: format!(
                "volley plan paper-two-by-two without its sequence, {trials} trials per candidate"
            ),
            seconds: started.elapsed().as_secs_f64(),
            iterations: None,
            note: format!(
                "{n} candidates, {achieved} achieved; chosen: {}",
                run.candidates
                    .first()
                    .map_or("none", |c| c.proposal.source.name())
            ),
        });
    }
    rows
}

/// K = 4 candidates (paper-two-by-two's sequence) solved one by one and on
/// every core at once (trajopt::bench::solve_batch).
fn batch_rows(two: &Scenario) -> Vec<Row> {
    use trajopt::bench::{solve_batch, Job};
    let job = Job {
        task: two.task.clone(),
        impacts: two.sequence.clone().unwrap_or_default(),
        settings: two.plan.collocation(),
    };
    let jobs = vec![job; 4];
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let ipopt = IpoptSettings::default();
    let (serial, solved_serial) = solve_batch(&jobs, &ipopt, 1);
    let (parallel, solved_parallel) = solve_batch(&jobs, &ipopt, cores);
    vec![
        Row {
            case: "4 candidates (paper-two-by-two), one by one".into(),
            seconds: serial,
            iterations: None,
            note: format!("{solved_serial} of 4 solved"),
        },
        Row {
            case: format!("4 candidates (paper-two-by-two), on {cores} cores"),
            seconds: parallel,
            iterations: None,
            note: format!(
                "{solved_parallel} of 4 solved; {:.2}x the one-by-one speed",
                serial / parallel.max(1e-12)
            ),
        },
    ]
}

/// The simulator's benchmark (`sim::bench`: 3 quads + 3 balls, 10 s at
/// 200 Hz), run 50 times by one restarted simulator and 50 times by a new
/// simulator each: median wall time per run and real-time factor.
fn simulator_rows() -> anyhow::Result<Vec<Row>> {
    use sim::bench::Repeat;
    let (model, start) = sim::bench::scene([0.0; 3]);
    let runs = 50;
    let mut rows = Vec::new();
    for (repeat, how) in [
        (Repeat::Restarted, "one simulator restarted"),
        (Repeat::Fresh, "a new simulator per run"),
    ] {
        let (wall, events) = sim::bench::median_run_time(&model, &start, runs, repeat)?;
        rows.push(Row {
            case: format!("simulator, 3 quads + 3 balls, 10 s at 200 Hz ({how})"),
            seconds: wall,
            iterations: None,
            note: format!(
                "median of {runs} runs, {events} events each: {:.3} ms per run, real-time factor {:.0}x",
                wall * 1e3,
                sim::bench::DURATION / wall
            ),
        });
    }
    Ok(rows)
}

/// The rows as a Markdown table.
pub fn table(rows: &[Row]) -> String {
    let mut s = String::from("| case | seconds | iterations | note |\n| --- | --- | --- | --- |\n");
    for r in rows {
        let it = r.iterations.map_or("-".to_string(), |i| i.to_string());
        s.push_str(&format!(
            "| {} | {:.3} | {} | {} |\n",
            r.case, r.seconds, it, r.note
        ));
    }
    s
}
