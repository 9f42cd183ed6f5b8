//! Two `f64` lanes with lane-wise IEEE arithmetic, for the paired `(cos, sin)`
//! and `(δ₂, δ₃)` sums of the simulator's RK4 step: the same operations as
//! on two scalars (bit for bit), in a form the compiler maps to SSE2's packed
//! instructions instead of scalar ones and shuffles.

use std::ops::{Add, Mul, Sub};

/// Two lanes `[lo, hi]`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(16))]
pub(crate) struct F2(pub(crate) [f64; 2]);

impl F2 {
    /// `[lo, hi]`.
    #[inline(always)]
    pub(crate) const fn new(lo: f64, hi: f64) -> Self {
        Self([lo, hi])
    }

    /// `[v, v]`.
    #[inline(always)]
    pub(crate) const fn splat(v: f64) -> Self {
        Self([v, v])
    }

    /// The low lane.
    #[inline(always)]
    pub(crate) const fn lo(self) -> f64 {
        self.0[0]
    }

    /// The high lane.
    #[inline(always)]
    pub(crate) const fn hi(self) -> f64 {
        self.0[1]
    }
}

impl Add for F2 {
    type Output = F2;
    #[inline(always)]
    fn add(self, o: F2) -> F2 {
        F2([self.0[0] + o.0[0], self.0[1] + o.0[1]])
    }
}

impl Sub for F2 {
    type Output = F2;
    #[inline(always)]
    fn sub(self, o: F2) -> F2 {
        F2([self.0[0] - o.0[0], self.0[1] - o.0[1]])
    }
}

impl Mul for F2 {
    type Output = F2;
    #[inline(always)]
    fn mul(self, o: F2) -> F2 {
        F2([self.0[0] * o.0[0], self.0[1] * o.0[1]])
    }
}
