//! The mass matrix and bias forces shared by the full and the reduced model, eq. (4.14)
//! (and (4.23), whose left-hand side is the same).
//!
//! Three point masses `j ∈ {b, f1, f2}` move on planned trajectories `(x_j(t), z_j(t))` in the
//! frame `T`, which is rotated by `φ` and lifted by `z` against the inertial frame (4.6), (4.9).
//! With `m̄a = Σ m_j a_j` (sums over the masses; `m̄zẍ = Σ m_j z_j ẍ_j`, etc.):
//!
//! ```text
//! M = [ m                     −(m̄x c_φ + m̄z s_φ) ]
//!     [ −(m̄x c_φ + m̄z s_φ)   m̄(x² + z²) + Θ      ]
//! h1 = m g + m̄z̈ c_φ − m̄ẍ s_φ − φ̇² (m̄z c_φ − m̄x s_φ) − 2 φ̇ (m̄ẋ c_φ + m̄ż s_φ)
//! h2 = m̄zẍ − m̄xz̈ + 2 φ̇ (m̄xẋ + m̄zż) − g (m̄x c_φ + m̄z s_φ)
//! ```
//!
//! Deviation from the printed (4.14)/(4.28)/(4.29): there the second row reads `+ m̄x z̈`;
//! the Lagrange equations (4.7) with (4.8), (4.9), (4.12) give `− m̄x z̈` (a vertical
//! acceleration of the masses acts like extra gravity, `ẍ = (g + z̈)/z · x + …`, as in the
//! variable-height LIPM). For constant heights the two agree, so the LIPM reduction (4.30) is
//! unaffected; with the planned vertical body motion of walking the difference is small
//! (`m̄x z̈` is the product of a lever of centimetres and `z̈` of a few m/s²).

use super::input::PlanarSample;

/// The coefficients of [`sin_cos`]'s polynomials in `y = x²`: `sin x = x + x y P(y)` with
/// `P = Σ_{k=0..6} (−1)^{k+1} y^k / (2k+3)!`, and `cos x = 1 + y Q(y)` with
/// `Q = Σ_{k=0..7} (−1)^{k+1} y^k / (2k+2)!` (shared with the spatial model's pairwise form).
pub(crate) const SIN_P: [f64; 7] =
    [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362_880.0, -1.0 / 39_916_800.0, 1.0 / 6_227_020_800.0, -1.0 / 1_307_674_368_000.0];
pub(crate) const COS_Q: [f64; 8] = [
    -0.5,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
];

/// `(sin x, cos x)` on the models' hot paths. For `|x| ≤ 0.5` rad (every inclination short
/// of a fall: [`FallCriteria`](super::integrate::FallCriteria) stops at 0.3 rad by default) by
/// the Taylor polynomials through `x¹⁵` resp. `x¹⁴` in Estrin's scheme (truncation below
/// 3·10⁻²⁰), otherwise `f64::sin_cos`. Why: `f64::sin_cos` is a libm call (`sincos`) in every
/// evaluation of the right-hand side; inlined multiply-adds are cheaper
/// (`benches/prediction.rs`). The deviation from `f64::sin_cos` is checked to be ≤ 1 ulp in
/// `blocks/tests/prediction_models.rs`.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    sin_cos_lanes::<super::lanes::Fast>(x)
}

/// [`sin_cos`] with the two polynomials `P` (sine) and `Q` (cosine) evaluated side by side in
/// the lanes of `V`: the same IEEE operations in the same order per lane as the scalar
/// Estrin scheme (`P` has one coefficient fewer; its lane computes `c + y·0 = c`, exact for
/// the finite `y = x² ≥ 0` of this branch), so bitwise the same values for every `V`
/// (`eom::tests`: against [`sin_cos_scalar`]).
#[inline(always)]
pub fn sin_cos_lanes<V: super::lanes::Lane2>(x: f64) -> (f64, f64) {
    if x.abs() <= 0.5 {
        let y = x * x;
        let y2 = y * y;
        let y4 = y2 * y2;
        let (vy, vy2, vy4) = (V::splat(y), V::splat(y2), V::splat(y4));
        let c = V::new;
        let (p, q) = (&SIN_P, &COS_Q);
        // Lanes [P, Q]: sin x = x + x y P(y), cos x = 1 + y Q(y) as in `sin_cos_scalar`.
        let pq = (c(p[0], q[0]) + vy * c(p[1], q[1]))
            + vy2 * (c(p[2], q[2]) + vy * c(p[3], q[3]))
            + vy4 * ((c(p[4], q[4]) + vy * c(p[5], q[5])) + vy2 * (c(p[6], q[6]) + vy * c(0.0, q[7])));
        // [x, 1] ⊙ [y, y] = [x y, y] (exactly), then [x, 1] + [x y P, y Q].
        let x1 = c(x, 1.0);
        let sc = x1 + (x1 * vy) * pq;
        (sc.lo(), sc.hi())
    } else {
        x.sin_cos()
    }
}

/// The scalar form of [`sin_cos`], the reference its lane form is tested against.
#[doc(hidden)]
pub fn sin_cos_scalar(x: f64) -> (f64, f64) {
    if x.abs() <= 0.5 {
        let y = x * x;
        let y2 = y * y;
        let y4 = y2 * y2;
        let (pc, qc) = (&SIN_P, &COS_Q);
        let p = (pc[0] + y * pc[1]) + y2 * (pc[2] + y * pc[3]) + y4 * ((pc[4] + y * pc[5]) + y2 * pc[6]);
        let q = (qc[0] + y * qc[1]) + y2 * (qc[2] + y * qc[3]) + y4 * ((qc[4] + y * qc[5]) + y2 * (qc[6] + y * qc[7]));
        (x + x * y * p, 1.0 + y * q)
    } else {
        x.sin_cos()
    }
}

/// `sat_[lo, hi](u)` of (4.16)/(4.20) by [`Saturation`](super::params::Saturation) on the
/// models' hot paths: the hard saturation `min(max(u, lo), hi)` by two comparisons (one
/// `maxsd` and one `minsd`) instead of `f64::max`/`f64::min`, whose NaN handling compiles to
/// seven instructions each; the same value for non-NaN limits, a NaN `u` gives `lo` as with
/// `f64::max` (with a NaN limit the result is that NaN instead of the other operand, and of
/// `u = ±0 = lo` the limit is taken). The smooth (4.45): [`Saturation::apply`](super::params::Saturation::apply).
#[inline(always)]
pub fn saturate(sat: super::params::Saturation, u: f64, lo: f64, hi: f64) -> f64 {
    match sat {
        super::params::Saturation::Hard => {
            let a = if u > lo { u } else { lo };
            if a < hi { a } else { hi }
        }
        smooth => smooth.apply(u, lo, hi),
    }
}

/// Sums `m̄a` over the three masses for one input sample.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct MassSums {
    pub m: f64,
    pub mx: f64,
    pub mz: f64,
    pub mxd: f64,
    pub mzd: f64,
    pub mxdd: f64,
    pub mzdd: f64,
    /// `Σ m_j (x_j² + z_j²)`.
    pub mr2: f64,
    /// `Σ m_j x_j ẋ_j + Σ m_j z_j ż_j`.
    pub mrrd: f64,
    /// `Σ m_j z_j ẍ_j − Σ m_j x_j z̈_j`.
    pub mzx_xz: f64,
}

impl MassSums {
    /// The sums for body mass `mb` at `s.body` and foot masses `mf` at `s.feet` (the two
    /// feet are summed before multiplying by their common mass: fewer multiplications per
    /// evaluation than mass by mass, the same sums up to rounding).
    #[inline]
    pub fn new(s: &PlanarSample, mb: f64, mf: f64) -> Self {
        Self::with_body(&Self::body(&s.body, mb), &s.feet, mf)
    }

    /// The terms of the body mass `mb` at `b` alone (`m_b`, `m_b x_b`, …,
    /// `m_b (z_b ẍ_b − x_b z̈_b)`): the part of the sums that a footstep modification does not
    /// change.
    #[inline]
    pub fn body(b: &super::input::PlanarKin, mb: f64) -> Self {
        let (b2, bd, bx) = quadratic_terms(b);
        MassSums {
            m: mb,
            mx: mb * b.x,
            mz: mb * b.z,
            mxd: mb * b.xd,
            mzd: mb * b.zd,
            mxdd: mb * b.xdd,
            mzdd: mb * b.zdd,
            mr2: mb * b2,
            mrrd: mb * bd,
            mzx_xz: mb * bx,
        }
    }

    /// The sums from the body's terms `b` ([`body`](Self::body)) and the feet: bitwise what
    /// [`new`](Self::new) gives (it is this function), so that a caller that moves only the
    /// feet (Problem A's footstep modification) computes the body's terms once.
    #[inline]
    pub fn with_body(b: &MassSums, feet: &[super::input::PlanarKin; 2], mf: f64) -> Self {
        let (f1, f2) = (&feet[0], &feet[1]);
        let (f12, f1d, f1x) = quadratic_terms(f1);
        let (f22, f2d, f2x) = quadratic_terms(f2);
        MassSums {
            m: b.m + 2.0 * mf,
            mx: b.mx + mf * (f1.x + f2.x),
            mz: b.mz + mf * (f1.z + f2.z),
            mxd: b.mxd + mf * (f1.xd + f2.xd),
            mzd: b.mzd + mf * (f1.zd + f2.zd),
            mxdd: b.mxdd + mf * (f1.xdd + f2.xdd),
            mzdd: b.mzdd + mf * (f1.zdd + f2.zdd),
            mr2: b.mr2 + mf * (f12 + f22),
            mrrd: b.mrrd + mf * (f1d + f2d),
            mzx_xz: b.mzx_xz + mf * (f1x + f2x),
        }
    }
}

/// `(x² + z², x ẋ + z ż, z ẍ − x z̈)` of one mass.
#[inline(always)]
fn quadratic_terms(k: &super::input::PlanarKin) -> (f64, f64, f64) {
    (k.x * k.x + k.z * k.z, k.x * k.xd + k.z * k.zd, k.z * k.xdd - k.x * k.zdd)
}

/// `M(q, t)` and `h(q, q̇, t)` of (4.15) at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Eom {
    pub m11: f64,
    pub m12: f64,
    pub m22: f64,
    pub h1: f64,
    pub h2: f64,
    /// `1 / det M`, computed with `M` (off the critical path of the accelerations).
    pub inv_det: f64,
}

impl Eom {
    /// Evaluates (4.14)'s left-hand side (module doc) for `φ`, `φ̇`.
    #[inline]
    pub fn new(ms: &MassSums, theta: f64, g: f64, phi: f64, phid: f64) -> Self {
        let (s, c) = phi.sin_cos();
        Self::with_sin_cos(ms, theta, g, s, c, phid)
    }

    /// [`new`](Self::new) with `s_φ`, `c_φ` given.
    #[inline]
    pub fn with_sin_cos(ms: &MassSums, theta: f64, g: f64, s: f64, c: f64, phid: f64) -> Self {
        let a = ms.mx * c + ms.mz * s;
        let m22 = ms.mr2 + theta;
        Eom {
            m11: ms.m,
            m12: -a,
            m22,
            inv_det: 1.0 / (ms.m * m22 - a * a),
            h1: ms.m * g + ms.mzdd * c - ms.mxdd * s - phid * phid * (ms.mz * c - ms.mx * s) - 2.0 * phid * (ms.mxd * c + ms.mzd * s),
            h2: ms.mzx_xz + 2.0 * phid * ms.mrrd - g * a,
        }
    }

    /// `q̈ = M⁻¹ (f − h)` for the generalised forces `f = [f_z, f_φ]` (the adjugate times
    /// [`inv_det`](Self::inv_det): a multiplication instead of a division at the end of the
    /// dependency chain of every step; differs from dividing by `det` by at most an ulp).
    #[inline]
    pub fn accelerations(&self, fz: f64, fphi: f64) -> (f64, f64) {
        let (r1, r2) = (fz - self.h1, fphi - self.h2);
        ((self.m22 * r1 - self.m12 * r2) * self.inv_det, (self.m11 * r2 - self.m12 * r1) * self.inv_det)
    }
}

/// Kinetic (4.8) plus gravitational energy (second part of (4.12)) of the three masses and
/// `Θ` for state `(z, φ, ż, φ̇)`, J (the contact springs are added by the models).
pub fn mechanical_energy(s: &PlanarSample, mb: f64, mf: f64, theta: f64, g: f64, q: [f64; 4]) -> f64 {
    let [z, phi, zd, phid] = q;
    let (sn, c) = phi.sin_cos();
    let mut e = 0.5 * theta * phid * phid;
    for (k, m) in [(&s.body, mb), (&s.feet[0], mf), (&s.feet[1], mf)] {
        // (4.9) and its time derivative.
        let zi = z - k.x * sn + k.z * c;
        let vx = k.xd * c + k.zd * sn + phid * (-k.x * sn + k.z * c);
        let vz = zd - k.xd * sn + k.zd * c - phid * (k.x * c + k.z * sn);
        e += 0.5 * m * (vx * vx + vz * vz) + m * g * zi;
    }
    e
}

#[cfg(test)]
mod tests {
    use super::super::lanes::{Fast, Scalar2};
    use super::{sin_cos, sin_cos_lanes, sin_cos_scalar};

    /// The lane form of `sin_cos` (SSE2 on x86-64, and the portable lanes) equals the scalar
    /// Estrin scheme bitwise: on a dense grid across the polynomial's range and its edges
    /// (±0.5, where the library branch takes over), at ±0, subnormal and tiny arguments, and
    /// past the range (the library branch, the same call in both).
    #[test]
    fn lane_sin_cos_equals_the_scalar_scheme_bitwise() {
        let mut xs: Vec<f64> = (-60_000..=60_000).map(|i| i as f64 * 1e-5).collect();
        for x in [0.5, -0.5, 0.5f64.next_up(), (-0.5f64).next_down(), 0.0, -0.0, 5e-324, -5e-324, 1e-300, 1e-8, 3.0, -40.0] {
            xs.push(x);
        }
        for &x in &xs {
            let want = sin_cos_scalar(x);
            for (what, got) in
                [("sin_cos", sin_cos(x)), ("Fast lanes", sin_cos_lanes::<Fast>(x)), ("portable lanes", sin_cos_lanes::<Scalar2>(x))]
            {
                assert_eq!(
                    (got.0.to_bits(), got.1.to_bits()),
                    (want.0.to_bits(), want.1.to_bits()),
                    "{what} at x = {x:e}: {got:?}, scalar {want:?}"
                );
            }
        }
        for x in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (s, c) = sin_cos(x);
            assert!(s.is_nan() && c.is_nan(), "sin_cos({x}) = ({s}, {c}): NaN expected");
        }
    }
}
