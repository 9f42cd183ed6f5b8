//! Robustness of the closed loop in perturbed worlds (issue 15's target:
//! at least 90 % of the runs achieved under the default perturbation).
//! These run the optimizer: use `--release`.

#[path = "../../trajopt/tests/common.rs"]
mod common;

use control::robustness::{trials, Plant, Robustness};
use control::{ActivePlan, LoopProblem, LoopSettings, RobustnessSettings};
use trajopt::{optimize, IpoptSettings};

/// The success rate of paper-two-by-two's plan in `n` seeded worlds of the
/// default perturbation (or, with `only_restitution`, of its restitution
/// alone), run with `settings`.
fn two_by_two_rate(n: usize, only_restitution: bool, settings: &LoopSettings) -> Robustness {
    let (task, impacts) = common::two_by_two(0.05);
    let collocation = common::settings(80, true);
    let ipopt = IpoptSettings::default();
    let out = common::solved(&task, &impacts, &collocation);
    let problem = LoopProblem::new(&task, &collocation, &ipopt, settings);
    let mut worlds = RobustnessSettings {
        trials: n,
        seed: 1,
        ..RobustnessSettings::default()
    };
    if only_restitution {
        worlds = RobustnessSettings {
            start_position: 0.0,
            start_velocity: 0.0,
            thrust: 0.0,
            ..worlds
        };
    }
    let first = ActivePlan::new(&out, &impacts, 0.0);
    let runs = trials(problem, &Plant::nominal(&task), &first, &worlds).expect("runs");
    Robustness::of(&runs)
}

/// Regression: paper-two-by-two achieved 8 of 20 default-perturbed worlds.
/// Its balls end their last flights (0.40–0.44 s) near the corner of their
/// goal boxes, and a restitution 5 % off at the last impacts moves them
/// 4–7 cm: with the restitution identified from each ball's earlier
/// impacts, the last impacts are planned with the true one.
#[test]
fn paper_two_by_two_is_robust_to_the_default_perturbation() {
    let r = two_by_two_rate(12, false, &LoopSettings::default());
    assert!(r.achieved >= 11, "{r:?}");
}

/// The cause: restitution alone, with the nominal restitution planned
/// throughout, fails about half of the worlds; identified, none.
#[test]
fn restitution_errors_fail_paper_two_by_two_unless_identified() {
    let blind = LoopSettings {
        estimate_restitution: false,
        ..LoopSettings::default()
    };
    let without = two_by_two_rate(12, true, &blind);
    let with = two_by_two_rate(12, true, &LoopSettings::default());
    assert!(without.achieved <= 9, "{without:?}");
    assert_eq!(with.achieved, with.trials, "{with:?}");
}

/// Trials that the deadline stops before their end are set apart, not
/// counted as failures of the plan: with the deadline already passed every
/// trial is cut off and none is counted.
#[test]
fn trials_cut_off_by_the_deadline_are_not_counted() {
    let (task, impacts) = common::two_by_two(0.05);
    let collocation = common::settings(80, true);
    let ipopt = IpoptSettings::default();
    let out = optimize(&task, &impacts, &collocation, &ipopt, None).expect("runs");
    let settings = LoopSettings::default();
    let problem = LoopProblem {
        deadline: Some(std::time::Instant::now()),
        ..LoopProblem::new(&task, &collocation, &ipopt, &settings)
    };
    let worlds = RobustnessSettings {
        trials: 4,
        ..RobustnessSettings::default()
    };
    let first = ActivePlan::new(&out, &impacts, 0.0);
    let runs = trials(problem, &Plant::nominal(&task), &first, &worlds).expect("runs");
    assert!(runs.iter().all(|t| t.run.out_of_time.is_some()));
    let r = Robustness::of(&runs);
    assert_eq!((r.trials, r.achieved, r.cut_off), (0, 0, 4), "{r:?}");
    assert_eq!(r.lower_bound, 0.0);
}

/// A re-plan whose goal boxes cannot be reached any more (here the ball's
/// restitution is 0.8, not the planned 1, and is not identified, so after
/// its impacts it flies off its box) is solved again with soft goals:
/// recorded as such, solved, and tracked, instead of the old plan being
/// tracked on.
#[test]
fn an_unreachable_box_is_re_planned_with_soft_goals() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = common::settings(80, true);
    let ipopt = IpoptSettings::default();
    let out = common::solved(&task, &impacts, &collocation);
    let settings = LoopSettings {
        estimate_restitution: false,
        ..LoopSettings::default()
    };
    let mut world = Plant::nominal(&task);
    world.model.balls[0].restitution = 0.8;
    let problem = LoopProblem {
        plant: Some(&world),
        ..LoopProblem::new(&task, &collocation, &ipopt, &settings)
    };
    let run =
        control::closed_loop::run(problem, ActivePlan::new(&out, &impacts, 0.0)).expect("runs");
    let soft: Vec<_> = run.replans.iter().filter(|r| r.soft_goals).collect();
    assert!(!soft.is_empty(), "{:?}", run.replans);
    for r in soft {
        assert!(r.status.is_solved(), "{r:?}");
        assert!(r.trajectory.is_some(), "tracked from then on");
    }
}

/// The goal-centring cost: without it an effort-optimal plan ends its
/// balls on the edge of their shrunk goal boxes (margin `goal_margin ·
/// tol`, the smallest the NLP allows), with it well inside, for more effort.
/// The NLP's own objective at the centred plan, the centring term taken
/// out, is at least the uncentred plan's (that one is effort-optimal).
#[test]
fn goal_centring_ends_the_balls_inside_their_boxes_for_more_effort() {
    let (task, impacts) = common::two_by_two(0.05);
    let solve = |goal_weight: f64| {
        let collocation = trajopt::CollocationSettings {
            goal_weight,
            ..common::settings(80, true)
        };
        let out = common::solved(&task, &impacts, &collocation);
        let terms: Vec<(f64, f64)> = task
            .ball_goals
            .iter()
            .zip(&out.trajectory.balls)
            .map(|(g, states)| {
                let last = states.last().expect("knots");
                let p = nalgebra::Vector2::new(last[0], last[1]);
                (
                    g.margin(p),
                    (p - g.position).norm_squared() / g.tolerance.powi(2),
                )
            })
            .collect();
        let centring: f64 = goal_weight * terms.iter().map(|t| t.1).sum::<f64>();
        (out.solution.objective - centring, terms)
    };
    let (effort_off, off) = solve(0.0);
    let (effort_on, on) = solve(1.0);
    for (j, (a, b)) in off.iter().zip(&on).enumerate() {
        assert!(
            (a.0 - 0.25 * 0.05).abs() < 1e-4,
            "ball {j} ends on its shrunk box's edge without centring: margin {}",
            a.0
        );
        assert!(
            b.0 > a.0 + 0.01,
            "ball {j}: margin {} with centring, {} without",
            b.0,
            a.0
        );
    }
    assert!(
        effort_on >= effort_off - 1e-9,
        "{effort_on} vs {effort_off}"
    );
}
