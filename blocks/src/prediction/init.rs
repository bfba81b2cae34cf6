//! Initialisation of a prediction, thesis 4.3.6 and Algorithm 1.
//!
//! `φ(t0)`, `φ̇(t0)` come from the measurement (or the state estimator), `α(t0)` and the planned
//! positions are the current desired values; `z(t0)` is chosen such that the contact springs
//! carry the weight (static equilibrium, (4.33) full / (4.34) reduced), `ż(t0) = 0` (the
//! inclination rate moves the masses "approximately only in x direction"):
//!
//! ```text
//! z ← z_0 − m g / (Σ k)          (line 3; Σ k = 2 k_rc = 4 k_c)
//! repeat
//!     N_C ← { i : Δz_i(z) < 0 }  (line 7)
//!     z   ← solution of  m g = Σ_{i∈N_C} k_i (−Δz_i(z))   (4.33)/(4.34), line 8
//! until N_C is unchanged         (line 5)
//! ```
//!
//! `Δz_i` is linear in `z` (`Δz_i = z + c_i`, [`ReducedModel::contact_offset`],
//! [`FullModel::contact_offset`]), so line 8 is `z = −(m g + Σ k c_i) / Σ k`. Sign: the thesis
//! writes `m g = Σ k Δz_i`; with its convention "positive deformation opens the contact" the
//! spring force is `−k Δz_i`, which is what is solved. Resolved ambiguities: the loop compares
//! the active *sets* (not only their number, a stricter test); with no active contact the
//! lowest contact is brought into touch first; at most [`MAX_ITERATIONS`].
//!
//! Initial guess of the full model (line 3). The loop is Newton's method on the convex,
//! piecewise-linear `F(z) = Σ_i k max(0, −z − c_i) = m g`: every solve of line 8 lands on the
//! over-active side of the solution (the tangent of a convex function lies below it), and the
//! set then shrinks by one or more contacts per pass. Line 3's `z_0 − m g / Σk` ignores the
//! contact offsets; with four contacts on two levels (two feet) and two lever positions (toe,
//! heel at `±(l/2) sin(α + φ)`, 12 mm apart for `|φ| = 0.05`, against a static deflection of
//! 1–4 mm) its first active set often contains contacts that carry nothing in equilibrium,
//! and removing them one by one took 4 passes in 257 of 3402 cases of the sweep of
//! `prediction_models.rs` (±0.1 rad, every 20 ms of walking in place, both planes). The full
//! model therefore starts line 3 from the reduced model's `z(t0)` (Algorithm 1 with (4.34) on
//! the two foot-centre contacts, `k_rc = 2 k_c`): it is the exact solution whenever both
//! contacts of each loaded foot are closed (toe + heel carry `2 k_c (−z − c_centre)`), and
//! otherwise lies just on the over-active side. With it the full loop needs 2 passes in 3294
//! and 3 in 108 of the 3402 cases (never 4); the pre-pass itself needs 2–3
//! ([`InitReport::start_iterations`]). The converged active set, hence `z(t0)`, is the same as
//! from the thesis's guess (the equilibrium is unique), bit for bit.

use super::full::FullModel;
use super::input::PlanarSample;
use super::reduced::ReducedModel;
use nalgebra::{Vector4, Vector6};

/// Iteration limit of Algorithm 1.
pub const MAX_ITERATIONS: u32 = 10;

/// Outcome of Algorithm 1.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct InitReport {
    /// `z(t0)`, m.
    pub z_m: f64,
    /// Passes through the loop (lines 5–9).
    pub iterations: u32,
    /// Passes of the reduced-model run that gave the full model's line-3 guess (0 for the
    /// reduced model), see the module doc.
    pub start_iterations: u32,
    /// Closed contacts at `z(t0)` (bit `i`).
    pub active_mask: u32,
    /// `m g − Σ_{i∈N_C} k (−Δz_i)`, N.
    pub residual_n: f64,
    /// The active set became stationary within [`MAX_ITERATIONS`].
    pub converged: bool,
}

/// Algorithm 1 for contacts with `Δz_i = z + offsets[i]`, all of stiffness `k`.
pub fn algorithm1(offsets: &[f64], k: f64, mg: f64, z_start: f64) -> InitReport {
    let mask_at = |z: f64| offsets.iter().enumerate().filter(|(_, c)| z + *c < 0.0).fold(0u32, |m, (i, _)| m | (1 << i));
    let mut z = z_start;
    let mut nc: Option<u32> = None;
    let mut rep = InitReport::default();
    loop {
        let last = nc;
        let mut active = mask_at(z);
        if active == 0 {
            // Nothing touches: bring the lowest contact down to the ground.
            let (i, cmin) = offsets.iter().enumerate().fold((0, f64::INFINITY), |a, (i, c)| if *c < a.1 { (i, *c) } else { a });
            if !cmin.is_finite() {
                break;
            }
            active = 1 << i;
        }
        nc = Some(active);
        let (mut n, mut sum_c) = (0.0, 0.0);
        for (i, c) in offsets.iter().enumerate() {
            if active & (1 << i) != 0 {
                n += 1.0;
                sum_c += c;
            }
        }
        z = -(mg + k * sum_c) / (k * n);
        rep.iterations += 1;
        if nc == last {
            rep.converged = true;
            break;
        }
        if rep.iterations >= MAX_ITERATIONS {
            break;
        }
    }
    rep.z_m = z;
    rep.active_mask = mask_at(z);
    let mut f = 0.0;
    for (i, c) in offsets.iter().enumerate() {
        if rep.active_mask & (1 << i) != 0 {
            f += -k * (z + c);
        }
    }
    rep.residual_n = mg - f;
    rep
}

/// Initial state `[z, φ, ż, φ̇]` of the reduced model by Algorithm 1 with (4.34).
pub fn init_reduced(model: &ReducedModel, s: &PlanarSample, phi: f64, phid: f64) -> (Vector4<f64>, InitReport) {
    let p = model.params();
    let k = model.contact_stiffness_n_per_m();
    let mg = p.total_mass_kg * p.gravity_m_per_s2;
    let offsets = [model.contact_offset(s, 0, phi), model.contact_offset(s, 1, phi)];
    let rep = algorithm1(&offsets, k, mg, p.ground_height_m - mg / (2.0 * k));
    (Vector4::new(rep.z_m, phi, 0.0, phid), rep)
}

/// Initial state `[z, φ, ż, φ̇, α1, α2]` of the full model by Algorithm 1 with (4.33), line 3
/// from the reduced model's solution (module doc); `α(t0) = α_d`.
pub fn init_full(model: &FullModel, s: &PlanarSample, phi: f64, phid: f64) -> (Vector6<f64>, InitReport) {
    let p = model.params();
    let k = p.contact_stiffness_n_per_m;
    let mg = p.total_mass_kg * p.gravity_m_per_s2;
    let alpha = [p.alpha_d_rad; 2];
    let offsets: [f64; 4] = std::array::from_fn(|i| model.contact_offset(s, i, phi, alpha));
    // Line 3 from the reduced model's equilibrium on the foot centres (module doc).
    let (sn, c) = phi.sin_cos();
    let centres: [f64; 2] = std::array::from_fn(|f| -s.feet[f].x * sn + s.feet[f].z * c - p.ground_height_m);
    let start = algorithm1(&centres, 2.0 * k, mg, p.ground_height_m - mg / (4.0 * k));
    let mut rep = algorithm1(&offsets, k, mg, start.z_m);
    rep.start_iterations = start.iterations;
    (Vector6::new(rep.z_m, phi, 0.0, phid, alpha[0], alpha[1]), rep)
}
