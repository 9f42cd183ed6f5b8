//! The scene's pairs of bodies and their witness functions: a pair's
//! signed distance and its rate at a state, and the cache that keeps them
//! per state.

use super::Body;
use crate::dynamics::ball_derivative;
use crate::geometry::{self, Axes, Pair};
use crate::model::Model;
use crate::state::{BallState, QuadState, SceneState};

/// A witness's value and rate (the contact itself is recomputed, from the
/// same axes, only when a reset needs it).
#[derive(Debug, Clone, Copy)]
pub(super) struct WitnessValue {
    pub(super) distance: f64,
    pub(super) rate: f64,
}

/// A witness cached at a state: `w` is valid when `w_id` is the state's
/// identity, its distance alone (which resets, moving no body, keep) when
/// `d_id` is.
#[derive(Debug, Clone, Copy)]
pub(super) struct Cache {
    pub(super) w: WitnessValue,
    pub(super) w_id: u64,
    pub(super) d_id: u64,
}

impl Cache {
    pub(super) const BLANK: Cache = Cache {
        w: WitnessValue {
            distance: f64::INFINITY,
            rate: 0.0,
        },
        w_id: 0,
        d_id: 0,
    };

    /// `w`, valid at the state `id`.
    #[inline]
    pub(super) fn new(w: WitnessValue, id: u64) -> Self {
        Cache {
            w,
            w_id: id,
            d_id: id,
        }
    }
}

/// Every pair of bodies of a scene of `nq` quads and `nb` balls, in the
/// simulator's order: quad–ball pairs, then ball–ball, quad–quad,
/// quad–ground, ball–ground.
pub(super) fn all_pairs(nq: usize, nb: usize) -> Vec<Pair> {
    let mut pairs = Vec::new();
    for quad in 0..nq {
        for ball in 0..nb {
            pairs.push(Pair::QuadBall { quad, ball });
        }
    }
    for a in 0..nb {
        for b in a + 1..nb {
            pairs.push(Pair::BallBall { a, b });
        }
    }
    for a in 0..nq {
        for b in a + 1..nq {
            pairs.push(Pair::QuadQuad { a, b });
        }
    }
    pairs.extend((0..nq).map(|quad| Pair::QuadGround { quad }));
    pairs.extend((0..nb).map(|ball| Pair::BallGround { ball }));
    pairs
}

/// Per body (the `nq` quads, then the `nb` balls), the indices in `pairs`
/// of the pairs it is in.
pub(super) fn pairs_of_bodies(nq: usize, nb: usize, pairs: &[Pair]) -> Vec<Vec<usize>> {
    let mut pairs_of = vec![Vec::new(); nq + nb];
    let body_index = |b: Body| match b {
        Body::Quad(i) => i,
        Body::Ball(j) => nq + j,
    };
    for (k, pair) in pairs.iter().enumerate() {
        let (a, b) = bodies(*pair);
        for body in [a, b].into_iter().flatten() {
            pairs_of[body_index(body)].push(k);
        }
    }
    pairs_of
}

/// The bodies of a pair (the ground is none).
pub(super) fn bodies(pair: Pair) -> (Option<Body>, Option<Body>) {
    match pair {
        Pair::QuadBall { quad, ball } => (Some(Body::Quad(quad)), Some(Body::Ball(ball))),
        Pair::BallBall { a, b } => (Some(Body::Ball(a)), Some(Body::Ball(b))),
        Pair::QuadQuad { a, b } => (Some(Body::Quad(a)), Some(Body::Quad(b))),
        Pair::QuadGround { quad } => (Some(Body::Quad(quad)), None),
        Pair::BallGround { ball } => (Some(Body::Ball(ball)), None),
    }
}

/// The quad–ball witness of quad `quad` at `xq` (body axes `axes`) and
/// ball `ball` at `xb`.
#[inline(always)]
pub(super) fn quad_ball_witness(
    model: &Model,
    (quad, xq, axes): (usize, &QuadState, &Axes),
    (ball, xb): (usize, &BallState),
) -> WitnessValue {
    let c = geometry::quad_ball_with_axes(&model.quads[quad], xq, axes, &model.balls[ball], xb);
    WitnessValue {
        distance: c.distance,
        rate: geometry::quad_ball_normal_velocity(xq, xb, &c),
    }
}

/// A witness function's value, rate (`ḋ`, the normal relative velocity)
/// and contact, for one pair at a state whose quads have body axes `axes`
/// and bounding radii `radius`.
#[inline(always)]
pub(super) fn witness(
    model: &Model,
    state: &SceneState,
    axes: &[Axes],
    radius: &[f64],
    pair: Pair,
) -> WitnessValue {
    match pair {
        Pair::QuadBall { quad, ball } => quad_ball_witness(
            model,
            (quad, &state.quads[quad], &axes[quad]),
            (ball, &state.balls[ball]),
        ),
        Pair::BallBall { a, b } => {
            let (xa, xb) = (&state.balls[a], &state.balls[b]);
            let c = geometry::ball_ball(&model.balls[a], xa, &model.balls[b], xb);
            WitnessValue {
                distance: c.distance,
                rate: geometry::ball_ball_normal_velocity(xa, xb, &c),
            }
        }
        Pair::QuadQuad { a, b } => {
            let (pa, pb) = (&model.quads[a], &model.quads[b]);
            let (xa, xb) = (&state.quads[a], &state.quads[b]);
            // Broad phase: bounding circles.
            let (ra, rb) = (radius[a], radius[b]);
            let dx = xb[0] - xa[0];
            let dy = xb[1] - xa[1];
            let centre = (dx * dx + dy * dy).sqrt();
            if centre > ra + rb {
                let rate = (dx * (xb[3] - xa[3]) + dy * (xb[4] - xa[4])) / centre
                    - xa[5].abs() * ra
                    - xb[5].abs() * rb;
                return WitnessValue {
                    distance: centre - ra - rb,
                    rate,
                };
            }
            let c = geometry::quad_quad_with_axes(pa, xa, &axes[a], pb, xb, &axes[b]);
            WitnessValue {
                distance: c.distance,
                rate: geometry::quad_quad_normal_velocity(xa, xb, &c),
            }
        }
        Pair::QuadGround { quad } => {
            let (d, rate) = geometry::quad_ground_with_axes(
                &model.world,
                &model.quads[quad],
                &state.quads[quad],
                &axes[quad],
            );
            WitnessValue { distance: d, rate }
        }
        Pair::BallGround { ball } => {
            let x = &state.balls[ball];
            WitnessValue {
                distance: geometry::ball_ground(&model.world, &model.balls[ball], x),
                rate: ball_derivative(&model.world, x)[1],
            }
        }
    }
}
