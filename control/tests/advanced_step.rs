//! Advanced-step re-plans (issue 23): a re-plan solved ahead and corrected
//! by its sensitivity is physical, and the closed loop that re-plans so
//! achieves the paper tasks from perturbed starts.
//! These run the optimizer: use `--release`.

#[path = "../../trajopt/tests/common.rs"]
mod common;
#[path = "../../trajopt/tests/recheck/mod.rs"]
mod recheck;

use control::closed_loop::run;
use control::robustness::{trials, Plant};
use control::{ActivePlan, LoopProblem, LoopSettings, ReplanPath, RobustnessSettings};
use recheck::{recheck, Tolerances};
use trajopt::{CollocationSettings, ContactMode, IpoptSettings, SolveStatus, Task};

fn central() -> CollocationSettings {
    CollocationSettings {
        contact: ContactMode::Center,
        ..CollocationSettings::default()
    }
}

/// A corrected point meets the rows to the correction's tolerance (1e-5),
/// not IPOPT's: the exact checks get that much room.
const CORRECTED: Tolerances = Tolerances {
    exact: 2e-5,
    rk4: 2e-3,
    goal_fraction: 1.0,
};

/// The paper's single-ball task from a start 2 cm off in the ball's height
/// and 1 cm in the quad's x: the re-plans are corrections of the ones
/// solved ahead (no IPOPT iteration at their instant), and each corrected
/// plan passes the independent re-check of physics.md (ballistic balls,
/// the reset law at each impact, quads consistent with RK4 of their
/// inputs, bounds and goals). The run is achieved.
#[test]
fn corrected_replans_pass_the_independent_recheck() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = common::solved(&task, &impacts, &collocation);
    let mut world = task.clone();
    world.start.balls[0][1] += 0.02;
    world.start.quads[0][0] += 0.01;
    let plant = Plant {
        start: world.start.clone(),
        ..Plant::nominal(&task)
    };
    let ipopt = IpoptSettings::default();
    let settings = LoopSettings::default();
    let problem = LoopProblem {
        plant: Some(&plant),
        ..LoopProblem::new(&task, &collocation, &ipopt, &settings)
    };
    let run = run(problem, ActivePlan::new(&first, &impacts, 0.0)).expect("runs");
    assert!(run.verdict.achieved, "{:?}", run.verdict.failure);
    let corrected: Vec<_> = run
        .replans
        .iter()
        .filter(|r| r.path == ReplanPath::Sensitivity)
        .collect();
    assert!(
        !corrected.is_empty(),
        "no re-plan was corrected: {:?}",
        run.replans
            .iter()
            .map(|r| (r.t, r.path, r.refused.clone()))
            .collect::<Vec<_>>()
    );
    for r in corrected {
        assert_eq!(r.status, SolveStatus::Solved);
        assert_eq!(r.iterations, 0);
        let ahead = r.ahead.as_ref().expect("solved ahead");
        assert!(ahead.iterations > 0 && ahead.seconds.is_finite());
        let tr = r.trajectory.as_ref().expect("a tracked re-plan");
        let worst = recheck(&task, tr, &CORRECTED);
        println!("re-plan at {:.3} s: RK4 mismatch {worst:.2e}", r.t);
    }
}

/// Runs `n` worlds of `task`'s plan with `settings`, their starts
/// perturbed as by default (2 cm, 5 cm/s) and nothing else; returns
/// (achieved, re-plans, re-plans corrected).
fn perturbed(
    task: &Task,
    impacts: &[trajopt::Impact],
    collocation: &CollocationSettings,
    settings: &LoopSettings,
    n: usize,
) -> (usize, usize, usize) {
    let first = common::solved(task, impacts, collocation);
    let ipopt = IpoptSettings::default();
    let problem = LoopProblem::new(task, collocation, &ipopt, settings);
    let worlds = RobustnessSettings {
        trials: n,
        seed: 1,
        restitution: 0.0,
        thrust: 0.0,
        ..RobustnessSettings::default()
    };
    let first = ActivePlan::new(&first, impacts, 0.0);
    let runs = trials(problem, &Plant::nominal(task), &first, &worlds).expect("runs");
    let achieved = runs.iter().filter(|t| t.run.verdict.achieved).count();
    for t in runs.iter().filter(|t| !t.run.verdict.achieved) {
        println!("seed {}: {:?}", t.seed, t.run.verdict.failure);
    }
    let replans = runs.iter().map(|t| t.run.replans.len()).sum();
    let corrected = runs
        .iter()
        .flat_map(|t| &t.run.replans)
        .filter(|r| r.path == ReplanPath::Sensitivity)
        .count();
    (achieved, replans, corrected)
}

/// From perturbed starts (the default 2 cm and 5 cm/s), re-plans by the
/// advanced step achieve the paper tasks, most of them corrected, and at
/// least as often as re-plans solved at their instant (measured: 8/8 and
/// 8/8 achieved, 32 of 32 re-plans corrected on each). Without
/// `realtime`, so that the outcome does not depend on the machine's load:
/// with it, a run depends on measured times (with two busy loops beside
/// the suite, two by two fell to 3/8, and 0/8 solving at the instant);
/// the realtime comparison is measured by `volley evaluate --realtime
/// [--no-advanced-step] --trials 20` (README, Benchmarks).
#[test]
fn the_advanced_step_achieves_the_paper_tasks_from_perturbed_starts() {
    let advanced = LoopSettings::default();
    let solve_at_instant = LoopSettings {
        advanced_step: false,
        ..LoopSettings::default()
    };
    let (single, single_impacts) = common::single_ball(0.05);
    let (achieved, replans, corrected) =
        perturbed(&single, &single_impacts, &central(), &advanced, 8);
    println!("single ball: {achieved}/8 achieved, {corrected} of {replans} re-plans corrected");
    assert_eq!(achieved, 8);
    assert!(2 * corrected >= replans, "{corrected} of {replans}");

    let (two, two_impacts) = common::two_by_two(0.05);
    let collocation = common::settings(80, true);
    let (achieved, replans, corrected) = perturbed(&two, &two_impacts, &collocation, &advanced, 8);
    let (without, ..) = perturbed(&two, &two_impacts, &collocation, &solve_at_instant, 8);
    println!(
        "two by two: {achieved}/8 achieved ({without}/8 solving at the instant), \
         {corrected} of {replans} re-plans corrected"
    );
    assert_eq!(achieved, 8);
    assert!(achieved >= without, "{achieved} < {without}");
    assert!(2 * corrected >= replans, "{corrected} of {replans}");
}

/// The trials' shared solves ahead ([`control::closed_loop::book`]): the
/// book of paper-two-by-two's plan holds the first control step's solve
/// ahead and the nominal run's. In a perturbed world (start, restitution,
/// rotor noise as by default), the first re-plan corrects the book's entry
/// (`shared`), and its plan is the one the run's own solve ahead of the
/// same problem gives, to round-off: the book changes what is computed,
/// not what is planned. Over four worlds, most later re-plans correct the
/// book's entries too, and every world is achieved with the book as
/// without it.
#[test]
fn trials_share_the_nominal_solves_ahead() {
    let (task, impacts) = common::two_by_two(0.05);
    let collocation = common::settings(80, true);
    let first = common::solved(&task, &impacts, &collocation);
    let first = ActivePlan::new(&first, &impacts, 0.0);
    let ipopt = IpoptSettings::default();
    let settings = LoopSettings::default();
    let problem = LoopProblem::new(&task, &collocation, &ipopt, &settings);
    let book = control::closed_loop::book(problem, &first).expect("runs");
    // The first step's, and one per round of the nominal run.
    assert!(book.len() >= 2, "{book:?}");
    let worlds = RobustnessSettings::default();
    let nominal = Plant::nominal(&task);
    let (mut later, mut later_shared) = (0, 0);
    for k in 0..4 {
        let plant = Plant::perturbed(&nominal, &worlds, worlds.trial_seed(k));
        let world = LoopProblem {
            plant: Some(&plant),
            ..problem
        };
        let shared = run(
            LoopProblem {
                book: Some(&book),
                ..world
            },
            first.clone(),
        )
        .expect("runs");
        let own = run(world, first.clone()).expect("runs");
        assert!(shared.verdict.achieved, "{k}: {:?}", shared.verdict.failure);
        assert!(own.verdict.achieved, "{k}: {:?}", own.verdict.failure);
        let (a, b) = (&shared.replans[0], &own.replans[0]);
        assert_eq!(a.t, b.t);
        assert_eq!(a.path, ReplanPath::Sensitivity, "{:?}", a.refused);
        assert!(a.ahead.is_some_and(|r| r.shared));
        assert!(b.ahead.is_some_and(|r| !r.shared));
        let (ta, tb) = (
            a.trajectory.as_ref().expect("tracked"),
            b.trajectory.as_ref().expect("tracked"),
        );
        let worst = ta
            .quads
            .iter()
            .flatten()
            .zip(tb.quads.iter().flatten())
            .flat_map(|(x, y)| x.iter().zip(y.iter()).map(|(p, q)| (p - q).abs()))
            .fold(0.0_f64, f64::max);
        assert!(
            worst < 1e-9,
            "world {k}: the first re-plans differ by {worst:e}"
        );
        later += shared.replans.len() - 1;
        later_shared += shared.replans[1..]
            .iter()
            .filter(|r| r.path == ReplanPath::Sensitivity && r.ahead.is_some_and(|a| a.shared))
            .count();
    }
    println!("later re-plans: {later_shared} of {later} corrected from the book");
    assert!(2 * later_shared >= later, "{later_shared} of {later}");
}
