//! How a solve ended: IPOPT's exit status mapped to ours, the solution, and
//! the errors of a solve that could not run.

use std::fmt;

use serde::{Deserialize, Serialize};

/// Why IPOPT could not be run. A run that did not converge is not an error:
/// it is an `Ok` [`Solution`] with a [`SolveStatus`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IpoptError {
    /// A field of [`IpoptSettings`] is out of range.
    #[error("invalid IPOPT setting `{name}`: {reason}")]
    InvalidSetting {
        /// The setting's name, e.g. `ipopt_tol`.
        name: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// A `key=value` text could not be parsed as an [`IpoptOption`].
    #[error("malformed IPOPT option `{text}`: {reason}")]
    MalformedOption {
        /// The text as given.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// IPOPT rejected an option (unknown key, wrong type or bad value).
    #[error("IPOPT rejected option `{key}` = `{value}`: {reason}")]
    OptionRejected {
        /// The option's key.
        key: String,
        /// The value as text.
        value: String,
        /// Why, in IPOPT's words where known.
        reason: String,
    },
    /// A problem dimension does not fit IPOPT's 32-bit `int` indices.
    #[error("problem dimension {what} = {value} does not fit IPOPT's 32-bit index")]
    DimensionOverflow {
        /// Which dimension (`variables`, `constraints`, ...).
        what: &'static str,
        /// Its value.
        value: usize,
    },
    /// The problem's data are inconsistent (an index out of range, a NaN
    /// bound, an entry above the Hessian's diagonal).
    #[error("invalid problem: {0}")]
    InvalidProblem(String),
    /// IPOPT could not create the problem object.
    #[error("IPOPT could not create the problem (cnlp status {0})")]
    CreateFailed(u32),
    /// Volley's KKT solver could not be given to IPOPT (its stub library
    /// did not load): an environment failure, not bad input.
    #[error(
        "Volley's KKT solver could not be loaded ({reason}); \
         `ipopt_linear_solver = mumps` (`--ipopt linear_solver=mumps`) uses MUMPS"
    )]
    LinearSolverUnavailable {
        /// Why the stub did not load.
        reason: String,
    },
}

impl IpoptError {
    /// Whether the error is a user's option that IPOPT or Volley refuses
    /// (bad input), rather than an environment or internal failure.
    pub fn is_bad_option(&self) -> bool {
        match self {
            IpoptError::OptionRejected { .. } | IpoptError::MalformedOption { .. } => true,
            IpoptError::InvalidSetting { name, .. } => *name == "ipopt_options",
            _ => false,
        }
    }
}

/// How an IPOPT run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// Converged to the tolerances: `Solve_Succeeded`.
    Solved,
    /// Converged only to IPOPT's acceptable tolerances
    /// (`Solved_To_Acceptable_Level`): usable, ranked below [`SolveStatus::Solved`].
    SolvedAcceptable,
    /// IPOPT converged to a point of local infeasibility
    /// (`Infeasible_Problem_Detected`).
    Infeasible,
    /// Stopped by a limit: `Maximum_Iterations_Exceeded` or
    /// `Maximum_CpuTime_Exceeded`.
    IterationLimit,
    /// Any other ending (e.g. `Restoration_Failed`,
    /// `Search_Direction_Becomes_Too_Small`, `Invalid_Number_Detected`):
    /// see [`Solution::status_name`].
    Error,
    /// IPOPT converged (its [`Solution::status_name`] says how), but the
    /// plan does not keep its own clearance or separation: a row of a
    /// clearance group, or the interval check of a pair outside the
    /// problem, is still unmet at the end of the outer loop
    /// ([`crate::optimize::Outcome::worst_clearance`]). Never set by the
    /// IPOPT binding itself, only by [`crate::optimize::optimize_from`];
    /// not a usable solution ([`SolveStatus::is_solved`] is false), though
    /// it satisfies every other constraint.
    ClearanceUnmet,
}

impl SolveStatus {
    /// `"solved"`, `"solved_acceptable"`, `"infeasible"`,
    /// `"iteration_limit"`, `"error"` or `"clearance_unmet"` (also the
    /// serde form).
    pub fn as_str(self) -> &'static str {
        match self {
            SolveStatus::Solved => "solved",
            SolveStatus::SolvedAcceptable => "solved_acceptable",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::IterationLimit => "iteration_limit",
            SolveStatus::Error => "error",
            SolveStatus::ClearanceUnmet => "clearance_unmet",
        }
    }
}

impl SolveStatus {
    /// Whether the point is a usable solution: [`SolveStatus::Solved`] or
    /// [`SolveStatus::SolvedAcceptable`].
    pub fn is_solved(self) -> bool {
        matches!(self, SolveStatus::Solved | SolveStatus::SolvedAcceptable)
    }

    /// Whether IPOPT converged: a usable solution, or one whose clearance
    /// is unmet ([`SolveStatus::ClearanceUnmet`]; every other constraint holds).
    pub fn converged(self) -> bool {
        self.is_solved() || self == SolveStatus::ClearanceUnmet
    }
}

impl fmt::Display for SolveStatus {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The outcome of an IPOPT run that could be started.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Solution {
    /// How the run ended.
    pub status: SolveStatus,
    /// IPOPT's `ApplicationReturnStatus` code.
    pub raw_status: i32,
    /// IPOPT's name for `raw_status`, e.g. `"Infeasible_Problem_Detected"`.
    pub status_name: &'static str,
    /// Iterations taken (IPOPT's iteration counter at its last report).
    pub iterations: usize,
    /// Objective `f(x)` at the returned point.
    pub objective: f64,
    /// The returned point (length `n`).
    pub x: Vec<f64>,
    /// Constraint multipliers (length `m`, IPOPT's sign convention: the
    /// Lagrangian is `f + λᵀg`).
    pub lambda: Vec<f64>,
    /// Multipliers of the lower variable bounds (length `n`, `>= 0`).
    pub z_lower: Vec<f64>,
    /// Multipliers of the upper variable bounds (length `n`, `>= 0`).
    pub z_upper: Vec<f64>,
    /// Constraint values `g(x)` at the returned point (length `m`).
    pub constraints: Vec<f64>,
    /// Worst violation of the constraint and variable bounds at `x`
    /// (absolute, unscaled; 0 if feasible; infinite if a value is NaN).
    pub max_violation: f64,
    /// Index of the constraint with the worst bound violation, `None` if no
    /// constraint is violated.
    pub worst_constraint: Option<usize>,
    /// Wall-clock time of the IPOPT run, in seconds.
    pub seconds: f64,
}

/// Maps IPOPT's `ApplicationReturnStatus` code to our status and IPOPT's
/// name for it. The one place where C status codes are interpreted.
/// The status name of a solve stopped at its wall-clock deadline
/// (`ipopt_max_cpu_time` from the solve's start), inside an iteration or at
/// its end ([`SolveStatus::IterationLimit`]).
pub const TIME_LIMIT: &str = "Time_Limit_Exceeded";

pub(super) fn classify_status(code: i32) -> (SolveStatus, &'static str) {
    use SolveStatus::{Error, Infeasible, IterationLimit, Solved, SolvedAcceptable};
    match code {
        0 => (Solved, "Solve_Succeeded"),
        1 => (SolvedAcceptable, "Solved_To_Acceptable_Level"),
        2 => (Infeasible, "Infeasible_Problem_Detected"),
        3 => (Error, "Search_Direction_Becomes_Too_Small"),
        4 => (Error, "Diverging_Iterates"),
        5 => (Error, "User_Requested_Stop"),
        6 => (Error, "Feasible_Point_Found"),
        -1 => (IterationLimit, "Maximum_Iterations_Exceeded"),
        -2 => (Error, "Restoration_Failed"),
        -3 => (Error, "Error_In_Step_Computation"),
        -4 => (IterationLimit, "Maximum_CpuTime_Exceeded"),
        -10 => (Error, "Not_Enough_Degrees_Of_Freedom"),
        -11 => (Error, "Invalid_Problem_Definition"),
        -12 => (Error, "Invalid_Option"),
        -13 => (Error, "Invalid_Number_Detected"),
        -100 => (Error, "Unrecoverable_Exception"),
        -101 => (Error, "NonIpopt_Exception_Thrown"),
        -102 => (Error, "Insufficient_Memory"),
        -199 => (Error, "Internal_Error"),
        _ => (Error, "Unknown_Return_Status"),
    }
}
