//! The IPOPT backend: maps an [`Nlp`] onto IPOPT's C interface (the "cnlp"
//! API of `ipopt-sys`).
//!
//! This is the only module of the workspace with `unsafe` code. The rules:
//! - one short `unsafe {}` per FFI call or raw-slice creation, each with a
//!   `// SAFETY:` comment;
//! - every callback checks the sizes IPOPT passes against the problem's
//!   declared dimensions before it builds a slice, and fails (returns 0)
//!   on a mismatch;
//! - no panic unwinds into C: each callback body runs under
//!   [`std::panic::catch_unwind`]; a panic makes every later callback fail
//!   so IPOPT stops, and is resumed in the caller once IPOPT has returned;
//! - callbacks do not allocate: bounds, the starting point, the multipliers
//!   and the sparsity patterns (already converted to IPOPT's `int`) are
//!   prepared before the solve;
//! - MUMPS, the linear solver in Debian's IPOPT, is not thread-safe, so a
//!   process-wide lock is held for the whole solve.
//!
//! IPOPT writes its messages with C stdio to standard output. By default
//! (`print_level` 0, `sb` = `yes`) a solve prints nothing; an option IPOPT
//! rejects is still reported by IPOPT itself on standard output.
#![allow(unsafe_code)]
#![deny(unsafe_op_in_unsafe_fn)]

use std::any::Any;
use std::ffi::{c_void, CString};
use std::fmt;
use std::panic::{self, AssertUnwindSafe};
use std::ptr;
use std::slice;
use std::str::FromStr;
use std::sync::Mutex;
use std::time::Instant;

use ipopt_sys as sys;
use serde::{Deserialize, Serialize};
use sys::{CNLP_Bool, CNLP_Index, CNLP_Number, CNLP_UserDataPtr};

use crate::nlp::Nlp;

mod hsl;

/// IPOPT's value for "no bound": anything at or beyond `nlp_upper_bound_inf`
/// (default `1e19`) in magnitude is treated as infinite.
const IPOPT_INFINITY: f64 = 2e19;

/// MUMPS (inside Debian's IPOPT) is not thread-safe: every solve holds this.
static IPOPT_LOCK: Mutex<()> = Mutex::new(());

const TRUE: CNLP_Bool = 1;
const FALSE: CNLP_Bool = 0;

// ---------------------------------------------------------------------------
// Errors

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
    #[error("IPOPT rejected option `{key}` = `{value}` (unknown option or invalid value)")]
    OptionRejected {
        /// The option's key.
        key: String,
        /// The value as text.
        value: String,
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

// ---------------------------------------------------------------------------
// Settings

/// The value of an extra IPOPT option.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum OptionValue {
    /// An integer option, e.g. `max_iter`.
    Int(i32),
    /// A numeric option, e.g. `tol`.
    Num(f64),
    /// A string option, e.g. `mu_strategy`.
    Str(String),
}

impl fmt::Display for OptionValue {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OptionValue::Int(v) => write!(f, "{v}"),
            OptionValue::Num(v) => write!(f, "{v:e}"),
            OptionValue::Str(v) => f.write_str(v),
        }
    }
}

/// One extra IPOPT option, passed to IPOPT verbatim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IpoptOption {
    /// IPOPT's option name, e.g. `mu_strategy`.
    pub key: String,
    /// The option's value.
    pub value: OptionValue,
}

impl IpoptOption {
    /// Parses `key=value` (whitespace around either is trimmed). The value is
    /// an [`OptionValue::Int`] if it parses as `i32`, else an
    /// [`OptionValue::Num`] if it parses as a finite `f64`, else an
    /// [`OptionValue::Str`].
    ///
    /// # Errors
    /// [`IpoptError::MalformedOption`] naming the text if there is no `=`,
    /// or the key or the value is empty.
    pub fn parse(text: &str) -> Result<Self, IpoptError> {
        let malformed = |reason| IpoptError::MalformedOption {
            text: text.to_owned(),
            reason,
        };
        let (key, value) = text
            .split_once('=')
            .ok_or_else(|| malformed("expected key=value"))?;
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(malformed("empty key"));
        }
        if value.is_empty() {
            return Err(malformed("empty value"));
        }
        let value = if let Ok(v) = value.parse::<i32>() {
            OptionValue::Int(v)
        } else if let Some(v) = value.parse::<f64>().ok().filter(|v| v.is_finite()) {
            OptionValue::Num(v)
        } else {
            OptionValue::Str(value.to_owned())
        };
        Ok(Self {
            key: key.to_owned(),
            value,
        })
    }
}

impl FromStr for IpoptOption {
    type Err = IpoptError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        Self::parse(text)
    }
}

impl fmt::Display for IpoptOption {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key, self.value)
    }
}

/// The sparse symmetric indefinite solver IPOPT uses for its KKT systems.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolver {
    /// Ours: a multifrontal `LDLᵀ` with threshold pivoting and delayed
    /// pivots ([`crate::kkt`]), given to IPOPT through its MA27 interface
    /// (`linear_solver=ma27`).
    #[default]
    Multifrontal,
    /// MUMPS, the solver Debian's IPOPT is built with.
    Mumps,
}

/// Settings of an IPOPT solve.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct IpoptSettings {
    /// Convergence tolerance (IPOPT `tol`, scaled NLP error, > 0). Default `1e-8`.
    pub ipopt_tol: f64,
    /// Absolute tolerance on the constraint violation at convergence (IPOPT
    /// `constr_viol_tol`, > 0). Default `1e-8` (IPOPT's own is 1e-4).
    pub ipopt_constr_viol_tol: f64,
    /// Constraint violation allowed for IPOPT's "solved to acceptable level"
    /// exit (IPOPT `acceptable_constr_viol_tol`, > 0). Default `1e-7` (IPOPT's own is 1e-2).
    pub ipopt_acceptable_constr_viol_tol: f64,
    /// IPOPT `bound_relax_factor` (≥ 0). Default `0`: IPOPT's own 1e-8
    /// relaxes bounds and then clips the returned point back into them,
    /// which moves steps at `h_min` and leaves constraint violations of
    /// ~1e-6 on the defects next to them.
    pub ipopt_bound_relax_factor: f64,
    /// Barrier update (IPOPT `mu_strategy`): `"adaptive"` (default; on the
    /// paper tasks 48/54 iterations against 50/85 for IPOPT's own
    /// `"monotone"`, same optimum) or `"monotone"`.
    pub ipopt_mu_strategy: String,
    /// MUMPS fill-reducing ordering (IPOPT `mumps_pivot_order`, 0–7), used
    /// when MUMPS is the linear solver. Default `0`, approximate minimum
    /// degree: on the paper tasks its factorizations are 10–13% faster than
    /// IPOPT's own `7` (automatic choice), and its analysis is the
    /// cheapest, which counts in re-plans.
    pub ipopt_mumps_pivot_order: i32,
    /// The sparse linear solver for IPOPT's KKT systems. Default
    /// [`LinearSolver::Multifrontal`].
    pub ipopt_linear_solver: LinearSolver,
    /// Iteration limit (IPOPT `max_iter`, at most `i32::MAX`). Default `3000`.
    pub ipopt_max_iter: usize,
    /// Console verbosity (IPOPT `print_level`, 0–12; 0 prints nothing). Default `0`.
    pub ipopt_print_level: i32,
    /// CPU-time limit in seconds (IPOPT `max_cpu_time`, > 0), or `None` for
    /// IPOPT's default (1e6 s). Default `None`.
    pub ipopt_max_cpu_time: Option<f64>,
    /// Extra options passed verbatim to IPOPT after all others (so they
    /// override them). Default empty.
    pub ipopt_options: Vec<IpoptOption>,
}

impl Default for IpoptSettings {
    fn default() -> Self {
        Self {
            ipopt_tol: 1e-8,
            ipopt_constr_viol_tol: 1e-8,
            ipopt_acceptable_constr_viol_tol: 1e-7,
            ipopt_bound_relax_factor: 0.0,
            ipopt_mu_strategy: "adaptive".to_string(),
            ipopt_mumps_pivot_order: 0,
            ipopt_linear_solver: LinearSolver::default(),
            ipopt_max_iter: 3000,
            ipopt_print_level: 0,
            ipopt_max_cpu_time: None,
            ipopt_options: Vec::new(),
        }
    }
}

impl IpoptSettings {
    /// Checks every field's range (IPOPT itself still checks option keys
    /// and values when they are set).
    ///
    /// # Errors
    /// [`IpoptError::InvalidSetting`] naming the first bad field.
    pub fn validate(&self) -> Result<(), IpoptError> {
        let bad = |name, reason: String| Err(IpoptError::InvalidSetting { name, reason });
        if !(self.ipopt_tol.is_finite() && self.ipopt_tol > 0.0) {
            return bad(
                "ipopt_tol",
                format!("must be finite and > 0, got {}", self.ipopt_tol),
            );
        }
        if !(self.ipopt_constr_viol_tol.is_finite() && self.ipopt_constr_viol_tol > 0.0) {
            return bad(
                "ipopt_constr_viol_tol",
                format!("must be finite and > 0, got {}", self.ipopt_constr_viol_tol),
            );
        }
        if !(self.ipopt_acceptable_constr_viol_tol.is_finite()
            && self.ipopt_acceptable_constr_viol_tol > 0.0)
        {
            return bad(
                "ipopt_acceptable_constr_viol_tol",
                format!(
                    "must be finite and > 0, got {}",
                    self.ipopt_acceptable_constr_viol_tol
                ),
            );
        }
        if !(self.ipopt_bound_relax_factor.is_finite() && self.ipopt_bound_relax_factor >= 0.0) {
            return bad(
                "ipopt_bound_relax_factor",
                format!(
                    "must be finite and >= 0, got {}",
                    self.ipopt_bound_relax_factor
                ),
            );
        }
        if !(0..=7).contains(&self.ipopt_mumps_pivot_order) {
            return bad(
                "ipopt_mumps_pivot_order",
                format!("must be in 0..=7, got {}", self.ipopt_mumps_pivot_order),
            );
        }
        if !matches!(self.ipopt_mu_strategy.as_str(), "adaptive" | "monotone") {
            return bad(
                "ipopt_mu_strategy",
                format!(
                    "must be \"adaptive\" or \"monotone\", got {:?}",
                    self.ipopt_mu_strategy
                ),
            );
        }
        if i32::try_from(self.ipopt_max_iter).is_err() {
            return bad(
                "ipopt_max_iter",
                format!("must be at most {}, got {}", i32::MAX, self.ipopt_max_iter),
            );
        }
        if !(0..=12).contains(&self.ipopt_print_level) {
            return bad(
                "ipopt_print_level",
                format!("must be in 0..=12, got {}", self.ipopt_print_level),
            );
        }
        if let Some(t) = self.ipopt_max_cpu_time {
            if !(t.is_finite() && t > 0.0) {
                return bad(
                    "ipopt_max_cpu_time",
                    format!("must be finite and > 0, got {t}"),
                );
            }
        }
        for option in &self.ipopt_options {
            let nul = option.key.contains('\0')
                || matches!(&option.value, OptionValue::Str(s) if s.contains('\0'));
            if option.key.trim().is_empty() || nul {
                return bad(
                    "ipopt_options",
                    format!("`{option}`: key must be non-empty and free of NUL bytes"),
                );
            }
            if matches!(option.value, OptionValue::Num(v) if v.is_nan()) {
                return bad("ipopt_options", format!("`{}`: value is NaN", option.key));
            }
        }
        Ok(())
    }

    /// The linear solver a solve uses: an `ipopt_options` entry
    /// `linear_solver` overrides [`IpoptSettings::ipopt_linear_solver`]
    /// (`"mumps"` is [`LinearSolver::Mumps`], `"ma27"` is ours, the only
    /// MA27 there is here); `None` for another name, which goes to IPOPT
    /// as given.
    pub fn linear_solver(&self) -> Option<LinearSolver> {
        let given = self
            .ipopt_options
            .iter()
            .rev()
            .find(|o| o.key.trim() == "linear_solver");
        match given.map(|o| &o.value) {
            None => Some(self.ipopt_linear_solver),
            Some(OptionValue::Str(name)) if name.trim() == "mumps" => Some(LinearSolver::Mumps),
            Some(OptionValue::Str(name)) if name.trim() == "ma27" => {
                Some(LinearSolver::Multifrontal)
            }
            Some(_) => None,
        }
    }
}

// ---------------------------------------------------------------------------
// Results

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
}

impl SolveStatus {
    /// `"solved"`, `"solved_acceptable"`, `"infeasible"`,
    /// `"iteration_limit"` or `"error"` (also the serde form).
    pub fn as_str(self) -> &'static str {
        match self {
            SolveStatus::Solved => "solved",
            SolveStatus::SolvedAcceptable => "solved_acceptable",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::IterationLimit => "iteration_limit",
            SolveStatus::Error => "error",
        }
    }
}

impl SolveStatus {
    /// Whether the point is a usable solution: [`SolveStatus::Solved`] or
    /// [`SolveStatus::SolvedAcceptable`].
    pub fn is_solved(self) -> bool {
        matches!(self, SolveStatus::Solved | SolveStatus::SolvedAcceptable)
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
fn classify_status(code: i32) -> (SolveStatus, &'static str) {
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

// ---------------------------------------------------------------------------
// Solve

/// Everything the callbacks need; `cnlp_solve`'s user-data pointer points
/// here. Sized before the solve so that callbacks do not allocate.
struct Session<'a> {
    nlp: &'a mut dyn Nlp,
    n: usize,
    m: usize,
    nnz_jac: usize,
    nnz_hess: usize,
    x_lower: Vec<f64>,
    x_upper: Vec<f64>,
    g_lower: Vec<f64>,
    g_upper: Vec<f64>,
    x0: Vec<f64>,
    /// Warm-start multipliers `(lambda, z_lower, z_upper)`; zeros if none.
    lambda0: Vec<f64>,
    z_lower0: Vec<f64>,
    z_upper0: Vec<f64>,
    /// Sparsity patterns, validated and converted to IPOPT's index type.
    jac_rows: Vec<CNLP_Index>,
    jac_cols: Vec<CNLP_Index>,
    hess_rows: Vec<CNLP_Index>,
    hess_cols: Vec<CNLP_Index>,
    /// IPOPT's iteration counter at its last intermediate report.
    iterations: usize,
    /// Whether IPOPT asked for the sizes (and so sized its result arrays).
    sized: bool,
    /// A panic caught in a callback, resumed after IPOPT returns.
    panic: Option<Box<dyn Any + Send + 'static>>,
}

impl Session<'_> {
    fn sizes_match(&self, n: CNLP_Index, m: Option<CNLP_Index>) -> bool {
        same(n, self.n) && m.is_none_or(|m| same(m, self.m))
    }
}

/// Whether IPOPT's `index` equals our `expected` size.
fn same(index: CNLP_Index, expected: usize) -> bool {
    usize::try_from(index).is_ok_and(|v| v == expected)
}

fn to_index(what: &'static str, value: usize) -> Result<CNLP_Index, IpoptError> {
    CNLP_Index::try_from(value).map_err(|_| IpoptError::DimensionOverflow { what, value })
}

/// Maps our infinite bounds to IPOPT's `±2e19`.
fn ipopt_bound(b: f64) -> f64 {
    b.clamp(-IPOPT_INFINITY, IPOPT_INFINITY)
}

/// Owns a `CNLP_ProblemPtr` and frees it on drop.
struct Problem(sys::CNLP_ProblemPtr);

impl Drop for Problem {
    fn drop(&mut self) {
        // SAFETY: self.0 came from a successful cnlp_create_problem and is
        // freed exactly once, here.
        unsafe { sys::cnlp_free_problem(self.0) };
    }
}

impl Problem {
    fn create() -> Result<Self, IpoptError> {
        let mut raw: sys::CNLP_ProblemPtr = ptr::null_mut();
        // SAFETY: `raw` is a valid out-pointer; all callbacks are
        // `unsafe extern "C"` functions of this module with the exact
        // signatures ipopt-sys declares; index style 0 = C (zero-based).
        let status = unsafe {
            sys::cnlp_create_problem(
                &mut raw,
                0,
                Some(sizes_cb),
                Some(init_cb),
                Some(bounds_cb),
                Some(eval_f_cb),
                Some(eval_g_cb),
                Some(eval_grad_f_cb),
                Some(eval_jac_g_cb),
                Some(eval_h_cb),
                None,
            )
        };
        if status != sys::CNLP_CreateProblemStatus_CNLP_SUCCESS || raw.is_null() {
            if !raw.is_null() {
                // SAFETY: a non-null problem from cnlp_create_problem, freed once.
                unsafe { sys::cnlp_free_problem(raw) };
            }
            return Err(IpoptError::CreateFailed(status));
        }
        let problem = Self(raw);
        // SAFETY: problem.0 is a live problem; intermediate_cb has the
        // declared signature.
        unsafe { sys::cnlp_set_intermediate_callback(problem.0, Some(intermediate_cb)) };
        Ok(problem)
    }

    fn set(&self, key: &str, value: &OptionValue) -> Result<(), IpoptError> {
        let rejected = || IpoptError::OptionRejected {
            key: key.to_owned(),
            value: value.to_string(),
        };
        let c_key = CString::new(key).map_err(|_| rejected())?;
        let accepted = match value {
            OptionValue::Int(v) => {
                // SAFETY: live problem, NUL-terminated key that outlives the call.
                let ok = unsafe { sys::cnlp_add_int_option(self.0, c_key.as_ptr(), *v) };
                // An integer written for a numeric option ("tol=1") is a number.
                // SAFETY: as above.
                ok != 0
                    || unsafe { sys::cnlp_add_num_option(self.0, c_key.as_ptr(), *v as f64) } != 0
            }
            OptionValue::Num(v) => {
                // SAFETY: live problem, NUL-terminated key that outlives the call.
                unsafe { sys::cnlp_add_num_option(self.0, c_key.as_ptr(), *v) != 0 }
            }
            OptionValue::Str(v) => {
                let c_value = CString::new(v.as_str()).map_err(|_| rejected())?;
                // SAFETY: live problem, NUL-terminated key and value that
                // outlive the call.
                unsafe { sys::cnlp_add_str_option(self.0, c_key.as_ptr(), c_value.as_ptr()) != 0 }
            }
        };
        if accepted {
            Ok(())
        } else {
            Err(rejected())
        }
    }
}

/// Solves `nlp` with IPOPT.
///
/// Holds a process-wide lock for the whole run (MUMPS is not thread-safe),
/// so concurrent calls are serialised. Options are set from the typed
/// settings first (`print_level`, `sb=yes` (no banner), the tolerances,
/// `mu_strategy`, `bound_relax_factor`, `mumps_pivot_order`, and for
/// Volley's KKT solver `linear_solver=ma27` with
/// `linear_system_scaling=none`, `max_iter`, `max_cpu_time`,
/// `warm_start_init_point=yes` if [`Nlp::initial_multipliers`] gives
/// multipliers), then `settings.ipopt_options`, which override them.
///
/// # Errors
/// Only if IPOPT could not be run: invalid settings, an option IPOPT
/// rejects, a dimension beyond `i32`, an inconsistent problem (sparsity
/// index out of range, NaN bound), or a failed problem creation. A run
/// that did not converge is `Ok` with its [`SolveStatus`].
///
/// # Panics
/// A panic in a callback of `nlp` stops IPOPT and is resumed here.
pub fn solve(nlp: &mut dyn Nlp, settings: &IpoptSettings) -> Result<Solution, IpoptError> {
    settings.validate()?;
    let mut session = prepare(nlp)?;
    let warm_start = warm_multipliers(&mut session);

    let guard = IPOPT_LOCK
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let problem = Problem::create()?;
    problem.set("print_level", &OptionValue::Int(settings.ipopt_print_level))?;
    problem.set("sb", &OptionValue::Str("yes".into()))?;
    problem.set("tol", &OptionValue::Num(settings.ipopt_tol))?;
    problem.set(
        "constr_viol_tol",
        &OptionValue::Num(settings.ipopt_constr_viol_tol),
    )?;
    problem.set(
        "mu_strategy",
        &OptionValue::Str(settings.ipopt_mu_strategy.clone()),
    )?;
    problem.set(
        "bound_relax_factor",
        &OptionValue::Num(settings.ipopt_bound_relax_factor),
    )?;
    problem.set(
        "acceptable_constr_viol_tol",
        &OptionValue::Num(settings.ipopt_acceptable_constr_viol_tol),
    )?;
    problem.set(
        "mumps_pivot_order",
        &OptionValue::Int(settings.ipopt_mumps_pivot_order),
    )?;
    if settings.linear_solver() == Some(LinearSolver::Multifrontal) {
        hsl::ensure_loaded().map_err(|reason| IpoptError::LinearSolverUnavailable { reason })?;
        problem.set("linear_solver", &OptionValue::Str("ma27".into()))?;
        // MC19 (IPOPT's scaling for the HSL solvers) is not in the stub.
        problem.set("linear_system_scaling", &OptionValue::Str("none".into()))?;
    }
    let max_iter = to_index("ipopt_max_iter", settings.ipopt_max_iter)?;
    problem.set("max_iter", &OptionValue::Int(max_iter))?;
    if let Some(t) = settings.ipopt_max_cpu_time {
        problem.set("max_cpu_time", &OptionValue::Num(t))?;
    }
    if warm_start {
        problem.set("warm_start_init_point", &OptionValue::Str("yes".into()))?;
    }
    for option in &settings.ipopt_options {
        problem.set(option.key.trim(), &option.value)?;
    }

    let start = Instant::now();
    let user_data = ptr::addr_of_mut!(session).cast::<c_void>();
    // SAFETY: problem.0 is live; user_data points to `session`, which
    // outlives the call and is not otherwise touched until it returns;
    // IPOPT calls the callbacks on this thread only, one at a time.
    let result = unsafe { sys::cnlp_solve(problem.0, user_data) };
    let seconds = start.elapsed().as_secs_f64();

    let (n, m) = (session.n, session.m);
    // Once IPOPT has asked for the sizes, the cnlp result arrays are vectors
    // of n (x, bound multipliers) or m (constraint multipliers) numbers owned
    // by `problem`, alive until it is dropped below.
    let (x, lambda, z_lower, z_upper) = if session.sized {
        // SAFETY: result.data.x holds n numbers (see above).
        let x = unsafe { copy_out(result.data.x, n) };
        // SAFETY: result.data.mult_g holds m numbers (see above).
        let lambda = unsafe { copy_out(result.data.mult_g, m) };
        // SAFETY: result.data.mult_x_L holds n numbers (see above).
        let z_lower = unsafe { copy_out(result.data.mult_x_L, n) };
        // SAFETY: result.data.mult_x_U holds n numbers (see above).
        let z_upper = unsafe { copy_out(result.data.mult_x_U, n) };
        (x, lambda, z_lower, z_upper)
    } else {
        (None, None, None, None)
    };
    drop(problem);
    drop(guard);
    if let Some(payload) = session.panic.take() {
        panic::resume_unwind(payload);
    }

    let x = x.unwrap_or_else(|| session.x0.clone());
    let lambda = lambda.unwrap_or_else(|| vec![0.0; m]);
    let z_lower = z_lower.unwrap_or_else(|| vec![0.0; n]);
    let z_upper = z_upper.unwrap_or_else(|| vec![0.0; n]);
    let mut constraints = vec![0.0; m];
    session.nlp.constraints(&x, &mut constraints);
    let objective = session.nlp.objective(&x);
    let (max_violation, worst_constraint) = violation(&session, &x, &constraints);

    let raw_status = result.status;
    let (status, status_name) = classify_status(raw_status);
    Ok(Solution {
        status,
        raw_status,
        status_name,
        iterations: session.iterations,
        objective,
        x,
        lambda,
        z_lower,
        z_upper,
        constraints,
        max_violation,
        worst_constraint,
        seconds,
    })
}

/// Reads the problem's structure into a [`Session`] and validates it.
fn prepare(nlp: &mut dyn Nlp) -> Result<Session<'_>, IpoptError> {
    let n = nlp.num_variables();
    let m = nlp.num_constraints();
    let nnz_jac = nlp.jacobian_nonzeros();
    let nnz_hess = nlp.hessian_nonzeros();
    to_index("variables", n)?;
    to_index("constraints", m)?;
    to_index("jacobian_nonzeros", nnz_jac)?;
    to_index("hessian_nonzeros", nnz_hess)?;

    let (mut x_lower, mut x_upper) = (vec![0.0; n], vec![0.0; n]);
    nlp.variable_bounds(&mut x_lower, &mut x_upper);
    let (mut g_lower, mut g_upper) = (vec![0.0; m], vec![0.0; m]);
    nlp.constraint_bounds(&mut g_lower, &mut g_upper);
    for (what, bounds) in [
        ("variable", &x_lower),
        ("variable", &x_upper),
        ("constraint", &g_lower),
        ("constraint", &g_upper),
    ] {
        if let Some(i) = bounds.iter().position(|b| b.is_nan()) {
            return Err(IpoptError::InvalidProblem(format!(
                "{what} bound {i} is NaN"
            )));
        }
    }
    let mut x0 = vec![0.0; n];
    nlp.initial_point(&mut x0);

    let (mut rows, mut cols) = (vec![0; nnz_jac], vec![0; nnz_jac]);
    nlp.jacobian_structure(&mut rows, &mut cols);
    for (k, (&r, &c)) in rows.iter().zip(&cols).enumerate() {
        if r >= m || c >= n {
            return Err(IpoptError::InvalidProblem(format!(
                "Jacobian entry {k} at ({r}, {c}) is outside {m}×{n}"
            )));
        }
    }
    // In range, hence below i32::MAX (checked for n and m above).
    let jac_rows = rows.iter().map(|&r| r as CNLP_Index).collect();
    let jac_cols = cols.iter().map(|&c| c as CNLP_Index).collect();

    let (mut rows, mut cols) = (vec![0; nnz_hess], vec![0; nnz_hess]);
    nlp.hessian_structure(&mut rows, &mut cols);
    for (k, (&r, &c)) in rows.iter().zip(&cols).enumerate() {
        if r >= n || c > r {
            return Err(IpoptError::InvalidProblem(format!(
                "Hessian entry {k} at ({r}, {c}) is not in the lower triangle of {n}×{n}"
            )));
        }
    }
    let hess_rows = rows.iter().map(|&r| r as CNLP_Index).collect();
    let hess_cols = cols.iter().map(|&c| c as CNLP_Index).collect();

    Ok(Session {
        nlp,
        n,
        m,
        nnz_jac,
        nnz_hess,
        x_lower,
        x_upper,
        g_lower,
        g_upper,
        x0,
        lambda0: vec![0.0; m],
        z_lower0: vec![0.0; n],
        z_upper0: vec![0.0; n],
        jac_rows,
        jac_cols,
        hess_rows,
        hess_cols,
        iterations: 0,
        sized: false,
        panic: None,
    })
}

/// Asks the problem for warm-start multipliers; whether it gave some.
fn warm_multipliers(session: &mut Session<'_>) -> bool {
    session.nlp.initial_multipliers(
        &mut session.lambda0,
        &mut session.z_lower0,
        &mut session.z_upper0,
    )
}

/// Worst violation of the constraint and variable bounds, and the index of
/// the worst-violated constraint.
fn violation(session: &Session<'_>, x: &[f64], g: &[f64]) -> (f64, Option<usize>) {
    let excess = |v: f64, lo: f64, hi: f64| {
        if v.is_nan() {
            f64::INFINITY
        } else {
            (lo - v).max(v - hi).max(0.0)
        }
    };
    let mut worst = 0.0;
    let mut worst_constraint = None;
    for (i, ((&v, &lo), &hi)) in g
        .iter()
        .zip(&session.g_lower)
        .zip(&session.g_upper)
        .enumerate()
    {
        let e = excess(v, lo, hi);
        if e > worst {
            worst = e;
            worst_constraint = Some(i);
        }
    }
    for ((&v, &lo), &hi) in x.iter().zip(&session.x_lower).zip(&session.x_upper) {
        worst = f64::max(worst, excess(v, lo, hi));
    }
    (worst, worst_constraint)
}

// ---------------------------------------------------------------------------
// Raw slices and callbacks

/// Copies `len` numbers from a cnlp result array.
///
/// # Safety
/// If `len > 0` and `ptr` is non-null, `ptr` must point to `len` readable
/// numbers.
unsafe fn copy_out(ptr: *const CNLP_Number, len: usize) -> Option<Vec<f64>> {
    // SAFETY: forwarded to the caller.
    unsafe { input(ptr, len) }.map(<[f64]>::to_vec)
}

/// A shared slice over IPOPT's array; `None` if it is null but non-empty.
///
/// # Safety
/// If `len > 0` and `ptr` is non-null, `ptr` must point to `len` numbers
/// that stay valid and unmodified for `'a`.
unsafe fn input<'a, T>(ptr: *const T, len: usize) -> Option<&'a [T]> {
    if len == 0 {
        Some(&[])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: non-null and valid for `len` elements by the caller's
        // contract; IPOPT does not write the array during the callback.
        Some(unsafe { slice::from_raw_parts(ptr, len) })
    }
}

/// A mutable slice over IPOPT's array; `None` if it is null but non-empty.
///
/// # Safety
/// If `len > 0` and `ptr` is non-null, `ptr` must point to `len` writable
/// elements, not aliased by any other live reference, for `'a`.
unsafe fn output<'a, T>(ptr: *mut T, len: usize) -> Option<&'a mut [T]> {
    if len == 0 {
        Some(&mut [])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: non-null, valid and unaliased for `len` elements by the
        // caller's contract.
        Some(unsafe { slice::from_raw_parts_mut(ptr, len) })
    }
}

/// The session behind `user_data`, or `None` if it is null.
///
/// # Safety
/// `user_data` must be null or the `Session` pointer given to `cnlp_solve`,
/// with no other reference to the session alive while the result is used.
unsafe fn session<'a, 'b>(user_data: CNLP_UserDataPtr) -> Option<&'a mut Session<'b>> {
    // SAFETY: by the caller's contract the pointer is null or points to the
    // live, otherwise unreferenced Session of this solve.
    unsafe { user_data.cast::<Session<'b>>().as_mut() }
}

/// Runs a callback body, converting `false`, a missing session and a panic
/// into failure. After a panic every callback fails, so IPOPT stops soon;
/// the payload is resumed by [`solve`].
fn guarded(
    session: Option<&mut Session<'_>>,
    body: impl FnOnce(&mut Session<'_>) -> bool,
) -> CNLP_Bool {
    let Some(session) = session else {
        return FALSE;
    };
    if session.panic.is_some() {
        return FALSE;
    }
    match panic::catch_unwind(AssertUnwindSafe(|| body(&mut *session))) {
        Ok(true) => TRUE,
        Ok(false) => FALSE,
        Err(payload) => {
            session.panic = Some(payload);
            FALSE
        }
    }
}

/// Copies a validated sparsity pattern into IPOPT's arrays.
///
/// # Safety
/// `rows` and `cols` must be null or point to `len` writable indices each.
unsafe fn write_structure(
    rows: *mut CNLP_Index,
    cols: *mut CNLP_Index,
    pattern: (&[CNLP_Index], &[CNLP_Index]),
) -> bool {
    let len = pattern.0.len();
    // SAFETY: by the caller's contract, IPOPT's arrays of `len` indices.
    let (Some(r), Some(c)) = (unsafe { output(rows, len) }, unsafe { output(cols, len) }) else {
        return false;
    };
    r.copy_from_slice(pattern.0);
    c.copy_from_slice(pattern.1);
    true
}

/// IPOPT asks for the problem's dimensions.
unsafe extern "C" fn sizes_cb(
    n: *mut CNLP_Index,
    m: *mut CNLP_Index,
    nnz_jac_g: *mut CNLP_Index,
    nnz_h_lag: *mut CNLP_Index,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if n.is_null() || m.is_null() || nnz_jac_g.is_null() || nnz_h_lag.is_null() {
            return false;
        }
        // All four fit in CNLP_Index (checked by `prepare`).
        let dims = [s.n, s.m, s.nnz_jac, s.nnz_hess].map(|d| d as CNLP_Index);
        // SAFETY: four non-null out-pointers to IPOPT's index variables.
        unsafe { (*n, *m, *nnz_jac_g, *nnz_h_lag) = (dims[0], dims[1], dims[2], dims[3]) };
        s.sized = true;
        true
    })
}

/// IPOPT asks for the starting point and, when warm-starting, multipliers.
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn init_cb(
    n: CNLP_Index,
    init_x: CNLP_Bool,
    x: *mut CNLP_Number,
    init_z: CNLP_Bool,
    z_l: *mut CNLP_Number,
    z_u: *mut CNLP_Number,
    m: CNLP_Index,
    init_lambda: CNLP_Bool,
    lambda: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, Some(m)) {
            return false;
        }
        if init_x != 0 {
            // SAFETY: IPOPT's x has n = s.n entries (checked above).
            let Some(x) = (unsafe { output(x, s.n) }) else {
                return false;
            };
            x.copy_from_slice(&s.x0);
        }
        if init_z != 0 {
            // SAFETY: IPOPT's bound multipliers have n = s.n entries each.
            let (Some(zl), Some(zu)) = (unsafe { output(z_l, s.n) }, unsafe { output(z_u, s.n) })
            else {
                return false;
            };
            zl.copy_from_slice(&s.z_lower0);
            zu.copy_from_slice(&s.z_upper0);
        }
        if init_lambda != 0 {
            // SAFETY: IPOPT's lambda has m = s.m entries (checked above).
            let Some(l) = (unsafe { output(lambda, s.m) }) else {
                return false;
            };
            l.copy_from_slice(&s.lambda0);
        }
        true
    })
}

/// IPOPT asks for the variable and constraint bounds.
unsafe extern "C" fn bounds_cb(
    n: CNLP_Index,
    x_l: *mut CNLP_Number,
    x_u: *mut CNLP_Number,
    m: CNLP_Index,
    g_l: *mut CNLP_Number,
    g_u: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, Some(m)) {
            return false;
        }
        for (ptr, len, source) in [
            (x_l, s.n, &s.x_lower),
            (x_u, s.n, &s.x_upper),
            (g_l, s.m, &s.g_lower),
            (g_u, s.m, &s.g_upper),
        ] {
            // SAFETY: IPOPT's bound arrays have n or m entries (checked above).
            let Some(out) = (unsafe { output(ptr, len) }) else {
                return false;
            };
            for (o, &b) in out.iter_mut().zip(source) {
                *o = ipopt_bound(b);
            }
        }
        true
    })
}

/// IPOPT asks for `f(x)`.
unsafe extern "C" fn eval_f_cb(
    n: CNLP_Index,
    x: *const CNLP_Number,
    _new_x: CNLP_Bool,
    obj_value: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, None) || obj_value.is_null() {
            return false;
        }
        // SAFETY: IPOPT's x has n = s.n entries (checked above).
        let Some(x) = (unsafe { input(x, s.n) }) else {
            return false;
        };
        let f = s.nlp.objective(x);
        // SAFETY: obj_value is IPOPT's non-null output number.
        unsafe { *obj_value = f };
        // A non-finite value makes IPOPT reject the trial point.
        f.is_finite()
    })
}

/// IPOPT asks for `∇f(x)`.
unsafe extern "C" fn eval_grad_f_cb(
    n: CNLP_Index,
    x: *const CNLP_Number,
    _new_x: CNLP_Bool,
    grad_f: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, None) {
            return false;
        }
        // SAFETY: IPOPT's x and grad_f have n = s.n entries (checked above).
        let (Some(x), Some(grad)) = (unsafe { input(x, s.n) }, unsafe { output(grad_f, s.n) })
        else {
            return false;
        };
        s.nlp.objective_gradient(x, grad);
        true
    })
}

/// IPOPT asks for `g(x)`.
unsafe extern "C" fn eval_g_cb(
    n: CNLP_Index,
    x: *const CNLP_Number,
    _new_x: CNLP_Bool,
    m: CNLP_Index,
    g: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, Some(m)) {
            return false;
        }
        // SAFETY: IPOPT's x has n = s.n and g has m = s.m entries (checked above).
        let (Some(x), Some(g)) = (unsafe { input(x, s.n) }, unsafe { output(g, s.m) }) else {
            return false;
        };
        s.nlp.constraints(x, g);
        // A non-finite value makes IPOPT reject the trial point.
        g.iter().all(|v| v.is_finite())
    })
}

/// IPOPT asks for the Jacobian's structure (`values` null) or values.
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn eval_jac_g_cb(
    n: CNLP_Index,
    x: *const CNLP_Number,
    _new_x: CNLP_Bool,
    m: CNLP_Index,
    nele_jac: CNLP_Index,
    i_row: *mut CNLP_Index,
    j_col: *mut CNLP_Index,
    values: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, Some(m)) || !same(nele_jac, s.nnz_jac) {
            return false;
        }
        if values.is_null() {
            // SAFETY: IPOPT's iRow and jCol have nele_jac = s.nnz_jac entries.
            return unsafe { write_structure(i_row, j_col, (&s.jac_rows, &s.jac_cols)) };
        }
        // SAFETY: IPOPT's x has n = s.n and values nele_jac = s.nnz_jac
        // entries (checked above).
        let (Some(x), Some(v)) = (unsafe { input(x, s.n) }, unsafe {
            output(values, s.nnz_jac)
        }) else {
            return false;
        };
        s.nlp.jacobian_values(x, v);
        true
    })
}

/// IPOPT asks for the structure (`values` null) or values of the lower
/// triangle of the Hessian of the Lagrangian.
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn eval_h_cb(
    n: CNLP_Index,
    x: *const CNLP_Number,
    _new_x: CNLP_Bool,
    obj_factor: CNLP_Number,
    m: CNLP_Index,
    lambda: *const CNLP_Number,
    _new_lambda: CNLP_Bool,
    nele_hess: CNLP_Index,
    i_row: *mut CNLP_Index,
    j_col: *mut CNLP_Index,
    values: *mut CNLP_Number,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        if !s.sizes_match(n, Some(m)) || !same(nele_hess, s.nnz_hess) {
            return false;
        }
        if values.is_null() {
            // SAFETY: IPOPT's iRow and jCol have nele_hess = s.nnz_hess entries.
            return unsafe { write_structure(i_row, j_col, (&s.hess_rows, &s.hess_cols)) };
        }
        // SAFETY: IPOPT's x has n = s.n, lambda m = s.m and values
        // nele_hess = s.nnz_hess entries (checked above).
        let (Some(x), Some(l), Some(v)) = (
            unsafe { input(x, s.n) },
            unsafe { input(lambda, s.m) },
            unsafe { output(values, s.nnz_hess) },
        ) else {
            return false;
        };
        s.nlp.hessian_values(x, obj_factor, l, v);
        true
    })
}

/// IPOPT reports an iteration; we count it (and stop after a panic).
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn intermediate_cb(
    _alg_mod: sys::CNLP_AlgorithmMode,
    iter_count: CNLP_Index,
    _obj_value: CNLP_Number,
    _inf_pr: CNLP_Number,
    _inf_du: CNLP_Number,
    _mu: CNLP_Number,
    _d_norm: CNLP_Number,
    _regularization_size: CNLP_Number,
    _alpha_du: CNLP_Number,
    _alpha_pr: CNLP_Number,
    _ls_trials: CNLP_Index,
    user_data: CNLP_UserDataPtr,
) -> CNLP_Bool {
    // SAFETY: user_data is the Session pointer passed to cnlp_solve, and
    // IPOPT runs one callback at a time.
    let session = unsafe { session(user_data) };
    guarded(session, |s| {
        s.iterations = s.iterations.max(usize::try_from(iter_count).unwrap_or(0));
        true
    })
}
