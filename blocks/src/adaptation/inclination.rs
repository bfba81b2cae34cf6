//! Predictive inclination compensation (thesis 6.4.3, (6.27)–(6.31)): final swing-foot
//! orientation `Δc_φx`, `Δc_φy` and height `Δz_sw`, and the stance-height rule (6.30), from
//! the inclination *predicted* at the end of the current step `t1` (not the current one).
//!
//! ```text
//! ΔA    = A_IT,id · A_TI(φ̂(t1))                                    (6.27)
//! Δc_φx = e_zᵀ ΔA e_x,   Δc_φy = e_zᵀ ΔA e_y                        (6.28), (6.29)
//! Δz_st = 0 if |Δz_sw,last| < Δz_min, else ½ Δz_sw,last             (6.30)
//! Δz_sw = e_zᵀ ΔA [L_x,id + ΔL_x, L_y,id + ΔL_y, 0]ᵀ + Δz_st        (6.31)
//! ```
//!
//! `A_IT` (world ← robot frame) is built from the inclinations `[φx, φy]` in the local
//! stabilisation's convention (`φx = asin R_20`, `φy = asin R_21`, `local::ik::body_rotation`
//! with zero heading); `L_id` is the ideal landing point of the swing foot relative to the
//! stance foot in the frame `T` of the current step. Resolved ambiguity: (6.30) compares the
//! magnitude `|Δz_sw,last|` (a lowered foot is brought back just as a raised one).
//!
//! To first order `Δz_sw ≈ −φx (L_x + ΔL_x) − φy (L_y + ΔL_y)`: a robot inclined forward
//! (`φx < 0`) lowers the point ahead of the stance foot, so the swing foot is raised in `T`
//! to land on the ground rather than below it; the foot is tilted back by the same angle.
//!
//! The thesis's `Δc_φx`, `Δc_φy` are entries of the third *row* of `ΔA`; a sole level in the
//! world needs the third *column* (the two agree to first order in `φ`, so the compensated
//! sole is level up to `O(φ²)`, tested below).
//!
//! In the task space `w` the foot orientation relative to the upper body is `(roll, pitch,
//! yaw)` with `R = R_z(yaw) R_y(pitch) R_x(roll)` (`local::ik`); a target `R_TF` with
//! `e_zᵀ R e_x = Δc_φx`, `e_zᵀ R e_y = Δc_φy` is `pitch = −asin Δc_φx`,
//! `roll = asin(Δc_φy / cos pitch)` ([`foot_roll_pitch`]).

use crate::local::ik::body_rotation;
use nalgebra::Vector3;

/// The geometric part of Γ: orientation and the swing height without `Δz_st`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Compensation {
    pub dc_phi_x: f64,
    pub dc_phi_y: f64,
    /// `e_zᵀ ΔA [L_id + ΔL, 0]` of (6.31), m (add `Δz_st`).
    pub dz_sw_geometric_m: f64,
}

/// (6.27)–(6.29) and the first term of (6.31). `phi_hat`, `phi_id`: `[φx, φy]` (stabilisation
/// convention) predicted at `t1` and planned; `l_id_m`, `dl_m`: ideal step `[L_x, L_y]` and
/// its modification `[ΔL_x, ΔL_y]` in `T`, m.
pub fn compensation(phi_hat: [f64; 2], phi_id: [f64; 2], l_id_m: [f64; 2], dl_m: [f64; 2]) -> Compensation {
    let a_it = body_rotation(phi_hat[0], phi_hat[1], 0.0);
    let a_it_id = body_rotation(phi_id[0], phi_id[1], 0.0);
    let da = a_it_id.matrix() * a_it.matrix().transpose();
    let row = Vector3::new(da[(2, 0)], da[(2, 1)], da[(2, 2)]);
    let l = Vector3::new(l_id_m[0] + dl_m[0], l_id_m[1] + dl_m[1], 0.0);
    Compensation { dc_phi_x: da[(2, 0)], dc_phi_y: da[(2, 1)], dz_sw_geometric_m: row.dot(&l) }
}

/// Stance-height rule (6.30) (magnitude compared, module doc).
pub fn stance_height(dz_sw_last_m: f64, dz_min_m: f64) -> f64 {
    if !dz_sw_last_m.is_finite() || dz_sw_last_m.abs() < dz_min_m { 0.0 } else { 0.5 * dz_sw_last_m }
}

/// Foot `(roll, pitch)` relative to the upper body whose rotation has `e_zᵀ R e_x = dc_phi_x`
/// and `e_zᵀ R e_y = dc_phi_y` (module doc), rad.
pub fn foot_roll_pitch(dc_phi_x: f64, dc_phi_y: f64) -> (f64, f64) {
    let pitch = -dc_phi_x.clamp(-1.0, 1.0).asin();
    let c = pitch.cos();
    let roll = (dc_phi_y / if c.abs() > 1e-9 { c } else { 1e-9 }).clamp(-1.0, 1.0).asin();
    (roll, pitch)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn the_compensated_foot_lands_level_on_the_ground() {
        // The robot frame T is rotated by the predicted inclination about the stance foot
        // (origin, on the ground). The swing foot planned at L (z = 0 in T) with the
        // compensation must end at world height ≈ 0 and with a vertical sole normal.
        for phi in [[0.05, 0.0], [0.0, -0.04], [-0.03, 0.06]] {
            let a_it = body_rotation(phi[0], phi[1], 0.0);
            let l = [0.3, 0.2];
            let c = compensation(phi, [0.0, 0.0], l, [0.05, -0.02]);
            let p_t = Vector3::new(0.35, 0.18, c.dz_sw_geometric_m);
            let world = a_it * p_t;
            // Second order in φ (the horizontal position moves by O(φ²) too).
            assert!(world.z.abs() < 0.4 * (phi[0].powi(2) + phi[1].powi(2)) + 1e-12, "{phi:?}: z = {}", world.z);
            let (roll, pitch) = foot_roll_pitch(c.dc_phi_x, c.dc_phi_y);
            let r_tf = Rotation3::from_euler_angles(roll, pitch, 0.0);
            let n = (a_it * r_tf) * Vector3::z();
            // (6.28)/(6.29) take a row of ΔA where a level sole needs its column: equal to
            // first order, so the sole is level up to O(φ²).
            let eps = phi[0].powi(2) + phi[1].powi(2);
            assert!(n.x.abs() < eps && n.y.abs() < eps, "{phi:?}: sole normal {n:?}");
            eprintln!(
                "phi {phi:?}: dc = ({:.4}, {:.4}), dz_sw = {:.4} m, world z = {:.2e}",
                c.dc_phi_x, c.dc_phi_y, c.dz_sw_geometric_m, world.z
            );
        }
    }

    #[test]
    fn forward_inclination_raises_a_foot_ahead() {
        // φx < 0 is a forward inclination (stabilisation convention).
        let c = compensation([-0.05, 0.0], [0.0, 0.0], [0.3, 0.0], [0.0, 0.0]);
        assert!(c.dz_sw_geometric_m > 0.014 && c.dz_sw_geometric_m < 0.016, "{c:?}");
    }

    #[test]
    fn stance_height_rule() {
        assert_eq!(stance_height(0.004, 0.005), 0.0);
        assert_eq!(stance_height(-0.004, 0.005), 0.0);
        assert_eq!(stance_height(0.012, 0.005), 0.006);
        assert_eq!(stance_height(-0.012, 0.005), -0.006);
        assert_eq!(stance_height(f64::NAN, 0.005), 0.0);
    }
}
