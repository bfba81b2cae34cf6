//! Two `f64` lanes for the spatial model's hot path ([`super::spatial`]): pairs such as
//! `[sin φx, sin φy]`, `[M00, M11]` or the two feet's contact distances are computed with one
//! packed operation. Two implementations of the same IEEE operations lane by lane (no fused
//! multiply-add, no reordering), so bitwise the same results: [`Sse2`] with the SSE2
//! intrinsics of the x86-64 baseline (compiled into the AVX/AVX-512 copies of the Euler loop
//! they become the VEX/EVEX forms), and the portable [`Scalar2`] (other targets, and the
//! reference the SIMD path is tested against, `blocks/tests/prediction_spatial.rs`).
use std::ops::{Add, Mul, Neg, Sub};

/// A pair of `f64` lanes `[lo, hi]`; every method is the per-lane IEEE operation.
pub trait Lane2: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + Neg<Output = Self> {
    fn new(a: f64, b: f64) -> Self;
    fn splat(a: f64) -> Self;
    fn load(p: &[f64; 2]) -> Self;
    fn lo(self) -> f64;
    fn hi(self) -> f64;
    /// `[hi, lo]`.
    fn swap(self) -> Self;
    fn dup_lo(self) -> Self;
    fn dup_hi(self) -> Self;
    /// `[self.lo, o.lo]`.
    fn unpack_lo(self, o: Self) -> Self;
    /// `[self.hi, o.hi]`.
    fn unpack_hi(self, o: Self) -> Self;
    /// `lo + hi`.
    #[inline(always)]
    fn hsum(self) -> f64 {
        self.lo() + self.hi()
    }
    /// Per lane `if x < lo { lo } else if x > hi { hi } else { x }`.
    fn clamp_lh(self, lo: Self, hi: Self) -> Self;
    /// Per lane `if neg < 0 { f64::max(self, 0) } else { 0 }` (`max` NaN → 0).
    fn pos_where_neg(self, neg: Self) -> Self;
    /// `|x|` per lane.
    fn abs(self) -> Self;
    /// Both lanes `|x| <= 0.5`.
    fn both_le_half(self) -> bool;
}

/// Portable lanes: two `f64`.
#[derive(Clone, Copy, Debug)]
pub struct Scalar2(pub f64, pub f64);

impl Add for Scalar2 {
    type Output = Self;
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        Scalar2(self.0 + o.0, self.1 + o.1)
    }
}
impl Sub for Scalar2 {
    type Output = Self;
    #[inline(always)]
    fn sub(self, o: Self) -> Self {
        Scalar2(self.0 - o.0, self.1 - o.1)
    }
}
impl Mul for Scalar2 {
    type Output = Self;
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        Scalar2(self.0 * o.0, self.1 * o.1)
    }
}
impl Neg for Scalar2 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        Scalar2(-self.0, -self.1)
    }
}

#[inline(always)]
fn clamp1(x: f64, lo: f64, hi: f64) -> f64 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}
#[inline(always)]
fn pos1(x: f64, n: f64) -> f64 {
    if n < 0.0 { if x > 0.0 { x } else { 0.0 } } else { 0.0 }
}

impl Lane2 for Scalar2 {
    #[inline(always)]
    fn new(a: f64, b: f64) -> Self {
        Scalar2(a, b)
    }
    #[inline(always)]
    fn splat(a: f64) -> Self {
        Scalar2(a, a)
    }
    #[inline(always)]
    fn load(p: &[f64; 2]) -> Self {
        Scalar2(p[0], p[1])
    }
    #[inline(always)]
    fn lo(self) -> f64 {
        self.0
    }
    #[inline(always)]
    fn hi(self) -> f64 {
        self.1
    }
    #[inline(always)]
    fn swap(self) -> Self {
        Scalar2(self.1, self.0)
    }
    #[inline(always)]
    fn dup_lo(self) -> Self {
        Scalar2(self.0, self.0)
    }
    #[inline(always)]
    fn dup_hi(self) -> Self {
        Scalar2(self.1, self.1)
    }
    #[inline(always)]
    fn unpack_lo(self, o: Self) -> Self {
        Scalar2(self.0, o.0)
    }
    #[inline(always)]
    fn unpack_hi(self, o: Self) -> Self {
        Scalar2(self.1, o.1)
    }
    #[inline(always)]
    fn clamp_lh(self, lo: Self, hi: Self) -> Self {
        Scalar2(clamp1(self.0, lo.0, hi.0), clamp1(self.1, lo.1, hi.1))
    }
    #[inline(always)]
    fn pos_where_neg(self, n: Self) -> Self {
        Scalar2(pos1(self.0, n.0), pos1(self.1, n.1))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        Scalar2(self.0.abs(), self.1.abs())
    }
    #[inline(always)]
    fn both_le_half(self) -> bool {
        self.0.abs() <= 0.5 && self.1.abs() <= 0.5
    }
}

#[cfg(target_arch = "x86_64")]
pub use sse::Sse2;

#[cfg(target_arch = "x86_64")]
mod sse {
    use super::Lane2;
    use std::arch::x86_64::*;
    use std::ops::{Add, Mul, Neg, Sub};

    /// Lanes in an SSE2 register.
    #[derive(Clone, Copy, Debug)]
    pub struct Sse2(__m128d);

    // SAFETY (all): SSE2 is part of the x86-64 baseline.
    impl Add for Sse2 {
        type Output = Self;
        #[inline(always)]
        fn add(self, o: Self) -> Self {
            unsafe { Sse2(_mm_add_pd(self.0, o.0)) }
        }
    }
    impl Sub for Sse2 {
        type Output = Self;
        #[inline(always)]
        fn sub(self, o: Self) -> Self {
            unsafe { Sse2(_mm_sub_pd(self.0, o.0)) }
        }
    }
    impl Mul for Sse2 {
        type Output = Self;
        #[inline(always)]
        fn mul(self, o: Self) -> Self {
            unsafe { Sse2(_mm_mul_pd(self.0, o.0)) }
        }
    }
    impl Neg for Sse2 {
        type Output = Self;
        #[inline(always)]
        fn neg(self) -> Self {
            unsafe { Sse2(_mm_xor_pd(self.0, _mm_set1_pd(-0.0))) }
        }
    }

    impl Lane2 for Sse2 {
        #[inline(always)]
        fn new(a: f64, b: f64) -> Self {
            unsafe { Sse2(_mm_set_pd(b, a)) }
        }
        #[inline(always)]
        fn splat(a: f64) -> Self {
            unsafe { Sse2(_mm_set1_pd(a)) }
        }
        #[inline(always)]
        fn load(p: &[f64; 2]) -> Self {
            unsafe { Sse2(_mm_loadu_pd(p.as_ptr())) }
        }
        #[inline(always)]
        fn lo(self) -> f64 {
            unsafe { _mm_cvtsd_f64(self.0) }
        }
        #[inline(always)]
        fn hi(self) -> f64 {
            unsafe { _mm_cvtsd_f64(_mm_unpackhi_pd(self.0, self.0)) }
        }
        #[inline(always)]
        fn swap(self) -> Self {
            unsafe { Sse2(_mm_shuffle_pd::<1>(self.0, self.0)) }
        }
        #[inline(always)]
        fn dup_lo(self) -> Self {
            unsafe { Sse2(_mm_unpacklo_pd(self.0, self.0)) }
        }
        #[inline(always)]
        fn dup_hi(self) -> Self {
            unsafe { Sse2(_mm_unpackhi_pd(self.0, self.0)) }
        }
        #[inline(always)]
        fn unpack_lo(self, o: Self) -> Self {
            unsafe { Sse2(_mm_unpacklo_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn unpack_hi(self, o: Self) -> Self {
            unsafe { Sse2(_mm_unpackhi_pd(self.0, o.0)) }
        }
        #[inline(always)]
        fn clamp_lh(self, lo: Self, hi: Self) -> Self {
            unsafe {
                // t = x > hi ? hi : x; then x < lo ? lo : t (NaN x stays x).
                let gt = _mm_cmpgt_pd(self.0, hi.0);
                let t = _mm_or_pd(_mm_and_pd(gt, hi.0), _mm_andnot_pd(gt, self.0));
                let lt = _mm_cmplt_pd(self.0, lo.0);
                Sse2(_mm_or_pd(_mm_and_pd(lt, lo.0), _mm_andnot_pd(lt, t)))
            }
        }
        #[inline(always)]
        fn pos_where_neg(self, n: Self) -> Self {
            unsafe {
                let z = _mm_setzero_pd();
                // x > 0 ? x : 0 (NaN → 0), masked by n < 0.
                let pos = _mm_and_pd(_mm_cmpgt_pd(self.0, z), self.0);
                Sse2(_mm_and_pd(_mm_cmplt_pd(n.0, z), pos))
            }
        }
        #[inline(always)]
        fn abs(self) -> Self {
            unsafe { Sse2(_mm_andnot_pd(_mm_set1_pd(-0.0), self.0)) }
        }
        #[inline(always)]
        fn both_le_half(self) -> bool {
            unsafe { _mm_movemask_pd(_mm_cmple_pd(self.abs().0, _mm_set1_pd(0.5))) == 3 }
        }
    }
}

/// The lanes of the hot path on this target.
/// Whether the processor has the AVX-512 subsets (F, VL, DQ) the AVX-512 builds of the
/// prediction loops ([`predict`](super::integrate::predict),
/// [`integrate_euler`](super::spatial::integrate_euler)) are compiled for.
#[cfg(target_arch = "x86_64")]
#[inline]
pub fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

#[cfg(target_arch = "x86_64")]
pub type Fast = Sse2;
/// The lanes of the hot path on this target.
#[cfg(not(target_arch = "x86_64"))]
pub type Fast = Scalar2;
