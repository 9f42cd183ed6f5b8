//! Tasks shared by the tests, benches and examples.
#![allow(dead_code)]

use nalgebra::{Vector2, Vector4, Vector6};
use sim::{BallParams, Model, QuadParams, SceneState, World};
use task::{BallGoal, Task};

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
                apex: false,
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

/// `task` with quad goals (x, y at rest; `None` = free).
pub fn task_with(
    quads: &[(f64, f64)],
    quad_goals: &[Option<(f64, f64)>],
    balls: &[[f64; 4]],
    goals: &[(f64, f64)],
    tol: f64,
    t_max: f64,
) -> Task {
    let mut t = task(quads, balls, goals, tol, t_max);
    t.quad_goals = quad_goals
        .iter()
        .map(|g| g.map(|(x, y)| Vector6::new(x, y, 0.0, 0.0, 0.0, 0.0)))
        .collect();
    t
}

/// `t` with every ball's mass and restitution set.
pub fn with_balls(mut t: Task, mass: f64, restitution: f64) -> Task {
    for b in &mut t.model.balls {
        b.mass = mass;
        b.restitution = restitution;
    }
    t
}

/// The eight harder tasks of `scenarios/` (issue 13 item 9), as the
/// scenario files give them: `(name, task, max_impacts)`.
pub fn harder() -> Vec<(&'static str, Task, usize)> {
    let free = |n: usize| vec![None; n];
    vec![
        (
            "one-quad-two-balls",
            task_with(
                &[(0.0, 0.5)],
                &[Some((0.0, 0.5))],
                &[[-0.1, 1.1, 0.0, 0.0], [0.15, 2.0, 0.0, 0.0]],
                &[(-0.9, 1.0), (0.9, 1.0)],
                0.1,
                4.0,
            ),
            8,
        ),
        (
            "two-quads-three-balls",
            task_with(
                &[(-1.0, 0.5), (1.0, 0.5)],
                &free(2),
                &[
                    [-1.0, 1.2, 0.0, 0.0],
                    [0.0, 1.8, 0.0, 2.5],
                    [1.0, 1.4, 0.0, 0.0],
                ],
                &[(-0.2, 1.0), (0.8, 1.2), (1.8, 1.0)],
                0.1,
                4.0,
            ),
            8,
        ),
        (
            "heavy-lossy",
            with_balls(
                task_with(
                    &[(-1.2, 0.5), (0.4, 0.5)],
                    &free(2),
                    &[[-1.2, 1.2, 0.0, 0.0], [0.4, 1.2, 0.0, 0.0]],
                    &[(0.0, 1.0), (1.6, 1.0)],
                    0.1,
                    4.0,
                ),
                0.15,
                0.8,
            ),
            8,
        ),
        (
            "long-handoff",
            task_with(
                &[(-2.5, 0.5), (1.0, 0.5)],
                &free(2),
                &[[-2.5, 1.2, 0.0, 0.0]],
                &[(2.5, 1.0)],
                0.1,
                3.5,
            ),
            8,
        ),
        (
            "thrown-in",
            task_with(
                &[(0.0, 0.5)],
                &free(1),
                &[[-2.5, 1.5, 3.0, 2.5]],
                &[(1.0, 1.0)],
                0.1,
                4.0,
            ),
            8,
        ),
        (
            "far-starts",
            task_with(
                &[(-1.8, 0.5), (1.8, 0.5)],
                &free(2),
                &[[-0.6, 2.5, 0.0, 0.0], [0.6, 2.5, 0.0, 0.0]],
                &[(-1.2, 1.0), (1.2, 1.0)],
                0.1,
                4.0,
            ),
            8,
        ),
        (
            "rotation-3x3",
            task_with(
                &[(-1.6, 0.5), (0.0, 0.5), (1.6, 0.5)],
                &[Some((-1.6, 0.5)), Some((0.0, 0.5)), Some((1.6, 0.5))],
                &[
                    [-1.6, 1.2, 0.0, 0.0],
                    [0.0, 1.2, 0.0, 0.0],
                    [1.6, 1.2, 0.0, 0.0],
                ],
                &[(0.0, 1.2), (1.6, 1.2), (-1.6, 1.2)],
                0.1,
                4.0,
            ),
            12,
        ),
        (
            "swap-2x2",
            task_with(
                &[(-0.8, 0.5), (0.8, 0.5)],
                &[Some((-0.8, 0.5)), Some((0.8, 0.5))],
                &[[-0.8, 1.2, 0.0, 0.0], [0.8, 1.6, 0.0, 0.0]],
                &[(0.8, 1.1), (-0.8, 1.1)],
                0.1,
                4.0,
            ),
            8,
        ),
    ]
}
