//! Initial guesses: physics-based ([`initial_guess`]) or from the
//! sequencer's abstract solution ([`sequence_guess`]).
//!
//! The physics-based guess:
//!
//! 1. Knot times: each ball's first planned impact is anchored at the time
//!    its free flight from the start reaches the impacting quad's top face;
//!    after the anchors, steps are sized so that a bounce between two
//!    impacts of the same ball lasts about [`BOUNCE_TIME`]; then clipped to
//!    the step bounds and the duration window.
//! 2. Balls: exact ballistic arcs between consecutive waypoints (start,
//!    impact points, goal), with the post-impact velocity that carries the
//!    ball to the next waypoint on time. Impact points after the first are
//!    spread along the way to the goal.
//! 3. Quads: at each of their impacts, tilted so that the normal is along
//!    the ball's guessed velocity change (`|θ| ≤ pitch_max`), touching the
//!    ball centrally, with the normal velocity for which the reset gives the
//!    ball's guessed post-impact normal velocity; the post-impact states are
//!    the reset's. Between waypoints (start, impacts, goal): cubic Hermite
//!    positions with the pre/post velocities; at the other knots the pitch
//!    along the thrust the Hermite acceleration needs (clamped), its rate by
//!    central differences (zero at impacts, start and end), and equal rotor
//!    thrusts giving that acceleration along the normal (clamped). (The
//!    pitch jumps at impact knots leave θ̇ defects — inf_pr 20 at the
//!    guess vs 1.6 before — but the paper tasks solve in fewer iterations
//!    than with a smoothstep pitch; see issue 3.)
//!
//! Every contact offset starts at 0 (a pinned one at its value); for a
//! fixed sequence with free contacts, [`clearing_guess`] moves the free
//! ones where the guess keeps its clearance best. The
//! flights are [`sim::dynamics::ball_flight`], the contact geometry and the
//! reset [`sim`]'s.
//!
//! The guess from a [`crate::SequenceGuess`] (the sequencer's abstract solution)
//! is built the same way from its data instead of the physics rules: the
//! knot times put each impact knot at its impact time (equal steps between
//! consecutive impact knots, clipped to the step bounds and the duration
//! window); each ball flies exactly ballistically from its start to its
//! first impact and then from impact position to impact position (the
//! post-impact velocity that joins them on time; after its last impact,
//! the abstract post-impact velocity); each quad is placed under its ball
//! at the abstract pitch and contact offset (the offset clipped to the
//! contact mode), arriving with the abstract velocity; the post-impact
//! states are the reset's. The abstract quad position is not used: the
//! ball's flight, the pitch and the offset fix where the quad touches it,
//! so the guards hold at the guess even where the abstract model's contact
//! was approximate. Between impacts the quads follow the physics guess's
//! Hermite paths and thrusts.

use crate::layout::Layout;
use crate::problem::{CollocationSettings, ContactMode, ImpactGuess, Task};
use nalgebra::Vector2;
use sim::dynamics::{ball_flight, ball_time_to_height};
use sim::geometry::quad_axes;
use sim::{BallState, QuadState};

/// Nominal flight time between two impacts of one ball, s.
pub const BOUNCE_TIME: f64 = 0.8;

/// Knot times `t_0 = 0, …, t_N` of the guess.
pub fn knot_times(task: &Task, layout: &Layout, settings: &CollocationSettings) -> Vec<f64> {
    let n = layout.knots;
    let mut anchors: Vec<(usize, f64)> = vec![(0, 0.0)];
    let mut gaps = Vec::new();
    for j in 0..layout.balls {
        let mine: Vec<_> = layout.impacts.iter().filter(|m| m.ball == j).collect();
        if let Some(first) = mine.first() {
            let q = &task.model.quads[first.quad];
            let b = &task.model.balls[j];
            let y_hit = sim::geometry::contact_height(q, task.start.quads[first.quad][1], b);
            if let Some(t) = ball_time_to_height(&task.model.world, &task.start.balls[j], y_hit) {
                anchors.push((first.knot, t));
            }
        }
        for w in mine.windows(2) {
            gaps.push(w[1].knot - w[0].knot);
        }
    }
    gaps.sort_unstable();
    let gap = gaps.get(gaps.len() / 2).copied().unwrap_or((n / 3).max(1));
    let h_rest = (BOUNCE_TIME / gap as f64).clamp(settings.h_min, settings.h_max);
    anchors.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    spread(task, n, settings, &anchors, |k_last, t_last| {
        t_last + (n - k_last) as f64 * h_rest
    })
    .unwrap_or_else(|| (0..=n).map(|k| k as f64 * h_rest).collect())
}

/// Knot times through `anchors` (knot, time), sorted by knot and starting
/// at `(0, 0)`: anchors that leave feasible steps from the previous kept one
/// are kept (clipped), the end is `end(k_last, t_last)` clipped to the
/// duration window and the steps' bounds, times are linear in the knot
/// between anchors, and the whole is scaled into `duration_max` if the
/// anchors pushed it out.
fn spread(
    task: &Task,
    n: usize,
    settings: &CollocationSettings,
    anchors: &[(usize, f64)],
    end: impl Fn(usize, f64) -> f64,
) -> Option<Vec<f64>> {
    // Keep anchors that leave feasible steps between them.
    let mut kept: Vec<(usize, f64)> = vec![(0, 0.0)];
    for &(k, t) in anchors.iter().skip(1) {
        let Some(&(k0, t0)) = kept.last() else { break };
        if k > k0 {
            let dk = (k - k0) as f64;
            let t = t.clamp(t0 + dk * settings.h_min, t0 + dk * settings.h_max);
            kept.push((k, t));
        }
    }
    let &(k_last, t_last) = kept.last()?;
    let mut t_end = end(k_last, t_last);
    t_end = t_end.clamp(task.duration_min, task.duration_max);
    t_end = t_end.clamp(
        t_last + (n - k_last) as f64 * settings.h_min,
        t_last + (n - k_last) as f64 * settings.h_max,
    );
    if k_last < n {
        kept.push((n, t_end));
    }
    let mut times = vec![0.0; n + 1];
    for w in kept.windows(2) {
        let ((k0, t0), (k1, t1)) = (w[0], w[1]);
        for (k, t) in times.iter_mut().enumerate().take(k1 + 1).skip(k0) {
            *t = t0 + (t1 - t0) * (k - k0) as f64 / (k1 - k0) as f64;
        }
    }
    // Rescale into the duration window if the anchors pushed it out.
    let total = times[n];
    if total > task.duration_max && total > 0.0 {
        let s = task.duration_max / total;
        times.iter_mut().for_each(|t| *t *= s);
    }
    Some(times)
}

/// The state at time `t` of a flight from position `p` with velocity `v`.
fn ballistic(world: &sim::World, p: Vector2<f64>, v: Vector2<f64>, t: f64) -> [f64; 4] {
    let s = ball_flight(world, &BallState::new(p[0], p[1], v[0], v[1]), t);
    [s[0], s[1], s[2], s[3]]
}

/// The full initial point of the NLP (the physics-based guess), every
/// free contact offset at 0 (a pinned one at its value).
pub fn initial_guess(task: &Task, layout: &Layout, settings: &CollocationSettings) -> Vec<f64> {
    let offsets: Vec<f64> = layout
        .impacts
        .iter()
        .map(|imp| imp.offset.unwrap_or(0.0))
        .collect();
    guess_with_offsets(task, layout, settings, &offsets)
}

/// The physics-based guess with the quads touching their balls at
/// `offsets` (per impact of the layout, along the top face).
pub fn guess_with_offsets(
    task: &Task,
    layout: &Layout,
    settings: &CollocationSettings,
    offsets: &[f64],
) -> Vec<f64> {
    let n = layout.knots;
    let world = &task.model.world;
    let times = knot_times(task, layout, settings);
    let t_end = times[n];
    let mut x = steps(layout, &times);
    // Impact points, per impact index.
    let mut points = vec![Vector2::zeros(); layout.impacts.len()];
    for j in 0..layout.balls {
        let xb = task.start.balls[j];
        let mine = of_ball(layout, j);
        // Impact points: the first where the free flight is at its time, the
        // others spread in time between it and the goal.
        let p0 = Vector2::new(xb[0], xb[1]);
        let v0 = Vector2::new(xb[2], xb[3]);
        let goal = task.ball_goals[j].position;
        for (idx, &m) in mine.iter().enumerate() {
            let imp = layout.impacts[m];
            let tm = times[imp.knot];
            points[m] = if idx == 0 {
                let s = ballistic(world, p0, v0, tm);
                Vector2::new(s[0], s[1])
            } else {
                let q = &task.model.quads[imp.quad];
                let t1 = times[layout.impacts[mine[0]].knot];
                let frac = ((tm - t1) / (t_end - t1).max(1e-9)).clamp(0.0, 1.0);
                let x1 = points[mine[0]][0];
                let y_q = quad_height(task, imp.quad, tm / t_end.max(1e-9));
                Vector2::new(
                    x1 + frac * (goal[0] - x1),
                    sim::geometry::contact_height(q, y_q, &task.model.balls[j]),
                )
            };
        }
        ball_arcs(task, layout, &times, j, &points, Last::ToGoal, &mut x);
    }
    // Quads: waypoints at their impacts, consistent with the reset.
    let poses: Vec<Pose> = layout
        .impacts
        .iter()
        .enumerate()
        .map(|(m, imp)| Pose {
            theta: None,
            offset: offsets.get(m).copied().unwrap_or(imp.offset.unwrap_or(0.0)),
            velocity: None,
        })
        .collect();
    for i in 0..layout.quads {
        quad_guess(task, layout, &times, i, &poses, &mut x);
    }
    x
}

/// The initial point from the sequencer's abstract solution (see the
/// module documentation): `guesses[m]` is the abstract impact of the
/// layout's impact `m` (the layout's knot order), `final_time` the
/// abstract final time.
pub fn sequence_guess(
    task: &Task,
    layout: &Layout,
    settings: &CollocationSettings,
    guesses: &[ImpactGuess],
    final_time: f64,
) -> Vec<f64> {
    let n = layout.knots;
    // Knot times: the impact knots at their times (the mean where several
    // impacts share a knot).
    let mut anchors: Vec<(usize, f64)> = vec![(0, 0.0)];
    for (imp, guess) in layout.impacts.iter().zip(guesses) {
        match anchors.last_mut() {
            Some((k, t)) if *k == imp.knot && *k > 0 => *t = 0.5 * (*t + guess.t),
            _ => anchors.push((imp.knot, guess.t)),
        }
    }
    let times = spread(task, n, settings, &anchors, |_, _| final_time).unwrap_or_else(|| {
        let h = (final_time / n as f64).clamp(settings.h_min, settings.h_max);
        (0..=n).map(|k| k as f64 * h).collect()
    });
    let mut x = steps(layout, &times);
    let world = &task.model.world;
    for j in 0..layout.balls {
        let mine = of_ball(layout, j);
        let xb = task.start.balls[j];
        let (p0, v0) = (Vector2::new(xb[0], xb[1]), Vector2::new(xb[2], xb[3]));
        // The first impact where the free flight is; the others where the
        // abstract solution has them.
        let mut points: Vec<Vector2<f64>> = guesses.iter().map(|g| g.ball_position).collect();
        if let Some(&m) = mine.first() {
            let s = ballistic(world, p0, v0, times[layout.impacts[m].knot]);
            points[m] = Vector2::new(s[0], s[1]);
        }
        let last = mine.last().map_or(Last::ToGoal, |&m| {
            Last::Velocity(guesses[m].ball_velocity_after)
        });
        ball_arcs(task, layout, &times, j, &points, last, &mut x);
    }
    let poses: Vec<Pose> = layout
        .impacts
        .iter()
        .zip(guesses)
        .map(|(imp, guess)| {
            let q = &task.model.quads[imp.quad];
            let offset = match (imp.offset, settings.contact) {
                (Some(s), _) => s,
                (None, ContactMode::Center) => 0.0,
                (None, ContactMode::Free) => {
                    let s = (q.half_width - settings.contact_margin).max(0.0);
                    guess.offset.clamp(-s, s)
                }
            };
            Pose {
                theta: Some(guess.pitch.clamp(-q.pitch_max, q.pitch_max)),
                offset,
                velocity: Some(guess.quad_velocity),
            }
        })
        .collect();
    for i in 0..layout.quads {
        quad_guess(task, layout, &times, i, &poses, &mut x);
    }
    x
}

/// A decision vector of the layout's length with the steps of `times`.
fn steps(layout: &Layout, times: &[f64]) -> Vec<f64> {
    let mut x = vec![0.0; layout.len()];
    for k in 0..layout.knots {
        x[layout.step(k)] = times[k + 1] - times[k];
    }
    x
}

/// The impacts of ball `j`, in knot order.
fn of_ball(layout: &Layout, j: usize) -> Vec<usize> {
    (0..layout.impacts.len())
        .filter(|&m| layout.impacts[m].ball == j)
        .collect()
}

/// How a ball's flight after its last impact is guessed.
enum Last {
    /// The velocity that carries it to its goal at the final time.
    ToGoal,
    /// This velocity.
    Velocity(Vector2<f64>),
}

/// Fills ball `j`'s knot states and post-impact states: exact flights from
/// its start, then from each impact point (`points`, per impact) with the
/// velocity that reaches the next impact point on time, and after the last
/// impact per `last`.
fn ball_arcs(
    task: &Task,
    layout: &Layout,
    times: &[f64],
    j: usize,
    points: &[Vector2<f64>],
    last: Last,
    x: &mut [f64],
) {
    let n = layout.knots;
    let world = &task.model.world;
    let g = world.gravity;
    let xb = task.start.balls[j];
    let mine = of_ball(layout, j);
    let p0 = Vector2::new(xb[0], xb[1]);
    let v0 = Vector2::new(xb[2], xb[3]);
    let goal = task.ball_goals[j].position;
    // Arcs: (start knot, start position, start velocity, post-impact slot).
    let mut arcs: Vec<Arc> = vec![(0, p0, v0, None)];
    for (idx, &m) in mine.iter().enumerate() {
        let k = layout.impacts[m].knot;
        let v = match (mine.get(idx + 1), &last) {
            (Some(&m2), _) => {
                let k_next = layout.impacts[m2].knot;
                arc_velocity(g, points[m], points[m2], times[k_next] - times[k])
            }
            (None, Last::ToGoal) if task.ball_goals[j].apex => apex_velocity(g, points[m], goal),
            (None, Last::ToGoal) => arc_velocity(g, points[m], goal, times[n] - times[k]),
            (None, Last::Velocity(v)) => *v,
        };
        arcs.push((k, points[m], v, Some(m)));
    }
    for (a, &(k0, p, v, post)) in arcs.iter().enumerate() {
        let k1 = arcs.get(a + 1).map_or(n, |next| next.0);
        if let Some(m) = post {
            let at = layout.post(m) + 6;
            x[at..at + 4].copy_from_slice(&[p[0], p[1], v[0], v[1]]);
        }
        let first = if k0 == 0 { 0 } else { k0 + 1 };
        for k in first..=k1 {
            let s = ballistic(world, p, v, times[k] - times[k0]);
            let at = layout.ball_x(k, j);
            x[at..at + 4].copy_from_slice(&s);
        }
    }
}

/// A ballistic arc of the guess: start knot, start position, start
/// velocity, and the impact whose post-impact state it starts from.
type Arc = (usize, Vector2<f64>, Vector2<f64>, Option<usize>);

/// A quad's pose at one of its impacts.
#[derive(Debug, Clone, Copy)]
struct Pose {
    /// Pitch; `None`: the normal along the ball's velocity change.
    theta: Option<f64>,
    /// Contact offset along the top face.
    offset: f64,
    /// Velocity before the impact; `None`: the secant's tangential part and
    /// the normal part for which the reset gives the ball's guessed
    /// post-impact normal velocity.
    velocity: Option<Vector2<f64>>,
}

fn quad_height(task: &Task, i: usize, frac: f64) -> f64 {
    let y0 = task.start.quads[i][1];
    let y1 = task.quad_goals[i].map_or(y0, |g| g[1]);
    y0 + (y1 - y0) * frac.clamp(0.0, 1.0)
}

/// The velocity from `from` whose flight has its apex at `apex` (at
/// least 0.1 m up: a rise of at least that).
fn apex_velocity(g: f64, from: Vector2<f64>, apex: Vector2<f64>) -> Vector2<f64> {
    let vy = (2.0 * g * (apex[1] - from[1]).max(0.1)).sqrt();
    Vector2::new((apex[0] - from[0]) * g / vy, vy)
}

fn arc_velocity(g: f64, from: Vector2<f64>, to: Vector2<f64>, dt: f64) -> Vector2<f64> {
    let dt = dt.max(1e-6);
    Vector2::new(
        (to[0] - from[0]) / dt,
        (to[1] - from[1] + 0.5 * g * dt * dt) / dt,
    )
}

/// A waypoint of a quad's guessed path.
struct Waypoint {
    t: f64,
    p: Vector2<f64>,
    theta: f64,
    /// Velocity arriving (pre-impact) and leaving (post-impact).
    v_in: Vector2<f64>,
    v_out: Vector2<f64>,
}

/// Cubic Hermite basis values, first and second derivatives (per unit `s`).
pub(crate) fn hermite(s: f64) -> ([f64; 4], [f64; 4], [f64; 4]) {
    let (s2, s3) = (s * s, s * s * s);
    (
        [
            2.0 * s3 - 3.0 * s2 + 1.0,
            s3 - 2.0 * s2 + s,
            -2.0 * s3 + 3.0 * s2,
            s3 - s2,
        ],
        [
            6.0 * s2 - 6.0 * s,
            3.0 * s2 - 4.0 * s + 1.0,
            -6.0 * s2 + 6.0 * s,
            3.0 * s2 - 2.0 * s,
        ],
        [
            12.0 * s - 6.0,
            6.0 * s - 4.0,
            -12.0 * s + 6.0,
            6.0 * s - 2.0,
        ],
    )
}

/// Fills quad `i`'s knot states, inputs and post-impact states (and the
/// post-impact states of the balls it hits, and its impacts' offsets) into
/// `x`, its impacts at `poses` (per impact). The balls' knot and
/// post-impact states must already be filled.
fn quad_guess(
    task: &Task,
    layout: &Layout,
    times: &[f64],
    i: usize,
    poses: &[Pose],
    x: &mut [f64],
) {
    let n = layout.knots;
    let q = &task.model.quads[i];
    let g = task.model.world.gravity;
    let start = task.start.quads[i];
    let t_end = times[n];
    let mine: Vec<usize> = (0..layout.impacts.len())
        .filter(|&m| layout.impacts[m].quad == i)
        .collect();
    let mut way = vec![Waypoint {
        t: 0.0,
        p: Vector2::new(start[0], start[1]),
        theta: start[2],
        v_in: Vector2::new(start[3], start[4]),
        v_out: Vector2::new(start[3], start[4]),
    }];
    // Pose at each impact: the given pitch, or the normal along the ball's
    // velocity change; touching the ball at the offset.
    for &m in &mine {
        let imp = layout.impacts[m];
        let b = &task.model.balls[imp.ball];
        let pre = layout.ball_x(imp.knot, imp.ball);
        let post = layout.post(m) + 6;
        let theta = poses[m].theta.unwrap_or_else(|| {
            let dv = Vector2::new(x[post + 2] - x[pre + 2], x[post + 3] - x[pre + 3]);
            let theta = if dv.norm() > 1e-9 {
                (-dv[0]).atan2(dv[1])
            } else {
                0.0
            };
            theta.clamp(-q.pitch_max, q.pitch_max)
        });
        let (ex, normal) = quad_axes(theta);
        let pb = Vector2::new(x[pre], x[pre + 1]);
        x[layout.offset(m)] = poses[m].offset;
        way.push(Waypoint {
            t: times[imp.knot],
            p: pb - normal * sim::geometry::contact_gap(q, b) - ex * poses[m].offset,
            theta,
            v_in: Vector2::zeros(),
            v_out: Vector2::zeros(),
        });
    }
    let (end_p, end_theta, end_v) = match task.quad_goals[i] {
        Some(gq) => (
            Vector2::new(gq[0], gq[1]),
            gq[2],
            Vector2::new(gq[3], gq[4]),
        ),
        None => (way[way.len() - 1].p, 0.0, Vector2::zeros()),
    };
    if t_end > way[way.len() - 1].t + 1e-12 || way.len() == 1 {
        way.push(Waypoint {
            t: t_end.max(way[way.len() - 1].t + 1e-9),
            p: end_p,
            theta: end_theta,
            v_in: end_v,
            v_out: end_v,
        });
    }
    // Velocities at the impacts: tangential from the neighbouring waypoints,
    // normal such that the central reset yields the ball's guessed post-impact
    // normal velocity; the post-impact states are the reset's.
    for (w, &m) in mine.iter().enumerate() {
        let a = w + 1;
        let imp = layout.impacts[m];
        let b = &task.model.balls[imp.ball];
        let (prev, next) = (&way[a - 1], &way[(a + 1).min(way.len() - 1)]);
        let secant = (next.p - prev.p) / (next.t - prev.t).max(1e-9);
        let (ex, normal) = sim::geometry::quad_axes(way[a].theta);
        let pre = layout.ball_x(imp.knot, imp.ball);
        let post = layout.post(m);
        let vb_pre = Vector2::new(x[pre + 2], x[pre + 3]);
        let vb_post = Vector2::new(x[post + 8], x[post + 9]);
        let (mb, mq) = (b.mass, q.mass);
        let vqn = ((mb + mq) * vb_post.dot(&normal) - (mb - mq) * vb_pre.dot(&normal)) / (2.0 * mq);
        let vq = poses[m]
            .velocity
            .unwrap_or_else(|| ex * secant.dot(&ex) + normal * vqn);
        let xq = QuadState::from([way[a].p[0], way[a].p[1], way[a].theta, vq[0], vq[1], 0.0]);
        let xb = sim::BallState::from_column_slice(&x[pre..pre + 4]);
        let (q_post, b_post) = sim::reset::quad_ball_face_reset(q, b, &xq, &xb);
        x[post..post + 6].copy_from_slice(q_post.as_slice());
        x[post + 6..post + 10].copy_from_slice(b_post.as_slice());
        way[a].v_in = vq;
        way[a].v_out = Vector2::new(q_post[3], q_post[4]);
    }
    // Knots: Hermite positions; pitch along the thrust the acceleration
    // needs (the impact pitch at impact knots); thrust of the acceleration.
    let mut seg = 0;
    let mut theta = vec![0.0; n + 1];
    let mut accel = vec![Vector2::zeros(); n + 1];
    for k in 0..=n {
        let t = times[k];
        while seg + 2 < way.len() && t > way[seg + 1].t {
            seg += 1;
        }
        let (wa, wb) = (&way[seg], &way[(seg + 1).min(way.len() - 1)]);
        let dt = (wb.t - wa.t).max(1e-9);
        let sv = ((t - wa.t) / dt).clamp(0.0, 1.0);
        let (h0, h1, h2) = hermite(sv);
        let comb = |h: &[f64; 4]| {
            wa.p * h[0] + wa.v_out * (dt * h[1]) + wb.p * h[2] + wb.v_in * (dt * h[3])
        };
        let p = comb(&h0);
        let v = comb(&h1) / dt;
        accel[k] = comb(&h2) / (dt * dt) + Vector2::new(0.0, g);
        theta[k] = (-accel[k][0])
            .atan2(accel[k][1])
            .clamp(-q.pitch_max, q.pitch_max);
        if layout.quad_impact(k, i).is_some() {
            theta[k] = wb.theta;
        }
        if k == 0 {
            theta[k] = start[2];
        }
        if k == n {
            theta[k] = end_theta;
        }
        let at = layout.quad_x(k, i);
        x[at..at + 5].copy_from_slice(&[p[0], p[1], theta[k], v[0], v[1]]);
    }
    for k in 0..=n {
        let at = layout.quad_x(k, i);
        let omega = if k == 0 || k == n || layout.quad_impact(k, i).is_some() {
            0.0
        } else {
            (theta[k + 1] - theta[k - 1]) / (times[k + 1] - times[k - 1]).max(1e-9)
        };
        x[at + 5] = omega;
        let (_, normal) = sim::geometry::quad_axes(theta[k]);
        let thrust = q.mass * accel[k].dot(&normal);
        let u = layout.quad_u(k, i);
        x[u] = (0.5 * thrust).clamp(0.0, q.thrust_max);
        x[u + 1] = (0.5 * thrust).clamp(0.0, q.thrust_max);
    }
}

/// Offsets tried for each free contact by [`clearing_guess`], as fractions
/// of the face's usable half-width (`half_width − contact_margin`): the
/// centre first, so that it is kept unless another clears more.
const OFFSET_TRIES: [f64; 5] = [0.0, -1.0, 1.0, -0.5, 0.5];

/// The physics-based guess whose free contact offsets clear the most
/// (with [`ContactMode::Free`]; otherwise [`initial_guess`]): one pass over
/// the free impacts in knot order, each trying the offsets of
/// `OFFSET_TRIES` with the others fixed, keeping the one with the least
/// total shortfall `Σ max(0, −slack)` over `candidates` (the clearance
/// groups' closest approach along the guess, [`crate::clearance::approach`];
/// the centre unless another is strictly better). A ball that two impacts
/// of one quad, or two balls falling side by side, would meet in its
/// centre is thereby met off-centre from the start, where the central guess
/// has the quad's rectangle through the other ball.
pub fn clearing_guess(
    task: &Task,
    layout: &Layout,
    settings: &CollocationSettings,
    candidates: &[crate::clearance::Group],
) -> Vec<f64> {
    let mut offsets: Vec<f64> = layout
        .impacts
        .iter()
        .map(|imp| imp.offset.unwrap_or(0.0))
        .collect();
    let free: Vec<usize> = (0..layout.impacts.len())
        .filter(|&m| layout.impacts[m].offset.is_none())
        .collect();
    let x = guess_with_offsets(task, layout, settings, &offsets);
    if settings.contact != ContactMode::Free || free.is_empty() || candidates.is_empty() {
        return x;
    }
    let shortfall = |x: &[f64]| -> f64 {
        candidates
            .iter()
            .map(|g| {
                let a = crate::clearance::approach(task, &layout.impacts, settings, layout, x, g);
                (-a.slack).max(0.0)
            })
            .sum()
    };
    let mut best = (shortfall(&x), x);
    if best.0 <= 0.0 {
        return best.1;
    }
    for &m in &free {
        let q = &task.model.quads[layout.impacts[m].quad];
        let reach = (q.half_width - settings.contact_margin).max(0.0);
        let mut chosen = offsets[m];
        for frac in OFFSET_TRIES {
            let offset = frac * reach;
            if offset == chosen {
                continue;
            }
            offsets[m] = offset;
            let x = guess_with_offsets(task, layout, settings, &offsets);
            let short = shortfall(&x);
            if short < best.0 - 1e-9 {
                best = (short, x);
                chosen = offset;
            }
        }
        offsets[m] = chosen;
        if best.0 <= 0.0 {
            break;
        }
    }
    best.1
}
