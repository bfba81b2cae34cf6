//! Leg odometry for the model-based estimators (plain Rust, no block): sole points and CoG in
//! world coordinates from the joint encoders and the IMU inclination, thesis section 5.4,
//! eqs. (5.33)–(5.34), under the thesis's kinematic assumption "that the stance foot doesn't
//! slip and the measured inclination errors from the IMU result from a rotation about the
//! middle of the stance foot".
//!
//! ```text
//! q_J = θ / i,  q̇_J = θ̇ / i                                  (gear ratios of Table 3.1)
//! FK with the upper body upright at the origin (planning frame T):  s_T,i (soles), c_T (CoG)
//! r_T = c_T − s_T,st,   ṙ_T = (J_G − J_s,st,lin)_{joints} q̇_J      (CoG rel. to the stance sole)
//! A_IT = R(φx, φy) = Ry(−φx) Rx(asin(sin φy / cos φx))            (inclination convention (3.9)–(3.10))
//! ⁰r_c = p_st + A_IT r_T                                          (5.33)
//! ⁰ṙ_c = (∂A_IT/∂φx φ̇x + ∂A_IT/∂φy φ̇y) r_T + A_IT ṙ_T            (5.34)
//! ⁰s_i = p_st + A_IT (s_T,i − s_T,st)
//! ```
//!
//! The stance foot is the one with the larger measured vertical force. Its sole point
//! `p_st` (the "anchor", world, `z = 0`) is fixed while it is the stance foot; when the other
//! foot takes over, the anchor moves to that foot's current estimated position
//! `p_st + A_IT (s_T,new − s_T,old)` with `z = 0`, so the world CoG is continuous across the
//! switch. The heading is not measured by the inclinations: [`LegOdometry::update_at_heading`]
//! takes the planned heading `ψ` (and its rate) and rotates the heading-frame results into the
//! planning frame's axes (`⁰r_c = p_st + R_z(ψ) A_IT r_T`); [`LegOdometry::update`] is the
//! same at `ψ = 0` (the robot facing `x`). `∂A_IT/∂φ` is a central difference (step 1e-6 rad).
//! All buffers are allocated at construction.
//!
//! Frames of [`OdometrySample`]: `soles_m`, `cog_m`, `cog_velocity_m_per_s`, `cog_upright_m`:
//! world, axes of the planning frame `P`, origin the first stance sole (not `P`'s origin);
//! `cog_t_m`, `cog_t_velocity_m_per_s`, `dcog_dphi_m`: heading frame `H` (upper body upright,
//! heading 0), in which `φx`, `φy` (body frame) act.

use crate::local::JointVector;
use crate::local::ik::{body_rotation, gear_ratio};
use crate::model::{Configuration, FrameId, Kinematics, Model};
use nalgebra::{Matrix3, Matrix3xX, Matrix6xX, Vector2, Vector3};

/// One odometry result (world coordinates unless noted).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OdometrySample {
    /// Sole reference points `[right, left]`, m.
    pub soles_m: [Vector3<f64>; 2],
    /// CoG `⁰r_c` (5.33), m.
    pub cog_m: Vector3<f64>,
    /// CoG velocity `⁰ṙ_c` (5.34), m/s.
    pub cog_velocity_m_per_s: Vector3<f64>,
    /// CoG relative to the stance sole in the planning frame, `r_T`, m.
    pub cog_t_m: Vector3<f64>,
    /// `ṙ_T`, m/s.
    pub cog_t_velocity_m_per_s: Vector3<f64>,
    /// The CoG world position if the body were upright (`p_st + r_T`), m.
    pub cog_upright_m: Vector3<f64>,
    /// Sensitivities `[∂x_c/∂φx, ∂y_c/∂φy]` of (5.33) in the heading frame (≈ −CoG height),
    /// m/rad.
    pub dcog_dphi_m: Vector2<f64>,
    /// Stance foot (0 right, 1 left).
    pub stance: usize,
}

/// Leg odometry of section 5.4 (module doc).
#[derive(Debug, Clone)]
pub struct LegOdometry {
    model: Model,
    kin: Kinematics,
    q: Configuration,
    gear: JointVector,
    soles: [FrameId; 2],
    jac_g: Matrix3xX<f64>,
    jac_s: Matrix6xX<f64>,
    stance: usize,
    anchor: Vector3<f64>,
    started: bool,
}

impl LegOdometry {
    /// Builds the odometry for a 24-joint LOLA model with `r_sole`/`l_sole` frames.
    pub fn new(model: Model) -> Result<Self, String> {
        if model.n_joints() != 24 {
            return Err(format!("leg odometry needs the 24-joint LOLA model, found {} joints", model.n_joints()));
        }
        let soles = [model.frame_id("r_sole").map_err(|e| e.to_string())?, model.frame_id("l_sole").map_err(|e| e.to_string())?];
        let mut gear = JointVector::zeros();
        for (k, j) in model.joints().iter().enumerate() {
            gear[k] = gear_ratio(&j.name);
        }
        let nv = model.nv();
        Ok(LegOdometry {
            kin: Kinematics::new(&model),
            q: Configuration::zero(&model),
            gear,
            soles,
            jac_g: Matrix3xX::zeros(nv),
            jac_s: Matrix6xX::zeros(nv),
            stance: 0,
            anchor: Vector3::zeros(),
            started: false,
            model,
        })
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Gear ratios `i` (θ = i q) in URDF joint order.
    pub fn gear_ratios(&self) -> &JointVector {
        &self.gear
    }

    /// Forgets the stance foot and the anchor.
    pub fn reset(&mut self) {
        self.started = false;
        self.stance = 0;
        self.anchor = Vector3::zeros();
    }

    /// One update from motor angles/rates, the measured inclination and its rate, and the
    /// measured vertical foot forces `[right, left]`, at heading 0 ([`update_at_heading`]
    /// with `ψ = ψ̇ = 0`: the robot faces the planning frame's `x`). `None` if an input or the
    /// result is not finite (the state is then unchanged).
    ///
    /// [`update_at_heading`]: Self::update_at_heading
    pub fn update(
        &mut self,
        theta: &JointVector,
        theta_dot: &JointVector,
        incl: &Vector2<f64>,
        incl_rate: &Vector2<f64>,
        fz: [f64; 2],
    ) -> Option<OdometrySample> {
        self.update_at_heading(theta, theta_dot, incl, incl_rate, fz, 0.0, 0.0)
    }

    /// [`update`](Self::update) with the upper body's heading `ψ` in the planning frame and
    /// its rate `ψ̇` (the planned ones: the inclinations do not measure the heading). The
    /// world-aligned results (`soles_m`, `cog_m`, `cog_velocity_m_per_s`, `cog_upright_m`) are
    /// rotated by `ψ` (`A_IT` of (5.33) with the heading, `R_z(ψ) A_IT(φ)`), the velocity gets
    /// the heading rate's `ψ̇ e_z × (⁰r_c − p_st)`; `cog_t_*` and `dcog_dphi_m` stay in the
    /// heading frame. Bitwise [`update`](Self::update) at `ψ = ψ̇ = 0`.
    #[allow(clippy::too_many_arguments)]
    pub fn update_at_heading(
        &mut self,
        theta: &JointVector,
        theta_dot: &JointVector,
        incl: &Vector2<f64>,
        incl_rate: &Vector2<f64>,
        fz: [f64; 2],
        heading_rad: f64,
        heading_rate_rad_per_s: f64,
    ) -> Option<OdometrySample> {
        let finite = theta
            .iter()
            .chain(theta_dot.iter())
            .chain(incl.iter())
            .chain(incl_rate.iter())
            .chain(fz.iter())
            .chain([heading_rad, heading_rate_rad_per_s].iter())
            .all(|x| x.is_finite());
        if !finite {
            return None;
        }
        // Heading frame H (upper body upright, heading 0) → planning-frame-aligned world.
        let (hs, hc) = heading_rad.sin_cos();
        let yaw = |v: Vector3<f64>| Vector3::new(hc * v.x - hs * v.y, hs * v.x + hc * v.y, v.z);
        for k in 0..24 {
            self.q.joints[k] = theta[k] / self.gear[k];
        }
        self.kin.update(&self.model, &self.q).ok()?;
        let s = [self.kin.frame_position(self.soles[0]), self.kin.frame_position(self.soles[1])];
        let c = self.kin.com();
        let new_stance = if fz[1] > fz[0] { 1 } else { 0 };
        let r = body_rotation(incl.x, incl.y, 0.0).into_inner();
        if !self.started {
            self.stance = new_stance;
            self.anchor = Vector3::zeros();
            self.started = true;
        } else if new_stance != self.stance {
            let mut a = self.anchor + yaw(r * (s[new_stance] - s[self.stance]));
            a.z = 0.0;
            self.anchor = a;
            self.stance = new_stance;
        }
        let st = self.stance;
        self.kin.com_jacobian(&self.model, &mut self.jac_g).ok()?;
        self.kin.frame_jacobian(&self.model, self.soles[st], &mut self.jac_s).ok()?;
        let mut rd_t = Vector3::zeros();
        for k in 0..24 {
            let qd = theta_dot[k] / self.gear[k];
            for i in 0..3 {
                rd_t[i] += (self.jac_g[(i, 6 + k)] - self.jac_s[(3 + i, 6 + k)]) * qd;
            }
        }
        let r_t = c - s[st];
        const H: f64 = 1e-6;
        let d_dx: Matrix3<f64> =
            (body_rotation(incl.x + H, incl.y, 0.0).into_inner() - body_rotation(incl.x - H, incl.y, 0.0).into_inner()) / (2.0 * H);
        let d_dy: Matrix3<f64> =
            (body_rotation(incl.x, incl.y + H, 0.0).into_inner() - body_rotation(incl.x, incl.y - H, 0.0).into_inner()) / (2.0 * H);
        let gx = d_dx * r_t;
        let gy = d_dy * r_t;
        let rel = yaw(r * r_t);
        let mut vel = yaw(gx * incl_rate.x + gy * incl_rate.y + r * rd_t);
        if heading_rate_rad_per_s != 0.0 {
            vel += Vector3::new(-heading_rate_rad_per_s * rel.y, heading_rate_rad_per_s * rel.x, 0.0);
        }
        let out = OdometrySample {
            soles_m: [self.anchor + yaw(r * (s[0] - s[st])), self.anchor + yaw(r * (s[1] - s[st]))],
            cog_m: self.anchor + rel,
            cog_velocity_m_per_s: vel,
            cog_t_m: r_t,
            cog_t_velocity_m_per_s: rd_t,
            cog_upright_m: self.anchor + yaw(r_t),
            dcog_dphi_m: Vector2::new(gx.x, gy.y),
            stance: st,
        };
        let ok =
            out.cog_m.iter().chain(out.cog_velocity_m_per_s.iter()).chain(out.soles_m.iter().flat_map(|v| v.iter())).all(|x| x.is_finite());
        ok.then_some(out)
    }
}
