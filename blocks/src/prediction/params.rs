//! Parameters shared by the prediction models of section 4.3 and the LIPM baselines.

use super::input::{Plane, SoleSpan};
use crate::local::StabilizationGains;
use serde::{Deserialize, Serialize};

/// Centre of the simulated robot's sole ahead of the ankle axis, m: the sole reaches from
/// 0.08 m behind to 0.16 m in front of it (graphs/robots/lola.urdf).
pub const SOLE_CENTRE_X_M: f64 = 0.04;

/// Physical and control parameters of the planar models (4.14)–(4.24) and (4.5)/(4.35).
///
/// Thesis values: masses (60 kg total, feet `m_f = 0.05 m` = 3 kg, Figure 4.16), contact
/// stiffness `k_c = 1.5·10⁵ N/m` per contact (4.3.6). Estimates (the thesis gives no number):
/// contact damping, mean inertia `Θ`, gains `K_p`, `K_d` (taken from the running local
/// stabilisation's defaults, `local::stabilization`, [`ModelParams::with_stabilization`]), force/position control gains `K_λ`, `K_x`, foot length/width.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelParams {
    /// Total mass `m`, kg (thesis 3.2.1: ≈ 60 kg).
    pub total_mass_kg: f64,
    /// Point mass of each foot `m_f`, kg (Figure 4.16: `0.05 m`); the body mass is
    /// `m − 2 m_f`.
    pub foot_mass_kg: f64,
    /// Constant mean rotational inertia `Θ_yy` (resp. `Θ_xx`) of the multibody system, kg·m²
    /// (estimate).
    pub inertia_kg_m2: f64,
    pub gravity_m_per_s2: f64,
    /// `k_c` of one toe/heel contact of the full model, N/m (4.3.6: 1.5·10⁵); the reduced
    /// model uses `k_rc = 2 k_c` (4.3.3).
    pub contact_stiffness_n_per_m: f64,
    /// `d_c` of one contact of the full model, N·s/m (estimate; the reduced model: `2 d_c`).
    pub contact_damping_ns_per_m: f64,
    /// Unstressed spring length `z_0`: the ground height in the frame `T`, m.
    pub ground_height_m: f64,
    /// Foot extent `l` in the plane (sole length sagittal, sole width lateral), m (as
    /// `PatternParams::sole_length_m/sole_width_m`; the simulated robot's sole, lola.urdf).
    pub foot_length_m: f64,
    /// Offset `c` of the sole's centre from the foot's reference point (the point the plan
    /// places: the ankle axis projected onto the sole) along `+h`, m. The sole reaches from
    /// `c − l/2` to `c + l/2`: it bounds the centre of pressure, hence the saturation limits
    /// `[T_min, T_max]` of (4.16)/(4.20) ([`SoleSpan`]), and carries the heel/toe contacts of
    /// the full model (4.10).
    /// Chapter 4 centres the foot on its reference point (`c = 0`); the robot's sole
    /// (graphs/robots/lola.urdf) reaches from 0.08 m behind the ankle to 0.16 m in front of it,
    /// so `c = 0.04` m sagittal and 0 lateral (the sole is centred under the ankle). With `c = 0`
    /// the model counts on 4 cm of heel that is not there: after a 20 N s push from behind the
    /// robot rebounds onto its heels, the model predicts that the heels hold it, Problem A
    /// takes no step back and the robot falls backwards (docs/robustness.md, class 3).
    pub sole_centre_m: f64,
    /// `K_p` of (4.16), N·m/rad (estimate).
    pub kp_nm_per_rad: f64,
    /// `K_d` of (4.16), N·m·s/rad (estimate).
    pub kd_nms_per_rad: f64,
    /// `K_λ` of the force control (4.17)/(4.18), 1/s (estimate, as the local force control).
    pub k_force_per_s: f64,
    /// `K_x` of the swing-foot position control in (4.18), 1/s (estimate).
    pub k_position_per_s: f64,
    /// Desired foot angle `α_d` relative to `T`, rad (feet planned parallel to the body frame).
    pub alpha_d_rad: f64,
    /// The saturation of the stabilisation torque (4.16)/(4.20): `Hard` (the default, as
    /// printed) or the smooth inverse-tangent approximation (4.45) that the analytic gradients
    /// ([`gradient`](super::gradient)) need to be the derivative of what is integrated.
    pub saturation: Saturation,
}

/// The saturation `sat_[T_min, T_max](u)` of the stabilisation torque.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Saturation {
    /// `min(max(u, T_min), T_max)` ((4.16), (4.20)).
    #[default]
    Hard,
    /// (4.45): `c + (T_max − T_min)/π · atan(κ (u − c))` with `c = (T_min + T_max)/2`, slope
    /// `κ (T_max − T_min)/π` at the centre, `kappa_per_nm` = κ in 1/(N·m) (the thesis gives no
    /// value). Deviation: the printed (4.45) takes `atan(κ u)`, which maps `u = 0` to the centre
    /// `c`; with the asymmetric limits of double support (`c ≠ 0`, up to ±90 N·m here) that is a
    /// bias torque at zero error, so the argument is taken relative to `c`. Both agree when
    /// `T_min = −T_max` (single support: the limits are symmetric about the stance foot).
    Smooth { kappa_per_nm: f64 },
}

impl Saturation {
    /// `sat(u)` and its slope `d sat / d u` (hard: 1 strictly inside the limits, else 0).
    #[inline]
    pub fn eval(self, u: f64, lo: f64, hi: f64) -> (f64, f64) {
        match self {
            Saturation::Hard => (u.max(lo).min(hi), if u > lo && u < hi { 1.0 } else { 0.0 }),
            Saturation::Smooth { kappa_per_nm } => {
                let w = hi - lo;
                let c = 0.5 * (lo + hi);
                if w <= 0.0 {
                    return (c, 0.0);
                }
                let a = kappa_per_nm * (u - c);
                (c + w * std::f64::consts::FRAC_1_PI * a.atan(), w * std::f64::consts::FRAC_1_PI * kappa_per_nm / (1.0 + a * a))
            }
        }
    }

    /// `sat(u)` alone.
    #[inline]
    pub fn apply(self, u: f64, lo: f64, hi: f64) -> f64 {
        match self {
            Saturation::Hard => u.max(lo).min(hi),
            Saturation::Smooth { .. } => self.eval(u, lo, hi).0,
        }
    }
}

impl Default for ModelParams {
    /// The sagittal plane's parameters; `K_p`, `K_d` are the running stabilisation's sagittal
    /// gains `K_p,y`, `K_d,y` ([`StabilizationGains::default`]).
    fn default() -> Self {
        let g = StabilizationGains::default();
        ModelParams {
            total_mass_kg: 60.0,
            foot_mass_kg: 3.0,
            inertia_kg_m2: 4.0,
            gravity_m_per_s2: 9.81,
            contact_stiffness_n_per_m: 1.5e5,
            contact_damping_ns_per_m: 1000.0,
            ground_height_m: 0.0,
            foot_length_m: 0.24,
            sole_centre_m: SOLE_CENTRE_X_M,
            kp_nm_per_rad: g.kp_y_nm_per_rad,
            kd_nms_per_rad: g.kd_y_nms_per_rad,
            k_force_per_s: 20.0,
            k_position_per_s: 20.0,
            alpha_d_rad: 0.0,
            saturation: Saturation::Hard,
        }
    }
}

impl ModelParams {
    /// Defaults for a plane: sagittal as [`Default`]; lateral with the sole width (0.11 m) as
    /// foot extent, centred under the ankle. The stabilisation gains are those of the `InertialStabilization` block that
    /// runs ([`StabilizationGains::default`], see [`with_stabilization`](Self::with_stabilization)):
    /// sagittal `K_p,y = 2000`, `K_d,y = 300`, lateral `K_p,x = 1500`, `K_d,x = 300`.
    pub fn for_plane(plane: Plane) -> Self {
        let p = match plane {
            Plane::Sagittal => Self::default(),
            Plane::Lateral => ModelParams { foot_length_m: 0.11, sole_centre_m: 0.0, ..Self::default() },
        };
        p.with_stabilization(plane, &StabilizationGains::default())
    }

    /// `K_p`, `K_d` of (4.16)/(4.20) from the gains of the stabilisation (3.1) for `plane`.
    /// (3.1): `T_y,stab = K_p,y (φx − φx,d) + …` — the inclination `φx` in the x–z plane is
    /// stabilised by the moment about `y` with `K_p,y`, `K_d,y` (sagittal); `φy` (y–z plane) by
    /// the moment about `x` with `K_p,x`, `K_d,x` (lateral). The signs of (3.1) are the
    /// stabilisation's inclination convention; in the model's convention (`φ = −φx`, resp.
    /// `−φy`, [`Plane::model_angle`]) both read `K_p Δφ + K_d Δφ̇` as in (4.16).
    pub fn with_stabilization(self, plane: Plane, g: &StabilizationGains) -> Self {
        let (kp, kd) = match plane {
            Plane::Sagittal => (g.kp_y_nm_per_rad, g.kd_y_nms_per_rad),
            Plane::Lateral => (g.kp_x_nm_per_rad, g.kd_x_nms_per_rad),
        };
        ModelParams { kp_nm_per_rad: kp, kd_nms_per_rad: kd, ..self }
    }

    /// The sole's extent along `+h` relative to the foot's reference point.
    pub fn sole(&self) -> SoleSpan {
        SoleSpan::new(self.foot_length_m, self.sole_centre_m)
    }

    /// Body mass `m_b = m − 2 m_f`, kg.
    pub fn body_mass_kg(&self) -> f64 {
        self.total_mass_kg - 2.0 * self.foot_mass_kg
    }

    /// Checks that every value is finite and in range.
    pub fn validate(&self) -> Result<(), String> {
        let nonneg = [
            ("foot_mass_kg", self.foot_mass_kg),
            ("inertia_kg_m2", self.inertia_kg_m2),
            ("gravity_m_per_s2", self.gravity_m_per_s2),
            ("contact_stiffness_n_per_m", self.contact_stiffness_n_per_m),
            ("contact_damping_ns_per_m", self.contact_damping_ns_per_m),
            ("foot_length_m", self.foot_length_m),
            ("kp_nm_per_rad", self.kp_nm_per_rad),
            ("kd_nms_per_rad", self.kd_nms_per_rad),
            ("k_force_per_s", self.k_force_per_s),
            ("k_position_per_s", self.k_position_per_s),
        ];
        for (n, v) in nonneg {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("{n} must be finite and >= 0, found {v}"));
            }
        }
        for (n, v) in [("ground_height_m", self.ground_height_m), ("alpha_d_rad", self.alpha_d_rad)] {
            if !v.is_finite() {
                return Err(format!("{n} must be finite, found {v}"));
            }
        }
        if !(self.sole_centre_m.is_finite() && self.sole_centre_m.abs() < 0.5 * self.foot_length_m) {
            return Err(format!(
                "sole_centre_m: expected a finite offset within half the foot length ({} m), so that the foot's reference point lies on the sole; found {}",
                0.5 * self.foot_length_m,
                self.sole_centre_m
            ));
        }
        if let Saturation::Smooth { kappa_per_nm } = self.saturation
            && !(kappa_per_nm.is_finite() && kappa_per_nm > 0.0)
        {
            return Err(format!("saturation: Smooth(kappa_per_nm) must be finite and > 0, found {kappa_per_nm}"));
        }
        if !(self.total_mass_kg.is_finite() && self.total_mass_kg > 0.0) {
            return Err(format!("total_mass_kg must be finite and > 0, found {}", self.total_mass_kg));
        }
        if self.body_mass_kg() <= 0.0 {
            return Err(format!("foot_mass_kg ({}) must be below half the total mass ({})", self.foot_mass_kg, self.total_mass_kg));
        }
        Ok(())
    }
}
