//! Baselines: the linear inverted pendulum (4.5) and the PD-controlled, saturated LIPM (4.35).
//!
//! State `[x_c, ẋ_c]`: the CoG's horizontal coordinate in the frame `T`. Both are written
//! about the reference point of `T_id` (the ρ-weighted foot point `c̄`, where the thesis puts
//! the frame origin, "the force acting point"):
//!
//! ```text
//! ẍ_c = g/z_c (x_c − c̄) + T/(m z_c),   T = T_id                                          (4.5)
//! T = sat_[T_min, T_max](T_id + K_p,x (x_c,id − x_c) + K_d,x (ẋ_c,id − ẋ_c))               (4.35)
//! ```
//!
//! with the planned CoG height `z_c(t)`. "The same control gains and saturation limits" as
//! (4.20): the inclination gains map to CoG gains through `x_c − x_c,id ≈ z_c φ`, i.e.
//! `K_p,x = K_p / z_c`, `K_d,x = K_d / z_c`. The equivalent inclination reported (fall
//! detection, comparisons) is `φ = (x_c − x_c,id)/z_c`; [`Lipm::initial_state`] maps a measured
//! `φ(t0)`, `φ̇(t0)` the other way (Figure 4.3: "the pendulum state is initialized with the
//! measurements of φx(t0), φ̇x(t0)").

use super::input::{PlanarSample, PredictionInput};
use super::integrate::{InputGrid, OdeSystem};
use super::params::ModelParams;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Which baseline.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum LipmVariant {
    /// (4.5): the ideal moment only.
    #[default]
    Plain,
    /// (4.35): saturated PD feedback on the CoG.
    PdSaturated,
}

/// A LIPM baseline.
#[derive(Clone, Debug)]
pub struct Lipm {
    p: ModelParams,
    pub variant: LipmVariant,
}

impl Lipm {
    pub fn new(p: ModelParams, variant: LipmVariant) -> Result<Self, String> {
        p.validate()?;
        Ok(Lipm { p, variant })
    }

    fn height(s: &PlanarSample) -> f64 {
        s.cog.z.max(0.05)
    }

    /// State for a measured inclination `φ` and rate `φ̇` at the sample `s`.
    pub fn initial_state(&self, s: &PlanarSample, phi: f64, phid: f64) -> Vector2<f64> {
        let zc = Self::height(s);
        Vector2::new(s.cog.x + zc * phi.sin(), s.cog.xd + zc * phid * phi.cos())
    }

    /// The contact moment `T` of (4.5) resp. (4.35), N·m.
    #[inline]
    pub fn torque(&self, s: &PlanarSample, x: &Vector2<f64>) -> f64 {
        match self.variant {
            LipmVariant::Plain => s.t_id_nm,
            LipmVariant::PdSaturated => {
                let zc = Self::height(s);
                let t = s.t_id_nm + self.p.kp_nm_per_rad / zc * (s.cog.x - x[0]) + self.p.kd_nms_per_rad / zc * (s.cog.xd - x[1]);
                t.max(s.t_min_nm).min(s.t_max_nm)
            }
        }
    }

    /// `[ẋ_c, ẍ_c]`.
    #[inline]
    pub fn derivative(&self, s: &PlanarSample, x: &Vector2<f64>) -> Vector2<f64> {
        let zc = Self::height(s);
        let g = self.p.gravity_m_per_s2;
        Vector2::new(x[1], g / zc * (x[0] - s.cbar_m) + self.torque(s, x) / (self.p.total_mass_kg * zc))
    }

    /// Equivalent inclination `(x_c − x_c,id)/z_c`, rad.
    pub fn inclination(&self, s: &PlanarSample, x: &Vector2<f64>) -> f64 {
        (x[0] - s.cog.x) / Self::height(s)
    }

    /// The baseline driven by `input`.
    pub fn system<'a>(&'a self, input: &'a PredictionInput) -> LipmSystem<'a> {
        LipmSystem { model: self, input }
    }
}

/// [`Lipm`] + [`PredictionInput`] as an ODE (the contact mask is always "closed": the
/// pendulum has no unilateral contact).
pub struct LipmSystem<'a> {
    pub model: &'a Lipm,
    pub input: &'a PredictionInput,
}

impl OdeSystem<2> for LipmSystem<'_> {
    #[inline]
    fn eval(&self, t_s: f64, x: &Vector2<f64>) -> (Vector2<f64>, u32) {
        (self.input.with(t_s, |s| self.model.derivative(s, x)), 1)
    }
    #[inline]
    fn inclination(&self, t_s: f64, x: &Vector2<f64>) -> f64 {
        self.input.with(t_s, |s| self.model.inclination(s, x))
    }
    #[inline]
    fn input_grid(&self) -> Option<InputGrid> {
        self.input.grid()
    }
    #[inline]
    fn eval_on_grid(&self, i: usize, _t_s: f64, x: &Vector2<f64>) -> (Vector2<f64>, u32) {
        (self.model.derivative(&self.input.samples[i], x), 1)
    }
    #[inline]
    fn inclination_on_grid(&self, i: usize, _t_s: f64, x: &Vector2<f64>) -> f64 {
        self.model.inclination(&self.input.samples[i], x)
    }
}
