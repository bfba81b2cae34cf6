//! InertialStabilization: stabilising moments and vertical force from the upper-body
//! inclination, thesis eq. (3.1), and their distribution to the feet (section 3.2.3).
//!
//! ```text
//! T_y,stab = K_p,y (φx − φx,d) + K_d,y (φ̇x − φ̇x,d)
//! T_x,stab = K_p,x (φy,d − φy) + K_d,x (φ̇y,d − φ̇y)          (3.1)
//! F_z,stab = K_p,z Δz_CoG + K_d,z Δż_CoG,   Δz_CoG = z_CoG,d − z_CoG,IK
//! λ_mod = λ_d + R_z(ψ) λ_stab,   Λ_mod = [ρ_f1 λ_mod, ρ_f2 λ_mod]
//! ```
//!
//! Frames: the inclinations are body-frame quantities (invariant under a yaw of the robot), so
//! `T_x,stab` and `T_y,stab` are moments about the x and y axes of the heading frame — the
//! planning frame P turned by the planned upper-body heading `ψ = w_d.pos.body_orient_rad.z`
//! (the thesis's frame T of section 3.2.4 "rotates with the robot"). `λ_d`, `λ_mod` and
//! `Λ_mod` are in P, so `λ_stab` is turned by `R_z(ψ)` before it is added. Without that turn
//! a robot facing +y corrected a forward lean with a roll moment: turning on the spot at
//! 0.2 rad per step fell once the heading had passed ≈ 1 rad.
//!
//! Inclination convention: φx, φy are the inclinations of eqs. (3.9)–(3.10),
//! `φx = π/2 − ∠(Ie_z, Te_x)`, `φy = π/2 − ∠(Ie_z, Te_y)` with (3.6)–(3.7); for an upper-body
//! rotation matrix `R` (world ← body) this is `φx = asin(R_20)`, `φy = asin(R_21)`
//! ([`inclinations_from_rotation`]). A forward lean (pitch θ > 0 about +y, the top moves to
//! +x) gives `φx = −θ < 0` and hence, with positive gains, `T_y,stab < 0`: the moment that the
//! ground exerts on the robot about y when the centre of pressure moves forward, which rotates
//! the body back. A lean to the right (roll α > 0 about +x) gives `φy = α > 0` and
//! `T_x,stab < 0`, rotating it back to the left. The moments are about the ρ-weighted foot
//! point of `λ_d` (`ContactWrench::point_m`), so foot `i` carries `ρ_i T` about its own
//! reference point.
//!
//! Gains: the thesis gives no numbers for (3.1). The defaults are estimates for a 60 kg robot
//! with a 0.9 m CoG height (gravity stiffness `m g h ≈ 530 N·m/rad`), chosen in closed loop
//! on the simulated robot (`graphs/walk_in_place.ron`, `walk_forward.ron`, `board.ron`,
//! `push_in_place.ron`): `K_p,x = 1500 N·m/rad`, `K_d,x = 300 N·m·s/rad` (lateral, moment
//! about x), `K_p,y = 2000 N·m/rad`, `K_d,y = 300 N·m·s/rad` (sagittal), `K_p,z = 2000 N/m`,
//! `K_d,z = 200 N·s/m`. The first estimate, `K_p = 1000`, `K_d = 100`, fell walking in place
//! after 6.7 s (the lateral sway diverged); with `K_p,x = 2000` a lateral 10 N s push fell
//! where 1500 stands. Outputs are
//! saturated at `max_torque_nm` (150) and `max_force_n` (200).
//!
//! Ports: inputs `lambda_d` (`gaitflow::ContactWrench`), `rho` (`gaitflow::ForceDistribution`),
//! `w_d` (`gaitflow::TaskSpaceSample`: desired inclination `body_orient_rad[0..2]` and CoG
//! height), `inclination_rad` and `inclination_rate_rad_per_s` (`[φx, φy]`, Vector2, measured,
//! convention above; optional, default upright and at rest), optional `cog_ik_m`, `cog_ik_velocity_m_per_s` (Vector3, CoG of the IK
//! output; only with `cog_feedback: true`, then the block has no direct feedthrough).
//! Outputs `lambda_mod` (`ContactWrench`), `feet` (`gaitflow::FootWrenches`, Λ_mod),
//! `stab` (Vector3 `[T_x, T_y, F_z]` of λ_stab, heading frame) and `fault` (bool: a measurement was not
//! finite; λ_stab is then zero).
//!
//! Inclination sensor fault: the optional input `imu_fault` (bool, default false; wire it from
//! the IMU block's `fault`, e.g. `CanImu.fault`, which is true while the IMU's messages are
//! stale, have counter gaps or report a bad status) says that `inclination_rad` and
//! `inclination_rate_rad_per_s` are not current measurements — a stale sensor's decoder holds
//! its last values, which must not keep driving the moments. While it is true, the weight `s`
//! of the inclination moments falls linearly from 1 to 0 over `imu_fault_fade_s` (default
//! 0.1 s), `T_x,y = s · T_x,y(3.1)`, so the local control fades to pure position/force control
//! without a torque step; when the fault clears, the weight rises back over the same time.
//! `F_z,stab` (CoG height from the IK, no IMU) is not faded. The weight is on the output
//! `imu_weight` (f64, 1 = full stabilisation).
//!
//! Params: `kp_x_nm_per_rad`, `kd_x_nms_per_rad`, `kp_y_nm_per_rad`, `kd_y_nms_per_rad`,
//! `kp_z_n_per_m`, `kd_z_ns_per_m`, `max_torque_nm`, `max_force_n`, `cog_feedback` (true),
//! `imu_fault_fade_s` (0.1).

use super::FootWrenches;
use crate::signals::{ContactWrench, ForceDistribution, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::{Matrix3, Vector2, Vector3};

/// The inclinations `[φx, φy]` of eqs. (3.6)–(3.10) of an upper-body rotation `R`
/// (world ← body): `φx = asin(R_20)`, `φy = asin(R_21)`.
pub fn inclinations_from_rotation(r: &Matrix3<f64>) -> Vector2<f64> {
    Vector2::new(r[(2, 0)].clamp(-1.0, 1.0).asin(), r[(2, 1)].clamp(-1.0, 1.0).asin())
}

/// Gains of eq. (3.1) (see the module doc for the estimated defaults).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilizationGains {
    /// `K_p,x`: moment about x per rad of φy error, N·m/rad.
    pub kp_x_nm_per_rad: f64,
    /// `K_d,x`, N·m·s/rad.
    pub kd_x_nms_per_rad: f64,
    /// `K_p,y`: moment about y per rad of φx error, N·m/rad.
    pub kp_y_nm_per_rad: f64,
    /// `K_d,y`, N·m·s/rad.
    pub kd_y_nms_per_rad: f64,
    /// `K_p,z`: vertical force per m of CoG height error, N/m.
    pub kp_z_n_per_m: f64,
    /// `K_d,z`, N·s/m.
    pub kd_z_ns_per_m: f64,
    /// Saturation of each stabilising moment, N·m.
    pub max_torque_nm: f64,
    /// Saturation of the stabilising vertical force, N.
    pub max_force_n: f64,
    /// Use the CoG height error from the IK output (block inputs `cog_ik_*`).
    pub cog_feedback: bool,
    /// Time over which the inclination moments fade out while `imu_fault` is true (and back in
    /// when it clears), s; 0 switches at once.
    pub imu_fault_fade_s: f64,
}

impl Default for StabilizationGains {
    fn default() -> Self {
        StabilizationGains {
            kp_x_nm_per_rad: 1500.0,
            kd_x_nms_per_rad: 300.0,
            kp_y_nm_per_rad: 2000.0,
            kd_y_nms_per_rad: 300.0,
            kp_z_n_per_m: 2000.0,
            kd_z_ns_per_m: 200.0,
            max_torque_nm: 150.0,
            max_force_n: 200.0,
            cog_feedback: true,
            imu_fault_fade_s: 0.1,
        }
    }
}

impl StabilizationGains {
    /// Checks that every gain is finite and non-negative.
    pub fn validate(&self) -> Result<(), String> {
        let g = [
            ("kp_x_nm_per_rad", self.kp_x_nm_per_rad),
            ("kd_x_nms_per_rad", self.kd_x_nms_per_rad),
            ("kp_y_nm_per_rad", self.kp_y_nm_per_rad),
            ("kd_y_nms_per_rad", self.kd_y_nms_per_rad),
            ("kp_z_n_per_m", self.kp_z_n_per_m),
            ("kd_z_ns_per_m", self.kd_z_ns_per_m),
            ("max_torque_nm", self.max_torque_nm),
            ("max_force_n", self.max_force_n),
            ("imu_fault_fade_s", self.imu_fault_fade_s),
        ];
        for (n, v) in g {
            if !v.is_finite() || v < 0.0 {
                return Err(format!("{n} must be finite and >= 0, found {v}"));
            }
        }
        Ok(())
    }
}

/// Measured and desired quantities entering eq. (3.1). The default is upright, at rest, with
/// full inclination feedback (`imu_weight = 1`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StabilizationInput {
    /// Measured `[φx, φy]`, rad.
    pub inclination: Vector2<f64>,
    /// Measured `[φ̇x, φ̇y]`, rad/s.
    pub inclination_rate: Vector2<f64>,
    /// Desired `[φx,d, φy,d]`, rad.
    pub inclination_d: Vector2<f64>,
    /// Desired `[φ̇x,d, φ̇y,d]`, rad/s.
    pub inclination_rate_d: Vector2<f64>,
    /// `Δz_CoG = z_CoG,d − z_CoG,IK`, m (0 without CoG feedback).
    pub dz_cog: f64,
    /// `Δż_CoG`, m/s.
    pub dz_cog_rate: f64,
    /// Weight `s ∈ [0, 1]` of the inclination moments `T_x`, `T_y` (1: eq. (3.1) as it is; less
    /// while the inclination measurement is faulty, see the module doc).
    pub imu_weight: f64,
    /// Planned upper-body heading ψ (yaw of the heading frame in the planning frame P,
    /// `w_d.pos.body_orient_rad.z`), rad: `T_x`, `T_y` of (3.1) are about the heading axes and
    /// are turned by ψ into P before they are added to `λ_d`.
    pub heading_rad: f64,
}

impl Default for StabilizationInput {
    fn default() -> Self {
        StabilizationInput {
            inclination: Vector2::zeros(),
            inclination_rate: Vector2::zeros(),
            inclination_d: Vector2::zeros(),
            inclination_rate_d: Vector2::zeros(),
            dz_cog: 0.0,
            dz_cog_rate: 0.0,
            imu_weight: 1.0,
            heading_rad: 0.0,
        }
    }
}

/// Ramp of the inclination-moment weight while the IMU is faulty (module doc): falls from 1 to
/// 0 over `fade_s` while `fault`, rises back over the same time when it clears.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultFade {
    fade_s: f64,
    weight: f64,
}

impl FaultFade {
    pub fn new(fade_s: f64) -> Self {
        FaultFade { fade_s, weight: 1.0 }
    }

    /// Advances the ramp by `dt_s` and returns the new weight.
    pub fn update(&mut self, fault: bool, dt_s: f64) -> f64 {
        let step = if self.fade_s > 0.0 { dt_s / self.fade_s } else { 1.0 };
        self.weight = if fault { (self.weight - step).max(0.0) } else { (self.weight + step).min(1.0) };
        self.weight
    }

    pub fn weight(&self) -> f64 {
        self.weight
    }
}

/// Result of one stabilisation step.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StabilizationOutput {
    /// `λ_mod = λ_d + λ_stab`.
    pub lambda_mod: ContactWrench,
    /// `Λ_mod = [ρ_f1 λ_mod, ρ_f2 λ_mod]`.
    pub feet: FootWrenches,
    /// `[T_x,stab, T_y,stab, F_z,stab]`.
    pub stab: Vector3<f64>,
    /// A measurement was not finite (λ_stab set to zero).
    pub fault: bool,
}

/// The inertial stabilisation of eq. (3.1) (stateless).
#[derive(Debug, Clone, Default)]
pub struct InertialStabilizer {
    pub gains: StabilizationGains,
}

impl InertialStabilizer {
    pub fn new(gains: StabilizationGains) -> Self {
        InertialStabilizer { gains }
    }

    /// `λ_stab = [T_x, T_y, F_z]` of eq. (3.1), saturated, in the heading frame (moments about
    /// the heading's x and y axes); zero (and `false`) if an input is not finite.
    pub fn stabilizing_wrench(&self, s: &StabilizationInput) -> (Vector3<f64>, bool) {
        let g = &self.gains;
        let fz = g.kp_z_n_per_m * s.dz_cog + g.kd_z_ns_per_m * s.dz_cog_rate;
        let w = s.imu_weight.clamp(0.0, 1.0);
        if w == 0.0 {
            // Pure position/force control: the (possibly held, stale) inclination is not read.
            if !fz.is_finite() {
                return (Vector3::zeros(), false);
            }
            return (Vector3::new(0.0, 0.0, fz.clamp(-g.max_force_n, g.max_force_n)), true);
        }
        let ty = g.kp_y_nm_per_rad * (s.inclination[0] - s.inclination_d[0])
            + g.kd_y_nms_per_rad * (s.inclination_rate[0] - s.inclination_rate_d[0]);
        let tx = g.kp_x_nm_per_rad * (s.inclination_d[1] - s.inclination[1])
            + g.kd_x_nms_per_rad * (s.inclination_rate_d[1] - s.inclination_rate[1]);
        let v = Vector3::new(tx, ty, fz);
        if !(v.iter().all(|x| x.is_finite()) && s.imu_weight.is_finite()) {
            return (Vector3::zeros(), false);
        }
        let (tx, ty) = (w * tx, w * ty);
        let t = g.max_torque_nm;
        (Vector3::new(tx.clamp(-t, t), ty.clamp(-t, t), fz.clamp(-g.max_force_n, g.max_force_n)), true)
    }

    /// One step: (3.1), `λ_mod = λ_d + R_z(ψ) λ_stab`, `Λ_mod = [ρ_f1 λ_mod, ρ_f2 λ_mod]`,
    /// with `λ_d`, `λ_mod` and `Λ_mod` in the planning frame P and `λ_stab` in the heading frame
    /// of `s.heading_rad`. A non-finite `λ_d`, ρ or heading is replaced by zero wrench / equal
    /// load sharing / heading 0 and flagged.
    pub fn step(&self, lambda_d: &ContactWrench, rho: &ForceDistribution, s: &StabilizationInput) -> StabilizationOutput {
        let (stab, ok) = self.stabilizing_wrench(s);
        let mut fault = !ok;
        let mut lm = *lambda_d;
        let finite3 = |v: &Vector3<f64>| v.iter().all(|x| x.is_finite());
        if !(finite3(&lm.force_n) && finite3(&lm.torque_nm) && finite3(&lm.point_m)) {
            lm = ContactWrench::default();
            fault = true;
        }
        // The moments of (3.1) are about the heading axes (the inclinations are body-frame
        // quantities); λ_d is in P. At ψ = 0 the rotation is exact (c = 1, s = 0).
        let psi = if s.heading_rad.is_finite() {
            s.heading_rad
        } else {
            fault = true;
            0.0
        };
        let (sn, cs) = psi.sin_cos();
        lm.torque_nm.x += cs * stab.x - sn * stab.y;
        lm.torque_nm.y += sn * stab.x + cs * stab.y;
        lm.force_n.z += stab.z;
        let mut r = rho.rho;
        if !(r[0].is_finite() && r[1].is_finite()) {
            r = [0.5, 0.5];
            fault = true;
        }
        let r = [r[0].clamp(0.0, 1.0), r[1].clamp(0.0, 1.0)];
        let feet = FootWrenches { force_n: [lm.force_n * r[0], lm.force_n * r[1]], torque_nm: [lm.torque_nm * r[0], lm.torque_nm * r[1]] };
        StabilizationOutput { lambda_mod: lm, feet, stab, fault }
    }
}

/// The optional CoG feedback inputs (position, velocity).
type CogInputs = (In<Vector3<f64>>, In<Vector3<f64>>);

/// Block adapter of [`InertialStabilizer`] (ports in the module doc).
pub struct InertialStabilization {
    alg: InertialStabilizer,
    lambda_d: In<ContactWrench>,
    rho: In<ForceDistribution>,
    w_d: In<TaskSpaceSample>,
    incl: In<Vector2<f64>>,
    incl_rate: In<Vector2<f64>>,
    imu_fault: In<bool>,
    fade: FaultFade,
    cog: Option<CogInputs>,
    lambda_mod: Out<ContactWrench>,
    feet: Out<FootWrenches>,
    stab: Out<Vector3<f64>>,
    fault: Out<bool>,
    imu_weight: Out<f64>,
}

impl BlockKind for InertialStabilization {
    const KIND: &'static str = "InertialStabilization";
    const SOURCE: &'static str = include_str!("stabilization.rs");
    type Params = StabilizationGains;

    fn build(p: StabilizationGains, b: &mut Build<'_>) -> Result<Self, String> {
        p.validate()?;
        let cog = if p.cog_feedback {
            b.no_direct_feedthrough();
            Some((
                b.input("cog_ik_m", "CoG of the IK output (previous tick), m"),
                b.input("cog_ik_velocity_m_per_s", "CoG velocity of the IK output, m/s"),
            ))
        } else {
            None
        };
        Ok(InertialStabilization {
            fade: FaultFade::new(p.imu_fault_fade_s),
            alg: InertialStabilizer::new(p),
            lambda_d: b.input("lambda_d", "ideal total contact wrench λ_d"),
            rho: b.input("rho", "force distribution ρ"),
            w_d: b.input("w_d", "ideal task-space target (desired inclination, CoG height)"),
            incl: b.input_or("inclination_rad", Vector2::zeros(), "measured inclination [φx, φy] (3.9)-(3.10), rad (default upright)"),
            incl_rate: b.input_or("inclination_rate_rad_per_s", Vector2::zeros(), "measured inclination rate, rad/s (default 0)"),
            imu_fault: b.input_or(
                "imu_fault",
                false,
                "the inclination inputs are not current (stale, gap, bad status): fade the inclination moments out (default false)",
            ),
            cog,
            lambda_mod: b.output("lambda_mod", "λ_mod = λ_d + λ_stab"),
            feet: b.output("feet", "Λ_mod = [ρ_f1 λ_mod, ρ_f2 λ_mod]"),
            stab: b.output("stab", "λ_stab = [T_x, T_y, F_z]"),
            fault: b.output("fault", "a measurement was not finite"),
            imu_weight: b.output("imu_weight", "weight of the inclination moments, 1 = full (3.1), 0 = faded out"),
        })
    }
}

impl Block for InertialStabilization {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w = cx.get(&self.w_d);
        let mut s = StabilizationInput {
            inclination: *cx.get(&self.incl),
            inclination_rate: *cx.get(&self.incl_rate),
            inclination_d: Vector2::new(w.pos.body_orient_rad.x, w.pos.body_orient_rad.y),
            inclination_rate_d: Vector2::new(w.vel.body_orient_rad.x, w.vel.body_orient_rad.y),
            dz_cog: 0.0,
            dz_cog_rate: 0.0,
            imu_weight: self.fade.update(*cx.get(&self.imu_fault), cx.dt_s()),
            heading_rad: w.pos.body_orient_rad.z,
        };
        if let Some((c, cv)) = &self.cog {
            s.dz_cog = w.pos.cog_m.z - cx.get(c).z;
            s.dz_cog_rate = w.vel.cog_m.z - cx.get(cv).z;
        }
        let out = self.alg.step(cx.get(&self.lambda_d), cx.get(&self.rho), &s);
        cx.set(&self.lambda_mod, out.lambda_mod);
        cx.set(&self.feet, out.feet);
        cx.set(&self.stab, out.stab);
        cx.set(&self.fault, out.fault);
        cx.set(&self.imu_weight, s.imu_weight);
        Ok(())
    }

    fn reset(&mut self) {
        self.fade = FaultFade::new(self.alg.gains.imu_fault_fade_s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;

    #[test]
    fn inclination_convention_matches_3_9() {
        let th = 0.1;
        let r = Rotation3::from_euler_angles(0.0, th, 0.0);
        let phi = inclinations_from_rotation(r.matrix());
        assert!((phi.x + th).abs() < 1e-12 && phi.y.abs() < 1e-12, "{phi}");
        let r = Rotation3::from_euler_angles(th, 0.0, 0.7);
        let phi = inclinations_from_rotation(r.matrix());
        assert!((phi.y - th).abs() < 1e-12 && phi.x.abs() < 1e-12, "{phi}");
    }

    #[test]
    fn imu_fault_fades_the_inclination_moments_linearly_and_back() {
        let alg = InertialStabilizer::new(StabilizationGains::default());
        let mut s =
            StabilizationInput { inclination: Vector2::new(0.02, -0.01), inclination_rate: Vector2::new(0.1, 0.02), ..Default::default() };
        s.dz_cog = 0.01;
        let (full, ok) = alg.stabilizing_wrench(&s);
        assert!(ok && full.x != 0.0 && full.y != 0.0);
        let mut fade = FaultFade::new(0.1);
        // 50 ticks of 1 ms into a fault: half way down.
        for _ in 0..50 {
            s.imu_weight = fade.update(true, 1e-3);
        }
        assert!((s.imu_weight - 0.5).abs() < 1e-9, "{}", s.imu_weight);
        let (half, _) = alg.stabilizing_wrench(&s);
        assert!((half.x - 0.5 * full.x).abs() < 1e-9 && (half.y - 0.5 * full.y).abs() < 1e-9);
        assert_eq!(half.z, full.z, "F_z does not use the IMU");
        for _ in 0..60 {
            s.imu_weight = fade.update(true, 1e-3);
        }
        assert_eq!(s.imu_weight, 0.0);
        // Faded out: the held inclination is not read at all, even a NaN one.
        s.inclination = Vector2::new(f64::NAN, 0.3);
        let (off, ok) = alg.stabilizing_wrench(&s);
        assert!(ok && off.x == 0.0 && off.y == 0.0 && off.z == full.z, "{off}");
        // Recovery: back to full over the same time.
        s.inclination = Vector2::new(0.02, -0.01);
        for _ in 0..100 {
            s.imu_weight = fade.update(false, 1e-3);
        }
        assert!((s.imu_weight - 1.0).abs() < 1e-9);
        let (back, _) = alg.stabilizing_wrench(&s);
        assert!((back - full).norm() < 1e-6);
    }

    #[test]
    fn zero_fade_time_switches_at_once() {
        let mut fade = FaultFade::new(0.0);
        assert_eq!(fade.update(true, 1e-3), 0.0);
        assert_eq!(fade.update(false, 1e-3), 1.0);
    }
}
