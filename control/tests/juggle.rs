//! The endurance mode: the rules on constructed runs (station, arena,
//! drops, unplanned contacts, each named with its body and time), and
//! 20 s of one quad with one ball, and of one quad with two, in the
//! nominal and a perturbed world; the several-ball windows.
//! These run the optimizer: use `--release`.

#[path = "../../trajopt/tests/common.rs"]
mod common;

use control::juggle::{apex, check_window, JuggleImpact};
use control::robustness::Plant;
use control::ReplanPath;
use control::{juggle, JuggleProblem, JuggleSettings, LoopSettings, RobustnessSettings};
use nalgebra::{Vector4, Vector6};
use sim::hybrid::{Body, Event, EventKind, SimLog};
use smallvec::smallvec;
use trajopt::{CollocationSettings, IpoptSettings, Task};

/// One quad hovering at (0, 0.5), one ball at rest at (0, 1.3), its
/// station (0, 1.3) ± 0.15.
fn one_quad_one_ball() -> Task {
    common::task(
        vec![(common::hover(0.0, 0.5), None)],
        vec![(
            Vector4::new(0.0, 1.3, 0.0, 0.0),
            common::goal(0.0, 1.3, 0.15),
        )],
        4.0,
    )
}

/// A log of `n` samples 0.01 s apart, the quad at `xq` and the ball at
/// `xb`, with `events`.
fn log(n: usize, xq: f64, xb: f64, events: Vec<Event>) -> SimLog {
    SimLog {
        t: (0..n).map(|k| k as f64 * 0.01).collect(),
        quads: vec![vec![Vector6::new(xq, 0.5, 0.0, 0.0, 0.0, 0.0); n]],
        inputs: vec![vec![nalgebra::Vector2::new(1.0, 1.0); n]],
        balls: vec![vec![Vector4::new(xb, 1.0, 0.0, 0.0); n]],
        events,
    }
}

/// A quad–ball impact at `t` sending the ball up at `(vx, vy)` from (0, 0.6).
fn hit(t: f64, vx: f64, vy: f64) -> Event {
    Event {
        t,
        kind: EventKind::QuadBall,
        bodies: smallvec![Body::Quad(0), Body::Ball(0)],
        pre: smallvec![
            smallvec![0.0, 0.5, 0.0, 0.0, 0.0, 0.0],
            smallvec![0.02, 0.6, 0.0, -3.0]
        ],
        post: smallvec![
            smallvec![0.0, 0.5, 0.0, 0.0, -0.1, 0.0],
            smallvec![0.02, 0.6, vx, vy]
        ],
        distance: 0.0,
    }
}

/// The station rule: an apex from `ball_post` inside the box holds, one
/// above it fails with the ball, the time and the apex; the impact is
/// recorded with its offset and apex either way.
#[test]
fn an_apex_outside_its_station_is_named() {
    let task = one_quad_one_ball();
    let g = task.model.world.gravity;
    // Rises 0.7 m: apex at 1.3, the station's centre.
    let vy = (2.0 * g * 0.7).sqrt();
    let mut impacts: Vec<JuggleImpact> = Vec::new();
    let ok = check_window(
        &task,
        &log(10, 0.0, 0.0, vec![hit(0.05, 0.0, vy)]),
        2.0,
        &[(0, 0)],
        [-3.0, 3.0],
        &mut impacts,
    );
    assert_eq!(ok, None);
    let a = impacts[0].apex.expect("rising");
    assert!(
        (a[1] - 1.3).abs() < 1e-9 && (a[0] - 0.02).abs() < 1e-12,
        "{a:?}"
    );
    assert!((impacts[0].offset - 0.02).abs() < 1e-12);
    assert!((impacts[0].t - 2.05).abs() < 1e-12);
    // Rises 1.0 m: apex at 1.6, 0.15 above the box.
    let vy = (2.0 * g * 1.0).sqrt();
    let bad = check_window(
        &task,
        &log(10, 0.0, 0.0, vec![hit(0.05, 0.0, vy)]),
        2.0,
        &[(0, 0)],
        [-3.0, 3.0],
        &mut impacts,
    );
    let (t, why) = bad.expect("fails");
    assert!((t - 2.05).abs() < 1e-12);
    assert_eq!(
        why,
        "ball 0's apex after its impact at t = 2.050 s, (0.020, 1.600), is outside its station (0.000 ± 0.150, 1.300 ± 0.150)"
    );
    assert_eq!(apex(&task.model.world, &[0.0, 1.0, 0.0, -1.0]), None);
}

/// A drop (a ground contact), an unplanned hit and a body outside the
/// arena each fail with the body and the time; the first one counts.
#[test]
fn drops_unplanned_hits_and_the_arena_are_named() {
    let task = one_quad_one_ball();
    let mut impacts = Vec::new();
    let ground = Event {
        t: 0.07,
        kind: EventKind::Ground,
        bodies: smallvec![Body::Ball(0)],
        pre: smallvec![smallvec![0.0, 0.05, 0.0, -4.0]],
        post: smallvec![smallvec![0.0, 0.05, 0.0, -4.0]],
        distance: 0.0,
    };
    let (t, why) = check_window(
        &task,
        &log(10, 0.0, 0.0, vec![ground]),
        10.0,
        &[(0, 0)],
        [-3.0, 3.0],
        &mut impacts,
    )
    .expect("a drop");
    assert!((t - 10.07).abs() < 1e-12);
    assert_eq!(why, "ball 0 touched the ground at t = 10.070 s");
    let vy = (2.0 * task.model.world.gravity * 0.7).sqrt();
    let twice = vec![hit(0.02, 0.0, vy), hit(0.06, 0.0, vy)];
    let (_, why) = check_window(
        &task,
        &log(10, 0.0, 0.0, twice),
        0.0,
        &[(0, 0)],
        [-3.0, 3.0],
        &mut impacts,
    )
    .expect("unplanned");
    assert_eq!(why, "unplanned contact of quad 0 and ball 0 at t = 0.060 s");
    let (t, why) = check_window(
        &task,
        &log(10, 0.0, 2.5, vec![]),
        1.0,
        &[(0, 0)],
        [-2.0, 2.0],
        &mut impacts,
    )
    .expect("outside");
    assert!((t - 1.0).abs() < 1e-12);
    assert_eq!(
        why,
        "ball 0 left the arena [-2, 2] at t = 1.000 s (x = 2.500)"
    );
}

/// `n` seconds of juggling `task` in `plant`.
fn run(task: &Task, plant: &Plant, n: f64) -> control::JuggleRun {
    let problem = JuggleProblem {
        task,
        plant,
        collocation: &CollocationSettings::default(),
        ipopt: &IpoptSettings::default(),
        settings: &LoopSettings::default(),
        // Not real time: the run must not depend on the machine's load
        // (`volley juggle` runs in real time; README: measured).
        juggle: &JuggleSettings {
            realtime: false,
            ..JuggleSettings::default()
        },
        duration: n,
        thin: 1,
    };
    juggle(&problem, &mut |_, _| {}).expect("runs")
}

/// Every apex, recomputed from each impact's `ball_post`, lies inside the
/// station, and the impacts come one per bounce.
fn check_held(task: &Task, r: &control::JuggleRun, min_impacts: usize) {
    assert!(r.completed(), "{:?} at {}", r.failure, r.held);
    assert!((r.held - 20.0).abs() < 1e-9);
    assert!(
        r.impacts.len() >= min_impacts,
        "{} impacts",
        r.impacts.len()
    );
    let station = &task.ball_goals[0];
    for m in &r.impacts {
        let a = apex(&task.model.world, &m.ball_post).expect("rising");
        assert!(
            station.margin(nalgebra::Vector2::new(a[0], a[1])) >= 0.0,
            "{m:?}"
        );
    }
    let ground = r
        .log
        .events
        .iter()
        .filter(|e| e.kind == EventKind::Ground)
        .count();
    assert_eq!(ground, 0);
}

/// 20 s hold in the world as given: a bounce every ~0.73 s (0.7 m down
/// from the station to the contact and back), so at least 25 impacts.
#[test]
fn one_quad_holds_one_ball_for_twenty_seconds() {
    let task = one_quad_one_ball();
    let r = run(&task, &Plant::nominal(&task), 20.0);
    check_held(&task, &r, 25);
}

/// The same in a world drawn per the default `[robustness]` (start σ 2 cm
/// and 5 cm/s, restitution σ 5 %, rotor noise σ 2 %): the first seed whose
/// ball is less elastic than planned (a draw above 1 is clamped to 1).
#[test]
fn one_quad_holds_one_ball_for_twenty_seconds_in_a_perturbed_world() {
    let task = one_quad_one_ball();
    let worlds = RobustnessSettings::default();
    let plant = (0..)
        .map(|k| Plant::perturbed(&Plant::nominal(&task), &worlds, worlds.trial_seed(k)))
        .find(|p| p.model.balls[0].restitution < 0.99)
        .expect("a lossy world");
    assert_ne!(plant.start, task.start);
    assert!(plant.thrust_noise.is_some());
    let r = run(&task, &plant, 20.0);
    check_held(&task, &r, 22);
}

/// One quad, two balls side by side (the stations 0.3 m apart, ball 1
/// half a bounce behind): `scenarios/juggle-one-quad-two-balls.toml`.
fn one_quad_two_balls() -> Task {
    common::task(
        vec![(common::hover(0.0, 0.5), None)],
        vec![
            (
                Vector4::new(-0.15, 1.3, 0.0, 0.0),
                common::goal(-0.15, 1.3, 0.15),
            ),
            (
                Vector4::new(0.15, 0.95, 0.0, 2.62),
                common::goal(0.15, 1.3, 0.15),
            ),
        ],
        4.0,
    )
}

/// Every apex from `ball_post` inside its own ball's station, no ground
/// or ball–ball event, the balls hit alternately and equally often.
fn check_held_many(task: &Task, r: &control::JuggleRun, min_each: usize) {
    assert!(r.completed(), "{:?} at {}", r.failure, r.held);
    for m in &r.impacts {
        let a = apex(&task.model.world, &m.ball_post).expect("rising");
        let station = &task.ball_goals[m.ball];
        assert!(
            station.margin(nalgebra::Vector2::new(a[0], a[1])) >= 0.0,
            "{m:?}"
        );
    }
    assert!(r.log.events.iter().all(|e| e.kind == EventKind::QuadBall));
    for j in 0..task.ball_goals.len() {
        let n = r.impacts.iter().filter(|m| m.ball == j).count();
        assert!(n >= min_each, "ball {j}: {n} impacts");
    }
    assert!(
        r.impacts.windows(2).all(|w| w[0].ball != w[1].ball),
        "one quad hits its two balls in turn"
    );
}

/// 20 s of two balls on one quad, in the world as given and in a
/// perturbed one: about 0.68 s per ball's bounce, so at least 25 each.
#[test]
fn one_quad_holds_two_balls_for_twenty_seconds() {
    let task = one_quad_two_balls();
    let r = run(&task, &Plant::nominal(&task), 20.0);
    check_held_many(&task, &r, 25);
    let worlds = RobustnessSettings::default();
    // The first world whose two balls are both less elastic than planned
    // (a draw above 1 is clamped to 1), and unequally.
    let plant = (0..)
        .map(|k| Plant::perturbed(&Plant::nominal(&task), &worlds, worlds.trial_seed(k)))
        .find(|p| p.model.balls.iter().all(|b| b.restitution < 0.99))
        .expect("a lossy world");
    assert_ne!(
        plant.model.balls[0].restitution,
        plant.model.balls[1].restitution
    );
    assert!(plant.thrust_noise.is_some());
    let r = run(&task, &plant, 20.0);
    check_held_many(&task, &r, 25);
    // Each window after the first is corrected to the measured state at
    // its own start, t = 0 (its plan prepared as the solve ahead), not
    // solved again at its first control step; most corrections are taken.
    let at_start = |w: &control::juggle::WindowPlan| {
        r.replans
            .iter()
            .find(|p| (p.t - w.t).abs() < 1e-9)
            .map(|p| p.path)
    };
    let paths: Vec<_> = r.windows.iter().skip(1).map(at_start).collect();
    assert!(paths.iter().all(Option::is_some), "{paths:?}");
    let taken = paths
        .iter()
        .filter(|p| **p == Some(ReplanPath::Sensitivity))
        .count();
    assert!(3 * taken >= paths.len(), "{taken} of {} taken", paths.len());
}

/// The several-ball windows: balls dealt to quads in blocks by x; a
/// window hits each ball at its arrival and ends before the first one
/// hit comes back down; a contact of the other ball than planned is
/// named as unplanned.
#[test]
fn several_ball_windows_deal_time_and_hits() {
    use control::juggle::many;
    let mut three = one_quad_two_balls();
    three.start.quads.push(common::hover(0.9, 0.5));
    three.model.quads.push(three.model.quads[0]);
    three.quad_goals.push(None);
    three.start.balls.push(Vector4::new(0.9, 1.2, 0.0, 0.0));
    three.model.balls.push(three.model.balls[0]);
    three.ball_goals.push(common::goal(0.9, 1.3, 0.15));
    assert_eq!(many::assignment(&three), vec![0, 0, 1]);
    // Mirrored (the second quad far left): the two balls near the first
    // quad stay with it, the far ball goes to the far quad.
    three.start.quads[1][0] = -0.9;
    three.start.balls[2][0] = -0.9;
    three.ball_goals[2].position[0] = -0.9;
    assert_eq!(many::assignment(&three), vec![0, 0, 1]);
    // The right quad nearer two stations of three: it takes those two.
    three.start.quads[0][0] = -0.6;
    three.start.quads[1][0] = 0.6;
    for (j, x) in [-0.6, 0.45, 0.75].into_iter().enumerate() {
        three.ball_goals[j].position[0] = x;
    }
    assert_eq!(many::assignment(&three), vec![0, 1, 1]);
    // Never more than ⌈balls / quads⌉ to one quad, however near.
    for (j, x) in [0.5, 0.55, 0.6].into_iter().enumerate() {
        three.ball_goals[j].position[0] = x;
    }
    assert_eq!(many::assignment(&three), vec![0, 1, 1]);
    let task = one_quad_two_balls();
    let j = JuggleSettings::default();
    let w = many::window_task(&task, &task.start, j.horizon, j.drift_speed);
    assert!(w.ball_goals.iter().all(|g| g.apex));
    let learned = many::Learned::default();
    let (impacts, end) =
        many::window_impacts(&w, &many::assignment(&task), &learned, j.horizon, j.knots)
            .expect("both balls");
    let arrivals = many::arrivals(&w, &[0, 0], &learned);
    assert_eq!(arrivals.len(), 2);
    assert_eq!((impacts[0].ball, impacts[1].ball), (0, 1));
    assert!(impacts[1].knot >= impacts[0].knot + 2);
    // Ball 0 falls from rest at 1.3 m; after its hit it is back a period
    // later; the window ends a margin before.
    let a0 = arrivals[0];
    let g = task.model.world.gravity;
    let fall = (2.0 * (1.3 - a0.contact) / g).sqrt();
    assert!((a0.t - fall).abs() < 1e-9);
    assert!((end - (a0.t + a0.period - many::RETURN_MARGIN)).abs() < 1e-9);
    assert!((a0.period - 2.0 * fall).abs() < 1e-9);
    // A hit of ball 1 where only ball 0's was planned.
    let vy = (2.0 * g * 0.7).sqrt();
    let mut other = hit(0.05, 0.0, vy);
    other.bodies = smallvec![Body::Quad(0), Body::Ball(1)];
    let mut impacts = Vec::new();
    let (_, why) = check_window(
        &task,
        &log(10, 0.0, 0.0, vec![other]),
        0.0,
        &[(0, 0)],
        [-3.0, 3.0],
        &mut impacts,
    )
    .expect("unplanned");
    assert_eq!(why, "unplanned contact of quad 0 and ball 1 at t = 0.050 s");
}
