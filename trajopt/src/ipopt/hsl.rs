//! Our KKT solver behind IPOPT's MA27 interface.
//!
//! Debian's IPOPT 3.11 ships with MUMPS only, but it can load HSL's MA27
//! at run time: for `linear_solver=ma27` it `dlopen`s `libhsl.so` and
//! calls `ma27id_`, `ma27ad_` (analysis), `ma27bd_` (factorization,
//! reporting the number of negative eigenvalues in `INFO(15)`) and
//! `ma27cd_` (solve). `build.rs` compiles `csrc/hsl_stub.c` into a
//! `libhsl.so` whose entry points forward to the functions here, which run
//! [`crate::kkt::KktFactor`]. The binary carries the stub;
//! [`ensure_loaded`] writes it to the temporary directory, opens it and
//! removes the file, before IPOPT is asked for MA27. Its `DT_SONAME` is
//! `libhsl.so`, so IPOPT's own `dlopen("libhsl.so")` gets the loaded copy.
//!
//! State between the calls: the analysis stores a key in `IKEEP(1..2)`
//! (which IPOPT keeps and passes to every factorization), the
//! factorization copies it into `IW(1..2)` (which IPOPT passes to every
//! solve). Factors live in a small process-wide table keyed that way; the
//! oldest entries are dropped beyond [`CAPACITY`], so memory stays bounded
//! over many solves (each IPOPT solve runs one analysis).
//!
//! Errors map onto MA27's flags as IPOPT reads them: an index out of range
//! in the analysis is `IFLAG = 1` (IPOPT stops), a singular matrix in the
//! factorization is `IFLAG = 3` (IPOPT regularizes and factors again), an
//! unknown key is `IFLAG = −1` (IPOPT reports a fatal error).

use std::collections::VecDeque;
use std::slice;
use std::sync::{Mutex, OnceLock};

use crate::kkt::{KktError, KktFactor};

/// Factors kept at once; older ones are dropped, as MA27 has no call that
/// ends a solve. [`crate::ipopt::solve`] runs one IPOPT solve at a time
/// (its process-wide lock), and a solve analyses its structure once, so
/// one entry is live; the others are margin. A factor of paper-two-by-two
/// holds a few MB (its `L` and contribution blocks are under 0.5 M values
/// each).
pub const CAPACITY: usize = 4;

type Fint = i32;

struct Table {
    next_key: u64,
    entries: VecDeque<(u64, KktFactor)>,
}

static TABLE: Mutex<Table> = Mutex::new(Table {
    next_key: 1,
    entries: VecDeque::new(),
});

fn table() -> std::sync::MutexGuard<'static, Table> {
    TABLE.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs `work` on the factor stored under `key`, if it is still in the
/// table (under the table's lock: solves are serialised anyway).
fn with_factor<R>(key: u64, work: impl FnOnce(&mut KktFactor) -> R) -> Option<R> {
    table()
        .entries
        .iter_mut()
        .find(|(k, _)| *k == key)
        .map(|(_, f)| work(f))
}

fn split(key: u64) -> [Fint; 2] {
    [
        (key & 0xffff_ffff) as u32 as Fint,
        (key >> 32) as u32 as Fint,
    ]
}

fn join(words: &[Fint]) -> u64 {
    u64::from(words[0] as u32) | (u64::from(words[1] as u32) << 32)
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

fn load() -> Result<(), String> {
    // A private copy in the temporary directory, removed once mapped.
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let path =
        std::env::temp_dir().join(format!("volley-libhsl-{}-{nanos}.so", std::process::id()));
    std::fs::write(&path, STUB).map_err(|e| format!("cannot write {}: {e}", path.display()))?;
    // SAFETY: the stub has no initialisers; RTLD_GLOBAL makes its soname
    // visible to IPOPT's later dlopen("libhsl.so").
    let opened = unsafe {
        libloading::os::unix::Library::open(
            Some(&path),
            libloading::os::unix::RTLD_NOW | libloading::os::unix::RTLD_GLOBAL,
        )
    };
    let _ = std::fs::remove_file(&path);
    let lib = opened.map_err(|e| format!("cannot load {}: {e}", path.display()))?;
    // SAFETY: volley_hsl_register has the C signature `Register` (csrc/hsl_stub.c).
    let register: libloading::os::unix::Symbol<Register> =
        unsafe { lib.get(b"volley_hsl_register\0") }
            .map_err(|e| format!("the stub has no volley_hsl_register: {e}"))?;
    // SAFETY: the four functions match the stub's typedefs.
    unsafe { register(ma27id, ma27ad, ma27bd, ma27cd) };
    // The stub must stay loaded for the life of the process.
    std::mem::forget(lib);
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
        let factor = KktFactor::analyze(n, rows, cols);
        let info = unsafe { slice::from_raw_parts_mut(info, 20) };
        info.fill(0);
        match factor {
            Ok(f) if n >= 1 => {
                let mut t = table();
                let key = t.next_key;
                t.next_key += 1;
                if t.entries.len() >= CAPACITY {
                    t.entries.pop_front();
                }
                t.entries.push_back((key, f));
                let ikeep = unsafe { slice::from_raw_parts_mut(ikeep, 3 * n) };
                ikeep[..2].copy_from_slice(&split(key));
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
        let key = join(unsafe { slice::from_raw_parts(ikeep, 2) });
        let nz = usize::try_from(unsafe { *nz }).unwrap_or(0);
        let values = unsafe { slice::from_raw_parts(a, nz) };
        // CNTL(1) is the pivot threshold u: IPOPT's ma27_pivtol, which it
        // raises when a solve is inaccurate.
        // SAFETY: CNTL holds 5 values.
        let u = unsafe { *cntl };
        let Some(res) = with_factor(key, |f| f.factorize(values, u)) else {
            info[0] = -1;
            return;
        };
        match res {
            Ok(negative) => {
                info[14] = Fint::try_from(negative).unwrap_or(Fint::MAX);
                if unsafe { *liw } >= 2 {
                    unsafe { slice::from_raw_parts_mut(iw, 2) }.copy_from_slice(&split(key));
                } else {
                    info[0] = -3;
                    info[1] = 8;
                }
            }
            Err(KktError::Singular { .. }) => info[0] = 3,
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
        let key = join(unsafe { slice::from_raw_parts(iw, 2) });
        let n = usize::try_from(unsafe { *n }).unwrap_or(0);
        let rhs = unsafe { slice::from_raw_parts_mut(rhs, n) };
        let solved = with_factor(key, |f| f.solve(rhs)).unwrap_or(false);
        if !solved {
            // MA27CD cannot report failure: poison the step so IPOPT rejects it.
            rhs.fill(f64::NAN);
        }
    });
}
