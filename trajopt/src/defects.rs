//! Per-interval and per-impact constraint functions, generic over dual
//! numbers so that their exact Jacobians and Hessians come from the same code.
//!
//! Hermite–Simpson (compressed form) on interval `k` with step `h`, knot
//! states `x_k` (post-impact where knot `k` is an impact knot of the body),
//! `x_{k+1}` and inputs linear between knots:
//!
//! ```text
//! x_m = (x_k + x_{k+1})/2 + h/8 (f_k − f_{k+1}),   u_m = (u_k + u_{k+1})/2
//! d   = x_{k+1} − x_k − h/6 (f_k + 4 f(x_m, u_m) + f_{k+1}) = 0
//! ```
//!
//! For a ball (`f = [v, 0, −g]`) this reduces to the exact ballistic law
//! `p_{k+1} = p_k + h (v_k + v_{k+1})/2`, `v_{k+1} = v_k − h g ŷ`.

use nalgebra::{SMatrix, SVector, Vector6};
use num_dual::{hessian, jacobian, Dual2SVec64, DualNum, DualSVec64};
use sim::dynamics::{quad_derivative, quad_derivative_generic, quad_hessian, quad_jacobians};
use sim::geometry::quad_ball_face_generic;
use sim::{BallParams, QuadInput, QuadParams, QuadState, World};

/// Local variables of a quad interval: `[h, x_k (6), u_k (2), x_{k+1} (6), u_{k+1} (2)]`.
pub const QUAD_BLOCK: usize = 17;
/// Local variables of a quad–ball impact: `[x_q⁻ (6), x_b⁻ (4)]`.
pub const IMPACT_BLOCK: usize = 10;
/// Number of guard constraints per impact.
pub const GUARDS: usize = 3;

/// Hermite–Simpson defect of a quad interval, generic over dual numbers.
pub fn quad_defect_generic<T: DualNum<Primitive = f64> + Copy>(
    p: &QuadParams,
    w: &World,
    z: &SVector<T, QUAD_BLOCK>,
) -> SVector<T, 6> {
    let h = z[0];
    let x0: SVector<T, 6> = z.fixed_rows::<6>(1).into_owned();
    let u0: SVector<T, 2> = z.fixed_rows::<2>(7).into_owned();
    let x1: SVector<T, 6> = z.fixed_rows::<6>(9).into_owned();
    let u1: SVector<T, 2> = z.fixed_rows::<2>(15).into_owned();
    let f0 = quad_derivative_generic(p, w, &x0, &u0);
    let f1 = quad_derivative_generic(p, w, &x1, &u1);
    let half = T::from(0.5);
    let xm = (x0 + x1) * half + (f0 - f1) * (h * 0.125);
    let um = (u0 + u1) * half;
    let fm = quad_derivative_generic(p, w, &xm, &um);
    x1 - x0 - (f0 + fm * T::from(4.0) + f1) * (h / 6.0)
}

/// Quad defect, its Jacobian (6×17) — by forward dual numbers (the
/// reference for [`quad_defect_jacobian`]).
pub fn quad_defect_jacobian_dual(
    p: &QuadParams,
    w: &World,
    z: &SVector<f64, QUAD_BLOCK>,
) -> (SVector<f64, 6>, SMatrix<f64, 6, QUAD_BLOCK>) {
    jacobian(
        |z: SVector<DualSVec64<QUAD_BLOCK>, QUAD_BLOCK>| quad_defect_generic(p, w, &z),
        z,
    )
}

/// `∇²(λᵀ d)` of a quad interval (17×17) — by second-order dual numbers
/// (the reference for [`quad_defect_hessian`]).
pub fn quad_defect_hessian_dual(
    p: &QuadParams,
    w: &World,
    z: &SVector<f64, QUAD_BLOCK>,
    lambda: &SVector<f64, 6>,
) -> SMatrix<f64, QUAD_BLOCK, QUAD_BLOCK> {
    let (_, _, h): (f64, _, SMatrix<f64, QUAD_BLOCK, QUAD_BLOCK>) = hessian(
        |z: SVector<Dual2SVec64<QUAD_BLOCK>, QUAD_BLOCK>| -> Dual2SVec64<QUAD_BLOCK> {
            let d = quad_defect_generic(p, w, &z);
            (0..6).map(|i| d[i] * lambda[i]).sum()
        },
        z,
    );
    h
}

/// `[∂f/∂x ∂f/∂u]` (6×8) at `(x, u)`, from [`sim::dynamics::quad_jacobians`].
fn dynamics_jacobian(p: &QuadParams, x: &QuadState, u: &QuadInput) -> SMatrix<f64, 6, 8> {
    let (a, b) = quad_jacobians(p, x, u);
    let mut j = SMatrix::<f64, 6, 8>::zeros();
    j.fixed_view_mut::<6, 6>(0, 0).copy_from(&a);
    j.fixed_view_mut::<6, 2>(0, 6).copy_from(&b);
    j
}

/// The Hermite–Simpson interval at a point: knot and midpoint values, the
/// dynamics Jacobians there, and `P = ∂z_m/∂z` (8×17), `z_m = (x_m, u_m)`.
struct Interval {
    h: f64,
    x0: QuadState,
    u0: QuadInput,
    x1: QuadState,
    u1: QuadInput,
    xm: QuadState,
    um: QuadInput,
    f0: Vector6<f64>,
    f1: Vector6<f64>,
    fm: Vector6<f64>,
    j0: SMatrix<f64, 6, 8>,
    j1: SMatrix<f64, 6, 8>,
    jm: SMatrix<f64, 6, 8>,
    pm: SMatrix<f64, 8, QUAD_BLOCK>,
}

impl Interval {
    fn new(p: &QuadParams, w: &World, z: &SVector<f64, QUAD_BLOCK>) -> Self {
        let h = z[0];
        let x0: QuadState = z.fixed_rows::<6>(1).into_owned();
        let u0: QuadInput = z.fixed_rows::<2>(7).into_owned();
        let x1: QuadState = z.fixed_rows::<6>(9).into_owned();
        let u1: QuadInput = z.fixed_rows::<2>(15).into_owned();
        let f0 = quad_derivative(p, w, &x0, &u0);
        let f1 = quad_derivative(p, w, &x1, &u1);
        let xm = (x0 + x1) * 0.5 + (f0 - f1) * (h * 0.125);
        let um = (u0 + u1) * 0.5;
        let fm = quad_derivative(p, w, &xm, &um);
        let j0 = dynamics_jacobian(p, &x0, &u0);
        let j1 = dynamics_jacobian(p, &x1, &u1);
        let jm = dynamics_jacobian(p, &xm, &um);
        // ∂x_m/∂h = (f0 − f1)/8; ∂x_m/∂z_0 = [I/2 0] + h/8 J0; ∂x_m/∂z_1 = [I/2 0] − h/8 J1;
        // ∂u_m/∂u_0 = ∂u_m/∂u_1 = I/2.
        let mut pm = SMatrix::<f64, 8, QUAD_BLOCK>::zeros();
        pm.fixed_view_mut::<6, 1>(0, 0)
            .copy_from(&((f0 - f1) * 0.125));
        pm.fixed_view_mut::<6, 8>(0, 1)
            .copy_from(&(j0 * (h * 0.125)));
        pm.fixed_view_mut::<6, 8>(0, 9)
            .copy_from(&(j1 * (-h * 0.125)));
        for a in 0..6 {
            pm[(a, 1 + a)] += 0.5;
            pm[(a, 9 + a)] += 0.5;
        }
        for a in 0..2 {
            pm[(6 + a, 7 + a)] = 0.5;
            pm[(6 + a, 15 + a)] = 0.5;
        }
        Self {
            h,
            x0,
            u0,
            x1,
            u1,
            xm,
            um,
            f0,
            f1,
            fm,
            j0,
            j1,
            jm,
            pm,
        }
    }
}

/// Quad defect and its Jacobian (6×17), in closed form by the chain rule
/// on [`sim::dynamics::quad_jacobians`]:
///
/// ```text
/// ∂d/∂h   = −(f0 + 4 fm + f1)/6 − (4h/6) A_m (f0 − f1)/8
/// ∂d/∂z_0 = −[I 0] − h/6 (J0 + 4 J_m ∂z_m/∂z_0)
/// ∂d/∂z_1 =  [I 0] − h/6 (J1 + 4 J_m ∂z_m/∂z_1)
/// ```
pub fn quad_defect_jacobian(
    p: &QuadParams,
    w: &World,
    z: &SVector<f64, QUAD_BLOCK>,
) -> (SVector<f64, 6>, SMatrix<f64, 6, QUAD_BLOCK>) {
    let iv = Interval::new(p, w, z);
    let h = iv.h;
    let sum = iv.f0 + iv.fm * 4.0 + iv.f1;
    let d = iv.x1 - iv.x0 - sum * (h / 6.0);
    let mut j: SMatrix<f64, 6, QUAD_BLOCK> = iv.jm * iv.pm * (-4.0 * h / 6.0);
    {
        let mut c = j.fixed_view_mut::<6, 1>(0, 0);
        c -= sum / 6.0;
    }
    {
        let mut c = j.fixed_view_mut::<6, 8>(0, 1);
        c -= iv.j0 * (h / 6.0);
    }
    {
        let mut c = j.fixed_view_mut::<6, 8>(0, 9);
        c -= iv.j1 * (h / 6.0);
    }
    for a in 0..6 {
        j[(a, 1 + a)] -= 1.0;
        j[(a, 9 + a)] += 1.0;
    }
    (d, j)
}

/// `∇²(λᵀ d)` of a quad interval (17×17), in closed form by the chain rule
/// on [`sim::dynamics::quad_jacobians`] and [`sim::dynamics::quad_hessian`].
///
/// With `c = 4/6`, `P = ∂z_m/∂z`, `v = A_mᵀ λ`, `w = −c h v`:
///
/// ```text
/// ∇²(λᵀ d) = Pᵀ H_f(z_m; −c h λ) P                               (midpoint)
///          + H_f(z_0; −h/6 λ + h/8 w) on (z_0, z_0)                 (knot 0, and x_m's curvature in z_0)
///          + H_f(z_1; −h/6 λ − h/8 w) on (z_1, z_1)                 (knot 1, likewise)
///          − c (e_h qᵀ + q e_hᵀ),  q = Pᵀ J_mᵀ λ                     (h·f_m)
///          + (e_h r_0ᵀ + sym.) on z_0,  r_0 = J0ᵀ (−λ/6 + w/8)       (h·f_0, ∂x_m/∂h)
///          + (e_h r_1ᵀ + sym.) on z_1,  r_1 = J1ᵀ (−λ/6 − w/8)
/// ```
pub fn quad_defect_hessian(
    p: &QuadParams,
    w: &World,
    z: &SVector<f64, QUAD_BLOCK>,
    lambda: &SVector<f64, 6>,
) -> SMatrix<f64, QUAD_BLOCK, QUAD_BLOCK> {
    const C: f64 = 4.0 / 6.0;
    let iv = Interval::new(p, w, z);
    let h = iv.h;
    // Midpoint: Pᵀ H_f(z_m; −c h λ) P.
    let hm = quad_hessian(p, &iv.xm, &iv.um, &(lambda * (-C * h)));
    let mut out: SMatrix<f64, QUAD_BLOCK, QUAD_BLOCK> = iv.pm.transpose() * (hm * iv.pm);
    // Knots: f_0, f_1 directly and through the curvature of x_m.
    let v: Vector6<f64> = iv.jm.fixed_view::<6, 6>(0, 0).transpose() * lambda;
    let wv = v * (-C * h);
    let mu0 = lambda * (-h / 6.0) + wv * (h * 0.125);
    let mu1 = lambda * (-h / 6.0) - wv * (h * 0.125);
    {
        let mut b = out.fixed_view_mut::<8, 8>(1, 1);
        b += quad_hessian(p, &iv.x0, &iv.u0, &mu0);
    }
    {
        let mut b = out.fixed_view_mut::<8, 8>(9, 9);
        b += quad_hessian(p, &iv.x1, &iv.u1, &mu1);
    }
    // Cross terms with h (first derivatives).
    let q: SVector<f64, QUAD_BLOCK> = iv.pm.transpose() * (iv.jm.transpose() * lambda);
    let mut row = q * (-C);
    let lam6 = lambda / 6.0;
    let w8 = wv * 0.125;
    let r0: SVector<f64, 8> = iv.j0.transpose() * (w8 - lam6);
    let r1: SVector<f64, 8> = iv.j1.transpose() * (-w8 - lam6);
    {
        let mut b = row.fixed_rows_mut::<8>(1);
        b += r0;
    }
    {
        let mut b = row.fixed_rows_mut::<8>(9);
        b += r1;
    }
    for a in 0..QUAD_BLOCK {
        out[(0, a)] += row[a];
        out[(a, 0)] += row[a];
    }
    out
}

/// Ball defect on an interval: local variables `[h, x_k (4), x_{k+1} (4)]`.
/// Returns the defect (4) and its Jacobian (4×9).
pub fn ball_defect(w: &World, h: f64, x0: &[f64], x1: &[f64]) -> ([f64; 4], [[f64; 9]; 4]) {
    let d = [
        x1[0] - x0[0] - 0.5 * h * (x0[2] + x1[2]),
        x1[1] - x0[1] - 0.5 * h * (x0[3] + x1[3]),
        x1[2] - x0[2],
        x1[3] - x0[3] + h * w.gravity,
    ];
    let mut j = [[0.0; 9]; 4];
    // Rows: px, py, vx, vy. Columns: h, p0x, p0y, v0x, v0y, p1x, p1y, v1x, v1y.
    j[0][0] = -0.5 * (x0[2] + x1[2]);
    j[0][1] = -1.0;
    j[0][3] = -0.5 * h;
    j[0][5] = 1.0;
    j[0][7] = -0.5 * h;
    j[1][0] = -0.5 * (x0[3] + x1[3]);
    j[1][2] = -1.0;
    j[1][4] = -0.5 * h;
    j[1][6] = 1.0;
    j[1][8] = -0.5 * h;
    j[2][3] = -1.0;
    j[2][7] = 1.0;
    j[3][0] = w.gravity;
    j[3][4] = -1.0;
    j[3][8] = 1.0;
    (d, j)
}

/// Impact guards at the pre-impact state `z = [x_q (6), x_b (4)]`, generic:
/// `[s, δ, v_n]` of [`sim::geometry::quad_ball_face_generic`], with
/// `s = (p_b − p_q)·e_x` (tangential offset; the transcription's row is
/// `s − σ = 0` with the impact's offset variable `σ`),
/// `δ = (p_b − p_q)·n − (h + R)` (normal gap, = 0) and
/// `v_n = (v_b − v_q)·n − θ̇ s` (normal approach speed at the contact point
/// `p_q + s e_x + h n`, physics.md's, < 0).
pub fn guards_generic<T: DualNum<Primitive = f64> + Copy>(
    q: &QuadParams,
    b: &BallParams,
    z: &SVector<T, IMPACT_BLOCK>,
) -> SVector<T, GUARDS> {
    let xq: SVector<T, 6> = z.fixed_rows::<6>(0).into_owned();
    let xb: SVector<T, 4> = z.fixed_rows::<4>(6).into_owned();
    let c = quad_ball_face_generic(q, b, &xq, &xb);
    SVector::<T, GUARDS>::from([c.offset, c.gap, c.normal_velocity])
}

/// Guards, their Jacobian (3×10).
pub fn guards_jacobian(
    q: &QuadParams,
    b: &BallParams,
    z: &SVector<f64, IMPACT_BLOCK>,
) -> (SVector<f64, GUARDS>, SMatrix<f64, GUARDS, IMPACT_BLOCK>) {
    jacobian(
        |z: SVector<DualSVec64<IMPACT_BLOCK>, IMPACT_BLOCK>| guards_generic(q, b, &z),
        z,
    )
}

/// `∇²(μᵀ guards)` (10×10).
pub fn guards_hessian(
    q: &QuadParams,
    b: &BallParams,
    z: &SVector<f64, IMPACT_BLOCK>,
    mu: &SVector<f64, GUARDS>,
) -> SMatrix<f64, IMPACT_BLOCK, IMPACT_BLOCK> {
    let (_, _, h): (f64, _, SMatrix<f64, IMPACT_BLOCK, IMPACT_BLOCK>) = hessian(
        |z: SVector<Dual2SVec64<IMPACT_BLOCK>, IMPACT_BLOCK>| -> Dual2SVec64<IMPACT_BLOCK> {
            let g = guards_generic(q, b, &z);
            (0..GUARDS).map(|i| g[i] * mu[i]).sum()
        },
        z,
    );
    h
}
