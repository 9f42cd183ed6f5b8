//! The balls' restitution, identified from the impacts of a run.
//!
//! A quad–ball impact changes the ball's velocity by `Δv_b = (J/m_b) n_c`
//! with `J = −(1 + e) v_n / (1/m_b + 1/m_q + k²/I_q)` (physics.md): the
//! impulse is linear in `1 + e`, and everything else in it is known from
//! the bodies' states just before the impact. So the measured pre- and
//! post-impact states give `e` in closed form: with `Δ₀` the ball's
//! velocity change that the same contact would have at `e = 0` (the normal
//! `n_c = Δv_b / |Δv_b|`, the contact point `p_b − R n_c`, through the
//! simulator's own reset [`sim::reset::quad_ball_reset`]),
//!
//! ```text
//! 1 + e = Δv_b · Δ₀ / |Δ₀|²
//! ```
//!
//! The closed loop ([`crate::closed_loop`]) re-plans and re-computes its
//! gains with each ball's estimate (the mean over its impacts so far) in
//! place of the task's nominal restitution: the first impacts reveal a
//! ball's true restitution, and the later ones are planned with it. On
//! paper-two-by-two a 5 % restitution error at the last impacts moves the
//! balls 4–7 cm over their final flights, more than the goal boxes allow;
//! this is what made 12 of 20 perturbed runs fail (`tests/robust.rs`).

use sim::hybrid::{Body, Event, EventKind};
use sim::reset::quad_ball_reset;
use sim::{BallState, Model, QuadState};

/// The smallest ball velocity change, m/s, from which a restitution is
/// identified (a grazing contact carries no information).
const MIN_IMPULSE: f64 = 1e-3;

/// How close an estimate must be to the model's restitution to count as
/// the same (the rounding of the identification is ~1e-14).
pub const SAME: f64 = 1e-9;

/// Per ball, the restitutions identified from its impacts so far.
#[derive(Debug, Clone, Default)]
pub struct RestitutionEstimate {
    /// Per ball: (sum of the estimates, how many).
    sums: Vec<(f64, usize)>,
}

impl RestitutionEstimate {
    /// An estimate with no impacts seen, for `balls` balls.
    pub fn new(balls: usize) -> Self {
        Self {
            sums: vec![(0.0, 0); balls],
        }
    }

    /// The restitution that a quad–ball impact `event` shows, in the
    /// bodies of `model` (their masses, inertia and radius); `None` for
    /// another kind of event or one that shows none.
    pub fn identify(model: &Model, event: &Event) -> Option<(usize, f64)> {
        let (EventKind::QuadBall, [Body::Quad(i), Body::Ball(j)]) = (event.kind, &event.bodies[..])
        else {
            return None;
        };
        let (pre, post) = (&event.pre, &event.post);
        if pre.len() != 2 || post.len() != 2 || pre[0].len() != 6 || pre[1].len() != 4 {
            return None;
        }
        let (q, b) = (model.quads.get(*i)?, model.balls.get(*j)?);
        let xq = QuadState::from_column_slice(&pre[0]);
        let xb = BallState::from_column_slice(&pre[1]);
        let dv = nalgebra::Vector2::new(post[1][2] - xb[2], post[1][3] - xb[3]);
        let size = dv.norm();
        if !(size.is_finite() && size > MIN_IMPULSE) {
            return None;
        }
        let normal = dv / size;
        let point = nalgebra::Vector2::new(xb[0], xb[1]) - normal * b.radius;
        let inelastic = sim::BallParams {
            restitution: 0.0,
            ..*b
        };
        let (_, b0) = quad_ball_reset(q, &inelastic, &xq, &xb, &normal, &point);
        let d0 = nalgebra::Vector2::new(b0[2] - xb[2], b0[3] - xb[3]);
        let d0n = d0.norm_squared();
        if !(d0n.is_finite() && d0n > MIN_IMPULSE * MIN_IMPULSE) {
            return None;
        }
        let e = dv.dot(&d0) / d0n - 1.0;
        e.is_finite().then_some((*j, e))
    }

    /// Takes in `event` (other kinds of events are ignored).
    pub fn observe(&mut self, model: &Model, event: &Event) {
        if let Some((j, e)) = Self::identify(model, event) {
            if let Some(s) = self.sums.get_mut(j) {
                s.0 += e;
                s.1 += 1;
            }
        }
    }

    /// Ball `j`'s estimate, if any of its impacts was seen.
    pub fn get(&self, j: usize) -> Option<f64> {
        self.sums
            .get(j)
            .filter(|s| s.1 > 0)
            .map(|s| s.0 / s.1 as f64)
    }

    /// `model` with every ball's restitution replaced by its estimate,
    /// where there is one (clamped to the model's range, (0, 1]); an
    /// estimate within [`SAME`] of the model's value (rounding) leaves it
    /// as it is, so a run in the nominal world plans exactly as without
    /// estimation.
    pub fn apply(&self, model: &mut Model) {
        for (j, b) in model.balls.iter_mut().enumerate() {
            if let Some(e) = self.get(j) {
                let e = e.clamp(1e-3, 1.0);
                if (e - b.restitution).abs() > SAME {
                    b.restitution = e;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sim::hybrid::{SimSettings, Simulator};
    use sim::{BallParams, QuadParams, SceneState};

    /// A ball dropped onto a hovering quad, slightly off-centre and with
    /// the quad pitched and spinning: the identified restitution is the
    /// simulator's to 1e-9, for several restitutions.
    #[test]
    fn an_impact_reveals_the_restitution_of_the_simulator() {
        for e in [1.0, 0.93, 0.6] {
            let model = Model {
                quads: vec![QuadParams::default()],
                balls: vec![BallParams {
                    restitution: e,
                    ..BallParams::default()
                }],
                ..Model::default()
            };
            let start = SceneState {
                quads: vec![QuadState::new(0.0, 0.4, 0.1, 0.2, 0.3, 0.5)],
                balls: vec![BallState::new(0.12, 0.9, -0.1, -1.0)],
            };
            let mut sim = Simulator::new(&model, start, 200.0, SimSettings::default())
                .expect("a valid start");
            struct Hover(f64);
            impl sim::hybrid::Controller for Hover {
                fn control(&mut self, _: f64, _: &SceneState, u: &mut [sim::QuadInput]) {
                    u.fill(sim::QuadInput::new(self.0, self.0));
                }
            }
            let hover = model.quads[0].hover_thrust(&model.world);
            sim.advance_to(0.5, &mut Hover(hover));
            let event = sim
                .log()
                .events
                .iter()
                .find(|ev| ev.kind == EventKind::QuadBall)
                .expect("the ball hits the quad");
            let (j, got) = RestitutionEstimate::identify(&model, event).expect("identified");
            assert_eq!(j, 0);
            assert!((got - e).abs() < 1e-9, "e = {e}, identified {got}");
            let mut est = RestitutionEstimate::new(1);
            est.observe(&model, event);
            let mut nominal = Model {
                balls: vec![BallParams::default()],
                ..model.clone()
            };
            est.apply(&mut nominal);
            assert!((nominal.balls[0].restitution - e).abs() < 1e-9);
        }
    }
}
