//! Feedback laws: the [`Controller`] that a simulator samples once per
//! control period, and open-loop [`Hover`].

use super::Event;
use crate::model::Model;
use crate::state::{QuadInput, SceneState};

/// A feedback law: time and full state in, one input per quad out.
pub trait Controller {
    /// Writes the inputs to hold from time `t` on (one per quad).
    fn control(&mut self, t: f64, state: &SceneState, inputs: &mut [QuadInput]);
    /// Told of every event (impacts included) as it is applied.
    fn on_event(&mut self, _event: &Event) {}
}

/// Open-loop hover: every quad holds `m_q g / 2` on each rotor.
#[derive(Debug, Clone)]
pub struct Hover {
    thrusts: Vec<f64>,
}

impl Hover {
    /// Hover thrusts for the model's quads.
    pub fn new(model: &Model) -> Self {
        Self {
            thrusts: model
                .quads
                .iter()
                .map(|q| q.hover_thrust(&model.world))
                .collect(),
        }
    }
}

impl Controller for Hover {
    fn control(&mut self, _t: f64, _state: &SceneState, inputs: &mut [QuadInput]) {
        for (u, h) in inputs.iter_mut().zip(&self.thrusts) {
            *u = QuadInput::new(*h, *h);
        }
    }
}
