//! A quad's flight over an interval with its input held: exact attitude,
//! Gauss–Legendre translation.
//!
//! With the input held, `θ̈ = α = r (u1 − u2) / I` is constant, so the
//! attitude is exact: `θ(s) = θ + ω s + α s²/2`, `θ̇(s) = ω + α s`. The
//! translational acceleration `a(s) = σ (−sin θ(s), cos θ(s)) − (0, g)`
//! (`σ = (u1 + u2) / m`) is then a known function of time alone, so the
//! centre's motion is two quadratures,
//!
//! ```text
//! v(τ) = v + ∫₀^τ a(s) ds,    p(τ) = p + v τ + ∫₀^τ (τ − s) a(s) ds,
//! ```
//!
//! which [`held_input_flight`] takes by three-point Gauss–Legendre on
//! `[0, τ]` (exact for polynomials of degree 5, orders below the RK4 it
//! replaces; at a fixed step the position error grows about as `|θ̇|⁵`). It is its own dense
//! output: the state at any `τ` inside a step is the flight over `τ`, the
//! same function the step itself takes, so the event search evaluates
//! witnesses on the integrator's own states.
//!
//! Its weights are positive and sum to `τ` (velocity) and `τ²/2`
//! (position), so the thrust's share of `v(τ) − v` and of `p(τ) − p − v τ
//! + g τ²/2 (0, 1)` is at most `σ τ` and `σ τ²/2`: the bounds of the
//! simulator's time-of-impact skipping hold for every `τ`.
//!
//! The node and end angles are `θ + δ`: their sines and cosines follow from
//! the body axes at `θ` by angle addition, with short Taylor series of `δ`
//! (libm beyond `|δ| = 0.04`, a cold path). The arithmetic runs on lane
//! pairs (`(cos, sin)`, `(x, y)`).

use crate::geometry::Axes;
use crate::lanes::F2;
use crate::state::QuadState;
use nalgebra::Vector2;

/// A quad's held input, as it enters the dynamics.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Thrust {
    /// `σ = (u1 + u2) / m`, m/s².
    pub sigma: f64,
    /// `α = θ̈ = r (u1 − u2) / I`, rad/s².
    pub alpha: f64,
}

/// The outer Gauss–Legendre nodes' offset from the middle of `[0, 1]`,
/// `√(3/5) / 2`.
const GAMMA: f64 = 0.387_298_334_620_741_7;

/// The nodes on `[0, 1]`.
const NODES: [f64; 3] = [0.5 - GAMMA, 0.5, 0.5 + GAMMA];

/// Velocity weights on `[0, 1]` (sum 1).
const V_WEIGHTS: [f64; 3] = [5.0 / 18.0, 8.0 / 18.0, 5.0 / 18.0];

/// Position weights on `[0, 1]`, `V_WEIGHTS[k] (1 − NODES[k])` (sum 1/2).
const P_WEIGHTS: [f64; 3] = [
    5.0 / 18.0 * (0.5 + GAMMA),
    8.0 / 18.0 * 0.5,
    5.0 / 18.0 * (0.5 - GAMMA),
];

/// Largest angle increment [`small_sin_cosm1`] takes.
const SMALL_ANGLE: f64 = 0.04;

/// `(sin δ, cos δ − 1)` by their Taylor series, for `|δ| ≤ SMALL_ANGLE`:
/// the first omitted terms, `δ⁹/9!` and `δ¹⁰/10!`, are below 1e-18 there,
/// far under an ulp of the sums they enter. Two angles at once, lane-wise.
#[inline(always)]
fn small_sin_cosm1(d: F2) -> (F2, F2) {
    const S3: F2 = F2::splat(-1.0 / 6.0);
    const S5: F2 = F2::splat(1.0 / 120.0);
    const S7: F2 = F2::splat(-1.0 / 5040.0);
    const C2: F2 = F2::splat(-0.5);
    const C4: F2 = F2::splat(1.0 / 24.0);
    const C6: F2 = F2::splat(-1.0 / 720.0);
    const C8: F2 = F2::splat(1.0 / 40_320.0);
    let d2 = d * d;
    let sd = d + d * d2 * (S3 + d2 * (S5 + d2 * S7));
    let cm1 = d2 * (C2 + d2 * (C4 + d2 * (C6 + d2 * C8)));
    (sd, cm1)
}

/// The flight of a quad from `x` (with body axes `axes`, those of `x[2]`)
/// over a time `tau ≥ 0` with the input `u` held, under gravity `g`
/// (module documentation). Returns the state at `tau` and its axes.
#[inline(always)]
pub fn held_input_flight(
    g: f64,
    x: &QuadState,
    axes: &Axes,
    u: Thrust,
    tau: f64,
) -> (QuadState, Axes) {
    let (c0, s0) = (axes.0[0], axes.0[1]);
    // e^{iθ} and i e^{iθ} as (cos, sin) pairs.
    let (e0, ie0) = (F2::new(c0, s0), F2::new(-s0, c0));
    let (w0, al) = (x[5], u.alpha);
    // The node times and the end, two by two: (s₁, s₂), (s₃, τ).
    let sa = F2::splat(tau) * F2::new(NODES[0], NODES[1]);
    let sb = F2::new(tau * NODES[2], tau);
    // Their angle increments δ = s (ω + α s / 2).
    let half_al = F2::splat(0.5 * al);
    let da = sa * (F2::splat(w0) + half_al * sa);
    let db = sb * (F2::splat(w0) + half_al * sb);
    // (sin δ, cos δ − 1), lane-wise; every |δ| is at most |ω| τ + |α| τ²/2.
    let ((sda, cma), (sdb, cmb)) = if tau * (w0.abs() + 0.5 * tau * al.abs()) <= SMALL_ANGLE {
        (small_sin_cosm1(da), small_sin_cosm1(db))
    } else {
        large_sin_cosm1(da, db)
    };
    // e^{iδ_k} − 1 per node, as (re, im) pairs.
    let n1 = F2::new(cma.lo(), sda.lo());
    let n2 = F2::new(cma.hi(), sda.hi());
    let n3 = F2::new(cmb.lo(), sdb.lo());
    let weighted = |w: [f64; 3]| F2::splat(w[0]) * n1 + F2::splat(w[1]) * n2 + F2::splat(w[2]) * n3;
    // Σ w_k e^{iδ_k} = Σ w_k + Σ w_k (e^{iδ_k} − 1).
    let pv = F2::new(1.0, 0.0) + weighted(V_WEIGHTS);
    let pp = F2::new(0.5, 0.0) + weighted(P_WEIGHTS);
    // i e^{iθ} (r + i m) = r (i e^{iθ}) − m e^{iθ}.
    let rot = |v: F2| ie0 * F2::splat(v.lo()) - e0 * F2::splat(v.hi());
    let (rot_p, rot_v) = (rot(pp), rot(pv));
    // e^{iθ(τ)} = e^{iθ} + (cos δ − 1) e^{iθ} + sin δ i e^{iθ}.
    let e_end = e0 + (e0 * F2::splat(cmb.hi()) + ie0 * F2::splat(sdb.hi()));
    let sg = F2::splat(u.sigma);
    let v0 = F2::new(x[3], x[4]);
    let pos = F2::new(x[0], x[1])
        + F2::splat(tau) * v0
        + F2::splat(tau * tau) * (sg * rot_p - F2::new(0.0, 0.5 * g));
    let vel = v0 + F2::splat(tau) * (sg * rot_v - F2::new(0.0, g));
    let next = QuadState::new(
        pos.lo(),
        pos.hi(),
        x[2] + db.hi(),
        vel.lo(),
        vel.hi(),
        w0 + tau * al,
    );
    (
        next,
        (
            Vector2::new(e_end.lo(), e_end.hi()),
            Vector2::new(-e_end.hi(), e_end.lo()),
        ),
    )
}

/// `(sin δ, cos δ − 1)` of two pairs of angle increments by libm, for
/// increments beyond [`SMALL_ANGLE`]. Out of line and cold, so that the
/// common path keeps its values in registers.
#[cold]
#[inline(never)]
fn large_sin_cosm1(a: F2, b: F2) -> ((F2, F2), (F2, F2)) {
    let one = |d: F2| {
        let (s1, c1) = d.lo().sin_cos();
        let (s2, c2) = d.hi().sin_cos();
        (F2::new(s1, s2), F2::new(c1 - 1.0, c2 - 1.0))
    };
    (one(a), one(b))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::quad_rk4_step;
    use crate::geometry::quad_axes;
    use crate::model::{QuadParams, World};
    use crate::state::QuadInput;

    /// A quad, a world and a state/input drawn from a seeded generator.
    struct Case {
        p: QuadParams,
        world: World,
        x: QuadState,
        u: QuadInput,
    }

    fn cases() -> Vec<Case> {
        let mut seed = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = |a: f64, b: f64| {
            seed = seed
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            a + (b - a) * ((seed >> 11) as f64 / (1u64 << 53) as f64)
        };
        let p = QuadParams::default();
        let world = World::default();
        (0..400)
            .map(|n| {
                // From level hover to fast spins (the libm branch).
                let spin = [0.0, 0.1, 2.0, 30.0][n % 4];
                let x = QuadState::new(
                    next(-3.0, 3.0),
                    next(0.0, 3.0),
                    next(-1.0, 1.0),
                    next(-5.0, 5.0),
                    next(-5.0, 5.0),
                    next(-spin, spin),
                );
                let u = if n % 4 == 0 {
                    let hover = p.hover_thrust(&world);
                    QuadInput::new(hover, hover)
                } else {
                    QuadInput::new(next(0.0, p.thrust_max), next(0.0, p.thrust_max))
                };
                Case { p, world, x, u }
            })
            .collect()
    }

    fn thrust(p: &QuadParams, u: &QuadInput) -> Thrust {
        Thrust {
            sigma: (u[0] + u[1]) / p.mass,
            alpha: p.arm * (u[0] - u[1]) / p.inertia,
        }
    }

    /// The reference: classical RK4 (`dynamics`) with steps of 1e-5 s.
    fn reference(c: &Case, tau: f64) -> QuadState {
        let n = (tau / 1e-5).ceil().max(1.0) as usize;
        let h = tau / n as f64;
        (0..n).fold(c.x, |x, _| quad_rk4_step(&c.p, &c.world, &x, &c.u, h))
    }

    #[test]
    fn flight_matches_a_fine_rk4_and_the_exact_attitude() {
        let mut worst = 0.0f64;
        for (n, c) in cases().iter().enumerate() {
            let tau = [5e-3, 2.5e-3, 1e-3, 3.7e-4][n % 4];
            let (y, axes) = held_input_flight(
                c.world.gravity,
                &c.x,
                &quad_axes(c.x[2]),
                thrust(&c.p, &c.u),
                tau,
            );
            let r = reference(c, tau);
            let err = (y - r).amax();
            worst = worst.max(err);
            assert!(err <= 1e-11, "case {n}: {y:?} against {r:?}");
            // The attitude is exact; the axes are those of the end angle.
            let th = thrust(&c.p, &c.u);
            let exact = c.x[2] + c.x[5] * tau + 0.5 * th.alpha * tau * tau;
            assert!((y[2] - exact).abs() <= 1e-15 * (1.0 + exact.abs()));
            assert!((y[5] - (c.x[5] + th.alpha * tau)).abs() <= 1e-13);
            let (s, co) = y[2].sin_cos();
            assert!((axes.0[0] - co).abs() <= 1e-15 && (axes.0[1] - s).abs() <= 1e-15);
            assert!((axes.1[0] + s).abs() <= 1e-15 && (axes.1[1] - co).abs() <= 1e-15);
        }
        assert!(worst > 0.0);
    }

    #[test]
    fn one_flight_per_period_beats_two_rk4_substeps() {
        // The claim of the simulator's documentation: at a 200 Hz control
        // period, one flight is closer to the reference than the two
        // classical RK4 substeps it replaced, wherever either is off by
        // more than rounding.
        let (mut worst_flight, mut worst_rk4) = (0.0f64, 0.0f64);
        for c in cases() {
            let tau = 5e-3;
            let (y, _) = held_input_flight(
                c.world.gravity,
                &c.x,
                &quad_axes(c.x[2]),
                thrust(&c.p, &c.u),
                tau,
            );
            let rk4 = (0..2).fold(c.x, |x, _| {
                quad_rk4_step(&c.p, &c.world, &x, &c.u, 0.5 * tau)
            });
            let r = reference(&c, tau);
            let (ef, er) = ((y - r).amax(), (rk4 - r).amax());
            assert!(ef <= er.max(1e-12), "{:?}: flight {ef:e}, RK4 {er:e}", c.x);
            worst_flight = worst_flight.max(ef);
            worst_rk4 = worst_rk4.max(er);
        }
        assert!(
            worst_flight * 100.0 < worst_rk4,
            "{worst_flight:e} vs {worst_rk4:e}"
        );
    }

    #[test]
    fn hover_with_level_attitude_stays_put() {
        let p = QuadParams::default();
        let world = World::default();
        let hover = p.hover_thrust(&world);
        let x = QuadState::new(0.4, 1.2, 0.0, 0.0, 0.0, 0.0);
        let u = thrust(&p, &QuadInput::new(hover, hover));
        let (y, _) = held_input_flight(world.gravity, &x, &quad_axes(0.0), u, 5e-3);
        assert!((y - x).amax() <= 1e-16, "{y:?}");
    }

    #[test]
    fn free_fall_and_constant_tilt_are_exact() {
        // No thrust: a parabola. Constant tilt, no spin: constant
        // acceleration, exact for any quadrature.
        let world = World::default();
        let g = world.gravity;
        let x = QuadState::new(0.1, 2.0, 0.3, 1.5, -0.5, 0.0);
        let axes = quad_axes(x[2]);
        for (sigma, tau) in [(0.0, 0.2), (13.0, 0.05)] {
            let (y, _) = held_input_flight(g, &x, &axes, Thrust { sigma, alpha: 0.0 }, tau);
            let (ax, ay) = (-sigma * x[2].sin(), sigma * x[2].cos() - g);
            let want = [
                x[0] + x[3] * tau + 0.5 * ax * tau * tau,
                x[1] + x[4] * tau + 0.5 * ay * tau * tau,
                x[2],
                x[3] + ax * tau,
                x[4] + ay * tau,
                0.0,
            ];
            for k in 0..6 {
                assert!(
                    (y[k] - want[k]).abs() <= 1e-14,
                    "{sigma} {tau} [{k}]: {y:?}"
                );
            }
        }
    }

    #[test]
    fn the_thrust_moves_the_centre_within_the_skipping_bounds() {
        // |Δv − (−g τ ŷ)| ≤ σ τ and |Δp − v τ + g τ²/2 ŷ| ≤ σ τ²/2, for
        // every τ of a step (the dense output included).
        let world = World::default();
        let g = world.gravity;
        for c in cases() {
            let u = thrust(&c.p, &c.u);
            for k in 1..=20 {
                let tau = 5e-3 * k as f64 / 20.0;
                let (y, _) = held_input_flight(g, &c.x, &quad_axes(c.x[2]), u, tau);
                let dv = ((y[3] - c.x[3]).powi(2) + (y[4] - c.x[4] + g * tau).powi(2)).sqrt();
                let dp = ((y[0] - c.x[0] - c.x[3] * tau).powi(2)
                    + (y[1] - c.x[1] - c.x[4] * tau + 0.5 * g * tau * tau).powi(2))
                .sqrt();
                assert!(dv <= u.sigma * tau * (1.0 + 1e-12) + 1e-15);
                assert!(dp <= 0.5 * u.sigma * tau * tau * (1.0 + 1e-12) + 1e-15);
            }
        }
    }

    #[test]
    fn both_angle_branches_agree_at_their_border() {
        // Just below and above SMALL_ANGLE (Taylor series / libm) the
        // flight matches the fine RK4 alike.
        let world = World::default();
        let p = QuadParams::default();
        let tau = 5e-3;
        for w in [
            SMALL_ANGLE / tau * (1.0 - 1e-9),
            SMALL_ANGLE / tau * (1.0 + 1e-9),
        ] {
            let c = Case {
                p,
                world,
                x: QuadState::new(0.0, 1.0, 0.2, 0.3, -0.1, w),
                u: QuadInput::new(3.0, 3.0),
            };
            let (y, _) = held_input_flight(
                world.gravity,
                &c.x,
                &quad_axes(c.x[2]),
                thrust(&p, &c.u),
                tau,
            );
            assert!((y - reference(&c, tau)).amax() <= 1e-12, "{w}: {y:?}");
        }
    }
}
