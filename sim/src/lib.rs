//! Physics of Volley: planar quadrotors, ballistic balls, impacts.
//!
//! Conventions are those of `shared/spec/physics.md`: SI units, the world is
//! the vertical x–y plane with gravity along −y.
//!
//! * [`dynamics`]: quad dynamics `m ẍ = −(u1+u2) sin θ`, `m ÿ = (u1+u2) cos θ − m g`,
//!   `I θ̈ = r (u1 − u2)` and ballistic balls, with their exact derivatives.
//! * [`geometry`]: signed distances (witness functions) between discs,
//!   rectangles and the ground.
//! * [`reset`]: frictionless impact resets with restitution `e`, which conserve
//!   linear and angular momentum (and kinetic energy when `e = 1`).
//! * [`flight`]: a quad's flight with its input held (exact attitude,
//!   order-6 Gauss–Legendre translation), its own dense output.
//! * [`hybrid`]: the hybrid integrator, inputs held over a control period,
//!   with event isolation on the dense output.
#![forbid(unsafe_code)]

pub mod model;
pub mod state;

pub use model::{BallParams, Model, QuadParams, World};
pub use state::{BallState, QuadInput, QuadState, SceneState};
pub mod bench;
pub mod dynamics;
pub mod flight;
pub mod geometry;
pub mod hybrid;
mod lanes;
pub mod reset;
