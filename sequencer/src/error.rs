//! The crate's one error enum: the search could not run.

/// Why a search could not run. "No feasible sequence" is not an error: the
/// search returns an empty list.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SequencerError {
    /// A setting or a task field is out of range.
    #[error("invalid {name} = {value}: expected {expected}")]
    Invalid {
        /// Field name.
        name: String,
        /// Its value.
        value: String,
        /// What was expected.
        expected: String,
    },
    /// The task or a shared setting is out of range ([`task::Task::validate`],
    /// [`task::keys`]).
    #[error(transparent)]
    Task(#[from] task::TaskError),
    /// The MILP solver could not run (CBC abandoned the problem or stopped
    /// for a reason other than its time limit).
    #[error("the MILP could not run: {0}")]
    Milp(String),
}
