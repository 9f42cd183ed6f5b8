//! The IPOPT backend: maps an [`Nlp`] onto IPOPT's C interface (the "cnlp"
//! API of `ipopt-sys`).
//!
//! * [`settings`]: the typed settings of a solve and their ranges;
//! * [`options`]: extra options passed verbatim (`--ipopt key=value`);
//! * [`status`]: IPOPT's exit status mapped to [`SolveStatus`], the
//!   [`Solution`], and the errors of a solve that could not run;
//! * `ffi` (private): the only `unsafe` code of the workspace: the problem
//!   object, the callbacks, and the bridge to Volley's KKT solver.
//!
//! # Concurrency
//!
//! Solves run side by side on different threads. Each owns its problem,
//! its callbacks' state and, with Volley's KKT solver, its factors (held
//! for the solve by the thread that runs it; nothing is shared between
//! solves). Two locks remain, each where a library is not thread-safe:
//! MUMPS (Debian's IPOPT's built-in solver, whose sequential MPI stub has
//! process-wide state) holds a process-wide lock for the whole solve, and
//! the first solve with Volley's solver in a process holds a lock while
//! IPOPT loads the solver's library (IPOPT's loader keeps its function
//! pointers in globals); every later one runs without a lock.
//!
//! IPOPT writes its messages with C stdio to standard output. By default
//! (`print_level` 0, `sb` = `yes`) a solve prints nothing.

mod ffi;
pub mod options;
pub mod settings;
pub mod status;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard};

pub use options::{check_stored_option, IpoptOption, OptionValue, STORED_OPTIONS};
pub use settings::{IpoptSettings, LinearSolver};
pub use status::{IpoptError, Solution, SolveStatus};

use crate::nlp::Nlp;

/// MUMPS is not thread-safe: a MUMPS solve holds this for its whole run.
static MUMPS_LOCK: Mutex<()> = Mutex::new(());

/// Held by the first solve with Volley's KKT solver while IPOPT loads it.
static LOADER_LOCK: Mutex<()> = Mutex::new(());
/// Whether a solve with Volley's KKT solver has completed in this process
/// (IPOPT's loader has run, its globals are set for good).
static LOADED: AtomicBool = AtomicBool::new(false);

fn lock(m: &'static Mutex<()>) -> MutexGuard<'static, ()> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// The lock a solve with `solver` must hold, if any.
fn serialise(solver: Option<LinearSolver>) -> Option<MutexGuard<'static, ()>> {
    match solver {
        Some(LinearSolver::Multifrontal) if LOADED.load(Ordering::Acquire) => None,
        Some(LinearSolver::Multifrontal) => Some(lock(&LOADER_LOCK)),
        // MUMPS, or a solver name IPOPT resolves itself: serialise.
        _ => Some(lock(&MUMPS_LOCK)),
    }
}

/// Checks that IPOPT accepts every extra option of `settings`, without
/// letting IPOPT print on standard output, and returns the settings with
/// each option typed as IPOPT took it (so that a solve sets it at the
/// first try and IPOPT has nothing to print). A refused option is an
/// [`IpoptError::OptionRejected`] whose reason is the first line IPOPT
/// printed about it (IPOPT goes on to print the option's documentation).
/// Meant for a program's start, before any concurrent work: it redirects
/// the process's standard output while it runs.
///
/// # Errors
/// Invalid settings, or the first option IPOPT refuses.
pub fn check_options(settings: &IpoptSettings) -> Result<IpoptSettings, IpoptError> {
    settings.validate()?;
    let problem = ffi::Problem::create()?;
    let mut checked = settings.clone();
    for option in &mut checked.ipopt_options {
        let (result, printed) =
            ffi::capture_stdout(|| problem.set(option.key.trim(), &option.value));
        match result {
            Ok(value) => option.value = value,
            Err(IpoptError::OptionRejected { key, value, .. }) => {
                let reason = printed
                    .lines()
                    .map(str::trim)
                    .find(|l| !l.is_empty())
                    .unwrap_or("unknown option or invalid value")
                    .to_owned();
                return Err(IpoptError::OptionRejected { key, value, reason });
            }
            Err(e) => return Err(e),
        }
    }
    Ok(checked)
}

/// Checks that the linear solver `settings` ask for can run: for Volley's
/// KKT solver, that its stub library can be written to the temporary
/// directory and loaded (once per process; later calls return the first
/// answer). Meant for a command's start, so that a broken environment is
/// an error before any work rather than a re-plan that silently fails.
///
/// # Errors
/// [`IpoptError::LinearSolverUnavailable`] saying why the stub did not load.
pub fn check_linear_solver(settings: &IpoptSettings) -> Result<(), IpoptError> {
    if settings.linear_solver() == Some(LinearSolver::Multifrontal) {
        ffi::hsl::ensure_loaded()
            .map_err(|reason| IpoptError::LinearSolverUnavailable { reason })?;
    }
    Ok(())
}

/// Solves `nlp` with IPOPT.
///
/// Options are set from the typed settings first (`option_file_name` empty,
/// so that IPOPT reads no `ipopt.opt`; `print_level`, `sb=yes`
/// (no banner), the tolerances, `mu_strategy`, `bound_relax_factor`,
/// `mumps_pivot_order`, and for Volley's KKT solver `linear_solver=ma27`
/// with `linear_system_scaling=none`, `max_iter`,
/// `warm_start_init_point=yes` if [`Nlp::initial_multipliers`] gives
/// multipliers), then `settings.ipopt_options`, which override them. Safe
/// to call from several threads at once (see the module documentation).
///
/// # Errors
/// Only if IPOPT could not be run: invalid settings, an option IPOPT
/// rejects, a dimension beyond `i32`, an inconsistent problem (sparsity
/// index out of range, NaN bound), a failed problem creation, or Volley's
/// KKT solver not loadable. A run that did not converge is `Ok` with its
/// [`SolveStatus`].
///
/// # Panics
/// A panic in a callback of `nlp` stops IPOPT and is resumed here.
pub fn solve(nlp: &mut dyn Nlp, settings: &IpoptSettings) -> Result<Solution, IpoptError> {
    settings.validate()?;
    let mut session = ffi::prepare(nlp)?;
    let warm_start = ffi::warm_multipliers(&mut session);
    let solver = settings.linear_solver();
    let ours = solver == Some(LinearSolver::Multifrontal);
    if ours {
        ffi::hsl::ensure_loaded()
            .map_err(|reason| IpoptError::LinearSolverUnavailable { reason })?;
    }
    let guard = serialise(solver);
    // The time limit is this solve's wall-clock deadline, checked at every
    // iteration and inside them (evaluations, factorizations).
    let deadline = settings
        .ipopt_max_cpu_time
        .map(|t| std::time::Instant::now() + std::time::Duration::from_secs_f64(t));
    session.set_deadline(deadline);
    // This solve's own KKT factors, dropped when it ends.
    let factors = ours.then(|| ffi::hsl::SolveFactors::enter(deadline));

    let problem = ffi::Problem::create()?;
    // No hidden input: IPOPT would read `ipopt.opt` from the working
    // directory at the start of every solve (a stray file there changes
    // every solve, and the plan would record options it did not use).
    problem.set("option_file_name", &OptionValue::Str(String::new()))?;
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
    if ours {
        problem.set("linear_solver", &OptionValue::Str("ma27".into()))?;
        // MC19 (IPOPT's scaling for the HSL solvers) is not in the stub.
        problem.set("linear_system_scaling", &OptionValue::Str("none".into()))?;
    }
    let max_iter = ffi::to_index("ipopt_max_iter", settings.ipopt_max_iter)?;
    problem.set("max_iter", &OptionValue::Int(max_iter))?;
    // IPOPT's own `max_cpu_time` is not set: it counts the process's CPU
    // time, which concurrent solves share, so a solve beside others would
    // stop early. The deadline above is this solve's own.
    if warm_start {
        problem.set("warm_start_init_point", &OptionValue::Str("yes".into()))?;
    }
    for option in &settings.ipopt_options {
        problem.set(option.key.trim(), &option.value)?;
    }

    let raw = problem.solve(&mut session);
    drop(problem);
    let timed_out = session.timed_out() || factors.as_ref().is_some_and(|f| f.timed_out());
    drop(factors);
    if ours && guard.is_some() {
        LOADED.store(true, Ordering::Release);
    }
    drop(guard);
    session.resume_panic();

    let (n, m) = (session.n(), session.m());
    let x = raw.x.unwrap_or_else(|| session.x0().to_vec());
    let lambda = raw.lambda.unwrap_or_else(|| vec![0.0; m]);
    let z_lower = raw.z_lower.unwrap_or_else(|| vec![0.0; n]);
    let z_upper = raw.z_upper.unwrap_or_else(|| vec![0.0; n]);
    let constraints = session.constraints(&x);
    let objective = session.objective(&x);
    let (max_violation, worst_constraint) = ffi::violation(&session, &x, &constraints);

    let (status, status_name) = if timed_out {
        (SolveStatus::IterationLimit, status::TIME_LIMIT)
    } else {
        status::classify_status(raw.status)
    };
    Ok(Solution {
        status,
        raw_status: raw.status,
        status_name,
        iterations: session.iterations(),
        objective,
        x,
        lambda,
        z_lower,
        z_upper,
        constraints,
        max_violation,
        worst_constraint,
        seconds: raw.seconds,
    })
}
