//! The outer loop's side of the clearance groups: a pair's closest
//! approach along the plan (exact distances of `sim::geometry`), and the
//! separating lines' starting values.

use super::{bound, margin, Group, Pair, CHECK_POINTS};
use crate::guess::hermite;
use crate::layout::Layout;
use crate::problem::{CollocationSettings, Impact, Task};
use nalgebra::Vector2;
use sim::geometry::{quad_ball, quad_quad};
use sim::{BallState, QuadState};

/// A quad's pose `[x, y, θ]` at fraction `s ∈ [0, 1]` of an interval of
/// step `h`: the cubic Hermite of positions and pitch through the ends'
/// values and rates (the Hermite–Simpson cubic).
fn quad_pose(x0: &QuadState, x1: &QuadState, h: f64, s: f64) -> QuadState {
    let (b, _, _) = hermite(s);
    let mut out = QuadState::zeros();
    for a in 0..3 {
        out[a] = b[0] * x0[a] + b[1] * h * x0[3 + a] + b[2] * x1[a] + b[3] * h * x1[3 + a];
    }
    out
}

fn quad_ends(l: &Layout, x: &[f64], k: usize, i: usize) -> (QuadState, QuadState) {
    let (s, e) = (l.quad_start(k, i), l.quad_x(k + 1, i));
    (
        QuadState::from_column_slice(&x[s..s + 6]),
        QuadState::from_column_slice(&x[e..e + 6]),
    )
}

fn ball_ends(l: &Layout, x: &[f64], k: usize, j: usize) -> (BallState, BallState) {
    let (s, e) = (l.ball_start(k, j), l.ball_x(k + 1, j));
    (
        BallState::from_column_slice(&x[s..s + 4]),
        BallState::from_column_slice(&x[e..e + 4]),
    )
}

/// A pair's closest approach on an interval of the plan.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    /// The smallest exact signed distance found, m.
    pub distance: f64,
    /// Distance minus the group's margin and bound (`A h²/32` per sampled
    /// side), m: negative when the group's rows would be violated.
    pub slack: f64,
    /// The contact normal there (from the first body into the second:
    /// quad into ball, ball `a` into ball `b`, quad `a` into quad `b`).
    pub normal: Vector2<f64>,
    /// The contact point there (on the first body).
    pub point: Vector2<f64>,
}

/// The closest approach of group `group`'s pair on its interval of the
/// point `x`: exact signed distances of `sim::geometry` at
/// nine points of the interval (the ball's exact flight from
/// its start, the quad's cubic), or for two balls the closest approach of
/// their straight relative motion in closed form.
pub fn approach(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    l: &Layout,
    x: &[f64],
    group: &Group,
) -> Approach {
    let k = group.interval;
    // A point off its bounds (or a non-finite one IPOPT gave back after an
    // evaluation error) still gets an answer: a step below zero, or NaN,
    // counts as zero.
    let h = x[l.step(k)].max(0.0);
    let margin = margin(task, impacts, settings, group).unwrap_or(0.0);
    let model = &task.model;
    let world = &model.world;
    let mut best = Approach {
        distance: f64::INFINITY,
        slack: f64::INFINITY,
        normal: Vector2::new(0.0, 1.0),
        point: Vector2::zeros(),
    };
    let bound = bound(task, &group.pair, h);
    match group.pair {
        Pair::BallBall { a, b } => {
            let ((xa, _), (xb, _)) = (ball_ends(l, x, k, a), ball_ends(l, x, k, b));
            let p = Vector2::new(xb[0] - xa[0], xb[1] - xa[1]);
            let v = Vector2::new(xb[2] - xa[2], xb[3] - xa[3]);
            let vv = v.norm_squared();
            let t = if vv > 0.0 {
                (-p.dot(&v) / vv).clamp(0.0, h)
            } else {
                0.0
            };
            let d = p + v * t;
            let len = d.norm();
            let (ra, rb) = (model.balls[a].radius, model.balls[b].radius);
            best.distance = len - ra - rb;
            best.normal = if len > 0.0 {
                d / len
            } else {
                Vector2::new(1.0, 0.0)
            };
            best.point = Vector2::new(xa[0] + xa[2] * t, xa[1] + xa[3] * t) + best.normal * ra;
        }
        Pair::QuadBall { quad, ball } => {
            let (q0, q1) = quad_ends(l, x, k, quad);
            let (b0, _) = ball_ends(l, x, k, ball);
            for p in 0..CHECK_POINTS {
                let s = p as f64 / (CHECK_POINTS - 1) as f64;
                let xq = quad_pose(&q0, &q1, h, s);
                let xb = sim::dynamics::ball_flight(world, &b0, s * h);
                let c = quad_ball(&model.quads[quad], &xq, &model.balls[ball], &xb);
                if c.distance < best.distance {
                    (best.distance, best.normal, best.point) = (c.distance, c.normal, c.point);
                }
            }
        }
        Pair::QuadQuad { a, b } => {
            let (a0, a1) = quad_ends(l, x, k, a);
            let (b0, b1) = quad_ends(l, x, k, b);
            for p in 0..CHECK_POINTS {
                let s = p as f64 / (CHECK_POINTS - 1) as f64;
                let (xa, xb) = (quad_pose(&a0, &a1, h, s), quad_pose(&b0, &b1, h, s));
                let c = quad_quad(&model.quads[a], &xa, &model.quads[b], &xb);
                if c.distance < best.distance {
                    (best.distance, best.normal, best.point) = (c.distance, c.normal, c.point);
                }
            }
        }
        // Never a clearance group: no approach to measure.
        Pair::QuadGround { .. } | Pair::BallGround { .. } => {}
    }
    best.slack = best.distance - margin - bound;
    best
}

/// Sets group `g`'s line variables in `x` from the pair's closest approach
/// at `x`: `φ` along the contact normal, and for two quads `β` halfway
/// across the gap.
pub fn init_line(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    l: &Layout,
    g: usize,
    x: &mut [f64],
) {
    let group = l.groups()[g];
    let a = approach(task, impacts, settings, l, x, &group);
    let at = l.line(g);
    x[at] = a.normal[1].atan2(a.normal[0]);
    if group.lines() == 2 {
        x[at + 1] = a.normal.dot(&a.point) + 0.5 * a.distance;
    }
}
