//! Candidates are physically sensible: ball flights exactly ballistic
//! between impacts (the guess), ending in the shrunk goal box at the final
//! time; impact times per quad `quad_gap` and per ball `impact_gap` apart; the quad
//! under the ball at each impact and within its reach between impacts;
//! the kick inside the cone and the vertical law; knots with steps inside
//! `[h_min, h_max]`.

mod common;

use sequencer::{propose_all, Candidate, GraphSearch, Milp, Sequencer, SequencerSettings, Source};
use sim::dynamics::ball_flight;
use task::{ContactMode, Task};

fn check(task: &Task, set: &SequencerSettings, c: &Candidate, name: &str) {
    let g = task.model.world.gravity;
    let n = set.knots;
    let tf = c.guess.final_time;
    assert!(c.abstract_cost.is_finite(), "{name}: cost");
    assert!(
        tf <= task.duration_max + 1e-9 && tf >= task.duration_min - 1e-9,
        "{name}: T = {tf}"
    );
    assert_eq!(
        c.sequence.len(),
        c.guess.impacts.len(),
        "{name}: one guess per impact"
    );
    // Knots: interior, sorted, steps inside [h_min, h_max].
    let mut prev = (0usize, 0.0f64);
    for (m, gi) in c.sequence.iter().zip(&c.guess.impacts) {
        assert!(m.knot >= 1 && m.knot < n, "{name}: knot {}", m.knot);
        assert!(m.knot >= prev.0, "{name}: knots sorted");
        if m.knot > prev.0 {
            let h = (gi.t - prev.1) / (m.knot - prev.0) as f64;
            assert!(
                h >= set.h_min - 1e-9 && h <= set.h_max + 1e-9,
                "{name}: step {h}"
            );
            prev = (m.knot, gi.t);
        } else {
            assert!((gi.t - prev.1).abs() < 1e-9, "{name}: one knot, one time");
        }
    }
    let h_last = (tf - prev.1) / (n - prev.0) as f64;
    assert!(
        h_last >= set.h_min - 1e-9 && h_last <= set.h_max + 1e-9,
        "{name}: last step {h_last}"
    );

    for (b, bp) in task.model.balls.iter().enumerate() {
        // Ballistic flights from the start through every impact to the goal.
        let mut state = task.start.balls[b];
        let mut t = 0.0;
        let mut hit = false;
        for (m, gi) in c
            .sequence
            .iter()
            .zip(&c.guess.impacts)
            .filter(|(m, _)| m.ball == b)
        {
            assert!(
                !hit || gi.t - t >= set.impact_gap - 1e-9,
                "{name}: ball {b} impacts {} s apart",
                gi.t - t
            );
            hit = true;
            let pre = ball_flight(&task.model.world, &state, gi.t - t);
            assert!(
                (pre[0] - gi.ball_position[0]).abs() < 1e-5
                    && (pre[1] - gi.ball_position[1]).abs() < 1e-5,
                "{name}: ball {b} flight to t = {} ends at {:?}, guess {:?}",
                gi.t,
                (pre[0], pre[1]),
                gi.ball_position
            );
            // Above the ground at the ends of the flight (concave in between).
            assert!(
                pre[1] - bp.radius > task.model.world.ground,
                "{name}: ball {b} under ground"
            );
            // The quad under the ball, on its top face.
            let qp = &task.model.quads[m.quad];
            let rel = gi.ball_position - gi.quad_position;
            assert!(
                (rel[1] - qp.half_height - bp.radius).abs() < 1e-5,
                "{name}: contact height {rel:?}"
            );
            let s_max = match set.contact {
                ContactMode::Center => 0.0,
                ContactMode::Free => qp.half_width - set.contact_margin,
            };
            assert!(rel[0].abs() <= s_max + 1e-6, "{name}: offset {}", rel[0]);
            assert!(gi.offset.abs() <= s_max + 1e-9, "{name}: guess offset");
            // The kick: inside the cone, upward, the vertical law.
            let dv = gi.ball_velocity_after - nalgebra::Vector2::new(pre[2], pre[3]);
            let tan = (set.cone_fraction * qp.pitch_max).tan();
            assert!(
                dv[1] > 0.0 && dv[0].abs() <= tan * dv[1] + 1e-6,
                "{name}: kick {dv:?}"
            );
            let c_law = (1.0 + bp.restitution) * qp.mass / (qp.mass + bp.mass);
            let w = gi.quad_velocity[1] - pre[3];
            assert!(w >= set.approach_speed_min - 1e-6, "{name}: approach {w}");
            assert!(
                dv[1] <= c_law * w + 1e-5,
                "{name}: vertical law {} > {}",
                dv[1],
                c_law * w
            );
            assert!(
                dv[1] >= c_law * w / (1.0 + tan * tan) - 1e-5,
                "{name}: tilt loss beyond the cone's"
            );
            assert!(gi.pitch.abs() <= qp.pitch_max + 1e-9, "{name}: pitch");
            state = pre;
            state[2] = gi.ball_velocity_after[0];
            state[3] = gi.ball_velocity_after[1];
            t = gi.t;
        }
        let fin = ball_flight(&task.model.world, &state, tf - t);
        let goal = &task.ball_goals[b];
        let shrunk = goal.tolerance * (1.0 - set.goal_margin);
        assert!(
            (fin[0] - goal.position[0]).abs() <= shrunk + 1e-6
                && (fin[1] - goal.position[1]).abs() <= shrunk + 1e-6,
            "{name}: ball {b} ends at {:?}, goal {:?} ± {shrunk}",
            (fin[0], fin[1]),
            goal.position
        );
    }
    for (q, qp) in task.model.quads.iter().enumerate() {
        // Impact times `quad_gap` apart; reach between them.
        let mut last = (0.0, task.start.quads[q][0], task.start.quads[q][1], false);
        for gi in c
            .sequence
            .iter()
            .zip(&c.guess.impacts)
            .filter(|(m, _)| m.quad == q)
            .map(|(_, g)| g)
        {
            let dt = gi.t - last.0;
            if last.3 {
                assert!(
                    dt >= set.quad_gap - 1e-9,
                    "{name}: quad {q} impacts {dt} s apart"
                );
            }
            let vmax = set.quad_speed_max;
            assert!(
                (gi.quad_position[0] - last.1).abs() <= vmax * dt + 1e-6
                    && (gi.quad_position[1] - last.2).abs() <= vmax * dt + 1e-6,
                "{name}: quad {q} cannot reach {:?} in {dt} s",
                gi.quad_position
            );
            assert!(
                gi.quad_velocity.iter().all(|v| v.abs() <= vmax + 1e-6),
                "{name}: quad speed"
            );
            let floor = task.model.world.ground + qp.half_height;
            assert!(gi.quad_position[1] > floor, "{name}: quad under the floor");
            last = (gi.t, gi.quad_position[0], gi.quad_position[1], true);
        }
    }
    let _ = g;
}

fn check_all(task: &Task, set: &SequencerSettings, name: &str) -> Vec<Candidate> {
    let cands = propose_all(task, set).expect("propose_all runs");
    assert!(cands.len() >= 2, "{name}: {} candidates", cands.len());
    let rr = cands.last().expect("a round-robin baseline");
    assert_eq!(
        rr.source,
        Source::RoundRobin,
        "{name}: the baseline comes last"
    );
    for (i, c) in cands.iter().enumerate() {
        if c.source != Source::RoundRobin {
            check(
                task,
                set,
                c,
                &format!("{name} candidate {i} ({})", c.source.name()),
            );
        }
    }
    // Ranked by cost, structurally distinct.
    let nb = task.model.balls.len();
    let seq: Vec<&Candidate> = cands
        .iter()
        .filter(|c| c.source != Source::RoundRobin)
        .collect();
    for w in seq.windows(2) {
        assert!(
            w[0].abstract_cost <= w[1].abstract_cost + 1e-9,
            "{name}: ranked"
        );
    }
    for i in 0..seq.len() {
        for j in 0..i {
            assert_ne!(
                seq[i].structure(nb),
                seq[j].structure(nb),
                "{name}: distinct"
            );
        }
    }
    cands
}

#[test]
fn single_ball_candidates_are_ballistic_and_reach_the_goal() {
    let task = common::single_ball();
    let set = SequencerSettings::default();
    let c = check_all(&task, &set, "single ball");
    println!(
        "single ball: {:?}",
        c.iter()
            .map(|c| (c.source, c.sequence.len(), c.abstract_cost))
            .collect::<Vec<_>>()
    );
}

#[test]
fn single_ball_central_contact() {
    let task = common::single_ball();
    let set = SequencerSettings {
        contact: ContactMode::Center,
        ..Default::default()
    };
    for c in GraphSearch.propose(&task, &set).expect("runs") {
        check(&task, &set, &c, "single ball, center");
        assert!(c.guess.impacts.iter().all(|g| g.offset == 0.0));
    }
}

#[test]
fn two_by_two_candidates_are_physical() {
    let task = common::two_by_two();
    let set = SequencerSettings::default();
    check_all(&task, &set, "two by two");
}

#[test]
fn rotation_candidates_are_physical_with_twelve_impacts() {
    let task = common::rotation();
    let set = SequencerSettings {
        max_impacts: 12,
        ..Default::default()
    };
    check_all(&task, &set, "rotation");
}

#[test]
fn milp_candidates_are_physical() {
    let task = common::single_ball();
    let set = SequencerSettings {
        time_limit: 3.0,
        candidates: 3,
        ..Default::default()
    };
    // Warm-started from the graph search, as propose_all runs it.
    let warm = GraphSearch.propose(&task, &set).expect("runs");
    let (c, _) = Milp.run(&task, &set, &warm).expect("runs");
    assert!(!c.is_empty());
    for c in &c {
        assert_eq!(c.source, Source::Milp);
        check(&task, &set, c, "single ball milp");
    }
}

#[test]
fn harder_tasks_get_physical_candidates() {
    // The eight harder tasks of scenarios/ (issue 13 item 9): every one gets
    // at least one sequencer candidate, and every candidate passes `check`.
    for (name, task, imp) in common::harder() {
        let set = SequencerSettings {
            max_impacts: imp,
            ..Default::default()
        };
        let c = check_all(&task, &set, name);
        println!(
            "{name}: {:?}",
            c.iter()
                .map(|c| (c.source, c.sequence.len(), c.abstract_cost))
                .collect::<Vec<_>>()
        );
    }
}

/// The harder task `name` of `common::harder`.
fn harder(name: &str) -> (Task, SequencerSettings) {
    let (_, task, imp) = common::harder()
        .into_iter()
        .find(|h| h.0 == name)
        .expect("a harder task");
    let set = SequencerSettings {
        max_impacts: imp,
        ..Default::default()
    };
    (task, set)
}

#[test]
fn regression_one_quad_serves_two_balls_closer_than_the_ball_gap() {
    // One quad, two balls whose free falls reach it 0.21 s apart: with one
    // gap for a quad and for a ball (0.3 s) nothing was feasible. A quad
    // only needs `quad_gap` between impacts on different balls.
    let (task, set) = harder("one-quad-two-balls");
    let cands = GraphSearch.propose(&task, &set).expect("runs");
    assert!(!cands.is_empty(), "no candidate");
    let close = cands.iter().any(|c| {
        let first = |b: usize| {
            c.sequence
                .iter()
                .zip(&c.guess.impacts)
                .find(|(m, _)| m.ball == b)
                .map(|(_, g)| g.t)
        };
        matches!((first(0), first(1)), (Some(a), Some(b))
            if (b - a).abs() < set.impact_gap && (b - a).abs() >= set.quad_gap - 1e-9)
    });
    assert!(
        close,
        "the first contacts are quad_gap, not impact_gap, apart"
    );
    for c in &cands {
        check(&task, &set, c, "one quad two balls");
    }
}

#[test]
fn regression_heavy_lossy_balls_need_the_whole_thrust_sector() {
    // 150 g balls with e = 0.8 push the quad down by 0.31 of the kick and
    // take back a fifth of their speed each bounce: with the inscribed
    // triangle of the thrust sector (cos(pitch_max) = 83 % of the vertical
    // thrust) every choice's LP was infeasible.
    let (task, set) = harder("heavy-lossy");
    let (cands, report) = GraphSearch.run(&task, &set).expect("runs");
    assert!(report.feasible > 0, "{report:?}");
    assert!(!cands.is_empty());
    for c in &cands {
        check(&task, &set, c, "heavy lossy");
        // Both balls are served.
        assert!(c.sequence.iter().any(|m| m.ball == 0));
        assert!(c.sequence.iter().any(|m| m.ball == 1));
    }
}

#[test]
fn regression_thrown_in_one_lob_is_found_by_the_graph_search() {
    // A ball thrown in at 3 m/s: its cheapest plan is one kick at 0.76 s
    // lobbing it into the box at 1.2 s. With 12 end slots evenly spread
    // the graph search never tried T = 1.2 s (only the MILP found it); it
    // now tries every end slot.
    let (task, set) = harder("thrown-in");
    let (cands, report) = GraphSearch.run(&task, &set).expect("runs");
    let grid = sequencer::grid(&task, &set).expect("grid").expect("room");
    assert_eq!(report.end_slots, grid.end_max + 1 - grid.end_min);
    let best = cands.first().expect("a candidate");
    assert_eq!(best.sequence.len(), 1, "one lob: {:?}", best.sequence);
    assert!(best.guess.final_time < 1.5, "T = {}", best.guess.final_time);
    for c in &cands {
        check(&task, &set, c, "thrown in");
    }
}
