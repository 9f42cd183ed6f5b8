//! The closed loop of Volley, on top of the NLP (`trajopt`): TVLQR
//! tracking of a plan in the hybrid simulator ([`tvlqr`], against the
//! plan's splines in [`reference`]), re-planning after impacts, the seed
//! paper's low-frequency MPC ([`replan`], [`closed_loop`]), each ball's
//! restitution identified from its impacts ([`estimate`]), the verdict of
//! a run ([`verdict`]) and perturbed worlds and trials ([`robustness`]).
//!
//! * **TVLQR** (`u = u* − K_t (x − x*)`): the Riccati recursion backwards
//!   along the plan with the jump `P⁻ = Jᵀ P⁺ J` through each planned
//!   impact (`J` the reset's Jacobian, from `sim::reset`).
//! * **Re-plans**: from the measured state, the remaining impacts' knots
//!   shifted, warm-started from the previous primal–dual point
//!   ([`replan::shift`]), under their own wall-clock budget.
//! * **The verdict**: a run achieves its task when every ball ends in its
//!   box, no body touches the ground, no quads touch, every planned impact
//!   happens and no unplanned contact does.
#![deny(unsafe_code)]

mod ahead;
pub mod closed_loop;
mod error;
pub mod estimate;
pub mod juggle;
pub mod loop_settings;
pub mod race;
pub mod reference;
pub mod replan;
pub mod robustness;
pub mod tvlqr;
pub mod verdict;

pub use ahead::AheadBook;
pub use closed_loop::{
    AheadRecord, LoopProblem, LoopRun, LoopSettings, ReplanPath, ReplanRecord, ReplanRule,
};
pub use error::ControlError;
pub use juggle::{juggle, JuggleProblem, JuggleRun, JuggleSettings};
pub use race::RaceSettings;
pub use replan::ActivePlan;
pub use robustness::{Plant, Robustness, RobustnessSettings};
pub use tvlqr::{Tracker, TvlqrSettings};
pub use verdict::{judge, Verdict};
