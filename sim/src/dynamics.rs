//! Continuous dynamics of the bodies and their exact derivatives.
//!
//! Quad (physics.md): with `s = u1 + u2`,
//!
//! ```text
//! ẍ = −s sin θ / m,   ÿ = s cos θ / m − g,   θ̈ = r (u1 − u2) / I
//! ```
//!
//! Ball: `ẍ = 0, ÿ = −g`. The quad functions are generic over
//! [`num_dual::DualNum`] so that the same code yields values and, through
//! dual numbers, derivatives; the closed-form Jacobians and the contracted
//! second derivatives below are checked against both in the tests.

use crate::model::{QuadParams, World};
use crate::state::{BallState, QuadInput, QuadState};
use nalgebra::{Matrix4, SMatrix, SVector, Vector4, Vector6};
use num_dual::DualNum;

/// `∂f/∂x` of the quad dynamics (6×6).
pub type QuadStateJacobian = SMatrix<f64, 6, 6>;
/// `∂f/∂u` of the quad dynamics (6×2).
pub type QuadInputJacobian = SMatrix<f64, 6, 2>;
/// Second derivatives of `λᵀ f` with respect to `z = (x, u)` (8×8).
pub type QuadHessian = SMatrix<f64, 8, 8>;

/// Time derivative of a quad state, generic over dual numbers.
///
/// `x = [x, y, θ, ẋ, ẏ, θ̇]`, `u = [u1, u2]`.
pub fn quad_derivative_generic<T: DualNum<Primitive = f64> + Copy>(
    p: &QuadParams,
    world: &World,
    x: &SVector<T, 6>,
    u: &SVector<T, 2>,
) -> SVector<T, 6> {
    let s = u[0] + u[1];
    let (sin, cos) = x[2].sin_cos();
    SVector::<T, 6>::from([
        x[3],
        x[4],
        x[5],
        -(s * sin) / p.mass,
        (s * cos) / p.mass - world.gravity,
        (u[0] - u[1]) * (p.arm / p.inertia),
    ])
}

/// Time derivative of a quad state.
#[inline]
pub fn quad_derivative(p: &QuadParams, world: &World, x: &QuadState, u: &QuadInput) -> QuadState {
    let s = u[0] + u[1];
    let (sin, cos) = x[2].sin_cos();
    Vector6::new(
        x[3],
        x[4],
        x[5],
        -s * sin / p.mass,
        s * cos / p.mass - world.gravity,
        p.arm * (u[0] - u[1]) / p.inertia,
    )
}

/// Jacobians `(∂f/∂x, ∂f/∂u)` of the quad dynamics at `(x, u)`.
pub fn quad_jacobians(
    p: &QuadParams,
    x: &QuadState,
    u: &QuadInput,
) -> (QuadStateJacobian, QuadInputJacobian) {
    let s = u[0] + u[1];
    let (sin, cos) = x[2].sin_cos();
    let mut a = QuadStateJacobian::zeros();
    a[(0, 3)] = 1.0;
    a[(1, 4)] = 1.0;
    a[(2, 5)] = 1.0;
    a[(3, 2)] = -s * cos / p.mass;
    a[(4, 2)] = -s * sin / p.mass;
    let mut b = QuadInputJacobian::zeros();
    b[(3, 0)] = -sin / p.mass;
    b[(3, 1)] = -sin / p.mass;
    b[(4, 0)] = cos / p.mass;
    b[(4, 1)] = cos / p.mass;
    let k = p.arm / p.inertia;
    b[(5, 0)] = k;
    b[(5, 1)] = -k;
    (a, b)
}

/// `∇²_z (λᵀ f(z))` with `z = (x, u)`, the 8×8 contracted Hessian of the
/// quad dynamics (the NLP's Lagrangian Hessian needs exactly this).
///
/// Only `θ`, `u1`, `u2` enter nonlinearly: the non-zeros are in rows and
/// columns 2, 6 and 7.
pub fn quad_hessian(
    p: &QuadParams,
    x: &QuadState,
    u: &QuadInput,
    lambda: &QuadState,
) -> QuadHessian {
    let s = u[0] + u[1];
    let (sin, cos) = x[2].sin_cos();
    let (l3, l4) = (lambda[3] / p.mass, lambda[4] / p.mass);
    let mut h = QuadHessian::zeros();
    // ∂²/∂θ²: ẍ → s sin θ / m, ÿ → −s cos θ / m.
    h[(2, 2)] = l3 * s * sin - l4 * s * cos;
    // ∂²/∂θ∂u_i: ẍ → −cos θ / m, ÿ → −sin θ / m.
    let cross = -l3 * cos - l4 * sin;
    for i in [6, 7] {
        h[(2, i)] = cross;
        h[(i, 2)] = cross;
    }
    h
}

/// Time derivative of a ball state `[x, y, ẋ, ẏ]` in free flight.
#[inline]
pub fn ball_derivative(world: &World, x: &BallState) -> BallState {
    Vector4::new(x[2], x[3], 0.0, -world.gravity)
}

/// `∂f/∂x` of a ball in free flight (constant).
pub fn ball_jacobian() -> Matrix4<f64> {
    let mut a = Matrix4::zeros();
    a[(0, 2)] = 1.0;
    a[(1, 3)] = 1.0;
    a
}

/// Exact ballistic flight of a ball over a time `t`.
#[inline]
pub fn ball_flight(world: &World, x: &BallState, t: f64) -> BallState {
    Vector4::new(
        x[0] + x[2] * t,
        x[1] + x[3] * t - 0.5 * world.gravity * t * t,
        x[2],
        x[3] - world.gravity * t,
    )
}

/// When a ball in free flight from `x` has its centre at height `y` on the
/// way down: the later root of `y(t) = y` (`t ≥ 0` when `x` is above `y`
/// or rising to it), or `None` when the flight never reaches `y`.
pub fn ball_time_to_height(world: &World, x: &BallState, y: f64) -> Option<f64> {
    let g = world.gravity;
    let disc = x[3] * x[3] + 2.0 * g * (x[1] - y);
    (disc >= 0.0 && g > 0.0).then(|| (x[3] + disc.sqrt()) / g)
}

/// The apex of the parabola a ball in free flight from `x` follows under
/// `gravity` (its highest point, reached when `ẏ = 0`; in the past when it
/// is falling), `(x + ẋẏ/g, y + ẏ²/2g)`, and the gradients of its two
/// coordinates over `(x, y, ẋ, ẏ)`. Its second derivatives are constant:
/// `∂²/∂ẋ∂ẏ` of the first and `∂²/∂ẏ²` of the second are `1/g`, the
/// others 0.
#[inline]
pub fn ball_apex(gravity: f64, x: &[f64; 4]) -> ([f64; 2], [[f64; 4]; 2]) {
    let (vx, vy) = (x[2], x[3]);
    (
        [x[0] + vx * vy / gravity, x[1] + vy * vy / (2.0 * gravity)],
        [
            [1.0, 0.0, vy / gravity, vx / gravity],
            [0.0, 1.0, 0.0, vy / gravity],
        ],
    )
}

/// One classical Runge–Kutta (RK4) step of a quad with the input held.
#[inline]
pub fn quad_rk4_step(
    p: &QuadParams,
    world: &World,
    x: &QuadState,
    u: &QuadInput,
    h: f64,
) -> QuadState {
    let k1 = quad_derivative(p, world, x, u);
    let k2 = quad_derivative(p, world, &(x + k1 * (0.5 * h)), u);
    let k3 = quad_derivative(p, world, &(x + k2 * (0.5 * h)), u);
    let k4 = quad_derivative(p, world, &(x + k3 * h), u);
    x + (k1 + (k2 + k3) * 2.0 + k4) * (h / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use num_dual::{hessian, jacobian};

    fn point() -> (QuadParams, World, QuadState, QuadInput) {
        (
            QuadParams::default(),
            World::default(),
            Vector6::new(0.3, 0.7, 0.41, -0.2, 0.5, 1.3),
            QuadInput::new(2.1, 3.4),
        )
    }

    #[test]
    fn jacobians_match_dual_numbers() {
        let (p, w, x, u) = point();
        let z = SVector::<f64, 8>::from_iterator(x.iter().chain(u.iter()).copied());
        let (f, j) = jacobian(
            |z: SVector<_, 8>| {
                let x = z.fixed_rows::<6>(0).into_owned();
                let u = z.fixed_rows::<2>(6).into_owned();
                quad_derivative_generic(&p, &w, &x, &u)
            },
            &z,
        );
        let (a, b) = quad_jacobians(&p, &x, &u);
        assert!((f - quad_derivative(&p, &w, &x, &u)).norm() < 1e-12);
        assert!((j.fixed_columns::<6>(0) - a).norm() < 1e-13);
        assert!((j.fixed_columns::<2>(6) - b).norm() < 1e-13);
    }

    #[test]
    fn jacobians_match_central_differences() {
        let (p, w, x, u) = point();
        let (a, b) = quad_jacobians(&p, &x, &u);
        let eps = 1e-6;
        for i in 0..6 {
            let mut xp = x;
            let mut xm = x;
            xp[i] += eps;
            xm[i] -= eps;
            let col =
                (quad_derivative(&p, &w, &xp, &u) - quad_derivative(&p, &w, &xm, &u)) / (2.0 * eps);
            assert!((col - a.column(i)).norm() < 1e-7, "column {i}");
        }
        for i in 0..2 {
            let mut up = u;
            let mut um = u;
            up[i] += eps;
            um[i] -= eps;
            let col =
                (quad_derivative(&p, &w, &x, &up) - quad_derivative(&p, &w, &x, &um)) / (2.0 * eps);
            assert!((col - b.column(i)).norm() < 1e-7, "input column {i}");
        }
    }

    #[test]
    fn contracted_hessian_matches_dual_numbers() {
        let (p, w, x, u) = point();
        let lambda = Vector6::new(0.3, -1.1, 0.7, 2.0, -0.6, 0.9);
        let z = SVector::<f64, 8>::from_iterator(x.iter().chain(u.iter()).copied());
        let (_, _, h): (f64, _, QuadHessian) = hessian(
            |z: SVector<num_dual::Dual2SVec64<8>, 8>| -> num_dual::Dual2SVec64<8> {
                let x = z.fixed_rows::<6>(0).into_owned();
                let u = z.fixed_rows::<2>(6).into_owned();
                let f = quad_derivative_generic(&p, &w, &x, &u);
                (0..6).map(|i| f[i] * lambda[i]).sum()
            },
            &z,
        );
        assert!((h - quad_hessian(&p, &x, &u, &lambda)).norm() < 1e-12);
    }

    #[test]
    fn hover_is_an_equilibrium() {
        let p = QuadParams::default();
        let w = World::default();
        let h = p.hover_thrust(&w);
        let f = quad_derivative(&p, &w, &QuadState::zeros(), &QuadInput::new(h, h));
        assert!(f.norm() < 1e-15);
    }

    #[test]
    fn ball_time_to_height_lands_on_the_height() {
        let w = World::default();
        let x = Vector4::new(0.1, 2.0, 1.5, 3.0);
        let t = ball_time_to_height(&w, &x, 0.5).expect("reaches it");
        assert!((ball_flight(&w, &x, t)[1] - 0.5).abs() < 1e-12);
        assert!(ball_flight(&w, &x, t)[3] < 0.0, "on the way down");
        assert_eq!(ball_time_to_height(&w, &x, 10.0), None);
    }

    #[test]
    fn ball_flight_matches_rk4_free_fall() {
        let w = World::default();
        let x = Vector4::new(0.1, 2.0, 1.5, 3.0);
        let t = 0.37;
        let exact = ball_flight(&w, &x, t);
        // The flight is quadratic in time: its derivative is the ball dynamics.
        let d = (ball_flight(&w, &x, t + 1e-6) - ball_flight(&w, &x, t - 1e-6)) / 2e-6;
        assert!((d - ball_derivative(&w, &exact)).norm() < 1e-8);
        assert!((exact[1] - (2.0 + 3.0 * t - 0.5 * 9.81 * t * t)).abs() < 1e-15);
    }
}
