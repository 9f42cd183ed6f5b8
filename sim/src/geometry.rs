//! Signed distances (witness functions), positive when apart (physics.md).
//!
//! Every function returns a [`Contact`]: the signed distance, the unit
//! normal pointing from the first body into the second, and the contact
//! point on the first body's boundary. Distances are exact: disc–rectangle
//! through the rectangle's signed distance field, rectangle–rectangle
//! through vertex–edge distances when apart and the separating-axis
//! penetration depth when overlapping.

use crate::model::{BallParams, Model, QuadParams, World};
use crate::state::{BallState, QuadState, SceneState};
use nalgebra::{SVector, Vector2};
use num_dual::DualNum;

/// Result of a signed-distance query.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Contact {
    /// Signed distance, m (negative when overlapping).
    pub distance: f64,
    /// Unit normal from the first body into the second.
    pub normal: Vector2<f64>,
    /// Contact point on the first body's boundary (world frame).
    pub point: Vector2<f64>,
}

/// 2-D scalar cross product `a × b`.
#[inline]
pub fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a[0] * b[1] - a[1] * b[0]
}

/// Body axes `(e_x, n)` of a quad at pitch `θ`.
#[inline]
pub fn quad_axes(theta: f64) -> (Vector2<f64>, Vector2<f64>) {
    let (s, c) = theta.sin_cos();
    (Vector2::new(c, s), Vector2::new(-s, c))
}

/// Body axes `(e_x, n)` of a quad, as returned by [`quad_axes`]: callers
/// that query one state many times compute them once and pass them to the
/// `*_with_axes` functions below.
pub type Axes = (Vector2<f64>, Vector2<f64>);

/// The four corners of a quad's contact rectangle, counter-clockwise.
pub fn quad_corners(p: &QuadParams, x: &QuadState) -> [Vector2<f64>; 4] {
    quad_corners_with_axes(p, x, &quad_axes(x[2]))
}

/// [`quad_corners`] with the body axes of `x[2]` precomputed.
#[inline]
pub fn quad_corners_with_axes(p: &QuadParams, x: &QuadState, axes: &Axes) -> [Vector2<f64>; 4] {
    let (ex, n) = *axes;
    let c = Vector2::new(x[0], x[1]);
    let a = ex * p.half_width;
    let b = n * p.half_height;
    [c - a - b, c + a - b, c + a + b, c - a + b]
}

/// The four corners of a quad's rectangle at centre `(x, y)` and pitch
/// `θ`, in the order of [`quad_corners`] (counter-clockwise from the
/// body-frame `(−w, −h)`), generic over dual numbers: the trajectory
/// optimizer's clearance rows differentiate it. Each corner is `[x, y]`.
pub fn quad_corners_generic<T: DualNum<Primitive = f64> + Copy>(
    p: &QuadParams,
    x: T,
    y: T,
    theta: T,
) -> [[T; 2]; 4] {
    let (s, c) = theta.sin_cos();
    // e_x w and n h.
    let (ax, ay) = (c * p.half_width, s * p.half_width);
    let (bx, by) = (-s * p.half_height, c * p.half_height);
    [
        [x - ax - bx, y - ay - by],
        [x + ax - bx, y + ay - by],
        [x + ax + bx, y + ay + by],
        [x - ax + bx, y - ay + by],
    ]
}

/// A ball against a quad's top face, from [`quad_ball_face_generic`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaceContact<T> {
    /// The ball centre's offset along the face, `s = (p_b − p_q)·e_x`, m
    /// (the contact point is `p_q + s e_x + h n`).
    pub offset: T,
    /// The normal gap `(p_b − p_q)·n − (h + R)`, m (0 when touching).
    pub gap: T,
    /// The relative normal velocity at that contact point, physics.md's
    /// `v_n = (v_b − v_q − θ̇ (ẑ × ρ))·n` with `ρ = s e_x + h n`, which is
    /// `(v_b − v_q)·n − θ̇ s`, m/s (negative when approaching).
    pub normal_velocity: T,
}

/// The top-face contact of ball `xb` on quad `xq`, generic over dual
/// numbers: the trajectory optimizer's impact guards. For a ball touching
/// the face inside its ends it is what [`quad_ball`] and
/// [`quad_ball_normal_velocity`] give (normal `n`, point `p_q + s e_x + h n`),
/// and the contact point of [`crate::reset::quad_ball_face_reset_generic`].
pub fn quad_ball_face_generic<T: DualNum<Primitive = f64> + Copy>(
    q: &QuadParams,
    b: &BallParams,
    xq: &SVector<T, 6>,
    xb: &SVector<T, 4>,
) -> FaceContact<T> {
    let (sin, cos) = xq[2].sin_cos();
    let dx = xb[0] - xq[0];
    let dy = xb[1] - xq[1];
    let s = dx * cos + dy * sin;
    FaceContact {
        offset: s,
        gap: dy * cos - dx * sin - (q.half_height + b.radius),
        normal_velocity: (xb[3] - xq[4]) * cos - (xb[2] - xq[3]) * sin - xq[5] * s,
    }
}

/// Height of one of a quad's lower corners and its derivatives, from
/// [`quad_lower_corners`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CornerHeight {
    /// The corner's `y`.
    pub height: f64,
    /// `∂y/∂θ` (`∂y/∂y_q` is 1).
    pub d_theta: f64,
    /// `∂²y/∂θ²` (the only second derivative that is not zero).
    pub dd_theta: f64,
}

/// The heights of a quad's two lower corners, body-frame `(−w, −h)` and
/// `(+w, −h)` (corners 0 and 1 of [`quad_corners`]), at height `y` and
/// pitch `θ`: `y ∓ w sin θ − h cos θ`, with their derivatives. The
/// trajectory optimizer keeps both above the ground.
pub fn quad_lower_corners(p: &QuadParams, y: f64, theta: f64) -> [CornerHeight; 2] {
    let (s, c) = theta.sin_cos();
    let (w, h) = (p.half_width, p.half_height);
    [
        CornerHeight {
            height: y - w * s - h * c,
            d_theta: -w * c + h * s,
            dd_theta: w * s + h * c,
        },
        CornerHeight {
            height: y + w * s - h * c,
            d_theta: w * c + h * s,
            dd_theta: -w * s + h * c,
        },
    ]
}

/// The centre height at which a quad at pitch `θ` has its lowest corner
/// at `corner_y`: `corner_y + h cos θ + w |sin θ|` (for `|θ| ≤ π/2`), the
/// inverse of the lowest of [`quad_lower_corners`]. The sequencer's floor
/// for a quad's centre at its tilt bound.
pub fn quad_height_above_lowest_corner(p: &QuadParams, corner_y: f64, theta: f64) -> f64 {
    corner_y + p.half_height * theta.cos() + p.half_width * theta.sin().abs()
}

/// The distance `h + R` from a quad's centre to the centre of a ball
/// resting on its untilted top face.
#[inline]
pub fn contact_gap(quad: &QuadParams, ball: &BallParams) -> f64 {
    quad.half_height + ball.radius
}

/// The height of a ball's centre resting on the top face of an untilted
/// quad whose centre is at height `quad_y`: `quad_y + h + R`.
#[inline]
pub fn contact_height(quad: &QuadParams, quad_y: f64, ball: &BallParams) -> f64 {
    quad_y + quad.half_height + ball.radius
}

/// Exact signed distance between a quad's rectangle (first body) and a ball's
/// disc (second body).
pub fn quad_ball(q: &QuadParams, xq: &QuadState, b: &BallParams, xb: &BallState) -> Contact {
    quad_ball_with_axes(q, xq, &quad_axes(xq[2]), b, xb)
}

/// [`quad_ball`] with the quad's body axes (of `xq[2]`) precomputed.
#[inline]
pub fn quad_ball_with_axes(
    q: &QuadParams,
    xq: &QuadState,
    axes: &Axes,
    b: &BallParams,
    xb: &BallState,
) -> Contact {
    let (ex, n) = *axes;
    let d = Vector2::new(xb[0] - xq[0], xb[1] - xq[1]);
    // Ball centre in the body frame.
    let lx = d.dot(&ex);
    let ly = d.dot(&n);
    let qx = lx.abs() - q.half_width;
    let qy = ly.abs() - q.half_height;
    let (sx, sy) = (sign(lx), sign(ly));
    let (sdf, nl) = if qx > 0.0 && qy > 0.0 {
        // Corner region. `qx`, `qy` are differences of body-scale lengths,
        // so their squares neither overflow nor underflow: no `hypot`.
        let len = (qx * qx + qy * qy).sqrt();
        (len, Vector2::new(sx * qx / len, sy * qy / len))
    } else if qx > 0.0 {
        // Side face (exactly what the corner formula gives with `qy` clamped to 0).
        (qx, Vector2::new(sx, 0.0))
    } else if qy > 0.0 {
        (qy, Vector2::new(0.0, sy))
    } else if qx > qy {
        (qx, Vector2::new(sx, 0.0))
    } else {
        (qy, Vector2::new(0.0, sy))
    };
    let normal = ex * nl[0] + n * nl[1];
    let centre = Vector2::new(xb[0], xb[1]);
    Contact {
        distance: sdf - b.radius,
        normal,
        point: centre - normal * sdf,
    }
}

/// The ball's offset along a quad's top face: the body-frame x of the
/// ball's centre, `(p_b − p_q)·e_x`, m (0 over the centre).
pub fn face_offset(xq: &QuadState, xb: &BallState) -> f64 {
    let (ex, _) = quad_axes(xq[2]);
    (xb[0] - xq[0]) * ex[0] + (xb[1] - xq[1]) * ex[1]
}

/// The distance of [`quad_ball_with_axes`] alone (the same value, without
/// the normal and the contact point).
#[inline]
pub fn quad_ball_distance_with_axes(
    q: &QuadParams,
    xq: &QuadState,
    axes: &Axes,
    b: &BallParams,
    xb: &BallState,
) -> f64 {
    let (ex, n) = *axes;
    let d = Vector2::new(xb[0] - xq[0], xb[1] - xq[1]);
    let qx = d.dot(&ex).abs() - q.half_width;
    let qy = d.dot(&n).abs() - q.half_height;
    let sdf = if qx > 0.0 && qy > 0.0 {
        (qx * qx + qy * qy).sqrt()
    } else if qx > 0.0 {
        qx
    } else if qy > 0.0 {
        qy
    } else if qx > qy {
        qx
    } else {
        qy
    };
    sdf - b.radius
}

#[inline]
fn sign(v: f64) -> f64 {
    if v < 0.0 {
        -1.0
    } else {
        1.0
    }
}

/// Signed distance between two balls' discs: `|p1 − p2| − (R1 + R2)`.
pub fn ball_ball(b1: &BallParams, x1: &BallState, b2: &BallParams, x2: &BallState) -> Contact {
    let d = Vector2::new(x2[0] - x1[0], x2[1] - x1[1]);
    let len = d.norm();
    let normal = if len > 0.0 {
        d / len
    } else {
        Vector2::new(0.0, 1.0)
    };
    Contact {
        distance: len - (b1.radius + b2.radius),
        normal,
        point: Vector2::new(x1[0], x1[1]) + normal * b1.radius,
    }
}

/// Signed distance between two quads' rectangles.
pub fn quad_quad(p1: &QuadParams, x1: &QuadState, p2: &QuadParams, x2: &QuadState) -> Contact {
    quad_quad_with_axes(p1, x1, &quad_axes(x1[2]), p2, x2, &quad_axes(x2[2]))
}

/// [`quad_quad`] with both quads' body axes precomputed.
pub fn quad_quad_with_axes(
    p1: &QuadParams,
    x1: &QuadState,
    axes1: &Axes,
    p2: &QuadParams,
    x2: &QuadState,
    axes2: &Axes,
) -> Contact {
    let c1 = quad_corners_with_axes(p1, x1, axes1);
    let c2 = quad_corners_with_axes(p2, x2, axes2);
    // Separating-axis test over the four face normals.
    let mut best_pen = f64::INFINITY;
    let mut best_axis = Vector2::zeros();
    let mut separated = false;
    for (ex, n) in [*axes1, *axes2] {
        for axis in [ex, n] {
            let (min1, max1) = project(&c1, &axis);
            let (min2, max2) = project(&c2, &axis);
            let overlap = max1.min(max2) - min1.max(min2);
            if overlap <= 0.0 {
                separated = true;
            }
            if overlap < best_pen {
                best_pen = overlap;
                // Orient from body 1 towards body 2.
                let centre_gap = (Vector2::new(x2[0] - x1[0], x2[1] - x1[1])).dot(&axis);
                best_axis = if centre_gap >= 0.0 { axis } else { -axis };
            }
        }
    }
    if !separated {
        // Penetration depth along the best axis; the contact point is the
        // deepest corner of body 2 along −axis, moved back to body 1's face.
        let deepest = c2
            .iter()
            .min_by(|a, b| a.dot(&best_axis).total_cmp(&b.dot(&best_axis)))
            .copied()
            .unwrap_or_else(|| Vector2::new(x2[0], x2[1]));
        return Contact {
            distance: -best_pen,
            normal: best_axis,
            point: deepest,
        };
    }
    // Apart: the minimum over vertex–edge distances.
    let mut best = Contact {
        distance: f64::INFINITY,
        normal: Vector2::new(0.0, 1.0),
        point: Vector2::zeros(),
    };
    for (verts, edges, flip) in [(&c2, &c1, false), (&c1, &c2, true)] {
        for v in verts.iter() {
            for i in 0..4 {
                let a = edges[i];
                let b = edges[(i + 1) % 4];
                let (dist, foot) = point_segment(v, &a, &b);
                if dist < best.distance {
                    // A vertex exactly on the edge: the edge's outward
                    // normal (corners are counter-clockwise).
                    let dir = if dist > 0.0 {
                        (v - foot) / dist
                    } else {
                        let ab = b - a;
                        Vector2::new(ab[1], -ab[0]) / ab.norm()
                    };
                    // Normal from body 1 into body 2, point on body 1.
                    best = if flip {
                        Contact {
                            distance: dist,
                            normal: -dir,
                            point: *v,
                        }
                    } else {
                        Contact {
                            distance: dist,
                            normal: dir,
                            point: foot,
                        }
                    };
                }
            }
        }
    }
    if best.distance <= 0.0 {
        // Touching exactly (e.g. corner on corner): the separating axis is
        // the contact normal, so the approach test sees the bodies' motion.
        best.normal = best_axis;
    }
    best
}

fn project(corners: &[Vector2<f64>; 4], axis: &Vector2<f64>) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for c in corners {
        let v = c.dot(axis);
        lo = lo.min(v);
        hi = hi.max(v);
    }
    (lo, hi)
}

fn point_segment(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> (f64, Vector2<f64>) {
    let ab = b - a;
    let t = ((p - a).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
    let foot = a + ab * t;
    ((p - foot).norm(), foot)
}

/// Ground witness of a ball: `y − R − ground`.
#[inline]
pub fn ball_ground(world: &World, b: &BallParams, x: &BallState) -> f64 {
    x[1] - b.radius - world.ground
}

/// Ground witness of a quad: its lowest corner's height above the ground,
/// `y − w |sin θ| − h |cos θ| − ground`, with the velocity of that corner.
pub fn quad_ground(world: &World, p: &QuadParams, x: &QuadState) -> (f64, f64) {
    quad_ground_with_axes(world, p, x, &quad_axes(x[2]))
}

/// [`quad_ground`] with the quad's body axes precomputed.
#[inline]
pub fn quad_ground_with_axes(
    world: &World,
    p: &QuadParams,
    x: &QuadState,
    axes: &Axes,
) -> (f64, f64) {
    let corners = quad_corners_with_axes(p, x, axes);
    let mut low = corners[0];
    for c in corners.iter().skip(1) {
        if c[1] < low[1] {
            low = *c;
        }
    }
    // Velocity of a body point: v + θ̇ ẑ × (p − c).
    let rx = low[0] - x[0];
    (low[1] - world.ground, x[4] + x[5] * rx)
}

/// Relative normal velocity at a quad–ball contact,
/// `v_n = (v_b − v_q − θ̇ (ẑ × ρ)) · n_c`, negative when approaching.
pub fn quad_ball_normal_velocity(xq: &QuadState, xb: &BallState, c: &Contact) -> f64 {
    let rho = c.point - Vector2::new(xq[0], xq[1]);
    let vq = Vector2::new(xq[3] - xq[5] * rho[1], xq[4] + xq[5] * rho[0]);
    (Vector2::new(xb[2], xb[3]) - vq).dot(&c.normal)
}

/// Relative normal velocity of two balls along `c.normal`, negative when approaching.
pub fn ball_ball_normal_velocity(x1: &BallState, x2: &BallState, c: &Contact) -> f64 {
    Vector2::new(x2[2] - x1[2], x2[3] - x1[3]).dot(&c.normal)
}

/// Relative normal velocity of two quads at a contact, negative when approaching.
pub fn quad_quad_normal_velocity(x1: &QuadState, x2: &QuadState, c: &Contact) -> f64 {
    let point_velocity = |x: &QuadState| {
        let r = c.point - Vector2::new(x[0], x[1]);
        Vector2::new(x[3] - x[5] * r[1], x[4] + x[5] * r[0])
    };
    (point_velocity(x2) - point_velocity(x1)).dot(&c.normal)
}

/// A pair of bodies, or a body and the ground: what an overlap, a
/// simulator's witness or an event concerns, and what the NLP's clearance
/// rows keep apart (there only the body–body pairs: the ground is kept by
/// bounds). The one pair type of the workspace.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pair {
    /// Quad `quad` and ball `ball`.
    QuadBall {
        /// Quad index.
        quad: usize,
        /// Ball index.
        ball: usize,
    },
    /// Balls `a < b`.
    BallBall {
        /// First ball.
        a: usize,
        /// Second ball.
        b: usize,
    },
    /// Quads `a < b`.
    QuadQuad {
        /// First quad.
        a: usize,
        /// Second quad.
        b: usize,
    },
    /// Quad and the ground.
    QuadGround {
        /// Quad index.
        quad: usize,
    },
    /// Ball and the ground.
    BallGround {
        /// Ball index.
        ball: usize,
    },
}

impl Pair {
    /// The bodies in words, e.g. "ball 0 and quad 1", "quad 2 and the ground".
    pub fn describe(&self) -> String {
        match *self {
            Pair::QuadBall { quad, ball } => format!("ball {ball} and quad {quad}"),
            Pair::BallBall { a, b } => format!("balls {a} and {b}"),
            Pair::QuadQuad { a, b } => format!("quads {a} and {b}"),
            Pair::QuadGround { quad } => format!("quad {quad} and the ground"),
            Pair::BallGround { ball } => format!("ball {ball} and the ground"),
        }
    }

    /// Whether the pair is a body and the ground.
    pub fn is_ground(&self) -> bool {
        matches!(self, Pair::QuadGround { .. } | Pair::BallGround { .. })
    }
}

/// A pair of bodies that touch or overlap, with their signed distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Overlap {
    /// The pair.
    pub pair: Pair,
    /// Signed distance (≤ 0), m.
    pub distance: f64,
}

/// Every pair of bodies (and body–ground) whose signed distance is ≤ 0.
///
/// Used to validate start states: a valid start has none.
pub fn overlaps(model: &Model, state: &SceneState) -> Vec<Overlap> {
    let mut out = Vec::new();
    let mut push = |pair, distance: f64| {
        if distance <= 0.0 {
            out.push(Overlap { pair, distance });
        }
    };
    for (i, (qp, xq)) in model.quads.iter().zip(&state.quads).enumerate() {
        push(
            Pair::QuadGround { quad: i },
            quad_ground(&model.world, qp, xq).0,
        );
        for (j, (bp, xb)) in model.balls.iter().zip(&state.balls).enumerate() {
            push(
                Pair::QuadBall { quad: i, ball: j },
                quad_ball(qp, xq, bp, xb).distance,
            );
        }
        for (k, (qp2, xq2)) in model.quads.iter().zip(&state.quads).enumerate().skip(i + 1) {
            push(
                Pair::QuadQuad { a: i, b: k },
                quad_quad(qp, xq, qp2, xq2).distance,
            );
        }
    }
    for (j, (bp, xb)) in model.balls.iter().zip(&state.balls).enumerate() {
        push(
            Pair::BallGround { ball: j },
            ball_ground(&model.world, bp, xb),
        );
        for (k, (bp2, xb2)) in model.balls.iter().zip(&state.balls).enumerate().skip(j + 1) {
            push(
                Pair::BallBall { a: j, b: k },
                ball_ball(bp, xb, bp2, xb2).distance,
            );
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector4, Vector6};

    /// At the height `quad_height_above_lowest_corner` gives, the lowest
    /// corner of `quad_corners` is at the asked height, for either sign of
    /// the pitch; and a ball at `contact_height` touches the untilted top face.
    #[test]
    fn lowest_corner_height_and_contact_height() {
        let p = QuadParams::default();
        for theta in [-0.6, -0.1, 0.0, 0.3, 0.6] {
            let y = quad_height_above_lowest_corner(&p, 0.25, theta);
            let x = Vector6::new(0.4, y, theta, 0.0, 0.0, 0.0);
            let low = quad_corners(&p, &x)
                .iter()
                .map(|c| c[1])
                .fold(f64::INFINITY, f64::min);
            assert!((low - 0.25).abs() < 1e-12, "θ = {theta}: {low}");
        }
        let b = BallParams::default();
        let yq = 0.7;
        let yb = contact_height(&p, yq, &b);
        assert!((yb - yq - contact_gap(&p, &b)).abs() < 1e-12);
        let c = quad_ball(
            &p,
            &Vector6::new(0.0, yq, 0.0, 0.0, 0.0, 0.0),
            &b,
            &Vector4::new(0.0, yb, 0.0, 0.0),
        );
        assert!(c.distance.abs() < 1e-12, "{}", c.distance);
    }

    /// The lower corners are corners 0 and 1 of `quad_corners`, and their
    /// θ-derivatives match central differences.
    #[test]
    fn lower_corners_and_their_derivatives() {
        let q = QuadParams::default();
        for theta in [-2.0, -0.4, 0.0, 0.3, 1.2] {
            let (y, eps) = (0.7, 1e-5);
            let corners = quad_corners(&q, &Vector6::new(0.1, y, theta, 0.0, 0.0, 0.0));
            let low = quad_lower_corners(&q, y, theta);
            let (plus, minus) = (
                quad_lower_corners(&q, y, theta + eps),
                quad_lower_corners(&q, y, theta - eps),
            );
            for c in 0..2 {
                assert!((low[c].height - corners[c][1]).abs() < 1e-15);
                let d = (plus[c].height - minus[c].height) / (2.0 * eps);
                assert!(
                    (low[c].d_theta - d).abs() < 1e-9,
                    "{d} vs {}",
                    low[c].d_theta
                );
                let dd = (plus[c].d_theta - minus[c].d_theta) / (2.0 * eps);
                assert!(
                    (low[c].dd_theta - dd).abs() < 1e-9,
                    "{dd} vs {}",
                    low[c].dd_theta
                );
            }
        }
    }

    /// The generic corners are [`quad_corners`]' to rounding, and the
    /// generic face contact is what [`quad_ball`] and
    /// [`quad_ball_normal_velocity`] give for a ball on the top face.
    #[test]
    fn generic_corners_and_face_contact_match_the_exact_geometry() {
        let q = QuadParams::default();
        let b = BallParams::default();
        for (theta, s, gap) in [(0.0, 0.0, 0.0), (0.4, 0.17, 0.0), (-0.55, -0.2, 0.03)] {
            let xq = Vector6::new(0.3, 0.8, theta, 0.4, -0.2, 1.3);
            let corners = quad_corners(&q, &xq);
            let generic = quad_corners_generic(&q, xq[0], xq[1], xq[2]);
            for (c, g) in corners.iter().zip(&generic) {
                assert!((c[0] - g[0]).abs() < 1e-15 && (c[1] - g[1]).abs() < 1e-15);
            }
            let (ex, n) = quad_axes(theta);
            let p = Vector2::new(xq[0], xq[1]) + ex * s + n * (q.half_height + b.radius + gap);
            let xb = Vector4::new(p[0], p[1], -0.3, -2.0);
            let face = quad_ball_face_generic(&q, &b, &xq, &xb);
            let exact = quad_ball(&q, &xq, &b, &xb);
            assert!((face.offset - s).abs() < 1e-14);
            assert!((face.gap - exact.distance).abs() < 1e-14);
            assert!((exact.normal - n).norm() < 1e-15);
            let vn = quad_ball_normal_velocity(&xq, &xb, &exact);
            assert!((face.normal_velocity - vn).abs() < 1e-13, "{vn}");
        }
    }

    #[test]
    fn ball_above_level_quad() {
        let q = QuadParams::default();
        let b = BallParams::default();
        let c = quad_ball(
            &q,
            &Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0),
            &b,
            &Vector4::new(0.1, 1.5, 0.0, 0.0),
        );
        assert!((c.distance - (0.5 - 0.025 - 0.05)).abs() < 1e-15);
        assert!((c.normal - Vector2::new(0.0, 1.0)).norm() < 1e-15);
        assert!((c.point - Vector2::new(0.1, 1.025)).norm() < 1e-15);
    }

    #[test]
    fn ball_beyond_corner_of_tilted_quad() {
        let q = QuadParams::default();
        let b = BallParams::default();
        let theta: f64 = 0.3;
        let xq = Vector6::new(0.2, 1.0, theta, 0.0, 0.0, 0.0);
        let (ex, n) = quad_axes(theta);
        let corner = Vector2::new(0.2, 1.0) + ex * q.half_width + n * q.half_height;
        let dir = (ex + n).normalize();
        let centre = corner + dir * 0.3;
        let c = quad_ball(&q, &xq, &b, &Vector4::new(centre[0], centre[1], 0.0, 0.0));
        assert!((c.distance - 0.25).abs() < 1e-14);
        assert!((c.point - corner).norm() < 1e-14);
        assert!((c.normal - dir).norm() < 1e-14);
    }

    #[test]
    fn ball_inside_quad_is_negative() {
        let q = QuadParams::default();
        let b = BallParams::default();
        let c = quad_ball(
            &q,
            &Vector6::zeros(),
            &b,
            &Vector4::new(0.1, 0.01, 0.0, 0.0),
        );
        assert!((c.distance - (-0.015 - 0.05)).abs() < 1e-15);
    }

    #[test]
    fn quads_side_by_side_and_overlapping() {
        let q = QuadParams::default();
        let x1 = Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let x2 = Vector6::new(0.7, 1.0, 0.0, 0.0, 0.0, 0.0);
        let c = quad_quad(&q, &x1, &q, &x2);
        assert!((c.distance - 0.2).abs() < 1e-14);
        assert!((c.normal - Vector2::new(1.0, 0.0)).norm() < 1e-12);
        let x3 = Vector6::new(0.45, 1.01, 0.0, 0.0, 0.0, 0.0);
        let c = quad_quad(&q, &x1, &q, &x3);
        assert!((c.distance + 0.04).abs() < 1e-14, "{}", c.distance);
        // Tilted corner above a level quad.
        let x4 = Vector6::new(0.0, 1.3, std::f64::consts::FRAC_PI_4, 0.0, 0.0, 0.0);
        let c = quad_quad(&q, &x1, &q, &x4);
        let low = 1.3 - (0.25f64 + 0.025) * std::f64::consts::FRAC_1_SQRT_2;
        assert!((c.distance - (low - 1.025)).abs() < 1e-12, "{}", c.distance);
    }

    #[test]
    fn ground_witnesses() {
        let w = World::default();
        let q = QuadParams::default();
        let (d, _) = quad_ground(&w, &q, &Vector6::new(0.0, 0.4, 0.5, 0.0, 0.0, 0.0));
        let expect = 0.4 - 0.25 * 0.5f64.sin() - 0.025 * 0.5f64.cos();
        assert!((d - expect).abs() < 1e-15);
        assert!(
            (ball_ground(
                &w,
                &BallParams::default(),
                &Vector4::new(0.0, 0.3, 0.0, 0.0)
            ) - 0.25)
                .abs()
                < 1e-15
        );
    }
}
