//! Clearance: what the plan keeps apart besides its planned impacts (the
//! "negative guards" of balls, and quad–quad separation).
//!
//! # Rows: one separating line per pair and knot interval
//!
//! For two convex bodies `A`, `B` at one instant, `dist(A, B) ≥ c` if and
//! only if some unit direction `a = (cos φ, sin φ)` has
//! `min_{y ∈ B} a·y − max_{y ∈ A} a·y ≥ c` (the signed distance of convex
//! sets is the best such gap). For a disc the minimum is `a·p − R`; for a
//! rectangle the maximum is over its four corners ([`quad_corners_generic`]
//! of `sim::geometry`). So the exact distance is replaced by one angle `φ`
//! per pair and interval and smooth rows (products of `cos φ`, `sin φ` with
//! positions and the corners' `cos θ`, `sin θ`), instead of the signed
//! distance itself, which switches between its corner and face formulas and
//! is a `max` inside the rectangle. The rows are exact: they are feasible
//! for some `φ` exactly when the distance is at least the margin.
//!
//! Using *one* line for a whole interval `[t_k, t_{k+1}]` makes the motion
//! between the samples a question of curvature only, not of speed: for a
//! fixed `a`, each row is a scalar function `f(t)` along the motion, and if
//! `f ≥ m + A τ²/8` at samples `τ` apart and `f'' ≤ A` in between, then
//! `f ≥ m` throughout (a function lies at most `A τ²/8` below its chord).
//! A sampled distance would instead need a bound on the relative speed:
//! balls crossing at 5 m/s move 12 cm between the samples of an 0.05 s step.
//!
//! * **Ball–ball** (`balls a < b`, margin `clearance`): in relative
//!   coordinates `P = p_b − p_a` the motion between knots is a straight line
//!   (both balls are ballistic: gravity cancels), so two rows at the
//!   interval's ends, `a·P − (R_a + R_b + clearance) ≥ 0`, are exact for
//!   the whole interval.
//! * **Quad–ball** (margin `clearance`): `a·(p_b − corner_c) − R −
//!   clearance − A h²/32 ≥ 0` for the four corners at the knots and the
//!   Hermite–Simpson midpoint (samples `τ = h/2` apart, hence `A τ²/8 = A
//!   h²/32`). Along the motion `f'' = a·(p̈_b − p̈_q − d²/dt² (R(θ) c))`:
//!   gravity cancels, the quad's thrust acceleration is `(u1 + u2)/m_q`
//!   along `n`, and the corner turns with `θ̈ = r (u1 − u2)/I_q`, so over
//!   `0 ≤ u ≤ thrust_max` ([`curvature_bound`])
//!   `A = max(2 u_max/m_q, u_max/m_q + ρ r u_max/I_q)`, `ρ` the half-diagonal
//!   (110.7 m/s² for the default quad: 1.2 cm at `h = 0.05 s`, 2.8 cm at
//!   `h_max = 0.08 s`). The centripetal term `ρ θ̇²` has no bound in the
//!   task (the plan does not bound `θ̇`) and is left out: the paper and
//!   clearance scenarios' plans peak at 2.3–5.8 rad/s, where it is at most
//!   8.5 m/s² (8 % of `A`, under 0.7 mm at `h = 0.05 s`); the clearance
//!   itself covers it.
//! * **Quad–quad** (margin `quad_separation`, replacing the seed's elliptic
//!   surrogate on the centres): a line `a·y = β` with two variables
//!   `(φ, β)`; every corner of quad `a` has `β − a·corner ≥
//!   quad_separation/2 + A' h²/32` and every corner of quad `b` has
//!   `a·corner − β ≥` the same, at the knots and the midpoint; per side
//!   `A' = A + g` (gravity does not cancel against a fixed line). Pitched
//!   rectangles, exactly; no knot-only test.
//!
//! The samples are the plan's own: the knot values (the post-impact state
//! where the interval starts at the body's impact) and the Hermite–Simpson
//! midpoint `q_m = (q_k + q_{k+1})/2 + h (q̇_k − q̇_{k+1})/8` of each
//! position and pitch, which is the cubic's value there. The bound holds for
//! the motion under the dynamics and the input bounds; the plan's samples
//! are the collocation's approximation of that motion.
//!
//! # Near a planned impact
//!
//! At its planned impact a ball touches its quad, so the rows of that quad
//! and ball on the two intervals that end or start at the impact knot are
//! left out; on the next interval either side (`k − 2` and `k + 1`) their
//! margin is 0 instead of `clearance` (the line and the bound `A h²/32`
//! remain: the bodies still may not touch there). The impact's own guards
//! (contact on the face, approach speed) govern the impact itself. Every
//! other quad keeps its full clearance from the ball, at the impact too.
//! A pair that starts nearer than its margin and bound (at `h_max`) is
//! treated alike, as after an impact at knot 0: a re-plan starts right
//! after the impact that triggered it, with its ball still on the quad.
//!
//! # Which pairs get rows
//!
//! An outer loop ([`crate::optimize::optimize_from`]), not reachability:
//! over a task's duration any ball can reach any quad, so reachability from
//! the task's bounds prunes almost nothing. A pair and interval's group is
//! judged by its *slack*: the pair's exact distance along the plan
//! (`sim::geometry`'s signed distances at nine points of the interval, the
//! ball on its exact flight and the quad on its cubic; the closest approach
//! in closed form for two balls) minus the group's margin and bound. The
//! first problem has, for every pair with a negative slack at the starting
//! point, that pair's groups with a slack below [`ACTIVATION_BAND`]. After
//! each solve the groups outside the problem are checked; if one has a
//! negative slack, every group below the band is added and the problem is
//! solved again from the last point (its multipliers kept, the new rows'
//! set to 0). Groups are only ever added (the rows of every round are
//! kept). The rounds run under the solve's time budget (IPOPT's wall-clock
//! deadline, shared by all of them; [`MAX_ROUNDS`] only without one).
//! When no pair comes near, the problem is the one without clearance, row
//! for row (the paper tasks: no group at all).
//!
//! A fixed sequence planned from the physics guess that this pass does not
//! leave clean (a round that does not converge, or a shortfall at the end)
//! gets a second pass: from the guess again (with free contacts, the one
//! whose offsets clear best, [`crate::guess::clearing_guess`]), with every
//! group of the first pass and every group whose pair comes within the band
//! of its margin along the guess (a quad and ball planned to touch only if
//! in conflict there), each line along the pair's separating direction at
//! the guess, and a continuation of the margins from a quarter of the asked
//! ones up ([`crate::optimize::CONTINUATION`]). A plan that is still short
//! is reported as such: status `clearance_unmet`
//! ([`crate::SolveStatus::ClearanceUnmet`]), never `solved`.
//!
//! Seeding the first pass from the starting point only the pairs in
//! conflict there keeps the groups that are near but satisfied out of the
//! problem (at the physics guess a falling ball is always near its server
//! before their impact); adding every near group once a pair is violated
//! saves solves (the band: 0.05 m took a quad swap 3 solves and 286
//! iterations, 0.1 m 2 and 141). Seeding every near group from the guess
//! in the first pass was measured worse: clearance-rotation then went to
//! another local optimum, whose second round failed in restoration (288
//! iterations and 8.8 s, clearance unmet, against 41 and 0.25 s); so the
//! band's seeding is the second pass's, for sequences the first leaves
//! short (a rotation whose third lob is at knot 13: the first pass fails in
//! restoration, the second is clean).

use crate::problem::{CollocationSettings, Impact, Task};
use serde::{Deserialize, Serialize};
use sim::geometry::{ball_ball, quad_ball, quad_quad};
use sim::QuadParams;

mod approach;
mod rows;

pub use approach::{approach, init_line, Approach};
pub(crate) use rows::{samples, Sample};

/// How close (m) a pair may come to its margin plus bound before its group
/// is added (see the module documentation).
pub const ACTIVATION_BAND: f64 = 0.1;

/// Most solves of one optimization without a time budget (IPOPT's
/// `ipopt_max_cpu_time` unset); with one, the rounds run until the plan is
/// clean or the budget is spent.
pub const MAX_ROUNDS: usize = 30;

/// Points per interval at which the outer loop checks a pair's distance.
pub(super) const CHECK_POINTS: usize = 9;

/// Two bodies that the plan keeps apart: the simulator's pair type; the
/// ground variants never form a clearance group (the ground is kept by
/// bounds and rows of its own), and count as no rows where a match must
/// name them.
pub use sim::geometry::Pair;

/// The clearance rows of one pair on one knot interval, with their
/// separating line (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Group {
    /// The bodies.
    pub pair: Pair,
    /// The knot interval `k` (from knot `k` to knot `k + 1`).
    pub interval: usize,
}

impl Group {
    /// Line variables: `φ`, and `β` for two quads.
    pub fn lines(&self) -> usize {
        match self.pair {
            Pair::QuadQuad { .. } => 2,
            _ => 1,
        }
    }

    /// Rows: quad–ball 12 (3 samples × 4 corners), ball–ball 2 (the
    /// interval's ends), quad–quad 24 (2 quads × 3 samples × 4 corners).
    pub fn rows(&self) -> usize {
        match self.pair {
            Pair::QuadBall { .. } => 12,
            Pair::BallBall { .. } => 2,
            Pair::QuadQuad { .. } => 24,
            Pair::QuadGround { .. } | Pair::BallGround { .. } => 0,
        }
    }

    /// The group in words, e.g. "clearance of ball 0 and quad 1 between
    /// knots 37 and 38".
    pub fn describe(&self) -> String {
        let k = self.interval;
        format!("{} between knots {k} and {}", self.what(), k + 1)
    }

    fn what(&self) -> String {
        let what = match self.pair {
            Pair::QuadQuad { .. } => "separation",
            _ => "clearance",
        };
        format!("{what} of {}", self.pair.describe())
    }

    /// Row `r` in words, e.g. "clearance of ball 0 and quad 1 at knot 37".
    pub fn describe_row(&self, r: usize) -> String {
        let k = self.interval;
        // Sample 0: knot k, 1: the midpoint, 2: knot k + 1.
        let sample = match self.pair {
            Pair::QuadBall { .. } => r / 4,
            Pair::BallBall { .. } => 2 * r,
            Pair::QuadQuad { .. } => (r % 12) / 4,
            Pair::QuadGround { .. } | Pair::BallGround { .. } => 0,
        };
        let at = match sample {
            0 => format!("at knot {k}"),
            1 => format!("between knots {k} and {}", k + 1),
            _ => format!("at knot {}", k + 1),
        };
        format!("{} {at}", self.what())
    }
}

/// Upper bound on the second time derivative of a quad corner's
/// projection, relative to a ball, over the input bounds (see the module
/// documentation): `max(2 u_max/m, u_max/m + ρ r u_max/I)`, m/s².
pub fn curvature_bound(q: &QuadParams) -> f64 {
    let rho = q.half_width.hypot(q.half_height);
    let u = q.thrust_max;
    (2.0 * u / q.mass).max(u / q.mass + rho * q.arm * u / q.inertia)
}

/// The margin of a group's rows (m): `clearance`, `quad_separation`, or 0
/// next to the pair's planned impacts; `None` when its rows are left out
/// (at its planned impacts, or the kind is switched off). A pair that
/// starts nearer than its margin and bound (a re-plan's start just after
/// an impact, or bodies placed close) is treated as after an impact at
/// knot 0: its first interval is left out, its second has margin 0.
pub fn margin(
    task: &Task,
    impacts: &[Impact],
    settings: &CollocationSettings,
    group: &Group,
) -> Option<f64> {
    let k = group.interval;
    let full = match group.pair {
        Pair::BallBall { .. } | Pair::QuadBall { .. } => settings.clearance,
        Pair::QuadQuad { .. } => settings.quad_separation,
        // The ground is kept by bounds and rows of its own.
        Pair::QuadGround { .. } | Pair::BallGround { .. } => return None,
    };
    if full <= 0.0 {
        return None;
    }
    // Knots at which the pair touches: its planned impacts, and knot 0 if
    // it starts near.
    let mut touching: Vec<usize> = Vec::new();
    if let Pair::QuadBall { quad, ball } = group.pair {
        touching.extend(
            impacts
                .iter()
                .filter(|i| i.quad == quad && i.ball == ball)
                .map(|i| i.knot),
        );
    }
    let h = settings.h_max;
    if start_distance(task, &group.pair) < full + bound(task, &group.pair, h) {
        touching.push(0);
    }
    let mut m = full;
    for knot in touching {
        if k + 1 == knot || k == knot {
            return None;
        }
        if k + 2 == knot || k == knot + 1 {
            m = 0.0;
        }
    }
    Some(m)
}

/// The pair's exact signed distance at the task's start, m.
fn start_distance(task: &Task, pair: &Pair) -> f64 {
    let (model, start) = (&task.model, &task.start);
    match *pair {
        Pair::QuadBall { quad, ball } => {
            quad_ball(
                &model.quads[quad],
                &start.quads[quad],
                &model.balls[ball],
                &start.balls[ball],
            )
            .distance
        }
        Pair::BallBall { a, b } => {
            ball_ball(
                &model.balls[a],
                &start.balls[a],
                &model.balls[b],
                &start.balls[b],
            )
            .distance
        }
        Pair::QuadQuad { a, b } => {
            quad_quad(
                &model.quads[a],
                &start.quads[a],
                &model.quads[b],
                &start.quads[b],
            )
            .distance
        }
        Pair::QuadGround { .. } | Pair::BallGround { .. } => f64::INFINITY,
    }
}

/// A pair's bound `A h²/32` (summed over both sides for two quads), m.
pub(super) fn bound(task: &Task, pair: &Pair, h: f64) -> f64 {
    let coef = match *pair {
        Pair::BallBall { .. } => 0.0,
        Pair::QuadBall { quad, .. } => bound_coefficient(task, pair, quad),
        Pair::QuadQuad { a, b } => {
            bound_coefficient(task, pair, a) + bound_coefficient(task, pair, b)
        }
        Pair::QuadGround { .. } | Pair::BallGround { .. } => 0.0,
    };
    coef * h * h
}

/// Every group that may get rows, in a fixed order: per interval, the
/// quad–ball pairs, the ball pairs, the quad pairs.
pub fn candidates(task: &Task, impacts: &[Impact], settings: &CollocationSettings) -> Vec<Group> {
    let (nq, nb) = (task.model.quads.len(), task.model.balls.len());
    let mut out = Vec::new();
    for interval in 0..settings.knots {
        let mut push = |pair| {
            let g = Group { pair, interval };
            if margin(task, impacts, settings, &g).is_some() {
                out.push(g);
            }
        };
        for quad in 0..nq {
            for ball in 0..nb {
                push(Pair::QuadBall { quad, ball });
            }
        }
        for a in 0..nb {
            for b in a + 1..nb {
                push(Pair::BallBall { a, b });
            }
        }
        for a in 0..nq {
            for b in a + 1..nq {
                push(Pair::QuadQuad { a, b });
            }
        }
    }
    out
}

/// The `A h²/32` coefficient of a group's rows (`A/32`), per sampled side.
pub(super) fn bound_coefficient(task: &Task, pair: &Pair, quad: usize) -> f64 {
    match pair {
        Pair::BallBall { .. } | Pair::QuadGround { .. } | Pair::BallGround { .. } => 0.0,
        Pair::QuadBall { .. } => curvature_bound(&task.model.quads[quad]) / 32.0,
        Pair::QuadQuad { .. } => {
            (curvature_bound(&task.model.quads[quad]) + task.model.world.gravity) / 32.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Vector2, Vector4, Vector6};
    use sim::dynamics::{ball_derivative, quad_derivative};
    use sim::geometry::quad_axes;
    use sim::World;

    /// The second derivative of a quad–ball row along the motion, `a·(p̈_b
    /// − p̈_q − d²/dt² R(θ) c)`, from the simulator's dynamics, is within
    /// `A + ρ θ̇²` for every input in the bounds, direction, pitch and
    /// corner; and `A` is reached (it is not loose) at full one-sided thrust.
    #[test]
    fn the_curvature_bound_covers_the_rows_along_the_dynamics() {
        let q = QuadParams::default();
        let w = World::default();
        let a_max = curvature_bound(&q);
        let rho = q.half_width.hypot(q.half_height);
        let corners = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        let mut worst: f64 = 0.0;
        let steps = 12;
        for iu1 in 0..=steps {
            for iu2 in 0..=steps {
                let u = Vector2::new(
                    q.thrust_max * iu1 as f64 / steps as f64,
                    q.thrust_max * iu2 as f64 / steps as f64,
                );
                for theta in [-0.6, -0.2, 0.0, 0.35, 0.6] {
                    for omega in [-2.0, 0.0, 1.5] {
                        let xq = Vector6::new(0.1, 0.5, theta, 0.3, -0.2, omega);
                        let f = quad_derivative(&q, &w, &xq, &u);
                        let fb = ball_derivative(&w, &Vector4::new(0.0, 1.0, 0.5, 0.0));
                        let (ex, n) = quad_axes(theta);
                        for k in 0..16 {
                            let phi = k as f64 * std::f64::consts::TAU / 16.0;
                            let a = Vector2::new(phi.cos(), phi.sin());
                            for (sx, sy) in corners {
                                let c = ex * (sx * q.half_width) + n * (sy * q.half_height);
                                let turn = Vector2::new(-c[1], c[0]) * f[5] - c * omega * omega;
                                let rel = Vector2::new(fb[2] - f[3], fb[3] - f[4]) - turn;
                                let second = a.dot(&rel);
                                let allowed = a_max + rho * omega * omega;
                                assert!(
                                    second.abs() <= allowed + 1e-9,
                                    "{second} > {allowed} at u = {u:?}, θ = {theta}, θ̇ = {omega}"
                                );
                                if omega == 0.0 {
                                    worst = worst.max(second.abs());
                                }
                            }
                        }
                    }
                }
            }
        }
        assert!(
            worst > 0.95 * a_max,
            "the bound is reached: {worst} of {a_max}"
        );
    }

    /// Left out next to a pair's planned impact, margin 0 one interval
    /// further, full elsewhere; other pairs keep their margins at the impact.
    #[test]
    fn rows_next_to_a_planned_impact_are_left_out_or_relaxed() {
        let model = sim::Model {
            world: World::default(),
            quads: vec![QuadParams::default(); 2],
            balls: vec![sim::BallParams::default()],
        };
        let task = Task {
            start: sim::SceneState {
                quads: vec![
                    Vector6::new(-1.0, 0.4, 0.0, 0.0, 0.0, 0.0),
                    Vector6::new(1.0, 0.4, 0.0, 0.0, 0.0, 0.0),
                ],
                balls: vec![Vector4::new(-1.0, 1.0, 0.0, 0.0)],
            },
            quad_goals: vec![None, None],
            ball_goals: vec![crate::BallGoal {
                position: Vector2::new(0.0, 1.0),
                tolerance: 0.05,
                velocity: None,
                velocity_tolerance: 0.5,
                apex: false,
            }],
            duration_min: 0.0,
            duration_max: 4.0,
            model,
        };
        let settings = CollocationSettings::default();
        let impacts = [Impact::new(0, 0, 10)];
        let m = |quad, interval| {
            margin(
                &task,
                &impacts,
                &settings,
                &Group {
                    pair: Pair::QuadBall { quad, ball: 0 },
                    interval,
                },
            )
        };
        assert_eq!(m(0, 9), None);
        assert_eq!(m(0, 10), None);
        assert_eq!(m(0, 8), Some(0.0));
        assert_eq!(m(0, 11), Some(0.0));
        assert_eq!(m(0, 7), Some(settings.clearance));
        assert_eq!(m(0, 12), Some(settings.clearance));
        assert_eq!(m(1, 9), Some(settings.clearance));
        assert_eq!(m(1, 10), Some(settings.clearance));
        // A ball starting on its quad: as after an impact at knot 0.
        let mut resting = task.clone();
        resting.start.balls[0] = Vector4::new(-1.0, 0.4 + 0.025 + 0.05, 0.0, 1.0);
        let g = |interval| Group {
            pair: Pair::QuadBall { quad: 0, ball: 0 },
            interval,
        };
        assert_eq!(margin(&resting, &impacts, &settings, &g(0)), None);
        assert_eq!(margin(&resting, &impacts, &settings, &g(1)), Some(0.0));
        assert_eq!(
            margin(&resting, &impacts, &settings, &g(2)),
            Some(settings.clearance)
        );
        // Switched off.
        let off = CollocationSettings {
            clearance: 0.0,
            ..settings
        };
        assert!(candidates(&task, &impacts, &off)
            .iter()
            .all(|g| matches!(g.pair, Pair::QuadQuad { .. })));
    }
}
