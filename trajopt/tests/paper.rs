//! The seed paper's two tasks solve, and their trajectories pass an
//! independent re-check written from physics.md (not from the transcription).

#![allow(clippy::needless_range_loop)] // index arithmetic mirrors the equations

mod common;
mod recheck;

use recheck::{recheck, Tolerances};

use trajopt::{optimize, CollocationSettings, ContactMode, IpoptSettings, SolveStatus, Task};

/// The paper scenarios' settings: the defaults with central impacts
/// (`contact = "center"`).
fn paper() -> CollocationSettings {
    CollocationSettings {
        contact: trajopt::ContactMode::Center,
        ..CollocationSettings::default()
    }
}

/// A cold solve with the default collocation settings.
fn solve_default_steps(
    task: &Task,
    impacts: &[trajopt::Impact],
    ipopt: &IpoptSettings,
) -> trajopt::Outcome {
    optimize(task, impacts, &paper(), ipopt, None).expect("runs")
}

fn check(name: &str, task: &Task, impacts: &[trajopt::Impact]) {
    let ipopt = IpoptSettings::default();
    let out = optimize(task, impacts, &paper(), &ipopt, None).expect("runs");
    let s = &out.solution;
    println!(
        "{name}: {:?} ({}) {} iterations, {:.3} s, objective {:.4}, violation {:.2e} at {:?}",
        s.status,
        s.status_name,
        s.iterations,
        s.seconds,
        s.objective,
        s.max_violation,
        out.worst_constraint
    );
    assert_eq!(s.status, SolveStatus::Solved);
    // With IPOPT's default bound_relax_factor (1e-8) the returned point is
    // clipped back into the bounds, which moved steps at h_min and left
    // ~1.5e-6 on the adjacent defect; Volley's default is 0.
    assert!(s.max_violation <= 1e-6, "violation {}", s.max_violation);
    let worst = recheck(task, &out.trajectory, &Tolerances::PLAN);
    println!("{name}: worst RK4 mismatch of quad knots {worst:.2e}");
}

#[test]
fn paper_single_ball_solves_and_rechecks() {
    let (task, impacts) = common::single_ball(0.05);
    check("paper-single-ball", &task, &impacts);
}

#[test]
fn paper_two_by_two_solves_and_rechecks() {
    let (task, impacts) = common::two_by_two(0.05);
    check("paper-two-by-two", &task, &impacts);
}

#[test]
fn unreachable_goal_is_reported_not_solved() {
    // The ball must end 30 m away in at most 4 s with three bounces.
    let (mut task, impacts) = common::single_ball(0.05);
    task.ball_goals[0].position[0] = 30.0;
    let settings = IpoptSettings {
        ipopt_max_iter: 300,
        ..IpoptSettings::default()
    };
    let out = solve_default_steps(&task, &impacts, &settings);
    assert!(
        matches!(
            out.solution.status,
            SolveStatus::Infeasible | SolveStatus::IterationLimit | SolveStatus::Error
        ),
        "{:?}",
        out.solution.status
    );
    assert!(out.worst_constraint.is_some());
}

#[test]
#[ignore = "study: per-segment steps, prints iterations"]
fn per_segment_steps_study() {
    for (name, (task, impacts)) in [
        ("single", common::single_ball(0.05)),
        ("two", common::two_by_two(0.05)),
    ] {
        for steps in [
            trajopt::StepMode::PerInterval,
            trajopt::StepMode::PerSegment,
        ] {
            let settings = CollocationSettings { steps, ..paper() };
            let out = optimize(&task, &impacts, &settings, &IpoptSettings::default(), None)
                .expect("runs");
            let s = &out.solution;
            println!(
                "{name} {steps:?}: {:?} {} it {:.3} s obj {:.4} viol {:.1e}",
                s.status, s.iterations, s.seconds, s.objective, s.max_violation
            );
            if s.status == SolveStatus::Solved {
                recheck(&task, &out.trajectory, &Tolerances::PLAN);
            }
        }
    }
}

#[test]
#[ignore = "study: per-segment solve as the start of the per-interval solve"]
fn staged_solve_study() {
    for (name, (task, impacts)) in [
        ("single", common::single_ball(0.05)),
        ("two", common::two_by_two(0.05)),
    ] {
        let seg = CollocationSettings {
            steps: trajopt::StepMode::PerSegment,
            ..paper()
        };
        let a = optimize(&task, &impacts, &seg, &IpoptSettings::default(), None).expect("runs");
        for (label, warm_duals, mu) in [
            ("primal", false, "1e-1"),
            ("primal mu1e-3", false, "1e-3"),
            ("primal-dual mu1e-4", true, "1e-4"),
            ("primal-dual mu1e-6", true, "1e-6"),
        ] {
            let n_rows = a.solution.lambda.len();
            let keep = trajopt::transcription::Transcription::new(
                &task,
                &impacts,
                &paper(),
                a.solution.x.clone(),
            );
            let rows = trajopt::Nlp::num_constraints(&keep);
            let warm = trajopt::WarmStart {
                x: a.solution.x.clone(),
                lambda: if warm_duals {
                    a.solution.lambda[..rows.min(n_rows)].to_vec()
                } else {
                    vec![]
                },
                z_lower: if warm_duals {
                    a.solution.z_lower.clone()
                } else {
                    vec![]
                },
                z_upper: if warm_duals {
                    a.solution.z_upper.clone()
                } else {
                    vec![]
                },
                groups: a.groups.clone(),
            };
            let ipopt = IpoptSettings {
                ipopt_options: vec![
                    trajopt::IpoptOption::parse(&format!("mu_init={mu}")).expect("ok")
                ],
                ..IpoptSettings::default()
            };
            let b = optimize(&task, &impacts, &paper(), &ipopt, Some(&warm)).expect("runs");
            println!(
                "{name} {label}: seg {} it {:.3} s + full {:?} {} it {:.3} s obj {:.4}",
                a.solution.iterations,
                a.solution.seconds,
                b.solution.status,
                b.solution.iterations,
                b.solution.seconds,
                b.solution.objective
            );
        }
    }
}

#[test]
fn per_segment_steps_solve_recheck_and_tie_the_steps() {
    let (task, impacts) = common::two_by_two(0.05);
    let settings = CollocationSettings {
        steps: trajopt::StepMode::PerSegment,
        ..paper()
    };
    let out = optimize(&task, &impacts, &settings, &IpoptSettings::default(), None).expect("runs");
    assert_eq!(out.solution.status, SolveStatus::Solved);
    assert!(out.solution.max_violation <= 1e-6);
    recheck(&task, &out.trajectory, &Tolerances::PLAN);
    let t = &out.trajectory.t;
    for k in 0..t.len() - 2 {
        if !impacts.iter().any(|m| m.knot == k + 1) {
            let (h0, h1) = (t[k + 1] - t[k], t[k + 2] - t[k + 1]);
            assert!(
                (h0 - h1).abs() < 1e-9,
                "steps {k} and {} differ: {h0} vs {h1}",
                k + 1
            );
        }
    }
}

/// Volley's multifrontal solver and MUMPS behind IPOPT reach the same
/// optimum on both paper tasks: objectives equal to 1e-7 relative and
/// every knot value within 1e-4 (both stop at tolerance 1e-8).
#[test]
fn both_linear_solvers_reach_the_same_optimum() {
    for (name, (task, impacts)) in [
        ("paper-single-ball", common::single_ball(0.05)),
        ("paper-two-by-two", common::two_by_two(0.05)),
    ] {
        let run = |solver| {
            let ipopt = IpoptSettings {
                ipopt_linear_solver: solver,
                ..IpoptSettings::default()
            };
            let out = solve_default_steps(&task, &impacts, &ipopt);
            assert_eq!(
                out.solution.status,
                SolveStatus::Solved,
                "{name} {solver:?}"
            );
            println!(
                "{name} {solver:?}: {} iterations, {:.3} s",
                out.solution.iterations, out.solution.seconds
            );
            out.solution
        };
        let ours = run(trajopt::LinearSolver::Multifrontal);
        let mumps = run(trajopt::LinearSolver::Mumps);
        let rel = (ours.objective - mumps.objective).abs() / mumps.objective.abs();
        assert!(
            rel < 1e-7,
            "{name}: objectives {} vs {}",
            ours.objective,
            mumps.objective
        );
        let worst = ours
            .x
            .iter()
            .zip(&mumps.x)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-4, "{name}: decision vectors differ by {worst}");
    }
}

/// `ipopt_max_cpu_time` is a wall-clock deadline of the solve, kept inside
/// iterations too (IPOPT checks its own limit only at their ends): a 50 ms
/// budget on paper-two-by-two stops it within the budget and a
/// factorization or an evaluation, as the time limit. Measured against the
/// same solve without a deadline, in the same run (at most half of it), so
/// that a loaded machine slows both: a fixed 0.5 s bound failed for MUMPS
/// beside two busy loops (0.57 s, its first analysis and factorization
/// alone).
#[test]
fn a_solve_stops_at_its_wall_clock_deadline() {
    let (task, impacts) = common::two_by_two(0.05);
    for solver in [
        trajopt::LinearSolver::Multifrontal,
        trajopt::LinearSolver::Mumps,
    ] {
        let free = IpoptSettings {
            ipopt_linear_solver: solver,
            ..IpoptSettings::default()
        };
        let started = std::time::Instant::now();
        let whole = optimize(
            &task,
            &impacts,
            &CollocationSettings::default(),
            &free,
            None,
        )
        .expect("runs");
        assert!(whole.solution.status.is_solved(), "{solver:?}");
        let full = started.elapsed().as_secs_f64();
        let ipopt = IpoptSettings {
            ipopt_max_cpu_time: Some(0.05),
            ..free
        };
        let started = std::time::Instant::now();
        let out = optimize(
            &task,
            &impacts,
            &CollocationSettings::default(),
            &ipopt,
            None,
        )
        .expect("runs");
        let took = started.elapsed().as_secs_f64();
        assert_eq!(
            out.solution.status,
            SolveStatus::IterationLimit,
            "{solver:?}"
        );
        assert_eq!(out.solution.status_name, trajopt::ipopt::status::TIME_LIMIT);
        assert!(
            took < 0.5 * full,
            "{solver:?}: {took} s with the deadline, {full} s without"
        );
    }
}

/// The total clearance shortfall `Σ max(0, −slack)` of a point over every
/// candidate group.
fn total_shortfall(
    task: &trajopt::Task,
    l: &trajopt::layout::Layout,
    s: &CollocationSettings,
    x: &[f64],
) -> f64 {
    trajopt::clearance::candidates(task, &l.impacts, s)
        .iter()
        .map(|g| (-trajopt::clearance::approach(task, &l.impacts, s, l, x, g).slack).max(0.0))
        .sum()
}

/// A fixed sequence with free contacts starts from the guess that clears
/// (issue 25): on the hand-fixed lob-and-catch swap the central guess
/// leaves pairs short of their clearance, and the clearing guess moves
/// some contact offsets off-centre (within the face's margin) and has
/// less total shortfall; with central contacts it is the plain guess.
#[test]
fn the_clearing_guess_moves_free_contacts_where_the_guess_clears() {
    let (task, impacts) = common::lob_and_catch_swap();
    let s = CollocationSettings::default();
    let l = trajopt::layout::Layout::new(s.knots, 2, 2, &impacts);
    let candidates = trajopt::clearance::candidates(&task, &l.impacts, &s);
    let central = trajopt::guess::initial_guess(&task, &l, &s);
    let clearing = trajopt::guess::clearing_guess(&task, &l, &s, &candidates);
    let (before, after) = (
        total_shortfall(&task, &l, &s, &central),
        total_shortfall(&task, &l, &s, &clearing),
    );
    println!("total shortfall: central {before:.4} m, clearing {after:.4} m");
    assert!(before > 0.0 && after < before);
    let reach = task.model.quads[0].half_width - s.contact_margin;
    let offsets: Vec<f64> = (0..l.impacts.len())
        .map(|m| clearing[l.offset(m)])
        .collect();
    assert!(offsets.iter().any(|o| o.abs() > 1e-9), "{offsets:?}");
    assert!(
        offsets.iter().all(|o| o.abs() <= reach + 1e-12),
        "{offsets:?}"
    );
    let center = CollocationSettings {
        contact: ContactMode::Center,
        ..s.clone()
    };
    assert_eq!(
        trajopt::guess::clearing_guess(&task, &l, &center, &candidates),
        trajopt::guess::initial_guess(&task, &l, &center)
    );
}
