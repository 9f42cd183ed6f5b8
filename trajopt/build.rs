//! Builds `libhsl.so`, the stub that IPOPT's linear-solver loader opens for
//! `linear_solver=ma27`; its entry points forward to `src/ipopt/ffi/hsl.rs`
//! (Volley's KKT solver, `src/kkt/`).

use std::path::PathBuf;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=csrc/hsl_stub.c");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("cargo sets OUT_DIR"));
    let lib = out.join("libhsl.so");
    let compiler = cc::Build::new().get_compiler();
    let status = Command::new(compiler.path())
        .args(["-O2", "-fPIC", "-shared", "-Wl,-soname,libhsl.so", "-o"])
        .arg(&lib)
        .arg("csrc/hsl_stub.c")
        .status()
        .expect("run the C compiler for csrc/hsl_stub.c");
    assert!(status.success(), "building libhsl.so failed");
    println!("cargo:rustc-env=VOLLEY_HSL_STUB={}", lib.display());
}
