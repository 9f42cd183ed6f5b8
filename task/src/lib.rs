//! The planning task of Volley, below every algorithm crate: what is to be
//! planned ([`Task`]: bodies, starts, goals, the time window), planned
//! impacts ([`Impact`]) and the sequencer's abstract solution as the NLP's
//! initial guess ([`SequenceGuess`]); the range of every number
//! ([`ranges`]), the `[plan]` keys the scenario, the NLP and the sequencer
//! share ([`keys`]), and the one validation of a task ([`Task::validate`])
//! and of an impact sequence ([`validate_impacts`]).
//!
//! `trajopt`, `sequencer` and the `volley` binary all use these types; the
//! sequencer thereby needs neither the NLP nor IPOPT.
#![forbid(unsafe_code)]

pub mod keys;
pub mod ranges;
mod types;
mod validate;

pub use types::{BallGoal, ContactMode, Impact, ImpactGuess, SequenceGuess, Source, Task};
pub use validate::{validate_impacts, TaskError, MAX_BALLS, MAX_QUADS};
