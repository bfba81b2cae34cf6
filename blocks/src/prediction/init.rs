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

/// Initial state `[z, φ, ż, φ̇, α1, α2]` of the full model by Algorithm 1 with (4.33);
/// `α(t0) = α_d`.
pub fn init_full(model: &FullModel, s: &PlanarSample, phi: f64, phid: f64) -> (Vector6<f64>, InitReport) {
    let p = model.params();
    let k = p.contact_stiffness_n_per_m;
    let mg = p.total_mass_kg * p.gravity_m_per_s2;
    let alpha = [p.alpha_d_rad; 2];
    let offsets: [f64; 4] = std::array::from_fn(|i| model.contact_offset(s, i, phi, alpha));
    let rep = algorithm1(&offsets, k, mg, p.ground_height_m - mg / (4.0 * k));
    (Vector6::new(rep.z_m, phi, 0.0, phid, alpha[0], alpha[1]), rep)
}
