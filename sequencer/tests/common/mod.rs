//! Tasks shared by the tests, benches and examples.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector4, Vector6};
use sim::{BallParams, Model, QuadParams, SceneState, World};
use trajopt::{BallGoal, Task};

/// A task with default bodies: quads at `quads` (x, y) at rest, balls at
/// `balls` (x, y, vx, vy), goals `goals` (x, y) with tolerance `tol`.
pub fn task(
    quads: &[(f64, f64)],
    balls: &[[f64; 4]],
    goals: &[(f64, f64)],
    tol: f64,
    t_max: f64,
) -> Task {
    Task {
        model: Model {
            world: World::default(),
            quads: vec![QuadParams::default(); quads.len()],
            balls: vec![BallParams::default(); balls.len()],
        },
        start: SceneState {
            quads: quads
                .iter()
                .map(|&(x, y)| Vector6::new(x, y, 0.0, 0.0, 0.0, 0.0))
                .collect(),
            balls: balls
                .iter()
                .map(|b| Vector4::new(b[0], b[1], b[2], b[3]))
                .collect(),
        },
        quad_goals: vec![None; quads.len()],
        ball_goals: goals
            .iter()
            .map(|&(x, y)| BallGoal {
                position: Vector2::new(x, y),
                tolerance: tol,
                velocity: None,
                velocity_tolerance: 0.5,
            })
            .collect(),
        duration_min: 0.0,
        duration_max: t_max,
    }
}

/// The seed paper's single ball: one quad at (−1.5, 0.4), ball at
/// (−1.5, 1.0) at rest, goal (1.5, 1.0) ± 0.05, T ≤ 4 s.
pub fn single_ball() -> Task {
    task(
        &[(-1.5, 0.4)],
        &[[-1.5, 1.0, 0.0, 0.0]],
        &[(1.5, 1.0)],
        0.05,
        4.0,
    )
}

/// Two by two: quads at x = −1.5 and 0, balls above them, goals 1.5 m to the right.
pub fn two_by_two() -> Task {
    task(
        &[(-1.5, 0.4), (0.0, 0.4)],
        &[[-1.5, 1.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]],
        &[(0.0, 1.0), (1.5, 1.0)],
        0.05,
        4.0,
    )
}

/// A 3×3 rotation: three quads, a ball above each, every ball ends over
/// the next quad (cyclically).
pub fn rotation() -> Task {
    task(
        &[(-1.5, 0.4), (0.0, 0.4), (1.5, 0.4)],
        &[
            [-1.5, 1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [1.5, 1.0, 0.0, 0.0],
        ],
        &[(0.0, 1.0), (1.5, 1.0), (-1.5, 1.0)],
        0.05,
        4.0,
    )
}
