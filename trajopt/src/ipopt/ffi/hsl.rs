//! Volley's KKT solver behind IPOPT's MA27 interface.
//!
//! Debian's IPOPT 3.11 ships with MUMPS only, but it can load HSL's MA27
//! at run time: for `linear_solver=ma27` it `dlopen`s `libhsl.so` and
//! calls `ma27id_`, `ma27ad_` (analysis), `ma27bd_` (factorization,
//! reporting the number of negative eigenvalues in `INFO(15)`) and
//! `ma27cd_` (solve). `build.rs` compiles `csrc/hsl_stub.c` into a
//! `libhsl.so` whose entry points forward to the functions here, which run
//! an [`LdlSolver`] ([`crate::kkt::KktFactor`]). The binary carries the
//! stub; [`ensure_loaded`] opens it from an unnamed file in the temporary
//! directory (`O_TMPFILE`: the file never has a name, so nothing is left
//! behind even if the process is killed), before IPOPT is asked for MA27.
//! Its `DT_SONAME` is `libhsl.so`, so IPOPT's own `dlopen("libhsl.so")`
//! gets the loaded copy.
//!
//! # Whose factors
//!
//! Each solve owns its factors: [`SolveFactors::enter`], called by
//! [`crate::ipopt::solve`] on the thread that runs IPOPT, installs an
//! empty table for that thread (IPOPT calls MA27 on the thread that called
//! it), and dropping the guard at the end of the solve drops the table and
//! every factor in it. The analysis stores a key in `IKEEP(1..2)` (which
//! IPOPT keeps and passes to every factorization: the solve's table number
//! and the factor's index in it), the factorization copies it into
//! `IW(1..2)` (which IPOPT passes to every solve). No lock is shared
//! between solves, and no solve can evict another's factor.
//!
//! Errors map onto MA27's flags as IPOPT reads them: an index out of range
//! in the analysis is `IFLAG = 1` (IPOPT stops), a singular matrix in the
//! factorization is `IFLAG = 3` (IPOPT regularizes and factors again), a
//! key that is not this solve's is `IFLAG = −1` (IPOPT reports a fatal
//! error; it cannot happen with the guard held).

use std::cell::RefCell;
use std::slice;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::OnceLock;

use crate::kkt::{KktError, KktFactor};
use crate::linsolve::LdlSolver;

/// Analyses one solve may run (IPOPT runs one per structure, i.e. one per
/// solve): a bound on the memory a solve holds.
const MAX_FACTORS: usize = 8;

type Fint = i32;

/// Makes a solver from an analysed structure (`n`, 0-based triplets).
type Analyse = fn(usize, &[usize], &[usize]) -> Result<Box<dyn LdlSolver>, KktError>;

fn multifrontal(n: usize, rows: &[usize], cols: &[usize]) -> Result<Box<dyn LdlSolver>, KktError> {
    Ok(Box::new(<KktFactor as LdlSolver>::analyse(n, rows, cols)?))
}

/// The factors of the solve running on this thread.
struct Table {
    /// This table's number, the first word of every key it hands out.
    id: u32,
    /// How an analysis makes its solver.
    analyse: Analyse,
    factors: Vec<Box<dyn LdlSolver>>,
    /// When the solve must stop (wall clock): a factorization asked after
    /// it fails fatally, so that IPOPT stops inside an iteration too.
    deadline: Option<std::time::Instant>,
    /// Whether a factorization was refused for the deadline.
    timed_out: bool,
}

thread_local! {
    static CURRENT: RefCell<Option<Table>> = const { RefCell::new(None) };
}

/// Numbers the tables, so that a key can only find its own solve's factor.
static NEXT_TABLE: AtomicU32 = AtomicU32::new(1);

/// While alive, the factors of the solve running on this thread; dropped
/// with the solve. Not `Send`: it belongs to the thread that runs IPOPT.
pub(in crate::ipopt) struct SolveFactors {
    previous: Option<Table>,
    _thread_bound: std::marker::PhantomData<*const ()>,
}

impl SolveFactors {
    /// Installs an empty factor table for the solve about to run on this
    /// thread, which must stop at `deadline`.
    pub(in crate::ipopt) fn enter(deadline: Option<std::time::Instant>) -> Self {
        let id = NEXT_TABLE.fetch_add(1, Ordering::Relaxed).max(1);
        let table = Table {
            id,
            analyse: multifrontal,
            factors: Vec::new(),
            deadline,
            timed_out: false,
        };
        let previous = CURRENT.with(|c| c.borrow_mut().replace(table));
        Self {
            previous,
            _thread_bound: std::marker::PhantomData,
        }
    }
}

impl SolveFactors {
    /// Whether a factorization was refused for the deadline.
    pub(in crate::ipopt) fn timed_out(&self) -> bool {
        CURRENT.with(|c| c.borrow().as_ref().is_some_and(|t| t.timed_out))
    }
}

/// Whether this solve is past its deadline (remembered in its table).
fn past_deadline() -> bool {
    CURRENT.with(|c| {
        let mut table = c.borrow_mut();
        let Some(t) = table.as_mut() else {
            return false;
        };
        if t.deadline.is_some_and(|d| std::time::Instant::now() >= d) {
            t.timed_out = true;
        }
        t.timed_out
    })
}

impl Drop for SolveFactors {
    fn drop(&mut self) {
        let previous = self.previous.take();
        CURRENT.with(|c| *c.borrow_mut() = previous);
    }
}

/// Runs `work` on this solve's factor under `key`, if it is one.
fn with_factor<R>(key: [Fint; 2], work: impl FnOnce(&mut dyn LdlSolver) -> R) -> Option<R> {
    CURRENT.with(|c| {
        let mut table = c.borrow_mut();
        let table = table.as_mut()?;
        if key[0] as u32 != table.id {
            return None;
        }
        let index = usize::try_from(key[1]).ok()?;
        table.factors.get_mut(index).map(|f| work(f.as_mut()))
    })
}

/// Analyses a structure (`n`, 1-based MA27 triplets) into a new factor of
/// this solve; its key. `None` without a solve on this thread or beyond
/// [`MAX_FACTORS`].
fn analyse(n: usize, rows: &[Fint], cols: &[Fint]) -> Option<Result<[Fint; 2], KktError>> {
    // MA27's 1-based indices to 0-based (an index below 1 becomes one past
    // the end, which the analysis reports as out of range).
    let zero_based = |v: &[Fint]| -> Vec<usize> {
        v.iter()
            .map(|&i| {
                usize::try_from(i)
                    .ok()
                    .and_then(|i| i.checked_sub(1))
                    .unwrap_or(n)
            })
            .collect()
    };
    let (rows, cols) = (zero_based(rows), zero_based(cols));
    CURRENT.with(|c| {
        let mut table = c.borrow_mut();
        let table = table.as_mut()?;
        if table.factors.len() >= MAX_FACTORS {
            return None;
        }
        Some((table.analyse)(n, &rows, &cols).and_then(|f| {
            table.factors.push(f);
            let index = Fint::try_from(table.factors.len() - 1)
                .map_err(|_| KktError::Analysis("too many factors for an MA27 key".to_owned()))?;
            Ok([table.id as Fint, index])
        }))
    })
}

/// The key stored in two words of an MA27 array.
fn key_at(words: &[Fint]) -> [Fint; 2] {
    [words[0], words[1]]
}

/// Loads the stub `libhsl.so` and registers our entry points with it, once
/// per process. Returns a description of the failure if it cannot.
pub fn ensure_loaded() -> Result<(), String> {
    static LOADED: OnceLock<Result<(), String>> = OnceLock::new();
    LOADED.get_or_init(load).clone()
}

type Register = unsafe extern "C" fn(
    unsafe extern "C" fn(*mut Fint, *mut f64),
    unsafe extern "C" fn(
        *mut Fint,
        *mut Fint,
        *const Fint,
        *const Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut f64,
        *mut Fint,
        *mut f64,
    ),
    unsafe extern "C" fn(
        *mut Fint,
        *mut Fint,
        *const Fint,
        *const Fint,
        *mut f64,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut f64,
        *mut Fint,
    ),
    unsafe extern "C" fn(
        *mut Fint,
        *mut f64,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut f64,
        *mut Fint,
        *mut f64,
        *mut Fint,
        *mut Fint,
        *mut Fint,
        *mut f64,
    ),
);

/// The stub, built by `build.rs` and carried inside the binary, so that a
/// copied or installed `volley` does not depend on the build tree.
static STUB: &[u8] = include_bytes!(env!("VOLLEY_HSL_STUB"));

/// The stub as an open file with no name in the temporary directory
/// (`O_TMPFILE`), or, where the file system has no unnamed files, a named
/// one removed at once.
fn stub_file() -> Result<(std::fs::File, String), String> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let dir = std::env::temp_dir();
    let unnamed = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .mode(0o700)
        .custom_flags(libc::O_TMPFILE)
        .open(&dir);
    let (mut file, shown) = match unnamed {
        Ok(f) => (f, format!("an unnamed file in {}", dir.display())),
        Err(_) => {
            let nanos = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.subsec_nanos());
            let path = dir.join(format!("volley-libhsl-{}-{nanos}.so", std::process::id()));
            let f = std::fs::OpenOptions::new()
                .read(true)
                .write(true)
                .create_new(true)
                .mode(0o700)
                .open(&path)
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
            let _ = std::fs::remove_file(&path);
            (f, path.display().to_string())
        }
    };
    file.write_all(STUB)
        .and_then(|()| file.flush())
        .map_err(|e| format!("cannot write {shown}: {e}"))?;
    Ok((file, shown))
}

fn load() -> Result<(), String> {
    use std::os::fd::AsRawFd as _;
    let (file, shown) = stub_file()?;
    let path = format!("/proc/self/fd/{}", file.as_raw_fd());
    // SAFETY: the stub has no initialisers; RTLD_GLOBAL makes its soname
    // visible to IPOPT's later dlopen("libhsl.so").
    let opened = unsafe {
        libloading::os::unix::Library::open(
            Some(&path),
            libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
        )
    };
    let lib = opened.map_err(|e| format!("cannot load {shown}: {e}"))?;
    // SAFETY: volley_hsl_register has the C signature `Register` (csrc/hsl_stub.c).
    let register: libloading::os::unix::Symbol<Register> =
        unsafe { lib.get(b"volley_hsl_register\0") }
            .map_err(|e| format!("the stub has no volley_hsl_register: {e}"))?;
    // SAFETY: the four functions match the stub's typedefs.
    unsafe { register(ma27id, ma27ad, ma27bd, ma27cd) };
    // The stub must stay loaded for the life of the process.
    std::mem::forget(lib);
    std::mem::forget(file);
    Ok(())
}

/// `MA27ID(ICNTL, CNTL)`: default controls (only read back by IPOPT).
unsafe extern "C" fn ma27id(icntl: *mut Fint, cntl: *mut f64) {
    // SAFETY: IPOPT passes ICNTL(30) and CNTL(5).
    let (icntl, cntl) = unsafe {
        (
            slice::from_raw_parts_mut(icntl, 30),
            slice::from_raw_parts_mut(cntl, 5),
        )
    };
    icntl.fill(0);
    cntl.copy_from_slice(&[0.1, 1.0, 0.0, 0.0, 0.0]);
}

/// `MA27AD`: analysis of the triplet structure `IRN, ICN` (NZ entries).
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn ma27ad(
    n: *mut Fint,
    nz: *mut Fint,
    irn: *const Fint,
    icn: *const Fint,
    _iw: *mut Fint,
    _liw: *mut Fint,
    ikeep: *mut Fint,
    _iw1: *mut Fint,
    nsteps: *mut Fint,
    iflag: *mut Fint,
    _icntl: *mut Fint,
    _cntl: *mut f64,
    info: *mut Fint,
    ops: *mut f64,
) {
    let result = std::panic::catch_unwind(|| {
        // SAFETY: scalars from IPOPT; IRN/ICN hold NZ entries, IKEEP 3N,
        // INFO 20.
        let (n, nz) = unsafe { (*n, *nz) };
        let (n, nz) = (
            usize::try_from(n).unwrap_or(0),
            usize::try_from(nz).unwrap_or(0),
        );
        let (rows, cols) = unsafe {
            (
                slice::from_raw_parts(irn, nz),
                slice::from_raw_parts(icn, nz),
            )
        };
        let key = if n >= 1 { analyse(n, rows, cols) } else { None };
        let info = unsafe { slice::from_raw_parts_mut(info, 20) };
        info.fill(0);
        match key {
            Some(Ok(key)) => {
                let ikeep = unsafe { slice::from_raw_parts_mut(ikeep, 3 * n) };
                ikeep[..2].copy_from_slice(&key);
                // NRLNEC / NIRNEC: IPOPT sizes A (≥ NZ values) and IW (≥ 2 words) from these.
                info[4] = Fint::try_from(nz).unwrap_or(Fint::MAX);
                info[5] = 8;
                unsafe {
                    *nsteps = 1;
                    *ops = 0.0;
                }
            }
            _ => info[0] = 1,
        }
        info[0]
    });
    let flag = result.unwrap_or(-1);
    // SAFETY: IFLAG and INFO(1) are IPOPT's.
    unsafe {
        *iflag = flag;
        *info = flag;
    }
}

/// `MA27BD`: numeric factorization of the NZ values in `A`.
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn ma27bd(
    _n: *mut Fint,
    nz: *mut Fint,
    _irn: *const Fint,
    _icn: *const Fint,
    a: *mut f64,
    _la: *mut Fint,
    iw: *mut Fint,
    liw: *mut Fint,
    ikeep: *mut Fint,
    _nsteps: *mut Fint,
    maxfrt: *mut Fint,
    _iw1: *mut Fint,
    _icntl: *mut Fint,
    cntl: *mut f64,
    info: *mut Fint,
) {
    let result = std::panic::catch_unwind(|| {
        // SAFETY: INFO 20, IKEEP ≥ 2 (3N, N ≥ 1), A ≥ NZ values, IW LIW ≥ 2 words.
        let info = unsafe { slice::from_raw_parts_mut(info, 20) };
        info.fill(0);
        let key = key_at(unsafe { slice::from_raw_parts(ikeep, 2) });
        let nz = usize::try_from(unsafe { *nz }).unwrap_or(0);
        let values = unsafe { slice::from_raw_parts(a, nz) };
        // CNTL(1) is the pivot threshold u: IPOPT's ma27_pivtol, which it
        // raises when a solve is inaccurate.
        // SAFETY: CNTL holds 5 values.
        let u = unsafe { *cntl };
        if past_deadline() {
            info[0] = -1;
            return;
        }
        let deadline = CURRENT.with(|c| c.borrow().as_ref().and_then(|t| t.deadline));
        let Some(res) = with_factor(key, |f| {
            f.set_deadline(deadline);
            f.factor(values, u)
        }) else {
            info[0] = -1;
            return;
        };
        match res {
            Ok(inertia) => {
                info[14] = Fint::try_from(inertia.negative).unwrap_or(Fint::MAX);
                if unsafe { *liw } >= 2 {
                    unsafe { slice::from_raw_parts_mut(iw, 2) }.copy_from_slice(&key);
                } else {
                    info[0] = -3;
                    info[1] = 8;
                }
            }
            // Rank deficient: IPOPT regularizes (δ_w, δ_c) and factors again.
            Err(KktError::Singular { .. } | KktError::FrontGrowth { .. }) => info[0] = 3,
            Err(KktError::Interrupted) => {
                // Remembered as the deadline's: IPOPT stops on the error.
                past_deadline();
                info[0] = -1;
            }
            Err(_) => info[0] = -1,
        }
        unsafe { *maxfrt = 1 };
    });
    if result.is_err() {
        // SAFETY: INFO(1) is IPOPT's.
        unsafe { *info = -1 };
    }
}

/// `MA27CD`: solve with the latest factor, `RHS` (N values) in place.
#[allow(clippy::too_many_arguments)]
unsafe extern "C" fn ma27cd(
    n: *mut Fint,
    _a: *mut f64,
    _la: *mut Fint,
    iw: *mut Fint,
    _liw: *mut Fint,
    _w: *mut f64,
    _maxfrt: *mut Fint,
    rhs: *mut f64,
    _iw1: *mut Fint,
    _nsteps: *mut Fint,
    _icntl: *mut Fint,
    _cntl: *mut f64,
) {
    let _ = std::panic::catch_unwind(|| {
        // SAFETY: IW holds the key written by ma27bd; RHS holds N values.
        let key = key_at(unsafe { slice::from_raw_parts(iw, 2) });
        let n = usize::try_from(unsafe { *n }).unwrap_or(0);
        let rhs = unsafe { slice::from_raw_parts_mut(rhs, n) };
        let solved = with_factor(key, |f| f.solve(rhs).is_ok()).unwrap_or(false);
        if !solved {
            // MA27CD cannot report failure: poison the step so IPOPT rejects it.
            rhs.fill(f64::NAN);
        }
    });
}
