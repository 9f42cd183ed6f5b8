//! Frictionless impact resets with restitution (physics.md, "Impact resets").
//!
//! With `n_c` the unit contact normal from the first body into the second
//! and `p_c` the contact point, a quad–ball impact applies the impulse
//!
//! ```text
//! ρ = p_c − p_q,   k = ρ × n_c,   v_n = (v_b − v_q − θ̇ (ẑ × ρ)) · n_c
//! J = −(1 + e) v_n / (1/m_b + 1/m_q + k²/I_q)
//! v_b ← v_b + (J/m_b) n_c,   v_q ← v_q − (J/m_q) n_c,   θ̇ ← θ̇ − (J/I_q) k
//! ```
//!
//! and a ball–ball impact `J = −(1 + e) ((v2 − v1)·n_c) / (1/m1 + 1/m2)`,
//! `v2 ← v2 + (J/m2) n_c`, `v1 ← v1 − (J/m1) n_c`. Positions are unchanged.
//! For a central impact on the top face (`k = 0`) the quad–ball reset is the
//! seed paper's eq. (9); for equal balls with `e = 1` the ball–ball reset is
//! its eq. (7) (normal components exchanged).
//!
//! The restitution of a quad–ball impact is the ball's; of a ball–ball
//! impact, the geometric mean `√(e1 e2)` (which is `e` for equal balls).
//!
//! The maps are generic over [`num_dual::DualNum`]; the trajectory optimizer
//! differentiates the same code that the simulator runs
//! ([`quad_ball_face_reset_jacobian`], [`quad_ball_face_reset_hessian`]).

use crate::model::{BallParams, QuadParams};
use crate::state::{BallState, QuadState};
use nalgebra::{SMatrix, SVector, Vector2};
use num_dual::{hessian, jacobian, Dual2SVec64, DualNum, DualSVec64};

/// Joint quad–ball state `[x_q (6), x_b (4)]` used by the differentiated resets.
pub type QuadBallVector = SVector<f64, 10>;
/// Jacobian of a quad–ball reset with respect to the joint pre-impact state.
pub type QuadBallJacobian = SMatrix<f64, 10, 10>;

/// Quad–ball impulse at a given contact (normal from quad into ball, point
/// on the quad), generic over dual numbers. Returns the post-impact states.
pub fn quad_ball_impulse_generic<T: DualNum<Primitive = f64> + Copy>(
    q: &QuadParams,
    b: &BallParams,
    xq: &SVector<T, 6>,
    xb: &SVector<T, 4>,
    normal: [T; 2],
    point: [T; 2],
) -> (SVector<T, 6>, SVector<T, 4>) {
    let [nx, ny] = normal;
    let rx = point[0] - xq[0];
    let ry = point[1] - xq[1];
    let k = rx * ny - ry * nx;
    // Velocity of the quad's material point at the contact.
    let vqx = xq[3] - xq[5] * ry;
    let vqy = xq[4] + xq[5] * rx;
    let vn = (xb[2] - vqx) * nx + (xb[3] - vqy) * ny;
    let denom = k * k / q.inertia + (1.0 / b.mass + 1.0 / q.mass);
    let j = -vn * (1.0 + b.restitution) / denom;
    let mut q_post = *xq;
    let mut b_post = *xb;
    b_post[2] += j * nx / b.mass;
    b_post[3] += j * ny / b.mass;
    q_post[3] -= j * nx / q.mass;
    q_post[4] -= j * ny / q.mass;
    q_post[5] -= j * k / q.inertia;
    (q_post, b_post)
}

/// Quad–ball reset at a contact on the quad's top face, generic over dual
/// numbers: `n_c = n(θ)`, `p_c = p_q + s e_x + h n` with
/// `s = (p_b − p_q)·e_x` the ball's tangential offset. For the central
/// contact of the seed paper's guard (`s = 0`) the arm `ρ` is along `n` and
/// `k = 0`. The trajectory optimizer uses this map at impact knots.
pub fn quad_ball_face_reset_generic<T: DualNum<Primitive = f64> + Copy>(
    q: &QuadParams,
    b: &BallParams,
    xq: &SVector<T, 6>,
    xb: &SVector<T, 4>,
) -> (SVector<T, 6>, SVector<T, 4>) {
    let (sin, cos) = xq[2].sin_cos();
    let (ex, ey) = (cos, sin);
    let (nx, ny) = (-sin, cos);
    let s = crate::geometry::quad_ball_face_generic(q, b, xq, xb).offset;
    let px = xq[0] + s * ex + nx * q.half_height;
    let py = xq[1] + s * ey + ny * q.half_height;
    quad_ball_impulse_generic(q, b, xq, xb, [nx, ny], [px, py])
}

/// Quad–ball reset at a given contact (the simulator's use).
pub fn quad_ball_reset(
    q: &QuadParams,
    b: &BallParams,
    xq: &QuadState,
    xb: &BallState,
    normal: &Vector2<f64>,
    point: &Vector2<f64>,
) -> (QuadState, BallState) {
    quad_ball_impulse_generic(q, b, xq, xb, [normal[0], normal[1]], [point[0], point[1]])
}

/// Top-face quad–ball reset ([`quad_ball_face_reset_generic`]) on `f64`.
pub fn quad_ball_face_reset(
    q: &QuadParams,
    b: &BallParams,
    xq: &QuadState,
    xb: &BallState,
) -> (QuadState, BallState) {
    quad_ball_face_reset_generic(q, b, xq, xb)
}

fn split10<T: nalgebra::Scalar + Copy>(z: &SVector<T, 10>) -> (SVector<T, 6>, SVector<T, 4>) {
    (
        z.fixed_rows::<6>(0).into_owned(),
        z.fixed_rows::<4>(6).into_owned(),
    )
}

fn join10<T: nalgebra::Scalar + Copy + num_dual::DualNum<Primitive = f64>>(
    a: &SVector<T, 6>,
    b: &SVector<T, 4>,
) -> SVector<T, 10> {
    SVector::<T, 10>::from_iterator(a.iter().chain(b.iter()).copied())
}

/// Joins a quad and a ball state into the 10-vector `[x_q, x_b]`.
pub fn join_quad_ball(xq: &QuadState, xb: &BallState) -> QuadBallVector {
    QuadBallVector::from_iterator(xq.iter().chain(xb.iter()).copied())
}

/// The top-face reset and its exact Jacobian `∂(x_q⁺, x_b⁺)/∂(x_q⁻, x_b⁻)`
/// (10×10), by forward-mode dual numbers on the same code.
pub fn quad_ball_face_reset_jacobian(
    q: &QuadParams,
    b: &BallParams,
    xq: &QuadState,
    xb: &BallState,
) -> (QuadBallVector, QuadBallJacobian) {
    let z = join_quad_ball(xq, xb);
    jacobian(
        |z: SVector<DualSVec64<10>, 10>| {
            let (xq, xb) = split10(&z);
            let (qp, bp) = quad_ball_face_reset_generic(q, b, &xq, &xb);
            join10(&qp, &bp)
        },
        &z,
    )
}

/// `∇² (μᵀ reset(z))`, the second derivative of the top-face reset
/// contracted with multipliers `μ` (10×10), for the NLP's Lagrangian Hessian.
pub fn quad_ball_face_reset_hessian(
    q: &QuadParams,
    b: &BallParams,
    xq: &QuadState,
    xb: &BallState,
    mu: &QuadBallVector,
) -> QuadBallJacobian {
    let z = join_quad_ball(xq, xb);
    let (_, _, h): (f64, _, QuadBallJacobian) = hessian(
        |z: SVector<Dual2SVec64<10>, 10>| -> Dual2SVec64<10> {
            let (xq, xb) = split10(&z);
            let (qp, bp) = quad_ball_face_reset_generic(q, b, &xq, &xb);
            let post = join10(&qp, &bp);
            (0..10).map(|i| post[i] * mu[i]).sum()
        },
        &z,
    );
    h
}

/// Ball–ball reset along the normal `n_c` from ball 1 into ball 2.
pub fn ball_ball_reset(
    b1: &BallParams,
    x1: &BallState,
    b2: &BallParams,
    x2: &BallState,
    normal: &Vector2<f64>,
) -> (BallState, BallState) {
    let e = (b1.restitution * b2.restitution).sqrt();
    let vn = (x2[2] - x1[2]) * normal[0] + (x2[3] - x1[3]) * normal[1];
    let j = -(1.0 + e) * vn / (1.0 / b1.mass + 1.0 / b2.mass);
    let mut p1 = *x1;
    let mut p2 = *x2;
    p2[2] += j * normal[0] / b2.mass;
    p2[3] += j * normal[1] / b2.mass;
    p1[2] -= j * normal[0] / b1.mass;
    p1[3] -= j * normal[1] / b1.mass;
    (p1, p2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector4, Vector6};

    #[test]
    fn face_reset_jacobian_matches_central_differences() {
        let q = QuadParams::default();
        let b = BallParams::default();
        let xq = Vector6::new(0.1, 0.5, 0.2, 0.3, -0.4, 0.7);
        let xb = Vector4::new(0.15, 0.6, -0.2, -2.0);
        let (v, jac) = quad_ball_face_reset_jacobian(&q, &b, &xq, &xb);
        let (pq, pb) = quad_ball_face_reset(&q, &b, &xq, &xb);
        assert!((v - join_quad_ball(&pq, &pb)).norm() < 1e-14);
        let z = join_quad_ball(&xq, &xb);
        let eps = 1e-6;
        for i in 0..10 {
            let eval = |d: f64| {
                let mut zz = z;
                zz[i] += d;
                let (a, c) = split10(&zz);
                let (pa, pc) = quad_ball_face_reset(&q, &b, &a, &c);
                join_quad_ball(&pa, &pc)
            };
            let col = (eval(eps) - eval(-eps)) / (2.0 * eps);
            assert!(
                (col - jac.column(i)).norm() < 1e-6 * (1.0 + col.norm()),
                "column {i}"
            );
        }
    }

    #[test]
    fn face_reset_hessian_matches_differences_of_the_jacobian() {
        let q = QuadParams::default();
        let b = BallParams::default();
        let xq = Vector6::new(0.1, 0.5, 0.2, 0.3, -0.4, 0.7);
        let xb = Vector4::new(0.15, 0.6, -0.2, -2.0);
        let mu = QuadBallVector::from_iterator((0..10).map(|i| (i as f64 * 0.37).sin()));
        let h = quad_ball_face_reset_hessian(&q, &b, &xq, &xb, &mu);
        let z = join_quad_ball(&xq, &xb);
        let eps = 1e-6;
        for i in 0..10 {
            let grad = |d: f64| {
                let mut zz = z;
                zz[i] += d;
                let (a, c) = split10(&zz);
                let (_, jac) = quad_ball_face_reset_jacobian(&q, &b, &a, &c);
                jac.transpose() * mu
            };
            let col = (grad(eps) - grad(-eps)) / (2.0 * eps);
            assert!(
                (col - h.column(i)).norm() < 1e-5 * (1.0 + col.norm()),
                "column {i}"
            );
        }
        assert!((h - h.transpose()).norm() < 1e-10);
    }
}
