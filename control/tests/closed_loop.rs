//! The closed loop from the library API: tracking through late impacts,
//! failed re-plans, the re-plan delay, and the warm-start shift.
//! These run the optimizer: use `--release`.

#[path = "../../trajopt/tests/common.rs"]
mod common;

use control::closed_loop::run;
use control::replan::{shift, ActivePlan};
use control::{LoopProblem, LoopSettings, ReplanRule};
use sim::hybrid::{EventKind, SimStatus};
use trajopt::{optimize, CollocationSettings, ContactMode, IpoptSettings, SolveStatus};

fn central() -> CollocationSettings {
    CollocationSettings {
        contact: ContactMode::Center,
        ..CollocationSettings::default()
    }
}

use common::solved;

#[test]
fn a_ball_arriving_off_schedule_does_not_destabilise_the_quad() {
    // Plan for the nominal start, then run the closed loop (no re-planning)
    // with the ball 4 cm higher: it reaches the quad ~12 ms late.
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = solved(&task, &impacts, &collocation);
    let mut late = task.clone();
    late.start.balls[0][1] += 0.04;
    let settings = LoopSettings {
        replan: ReplanRule::Never,
        ..LoopSettings::default()
    };
    let ipopt = IpoptSettings::default();
    let problem = LoopProblem::new(&late, &collocation, &ipopt, &settings);
    let run = run(problem, ActivePlan::new(&first, &impacts, 0.0)).expect("runs");
    assert!(
        matches!(run.status, SimStatus::ReachedEnd),
        "{:?}",
        run.status
    );
    let first_event = run.log.events.first().expect("an impact");
    assert!(
        first_event.t > first.trajectory.impacts[0].t,
        "the ball is late"
    );
    // The quad waited on its pre-impact branch and stayed upright and aloft.
    for x in &run.log.quads[0] {
        assert!(x[2].abs() < 0.8, "pitch {}", x[2]);
        assert!(x[1] > 0.1, "height {}", x[1]);
    }
    let last = run.log.quads[0].last().expect("samples");
    assert!(
        (last[0] - 1.5).abs() < 0.1 && (last[1] - 0.4).abs() < 0.1,
        "quad ends near its goal: {last}"
    );
}

#[test]
fn a_failed_replan_keeps_the_previous_plan_and_is_recorded() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = solved(&task, &impacts, &collocation);
    // Re-plans get one iteration: they stop at the iteration limit.
    let starved = IpoptSettings {
        ipopt_max_iter: 1,
        ..Default::default()
    };
    let settings = LoopSettings::default();
    let problem = LoopProblem::new(&task, &collocation, &starved, &settings);
    let run = run(problem, ActivePlan::new(&first, &impacts, 0.0)).expect("runs");
    assert!(!run.replans.is_empty());
    for r in &run.replans {
        assert_eq!(r.status, SolveStatus::IterationLimit);
        assert_eq!(r.error, None);
    }
    // The first plan was tracked to its end: every planned impact happened.
    let hits = run
        .log
        .events
        .iter()
        .filter(|e| e.kind == EventKind::QuadBall)
        .count();
    assert_eq!(hits, 3);
    let t_end = first.trajectory.t.last().copied().expect("knots");
    assert!((run.log.t.last().copied().expect("samples") - t_end).abs() < 1e-9);
    assert!(run.verdict.achieved, "{:?}", run.verdict.failure);
}

/// With `realtime`, a re-plan at `t_r` that took `L` seconds takes effect
/// at the first control sample at or after `t_r + L`: until then the run is
/// the one that never re-plans, sample for sample; without `realtime` the
/// new plan's inputs differ from the old plan's right after `t_r`.
#[test]
fn the_replan_delay_is_applied_in_simulated_time() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = solved(&task, &impacts, &collocation);
    let ipopt = IpoptSettings::default();
    // Re-plans solved at their instant: a correction of one solved ahead
    // takes less than a control period, and leaves no sample to check.
    let go = |replan: ReplanRule, realtime: bool| {
        let settings = LoopSettings {
            replan,
            realtime,
            advanced_step: false,
            ..LoopSettings::default()
        };
        let problem = LoopProblem::new(&task, &collocation, &ipopt, &settings);
        run(problem, ActivePlan::new(&first, &impacts, 0.0)).expect("runs")
    };
    let never = go(ReplanRule::Never, false);
    let delayed = go(ReplanRule::Round, true);
    let at_once = go(ReplanRule::Round, false);
    let r = delayed.replans.first().expect("a re-plan");
    assert_eq!(r.status, SolveStatus::Solved);
    assert!(r.seconds > 0.0);
    let t_on = r.t + r.seconds;
    let t = &delayed.log.t;
    let u = |run: &control::LoopRun, k: usize| run.log.inputs[0][k];
    // Identical to the never-re-planning run while the old plan holds.
    let before: Vec<usize> = (0..t.len()).filter(|&k| t[k] < t_on - 1e-12).collect();
    assert!(
        before.iter().any(|&k| t[k] > r.t),
        "samples inside the delay"
    );
    for &k in &before {
        assert_eq!(u(&delayed, k), u(&never, k), "sample {k} at t = {}", t[k]);
    }
    // The new plan drives the quad from the first sample at or after t_on.
    let k_on = before.last().map_or(0, |k| k + 1);
    let differs = |run: &control::LoopRun, from: usize| {
        (from..(from + 5).min(t.len())).any(|k| u(run, k) != u(&never, k))
    };
    assert!(differs(&delayed, k_on), "the new plan took over at {t_on}");
    // Without the delay the new plan takes over at the re-plan's sample.
    let r0 = at_once.replans.first().expect("a re-plan");
    let k_r = at_once
        .log
        .t
        .iter()
        .position(|&s| s >= r0.t - 1e-12)
        .expect("sample");
    assert!(differs(&at_once, k_r));
    assert!(k_on > k_r, "the delay postponed the switch");
}

/// The warm-start shift at a knot k > 0: a re-plan from the plan's own
/// state at its knot k starts from the rest of the plan (knots moved down
/// by k, impacts too, multipliers with them), so IPOPT finds the same
/// trajectory again from it in a handful of iterations.
#[test]
fn the_warm_start_shift_at_a_later_knot_continues_the_plan() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = solved(&task, &impacts, &collocation);
    let plan = {
        let mut p = ActivePlan::new(&first, &impacts, 0.0);
        p.done[0] = true;
        p
    };
    let tr = &first.trajectory;
    // Re-plan just after knot 30 (between the first and second impacts)
    // from the planned state there.
    let k = 30;
    let t_r = tr.t[k] + 1e-8;
    let state = sim::SceneState {
        quads: vec![tr.quads[0][k]],
        balls: vec![tr.balls[0][k]],
    };
    let s = shift(&plan, t_r, &state, &task, &collocation).expect("a re-plan is possible");
    assert_eq!(s.knot, k);
    assert_eq!(s.settings.knots, 80 - k);
    let knots: Vec<usize> = s.impacts.iter().map(|m| m.knot).collect();
    assert_eq!(knots, vec![45 - k, 70 - k]);
    assert!((s.task.duration_max - (4.0 - t_r)).abs() < 1e-12);
    let l_step = trajopt::layout::Layout::new(80 - k, 1, 1, &s.impacts);
    assert!(
        (s.warm.x[l_step.step(0)] - (tr.t[k + 1] - t_r)).abs() < 1e-12,
        "the first step spans from t_r to knot k + 1"
    );
    let l_old = trajopt::layout::Layout::new(80, 1, 1, &impacts);
    let l_new = trajopt::layout::Layout::new(80 - k, 1, 1, &s.impacts);
    // Knot j of the warm start is knot k + j of the plan.
    for j in [1, 7, 80 - k] {
        for a in 0..8 {
            assert_eq!(
                s.warm.x[l_new.quad_x(j, 0) + a],
                first.solution.x[l_old.quad_x(k + j, 0) + a]
            );
        }
    }
    // Multipliers moved with their rows: a defect of interval j is the
    // defect of interval k + j.
    let row = |l: &trajopt::layout::Layout, kk: usize| {
        l.row_index(trajopt::layout::Row::QuadDefect { k: kk, i: 0, c: 3 })
            .expect("row")
    };
    assert_eq!(
        s.warm.lambda[row(&l_new, 5)],
        first.solution.lambda[row(&l_old, k + 5)]
    );
    let ipopt = control::closed_loop::replan_ipopt(&IpoptSettings::default());
    let again = optimize(&s.task, &s.impacts, &s.settings, &ipopt, Some(&s.warm)).expect("runs");
    assert!(again.solved());
    assert!(
        again.solution.iterations <= 8,
        "{} iterations",
        again.solution.iterations
    );
    // It is the rest of the first plan (to the re-plan's tolerances).
    // It is the rest of the first plan (to the re-plan's tolerances): the
    // same impacts at the same times and states, the same end. (The knots
    // between may be placed differently: the steps are free.)
    assert_eq!(again.trajectory.impacts.len(), 2);
    for (m, old) in again.trajectory.impacts.iter().zip(&tr.impacts[1..]) {
        assert!(
            (m.t + t_r - old.t).abs() < 1e-4,
            "{} vs {}",
            m.t + t_r,
            old.t
        );
        assert!((m.ball_pre - old.ball_pre).norm() < 1e-3);
        assert!((m.quad_pre - old.quad_pre).norm() < 1e-2);
    }
    let n_new = 80 - k;
    assert!((again.trajectory.t[n_new] + t_r - tr.t[80]).abs() < 1e-4);
    assert!((again.trajectory.balls[0][n_new] - tr.balls[0][80]).norm() < 1e-3);
}

/// A run whose deadline has already passed stops before its first step: it
/// is not achieved, says the time limit ran out, and still has a final state
/// (the start), so every ball error is finite.
#[test]
fn a_run_past_its_deadline_ends_at_once_with_finite_errors() {
    let (task, impacts) = common::single_ball(0.05);
    let collocation = central();
    let first = solved(&task, &impacts, &collocation);
    let (ipopt, settings) = (IpoptSettings::default(), LoopSettings::default());
    let problem = LoopProblem {
        deadline: Some(std::time::Instant::now()),
        ..LoopProblem::new(&task, &collocation, &ipopt, &settings)
    };
    let run = run(problem, ActivePlan::new(&first, &impacts, 0.0)).expect("runs");
    assert!(!run.verdict.achieved);
    let failure = run.verdict.failure.as_deref().unwrap_or("");
    assert!(
        failure.contains("the time limit ran out at t = 0.000 s"),
        "{failure}"
    );
    assert_eq!(run.log.t, vec![0.0]);
    assert!(run.verdict.ball_errors.iter().all(|e| e.is_finite()));
    let start = task.start.balls[0];
    let goal = task.ball_goals[0].position;
    assert!(
        (run.verdict.ball_errors[0] - (start[0] - goal[0]).hypot(start[1] - goal[1])).abs() < 1e-12
    );
}
