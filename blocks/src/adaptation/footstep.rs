//! Problem A, decoupled (thesis 6.3.1, 6.4.1): the next footstep position `ΔL` of one plane by
//! direct shooting on the reduced prediction model, Newton with central differences and the
//! backtracking line search (Algorithm 2), initial guess from the LIPM heuristic.
//!
//! Procedure of one solve ([`PlanarFootstep::setup`] then [`PlanarFootstep::solve`]):
//!
//! 1. **Initial integration** ("Algorithm Initialization"): the reduced model (4.24) is
//!    initialised at the current time `t0` with the estimated `φ`, `φ̇` (Algorithm 1 for `z`)
//!    and integrated with the *ideal* plan to the end of the current step `t1` (the planned
//!    touch-down of the current swing foot); `z_r(t1)` is the initial value (6.3) of the
//!    optimisation, `t_a = t1`, `t_e = t2` (the end of the next step).
//! 2. **Direct shooting** (6.10): for a candidate `p = ΔL`, the planned motion on `[t1, t2]`
//!    with the landed foot moved by `p` in the plane's horizontal direction (the swing
//!    set point of (4.36): the foot lands at `L_id + ΔL` and stays there) is integrated from
//!    `z_r(t1)`; `J_A(p)` (6.1) is `½ z(t_e)ᵀ S_z z(t_e) + ½ S_p p² + ∫ ½ zᵀ Q z dt` on the
//!    integration grid (rectangle rule), `z_r = [z, φ − φ_d, ż, φ̇]` (the planned inclination
//!    is zero in every plan, so this is the thesis's `z_r`).
//!    The ideal trajectories are sampled once onto the integration grid (6.4.1: "evaluated at
//!    the time steps for the prediction horizon in advance and are stored into an array"),
//!    with the reduced model's state-independent terms of every grid point; an evaluation
//!    only rebuilds what the landed foot's position enters — its ρ-weighted reference point,
//!    the feasible moment range (the centre of pressure stays within the soles on the
//!    ground, `prediction::input`) and four mass sums — while it integrates, sums the cost and
//!    runs `predict`'s fall monitor in the same loop (bitwise `predict` on the modified
//!    input, [`PlanarFootstep::prediction`]; tested). Points whose costs do not depend on each
//!    other (the central differences of an iteration) are integrated in one pass, their
//!    Euler recursions interleaved ([`PlanarFootstep::costs`]): the recursion is a chain of
//!    dependent floating-point operations, so two or three of them share the processor's
//!    units. No allocation after the first solve with the longest horizon.
//! 3. **Newton + Algorithm 2** ([`super::newton::minimize`]), the result bounded to the box
//!    `P` (6.4): the section 6.6 polytopes are the obstacle issue's part; here `P` is a box
//!    relative to the ideal foothold.
//! 4. **Initial guess** (6.16)–(6.18): `p⁰ = k_step,a (Δx_c(t1) + Δẋ_c(t1)/ω)` with the CoG
//!    error of the three masses at `t1` from the predicted `φ(t1)`, `φ̇(t1)` and
//!    `ω = √(g / z_c(t1))`.
//!
//! Defaults: Table 6.1 (`S_z = 0`, `S_p = 1.3`, `Q = diag(0.001, 3, 0.001, 0.1)`,
//! `k_step,a = 0.5`, `δ = 0.01`, `α_init = 1`, `c = 0.01`, `ρ = 0.2`); integrator Euler 3 ms
//! (`euler-c`, thesis 4.3.5). Signs: the model convention of `prediction::input` — `φ > 0`
//! moves the body towards `+h`, so a push from behind (`φ > 0` sagittal) gives `ΔL_x > 0`.

use super::newton::{Iterates, NewtonParams, Objective, Solution, minimize_batched};
use crate::global::motion::Lookup;
use crate::prediction::eom::MassSums;
use crate::prediction::init::init_reduced;
use crate::prediction::input::{PlanarSample, Plane, PredictionInput, SoleSpan};
use crate::prediction::integrate::{FallCause, FallCriteria, Integrator, PredictionReport, Trajectory, predict};
use crate::prediction::lipm::{Lipm, LipmVariant};
use crate::prediction::reduced::ReducedRow;
use crate::prediction::{ModelParams, ReducedModel, Saturation};
use crate::signals::{MotionSample, PlannedMotion, WalkingPhase};
use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

/// Cost weights and solver settings of Problem A for one plane (module doc; Table 6.1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProblemAParams {
    /// Diagonal of the final-state weight `S_z` on `[z, φ, ż, φ̇]` (Table 6.1: 0).
    pub s_z: [f64; 4],
    /// Weight `S_p` of `½ S_p ΔL²`, 1/m² (Table 6.1: 1.3).
    pub s_p: f64,
    /// Diagonal of `Q` on `[z, φ, ż, φ̇]` (Table 6.1: diag(0.001, 3, 0.001, 0.1)).
    pub q: [f64; 4],
    /// Heuristic factor `k_step,a` of (6.16) (Table 6.1: 0.5).
    pub k_step_a: f64,
    /// Newton / line-search settings (Table 6.1).
    pub newton: NewtonParams,
    /// Euler step of the shooting integration, s (4.3.5: `euler-c`, 3 ms).
    pub integrator_dt_s: f64,
    /// Model parameters; `None`: `ModelParams::for_plane(plane)`.
    pub model_params: Option<ModelParams>,
    /// A prediction with `|φ|` beyond this counts as a predicted fall, rad (estimate, as the
    /// predictor's 0.3 rad).
    pub fall_inclination_rad: f64,
    /// The prediction model inside the shooting (ablation): the reduced model (4.24) or a
    /// classic pendulum ([`PredictorModel`]).
    pub model: PredictorModel,
}

/// The prediction model of Problem A (module doc, "Predictor").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum PredictorModel {
    /// The reduced planar model (4.24) (the thesis's choice).
    #[default]
    Reduced,
    /// The linear inverted pendulum with the ideal moment only (4.5).
    Lipm,
    /// The PD-controlled, saturated LIPM (4.35) (the local stabilisation's effect as CoG
    /// feedback).
    PdLipm,
}

impl Default for ProblemAParams {
    fn default() -> Self {
        ProblemAParams {
            s_z: [0.0; 4],
            s_p: 1.3,
            q: [0.001, 3.0, 0.001, 0.1],
            k_step_a: 0.5,
            newton: NewtonParams::default(),
            integrator_dt_s: 0.003,
            model_params: None,
            fall_inclination_rad: 0.3,
            model: PredictorModel::Reduced,
        }
    }
}

impl ProblemAParams {
    pub fn validate(&self) -> Result<(), String> {
        self.newton.validate()?;
        let sp = [self.s_p];
        for v in self.s_z.iter().chain(self.q.iter()).chain(sp.iter()) {
            if !(v.is_finite() && *v >= 0.0) {
                return Err(format!("problem A weights: expected finite values >= 0, found {v}"));
            }
        }
        if self.s_p <= 0.0 {
            return Err(format!("s_p: expected > 0 (it keeps the Hessian positive definite, 6.4.1), found {}", self.s_p));
        }
        if !(self.k_step_a.is_finite() && (0.0..=1.0).contains(&self.k_step_a)) {
            return Err(format!("k_step_a: expected a value in [0, 1], found {}", self.k_step_a));
        }
        if !(self.integrator_dt_s.is_finite() && self.integrator_dt_s > 1e-5 && self.integrator_dt_s <= 0.02) {
            return Err(format!("integrator_dt_s: expected (1e-5, 0.02] s, found {}", self.integrator_dt_s));
        }
        if !(self.fall_inclination_rad.is_finite() && self.fall_inclination_rad > 0.0) {
            return Err(format!("fall_inclination_rad: expected > 0, found {}", self.fall_inclination_rad));
        }
        Ok(())
    }
}

/// The current and the next step of a planned motion as Problem A sees them.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepWindows {
    /// Index of the step whose swing is modified.
    pub step_index: u64,
    /// Foot that swings in the current step (0 right, 1 left) and lands at `t1`.
    pub swing_foot: usize,
    /// Lift-off `t_ds` and touch-down `t1` of the current swing, s.
    pub lift_off_s: f64,
    pub t1_s: f64,
    /// End of the next step `t2`, s.
    pub t2_s: f64,
}

impl StepWindows {
    /// The SS phase of the current step that ends after `t0` and the end of the SS after it
    /// (or, when no further swing is planned — a stop — one step duration later, within the
    /// motion's horizon). `None` when the motion plans no swing after `t0`.
    pub fn find(motion: &PlannedMotion, t0: f64) -> Option<Self> {
        let ph = motion.phases();
        let i = ph.iter().position(|p| p.phase == WalkingPhase::SingleSupport && p.end_s > t0 && p.end_s > p.start_s)?;
        let cur = ph[i];
        let next = ph[i + 1..].iter().find(|p| p.phase == WalkingPhase::SingleSupport && p.end_s > p.start_s);
        let step_start = ph[..i].iter().rev().find(|p| p.step_index == cur.step_index).map(|p| p.start_s).unwrap_or(cur.start_s);
        let t2 = match next {
            Some(n) => n.end_s,
            None => {
                let d = (cur.end_s - step_start).max(cur.end_s - cur.start_s).max(0.2);
                (cur.end_s + d).min(motion.end_s().max(cur.end_s + 0.2))
            }
        };
        Some(StepWindows {
            step_index: cur.step_index,
            swing_foot: cur.swing_foot.index(),
            lift_off_s: cur.start_s,
            t1_s: cur.end_s,
            t2_s: t2,
        })
    }
}

/// Errors of setting up a solve (the block turns them into its `fault` output).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ProblemAError {
    #[error("problem A ({plane:?}): expected finite φ, φ̇, found φ = {phi}, φ̇ = {phid}")]
    NonFiniteState { plane: Plane, phi: f64, phid: f64 },
    #[error("problem A ({plane:?}): the motion does not cover [t0, t2] = [{t0_s}, {t2_s}] s (it ends at {end_s} s while moving)")]
    MotionTooShort { plane: Plane, t0_s: f64, t2_s: f64, end_s: f64 },
    #[error("problem A ({plane:?}): the initial integration from t0 = {t0_s} s to t1 = {t1_s} s did not stay finite")]
    InitialIntegration { plane: Plane, t0_s: f64, t1_s: f64 },
}

/// Per-sample data of the shooting horizon that an evaluation rewrites.
#[derive(Clone, Copy, Debug, Default)]
struct Base {
    /// Horizontal positions of both feet (ideal).
    x: [f64; 2],
    /// Planned vertical contact force (from the ideal moment range), N.
    fz: f64,
}

/// One grid point of the shooting horizon for the reduced model (module doc, step 2): the
/// row of the ideal sample (`ReducedModel::row`) and the terms from which [`Shot::row`] builds
/// the row of the sample with the landed foot moved by `p` — the operations of
/// [`PlanarFootstep::apply`] (`prediction::input`'s moment range) and of
/// `ReducedModel::update_row_feet_x` (the mass sums the feet's `x` enters, from the body's
/// terms), in the same order, with the products that do not involve the landed foot's `x`
/// computed once per setup: bitwise the row of the modified sample.
#[derive(Clone, Copy, Debug, Default)]
struct Shot {
    row: ReducedRow,
    /// Ideal horizontal positions of both feet, ρ, planned contacts, planned vertical force.
    x: [f64; 2],
    rho: [f64; 2],
    contact: [bool; 2],
    fz: f64,
    /// The body's `m x`, `m (x² + z²)`, `m (x ẋ + z ż)`, `m (z ẍ − x z̈)` (`MassSums::body`).
    b_mx: f64,
    b_mr2: f64,
    b_mrrd: f64,
    b_mzx_xz: f64,
    /// Landed foot: `z²`, `z ż`, `z ẍ`, `ẋ`, `z̈`.
    l_zz: f64,
    l_zzd: f64,
    l_zxdd: f64,
    l_xd: f64,
    l_zdd: f64,
    /// The other foot's `(x² + z², x ẋ + z ż, z ẍ − x z̈)`.
    o_q: [f64; 3],
}

impl Shot {
    fn new(model: &ReducedModel, s: &PlanarSample, fz: f64, landed: usize) -> Shot {
        let b = MassSums::body(&s.body, model.params().body_mass_kg());
        let (l, o) = (&s.feet[landed], &s.feet[1 - landed]);
        Shot {
            row: model.row(s),
            x: [s.feet[0].x, s.feet[1].x],
            rho: s.rho,
            contact: s.contact,
            fz,
            b_mx: b.mx,
            b_mr2: b.mr2,
            b_mrrd: b.mrrd,
            b_mzx_xz: b.mzx_xz,
            l_zz: l.z * l.z,
            l_zzd: l.z * l.zd,
            l_zxdd: l.z * l.xdd,
            l_xd: l.xd,
            l_zdd: l.zdd,
            o_q: [o.x * o.x + o.z * o.z, o.x * o.xd + o.z * o.zd, o.z * o.xdd - o.x * o.zdd],
        }
    }

    /// The row of the sample with the landed foot `LANDED` moved by `p` (struct doc; `sole`:
    /// the sole's extent relative to the foot, `mf`: foot mass, `inertia`: `Θ`). The foot is a constant so that
    /// the row is built in registers.
    #[inline(always)]
    fn row<const LANDED: usize>(&self, p: f64, sole: SoleSpan, mf: f64, inertia: f64) -> ReducedRow {
        let mut x = self.x;
        x[LANDED] += p;
        let cbar = self.rho[0] * x[0] + self.rho[1] * x[1];
        let (lo, up) = sole.cop_range(x, self.contact, cbar);
        let xl = x[LANDED];
        // `quadratic_terms` of the landed foot (the sums below add the two feet's terms; the
        // order of two summands does not change an IEEE sum).
        let (l2, ld, lx) = (xl * xl + self.l_zz, xl * self.l_xd + self.l_zzd, self.l_zxdd - xl * self.l_zdd);
        let mut r = self.row;
        r.feet[LANDED][0] = xl;
        r.mx = self.b_mx + mf * (x[0] + x[1]);
        r.m22 = (self.b_mr2 + mf * (l2 + self.o_q[0])) + inertia;
        r.mrrd = self.b_mrrd + mf * (ld + self.o_q[1]);
        r.mzx_xz = self.b_mzx_xz + mf * (lx + self.o_q[2]);
        r.t_min_nm = -(up - cbar) * self.fz;
        r.t_max_nm = -(lo - cbar) * self.fz;
        r
    }
}

/// `½ xᵀ diag(w) x` (the integrand and final term of (6.1)).
#[inline(always)]
fn quad(x: &Vector4<f64>, w: &[f64; 4]) -> f64 {
    0.5 * (0..4).map(|i| w[i] * x[i] * x[i]).sum::<f64>()
}

/// Most points [`PlanarFootstep::costs`] integrates in one pass of interleaved scalar lanes.
const LANES: usize = 3;

/// Points of one vector pass ([`PlanarFootstep::shoot_wide`]): four `f64` lanes, one AVX
/// register per state component.
pub const WIDE: usize = 4;

/// Four-lane `f64` operations for [`PlanarFootstep::shoot_wide`] (AVX): the IEEE operations
/// of the scalar code lane by lane; `min`/`max` with the NaN rule of `f64::min`/`f64::max`
/// (the other operand when one is NaN), comparisons ordered (false on NaN, as Rust's).
#[cfg(target_arch = "x86_64")]
mod lanes4 {
    use super::WIDE;
    use crate::prediction::eom::sin_cos;
    use std::arch::x86_64::*;

    pub type V = __m256d;

    #[inline]
    #[target_feature(enable = "avx")]
    pub fn b(x: f64) -> V {
        _mm256_set1_pd(x)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn add(a: V, b: V) -> V {
        _mm256_add_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn sub(a: V, b: V) -> V {
        _mm256_sub_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn mul(a: V, b: V) -> V {
        _mm256_mul_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn div(a: V, b: V) -> V {
        _mm256_div_pd(a, b)
    }
    /// `-x` (the sign bit flipped, as `f64::neg`).
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn neg(x: V) -> V {
        _mm256_xor_pd(x, _mm256_set1_pd(-0.0))
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn abs(x: V) -> V {
        _mm256_andnot_pd(_mm256_set1_pd(-0.0), x)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn lt(a: V, b: V) -> V {
        _mm256_cmp_pd::<_CMP_LT_OQ>(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn gt(a: V, b: V) -> V {
        _mm256_cmp_pd::<_CMP_GT_OQ>(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn is_nan(a: V) -> V {
        _mm256_cmp_pd::<_CMP_UNORD_Q>(a, a)
    }
    /// `x.is_finite()`: `|x| < ∞` (false for NaN).
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn is_finite(x: V) -> V {
        lt(abs(x), b(f64::INFINITY))
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn and(a: V, b: V) -> V {
        _mm256_and_pd(a, b)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn or(a: V, b: V) -> V {
        _mm256_or_pd(a, b)
    }
    /// `!a & b`.
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn andnot(a: V, b: V) -> V {
        _mm256_andnot_pd(a, b)
    }
    /// `m ? a : b` per lane.
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn sel(m: V, a: V, b: V) -> V {
        _mm256_blendv_pd(b, a, m)
    }
    /// `a.min(b)`: `vminpd` gives `b` when either is NaN, so a NaN `b` takes `a`.
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn min(a: V, b: V) -> V {
        sel(is_nan(b), a, _mm256_min_pd(a, b))
    }
    /// `a.max(b)`, as [`min`].
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn max(a: V, b: V) -> V {
        sel(is_nan(b), a, _mm256_max_pd(a, b))
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn movemask(m: V) -> i32 {
        _mm256_movemask_pd(m)
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn load(a: &[f64; WIDE]) -> V {
        // SAFETY: `a` holds four f64 (unaligned load).
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn store(v: V) -> [f64; WIDE] {
        let mut a = [0.0; WIDE];
        // SAFETY: `a` holds four f64 (unaligned store).
        unsafe { _mm256_storeu_pd(a.as_mut_ptr(), v) };
        a
    }

    /// `prediction::eom::sin_cos` per lane: its polynomial (the same operations in the same
    /// order) on every lane, the function itself on a lane with `|x| > 0.5` (or NaN).
    #[inline]
    #[target_feature(enable = "avx")]
    pub fn sin_cos4(x: V) -> (V, V) {
        let y = mul(x, x);
        let y2 = mul(y, y);
        let y4 = mul(y2, y2);
        let p = add(
            add(add(b(-1.0 / 6.0), mul(y, b(1.0 / 120.0))), mul(y2, add(b(-1.0 / 5040.0), mul(y, b(1.0 / 362_880.0))))),
            mul(y4, add(add(b(-1.0 / 39_916_800.0), mul(y, b(1.0 / 6_227_020_800.0))), mul(y2, b(-1.0 / 1_307_674_368_000.0)))),
        );
        let q = add(
            add(add(b(-0.5), mul(y, b(1.0 / 24.0))), mul(y2, add(b(-1.0 / 720.0), mul(y, b(1.0 / 40_320.0))))),
            mul(
                y4,
                add(
                    add(b(-1.0 / 3_628_800.0), mul(y, b(1.0 / 479_001_600.0))),
                    mul(y2, add(b(-1.0 / 87_178_291_200.0), mul(y, b(1.0 / 20_922_789_888_000.0)))),
                ),
            ),
        );
        let (sn, c) = (add(x, mul(mul(x, y), p)), add(b(1.0), mul(y, q)));
        let inside = movemask(_mm256_cmp_pd::<_CMP_LE_OQ>(abs(x), b(0.5)));
        if inside == 0b1111 { (sn, c) } else { sin_cos_outside(x, sn, c, inside) }
    }

    /// The lanes of [`sin_cos4`] outside `|x| ≤ 0.5` (bit clear in `inside`) by `sin_cos`
    /// (out of line: the loop's common case stays small enough to inline).
    #[cold]
    #[inline(never)]
    #[target_feature(enable = "avx")]
    fn sin_cos_outside(x: V, sn: V, c: V, inside: i32) -> (V, V) {
        let (xa, mut sa, mut ca) = (store(x), store(sn), store(c));
        for l in 0..WIDE {
            if (inside >> l) & 1 == 0 {
                (sa[l], ca[l]) = sin_cos(xa[l]);
            }
        }
        (load(&sa), load(&ca))
    }
}

/// The planned motion sampled once on the grid `t0 + k dt` in the frame of its step
/// (`PlannedMotion::local_sample_at`), shared by both planes and both parts of a solve (the
/// initial integration and the shooting horizon): sampling is the expensive part of filling a
/// [`PredictionInput`], projecting onto a plane is cheap. [`MotionGrid::project`] gives
/// exactly what `PredictionInput::fill_from` gives for the same grid (tested).
#[derive(Clone, Debug, Default)]
pub struct MotionGrid {
    t0_s: f64,
    dt_s: f64,
    samples: Vec<MotionSample>,
    beyond_motion: bool,
    /// Identifies the samples: unique per [`sample`](Self::sample) call in the process (0:
    /// never sampled), so a solver can reuse what it derived from a grid it has seen.
    id: u64,
}

/// Source of [`MotionGrid`] ids.
static NEXT_GRID_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl MotionGrid {
    pub fn with_capacity(n: usize) -> Self {
        MotionGrid { samples: Vec::with_capacity(n), ..Default::default() }
    }

    /// Samples `motion` at `t0 + k dt`, `k = 0..n`.
    pub fn sample(&mut self, motion: &PlannedMotion, t0: f64, n: usize, dt: f64) {
        self.t0_s = t0;
        self.dt_s = dt;
        self.samples.clear();
        self.beyond_motion = false;
        self.id = NEXT_GRID_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        for k in 0..n {
            let (s, l) = motion.local_sample_at(t0 + k as f64 * dt);
            self.beyond_motion |= matches!(l, Lookup::AfterMoving | Lookup::Empty);
            self.samples.push(s);
        }
    }

    /// The samples (planning frame of the step, `PlannedMotion::local_sample_at`).
    pub fn samples(&self) -> &[MotionSample] {
        &self.samples
    }

    /// Grid step, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Time of sample `k`.
    pub fn time(&self, k: usize) -> f64 {
        self.t0_s + k as f64 * self.dt_s
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Some grid point lay past the end of a motion that does not end at rest.
    pub fn beyond_motion(&self) -> bool {
        self.beyond_motion
    }

    /// A copy of `src` in which `foot` has landed early (step timing): on the grid points
    /// `from..to` (the advanced touch-down `t1'` up to the planned one `t1`) the foot stands at
    /// rest where the plan has it at `to` (its landing point, on the ground) and is in
    /// contact; every other sample, and so the plan's later times, stay as they are (what
    /// the state machine and the pattern generator do after an early contact: the DS starts
    /// at once, the ZMP stays on the old stance foot until `t1`). A new id.
    pub fn land_early(&mut self, src: &MotionGrid, from: usize, to: usize, foot: usize) {
        self.t0_s = src.t0_s;
        self.dt_s = src.dt_s;
        self.beyond_motion = src.beyond_motion;
        self.samples.clear();
        self.samples.extend_from_slice(&src.samples);
        self.id = NEXT_GRID_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let (foot, to) = (foot.min(1), to.min(self.samples.len().saturating_sub(1)));
        let Some(landed) = self.samples.get(to).map(|s| s.feet[foot].p) else { return };
        for s in &mut self.samples[from.min(to)..to] {
            s.feet[foot] = crate::signals::Kin3 { p: landed, ..Default::default() };
            s.contact[foot] = true;
        }
    }

    /// Samples `from..=to` projected onto `plane` into `out` (the projection of
    /// `PredictionInput::fill_from`: the sole's extent `sole` bounds the moments).
    pub fn project(&self, from: usize, to: usize, plane: Plane, sole: SoleSpan, out: &mut PredictionInput) {
        let to = to.min(self.samples.len().saturating_sub(1));
        let mut k = from;
        out.fill_with(self.time(from), self.dt_s, (to + 1).saturating_sub(from), |_| {
            let s = &self.samples[k.min(to)];
            k += 1;
            PlanarSample::project(s, plane, sole)
        });
    }
}

/// Result of [`PlanarFootstep::setup`].
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SetupReport {
    pub windows: StepWindows,
    /// `z_r(t1)` of the initial integration `[z, φ, ż, φ̇]`.
    pub z1: [f64; 4],
    /// Heuristic initial guess `p⁰` (6.16), m (before bounding).
    pub p0_m: f64,
    /// The initial integration predicted a fall before `t1`.
    pub fell_before_t1: bool,
    /// `∫ ½ zᵀ Q z dt` over the initial integration `[t0, t1]` (rectangle rule on its grid, as
    /// the shooting cost; reduced model only, 0 for the pendulums): with it the cost of
    /// solves whose `t1` differ is the same integral over `[t0, t2]` (step timing, optimizer).
    pub head_cost: f64,
}

/// Problem A for one plane (module doc). Buffers are reused across solves.
pub struct PlanarFootstep {
    pub params: ProblemAParams,
    plane: Plane,
    model: ReducedModel,
    sole: SoleSpan,
    head: PredictionInput,
    shoot: PredictionInput,
    base: Vec<Base>,
    /// The shooting horizon for the reduced model ([`Shot`]) and the Euler steps of `predict`
    /// on it (`[t_k, h_k]`: start and length of step `k`).
    shots: Vec<Shot>,
    steps: Vec<[f64; 2]>,
    /// `cost` integrates with [`shoot_lanes`](Self::shoot_lanes) (reduced model, the integration grid is
    /// the input grid); else as [`prediction`](Self::prediction).
    fused: bool,
    /// Fall flag of the last [`cost`](Self::cost).
    last_fell: bool,
    /// The grid (id), window `(n1, n2, landed foot)` and step the shooting horizon was built for:
    /// a solve on the same ones (the calls of one step) reuses it.
    horizon_key: Option<(u64, usize, usize, usize, u64)>,
    /// The first sample of the shooting horizon as projected (`apply` rewrites `shoot`).
    shoot0: PlanarSample,
    traj: Trajectory<4>,
    setup: Option<SetupReport>,
    grid: MotionGrid,
    /// The pendulum of [`PredictorModel::Lipm`] / [`PredictorModel::PdLipm`].
    lipm: Option<Lipm>,
    /// Pendulum trajectory and its state `[x_c, ẋ_c]` at `t1`.
    traj2: Trajectory<2>,
    lipm_x1: Vector2<f64>,
    /// `p` of the integration whose trajectory is in the buffers (skips re-integrating the
    /// result when the solver's last evaluation was the result).
    last_p: Option<f64>,
    /// The fall flags of the last [`SEEN`] points integrated since the setup (`p` as bits):
    /// the result's flag without integrating it again.
    seen: [(u64, bool); SEEN],
    seen_len: usize,
}

/// Points whose fall flag [`PlanarFootstep`] keeps (a solve integrates about ten).
const SEEN: usize = 16;

impl PlanarFootstep {
    pub fn new(plane: Plane, params: ProblemAParams) -> Result<Self, String> {
        params.validate()?;
        let mp = params.model_params.clone().unwrap_or_else(|| ModelParams::for_plane(plane));
        let model = ReducedModel::new(mp.clone())?;
        let n = PredictionInput::grid_len(2.5, params.integrator_dt_s);
        let lipm = match params.model {
            PredictorModel::Reduced => None,
            PredictorModel::Lipm => Some(Lipm::new(mp.clone(), LipmVariant::Plain)?),
            PredictorModel::PdLipm => Some(Lipm::new(mp.clone(), LipmVariant::PdSaturated)?),
        };
        Ok(PlanarFootstep {
            lipm,
            traj2: Trajectory::new(params.integrator_dt_s, n + 1),
            lipm_x1: Vector2::zeros(),
            last_p: None,
            seen: [(0, false); SEEN],
            seen_len: 0,
            plane,
            sole: mp.sole(),
            model,
            head: PredictionInput::with_capacity(n),
            shoot: PredictionInput::with_capacity(n),
            base: Vec::with_capacity(n),
            shots: Vec::with_capacity(n),
            steps: Vec::with_capacity(n),
            fused: false,
            last_fell: false,
            horizon_key: None,
            shoot0: PlanarSample::default(),
            traj: Trajectory::new(params.integrator_dt_s, n + 1),
            setup: None,
            grid: MotionGrid::with_capacity(n),
            params,
        })
    }

    pub fn plane(&self) -> Plane {
        self.plane
    }

    fn fall_criteria(&self) -> FallCriteria {
        // Integrate to the end even past the fall limit: the cost then reflects the
        // divergence; a non-finite state ends the integration (cost = ∞).
        FallCriteria { max_abs_inclination_rad: self.params.fall_inclination_rad, max_flight_s: 0.1, stop_on_fall: false }
    }

    /// Initial integration from `t0` to `t1` with the ideal plan (module doc, step 1) and the
    /// shooting input on `[t1, t2]`. `phi`, `phid` are in the model convention. Samples the
    /// motion itself; [`setup_on_grid`](Self::setup_on_grid) reuses a grid.
    pub fn setup(&mut self, motion: &PlannedMotion, w: &StepWindows, t0: f64, phi: f64, phid: f64) -> Result<SetupReport, ProblemAError> {
        let mut grid = std::mem::take(&mut self.grid);
        let n1 = Self::sample_grid(&mut grid, motion, w, t0, self.params.integrator_dt_s);
        let r = self.setup_on_grid(&grid, 0, n1, grid.len().saturating_sub(1), w, phi, phid);
        self.grid = grid;
        r
    }

    /// Samples `motion` for a solve at `t0`: the grid `t0 + k dt` up to the end of the next
    /// step (whole steps within the motion); returns the index `n1` of the grid point where
    /// the shooting horizon starts (the first at or after the touch-down `t1`).
    pub fn sample_grid(grid: &mut MotionGrid, motion: &PlannedMotion, w: &StepWindows, t0: f64, dt: f64) -> usize {
        let t_end = if motion.at_rest_after_end { w.t2_s } else { w.t2_s.min(motion.end_s()) };
        let n1 = ((((w.t1_s - t0) / dt) - 1e-9).ceil().max(0.0)) as usize;
        let n2 = ((((t_end - t0) / dt) + 1e-9).floor().max(0.0) as usize).max(n1 + 1);
        grid.sample(motion, t0, n2 + 1, dt);
        n1
    }

    /// [`setup`](Self::setup) on a sampled grid: the solve starts at grid point `k0` (its time
    /// is `t0`), the initial integration covers `k0..=n1`, the shooting horizon `n1..=n2`.
    #[allow(clippy::too_many_arguments)]
    pub fn setup_on_grid(
        &mut self,
        grid: &MotionGrid,
        k0: usize,
        n1: usize,
        n2: usize,
        w: &StepWindows,
        phi: f64,
        phid: f64,
    ) -> Result<SetupReport, ProblemAError> {
        let plane = self.plane;
        self.setup = None;
        let t0 = grid.time(k0);
        if !(phi.is_finite() && phid.is_finite()) {
            return Err(ProblemAError::NonFiniteState { plane, phi, phid });
        }
        let dt = self.params.integrator_dt_s;
        let n1 = n1.max(k0);
        if grid.beyond_motion() || n2 < n1 + 1 || n2 >= grid.len() || (grid.dt_s - dt).abs() > 1e-12 {
            return Err(ProblemAError::MotionTooShort { plane, t0_s: t0, t2_s: w.t2_s, end_s: grid.time(grid.len().saturating_sub(1)) });
        }
        let t1 = grid.time(n1);
        let h1 = t1 - t0;
        grid.project(k0, n1, plane, self.sole, &mut self.head);
        self.last_p = None;
        self.seen_len = 0;
        let landed = w.swing_foot.min(1);
        let key = (grid.id, n1, n2, landed, dt.to_bits());
        if grid.id == 0 || self.horizon_key != Some(key) {
            self.horizon_key = None;
            self.horizon(grid, n1, n2, landed);
            self.horizon_key = Some(key);
        }
        let s0 = self.head.samples[0];
        let crit = self.fall_criteria();
        let integ = Integrator::Euler { dt_s: dt };
        let mut fell_before_t1 = false;
        let mut head_cost = 0.0;
        let z1 = if let Some(lipm) = &self.lipm {
            // Pendulum (4.5) / (4.35): x_c(t0) from the measured φ, φ̇ (Lipm::initial_state);
            // z_r(t1) is reported as the equivalent inclination [0, φ, 0, φ̇] (lipm.rs).
            let x0 = lipm.initial_state(&s0, phi, phid);
            let x1 = if h1 > 1e-9 {
                self.traj2.dt_s = dt;
                let r = predict(&lipm.system(&self.head), x0, t0, h1, &integ, &crit, &mut self.traj2);
                let last = self.traj2.last().copied().unwrap_or(x0);
                if r.cause == FallCause::Numerical || !last.iter().all(|v| v.is_finite()) {
                    return Err(ProblemAError::InitialIntegration { plane, t0_s: t0, t1_s: t1 });
                }
                fell_before_t1 = r.fell;
                last
            } else {
                x0
            };
            self.lipm_x1 = x1;
            let s1 = &self.shoot0;
            let zc = s1.cog.z.max(0.05);
            Vector4::new(0.0, (x1[0] - s1.cog.x) / zc, 0.0, (x1[1] - s1.cog.xd) / zc)
        } else {
            let (x0, _) = init_reduced(&self.model, &s0, phi, phid);
            if h1 > 1e-9 {
                self.traj.dt_s = dt;
                let r = predict(&self.model.system(&self.head), x0, t0, h1, &integ, &crit, &mut self.traj);
                let last = self.traj.last().copied().unwrap_or(x0);
                if r.cause == FallCause::Numerical || !last.iter().all(|v| v.is_finite()) {
                    return Err(ProblemAError::InitialIntegration { plane, t0_s: t0, t1_s: t1 });
                }
                fell_before_t1 = r.fell;
                let n = self.traj.states.len();
                head_cost = self.traj.states[..n.saturating_sub(1)].iter().map(|x| quad(x, &self.params.q) * dt).sum();
                last
            } else {
                x0
            }
        };
        // Heuristic (6.16)-(6.18) at t1.
        let s1 = self.shoot0;
        let p = self.model.params();
        let p0 = if self.lipm.is_some() {
            // The pendulum's own CoG error and height.
            let zc = s1.cog.z.max(0.05);
            let omega = (p.gravity_m_per_s2 / zc).sqrt();
            self.params.k_step_a * ((self.lipm_x1[0] - s1.cog.x) + (self.lipm_x1[1] - s1.cog.xd) / omega)
        } else {
            let ms = MassSums::new(&s1, p.body_mass_kg(), p.foot_mass_kg);
            let (sn, c) = z1[1].sin_cos();
            let pd = z1[3];
            let dx = ((c - 1.0) * ms.mx + sn * ms.mz) / ms.m;
            let dxd = ((c - 1.0) * ms.mxd - sn * pd * ms.mx + sn * ms.mzd + c * pd * ms.mz) / ms.m;
            let zc = (ms.mz / ms.m).max(0.1);
            let omega = (p.gravity_m_per_s2 / zc).sqrt();
            self.params.k_step_a * (dx + dxd / omega)
        };
        let rep = SetupReport {
            windows: *w,
            z1: [z1[0], z1[1], z1[2], z1[3]],
            p0_m: if p0.is_finite() { p0 } else { 0.0 },
            fell_before_t1,
            head_cost: if head_cost.is_finite() { head_cost } else { f64::INFINITY },
        };
        self.setup = Some(rep);
        Ok(rep)
    }

    /// The shooting input on grid points `n1..=n2` (module doc, step 2): the projected samples,
    /// the ideal foot positions and vertical forces, for the reduced model the [`Shot`]s and
    /// the Euler steps. It depends on the grid's samples and the window only, not on `t0` or
    /// the state: built once for the calls of a step ([`setup_on_grid`](Self::setup_on_grid)).
    fn horizon(&mut self, grid: &MotionGrid, n1: usize, n2: usize, landed: usize) {
        grid.project(n1, n2, self.plane, self.sole, &mut self.shoot);
        self.shoot0 = self.shoot.samples[0];
        self.base.clear();
        for (s, m) in self.shoot.samples.iter().zip(&grid.samples[n1..=n2]) {
            self.base.push(Base { x: [s.feet[0].x, s.feet[1].x], fz: m.force_n[2].max(0.0) });
        }
        self.shots.clear();
        if self.lipm.is_none() {
            for (s, b) in self.shoot.samples.iter().zip(&self.base) {
                self.shots.push(Shot::new(&self.model, s, b.fz, landed));
            }
        }
        self.fused = self.lipm.is_none() && self.euler_steps();
    }

    /// Writes the landed foot's modification `p` into the shooting input: its `x`, the
    /// ρ-weighted point and the moment range (as `prediction::input` computes them).
    fn apply(&mut self, p: f64) {
        let Some(rep) = self.setup else { return };
        let landed = rep.windows.swing_foot.min(1);
        let sole = self.sole;
        for (s, b) in self.shoot.samples.iter_mut().zip(&self.base) {
            let mut x = b.x;
            x[landed] += p;
            s.feet[0].x = x[0];
            s.feet[1].x = x[1];
            let cbar = s.rho[0] * x[0] + s.rho[1] * x[1];
            let (lo, up) = sole.cop_range(x, s.contact, cbar);
            s.cbar_m = cbar;
            s.t_min_nm = -(up - cbar) * b.fz;
            s.t_max_nm = -(lo - cbar) * b.fz;
        }
    }

    /// The Euler steps `predict` takes on the shooting horizon (its index-based path: the
    /// integration grid is the input grid), `[t_k, h_k]` with its operations, into `steps`;
    /// false (and `cost` integrates with `predict`) unless every step writes exactly one
    /// output state, the step's end point itself.
    fn euler_steps(&mut self) -> bool {
        self.steps.clear();
        let dt = self.params.integrator_dt_s;
        let (t0, len) = (self.shoot.t0_s, self.shoot.samples.len());
        let horizon = self.shoot.end_s() - t0;
        let aligned = self.shoot.grid().and_then(|g| g.euler_offset(t0, dt)) == Some(0);
        let n_out = (horizon / dt + 1e-9).floor() as usize;
        let n = (horizon / dt - 1e-9).ceil().max(0.0) as usize;
        if !(aligned && dt > 0.0 && len >= 2 && n == len - 1 && n_out == n) {
            return false;
        }
        let t_end = t0 + horizon;
        let (mut t, mut k1f) = (t0, 1.0f64);
        for k in 0..n {
            let t1 = (t0 + k1f * dt).min(t_end);
            let (tn, tn_next) = (t0 + k1f * dt, t0 + (k1f + 1.0) * dt);
            k1f += 1.0;
            let one = tn <= t1 + 1e-12 && (tn - t1).abs() < 1e-12 && !(k + 1 < n_out && tn_next <= t1 + 1e-12);
            if !one {
                self.steps.clear();
                return false;
            }
            self.steps.push([t, t1 - t]);
            t = t1;
        }
        true
    }

    /// `J_A` (6.1) and the fall flag of `predict`'s monitor for `L` modifications in one pass
    /// over the horizon (the lanes' integrations interleaved; each lane is the operation
    /// sequence of `predict` on the modified input, so `shoot_lanes([p])` is bitwise
    /// [`prediction`](Self::prediction)`(p)` and its cost). A lane whose state or cost is not
    /// finite costs `∞` (and is flagged as fallen, as `predict`'s numerical stop).
    fn shoot_lanes<const L: usize>(&self, p: [f64; L]) -> ([f64; L], [bool; L]) {
        let left = self.setup.is_some_and(|r| r.windows.swing_foot >= 1);
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx") {
            // SAFETY: the processor has AVX (checked just above).
            return unsafe { if left { self.shoot_avx::<L, 1>(p) } else { self.shoot_avx::<L, 0>(p) } };
        }
        if left { self.shoot_landed::<L, 1>(p) } else { self.shoot_landed::<L, 0>(p) }
    }

    /// [`shoot_landed`](Self::shoot_landed) compiled with AVX: the same IEEE operations in the
    /// same order (no fused multiply-add: Rust never contracts), so bitwise the same results;
    /// the three-operand instructions save the register copies of the two-operand SSE2 forms
    /// the baseline target has (≈ 1/5 of the loop's instructions).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn shoot_avx<const L: usize, const LANDED: usize>(&self, p: [f64; L]) -> ([f64; L], [bool; L]) {
        self.shoot_landed::<L, LANDED>(p)
    }

    /// [`shoot_lanes`](Self::shoot_lanes) with the landed foot `LANDED`.
    #[inline(always)]
    fn shoot_landed<const L: usize, const LANDED: usize>(&self, p: [f64; L]) -> ([f64; L], [bool; L]) {
        let Some(rep) = self.setup.filter(|_| self.fused) else { return ([f64::INFINITY; L], [true; L]) };
        let mp = self.model.params();
        let (sole, mf, inertia) = (self.sole, mp.foot_mass_kg, mp.inertia_kg_m2);
        let (q, sz, dt) = (&self.params.q, &self.params.s_z, self.params.integrator_dt_s);
        let crit = self.fall_criteria();
        let z1 = Vector4::from(rep.z1);
        let mut y = [z1; L];
        let mut j = [0.0f64; L];
        // The monitor: largest |φ| at the checked points, start of a phase without contact.
        let mut max_phi = [0.0f64; L];
        let mut since = [f64::NAN; L];
        let mut flight = [false; L];
        let j0 = quad(&z1, q) * dt;
        for jl in j.iter_mut() {
            *jl += j0;
        }
        let n = self.shots.len();
        for (k, (s, &[t, h])) in self.shots.iter().zip(&self.steps).enumerate() {
            let last = k + 2 == n;
            for l in 0..L {
                let r = s.row::<LANDED>(p[l], sole, mf, inertia);
                let (f, mask) = self.model.derivative_row(&r, &y[l]);
                max_phi[l] = max_phi[l].max(y[l][1].abs());
                if mask != 0 {
                    since[l] = f64::NAN;
                } else if since[l].is_nan() {
                    since[l] = t;
                } else if t - since[l] > crit.max_flight_s {
                    flight[l] = true;
                }
                y[l] += f * h;
                j[l] += if last { quad(&y[l], sz) } else { quad(&y[l], q) * dt };
            }
        }
        let mut fell = [false; L];
        for l in 0..L {
            let phi = max_phi[l].max(y[l][1].abs());
            j[l] += 0.5 * self.params.s_p * p[l] * p[l];
            if !j[l].is_finite() {
                j[l] = f64::INFINITY;
            }
            fell[l] = j[l] == f64::INFINITY || phi > crit.max_abs_inclination_rad || flight[l];
        }
        (j, fell)
    }

    /// [`shoot_lanes`](Self::shoot_lanes) for [`WIDE`] points as one vector pass (AVX, one
    /// register per quantity, a lane per point): every operation of [`Shot::row`],
    /// `ReducedModel::derivative_row` (hard saturation), the monitor, the Euler step and (6.1)
    /// in the scalar order, a branch on a lane's value turned into a select between the
    /// branch's result and the value without it, so that each lane is bitwise the scalar lane
    /// (tested against it and against `predict`). The grid point's row data is shared by the
    /// lanes (broadcast); only what the landed foot's `x` enters differs. `None` unless the
    /// pass applies ([`wide`](Self::wide)).
    fn shoot_wide(&self, p: [f64; WIDE]) -> Option<([f64; WIDE], [bool; WIDE])> {
        if !self.wide() {
            return None;
        }
        #[cfg(target_arch = "x86_64")]
        {
            let left = self.setup.is_some_and(|r| r.windows.swing_foot >= 1);
            // SAFETY: `wide` checked that the processor has AVX.
            Some(unsafe { if left { self.shoot_wide_avx::<1>(p) } else { self.shoot_wide_avx::<0>(p) } })
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            let _ = p;
            None
        }
    }

    /// [`costs`](Self::costs) integrates [`WIDE`] points per vector pass (else up to three
    /// interleaved scalar lanes): the fused path, the hard saturation (the smooth one's `atan`
    /// stays scalar) and an x86-64 processor with AVX (four `f64` per register).
    pub fn wide(&self) -> bool {
        #[cfg(target_arch = "x86_64")]
        let simd = std::arch::is_x86_feature_detected!("avx");
        #[cfg(not(target_arch = "x86_64"))]
        let simd = false;
        simd && self.fused && self.setup.is_some() && matches!(self.model.params().saturation, Saturation::Hard)
    }

    /// [`shoot_wide`](Self::shoot_wide) with the landed foot `LANDED`.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx")]
    fn shoot_wide_avx<const LANDED: usize>(&self, p: [f64; WIDE]) -> ([f64; WIDE], [bool; WIDE]) {
        use lanes4::*;
        let Some(rep) = self.setup.filter(|_| self.fused) else { return ([f64::INFINITY; WIDE], [true; WIDE]) };
        let mp = self.model.params();
        let (back, front, mf, inertia) = (b(self.sole.back_m), b(self.sole.front_m), b(mp.foot_mass_kg), b(mp.inertia_kg_m2));
        // The constants of `derivative_row` (`k_rc = 2 k_c`, `d_rc = 2 d_c`: `ReducedModel::new`).
        let (neg_kc, dc, z0) = (b(-self.model.contact_stiffness_n_per_m()), b(2.0 * mp.contact_damping_ns_per_m), b(mp.ground_height_m));
        let (kp, kd, g) = (b(mp.kp_nm_per_rad), b(mp.kd_nms_per_rad), b(mp.gravity_m_per_s2));
        let (q, sz, dt) = (&self.params.q, &self.params.s_z, self.params.integrator_dt_s);
        let (qv, szv, dtv) = ([b(q[0]), b(q[1]), b(q[2]), b(q[3])], [b(sz[0]), b(sz[1]), b(sz[2]), b(sz[3])], b(dt));
        let crit = self.fall_criteria();
        let max_flight = b(crit.max_flight_s);
        let (zero, one, two, half_w) = (b(0.0), b(1.0), b(2.0), b(0.5));
        let pv = load(&p);
        let z1 = rep.z1;
        let (mut z, mut phi, mut zd, mut phid) = (b(z1[0]), b(z1[1]), b(z1[2]), b(z1[3]));
        let mut j0 = 0.0f64;
        j0 += quad(&Vector4::from(z1), q) * dt;
        let mut j = b(j0);
        // The monitor: largest |φ|, start of a phase without contact, flight (mask).
        let mut max_phi = zero;
        let mut since = b(f64::NAN);
        let mut flight = zero;
        let n = self.shots.len();
        for (k, (s, &[t, h])) in self.shots.iter().zip(&self.steps).enumerate() {
            let last = k + 2 == n;
            let r = &s.row;
            // Shot::row.
            let xl = add(b(s.x[LANDED]), pv);
            let xo = b(s.x[1 - LANDED]);
            let (x0, x1) = if LANDED == 0 { (xl, xo) } else { (xo, xl) };
            let cbar = add(mul(b(s.rho[0]), x0), mul(b(s.rho[1]), x1));
            let (mut lo, mut up) = (b(f64::INFINITY), b(f64::NEG_INFINITY));
            for (xi, c) in [x0, x1].into_iter().zip(s.contact) {
                if c {
                    lo = min(lo, add(xi, back));
                    up = max(up, add(xi, front));
                }
            }
            let fin = is_finite(lo);
            (lo, up) = (sel(fin, lo, cbar), sel(fin, up, cbar));
            let mx = add(b(s.b_mx), mul(mf, add(x0, x1)));
            let m22 = add(add(b(s.b_mr2), mul(mf, add(add(mul(xl, xl), b(s.l_zz)), b(s.o_q[0])))), inertia);
            let mrrd = add(b(s.b_mrrd), mul(mf, add(add(mul(xl, b(s.l_xd)), b(s.l_zzd)), b(s.o_q[1]))));
            let mzx_xz = add(b(s.b_mzx_xz), mul(mf, add(sub(b(s.l_zxdd), mul(xl, b(s.l_zdd))), b(s.o_q[2]))));
            let fz = b(s.fz);
            let (t_min, t_max) = (mul(neg(sub(up, cbar)), fz), mul(neg(sub(lo, cbar)), fz));
            // derivative_row.
            let (sn, c) = sin_cos4(phi);
            let (mut lz, mut lphi, mut closed) = (zero, zero, zero);
            for (i, &[fx_i, fz_i, fxd_i, fzd_i]) in r.feet.iter().enumerate() {
                let fx = if i == LANDED { xl } else { b(fx_i) };
                let (fzf, fxd, fzd) = (b(fz_i), b(fxd_i), b(fzd_i));
                let lever = sub(mul(neg(fx), c), mul(fzf, sn));
                let dz = add(z, sub(sub(mul(fzf, c), mul(fx, sn)), z0));
                let dzd = add(zd, add(mul(phid, lever), sub(mul(fzd, c), mul(fxd, sn))));
                let fi = sub(mul(neg_kc, dz), mul(dc, dzd));
                let on = and(lt(dz, zero), gt(fi, zero));
                lz = sel(on, add(lz, fi), lz);
                lphi = sel(on, add(lphi, mul(fi, lever)), lphi);
                closed = or(closed, on);
            }
            let tq = sub(add(b(r.t_id_nm), mul(kp, sub(b(r.phi_d_rad), phi))), mul(kd, phid));
            lphi = sel(closed, add(lphi, min(max(tq, t_min), t_max)), lphi);
            let (m, mz) = (b(r.m), b(r.mz));
            let a = add(mul(mx, c), mul(mz, sn));
            let inv_det = div(one, sub(mul(m, m22), mul(a, a)));
            let pd2 = mul(two, phid);
            let h1 = sub(
                sub(sub(add(b(r.mg), mul(b(r.mzdd), c)), mul(b(r.mxdd), sn)), mul(mul(phid, phid), sub(mul(mz, c), mul(mx, sn)))),
                mul(pd2, add(mul(b(r.mxd), c), mul(b(r.mzd), sn))),
            );
            let h2 = sub(add(mzx_xz, mul(pd2, mrrd)), mul(g, a));
            let m12 = neg(a);
            let (r1, r2) = (sub(lz, h1), sub(lphi, h2));
            let zdd = mul(sub(mul(m22, r1), mul(m12, r2)), inv_det);
            let phidd = mul(sub(mul(m, r2), mul(m12, r1)), inv_det);
            // The monitor at the step's start (as `predict`), the Euler step, (6.1).
            max_phi = max(max_phi, abs(phi));
            let was_nan = is_nan(since);
            flight = or(flight, andnot(closed, andnot(was_nan, gt(sub(b(t), since), max_flight))));
            since = sel(closed, b(f64::NAN), sel(was_nan, b(t), since));
            let hv = b(h);
            (z, phi, zd, phid) = (add(z, mul(zd, hv)), add(phi, mul(phid, hv)), add(zd, mul(zdd, hv)), add(phid, mul(phidd, hv)));
            let w = if last { &szv } else { &qv };
            let sum = add(add(add(mul(mul(w[0], z), z), mul(mul(w[1], phi), phi)), mul(mul(w[2], zd), zd)), mul(mul(w[3], phid), phid));
            let jq = mul(half_w, sum);
            j = add(j, if last { jq } else { mul(jq, dtv) });
        }
        let (ja, pha, mpa, fla) = (store(j), store(phi), store(max_phi), movemask(flight));
        let mut out = [0.0; WIDE];
        let mut fell = [false; WIDE];
        for l in 0..WIDE {
            let ph = mpa[l].max(pha[l].abs());
            let mut jl = ja[l];
            jl += 0.5 * self.params.s_p * p[l] * p[l];
            if !jl.is_finite() {
                jl = f64::INFINITY;
            }
            out[l] = jl;
            fell[l] = jl == f64::INFINITY || ph > crit.max_abs_inclination_rad || (fla >> l) & 1 != 0;
        }
        (out, fell)
    }

    /// `J_A(p)` (6.1) for the prepared problem; `∞` before a setup or for a non-finite
    /// prediction. One call = one integration over `[t1, t2]`: the reduced model's by
    /// [`shoot_lanes`](Self::shoot_lanes), the pendulums' by `predict`.
    pub fn cost(&mut self, p: f64) -> f64 {
        if self.setup.is_none() || !p.is_finite() {
            return f64::INFINITY;
        }
        if self.fused {
            let ([j], [fell]) = self.shoot_lanes([p]);
            self.last_p = Some(p);
            self.last_fell = fell;
            self.remember(p, fell);
            return j;
        }
        let (j, r) = self.integrate(p);
        self.last_fell = r.fell;
        self.remember(p, r.fell);
        j
    }

    /// Keeps the fall flag of an integration of the current setup (finite `p` only).
    fn remember(&mut self, p: f64, fell: bool) {
        if p.is_finite() {
            self.seen[self.seen_len % SEEN] = (p.to_bits(), fell);
            self.seen_len += 1;
        }
    }

    /// The fall flag of `p` if it was integrated since the setup (the latest of the kept).
    fn seen_fell(&self, p: f64) -> Option<bool> {
        let n = self.seen_len.min(SEEN);
        (0..n).map(|i| self.seen[(self.seen_len - 1 - i) % SEEN]).find(|e| e.0 == p.to_bits()).map(|e| e.1)
    }

    /// `J_A(p)` at several points: [`cost`](Self::cost) at each, bitwise, [`LANES`] at a time
    /// in one pass over the horizon. Afterwards the last integration counts as the first
    /// point's ([`last_fell`](Self::last_fell); the order of the Newton solve, which evaluates
    /// the guess before the first iteration's points).
    pub fn costs(&mut self, ps: &[f64], out: &mut [f64]) {
        let m = ps.len().min(out.len());
        if m == 0 {
            return;
        }
        if !self.fused {
            // The first point last: its integration stays in the buffers.
            for i in (0..m).rev() {
                out[i] = self.cost(ps[i]);
            }
            return;
        }
        if self.wide() {
            let mut i = 0;
            while i < m {
                let k = (m - i).min(WIDE);
                // Non-finite points cost ∞ (as `cost`); their lane integrates p = 0, unused
                // lanes repeat the first point.
                let at = |d: usize| {
                    if d < k && ps[i + d].is_finite() {
                        ps[i + d]
                    } else if ps[i].is_finite() {
                        ps[i]
                    } else {
                        0.0
                    }
                };
                let Some((j, f)) = self.shoot_wide([at(0), at(1), at(2), at(3)]) else { break };
                for d in 0..k {
                    out[i + d] = if ps[i + d].is_finite() { j[d] } else { f64::INFINITY };
                    self.remember(ps[i + d], f[d]);
                }
                if i == 0 {
                    self.last_fell = f[0];
                    self.last_p = ps[0].is_finite().then_some(ps[0]);
                }
                i += k;
            }
            return;
        }
        let mut fell = [false; LANES];
        let mut i = 0;
        while i < m {
            let k = (m - i).min(LANES);
            // Non-finite points cost ∞ (as `cost`); their lane integrates p = 0.
            let at = |d: usize| if ps[i + d].is_finite() { ps[i + d] } else { 0.0 };
            let (j, f) = (&mut out[i..i + k], &mut fell[..k]);
            match k {
                1 => ([j[0]], [f[0]]) = self.shoot_lanes([at(0)]),
                2 => ([j[0], j[1]], [f[0], f[1]]) = self.shoot_lanes([at(0), at(1)]),
                _ => ([j[0], j[1], j[2]], [f[0], f[1], f[2]]) = self.shoot_lanes([at(0), at(1), at(2)]),
            }
            for d in 0..k {
                if !ps[i + d].is_finite() {
                    out[i + d] = f64::INFINITY;
                }
                self.remember(ps[i + d], fell[d]);
            }
            if i == 0 {
                self.last_fell = fell[0];
                self.last_p = ps[0].is_finite().then_some(ps[0]);
            }
            i += k;
        }
    }

    /// The prediction of `J_A(p)` by `predict` on the modified input (the reference of
    /// [`shoot_lanes`](Self::shoot_lanes); the pendulums' only path): its trajectory on the grid
    /// `t1 + k dt` and report. `None` before a setup.
    pub fn prediction(&mut self, p: f64) -> Option<(&Trajectory<4>, PredictionReport)> {
        self.setup?;
        let (_, r) = self.integrate(p);
        Some((&self.traj, r))
    }

    /// `predict` on the input modified by `p` (module doc, step 2) and (6.1) on its states.
    fn integrate(&mut self, p: f64) -> (f64, PredictionReport) {
        let Some(rep) = self.setup else { return (f64::INFINITY, PredictionReport::default()) };
        self.apply(p);
        self.last_p = Some(p);
        let dt = self.params.integrator_dt_s;
        let t1 = self.shoot.t0_s;
        let horizon = self.shoot.end_s() - t1;
        let crit = self.fall_criteria();
        let integ = Integrator::Euler { dt_s: dt };
        let q = &self.params.q;
        let mut j = 0.0;
        let r;
        if let Some(lipm) = &self.lipm {
            self.traj2.dt_s = dt;
            r = predict(&lipm.system(&self.shoot), self.lipm_x1, t1, horizon, &integ, &crit, &mut self.traj2);
            if r.cause == FallCause::Numerical {
                return (f64::INFINITY, r);
            }
            // The equivalent inclination error and rate (lipm.rs) in place of z_r.
            let n = self.traj2.states.len();
            let last_s = self.shoot.samples.len().saturating_sub(1);
            let zr = |k: usize, x: &Vector2<f64>| {
                let s = &self.shoot.samples[k.min(last_s)];
                let zc = s.cog.z.max(0.05);
                Vector4::new(0.0, (x[0] - s.cog.x) / zc, 0.0, (x[1] - s.cog.xd) / zc)
            };
            for (k, x) in self.traj2.states[..n.saturating_sub(1)].iter().enumerate() {
                j += quad(&zr(k, x), q) * dt;
            }
            if let Some(last) = self.traj2.states.last() {
                j += quad(&zr(n - 1, last), &self.params.s_z);
            }
        } else {
            let z1 = Vector4::from(rep.z1);
            self.traj.dt_s = dt;
            r = predict(&self.model.system(&self.shoot), z1, t1, horizon, &integ, &crit, &mut self.traj);
            if r.cause == FallCause::Numerical {
                return (f64::INFINITY, r);
            }
            let n = self.traj.states.len();
            for x in &self.traj.states[..n.saturating_sub(1)] {
                j += quad(x, q) * dt;
            }
            if let Some(last) = self.traj.states.last() {
                j += quad(last, &self.params.s_z);
            }
        }
        j += 0.5 * self.params.s_p * p * p;
        (if j.is_finite() { j } else { f64::INFINITY }, r)
    }

    /// The fall flag of the last [`cost`](Self::cost) (after [`solve`](Self::solve): of the
    /// result): `|φ|` beyond the fall inclination or no contact for longer than the flight
    /// time on `[t1, t2]` (`predict`'s monitor), or a non-finite prediction.
    pub fn last_fell(&self) -> bool {
        self.last_fell
    }

    /// Solves the prepared problem from the heuristic guess, bounded to `[lo_m, hi_m]`.
    /// Afterwards the last integration is the one of the result (for its fall flag).
    pub fn solve(&mut self, lo_m: f64, hi_m: f64, trace: Option<&mut Iterates<1>>) -> Solution<1> {
        let Some(rep) = self.setup else {
            return Solution::unsolved([0.0]);
        };
        let prm = self.params.newton;
        let s_p = self.params.s_p;
        let sol = minimize_batched(&mut Batched(self), [rep.p0_m], [lo_m], [hi_m], [s_p], &prm, trace);
        // Leave the result's prediction in the buffers (counted as an evaluation) unless the
        // solver's last evaluation was the result; the fused path keeps no trajectory, so the
        // result's fall flag from its earlier integration is all it needs.
        if self.last_p == Some(sol.p[0]) {
            return sol;
        }
        if let Some(fell) = self.seen_fell(sol.p[0]).filter(|_| self.fused) {
            self.last_fell = fell;
            return sol;
        }
        let _ = self.cost(sol.p[0]);
        Solution { evaluations: sol.evaluations + 1, ..sol }
    }
}

/// [`PlanarFootstep`] as the objective of the Newton solve: the points that do not depend on
/// each other go through [`PlanarFootstep::costs`].
struct Batched<'a>(&'a mut PlanarFootstep);

impl Objective<1> for Batched<'_> {
    fn cost(&mut self, p: &[f64; 1]) -> f64 {
        self.0.cost(p[0])
    }

    fn costs(&mut self, ps: &[[f64; 1]], out: &mut [f64]) {
        let mut flat = [0.0; 16];
        let n = ps.len().min(16);
        for (f, p) in flat.iter_mut().zip(&ps[..n]) {
            *f = p[0];
        }
        self.0.costs(&flat[..n], &mut out[..n]);
        for (o, p) in out.iter_mut().zip(ps).skip(n) {
            *o = self.0.cost(p[0]);
        }
    }

    /// A vector pass costs about one scalar integration whatever its lanes hold: the solver
    /// may fill them with points it will probably need ([`WIDE`]); else one.
    fn lanes(&self) -> usize {
        if self.0.wide() { WIDE } else { 1 }
    }
}
