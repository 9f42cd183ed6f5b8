//! Physics tests of the simulator against closed forms and conservation laws.

use nalgebra::{Vector2, Vector4, Vector6};
use proptest::prelude::*;
use sim::geometry::{self, quad_axes};
use sim::hybrid::{Controller, EventKind, Hover, SimSettings, SimStatus, Simulator, Termination};
use sim::reset::{ball_ball_reset, quad_ball_reset};
use sim::{BallParams, BallState, Model, QuadInput, QuadParams, QuadState, SceneState, World};

fn model(quads: usize, balls: usize) -> Model {
    Model {
        world: World::default(),
        quads: vec![QuadParams::default(); quads],
        balls: vec![BallParams::default(); balls],
    }
}

fn run(model: &Model, start: SceneState, duration: f64) -> (SimStatus, sim::hybrid::SimLog) {
    let mut sim =
        Simulator::new(model, start, 200.0, SimSettings::default()).expect("valid settings");
    let mut hover = Hover::new(model);
    let status = sim.advance_to(duration, &mut hover);
    (status, sim.into_log())
}

/// Linear momentum, angular momentum about the origin and kinetic energy of a quad and a ball.
fn invariants(
    q: &QuadParams,
    xq: &QuadState,
    b: &BallParams,
    xb: &BallState,
) -> (Vector2<f64>, f64, f64) {
    let p = Vector2::new(
        q.mass * xq[3] + b.mass * xb[2],
        q.mass * xq[4] + b.mass * xb[3],
    );
    let l = q.mass * (xq[0] * xq[4] - xq[1] * xq[3])
        + q.inertia * xq[5]
        + b.mass * (xb[0] * xb[3] - xb[1] * xb[2]);
    let e = 0.5 * q.mass * (xq[3] * xq[3] + xq[4] * xq[4])
        + 0.5 * q.inertia * xq[5] * xq[5]
        + 0.5 * b.mass * (xb[2] * xb[2] + xb[3] * xb[3]);
    (p, l, e)
}

#[test]
fn ball_dropped_on_hovering_quad_matches_closed_form() {
    let m = model(1, 1);
    let (q, b, g) = (m.quads[0], m.balls[0], m.world.gravity);
    let yq = 0.4;
    let yb = 1.0;
    let start = SceneState {
        quads: vec![Vector6::new(0.0, yq, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.0, yb, 0.0, 0.0)],
    };
    let (status, log) = run(&m, start, 0.5);
    assert_eq!(status, SimStatus::ReachedEnd);
    let fall = yb - b.radius - (yq + q.half_height);
    let t_star = (2.0 * fall / g).sqrt();
    let first = &log.events[0];
    assert_eq!(first.kind, EventKind::QuadBall);
    assert!(
        (first.t - t_star).abs() < 1e-9,
        "impact at {} vs {}",
        first.t,
        t_star
    );
    let vb = -g * t_star;
    // Central impact, k = 0: 1-D elastic collision along n (seed paper eq. 9).
    let j = -(1.0 + b.restitution) * vb / (1.0 / b.mass + 1.0 / q.mass);
    let vb_post = vb + j / b.mass;
    let vq_post = -j / q.mass;
    assert!(
        (first.post[1][3] - vb_post).abs() < 1e-9,
        "{} vs {vb_post}",
        first.post[1][3]
    );
    assert!((first.post[0][4] - vq_post).abs() < 1e-9);
    assert!(
        first.post[0][5].abs() < 1e-12,
        "no spin from a central impact"
    );
    assert!(first.distance.abs() <= 1e-9);
    // The closed form of eq. (9): v_b' = ((m_b − m_q) v_b) / (m_b + m_q).
    assert!((vb_post - (b.mass - q.mass) * vb / (b.mass + q.mass)).abs() < 1e-12);
}

#[test]
fn ball_ball_head_on_exchanges_velocities() {
    let b = BallParams::default();
    let x1 = Vector4::new(0.0, 1.0, 2.0, 0.0);
    let x2 = Vector4::new(0.1, 1.0, -1.0, 0.0);
    let c = geometry::ball_ball(&b, &x1, &b, &x2);
    let (a, bb) = ball_ball_reset(&b, &x1, &b, &x2, &c.normal);
    assert!((a[2] + 1.0).abs() < 1e-15 && (bb[2] - 2.0).abs() < 1e-15);
}

#[test]
fn ball_ball_glancing_exchanges_normal_components_only() {
    let b = BallParams::default();
    let dir = Vector2::new(0.6, 0.8);
    let x1 = Vector4::new(0.0, 1.0, 1.5, 0.3);
    let p2 = Vector2::new(0.0, 1.0) + dir * 0.1;
    let x2 = Vector4::new(p2[0], p2[1], -0.4, -0.9);
    let c = geometry::ball_ball(&b, &x1, &b, &x2);
    let (a, bb) = ball_ball_reset(&b, &x1, &b, &x2, &c.normal);
    let t = Vector2::new(-dir[1], dir[0]);
    let v = |x: &BallState| Vector2::new(x[2], x[3]);
    assert!((v(&a).dot(&dir) - v(&x2).dot(&dir)).abs() < 1e-14);
    assert!((v(&bb).dot(&dir) - v(&x1).dot(&dir)).abs() < 1e-14);
    assert!((v(&a).dot(&t) - v(&x1).dot(&t)).abs() < 1e-14);
    assert!((v(&bb).dot(&t) - v(&x2).dot(&t)).abs() < 1e-14);
}

#[test]
fn ball_ball_collision_in_flight_is_isolated() {
    let m = model(1, 2);
    // Two balls approaching head-on at 1 m/s each, high above a quad far away.
    let start = SceneState {
        quads: vec![Vector6::new(3.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![
            Vector4::new(-0.5, 2.0, 1.0, 0.0),
            Vector4::new(0.5, 2.0, -1.0, 0.0),
        ],
    };
    let (_, log) = run(&m, start, 0.5);
    let e = &log.events[0];
    assert_eq!(e.kind, EventKind::BallBall);
    assert!((e.t - 0.45).abs() < 1e-9, "t = {}", e.t);
    assert!((e.post[0][2] + 1.0).abs() < 1e-9 && (e.post[1][2] - 1.0).abs() < 1e-9);
}

#[test]
fn fast_ball_does_not_tunnel_through_the_quad() {
    let m = model(1, 1);
    let q = m.quads[0];
    // 30 m/s downwards: 15 cm per 5 ms step, the slab is 15 cm thick.
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.1, 2.0, 0.0, -30.0)],
    };
    let (_, log) = run(&m, start, 0.1);
    let e = log.events.first().expect("the impact is caught");
    assert_eq!(e.kind, EventKind::QuadBall);
    // Closed form: 30 t + g t²/2 = fall.
    let fall = 2.0 - 0.05 - (1.0 + q.half_height);
    let g = m.world.gravity;
    let t_star = (-30.0 + (900.0 + 2.0 * g * fall).sqrt()) / g;
    assert!((e.t - t_star).abs() < 1e-9);
    assert!(e.post[1][3] > 0.0, "ball bounces up");
}

#[test]
fn fast_balls_are_caught_at_every_phase_of_a_step() {
    // Balls fast enough to cross the quad inside one 5 ms step, with the
    // contact at 20 phases of a step: a central pass from above (the
    // distance is then V-shaped in time, which the cubic model of its ends
    // misses in the middle of a step) and a horizontal pass clipping the
    // top corner by 1 cm. No gravity, and no thrust: the quad stays put and
    // the contact times are closed forms.
    let mut m = model(1, 1);
    m.world.gravity = 0.0;
    let (q, r) = (m.quads[0], m.balls[0].radius);
    let clip = 0.01;
    let corner_dx = (r * r - (r - clip) * (r - clip)).sqrt();
    for broad_phase in [true, false] {
        for (v, vertical) in [(30.0, true), (100.0, true), (400.0, true), (300.0, false)] {
            for i in 0..20 {
                let t_c = (4.0 + (i as f64 + 0.5) / 20.0) * 5e-3;
                let ball = if vertical {
                    Vector4::new(0.03, 1.0 + q.half_height + r + v * t_c, 0.0, -v)
                } else {
                    let x_c = -q.half_width - corner_dx;
                    Vector4::new(x_c - v * t_c, 1.0 + q.half_height + r - clip, v, 0.0)
                };
                let start = SceneState {
                    quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
                    balls: vec![ball],
                };
                let (_, log) = run_with(&m, start, 0.04, broad_phase, &mut Hover::new(&m));
                let what = format!("{v} m/s, vertical {vertical}, phase {i}");
                let e = log
                    .events
                    .first()
                    .unwrap_or_else(|| panic!("{what}: tunnelled"));
                assert_eq!(e.kind, EventKind::QuadBall, "{what}");
                assert!((e.t - t_c).abs() <= 1e-9, "{what}: at {} not {t_c}", e.t);
                assert!(e.distance.abs() <= 1e-9, "{what}: distance {}", e.distance);
            }
        }
    }
}

#[test]
fn fast_ball_grazing_a_corner_is_caught() {
    let m = model(1, 1);
    // Horizontal ball at 30 m/s passing just inside the corner's reach.
    let y = 1.0 + 0.025 + 0.05 - 0.004;
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(-1.0, y, 30.0, 0.0)],
    };
    let (_, log) = run(&m, start, 0.05);
    assert!(!log.events.is_empty(), "the corner graze is detected");
    assert!(log.events[0].distance.abs() <= 1e-9);
}

#[test]
fn two_balls_reach_one_quad_at_the_same_instant() {
    let m = model(1, 2);
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![
            Vector4::new(-0.15, 1.0, 0.0, 0.0),
            Vector4::new(0.15, 1.0, 0.0, 0.0),
        ],
    };
    let (_, log) = run(&m, start, 0.5);
    let quad_ball: Vec<_> = log
        .events
        .iter()
        .filter(|e| e.kind == EventKind::QuadBall)
        .collect();
    assert!(quad_ball.len() >= 2);
    assert!(
        (quad_ball[0].t - quad_ball[1].t).abs() < 1e-9,
        "both at once"
    );
    let (q, b) = (m.quads[0], m.balls[0]);
    let v6 = |s: &[f64]| Vector6::from_column_slice(s);
    let v4 = |s: &[f64]| Vector4::from_column_slice(s);
    // Each event is an exact two-body impact, chained: the second starts
    // from the quad state the first left.
    for e in &quad_ball[..2] {
        let (p0, l0, e0) = invariants(&q, &v6(&e.pre[0]), &b, &v4(&e.pre[1]));
        let (p1, l1, e1) = invariants(&q, &v6(&e.post[0]), &b, &v4(&e.post[1]));
        assert!(
            (p1 - p0).norm() < 1e-12 && (l1 - l0).abs() < 1e-12 && (e1 - e0).abs() < 1e-12 * e0
        );
        assert!(e.post[1][3] > 0.0, "each ball rebounds");
    }
    assert_eq!(quad_ball[1].pre[0], quad_ball[0].post[0]);
}

#[test]
fn ground_contact_ends_the_run() {
    let m = model(1, 1);
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(1.0, 1.0, 0.0, 0.0)],
    };
    let (status, log) = run(&m, start, 2.0);
    let t_star = (2.0 * (1.0 - 0.05) / m.world.gravity).sqrt();
    match status {
        SimStatus::Terminated { t, reason } => {
            assert_eq!(reason, Termination::Ground);
            assert!((t - t_star).abs() < 1e-9);
        }
        other => panic!("expected a ground termination, got {other:?}"),
    }
    assert_eq!(log.events.last().map(|e| e.kind), Some(EventKind::Ground));
}

struct Cut;
impl Controller for Cut {
    fn control(&mut self, _t: f64, _s: &SceneState, inputs: &mut [QuadInput]) {
        inputs.iter_mut().for_each(|u| *u = QuadInput::zeros());
    }
}

#[test]
fn falling_quad_hits_the_ground() {
    let m = model(1, 1);
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(2.0, 3.0, 0.0, 0.0)],
    };
    let mut sim = Simulator::new(&m, start, 200.0, SimSettings::default()).expect("valid");
    let status = sim.advance_to(2.0, &mut Cut);
    let t_star = (2.0 * (0.4 - 0.025) / m.world.gravity).sqrt();
    match status {
        SimStatus::Terminated {
            t,
            reason: Termination::Ground,
        } => assert!((t - t_star).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
}

#[test]
fn quads_colliding_end_the_run() {
    let m = model(2, 1);
    let start = SceneState {
        quads: vec![
            Vector6::new(-0.5, 1.0, 0.0, 1.0, 0.0, 0.0),
            Vector6::new(0.5, 1.0, 0.0, -1.0, 0.0, 0.0),
        ],
        balls: vec![Vector4::new(3.0, 3.0, 0.0, 0.0)],
    };
    let (status, log) = run(&m, start, 1.0);
    match status {
        SimStatus::Terminated {
            t,
            reason: Termination::QuadQuad,
        } => assert!((t - 0.25).abs() < 1e-9, "t = {t}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(log.events.last().map(|e| e.kind), Some(EventKind::QuadQuad));
}

fn contact_case() -> impl Strategy<Value = (QuadState, BallState, f64)> {
    (
        -0.6f64..0.6,                        // θ
        -1.0f64..1.0,                        // local contact parameter along the boundary
        0usize..3,                           // 0: top face, 1: corner region, 2: side
        prop::array::uniform3(-3.0f64..3.0), // quad velocities
        prop::array::uniform2(-6.0f64..6.0), // ball velocity
        0.2f64..1.0,                         // restitution
    )
        .prop_map(|(theta, s, region, vq, vb, e)| {
            let q = QuadParams::default();
            let b = BallParams::default();
            let (ex, n) = quad_axes(theta);
            let c = Vector2::new(0.3, 1.2);
            let (point, normal) = match region {
                0 => (c + ex * (s * q.half_width) + n * q.half_height, n),
                1 => {
                    let corner = c + ex * q.half_width + n * q.half_height;
                    let a = (s + 1.0) * 0.25 * std::f64::consts::PI;
                    (corner, (ex * a.sin() + n * a.cos()).normalize())
                }
                _ => (c + ex * q.half_width + n * (s * q.half_height), ex),
            };
            let centre = point + normal * b.radius;
            let xq = Vector6::new(c[0], c[1], theta, vq[0], vq[1], vq[2]);
            let xb = Vector4::new(centre[0], centre[1], vb[0], vb[1]);
            (xq, xb, e)
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn quad_ball_reset_conserves_momenta_and_energy((xq, xb, e) in contact_case()) {
        let q = QuadParams::default();
        for restitution in [1.0, e] {
            let b = BallParams { restitution, ..BallParams::default() };
            let c = geometry::quad_ball(&q, &xq, &b, &xb);
            prop_assert!(c.distance.abs() < 1e-12);
            let vn = geometry::quad_ball_normal_velocity(&xq, &xb, &c);
            prop_assume!(vn < -1e-6);
            let (q1, b1) = quad_ball_reset(&q, &b, &xq, &xb, &c.normal, &c.point);
            let (p0, l0, e0) = invariants(&q, &xq, &b, &xb);
            let (p1, l1, e1) = invariants(&q, &q1, &b, &b1);
            prop_assert!((p1 - p0).norm() <= 1e-12 * (1.0 + p0.norm()));
            prop_assert!((l1 - l0).abs() <= 1e-12 * (1.0 + l0.abs()));
            // Positions unchanged.
            prop_assert!((q1.fixed_rows::<3>(0) - xq.fixed_rows::<3>(0)).norm() == 0.0);
            prop_assert!((b1.fixed_rows::<2>(0) - xb.fixed_rows::<2>(0)).norm() == 0.0);
            // Bodies separate: v_n⁺ = −e v_n⁻.
            let vn1 = geometry::quad_ball_normal_velocity(&q1, &b1, &c);
            prop_assert!((vn1 + restitution * vn).abs() <= 1e-12 * (1.0 + vn.abs()));
            prop_assert!(vn1 > 0.0);
            if restitution == 1.0 {
                prop_assert!((e1 - e0).abs() <= 1e-12 * e0);
            } else {
                prop_assert!(e1 < e0);
            }
            // Tangential velocity of the ball unchanged.
            let t = Vector2::new(-c.normal[1], c.normal[0]);
            prop_assert!(((b1[2] - xb[2]) * t[0] + (b1[3] - xb[3]) * t[1]).abs() < 1e-12);
        }
    }

    #[test]
    fn central_impact_is_one_dimensional_elastic((theta, vq, vb) in (-0.6f64..0.6, -3.0f64..3.0, -6.0f64..-0.1)) {
        let q = QuadParams::default();
        let b = BallParams::default();
        let (ex, n) = quad_axes(theta);
        let c = Vector2::new(0.0, 1.0);
        let centre = c + n * (q.half_height + b.radius);
        // Velocities along the normal plus a tangential ball component.
        let xq = Vector6::new(c[0], c[1], theta, n[0] * vq, n[1] * vq, 0.0);
        let vball = n * vb + ex * 0.7;
        let xb = Vector4::new(centre[0], centre[1], vball[0], vball[1]);
        let con = geometry::quad_ball(&q, &xq, &b, &xb);
        prop_assume!(vb - vq < 0.0);
        let (q1, b1) = quad_ball_reset(&q, &b, &xq, &xb, &con.normal, &con.point);
        // Seed paper eq. (9): 1-D elastic collision along n.
        let m = q.mass + b.mass;
        let vb_expect = ((b.mass - q.mass) * vb + 2.0 * q.mass * vq) / m;
        let vq_expect = ((q.mass - b.mass) * vq + 2.0 * b.mass * vb) / m;
        prop_assert!((Vector2::new(b1[2], b1[3]).dot(&n) - vb_expect).abs() < 1e-12);
        prop_assert!((Vector2::new(q1[3], q1[4]).dot(&n) - vq_expect).abs() < 1e-12);
        prop_assert!((Vector2::new(b1[2], b1[3]).dot(&ex) - 0.7).abs() < 1e-12);
        prop_assert!(q1[5].abs() < 1e-12);
    }

    #[test]
    fn ball_ball_reset_conserves((a, bv, dir, e) in (prop::array::uniform2(-5.0f64..5.0), prop::array::uniform2(-5.0f64..5.0), 0.0f64..std::f64::consts::TAU, 0.2f64..1.0)) {
        let b1 = BallParams { mass: 0.05, ..BallParams::default() };
        let b2 = BallParams { mass: 0.08, restitution: e, ..BallParams::default() };
        let n = Vector2::new(dir.cos(), dir.sin());
        let p2 = n * 0.1;
        let x1 = Vector4::new(0.0, 0.0, a[0], a[1]);
        let x2 = Vector4::new(p2[0], p2[1], bv[0], bv[1]);
        let c = geometry::ball_ball(&b1, &x1, &b2, &x2);
        prop_assume!(geometry::ball_ball_normal_velocity(&x1, &x2, &c) < -1e-6);
        let (y1, y2) = ball_ball_reset(&b1, &x1, &b2, &x2, &c.normal);
        let mom = |x: &BallState, y: &BallState| Vector2::new(b1.mass * x[2] + b2.mass * y[2], b1.mass * x[3] + b2.mass * y[3]);
        prop_assert!((mom(&x1, &x2) - mom(&y1, &y2)).norm() < 1e-12);
        prop_assert!(geometry::ball_ball_normal_velocity(&y1, &y2, &c) > 0.0);
        let ke = |x: &BallState, y: &BallState| 0.5 * b1.mass * (x[2]*x[2] + x[3]*x[3]) + 0.5 * b2.mass * (y[2]*y[2] + y[3]*y[3]);
        prop_assert!(ke(&y1, &y2) <= ke(&x1, &x2) * (1.0 + 1e-12));
    }
}

/// Runs `model` from `start` for `duration` at 200 Hz under `controller`
/// with `settings`.
fn run_settings(
    model: &Model,
    start: &SceneState,
    duration: f64,
    settings: SimSettings,
    controller: &mut dyn Controller,
) -> (SimStatus, sim::hybrid::SimLog) {
    let mut sim = Simulator::new(model, start.clone(), 200.0, settings).expect("valid settings");
    let status = sim.advance_to(duration, controller);
    (status, sim.into_log())
}

/// [`run_settings`] with default settings but the time-of-impact skipping
/// set to `broad_phase`.
fn run_with(
    model: &Model,
    start: SceneState,
    duration: f64,
    broad_phase: bool,
    controller: &mut dyn Controller,
) -> (SimStatus, sim::hybrid::SimLog) {
    let settings = SimSettings {
        sim_broad_phase: broad_phase,
        ..SimSettings::default()
    };
    run_settings(model, &start, duration, settings, controller)
}

/// [`run_settings`] with `substeps` integration steps per control period.
fn run_substeps(
    model: &Model,
    start: &SceneState,
    duration: f64,
    substeps: usize,
    controller: &mut dyn Controller,
) -> (SimStatus, sim::hybrid::SimLog) {
    let settings = SimSettings {
        sim_substeps: substeps,
        ..SimSettings::default()
    };
    run_settings(model, start, duration, settings, controller)
}

/// The reference run of the event-search tests: 64 steps per control
/// period, skipping off.
fn run_fine(
    model: &Model,
    start: &SceneState,
    duration: f64,
    controller: &mut dyn Controller,
) -> sim::hybrid::SimLog {
    let settings = SimSettings {
        sim_substeps: 64,
        sim_broad_phase: false,
        ..SimSettings::default()
    };
    run_settings(model, start, duration, settings, controller).1
}

/// Asserts that the events `one` are those of `fine`: the same kinds and
/// bodies, at times within `dt`, and found at distances within `dist`.
fn assert_events_match(
    one: &[sim::hybrid::Event],
    fine: &[sim::hybrid::Event],
    dt: f64,
    dist: f64,
    case: &str,
) {
    let what = format!("{case}: {one:?} vs {fine:?}");
    assert_eq!(one.len(), fine.len(), "{what}");
    for (a, b) in one.iter().zip(fine) {
        assert_eq!((a.kind, &a.bodies), (b.kind, &b.bodies), "{what}");
        assert!((a.t - b.t).abs() <= dt, "{what}");
        assert!(a.distance.abs() <= dist, "{what}");
    }
}

#[test]
fn skipping_far_pairs_still_catches_a_fast_ball() {
    // A ball 3 m away flying at 30 m/s towards the side of a hovering quad:
    // the pair is skipped for most of the flight (its bound is ~78 ms at the
    // start), yet the impact must be found to 1e-9 s. The ball starts high
    // by the drop of its flight so that it hits the side face at the quad's
    // centre height: contact when its centre is at x = −(w + R).
    let m = model(1, 1);
    let (q, b, g) = (m.quads[0], m.balls[0], m.world.gravity);
    let t_star = (3.0 - q.half_width - b.radius) / 30.0;
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(
            -3.0,
            1.0 + 0.5 * g * t_star * t_star,
            30.0,
            0.0,
        )],
    };
    for broad_phase in [true, false] {
        let (status, log) = run_with(&m, start.clone(), 0.12, broad_phase, &mut Hover::new(&m));
        assert_eq!(status, SimStatus::ReachedEnd);
        let e = log.events.first().expect("the impact is caught");
        assert_eq!(e.kind, EventKind::QuadBall);
        assert!(
            (e.t - t_star).abs() < 1e-9,
            "impact at {} vs {t_star} (broad phase {broad_phase})",
            e.t
        );
        assert!(e.distance.abs() <= 1e-9);
        // Side-face normal: the ball leaves along −x, the quad along +x.
        assert!(e.post[1][2] < 0.0 && e.post[0][3] > 0.0);
    }
}

/// The two logs have the same events: kinds and bodies equal, times and
/// post-event states within 1e-9.
fn assert_same_events(on: &sim::hybrid::SimLog, off: &sim::hybrid::SimLog) {
    assert_eq!(on.events.len(), off.events.len());
    for (a, b) in on.events.iter().zip(&off.events) {
        assert_eq!((a.kind, &a.bodies), (b.kind, &b.bodies));
        assert!((a.t - b.t).abs() < 1e-9, "{} vs {}", a.t, b.t);
        for (x, y) in a.post.iter().flatten().zip(b.post.iter().flatten()) {
            assert!((x - y).abs() < 1e-9, "{x} vs {y} at t = {}", a.t);
        }
    }
}

/// Constant rotor thrusts.
struct Thrusts(f64, f64);

impl Controller for Thrusts {
    fn control(&mut self, _t: f64, _s: &SceneState, inputs: &mut [QuadInput]) {
        inputs
            .iter_mut()
            .for_each(|u| *u = QuadInput::new(self.0, self.1));
    }
}

/// Full thrust on rotor 1, none on rotor 2: the quad spins up at its
/// largest angular acceleration, its +x end rising.
fn spin_up() -> Thrusts {
    Thrusts(QuadParams::default().thrust_max, 0.0)
}

#[test]
fn a_spinning_quad_catches_a_rising_ball_that_was_skipped() {
    // A ball just above the quad's +x end, rising; the quad spins up at
    // its largest angular acceleration and its top face swings up after
    // the ball. The opening pair's bound skips it for tens of ms; the
    // events must be those of the run that evaluates every witness, and
    // the face must catch the ball while it still rises.
    let m = model(1, 1);
    let top = 0.6 + m.quads[0].half_height + m.balls[0].radius;
    let mut caught = 0;
    for (x, gap, vy) in [
        (0.15, 0.002, 1.0),
        (0.15, 0.002, 2.0),
        (0.22, 0.002, 2.0),
        (0.22, 0.002, 2.5),
        (0.22, 0.01, 1.5),
        (0.24, 0.0005, 2.0),
    ] {
        let start = SceneState {
            quads: vec![Vector6::new(0.0, 0.6, 0.0, 0.0, 0.0, 0.0)],
            balls: vec![Vector4::new(x, top + gap, 0.0, vy)],
        };
        let (status_on, on) = run_with(&m, start.clone(), 0.15, true, &mut spin_up());
        let (status_off, off) = run_with(&m, start, 0.15, false, &mut spin_up());
        assert_eq!(status_on, status_off, "x {x} gap {gap} vy {vy}");
        assert_same_events(&on, &off);
        // Each event's state (the flight to the root the search found on
        // the same flights) touches to physics.md's 1e-9 m, even at full spin.
        for e in &on.events {
            assert!(
                e.distance.abs() <= 1e-9,
                "distance {} at t = {}",
                e.distance,
                e.t
            );
        }
        if let Some(e) = on.events.iter().find(|e| e.kind == EventKind::QuadBall) {
            assert!(e.pre[1][3] > 0.0, "caught while rising (x {x} vy {vy})");
            assert!(e.t > 0.01, "after a skip (t = {})", e.t);
            caught += 1;
        }
    }
    assert_eq!(caught, 6, "balls caught");
}

#[test]
fn one_step_per_period_agrees_with_eight() {
    // A spinning-quad case at full differential thrust (|θ̇| reaches
    // ~50 rad/s): the default single flight per 5 ms period and eight
    // substeps per period give the same samples and events to 1e-10
    // (measured: 4.1e-11 m and 2e-14 s).
    let m = model(1, 1);
    let top = 0.6 + m.quads[0].half_height + m.balls[0].radius;
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 0.6, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.22, top + 0.002, 0.0, 2.0)],
    };
    let logs: Vec<_> = [1, 8]
        .into_iter()
        .map(|substeps| {
            let (status, log) = run_substeps(&m, &start, 0.15, substeps, &mut spin_up());
            assert_eq!(status, SimStatus::ReachedEnd);
            log
        })
        .collect();
    let (one, eight) = (&logs[0], &logs[1]);
    assert_eq!(one.t, eight.t);
    let spin = one.quads[0].iter().map(|x| x[5].abs()).fold(0.0, f64::max);
    assert!(spin > 40.0, "spins at {spin} rad/s");
    for (a, b) in one.quads[0].iter().zip(&eight.quads[0]) {
        assert!((a - b).amax() <= 1e-10, "{a:?} vs {b:?}");
    }
    for (a, b) in one.balls[0].iter().zip(&eight.balls[0]) {
        assert!((a - b).amax() <= 1e-10, "{a:?} vs {b:?}");
    }
    assert!(!one.events.is_empty());
    assert_eq!(one.events.len(), eight.events.len());
    for (a, b) in one.events.iter().zip(&eight.events) {
        assert_eq!((a.kind, &a.bodies), (b.kind, &b.bodies));
        assert!((a.t - b.t).abs() <= 1e-10, "{} vs {}", a.t, b.t);
    }
}

/// A seeded uniform draw in `[0, 1)`.
fn uniform(seed: &mut u64) -> f64 {
    *seed = seed
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn fast_spinning_quads_touch_the_ground_when_fine_steps_say() {
    // Quads falling while spinning at 60–260 rad/s: the ground witness
    // turns fast, so a step's ends say little. The first contact must be
    // that of 256 steps per period, to 1e-7 s. (Review cases: the search
    // once gave up on the rest of a step when out of witnesses, and
    // Illinois stopped on a halved value 7 mm below the ground.)
    let m = model(1, 0);
    let mut seed = 777u64;
    let mut cases: Vec<[f64; 4]> = vec![
        [
            0.3160211594254858,
            -2.339612987561617,
            2.047819365644568,
            -250.54914910751856,
        ],
        [
            0.5569331587984514,
            -11.616102539545324,
            1.5977415172430391,
            248.83649729477156,
        ],
    ];
    for n in 0..150 {
        let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
        cases.push([
            0.27 + 0.3 * uniform(&mut seed),
            -(2.0 + 20.0 * uniform(&mut seed)),
            3.2 * uniform(&mut seed),
            sign * (60.0 + 200.0 * uniform(&mut seed)),
        ]);
    }
    let mut touched = 0;
    for [y, vy, th, w] in cases {
        let start = SceneState {
            quads: vec![Vector6::new(0.0, y, th, 0.0, vy, w)],
            balls: vec![],
        };
        let (_, one) = run_substeps(&m, &start, 0.05, 1, &mut Thrusts(3.0, 3.0));
        let (_, fine) = run_substeps(&m, &start, 0.05, 256, &mut Thrusts(3.0, 3.0));
        let what = format!("y {y} vy {vy} θ {th} ω {w}");
        match (one.events.first(), fine.events.first()) {
            (None, None) => {}
            (Some(a), Some(b)) => {
                assert_eq!(
                    (a.kind, b.kind),
                    (EventKind::Ground, EventKind::Ground),
                    "{what}"
                );
                assert!((a.t - b.t).abs() <= 1e-7, "{what}: {} vs {}", a.t, b.t);
                assert!(a.distance.abs() <= 1e-9, "{what}: distance {}", a.distance);
                touched += 1;
            }
            (a, b) => panic!("{what}: {a:?} vs {b:?}"),
        }
    }
    assert!(touched > 100, "{touched} cases touch the ground");
}

#[test]
fn fast_balls_on_spinning_quads_match_fine_steps() {
    // Balls at 5–100 m/s aimed near the centre of a quad spinning at up to
    // 150 rad/s, under differential or equal thrust: every contact (and a
    // ball leaving its quad and being hit again within one step) must be
    // that of 64 steps per period, to 2e-6 s, with skipping on and off
    // alike. (Review cases: a just-reset pair went unwatched for the rest
    // of its step, and a bracket's later root was taken for the first.)
    let m = model(1, 1);
    let mut seed = 12345u64;
    for n in 0..160 {
        let w0 = [0.0, 20.0, 60.0, 150.0][n % 4] * (uniform(&mut seed) * 2.0 - 1.0);
        let speed = [5.0, 30.0, 100.0][n % 3];
        let angle = uniform(&mut seed) * std::f64::consts::TAU;
        let offset = (uniform(&mut seed) * 2.0 - 1.0) * 0.3;
        let (dx, dy) = (angle.cos(), angle.sin());
        let dist = 0.3 + speed * 0.013 * uniform(&mut seed);
        let start = SceneState {
            quads: vec![Vector6::new(0.0, 1.0, uniform(&mut seed), 0.0, 0.0, w0)],
            balls: vec![Vector4::new(
                -dx * dist - dy * offset,
                1.0 - dy * dist + dx * offset,
                dx * speed,
                dy * speed,
            )],
        };
        let thrusts = || {
            if n % 2 == 0 {
                Thrusts(6.0, 0.0)
            } else {
                Thrusts(2.4, 2.4)
            }
        };
        let (_, one) = run_substeps(&m, &start, 0.06, 1, &mut thrusts());
        let (_, off) = run_with(&m, start.clone(), 0.06, false, &mut thrusts());
        let (_, fine) = run_substeps(&m, &start, 0.06, 64, &mut thrusts());
        assert_eq!(
            one.events, off.events,
            "case {n}: skipping changed the events"
        );
        assert_events_match(&one.events, &fine.events, 2e-6, 1e-9, &format!("case {n}"));
    }
}

#[test]
fn slow_contacts_on_turning_quads_are_isolated_as_fine_steps_say() {
    // A ball dropped from 1 µm–1 mm onto a quad turning at 0.5–60 rad/s
    // meets it at a few cm/s, far below the `2 |θ̇| ρ` that the first-order
    // bound adds to its closing speed: that bound alone cannot clear the
    // steps before such a contact, and the search once ran out of probes
    // and caught the contact at a cut, within the distance tolerance but
    // 1e-8 s off. Every contact must be isolated (distance within 1e-11 m)
    // at the time of 64 steps per period with skipping off, to 1e-9 s.
    let m = model(1, 1);
    let top = 1.0 + m.quads[0].half_height + m.balls[0].radius;
    let mut seed = 4242u64;
    let mut events = 0;
    for n in 0..60 {
        let w = [0.5, 1.0, 5.0, 20.0, 60.0][n % 5] * if n % 2 == 0 { 1.0 } else { -1.0 };
        let gap = 10f64.powf(-6.0 + 3.0 * uniform(&mut seed));
        let x = 0.15 * (2.0 * uniform(&mut seed) - 1.0);
        let start = SceneState {
            quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, w)],
            balls: vec![Vector4::new(x, top + gap, 0.0, 0.0)],
        };
        // Equal thrusts, or a differential one that turns the quad faster.
        let (u1, u2) = if n % 3 == 0 { (3.0, 1.8) } else { (2.4, 2.4) };
        let (_, one) = run_substeps(&m, &start, 0.03, 1, &mut Thrusts(u1, u2));
        let fine = run_fine(&m, &start, 0.03, &mut Thrusts(u1, u2));
        assert_events_match(&one.events, &fine.events, 1e-9, 1e-11, &format!("case {n}"));
        events += one.events.len();
    }
    assert!(events >= 120, "{events} contacts");
}

#[test]
fn random_scenes_on_turning_quads_match_fine_steps() {
    // 2,000 drawn scenes of a quad (tilted, turning at up to 100 rad/s,
    // under one of five held inputs) and two elastic balls near it, from
    // µm gaps to 30 cm, at rest or at up to 5 m/s; starts that overlap are
    // drawn again. Over 0.1 s every contact must be that of 64 steps per
    // period with skipping off, to 1e-8 s, and isolated (|d| ≤ 1e-11 m).
    let m = model(1, 2);
    let top = 1.0 + m.quads[0].half_height + m.balls[0].radius;
    let inputs = [(2.4, 2.4), (3.0, 1.8), (6.0, 0.0), (6.0, 6.0), (0.0, 0.0)];
    let mut seed = 2026u64;
    let (mut scenes, mut events) = (0, 0);
    while scenes < 2000 {
        let w = [0.0, 1.0, 5.0, 30.0, 100.0][scenes % 5] * (2.0 * uniform(&mut seed) - 1.0);
        let theta = 0.5 * (2.0 * uniform(&mut seed) - 1.0);
        let balls = (0..2)
            .map(|_| {
                let gap = 10f64.powf(-6.0 + 5.5 * uniform(&mut seed));
                let x = 0.5 * (2.0 * uniform(&mut seed) - 1.0);
                let speed = [0.0, 0.1, 1.0, 5.0][(4.0 * uniform(&mut seed)) as usize];
                let angle = std::f64::consts::TAU * uniform(&mut seed);
                let y = top + gap + 0.3 * x.abs();
                Vector4::new(x, y, speed * angle.cos(), speed * angle.sin())
            })
            .collect();
        let (u1, u2) = inputs[(5.0 * uniform(&mut seed)) as usize];
        let start = SceneState {
            quads: vec![Vector6::new(0.0, 1.0, theta, 0.0, 0.0, w)],
            balls,
        };
        if !geometry::overlaps(&m, &start).is_empty() {
            continue;
        }
        let (_, one) = run_substeps(&m, &start, 0.1, 1, &mut Thrusts(u1, u2));
        let fine = run_fine(&m, &start, 0.1, &mut Thrusts(u1, u2));
        let case = format!("scene {scenes}");
        assert_events_match(&one.events, &fine.events, 1e-8, 1e-11, &case);
        events += one.events.len();
        scenes += 1;
    }
    assert!(events >= 1500, "{events} events");
}

#[test]
fn a_pair_just_reset_within_the_root_band_is_searched_from_where_it_opens() {
    // Balls nearly at rest on a quad that turns: after a reset a pair can
    // sit inside the root finder's band (0 < d ≤ 1e-12 m), opening. The
    // graze shortcut once bracketed it from there, the root finder took a
    // point 1e-16 s on, no reset followed (the pair opens), and 1000 such
    // crossings ended the run as Zeno-like. (Review cases, found by
    // drawing scenes: the first at the default 200 Hz, the second at
    // 10 Hz; the fine runs reach the end.)
    let mut m = model(1, 3);
    let start = SceneState {
        quads: vec![Vector6::new(
            0.0,
            2.0,
            -0.138_898_588_897_362_17,
            0.0,
            0.0,
            74.730_395_763_468_5,
        )],
        balls: vec![
            Vector4::new(0.011_055_269_118_238_516, 2.074_184_521_272_006_7, 0.0, 0.0),
            Vector4::new(-0.260_998_326_450_027_3, 2.106_442_034_740_534, 0.0, 0.0),
            Vector4::new(
                -0.154_199_476_960_784_04,
                2.097_289_118_521_499,
                -0.000_873_225_002_190_363_3,
                -0.000_487_317_243_230_362_25,
            ),
        ],
    };
    let (status, one) = run_substeps(&m, &start, 0.1, 1, &mut Thrusts(0.0, 0.0));
    assert_eq!(status, SimStatus::ReachedEnd, "{:?}", one.events.len());
    let fine = run_fine(&m, &start, 0.1, &mut Thrusts(0.0, 0.0));
    assert!(one.events.len() > 100, "{} events", one.events.len());
    assert_events_match(&one.events, &fine.events, 1e-8, 1e-11, "200 Hz");

    m.balls.truncate(1);
    let start = SceneState {
        quads: vec![Vector6::new(
            0.0,
            2.0,
            0.327_323_374_243_262_1,
            0.0,
            0.0,
            0.0,
        )],
        balls: vec![Vector4::new(
            0.194_531_797_655_762_3,
            2.145_317_942_603_159_4,
            0.0,
            0.0,
        )],
    };
    // One 100 ms step per period (`sim_max_step` would split it).
    let run = |substeps| {
        let settings = SimSettings {
            sim_substeps: substeps,
            sim_max_step: 0.1,
            ..SimSettings::default()
        };
        let mut sim = Simulator::new(&m, start.clone(), 10.0, settings).expect("valid settings");
        let status = sim.advance_to(0.1, &mut Thrusts(6.0, 0.0));
        (status, sim.into_log().events)
    };
    let ((status, one), (fine_status, fine)) = (run(1), run(64));
    assert_eq!(fine_status, SimStatus::ReachedEnd);
    assert_eq!(status, SimStatus::ReachedEnd, "{} events", one.len());
    assert!(one.len() > 10, "{} events", one.len());
    assert_eq!(one.len(), fine.len());
}

#[test]
fn slow_control_rates_step_at_the_longest_step_allowed() {
    // A ball bouncing on a quad spun up by a held differential input: the
    // same input held at 10 Hz and at 200 Hz is the same physics, and with
    // `sim_max_step` (5 ms) both runs take the same 5 ms steps, so they
    // must make the same events. With one 100 ms step per 10 Hz period the
    // flight is that much coarser.
    let m = model(1, 1);
    let top = 1.0 + m.quads[0].half_height + m.balls[0].radius;
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.05, top + 0.01, 0.0, 0.0)],
    };
    let run = |rate: f64, max_step: f64| {
        let settings = SimSettings {
            sim_max_step: max_step,
            ..SimSettings::default()
        };
        let mut sim = Simulator::new(&m, start.clone(), rate, settings).expect("valid settings");
        let status = sim.advance_to(0.3, &mut Thrusts(3.0, 2.0));
        assert_eq!(status, SimStatus::ReachedEnd);
        (sim.log().events.clone(), sim.state().clone())
    };
    let (fast, end_fast) = run(200.0, 0.005);
    let (slow, end_slow) = run(10.0, 0.005);
    assert!(fast.len() >= 3, "{} events", fast.len());
    assert_events_match(&slow, &fast, 1e-12, 1e-11, "10 Hz against 200 Hz");
    let gap = (end_slow.quads[0] - end_fast.quads[0]).norm();
    assert!(gap <= 1e-9, "final quad states {gap} apart");
    let (_, end_long) = run(10.0, 0.1);
    let gap = (end_long.quads[0] - end_fast.quads[0]).norm();
    assert!(gap > 1e-6, "100 ms steps only {gap} off");
}

#[test]
fn settings_out_of_range_are_refused() {
    let m = model(1, 1);
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.0, 2.0, 0.0, 0.0)],
    };
    for (settings, name) in [
        (
            SimSettings {
                sim_max_step: 0.0,
                ..SimSettings::default()
            },
            "sim_max_step",
        ),
        (
            SimSettings {
                sim_max_step: f64::NAN,
                ..SimSettings::default()
            },
            "sim_max_step",
        ),
        (
            SimSettings {
                sim_max_step: 2.0,
                ..SimSettings::default()
            },
            "sim_max_step",
        ),
        (
            SimSettings {
                sim_substeps: 0,
                ..SimSettings::default()
            },
            "sim_substeps",
        ),
        (
            SimSettings {
                sim_event_time_tol: -1.0,
                ..SimSettings::default()
            },
            "sim_event_time_tol",
        ),
    ] {
        match Simulator::new(&m, start.clone(), 200.0, settings) {
            Err(sim::hybrid::SimError::InvalidSetting { name: got, .. }) => assert_eq!(got, name),
            Err(e) => panic!("{name}: {e}"),
            Ok(_) => panic!("{name}: accepted"),
        }
    }
}

/// When and on which quad `(t, quad, ball)` a run ended as `Resting`
/// (panics if it did not).
fn resting_end(status: &SimStatus) -> (f64, usize, usize) {
    match status {
        SimStatus::Terminated {
            t,
            reason: Termination::Resting { quad, ball },
        } => (*t, *quad, *ball),
        other => panic!("not resting: {other:?}"),
    }
}

#[test]
fn a_ball_coming_to_rest_on_its_quad_ends_the_run_without_sinking_into_it() {
    // The benchmark scene with `e = 0.8`: each ball's bounces on its
    // PD-held quad die out (a Zeno cascade) and the ball comes to rest.
    // Impacts alone cannot carry it on: the balls used to sink up to
    // 2.8 mm into their quads, with 586 resets found deep inside at the
    // starts of control periods. The run must end as `Resting` where the
    // cascade ends, as with 64 steps per period, with every event at the
    // contact and no sample inside a quad.
    let (mut m, start) = sim::bench::scene([0.0; 3]);
    m.balls.iter_mut().for_each(|b| b.restitution = 0.8);
    let run = |substeps| {
        let settings = SimSettings {
            sim_substeps: substeps,
            ..SimSettings::default()
        };
        let mut hold = sim::bench::Hold::new(&m, &start);
        run_settings(&m, &start, 3.0, settings, &mut hold)
    };
    let ((status, log), (fine_status, _)) = (run(1), run(64));
    let ((t, quad, ball), (t_fine, quad_fine, ball_fine)) =
        (resting_end(&status), resting_end(&fine_status));
    assert_eq!((quad, ball), (quad_fine, ball_fine));
    assert!(
        (t - t_fine).abs() <= 1e-3,
        "at {t} s, fine steps at {t_fine} s"
    );
    assert!(log.events.len() > 20, "{} events", log.events.len());
    for e in &log.events {
        assert!(
            e.distance.abs() <= 1e-11,
            "an event at distance {}",
            e.distance
        );
    }
    for (k, _) in log.t.iter().enumerate() {
        for (i, xs) in log.quads.iter().enumerate() {
            let c = geometry::quad_ball(&m.quads[i], &xs[k], &m.balls[i], &log.balls[i][k]);
            assert!(
                c.distance >= -1e-11,
                "ball {i} {} m inside its quad",
                -c.distance
            );
        }
    }
}

#[test]
fn a_resting_ball_ends_the_run_before_another_balls_contact_in_its_step() {
    // Ball 0 comes to rest on the quad (e = 0.5) and ball 1 hits the quad
    // later in the same step. The resting ball once lost to that contact:
    // the step was advanced to it with ball 0 already sinking, and it was
    // reset 46 µm inside the quad before the run ended. (Review case, at
    // 300 Hz with full thrust held.)
    let mut m = model(1, 2);
    m.balls.iter_mut().for_each(|b| b.restitution = 0.5);
    let start = SceneState {
        quads: vec![Vector6::new(
            0.0,
            1.0,
            0.392_014_204_434_615_65,
            -0.097_641_463_843_509_44,
            -0.146_902_047_996_611_94,
            0.0,
        )],
        balls: vec![
            Vector4::new(
                -0.078_391_509_036_818_78,
                1.056_976_431_737_706_2,
                -0.097_640_506_912_672_23,
                -0.146_902_344_825_007_05,
            ),
            Vector4::new(
                -0.056_267_743_980_109_28,
                1.180_122_552_516_827_5,
                -0.098_001_821_243_386_13,
                -0.147_834_861_537_959_02,
            ),
        ],
    };
    let run = |settings: SimSettings| {
        let mut sim = Simulator::new(&m, start.clone(), 300.0, settings).expect("valid settings");
        let status = sim.advance_to(0.25, &mut Thrusts(6.0, 6.0));
        (status, sim.into_log().events)
    };
    let (status, events) = run(SimSettings::default());
    let fine = SimSettings {
        sim_substeps: 64,
        sim_broad_phase: false,
        ..SimSettings::default()
    };
    let (fine_status, _) = run(fine);
    let ((t, quad, ball), (t_fine, ..)) = (resting_end(&status), resting_end(&fine_status));
    assert_eq!((quad, ball), (0, 0));
    assert!(
        (t - t_fine).abs() <= 1e-5,
        "at {t} s, fine steps at {t_fine} s"
    );
    for e in &events {
        assert!(
            e.distance.abs() <= 1e-11,
            "an event at distance {}",
            e.distance
        );
    }
}

#[test]
fn balls_carried_on_a_quad_at_full_thrust_rebounce_as_fine_steps_say() {
    // A ball dropped from a few µm onto a quad accelerating up at full
    // thrust is hit again every 1–2 ms, several times within one 5 ms step,
    // each time from a pair just reset. Every contact must be that of 64
    // steps per period (first 10 events to 1 µs), none found deep inside
    // the quad, skipping on and off alike, and no run may stall. (Review
    // cases: a re-contact hidden behind the reset's own contact was
    // skipped, and a bracket starting inside isolate's root band looped.)
    let mut seed = 99u64;
    let mut rebounds = 0;
    for n in 0..90 {
        let gap = 10f64.powf(-6.0 + 2.5 * uniform(&mut seed));
        let e = [1.0, 0.95, 0.8][n % 3];
        let w = [0.0, 0.0, 2.0, 20.0][n % 4] * (2.0 * uniform(&mut seed) - 1.0);
        let x = 0.2 * (2.0 * uniform(&mut seed) - 1.0);
        let thrusts = || {
            if n % 5 == 0 {
                Thrusts(6.0, 5.0)
            } else {
                Thrusts(6.0, 6.0)
            }
        };
        let mut m = model(1, 1);
        m.balls[0].restitution = e;
        let top = 1.0 + m.quads[0].half_height + m.balls[0].radius;
        let start = SceneState {
            quads: vec![Vector6::new(0.0, 1.0, 0.0, 0.0, 0.0, w)],
            balls: vec![Vector4::new(x, top + gap, 0.0, 0.0)],
        };
        let what = format!("case {n}: gap {gap:e} e {e} ω {w} x {x}");
        let (status, one) = run_substeps(&m, &start, 0.02, 1, &mut thrusts());
        let (_, off) = run_with(&m, start.clone(), 0.02, false, &mut thrusts());
        let (status_fine, fine) = run_substeps(&m, &start, 0.02, 64, &mut thrusts());
        // (With e < 1 the ball comes to rest in a Zeno cascade that both
        // stop, at slightly different times.)
        let reason = |s: &SimStatus| match s {
            SimStatus::ReachedEnd => None,
            SimStatus::Terminated { reason, .. } => Some(reason.clone()),
        };
        assert_eq!(reason(&status), reason(&status_fine), "{what}");
        assert_eq!(
            one.events, off.events,
            "{what}: skipping changed the events"
        );
        let (n1, n64) = (one.events.len(), fine.events.len());
        assert_eq!(n1.min(10), n64.min(10), "{what}: {n1} events against {n64}");
        rebounds += n1.min(10);
        for (a, b) in one.events.iter().zip(&fine.events).take(10) {
            assert_eq!((a.kind, &a.bodies), (b.kind, &b.bodies), "{what}");
            assert!((a.t - b.t).abs() <= 1e-6, "{what}: {} vs {}", a.t, b.t);
            assert!(
                a.distance.abs() <= 1e-9,
                "{what}: distance {} at {}",
                a.distance,
                a.t
            );
        }
        if e == 1.0 {
            // (With e < 1 the cascade ends with the ball resting on the
            // quad, which impacts alone cannot carry: left alone.)
            for ev in &one.events {
                assert!(
                    ev.distance.abs() <= 1e-9,
                    "{what}: distance {} at {}",
                    ev.distance,
                    ev.t
                );
            }
        }
    }
    assert!(rebounds > 300, "{rebounds} contacts compared");
}

use sim::bench as bench_scene;

#[test]
fn broad_phase_leaves_a_long_3x3_run_unchanged() {
    // The benchmark scene (3 quads held by PD, 3 balls bouncing on them)
    // with two balls moved off-centre, so that the quads tilt and spin,
    // 10 s: the event list with time-of-impact skipping must match the one
    // that evaluates every witness on every step.
    let (m, start) = bench_scene::scene([-0.002, 0.0, 0.003]);
    let hold = || bench_scene::Hold::new(&m, &start);
    let (status_on, on) = run_with(&m, start.clone(), 10.0, true, &mut hold());
    let (status_off, off) = run_with(&m, start.clone(), 10.0, false, &mut hold());
    assert_eq!(status_on, SimStatus::ReachedEnd);
    assert_eq!(status_off, SimStatus::ReachedEnd);
    assert!(on.events.len() >= 100, "{} events", on.events.len());
    assert_same_events(&on, &off);
    assert_eq!(on.t.len(), off.t.len());
    let last = |log: &sim::hybrid::SimLog| log.quads[1].last().copied();
    assert_eq!(last(&on), last(&off));
}

#[test]
fn a_restarted_simulator_repeats_a_fresh_run_exactly() {
    // A run that ends on the ground (the falling quad), then the tilted
    // 3x3 bench scene restarted twice: each restarted log must equal,
    // bit for bit, the log of a new simulator from the same start.
    let (m, start) = bench_scene::scene([-0.002, 0.0, 0.003]);
    let hold = || bench_scene::Hold::new(&m, &start);
    let (status_fresh, fresh) = run_with(&m, start.clone(), 3.0, true, &mut hold());
    assert_eq!(status_fresh, SimStatus::ReachedEnd);
    assert!(fresh.events.len() >= 20, "{} events", fresh.events.len());
    let mut falling = start.clone();
    falling.quads[0][1] = 0.1;
    let mut sim = Simulator::new(&m, falling, 200.0, SimSettings::default()).expect("valid");
    let ended = sim.advance_to(3.0, &mut Cut);
    assert!(matches!(ended, SimStatus::Terminated { .. }), "{ended:?}");
    for _ in 0..2 {
        sim.restart(start.clone()).expect("valid");
        assert_eq!(sim.time(), 0.0);
        let status = sim.advance_to(3.0, &mut hold());
        assert_eq!(status, status_fresh);
        assert_eq!(sim.log(), &fresh);
    }
    // A start that does not match the model is refused, the simulator kept.
    let bad = SceneState {
        quads: vec![],
        balls: vec![],
    };
    assert!(sim.restart(bad).is_err());
    assert_eq!(sim.log(), &fresh);
}

#[test]
fn regression_resumed_runs_do_not_duplicate_samples() {
    // The closed loop advances one control period per call; the log must be
    // the same as one call over the whole run, with strictly increasing times.
    let m = model(1, 1);
    let start = SceneState {
        quads: vec![Vector6::new(0.0, 0.4, 0.0, 0.0, 0.0, 0.0)],
        balls: vec![Vector4::new(0.0, 1.0, 0.0, 0.0)],
    };
    let (_, whole) = run(&m, start.clone(), 0.5);
    let mut sim = Simulator::new(&m, start, 200.0, SimSettings::default()).expect("valid");
    let mut hover = Hover::new(&m);
    for k in 1..=100 {
        let _ = sim.advance_to(k as f64 * 0.005, &mut hover);
    }
    let log = sim.into_log();
    assert!(
        log.t.windows(2).all(|w| w[1] > w[0]),
        "strictly increasing sample times"
    );
    assert_eq!(log.t.len(), whole.t.len());
    assert_eq!(log.events.len(), whole.events.len());
    for (a, b) in log.balls[0].iter().zip(&whole.balls[0]) {
        assert!((a - b).norm() < 1e-12);
    }
}

#[test]
fn distance_only_quad_ball_witness_matches_the_full_one() {
    // The event search's distance-only witness must give exactly the value
    // of the full one in every region (faces, corners, inside).
    let (q, b) = (QuadParams::default(), BallParams::default());
    for i in 0..41 {
        for j in 0..41 {
            for theta in [0.0, 0.3, -1.1, 2.5] {
                let xq = Vector6::new(0.1, 0.5, theta, 0.0, 0.0, 0.0);
                let xb = Vector4::new(-0.5 + 0.03 * i as f64, 0.0 + 0.025 * j as f64, 0.0, 0.0);
                let axes = quad_axes(theta);
                let full = geometry::quad_ball_with_axes(&q, &xq, &axes, &b, &xb).distance;
                let only = geometry::quad_ball_distance_with_axes(&q, &xq, &axes, &b, &xb);
                assert_eq!(full.to_bits(), only.to_bits(), "{xb:?} at θ = {theta}");
            }
        }
    }
}
