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
    /// The sums for body mass `mb` at `s.body` and foot masses `mf` at `s.feet`.
    #[inline]
    pub fn new(s: &PlanarSample, mb: f64, mf: f64) -> Self {
        let mut o = MassSums::default();
        for (k, m) in [(&s.body, mb), (&s.feet[0], mf), (&s.feet[1], mf)] {
            o.m += m;
            o.mx += m * k.x;
            o.mz += m * k.z;
            o.mxd += m * k.xd;
            o.mzd += m * k.zd;
            o.mxdd += m * k.xdd;
            o.mzdd += m * k.zdd;
            o.mr2 += m * (k.x * k.x + k.z * k.z);
            o.mrrd += m * (k.x * k.xd + k.z * k.zd);
            o.mzx_xz += m * (k.z * k.xdd - k.x * k.zdd);
        }
        o
    }
}

/// `M(q, t)` and `h(q, q̇, t)` of (4.15) at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Eom {
    pub m11: f64,
    pub m12: f64,
    pub m22: f64,
    pub h1: f64,
    pub h2: f64,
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
        Eom {
            m11: ms.m,
            m12: -a,
            m22: ms.mr2 + theta,
            h1: ms.m * g + ms.mzdd * c - ms.mxdd * s - phid * phid * (ms.mz * c - ms.mx * s) - 2.0 * phid * (ms.mxd * c + ms.mzd * s),
            h2: ms.mzx_xz + 2.0 * phid * ms.mrrd - g * a,
        }
    }

    /// `q̈ = M⁻¹ (f − h)` for the generalised forces `f = [f_z, f_φ]`.
    #[inline]
    pub fn accelerations(&self, fz: f64, fphi: f64) -> (f64, f64) {
        let (r1, r2) = (fz - self.h1, fphi - self.h2);
        let det = self.m11 * self.m22 - self.m12 * self.m12;
        ((self.m22 * r1 - self.m12 * r2) / det, (self.m11 * r2 - self.m12 * r1) / det)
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
