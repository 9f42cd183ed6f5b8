//! Shared fixtures: the seed paper's tasks built directly (no file format).
#![allow(dead_code, missing_docs)]

use nalgebra::{Vector2, Vector4, Vector6};
use sim::{BallParams, Model, QuadParams, SceneState, World};
use trajopt::{BallGoal, Impact, Task};

fn quad(x: f64) -> Vector6<f64> {
    Vector6::new(x, 0.4, 0.0, 0.0, 0.0, 0.0)
}

fn target(x: f64, tol: f64) -> BallGoal {
    BallGoal {
        position: Vector2::new(x, 1.0),
        tolerance: tol,
        velocity: None,
        velocity_tolerance: 0.5,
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
