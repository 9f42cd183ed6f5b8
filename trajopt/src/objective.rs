//! The NLP's objective: effort, an optional terminal cost, and the
//! robustness term.
//!
//! * **Effort**: the trapezoidal integral of the linear inputs' deviation
//!   from hover, `Σ_k h_k (|u_k − u_h|² + |u_{k+1} − u_h|²) / 2` over
//!   intervals and quads (every knot's input counts; the one-sided
//!   `Σ_k h_k |u_k − u_h|²` leaves `u_N` free and lets the optimizer hide
//!   thrust spikes at knots before `h_min` steps).
//! * **Terminal** (with [`TerminalMode::Quadratic`]): `w |p_N − goal|²` per
//!   ball, in place of the goal box.
//! * **Goal centring** (`goal_weight = c > 0`, with the box or without):
//!   `c |p_N − goal|² / tol²` per ball. An effort-optimal plan ends on its
//!   (shrunk) box's edge, where the smallest error of the world takes the
//!   ball out; the term trades effort for the distance to that edge.
//!   For a ball whose goal is an apex box ([`task::BallGoal::apex`]) the
//!   term is on the apex after each of its impacts instead, `c |a_m −
//!   goal|² / tol²` with `a = (x⁺ + ẋ⁺ẏ⁺/g, y⁺ + ẏ⁺²/2g)` (its Hessian
//!   exact: the apex's curvature times the error, plus the Gauss–Newton
//!   part).
//! * **Robustness** (`robustness_weight = ρ > 0`): `ρ Σ_j τ_j²`, `τ_j` the
//!   duration of ball `j`'s final free flight, from its last planned impact
//!   at knot `k_j` to the end, `τ_j = Σ_{k ≥ k_j} h_k`. After its last
//!   impact nothing corrects a ball: its final position is
//!   `p_N = p⁺ + τ v⁺ − g τ² ŷ / 2`, so an error `δv` of its post-impact
//!   velocity (a restitution a few per cent off, a late impact) moves it by
//!   `∂p_N/∂v⁺ δv = τ δv`. The term is the squared first-order sensitivity
//!   of the final positions to the last impacts' velocities, per unit
//!   velocity error: it prefers plans whose last bounce comes late and
//!   close to the goal. It is quadratic in the steps, so its gradient is
//!   `2ρ τ_j` on each step of the final flight and its Hessian the constant
//!   `2ρ` on every pair of them (exact).

use crate::layout::Layout;
use crate::problem::{CollocationSettings, Task, TerminalMode};
use crate::transcription::HessianBuilder;

/// One effort term: interval `k`'s step, one end knot's input of one quad.
struct Effort {
    step: usize,
    u: usize,
    hover: f64,
    /// Hessian entries `(u1,u1)`, `(u2,u2)`, `(h,u1)`, `(h,u2)`.
    hess: [usize; 4],
}

/// A ball's final flight: its steps and the Hessian entries of their pairs.
struct FinalFlight {
    steps: Vec<usize>,
    hess: Vec<usize>,
}

/// A ball's terminal cost `weight |p_N − goal|²`: its final position's
/// index, its goal, the weight, the Hessian entries of its two coordinates.
struct TerminalBall {
    p: usize,
    goal: [f64; 2],
    weight: f64,
    hess: [usize; 2],
}

/// The centring cost of the apex after an impact: the ball's post-impact
/// `x` index (then `y, ẋ, ẏ`), the station's centre, the weight, and the
/// Hessian entries of the 4 × 4 lower triangle over those variables.
struct ApexCentring {
    b: usize,
    goal: [f64; 2],
    weight: f64,
    hess: Vec<usize>,
}

impl ApexCentring {
    /// The apex's errors from the centre and their gradients over `(x, y,
    /// ẋ, ẏ)`.
    fn errors(&self, x: &[f64], g: f64) -> ([f64; 2], [[f64; 4]; 2]) {
        let b = self.b;
        let (a, d) = sim::dynamics::ball_apex(g, &[x[b], x[b + 1], x[b + 2], x[b + 3]]);
        ([a[0] - self.goal[0], a[1] - self.goal[1]], d)
    }
}

/// The objective's structure and its evaluation.
pub(crate) struct Objective {
    effort: Vec<Effort>,
    /// Per ball with a terminal or centring cost.
    terminal: Vec<TerminalBall>,
    /// Per impact of a ball whose goal is an apex box.
    apex: Vec<ApexCentring>,
    gravity: f64,
    robustness_weight: f64,
    flights: Vec<FinalFlight>,
}

impl Objective {
    /// The objective of a task on `layout`, its Hessian entries registered in `hb`.
    pub fn new(
        task: &Task,
        layout: &Layout,
        settings: &CollocationSettings,
        hb: &mut HessianBuilder,
    ) -> Self {
        let n = layout.knots;
        let mut effort = Vec::with_capacity(2 * n * layout.quads);
        for k in 0..n {
            for kk in [k, k + 1] {
                for i in 0..layout.quads {
                    let u = layout.quad_u(kk, i);
                    let h = layout.step(k);
                    effort.push(Effort {
                        step: h,
                        u,
                        hover: task.model.quads[i].hover_thrust(&task.model.world),
                        hess: [
                            hb.index(u, u),
                            hb.index(u + 1, u + 1),
                            hb.index(h, u),
                            hb.index(h, u + 1),
                        ],
                    });
                }
            }
        }
        let soft = match settings.terminal {
            TerminalMode::Quadratic { weight } => weight,
            TerminalMode::Box => 0.0,
        };
        let terminal = task
            .ball_goals
            .iter()
            .enumerate()
            .filter(|(_, goal)| !goal.apex)
            .filter_map(|(j, goal)| {
                let weight = soft + settings.goal_weight / goal.tolerance.powi(2);
                (weight > 0.0).then(|| {
                    let p = layout.ball_x(n, j);
                    TerminalBall {
                        p,
                        goal: [goal.position[0], goal.position[1]],
                        weight,
                        hess: [hb.index(p, p), hb.index(p + 1, p + 1)],
                    }
                })
            })
            .collect();
        let apex = if settings.goal_weight > 0.0 {
            layout
                .apex_impacts()
                .iter()
                .map(|&m| {
                    let goal = &task.ball_goals[layout.impacts[m].ball];
                    let b = layout.post(m) + 6;
                    ApexCentring {
                        b,
                        goal: [goal.position[0], goal.position[1]],
                        weight: settings.goal_weight / goal.tolerance.powi(2),
                        hess: hb.block(&[b, b + 1, b + 2, b + 3]),
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        let robustness_weight = settings.robustness_weight;
        let flights = if robustness_weight > 0.0 {
            (0..layout.balls)
                .filter_map(|j| {
                    let last = layout
                        .impacts
                        .iter()
                        .filter(|m| m.ball == j)
                        .map(|m| m.knot)
                        .max()?;
                    let steps: Vec<usize> = (last..n).map(|k| layout.step(k)).collect();
                    let hess = hb.block(&steps);
                    Some(FinalFlight { steps, hess })
                })
                .collect()
        } else {
            Vec::new()
        };
        Self {
            effort,
            terminal,
            apex,
            gravity: task.model.world.gravity,
            robustness_weight,
            flights,
        }
    }

    /// `f(x)`.
    pub fn value(&self, x: &[f64]) -> f64 {
        let mut f = 0.0;
        for e in &self.effort {
            f += 0.5 * x[e.step] * ((x[e.u] - e.hover).powi(2) + (x[e.u + 1] - e.hover).powi(2));
        }
        for b in &self.terminal {
            f += b.weight * ((x[b.p] - b.goal[0]).powi(2) + (x[b.p + 1] - b.goal[1]).powi(2));
        }
        for a in &self.apex {
            let (e, _) = a.errors(x, self.gravity);
            f += a.weight * (e[0] * e[0] + e[1] * e[1]);
        }
        for flight in &self.flights {
            let tau: f64 = flight.steps.iter().map(|&h| x[h]).sum();
            f += self.robustness_weight * tau * tau;
        }
        f
    }

    /// `∇f(x)` into `grad` (filled).
    pub fn gradient(&self, x: &[f64], grad: &mut [f64]) {
        grad.fill(0.0);
        for e in &self.effort {
            let (d1, d2) = (x[e.u] - e.hover, x[e.u + 1] - e.hover);
            grad[e.step] += 0.5 * (d1 * d1 + d2 * d2);
            grad[e.u] += x[e.step] * d1;
            grad[e.u + 1] += x[e.step] * d2;
        }
        for b in &self.terminal {
            grad[b.p] += 2.0 * b.weight * (x[b.p] - b.goal[0]);
            grad[b.p + 1] += 2.0 * b.weight * (x[b.p + 1] - b.goal[1]);
        }
        for a in &self.apex {
            let (e, d) = a.errors(x, self.gravity);
            for c in 0..4 {
                grad[a.b + c] += 2.0 * a.weight * (e[0] * d[0][c] + e[1] * d[1][c]);
            }
        }
        for flight in &self.flights {
            let tau: f64 = flight.steps.iter().map(|&h| x[h]).sum();
            for &h in &flight.steps {
                grad[h] += 2.0 * self.robustness_weight * tau;
            }
        }
    }

    /// Adds `obj_factor · ∇²f(x)` to the Hessian `values`.
    pub fn hessian(&self, x: &[f64], obj_factor: f64, values: &mut [f64]) {
        for e in &self.effort {
            let [uu1, uu2, hu1, hu2] = e.hess;
            values[uu1] += obj_factor * x[e.step];
            values[uu2] += obj_factor * x[e.step];
            values[hu1] += obj_factor * (x[e.u] - e.hover);
            values[hu2] += obj_factor * (x[e.u + 1] - e.hover);
        }
        for b in &self.terminal {
            for &i in &b.hess {
                values[i] += obj_factor * 2.0 * b.weight;
            }
        }
        for a in &self.apex {
            let (e, d) = a.errors(x, self.gravity);
            let w = obj_factor * 2.0 * a.weight;
            let mut k = 0;
            for r in 0..4 {
                for c in 0..=r {
                    let mut h = d[0][r] * d[0][c] + d[1][r] * d[1][c];
                    // ∂²a_x/∂ẋ∂ẏ = 1/g, ∂²a_y/∂ẏ² = 1/g.
                    if (r, c) == (3, 2) {
                        h += e[0] / self.gravity;
                    }
                    if (r, c) == (3, 3) {
                        h += e[1] / self.gravity;
                    }
                    values[a.hess[k]] += w * h;
                    k += 1;
                }
            }
        }
        for flight in &self.flights {
            for &i in &flight.hess {
                values[i] += obj_factor * 2.0 * self.robustness_weight;
            }
        }
    }
}
