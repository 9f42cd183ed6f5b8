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

/// The objective's structure and its evaluation.
pub(crate) struct Objective {
    effort: Vec<Effort>,
    /// Per ball with a terminal or centring cost.
    terminal: Vec<TerminalBall>,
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
        for flight in &self.flights {
            for &i in &flight.hess {
                values[i] += obj_factor * 2.0 * self.robustness_weight;
            }
        }
    }
}
