/* The `libhsl.so` that IPOPT's linear-solver loader opens for
 * `linear_solver=ma27`. It holds no solver: each MA27 entry point forwards
 * to the Rust implementation in trajopt/src/ipopt/ffi/hsl.rs, which serves
 * it with Volley's own multifrontal LDL^T (trajopt/src/kkt/: threshold
 * pivoting with delayed pivots, fronts bounded by kkt::FRONT_GROWTH) and
 * registers itself through volley_hsl_register() after loading this
 * library. */
typedef int fint;
typedef void (*ma27id_fn)(fint *, double *);
typedef void (*ma27ad_fn)(fint *, fint *, const fint *, const fint *, fint *, fint *, fint *,
                          fint *, fint *, fint *, fint *, double *, fint *, double *);
typedef void (*ma27bd_fn)(fint *, fint *, const fint *, const fint *, double *, fint *, fint *,
                          fint *, fint *, fint *, fint *, fint *, fint *, double *, fint *);
typedef void (*ma27cd_fn)(fint *, double *, fint *, fint *, fint *, double *, fint *, double *,
                          fint *, fint *, fint *, double *);

static ma27id_fn id_impl;
static ma27ad_fn ad_impl;
static ma27bd_fn bd_impl;
static ma27cd_fn cd_impl;

void volley_hsl_register(ma27id_fn id, ma27ad_fn ad, ma27bd_fn bd, ma27cd_fn cd) {
    id_impl = id;
    ad_impl = ad;
    bd_impl = bd;
    cd_impl = cd;
}

void ma27id_(fint *icntl, double *cntl) { id_impl(icntl, cntl); }

void ma27ad_(fint *n, fint *nz, const fint *irn, const fint *icn, fint *iw, fint *liw,
             fint *ikeep, fint *iw1, fint *nsteps, fint *iflag, fint *icntl, double *cntl,
             fint *info, double *ops) {
    ad_impl(n, nz, irn, icn, iw, liw, ikeep, iw1, nsteps, iflag, icntl, cntl, info, ops);
}

void ma27bd_(fint *n, fint *nz, const fint *irn, const fint *icn, double *a, fint *la, fint *iw,
             fint *liw, fint *ikeep, fint *nsteps, fint *maxfrt, fint *iw1, fint *icntl,
             double *cntl, fint *info) {
    bd_impl(n, nz, irn, icn, a, la, iw, liw, ikeep, nsteps, maxfrt, iw1, icntl, cntl, info);
}

void ma27cd_(fint *n, double *a, fint *la, fint *iw, fint *liw, double *w, fint *maxfrt,
             double *rhs, fint *iw1, fint *nsteps, fint *icntl, double *cntl) {
    cd_impl(n, a, la, iw, liw, w, maxfrt, rhs, iw1, nsteps, icntl, cntl);
}
