//! Shared fixtures: the seed paper's tasks built directly (no file format).
#![allow(dead_code, missing_docs)]

use nalgebra::{Vector2, Vector4, Vector6};
use sim::{BallParams, Model, QuadParams, SceneState, World};
use trajopt::{
    optimize, BallGoal, CollocationSettings, ContactMode, Impact, IpoptSettings, Outcome, Task,
};

/// The plan of `task` and `impacts` with default IPOPT settings, asserted solved.
pub fn solved(task: &Task, impacts: &[Impact], settings: &CollocationSettings) -> Outcome {
    let out = optimize(task, impacts, settings, &IpoptSettings::default(), None).expect("runs");
    assert!(out.solved(), "{:?}", out.solution.status_name);
    out
}

/// The paper scenarios' settings (central impacts) with `knots` intervals,
/// with the default clearance and separation (`on`) or both at 0.
pub fn settings(knots: usize, on: bool) -> CollocationSettings {
    let base = CollocationSettings {
        knots,
        contact: ContactMode::Center,
        ..CollocationSettings::default()
    };
    if on {
        base
    } else {
        CollocationSettings {
            clearance: 0.0,
            quad_separation: 0.0,
            ..base
        }
    }
}

// The clearance scenarios (also `scenarios/clearance-*.toml`): plans that
// collide without the clearance rows.

fn quad(x: f64) -> Vector6<f64> {
    Vector6::new(x, 0.4, 0.0, 0.0, 0.0, 0.0)
}

fn target(x: f64, tol: f64) -> BallGoal {
    BallGoal {
        position: Vector2::new(x, 1.0),
        tolerance: tol,
        velocity: None,
        velocity_tolerance: 0.5,
        apex: false,
    }
}

/// paper-single-ball with a goal box of half-width `tol`.
pub fn single_ball(tol: f64) -> (Task, Vec<Impact>) {
    let task = Task {
        model: Model {
            world: World::default(),
            quads: vec![QuadParams::default()],
            balls: vec![BallParams::default()],
        },
        start: SceneState {
            quads: vec![quad(-1.5)],
            balls: vec![Vector4::new(-1.5, 1.0, 0.0, 0.0)],
        },
        quad_goals: vec![Some(quad(1.5))],
        ball_goals: vec![target(1.5, tol)],
        duration_min: 0.0,
        duration_max: 4.0,
    };
    let impacts = [20, 45, 70]
        .iter()
        .map(|&knot| Impact::new(0, 0, knot))
        .collect();
    (task, impacts)
}

/// paper-two-by-two.
pub fn two_by_two(tol: f64) -> (Task, Vec<Impact>) {
    let task = Task {
        model: Model {
            world: World::default(),
            quads: vec![QuadParams::default(); 2],
            balls: vec![BallParams::default(); 2],
        },
        start: SceneState {
            quads: vec![quad(-1.5), quad(0.0)],
            balls: vec![
                Vector4::new(-1.5, 1.0, 0.0, 0.0),
                Vector4::new(0.0, 1.0, 0.0, 0.0),
            ],
        },
        quad_goals: vec![Some(quad(0.0)), Some(quad(1.5))],
        ball_goals: vec![target(0.0, tol), target(1.5, tol)],
        duration_min: 0.0,
        duration_max: 4.0,
    };
    let impacts = impacts(&[
        (0, 0, 20),
        (1, 1, 25),
        (0, 0, 45),
        (1, 1, 50),
        (0, 0, 70),
        (1, 1, 75),
    ]);
    (task, impacts)
}

/// Impacts from `(quad, ball, knot)` triples.
#[allow(dead_code)]
pub fn impacts(list: &[(usize, usize, usize)]) -> Vec<Impact> {
    list.iter()
        .map(|&(quad, ball, knot)| Impact::new(quad, ball, knot))
        .collect()
}

pub fn hover(x: f64, y: f64) -> Vector6<f64> {
    Vector6::new(x, y, 0.0, 0.0, 0.0, 0.0)
}

pub fn goal(x: f64, y: f64, tol: f64) -> BallGoal {
    BallGoal {
        position: Vector2::new(x, y),
        tolerance: tol,
        velocity: None,
        velocity_tolerance: 0.5,
        apex: false,
    }
}

pub fn task(
    quads: Vec<(Vector6<f64>, Option<Vector6<f64>>)>,
    balls: Vec<(Vector4<f64>, BallGoal)>,
    t: f64,
) -> Task {
    Task {
        model: Model {
            world: World::default(),
            quads: vec![QuadParams::default(); quads.len()],
            balls: vec![BallParams::default(); balls.len()],
        },
        start: SceneState {
            quads: quads.iter().map(|q| q.0).collect(),
            balls: balls.iter().map(|b| b.0).collect(),
        },
        quad_goals: quads.iter().map(|q| q.1).collect(),
        ball_goals: balls.iter().map(|b| b.1.clone()).collect(),
        duration_min: 0.0,
        duration_max: t,
    }
}

/// Two balls swapped between two quads by simultaneous lobs: mirror
/// images of each other, they cross mid-air at the same time.
pub fn ball_swap() -> (Task, Vec<Impact>) {
    let t = task(
        vec![
            (hover(-0.6, 0.4), Some(hover(-0.6, 0.4))),
            (hover(0.6, 0.4), Some(hover(0.6, 0.4))),
        ],
        vec![
            (Vector4::new(-0.6, 1.0, 0.0, 0.0), goal(0.6, 1.0, 0.05)),
            (Vector4::new(0.6, 1.0, 0.0, 0.0), goal(-0.6, 1.0, 0.05)),
        ],
        2.0,
    );
    (t, impacts(&[(0, 0, 8), (1, 1, 12)]))
}

/// One quad lobs its ball across a second quad hovering in the way.
pub fn lob_over_a_quad(y1: f64) -> (Task, Vec<Impact>) {
    let t = task(
        vec![
            (hover(-1.0, 0.4), Some(hover(-1.0, 0.4))),
            (hover(0.0, y1), Some(hover(0.0, y1))),
        ],
        vec![(Vector4::new(-1.0, 1.0, 0.0, 0.0), goal(1.0, 1.0, 0.05))],
        2.0,
    );
    (t, impacts(&[(0, 0, 8)]))
}

/// Three quads in a row send their balls round: balls 0 and 1 one place
/// to the right, ball 2 from the right end to the left end across them.
pub fn rotation() -> (Task, Vec<Impact>) {
    let xs = [-1.2, 0.0, 1.2];
    let t = task(
        xs.iter()
            .map(|&x| (hover(x, 0.4), Some(hover(x, 0.4))))
            .collect(),
        (0..3)
            .map(|i| {
                (
                    Vector4::new(xs[i], 1.0, 0.0, 0.0),
                    goal(xs[(i + 1) % 3], 1.0, 0.05),
                )
            })
            .collect(),
        2.5,
    );
    (t, impacts(&[(0, 0, 8), (1, 1, 12), (2, 2, 16)]))
}

/// Two quads swap sides at one height while a ball is lobbed far away.
pub fn quad_swap() -> (Task, Vec<Impact>) {
    let t = task(
        vec![
            (hover(-0.5, 1.0), Some(hover(0.5, 1.0))),
            (hover(0.5, 1.0), Some(hover(-0.5, 1.0))),
            (hover(2.5, 0.4), Some(hover(2.5, 0.4))),
        ],
        vec![(Vector4::new(2.5, 1.0, 0.0, 0.0), goal(2.5, 1.0, 0.05))],
        2.0,
    );
    (t, impacts(&[(2, 0, 8)]))
}

/// Three quads, each carrying its own ball 1.5 m to the right with three
/// impacts (the paper's 2×2 task with a third pair).
pub fn three_by_three() -> (Task, Vec<Impact>) {
    let t = task(
        (0..3)
            .map(|i| {
                let x = -3.0 + 1.5 * i as f64;
                (hover(x, 0.4), Some(hover(x + 1.5, 0.4)))
            })
            .collect(),
        (0..3)
            .map(|i| {
                let x = -3.0 + 1.5 * i as f64;
                (Vector4::new(x, 1.0, 0.0, 0.0), goal(x + 1.5, 1.0, 0.05))
            })
            .collect(),
        4.0,
    );
    let mut list = Vec::new();
    for round in 0..3 {
        for i in 0..3 {
            list.push((i, i, 18 + 25 * round + 4 * i));
        }
    }
    (t, impacts(&list))
}

/// swap-2x2 (`scenarios/swap-2x2.toml`) with the lob-and-catch sequence
/// its sequencer proposes, fixed by hand: each quad carries its own ball
/// twice, then they exchange them by catching the other's at knot 60.
pub fn lob_and_catch_swap() -> (Task, Vec<Impact>) {
    let t = task(
        vec![
            (hover(-0.8, 0.5), Some(hover(-0.8, 0.5))),
            (hover(0.8, 0.5), Some(hover(0.8, 0.5))),
        ],
        vec![
            (Vector4::new(-0.8, 1.2, 0.0, 0.0), goal(0.8, 1.1, 0.1)),
            (Vector4::new(0.8, 1.6, 0.0, 0.0), goal(-0.8, 1.1, 0.1)),
        ],
        4.0,
    );
    let imp = impacts(&[
        (0, 0, 18),
        (1, 1, 23),
        (0, 0, 40),
        (1, 1, 40),
        (0, 1, 60),
        (1, 0, 60),
    ]);
    (t, imp)
}
