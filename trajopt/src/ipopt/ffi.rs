//! The unsafe half of the IPOPT backend: the cnlp problem object, the
//! callbacks IPOPT calls, and (in [`hsl`]) the bridge through which IPOPT
//! reaches Volley's KKT solver. The rest of [`crate::ipopt`] is safe.
//!
//! The rules:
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
//!   prepared before the solve.
#![allow(unsafe_code)]
#![deny(unsafe_op_in_unsafe_fn)]

use std::any::Any;
use std::ffi::{c_void, CString};
use std::panic::{self, AssertUnwindSafe};
use std::ptr;
use std::slice;
use std::time::Instant;

use ipopt_sys as sys;
use sys::{CNLP_Bool, CNLP_Index, CNLP_Number, CNLP_UserDataPtr};

use super::{IpoptError, OptionValue};
use crate::nlp::Nlp;

pub(super) mod hsl;

/// IPOPT's value for "no bound": anything at or beyond `nlp_upper_bound_inf`
/// (default `1e19`) in magnitude is treated as infinite.
const IPOPT_INFINITY: f64 = 2e19;

const TRUE: CNLP_Bool = 1;
const FALSE: CNLP_Bool = 0;

/// Everything the callbacks need; `cnlp_solve`'s user-data pointer points
/// here. Sized before the solve so that callbacks do not allocate.
pub(super) struct Session<'a> {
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
    /// When the solve must stop (wall clock), if ever.
    deadline: Option<Instant>,
    /// Whether it was stopped for that.
    timed_out: bool,
}

impl Session<'_> {
    /// Stops the solve at `deadline` (checked at every iteration and every
    /// function evaluation).
    pub(super) fn set_deadline(&mut self, deadline: Option<Instant>) {
        self.deadline = deadline;
    }

    /// Whether the solve was stopped at its deadline.
    pub(super) fn timed_out(&self) -> bool {
        self.timed_out
    }

    /// Past the deadline: remembers it and says so.
    fn late(&mut self) -> bool {
        if self.deadline.is_some_and(|d| Instant::now() >= d) {
            self.timed_out = true;
        }
        self.timed_out
    }

    /// IPOPT's iteration counter at its last report.
    pub(super) fn iterations(&self) -> usize {
        self.iterations
    }

    /// Number of variables.
    pub(super) fn n(&self) -> usize {
        self.n
    }

    /// Number of constraints.
    pub(super) fn m(&self) -> usize {
        self.m
    }

    /// The starting point.
    pub(super) fn x0(&self) -> &[f64] {
        &self.x0
    }

    /// `g(x)` of the problem.
    pub(super) fn constraints(&mut self, x: &[f64]) -> Vec<f64> {
        let mut g = vec![0.0; self.m];
        self.nlp.constraints(x, &mut g);
        g
    }

    /// `f(x)` of the problem.
    pub(super) fn objective(&mut self, x: &[f64]) -> f64 {
        self.nlp.objective(x)
    }

    /// Resumes a panic caught in a callback, if there was one.
    pub(super) fn resume_panic(&mut self) {
        if let Some(payload) = self.panic.take() {
            panic::resume_unwind(payload);
        }
    }

    fn sizes_match(&self, n: CNLP_Index, m: Option<CNLP_Index>) -> bool {
        same(n, self.n) && m.is_none_or(|m| same(m, self.m))
    }
}

/// Whether IPOPT's `index` equals our `expected` size.
fn same(index: CNLP_Index, expected: usize) -> bool {
    usize::try_from(index).is_ok_and(|v| v == expected)
}

pub(super) fn to_index(what: &'static str, value: usize) -> Result<CNLP_Index, IpoptError> {
    CNLP_Index::try_from(value).map_err(|_| IpoptError::DimensionOverflow { what, value })
}

/// Maps our infinite bounds to IPOPT's `±2e19`.
fn ipopt_bound(b: f64) -> f64 {
    b.clamp(-IPOPT_INFINITY, IPOPT_INFINITY)
}

/// Owns a `CNLP_ProblemPtr` and frees it on drop.
pub(super) struct Problem(sys::CNLP_ProblemPtr);

impl Drop for Problem {
    fn drop(&mut self) {
        // SAFETY: self.0 came from a successful cnlp_create_problem and is
        // freed exactly once, here.
        unsafe { sys::cnlp_free_problem(self.0) };
    }
}

impl Problem {
    /// A new IPOPT problem with this module's callbacks.
    pub(super) fn create() -> Result<Self, IpoptError> {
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

    /// Sets one IPOPT option; returns the value as IPOPT took it (an
    /// integer given for a numeric option is a number). IPOPT's refusal
    /// is [`IpoptError::OptionRejected`].
    pub(super) fn set(&self, key: &str, value: &OptionValue) -> Result<OptionValue, IpoptError> {
        let rejected = || IpoptError::OptionRejected {
            key: key.to_owned(),
            value: value.to_string(),
            reason: "unknown option or invalid value".to_owned(),
        };
        let c_key = CString::new(key).map_err(|_| rejected())?;
        let accepted = match value {
            OptionValue::Int(v) => {
                // SAFETY: live problem, NUL-terminated key that outlives the call.
                if unsafe { sys::cnlp_add_int_option(self.0, c_key.as_ptr(), *v) } != 0 {
                    Some(value.clone())
                // An integer written for a numeric option ("tol=1") is a number.
                // SAFETY: as above.
                } else if unsafe { sys::cnlp_add_num_option(self.0, c_key.as_ptr(), *v as f64) }
                    != 0
                {
                    Some(OptionValue::Num(*v as f64))
                } else {
                    None
                }
            }
            OptionValue::Num(v) => {
                // SAFETY: live problem, NUL-terminated key that outlives the call.
                (unsafe { sys::cnlp_add_num_option(self.0, c_key.as_ptr(), *v) } != 0)
                    .then(|| value.clone())
            }
            OptionValue::Str(v) => {
                let c_value = CString::new(v.as_str()).map_err(|_| rejected())?;
                // SAFETY: live problem, NUL-terminated key and value that
                // outlive the call.
                (unsafe { sys::cnlp_add_str_option(self.0, c_key.as_ptr(), c_value.as_ptr()) } != 0)
                    .then(|| value.clone())
            }
        };
        accepted.ok_or_else(rejected)
    }

    /// Runs IPOPT on `session`: the returned point and multipliers (`None`
    /// where IPOPT never sized its result arrays), its status code and the
    /// wall time.
    pub(super) fn solve(&self, session: &mut Session<'_>) -> RawResult {
        let start = Instant::now();
        let user_data = ptr::addr_of_mut!(*session).cast::<c_void>();
        // SAFETY: self.0 is live; user_data points to `session`, which
        // outlives the call and is not otherwise touched until it returns;
        // IPOPT calls the callbacks on this thread only, one at a time.
        let result = unsafe { sys::cnlp_solve(self.0, user_data) };
        let seconds = start.elapsed().as_secs_f64();
        let (n, m) = (session.n, session.m);
        // Once IPOPT has asked for the sizes, the cnlp result arrays are
        // vectors of n (x, bound multipliers) or m (constraint multipliers)
        // numbers owned by the problem, alive until it is dropped.
        let point = session.sized.then(|| {
            // SAFETY: result.data.x holds n numbers (see above).
            let x = unsafe { copy_out(result.data.x, n) };
            // SAFETY: result.data.mult_g holds m numbers (see above).
            let lambda = unsafe { copy_out(result.data.mult_g, m) };
            // SAFETY: result.data.mult_x_L holds n numbers (see above).
            let z_lower = unsafe { copy_out(result.data.mult_x_L, n) };
            // SAFETY: result.data.mult_x_U holds n numbers (see above).
            let z_upper = unsafe { copy_out(result.data.mult_x_U, n) };
            (x, lambda, z_lower, z_upper)
        });
        let (x, lambda, z_lower, z_upper) = point.unwrap_or((None, None, None, None));
        RawResult {
            status: result.status,
            x,
            lambda,
            z_lower,
            z_upper,
            seconds,
        }
    }
}

/// What [`Problem::solve`] returns.
pub(super) struct RawResult {
    /// IPOPT's `ApplicationReturnStatus` code.
    pub status: i32,
    /// The final point, if IPOPT produced one.
    pub x: Option<Vec<f64>>,
    /// Constraint multipliers.
    pub lambda: Option<Vec<f64>>,
    /// Lower-bound multipliers.
    pub z_lower: Option<Vec<f64>>,
    /// Upper-bound multipliers.
    pub z_upper: Option<Vec<f64>>,
    /// Wall time of the run, s.
    pub seconds: f64,
}

pub(super) fn prepare(nlp: &mut dyn Nlp) -> Result<Session<'_>, IpoptError> {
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
        deadline: None,
        timed_out: false,
    })
}

/// Asks the problem for warm-start multipliers; whether it gave some.
pub(super) fn warm_multipliers(session: &mut Session<'_>) -> bool {
    session.nlp.initial_multipliers(
        &mut session.lambda0,
        &mut session.z_lower0,
        &mut session.z_upper0,
    )
}

/// Worst violation of the constraint and variable bounds, and the index of
/// the worst-violated constraint.
pub(super) fn violation(session: &Session<'_>, x: &[f64], g: &[f64]) -> (f64, Option<usize>) {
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
        if !s.sizes_match(n, None) || obj_value.is_null() || s.late() {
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
        if !s.sizes_match(n, None) || s.late() {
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
        if !s.sizes_match(n, Some(m)) || s.late() {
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
        // Returning false stops IPOPT (User_Requested_Stop).
        !s.late()
    })
}

/// Runs `work` with the process's standard output (file descriptor 1, C
/// stdio flushed before and after) sent to an unnamed temporary file, and
/// returns its result and what was written there. For checking options:
/// IPOPT prints its reasons for refusing one, and the option's whole
/// documentation, on standard output. Not for concurrent use: any other
/// thread's output to the descriptor in the meantime is caught too.
pub(super) fn capture_stdout<R>(work: impl FnOnce() -> R) -> (R, String) {
    use std::io::{Read as _, Seek as _};
    use std::os::fd::AsRawFd as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let file = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .custom_flags(libc::O_TMPFILE)
        .open(std::env::temp_dir());
    let Ok(mut file) = file else {
        return (work(), String::new());
    };
    // SAFETY: fflush(NULL) flushes every C output stream; dup of fd 1
    // returns a new descriptor or -1.
    let saved = unsafe {
        libc::fflush(ptr::null_mut());
        libc::dup(1)
    };
    if saved < 0 {
        return (work(), String::new());
    }
    // SAFETY: both descriptors are open; dup2 makes fd 1 the file.
    let redirected = unsafe { libc::dup2(file.as_raw_fd(), 1) } >= 0;
    let result = work();
    // SAFETY: flush C stdio into the file, put the saved descriptor back
    // on fd 1 and close the copy.
    unsafe {
        libc::fflush(ptr::null_mut());
        if redirected {
            libc::dup2(saved, 1);
        }
        libc::close(saved);
    }
    let mut text = String::new();
    if file.rewind().is_ok() {
        let _ = file.read_to_string(&mut text);
    }
    (result, text)
}
