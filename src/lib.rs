//! Volley: plans for teams of planar quadrotors that bounce balls to goals.
//!
//! This library holds what the `volley` binary needs beyond the algorithm
//! crates: scenario loading and validation ([`scenario`]), the pipeline and
//! the output documents.
#![forbid(unsafe_code)]

pub mod bench;
pub mod evaluate;
pub mod input;
pub mod juggle;
pub mod outdir;
pub mod output;
pub mod pipeline;
pub mod plan;
pub mod plan_file;
pub mod plots;
pub mod scenario;
pub mod sweep;
