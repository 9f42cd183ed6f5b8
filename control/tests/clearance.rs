//! Clearance and off-centre impacts, end to end: plans that collide in
//! closed loop without the clearance rows are clean with them (ball–ball,
//! quad–ball, quad–quad); the NLP's off-centre impacts are the simulator's
//! resets; the paper tasks are unchanged when no pair comes near; the
//! sequencer's guess is a valid start. These run the optimizer: use
//! `--release`.

#[path = "../../trajopt/tests/common.rs"]
mod common;

use control::closed_loop::run;
use control::{LoopProblem, LoopRun, LoopSettings};
use nalgebra::Vector2;
use sim::hybrid::{Body, EventKind};
use trajopt::{optimize, CollocationSettings, ContactMode, Impact, IpoptSettings, Outcome, Task};

/// The clearance tasks' settings: pure effort (no goal centring), the
/// objective their crossing flights were built against (with centring the
/// lob's effort-optimal arc is another, and need not pass through quad 1).
fn settings(on: bool) -> CollocationSettings {
    CollocationSettings {
        goal_weight: 0.0,
        ..common::settings(40, on)
    }
}

fn solve(task: &Task, impacts: &[Impact], s: &CollocationSettings) -> Outcome {
    let out = optimize(task, impacts, s, &IpoptSettings::default(), None).expect("runs");
    println!(
        "  nlp {:?}: {} iterations in {} solves, {:.3} s, objective {:.4}, {} groups ({} rows), worst clearance {:?}",
        out.solution.status,
        out.solution.iterations,
        out.rounds.len(),
        out.solution.seconds,
        out.solution.objective,
        out.groups.len(),
        out.rounds.last().map_or(0, |r| r.rows),
        out.worst_clearance
    );
    let mut from = 0;
    for r in &out.rounds {
        println!("    round {r:?}");
        println!(
            "      + {:?}",
            out.groups[from.min(r.groups)..r.groups]
                .iter()
                .map(|g| (g.pair.describe(), g.interval))
                .collect::<Vec<_>>()
        );
        from = r.groups;
    }
    out
}

fn closed_loop(
    task: &Task,
    impacts: &[Impact],
    s: &CollocationSettings,
    first: &Outcome,
) -> LoopRun {
    let (ipopt, settings) = (IpoptSettings::default(), LoopSettings::default());
    let problem = LoopProblem::new(task, s, &ipopt, &settings);
    let r = run(problem, control::ActivePlan::new(first, impacts, 0.0)).expect("runs");
    for e in &r.log.events {
        println!("  event {:?} {:?} at {:.3}", e.kind, e.bodies, e.t);
    }
    println!("  verdict {:?} {:?}", r.verdict.achieved, r.verdict.failure);
    r
}

/// Unplanned events: ball–ball, quad–quad, ground, and quad–ball impacts
/// beyond the planned ones (by pair).
fn unplanned(r: &LoopRun, impacts: &[Impact]) -> Vec<String> {
    let mut left: Vec<(usize, usize)> = impacts.iter().map(|m| (m.quad, m.ball)).collect();
    let mut out = Vec::new();
    for e in &r.log.events {
        match (e.kind, &e.bodies[..]) {
            (EventKind::QuadBall, [Body::Quad(i), Body::Ball(j)]) => {
                match left.iter().position(|p| *p == (*i, *j)) {
                    Some(p) => {
                        left.remove(p);
                    }
                    None => out.push(format!("unplanned quad {i} – ball {j} at {:.3}", e.t)),
                }
            }
            (kind, bodies) => out.push(format!("{kind:?} {bodies:?} at {:.3}", e.t)),
        }
    }
    out
}

/// Solves, runs the closed loop, and returns the unplanned events.
fn plan_and_fly(t: &Task, imp: &[Impact], on: bool) -> (Outcome, Vec<String>) {
    let s = settings(on);
    let out = solve(t, imp, &s);
    assert!(out.solved(), "{:?}", out.solution.status_name);
    let r = closed_loop(t, imp, &s, &out);
    let bad = unplanned(&r, imp);
    if on {
        assert!(out.clean(), "{:?}", out.worst_clearance);
        assert!(bad.is_empty(), "{bad:?}");
        assert!(r.verdict.achieved, "{:?}", r.verdict.failure);
    }
    (out, bad)
}

/// Two balls swapped between two quads: without clearance their flights
/// cross at one time and they collide; with it, no contact but the planned.
#[test]
fn ball_swap_collides_without_clearance_and_is_clean_with_it() {
    let (t, imp) = common::ball_swap();
    let (_, bad) = plan_and_fly(&t, &imp, false);
    assert!(bad.iter().any(|e| e.starts_with("BallBall")), "{bad:?}");
    let (out, _) = plan_and_fly(&t, &imp, true);
    assert!(out
        .groups
        .iter()
        .any(|g| matches!(g.pair, trajopt::Pair::BallBall { .. })));
}

/// A lob across a hovering quad: without clearance the quad hits the ball;
/// with it, only the planned impact happens.
#[test]
fn lob_through_a_quad_hits_it_without_clearance_and_is_clean_with_it() {
    let (t, imp) = common::lob_over_a_quad(1.3);
    let (_, bad) = plan_and_fly(&t, &imp, false);
    assert!(
        bad.iter().any(|e| e.starts_with("unplanned quad 1")),
        "{bad:?}"
    );
    plan_and_fly(&t, &imp, true);
}

/// Two quads swapping sides at one height touch without separation; with
/// it they pass apart.
#[test]
fn quad_swap_touches_without_separation_and_is_clean_with_it() {
    let (t, imp) = common::quad_swap();
    let (_, bad) = plan_and_fly(&t, &imp, false);
    assert!(bad.iter().any(|e| e.starts_with("QuadQuad")), "{bad:?}");
    let (out, _) = plan_and_fly(&t, &imp, true);
    assert!(out
        .groups
        .iter()
        .any(|g| matches!(g.pair, trajopt::Pair::QuadQuad { .. })));
}

/// Three balls sent round three quads: without clearance ball 2 collides
/// with ball 1 and lands on quad 0; with it, only the planned impacts.
#[test]
fn rotation_collides_without_clearance_and_is_clean_with_it() {
    let (t, imp) = common::rotation();
    let (_, bad) = plan_and_fly(&t, &imp, false);
    assert!(bad.iter().any(|e| e.starts_with("BallBall")), "{bad:?}");
    plan_and_fly(&t, &imp, true);
}

/// When a fixed sequence cannot be made clean (both balls lobbed at one
/// knot to each other's place: their relative motion is one straight line
/// through the other ball), the outcome says so by bodies and knot.
#[test]
fn an_unclean_sequence_reports_its_worst_clearance_row() {
    let (t, _) = common::ball_swap();
    let imp = common::impacts(&[(0, 0, 8), (1, 1, 8)]);
    let ipopt = IpoptSettings {
        ipopt_max_iter: 300,
        ..IpoptSettings::default()
    };
    let out = optimize(&t, &imp, &settings(true), &ipopt, None).expect("runs");
    assert!(!out.clean() && !out.solved());
    let (row, short) = out.worst_clearance.clone().expect("a clearance shortfall");
    println!(
        "{:?} ({}): {row} short by {short:.4} m; {:?}",
        out.solution.status, out.solution.status_name, out.worst_constraint
    );
    assert!(row.starts_with("clearance of balls 0 and 1 "), "{row}");
    assert!(short > 0.01, "{short}");
    // Never "solved": converged, it is `clearance_unmet`, and its sentence
    // names the pair, the interval, the shortfall and what to change.
    if out.converged() {
        assert_eq!(out.solution.status, trajopt::SolveStatus::ClearanceUnmet);
        let unmet = out.unmet.as_ref().expect("the shortfall in full");
        assert!(matches!(
            unmet.group.pair,
            trajopt::Pair::BallBall { a: 0, b: 1 }
        ));
        assert!(unmet.t.0 < unmet.t.1);
        let sentence = out.worst_constraint.clone().expect("a sentence");
        assert!(sentence.contains("short by") && sentence.contains("another knot"));
    }
}

/// clearance-rotation with ball 2's lob four knots earlier (knot 13, the
/// scenario's settings): the first pass of the outer loop fails in
/// restoration on its second round (219 iterations, `Restoration_Failed`,
/// before issue 25); the second pass, from the guess with the band's
/// groups and the margins continued from a quarter up, converges clean,
/// and the closed loop has only the planned impacts.
#[test]
fn a_rotation_the_first_pass_fails_is_planned_clean_by_the_continuation() {
    let (t, mut imp) = common::rotation();
    imp[2].knot = 13;
    let s = common::settings(40, true);
    let out = solve(&t, &imp, &s);
    assert!(
        out.clean(),
        "{:?} {:?}",
        out.solution.status,
        out.worst_clearance
    );
    assert!(
        out.rounds.iter().any(|r| r.margin_scale < 1.0),
        "the continuation ran: {:?}",
        out.rounds
    );
    assert!(out.rounds.iter().any(|r| !r.status.is_solved()));
    let r = closed_loop(&t, &imp, &s, &out);
    let bad = unplanned(&r, &imp);
    assert!(bad.is_empty(), "{bad:?}");
    assert!(r.verdict.achieved, "{:?}", r.verdict.failure);
}

/// Off-centre impacts (two pinned, one free) are the simulator's resets:
/// the post-impact states the NLP returns are `sim::reset::quad_ball_reset`
/// of its pre-impact states at the contact `sim::geometry::quad_ball`
/// finds there, to 1e-9; the offsets are the NLP's, the spin changes.
#[test]
fn off_centre_impacts_are_the_simulators_resets() {
    let (task, mut impacts) = common::single_ball(0.05);
    impacts[0].offset = Some(0.12);
    impacts[1].offset = Some(-0.1);
    let s = CollocationSettings {
        contact: ContactMode::Free,
        ..CollocationSettings::default()
    };
    let out = optimize(&task, &impacts, &s, &IpoptSettings::default(), None).expect("runs");
    assert!(out.clean(), "{:?}", out.solution.status_name);
    let (q, b) = (&task.model.quads[0], &task.model.balls[0]);
    let bound = q.half_width - s.contact_margin;
    for (m, rec) in out.trajectory.impacts.iter().enumerate() {
        let c = sim::geometry::quad_ball(q, &rec.quad_pre, b, &rec.ball_pre);
        assert!(
            c.distance.abs() < 1e-9,
            "impact {m}: distance {}",
            c.distance
        );
        let (qp, bp) =
            sim::reset::quad_ball_reset(q, b, &rec.quad_pre, &rec.ball_pre, &c.normal, &c.point);
        let (eq, eb) = ((qp - rec.quad_post).amax(), (bp - rec.ball_post).amax());
        println!(
            "impact {m}: offset {:.4}, spin {:.3} -> {:.3}, reset error {eq:.1e} {eb:.1e}",
            rec.offset, rec.quad_pre[5], rec.quad_post[5]
        );
        assert!(eq < 1e-9 && eb < 1e-9, "impact {m}: {eq:.2e} {eb:.2e}");
        let along = sim::geometry::face_offset(&rec.quad_pre, &rec.ball_pre);
        assert!((rec.offset - along).abs() < 1e-9);
        assert!(rec.offset.abs() <= bound + 1e-9);
        if let Some(pinned) = impacts[m].offset {
            assert!((rec.offset - pinned).abs() < 1e-12);
            assert!(
                (rec.quad_post[5] - rec.quad_pre[5]).abs() > 0.1,
                "an off-centre impact spins the quad"
            );
        }
    }
    // The closed loop flies it: the impacts happen, the ball reaches its goal.
    let loop_settings = CollocationSettings { ..s };
    let r = closed_loop(&task, &impacts, &loop_settings, &out);
    assert!(unplanned(&r, &impacts).is_empty());
    assert!(r.verdict.achieved, "{:?}", r.verdict.failure);
}

/// The paper tasks: with the default clearance and separation their plans
/// are those without (no pair comes near enough for a row to be active):
/// the same objective and trajectory.
#[test]
fn paper_plans_are_unchanged_by_inactive_clearance() {
    for (name, (t, imp)) in [
        ("paper-single-ball", common::single_ball(0.05)),
        ("paper-two-by-two", common::two_by_two(0.05)),
    ] {
        let s = |on: bool| CollocationSettings {
            knots: 80,
            ..settings(on)
        };
        println!("{name}:");
        let (off, on) = (solve(&t, &imp, &s(false)), solve(&t, &imp, &s(true)));
        assert!(off.solved() && on.clean());
        let rel = (on.solution.objective - off.solution.objective).abs() / off.solution.objective;
        assert!(rel < 1e-9, "{name}: objectives differ by {rel:.2e}");
        let (a, b) = (&on.trajectory, &off.trajectory);
        let worst = a
            .quads
            .iter()
            .flatten()
            .zip(b.quads.iter().flatten())
            .map(|(x, y)| (x - y).amax())
            .chain(
                a.balls
                    .iter()
                    .flatten()
                    .zip(b.balls.iter().flatten())
                    .map(|(x, y)| (x - y).amax()),
            )
            .chain(a.t.iter().zip(&b.t).map(|(x, y)| (x - y).abs()))
            .fold(0.0, f64::max);
        println!("  trajectories differ by {worst:.2e}");
        assert!(worst < 1e-5, "{name}: trajectories differ by {worst}");
        // No clearance row binds: their multipliers vanish.
        let l = trajopt::layout::Layout::new(80, t.model.quads.len(), t.model.balls.len(), &imp)
            .with_groups(&on.groups);
        let first = l.group_first_row(0);
        let worst_multiplier = on.solution.lambda[first..]
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        println!(
            "  {} groups, largest multiplier {worst_multiplier:.1e}",
            on.groups.len()
        );
        assert!(worst_multiplier < 1e-6);
    }
}

/// The sequencer's abstract solution as the start: built from a solved
/// plan, it puts the impact knots at the impact times and the balls on
/// exact flights, and the NLP converges from it to the same plan in fewer
/// iterations than from the physics guess.
#[test]
fn the_sequence_guess_is_a_good_start() {
    let (task, impacts) = common::single_ball(0.05);
    let s = settings(true);
    let s = CollocationSettings { knots: 80, ..s };
    let cold = solve(&task, &impacts, &s);
    let tr = &cold.trajectory;
    let guess = trajopt::SequenceGuess {
        final_time: *tr.t.last().expect("knots"),
        impacts: tr
            .impacts
            .iter()
            .map(|m| trajopt::ImpactGuess {
                t: m.t,
                quad_position: Vector2::new(m.quad_pre[0], m.quad_pre[1]),
                quad_velocity: Vector2::new(m.quad_pre[3], m.quad_pre[4]),
                pitch: m.quad_pre[2],
                offset: m.offset,
                ball_position: Vector2::new(m.ball_pre[0], m.ball_pre[1]),
                ball_velocity_after: Vector2::new(m.ball_post[2], m.ball_post[3]),
            })
            .collect(),
    };
    let layout = trajopt::layout::Layout::new(80, 1, 1, &impacts);
    let order: Vec<_> = guess.impacts.clone();
    let x = trajopt::guess::sequence_guess(&task, &layout, &s, &order, guess.final_time);
    let mut t = 0.0;
    for k in 0..80 {
        if let Some(m) = tr.impacts.iter().find(|m| m.knot == k) {
            assert!((t - m.t).abs() < 1e-9, "knot {k} at {t}, impact at {}", m.t);
            let b = layout.ball_x(k, 0);
            assert!((x[b] - m.ball_pre[0]).abs() < 1e-6 && (x[b + 1] - m.ball_pre[1]).abs() < 1e-6);
        }
        t += x[layout.step(k)];
    }
    let warm = trajopt::optimize_from(
        &task,
        &impacts,
        &s,
        &IpoptSettings::default(),
        trajopt::Start::Sequence(&guess),
    )
    .expect("runs");
    println!(
        "from the physics guess {} iterations, from the sequence guess {}",
        cold.solution.iterations, warm.solution.iterations
    );
    assert!(warm.clean());
    assert!(warm.solution.iterations < cold.solution.iterations);
    assert!(
        (warm.solution.objective - cold.solution.objective).abs() < 1e-6 * cold.solution.objective
    );
    // A guess that does not match the sequence is refused.
    let short = trajopt::SequenceGuess {
        impacts: guess.impacts[..2].to_vec(),
        ..guess.clone()
    };
    assert!(trajopt::optimize_from(
        &task,
        &impacts,
        &s,
        &IpoptSettings::default(),
        trajopt::Start::Sequence(&short)
    )
    .is_err());
}

/// A re-plan's warm start carries the plan's clearance groups: those of
/// the intervals that remain, moved down with the knots, their lines and
/// multipliers with them; from it the re-plan converges in a few
/// iterations, keeping the groups (14 here; the same re-plan of the plan
/// without clearance takes 12).
#[test]
fn the_warm_start_shift_moves_the_clearance_groups() {
    let (t, imp) = common::lob_over_a_quad(1.3);
    let s = settings(true);
    let first = solve(&t, &imp, &s);
    assert!(first.clean() && !first.groups.is_empty());
    let plan = {
        let mut p = control::ActivePlan::new(&first, &imp, 0.0);
        p.done[0] = true;
        p
    };
    let tr = &first.trajectory;
    let k = 10;
    let t_r = tr.t[k] - 1e-8;
    let state = sim::SceneState {
        quads: tr.quads.iter().map(|q| q[k]).collect(),
        balls: tr.balls.iter().map(|b| b[k]).collect(),
    };
    let shifted = control::replan::shift(&plan, t_r, &state, &t, &s).expect("a re-plan");
    assert_eq!(shifted.knot, k);
    let kept: Vec<_> = first.groups.iter().filter(|g| g.interval >= k).collect();
    assert!(!kept.is_empty());
    assert_eq!(shifted.warm.groups.len(), kept.len());
    let (nq, nb) = (t.model.quads.len(), t.model.balls.len());
    let old = trajopt::layout::Layout::new(40, nq, nb, &imp).with_groups(&first.groups);
    let new = trajopt::layout::Layout::new(40 - k, nq, nb, &shifted.impacts)
        .with_groups(&shifted.warm.groups);
    for (g_new, g) in shifted.warm.groups.iter().enumerate() {
        let g_old = first
            .groups
            .iter()
            .position(|o| o.pair == g.pair && o.interval == g.interval + k)
            .expect("the plan's group");
        assert_eq!(
            shifted.warm.x[new.line(g_new)],
            first.solution.x[old.line(g_old)]
        );
        assert_eq!(
            shifted.warm.lambda[new.group_first_row(g_new) + 3],
            first.solution.lambda[old.group_first_row(g_old) + 3]
        );
    }
    let ipopt = control::closed_loop::replan_ipopt(&IpoptSettings::default());
    let again = optimize(
        &shifted.task,
        &shifted.impacts,
        &shifted.settings,
        &ipopt,
        Some(&shifted.warm),
    )
    .expect("runs");
    println!(
        "re-plan: {} iterations, {} groups, {:?}",
        again.solution.iterations,
        again.groups.len(),
        again.rounds
    );
    assert!(again.clean());
    assert!(
        again.solution.iterations <= 20,
        "{}",
        again.solution.iterations
    );
    assert!(again.groups.len() >= kept.len());
}

#[test]
#[ignore = "study"]
fn study() {
    for (name, (t, imp)) in [
        ("ball swap", common::ball_swap()),
        ("lob over a quad", common::lob_over_a_quad(1.3)),
        ("quad swap", common::quad_swap()),
    ] {
        for on in [false, true] {
            println!("{name}, clearance {on}:");
            let s = settings(on);
            let out = solve(&t, &imp, &s);
            if out.solved() {
                let r = closed_loop(&t, &imp, &s, &out);
                println!("  unplanned: {:?}", unplanned(&r, &imp));
            }
        }
    }
}

#[test]
#[ignore = "figures: the cost of the clearance rows"]
fn cost_of_clearance() {
    let paper = |name: &str, on: bool| CollocationSettings {
        knots: if name.contains("rotation") { 40 } else { 80 },
        ..settings(on)
    };
    for (name, (t, imp)) in [
        ("paper-two-by-two", common::two_by_two(0.05)),
        ("three-by-three", common::three_by_three()),
        ("three-by-three rotation", common::rotation()),
    ] {
        for on in [false, true] {
            println!("{name}, clearance {on}:");
            let mut times = Vec::new();
            for _ in 0..3 {
                times.push(solve(&t, &imp, &paper(name, on)).solution.seconds);
            }
            times.sort_by(f64::total_cmp);
            println!("  median {:.3} s", times[1]);
        }
    }
}
