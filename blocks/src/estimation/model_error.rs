//! ModelErrorCompensation: the dynamics error `ΔT` of thesis section 5.3, (5.24)–(5.27), the
//! input of the EKF's model-error compensation (5.26).
//!
//! The planned motion (the inverse kinematics output `q_d`, `q̇_d` of the local control, with
//! the upper body at the `w_mod` orientation and the CoG at the `w_mod` CoG, as the IK places
//! it) is evaluated on the full multibody model (URDF). The total contact wrench it needs
//! follows from the momentum balance of the whole robot (the first six rows of the inverse
//! dynamics, Newton–Euler for the free-floating system):
//!
//! ```text
//! F = m (r̈_G + g e_z),     T_O = L̇_G + (r_G − O) × F                                   (inverse dynamics, base rows)
//! L_G = Σ_i (R_i I_i R_iᵀ ω_i + m_i (c_i − r_G) × ċ_i),  [ω_i; ċ_i] = J_i(q_d) ν_d
//! ΔT_x = T_x,ideal − T_x,   ΔT_y = T_y,ideal − T_y                                      (5.24), (5.25)
//! ```
//!
//! with `O` and `T_ideal` the reference point and moment of the ideal contact wrench `λ_d` of
//! the CoG planning, `ν_d = [ω_b; 0; q̇_d]` (base angular velocity from the `w_mod`
//! orientation rates; the base translation does not enter `L_G`), `r_G`, `ṙ_G` the CoG of
//! `w_mod` (which the IK realises). The accelerations are
//! "generated with a low-pass filtered derivative (DT1-filter)" (5.27),
//! `G(s) = s / (T s + 1)`, discretised by backward Euler,
//! `y_k = (T y_{k−1} + u_k − u_{k−1}) / (T + Δt)`. Deviation (documented): the DT1 is applied
//! to the CoG velocity and the centroidal angular momentum rather than to `q̇_d`; since
//! `L̇_G = A(q) q̈ + Ȧ(q) q̇`, this is the same derivative including its velocity-product
//! terms, filtered with the same `G(s)`, and avoids a 30-dimensional inverse dynamics.
//!
//! Frames: `w_mod` (CoG, heading) and `lambda_d` are in the planning frame `P`; `q_d`, `q_dot_d`
//! are joint-space; all outputs (`model_error_nm`, `contact_moment_nm`, `momentum_rate_nm`)
//! are `P` vectors (the EKF rotates `ΔT` into its heading-frame planes).
//!
//! Timing: the block declares no direct feedthrough, so it reads the IK output, `w_mod` and
//! `λ_d` of the previous tick — the "time delay of one control cycle" of the thesis.
//!
//! Ports: inputs `q_d`, `q_dot_d` (24-vectors, URDF joint order, from `ik`), `w_mod`
//! (`gaitflow::TaskSpaceSample`), `lambda_d` (`gaitflow::ContactWrench`). Outputs
//! `model_error_nm` (Vector2 `[ΔT_x, ΔT_y]`), `contact_moment_nm` (Vector3, `T_O` of the
//! planned motion), `momentum_rate_nm` (Vector3, `L̇_G`), `fault` (bool: non-finite input or
//! kinematics failure; the last good value is held).
//! Params: `urdf` (`robots/lola.urdf`), `dt1_time_constant_s` (`T` of (5.27), 0.01 s,
//! estimate), `max_error_nm` (saturation of `|ΔT|` per axis, 100 N·m, estimate).

use crate::local::JointVector;
use crate::local::ik::body_rotation;
use crate::model::{BodyId, Configuration, Kinematics, Model};
use crate::signals::{ContactWrench, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::{DVector, Matrix3, Matrix6xX, Vector2, Vector3, Vector6};

/// Params of [`ModelErrorCompensation`] (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelErrorParams {
    pub urdf: String,
    /// `T` of the DT1 filter (5.27), s.
    pub dt1_time_constant_s: f64,
    /// Saturation of each `ΔT` component, N·m.
    pub max_error_nm: f64,
}

impl Default for ModelErrorParams {
    fn default() -> Self {
        ModelErrorParams { urdf: "robots/lola.urdf".into(), dt1_time_constant_s: 0.01, max_error_nm: 100.0 }
    }
}

/// DT1 `s / (T s + 1)` by backward Euler, per component.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dt1<const N: usize> {
    t: f64,
    dt: f64,
    u: [f64; N],
    y: [f64; N],
    started: bool,
}

impl<const N: usize> Dt1<N> {
    pub fn new(t: f64, dt: f64) -> Self {
        Dt1 { t, dt, u: [0.0; N], y: [0.0; N], started: false }
    }

    /// One sample; the first one initialises at rest (output 0).
    pub fn step(&mut self, u: &[f64; N]) -> [f64; N] {
        if !self.started {
            self.u = *u;
            self.started = true;
            return self.y;
        }
        for ((y, u), u_prev) in self.y.iter_mut().zip(u).zip(&self.u) {
            *y = (self.t * *y + u - u_prev) / (self.t + self.dt);
        }
        self.u = *u;
        self.y
    }

    pub fn reset(&mut self) {
        self.started = false;
        self.y = [0.0; N];
    }
}

/// The planned-motion momentum of the multibody model (module doc).
pub struct PlannedMomentum {
    model: Model,
    kin: Kinematics,
    q: Configuration,
    nu: DVector<f64>,
    jac: Matrix6xX<f64>,
    bodies: Vec<(BodyId, f64, Matrix3<f64>)>,
}

/// CoG position, velocity relative to the base origin (the base translation is not known:
/// `ν_b,lin = 0`) and centroidal angular momentum (independent of the base translation) of
/// one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Momentum {
    pub cog_m: Vector3<f64>,
    pub cog_velocity_m_per_s: Vector3<f64>,
    pub angular_momentum_nms: Vector3<f64>,
}

impl PlannedMomentum {
    pub fn new(model: Model) -> Self {
        let kin = Kinematics::new(&model);
        let q = Configuration::zero(&model);
        let nv = model.nv();
        let bodies = (0..model.bodies().len())
            .map(BodyId)
            .filter_map(|b| {
                let i = &model.body(b).inertia;
                (i.mass > 0.0).then(|| (b, i.mass, i.inertia_about_com()))
            })
            .collect();
        PlannedMomentum { kin, q, nu: DVector::zeros(nv), jac: Matrix6xX::zeros(nv), bodies, model }
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The momentum of `q_d`, `q̇_d` with the upper body at `w`'s orientation and the CoG at
    /// `w`'s CoG. `None` on a kinematics error or a non-finite result.
    pub fn compute(&mut self, q_d: &JointVector, q_dot_d: &JointVector, w: &TaskSpaceSample) -> Option<Momentum> {
        let n = self.model.n_joints().min(q_d.len());
        for k in 0..n {
            self.q.joints[k] = q_d[k];
            self.nu[6 + k] = q_dot_d[k];
        }
        let (o, od) = (w.pos.body_orient_rad, w.vel.body_orient_rad);
        let r = body_rotation(o.x, o.y, o.z);
        // World angular velocity of the planned orientation (central difference).
        const H: f64 = 1e-5;
        let a = body_rotation(o.x + od.x * H, o.y + od.y * H, o.z + od.z * H);
        let b = body_rotation(o.x - od.x * H, o.y - od.y * H, o.z - od.z * H);
        let w_world = (a * b.inverse()).scaled_axis() / (2.0 * H);
        let w_body = r.inverse() * w_world;
        for i in 0..3 {
            self.nu[i] = w_body[i];
            self.nu[3 + i] = 0.0;
        }
        self.q.base_orientation = nalgebra::UnitQuaternion::from_rotation_matrix(&r);
        self.q.base_position = Vector3::zeros();
        self.kin.update(&self.model, &self.q).ok()?;
        let shift = w.pos.cog_m - self.kin.com();
        self.q.base_position = shift;
        self.kin.update(&self.model, &self.q).ok()?;
        let rg = self.kin.com();
        let (mut p, mut l, mut m_tot) = (Vector3::zeros(), Vector3::zeros(), 0.0);
        for &(b, m, ic) in &self.bodies {
            let c = self.kin.body_com(&self.model, b);
            self.kin.point_jacobian(&self.model, b, &c, &mut self.jac).ok()?;
            let tw: Vector6<f64> = &self.jac * &self.nu;
            let (om, v) = (Vector3::new(tw[0], tw[1], tw[2]), Vector3::new(tw[3], tw[4], tw[5]));
            let rb = self.kin.body_rotation(b);
            l += rb * ic * rb.transpose() * om + (c - rg).cross(&v) * m;
            p += v * m;
            m_tot += m;
        }
        let out = Momentum { cog_m: rg, cog_velocity_m_per_s: p / m_tot, angular_momentum_nms: l };
        let ok = out.cog_m.iter().chain(out.cog_velocity_m_per_s.iter()).chain(out.angular_momentum_nms.iter()).all(|x| x.is_finite());
        ok.then_some(out)
    }
}

/// One `ΔT` evaluation.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ModelError {
    pub model_error_nm: Vector2<f64>,
    pub contact_moment_nm: Vector3<f64>,
    pub momentum_rate_nm: Vector3<f64>,
}

/// `ΔT` of (5.24)–(5.25) from the momentum and its DT1 derivative (module doc).
pub fn model_error(mass: f64, g: f64, cog: &Vector3<f64>, acc: &Vector3<f64>, ldot: &Vector3<f64>, ideal: &ContactWrench) -> ModelError {
    let f = (acc + Vector3::new(0.0, 0.0, g)) * mass;
    let t = ldot + (cog - ideal.point_m).cross(&f);
    ModelError {
        model_error_nm: Vector2::new(ideal.torque_nm.x - t.x, ideal.torque_nm.y - t.y),
        contact_moment_nm: t,
        momentum_rate_nm: *ldot,
    }
}

/// Block (module doc).
pub struct ModelErrorCompensation {
    p: ModelErrorParams,
    mom: PlannedMomentum,
    dt1: Dt1<6>,
    mass: f64,
    last: ModelError,
    q_d: In<JointVector>,
    q_dot_d: In<JointVector>,
    w_mod: In<TaskSpaceSample>,
    lambda_d: In<ContactWrench>,
    o_err: Out<Vector2<f64>>,
    o_t: Out<Vector3<f64>>,
    o_ld: Out<Vector3<f64>>,
    o_fault: Out<bool>,
}

impl BlockKind for ModelErrorCompensation {
    const KIND: &'static str = "ModelErrorCompensation";
    const SOURCE: &'static str = include_str!("model_error.rs");
    type Params = ModelErrorParams;

    fn build(p: ModelErrorParams, b: &mut Build<'_>) -> Result<Self, String> {
        let dt = b.require_period()?;
        if !(p.dt1_time_constant_s.is_finite() && p.dt1_time_constant_s >= 0.0) {
            return Err(format!("dt1_time_constant_s: expected a finite value >= 0, found {}", p.dt1_time_constant_s));
        }
        if !(p.max_error_nm.is_finite() && p.max_error_nm > 0.0) {
            return Err(format!("max_error_nm: expected a finite value > 0, found {}", p.max_error_nm));
        }
        let path = b.path(&p.urdf);
        let model = Model::from_urdf_file(&path).map_err(|e| format!("urdf `{}`: {e}", path.display()))?;
        let mass = model.total_mass();
        b.no_direct_feedthrough();
        Ok(ModelErrorCompensation {
            dt1: Dt1::new(p.dt1_time_constant_s, dt),
            p,
            mom: PlannedMomentum::new(model),
            mass,
            last: ModelError::default(),
            q_d: b.input("q_d", "IK joint angle targets (URDF joint order), rad"),
            q_dot_d: b.input("q_dot_d", "IK joint rate targets, rad/s"),
            w_mod: b.input("w_mod", "task-space target w_mod (upper-body orientation, CoG)"),
            lambda_d: b.input("lambda_d", "ideal contact wrench λ_d of the CoG planning"),
            o_err: b.output("model_error_nm", "[ΔT_x, ΔT_y] = T_ideal − T (5.24)-(5.25), N·m (previous tick)"),
            o_t: b.output("contact_moment_nm", "contact moment of the planned motion about λ_d's point, N·m"),
            o_ld: b.output("momentum_rate_nm", "L̇_G of the planned motion (DT1), N·m"),
            o_fault: b.output("fault", "non-finite input or kinematics failure (last value held)"),
        })
    }
}

impl Block for ModelErrorCompensation {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let w = *cx.get(&self.w_mod);
        let ideal = *cx.get(&self.lambda_d);
        let mut fault = false;
        if w.valid {
            let m = self.mom.compute(cx.get(&self.q_d), cx.get(&self.q_dot_d), &w);
            let ideal_ok = ideal.torque_nm.iter().chain(ideal.point_m.iter()).all(|x| x.is_finite());
            match (m, ideal_ok) {
                (Some(m), true) => {
                    // CoG velocity: the planned one (the IK tracks it; the base translation of
                    // the multibody evaluation is arbitrary, so its own CoG velocity is not).
                    let u = [
                        w.vel.cog_m.x,
                        w.vel.cog_m.y,
                        w.vel.cog_m.z,
                        m.angular_momentum_nms.x,
                        m.angular_momentum_nms.y,
                        m.angular_momentum_nms.z,
                    ];
                    let d = self.dt1.step(&u);
                    let g = crate::model::GRAVITY;
                    let mut e =
                        model_error(self.mass, g, &m.cog_m, &Vector3::new(d[0], d[1], d[2]), &Vector3::new(d[3], d[4], d[5]), &ideal);
                    let lim = self.p.max_error_nm;
                    e.model_error_nm = e.model_error_nm.map(|v| v.clamp(-lim, lim));
                    self.last = e;
                }
                _ => {
                    fault = true;
                    self.dt1.reset();
                }
            }
        } else {
            self.dt1.reset();
            self.last = ModelError::default();
        }
        cx.set(&self.o_err, self.last.model_error_nm);
        cx.set(&self.o_t, self.last.contact_moment_nm);
        cx.set(&self.o_ld, self.last.momentum_rate_nm);
        cx.set(&self.o_fault, fault);
        Ok(())
    }

    fn reset(&mut self) {
        self.dt1.reset();
        self.last = ModelError::default();
    }
}
