//! TVLQR: the Riccati recursion against an independent infinite-horizon
//! solution, the properties of its cost matrices, and tracking.

use control::reference::QuadReference;
use control::tvlqr::{dare_doubling, discretize, quad_gains, Horizon};
use control::{Tracker, TvlqrSettings};
use nalgebra::{Matrix2, Matrix6, Vector4, Vector6};
use sim::dynamics::quad_jacobians;
use sim::hybrid::{SimSettings, Simulator};
use sim::{BallParams, Model, QuadInput, QuadParams, SceneState, World};
use trajopt::Trajectory;

fn hover_trajectory(model: &Model, duration: f64, n: usize) -> Trajectory {
    let hover = model.quads[0].hover_thrust(&model.world);
    let x = Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
    Trajectory {
        t: (0..=n).map(|k| duration * k as f64 / n as f64).collect(),
        quads: vec![vec![x; n + 1]],
        inputs: vec![vec![QuadInput::new(hover, hover); n + 1]],
        balls: vec![vec![Vector4::new(5.0, 20.0, 0.0, 0.0); n + 1]],
        impacts: Vec::new(),
    }
}

fn model() -> Model {
    Model {
        world: World::default(),
        quads: vec![QuadParams::default()],
        balls: vec![BallParams::default()],
    }
}

#[test]
fn hover_gains_converge_to_the_infinite_horizon_lqr() {
    let m = model();
    let tr = hover_trajectory(&m, 20.0, 40);
    let settings = TvlqrSettings::default();
    let dt = 1.0 / 200.0;
    let r = QuadReference::new(&tr, 0, &m.quads[0], &m.world, 0.0);
    let g = quad_gains(
        &m,
        &tr,
        0,
        &r,
        Horizon {
            t0: 0.0,
            t_end: 20.0,
            dt,
        },
        &settings,
    );
    // The infinite-horizon solution by doubling, on the same discretisation.
    let hover = m.quads[0].hover_thrust(&m.world);
    let (ac, bc) = quad_jacobians(&m.quads[0], &tr.quads[0][0], &QuadInput::new(hover, hover));
    let (a, b) = discretize(&ac, &bc, dt);
    let q = Matrix6::from_diagonal(&settings.tvlqr_q.into());
    let rr = Matrix2::from_diagonal(&settings.tvlqr_r.into());
    let p = dare_doubling(&a, &b, &q, &rr).expect("DARE solvable");
    let k_inf = (rr + b.transpose() * p * b)
        .try_inverse()
        .expect("invertible")
        * b.transpose()
        * p
        * a;
    let k0 = g.k[0];
    assert!(
        (k0 - k_inf).norm() <= 1e-6 * k_inf.norm(),
        "K0 = {k0}, K_inf = {k_inf}"
    );
    assert!((g.p[0] - p).norm() <= 1e-6 * p.norm());
    // The closed loop A − B K is stable.
    let cl = a - b * k_inf;
    let rho = cl
        .complex_eigenvalues()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max);
    assert!(rho < 1.0, "spectral radius {rho}");
}

/// `x₀ᵀ P_0 x₀` is the cost of the gains' own closed loop from `x₀`:
/// simulating `x_{k+1} = A x_k + B u_k`, `u_k = −K_k x_k` over the horizon,
/// `Σ (xᵀQx + uᵀRu) + x_Mᵀ Q_f x_M` must equal it (and every `P_j` is
/// positive definite). A wrong gain or a wrong recursion breaks the identity.
#[test]
fn riccati_matrices_are_the_cost_to_go_of_their_gains() {
    let m = model();
    let tr = hover_trajectory(&m, 2.0, 20);
    let r = QuadReference::new(&tr, 0, &m.quads[0], &m.world, 0.0);
    let settings = TvlqrSettings::default();
    let dt = 0.005;
    let g = quad_gains(
        &m,
        &tr,
        0,
        &r,
        Horizon {
            t0: 0.0,
            t_end: 2.0,
            dt,
        },
        &settings,
    );
    let hover = m.quads[0].hover_thrust(&m.world);
    let (ac, bc) = quad_jacobians(&m.quads[0], &tr.quads[0][0], &QuadInput::new(hover, hover));
    let (a, b) = discretize(&ac, &bc, dt);
    let q = Matrix6::from_diagonal(&settings.tvlqr_q.into());
    let rr = Matrix2::from_diagonal(&settings.tvlqr_r.into());
    let qf = q * settings.tvlqr_qf_scale;
    let samples = g.p.len() - 1;
    for x0 in [
        Vector6::new(0.1, -0.05, 0.02, 0.3, 0.0, -0.4),
        Vector6::new(0.0, 0.0, 0.3, 0.0, 0.0, 0.0),
        Vector6::new(-0.2, 0.1, 0.0, 0.0, 0.5, 1.0),
    ] {
        let mut x = x0;
        let mut cost = 0.0;
        for k in 0..samples {
            let u = -(g.k[k] * x);
            cost += (x.transpose() * q * x)[0] + (u.transpose() * rr * u)[0];
            x = a * x + b * u;
        }
        cost += (x.transpose() * qf * x)[0];
        let predicted = (x0.transpose() * g.p[0] * x0)[0];
        assert!(
            (cost - predicted).abs() <= 1e-8 * cost,
            "simulated cost {cost} vs x0' P0 x0 = {predicted}"
        );
    }
    for p in &g.p {
        let min = p.symmetric_eigenvalues().min();
        assert!(min > 0.0, "eigenvalue {min}");
    }
}

/// Through a planned impact the recursion jumps `P⁻ = Jᵀ P⁺ J`. Checked
/// against the simulator's own reset (its contact from `sim::geometry`, its
/// impulse from `sim::reset::quad_ball_reset`), differentiated by central
/// differences: the cost-to-go of a pre-impact perturbation `δ` is that of
/// the post-impact perturbation the reset makes of it, `δᵀP⁻δ = (Jδ)ᵀP⁺(Jδ)`.
#[test]
fn the_riccati_jump_matches_a_finite_difference_propagation_through_the_reset() {
    use sim::geometry::quad_ball;
    use sim::reset::quad_ball_reset;
    use trajopt::{optimize, BallGoal, CollocationSettings, Impact, IpoptSettings, Task};
    let m = model();
    let task = Task {
        model: m.clone(),
        start: SceneState {
            quads: vec![Vector6::new(-1.5, 0.4, 0.0, 0.0, 0.0, 0.0)],
            balls: vec![Vector4::new(-1.5, 1.0, 0.0, 0.0)],
        },
        quad_goals: vec![Some(Vector6::new(1.5, 0.4, 0.0, 0.0, 0.0, 0.0))],
        ball_goals: vec![BallGoal {
            position: nalgebra::Vector2::new(1.5, 1.0),
            tolerance: 0.05,
            velocity: None,
            velocity_tolerance: 0.5,
            apex: false,
        }],
        duration_min: 0.0,
        duration_max: 4.0,
    };
    let impacts: Vec<Impact> = [20, 45, 70].map(|k| Impact::new(0, 0, k)).into();
    let settings = CollocationSettings {
        contact: trajopt::ContactMode::Center,
        ..CollocationSettings::default()
    };
    let out = optimize(&task, &impacts, &settings, &IpoptSettings::default(), None)
        .expect("the NLP runs");
    assert!(out.solved());
    let tr = &out.trajectory;
    let dt = 0.005;
    let r = QuadReference::new(tr, 0, &m.quads[0], &m.world, 0.0);
    let t_end = tr.t[tr.t.len() - 1];
    let g = quad_gains(
        &m,
        tr,
        0,
        &r,
        Horizon { t0: 0.0, t_end, dt },
        &TvlqrSettings::default(),
    );
    assert_eq!(g.jumps.len(), 3, "one jump per planned impact");
    let (q, b) = (&m.quads[0], &m.balls[0]);
    for ((j, p_pre), imp) in g.jumps.iter().zip(&tr.impacts) {
        let p_post = g.p[j + 1];
        // The quad block of the simulator's reset, by central differences.
        let post = |xq: &Vector6<f64>| {
            let c = quad_ball(q, xq, b, &imp.ball_pre);
            quad_ball_reset(q, b, xq, &imp.ball_pre, &c.normal, &c.point).0
        };
        let eps = 1e-6;
        let mut jac = Matrix6::zeros();
        for i in 0..6 {
            let mut hi = imp.quad_pre;
            let mut lo = imp.quad_pre;
            hi[i] += eps;
            lo[i] -= eps;
            jac.set_column(i, &((post(&hi) - post(&lo)) / (2.0 * eps)));
        }
        for delta in [
            Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0),
            Vector6::new(0.0, 0.01, 0.02, 0.0, 0.1, 0.0),
            Vector6::new(0.0, 0.0, 0.0, 0.05, -0.03, 0.2),
        ] {
            let before = (delta.transpose() * p_pre * delta)[0];
            let jd = jac * delta;
            let after = (jd.transpose() * p_post * jd)[0];
            assert!(
                (before - after).abs() <= 1e-5 * after,
                "impact at sample {j}: δᵀP⁻δ = {before}, (Jδ)ᵀP⁺(Jδ) = {after}"
            );
        }
        // The jump matters: P⁻ is not P⁺.
        assert!((p_pre - p_post).norm() > 1e-3 * p_post.norm());
    }
}

#[test]
fn tracking_error_decays_from_an_offset() {
    let m = model();
    let tr = hover_trajectory(&m, 4.0, 40);
    let mut tracker = Tracker::new(&m, &tr, 0.0, 0.005, &TvlqrSettings::default());
    let start = SceneState {
        quads: vec![Vector6::new(0.05, 0.95, 0.1, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(5.0, 20.0, 0.0, 0.0)],
    };
    let mut sim = Simulator::new(&m, start, 200.0, SimSettings::default()).expect("valid");
    let _ = sim.advance_to(1.0, &mut tracker);
    let log = sim.log();
    let err = |x: &Vector6<f64>| ((x[0]).powi(2) + (x[1] - 1.0).powi(2) + x[2].powi(2)).sqrt();
    let e0 = err(&log.quads[0][0]);
    let e_half = err(&log.quads[0][100]);
    let e_end = err(log.quads[0].last().expect("samples"));
    assert!(
        e_half < 0.3 * e0 && e_end < 0.05 * e0,
        "errors {e0} {e_half} {e_end}"
    );
}
