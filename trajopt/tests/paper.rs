//! The seed paper's two tasks solve, and their trajectories pass an
//! independent re-check written from physics.md (not from the transcription).

#![allow(clippy::needless_range_loop)] // index arithmetic mirrors the equations

mod common;

use trajopt::{
    optimize, CollocationSettings, ContactMode, IpoptSettings, SolveStatus, Task, Trajectory,
};

const G: f64 = 9.81;

/// The paper scenarios' settings: the defaults with central impacts
/// (`contact = "center"`).
fn paper() -> CollocationSettings {
    CollocationSettings {
        contact: trajopt::ContactMode::Center,
        ..CollocationSettings::default()
    }
}

/// Quad dynamics from physics.md, written again on purpose.
fn f(x: &[f64; 6], u: [f64; 2], m: f64, i: f64, r: f64) -> [f64; 6] {
    let s = u[0] + u[1];
    [
        x[3],
        x[4],
        x[5],
        -s * x[2].sin() / m,
        s * x[2].cos() / m - G,
        r * (u[0] - u[1]) / i,
    ]
}

fn rk4_linear_input(x0: [f64; 6], u0: [f64; 2], u1: [f64; 2], h: f64, steps: usize) -> [f64; 6] {
    let (m, i, r) = (0.486, 0.00383, 0.25);
    let u_at = |t: f64| {
        let a = t / h;
        [u0[0] + a * (u1[0] - u0[0]), u0[1] + a * (u1[1] - u0[1])]
    };
    let dt = h / steps as f64;
    let mut x = x0;
    let add = |x: &[f64; 6], k: &[f64; 6], s: f64| -> [f64; 6] {
        std::array::from_fn(|n| x[n] + s * k[n])
    };
    for s in 0..steps {
        let t = s as f64 * dt;
        let k1 = f(&x, u_at(t), m, i, r);
        let k2 = f(&add(&x, &k1, dt / 2.0), u_at(t + dt / 2.0), m, i, r);
        let k3 = f(&add(&x, &k2, dt / 2.0), u_at(t + dt / 2.0), m, i, r);
        let k4 = f(&add(&x, &k3, dt), u_at(t + dt), m, i, r);
        x = std::array::from_fn(|n| x[n] + dt / 6.0 * (k1[n] + 2.0 * k2[n] + 2.0 * k3[n] + k4[n]));
    }
    x
}

/// Re-checks a trajectory against physics.md; returns the worst quad
/// integration mismatch (m or m/s) for reporting.
fn recheck(task: &Task, tr: &Trajectory, tol: f64) -> f64 {
    let n = tr.t.len() - 1;
    let (hh, rb, mq, mb) = (0.025, 0.05, 0.486, 0.05);
    // Balls: exactly ballistic between impacts.
    for (j, ball) in tr.balls.iter().enumerate() {
        for k in 0..n {
            let h = tr.t[k + 1] - tr.t[k];
            let x0 = tr
                .impacts
                .iter()
                .find(|m| m.ball == j && m.knot == k)
                .map_or(ball[k], |m| m.ball_post);
            let p = [
                x0[0] + x0[2] * h,
                x0[1] + x0[3] * h - 0.5 * G * h * h,
                x0[2],
                x0[3] - G * h,
            ];
            for a in 0..4 {
                assert!(
                    (ball[k + 1][a] - p[a]).abs() < 1e-6,
                    "ball {j} not ballistic on interval {k}"
                );
            }
            assert!(
                ball[k + 1][1] - rb > 0.0,
                "ball {j} under the ground at knot {}",
                k + 1
            );
        }
        let goal = &task.ball_goals[j];
        for a in 0..2 {
            assert!(
                (ball[n][a] - goal.position[a]).abs() <= 0.75 * goal.tolerance + 1e-6,
                "ball {j} outside its goal box"
            );
        }
    }
    // Impacts: guards and the reset law (central contact: k = 0).
    for m in &tr.impacts {
        let (q, b) = (m.quad_pre, m.ball_pre);
        let (s, c) = q[2].sin_cos();
        let (dx, dy) = (b[0] - q[0], b[1] - q[1]);
        assert!(
            (dx * c + dy * s).abs() < 1e-6,
            "contact not at the quad's centre"
        );
        assert!(
            (-dx * s + dy * c - (hh + rb)).abs() < 1e-6,
            "ball not touching the top face"
        );
        let n_c = [-s, c];
        let vn = (b[2] - q[3]) * n_c[0] + (b[3] - q[4]) * n_c[1];
        assert!(vn < 0.0, "ball not approaching at its impact");
        let j = -2.0 * vn / (1.0 / mb + 1.0 / mq);
        let expect_b = [b[2] + j / mb * n_c[0], b[3] + j / mb * n_c[1]];
        let expect_q = [q[3] - j / mq * n_c[0], q[4] - j / mq * n_c[1]];
        assert!(
            (m.ball_post[2] - expect_b[0]).abs() < 1e-6
                && (m.ball_post[3] - expect_b[1]).abs() < 1e-6
        );
        assert!(
            (m.quad_post[3] - expect_q[0]).abs() < 1e-6
                && (m.quad_post[4] - expect_q[1]).abs() < 1e-6
        );
        assert!(
            (m.quad_post[5] - q[5]).abs() < 1e-6,
            "a central impact adds no spin"
        );
        for a in 0..3 {
            assert!(
                (m.quad_post[a] - q[a]).abs() < 1e-9,
                "positions unchanged at an impact"
            );
        }
    }
    // Quads: knots consistent with RK4 under the linear inputs; bounds.
    let mut worst: f64 = 0.0;
    for (i, quad) in tr.quads.iter().enumerate() {
        for k in 0..n {
            let h = tr.t[k + 1] - tr.t[k];
            let x0 = tr
                .impacts
                .iter()
                .find(|m| m.quad == i && m.knot == k)
                .map_or(quad[k], |m| m.quad_post);
            let x0: [f64; 6] = std::array::from_fn(|a| x0[a]);
            let u0 = [tr.inputs[i][k][0], tr.inputs[i][k][1]];
            let u1 = [tr.inputs[i][k + 1][0], tr.inputs[i][k + 1][1]];
            let x1 = rk4_linear_input(x0, u0, u1, h, 50);
            for a in 0..6 {
                worst = worst.max((x1[a] - quad[k + 1][a]).abs());
            }
            for a in 0..2 {
                assert!(tr.inputs[i][k][a] >= -1e-8 && tr.inputs[i][k][a] <= 6.0 + 1e-8);
            }
            assert!(quad[k][2].abs() <= 0.6 + 1e-8);
        }
        if let Some(goal) = task.quad_goals[i] {
            for a in 0..6 {
                assert!((quad[n][a] - goal[a]).abs() < 1e-6);
            }
        }
    }
    assert!(
        worst < tol,
        "quad knots deviate from an RK4 integration by {worst}"
    );
    worst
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
    let worst = recheck(task, &out.trajectory, 2e-3);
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
                recheck(&task, &out.trajectory, 2e-3);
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
    recheck(&task, &out.trajectory, 2e-3);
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
/// budget on paper-two-by-two (a 0.6 s solve) stops it within the budget
/// and a factorization or an evaluation, as the time limit.
#[test]
fn a_solve_stops_at_its_wall_clock_deadline() {
    let (task, impacts) = common::two_by_two(0.05);
    for solver in [
        trajopt::LinearSolver::Multifrontal,
        trajopt::LinearSolver::Mumps,
    ] {
        let ipopt = IpoptSettings {
            ipopt_max_cpu_time: Some(0.05),
            ipopt_linear_solver: solver,
            ..IpoptSettings::default()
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
        assert!(took < 0.5, "{solver:?}: {took} s");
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
