//! An independent re-check of a planned trajectory, written from
//! physics.md (not from the transcription): shared by the NLP's and the
//! closed loop's tests.
#![allow(dead_code, clippy::needless_range_loop)] // index arithmetic mirrors the equations

use trajopt::{Task, Trajectory};

const G: f64 = 9.81;

/// How closely a trajectory must meet the physics.
pub struct Tolerances {
    /// What the NLP's rows hold exactly (ballistic flights, guards, resets,
    /// quad goals), absolute.
    pub exact: f64,
    /// Quad knots against an RK4 integration of their inputs (the
    /// collocation's own error), m or m/s.
    pub rk4: f64,
    /// Each ball's final position within this fraction of its box
    /// (1 − the goal margin).
    pub goal_fraction: f64,
}

impl Tolerances {
    /// A plan solved by IPOPT to its default tolerance (violation ≤ 1e-6).
    pub const PLAN: Self = Self {
        exact: 1e-6,
        rk4: 2e-3,
        goal_fraction: 0.75,
    };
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

/// Re-checks a trajectory against physics.md (balls ballistic between
/// knots, impacts on the top face's centre with the reset law, quads
/// consistent with an RK4 integration of their inputs, bounds, goals);
/// returns the worst quad integration mismatch (m or m/s) for reporting.
pub fn recheck(task: &Task, tr: &Trajectory, tol: &Tolerances) -> f64 {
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
                    (ball[k + 1][a] - p[a]).abs() < tol.exact,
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
                (ball[n][a] - goal.position[a]).abs()
                    <= tol.goal_fraction * goal.tolerance + tol.exact,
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
            (dx * c + dy * s).abs() < tol.exact,
            "contact not at the quad's centre"
        );
        assert!(
            (-dx * s + dy * c - (hh + rb)).abs() < tol.exact,
            "ball not touching the top face"
        );
        let n_c = [-s, c];
        let vn = (b[2] - q[3]) * n_c[0] + (b[3] - q[4]) * n_c[1];
        assert!(vn < 0.0, "ball not approaching at its impact");
        let j = -2.0 * vn / (1.0 / mb + 1.0 / mq);
        let expect_b = [b[2] + j / mb * n_c[0], b[3] + j / mb * n_c[1]];
        let expect_q = [q[3] - j / mq * n_c[0], q[4] - j / mq * n_c[1]];
        assert!(
            (m.ball_post[2] - expect_b[0]).abs() < tol.exact
                && (m.ball_post[3] - expect_b[1]).abs() < tol.exact
        );
        assert!(
            (m.quad_post[3] - expect_q[0]).abs() < tol.exact
                && (m.quad_post[4] - expect_q[1]).abs() < tol.exact
        );
        assert!(
            (m.quad_post[5] - q[5]).abs() < tol.exact,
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
                assert!((quad[n][a] - goal[a]).abs() < tol.exact);
            }
        }
    }
    assert!(
        worst < tol.rk4,
        "quad knots deviate from an RK4 integration by {worst}"
    );
    worst
}
