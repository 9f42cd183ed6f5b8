//! The control crate's error: a closed loop or a trial could not run.

/// Why a closed loop (or a set of trials) could not run. A run that fails
/// its task is not an error: its verdict says why.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ControlError {
    /// A setting is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Invalid {
        /// Field name.
        name: String,
        /// Its value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// A plan could not be built or solved at all (the NLP's error).
    #[error(transparent)]
    Trajopt(#[from] trajopt::TrajoptError),
    /// The simulator could not start.
    #[error("the simulator could not start: {0}")]
    Simulator(#[from] sim::hybrid::SimError),
}
