//! Local control (thesis section 3.2.3, Figure 3.4 and 3.8; section 3.3.3): the 1 kHz part
//! of the walking control that modifies the ideal motion `w_d`, `ẇ_d` and forces `λ_d` from the
//! global control with sensor data and turns it into joint and motor targets.
//!
//! | file | algorithm | block kind |
//! |---|---|---|
//! | [`stabilization`] | inertial stabilisation (3.1), `λ_mod = λ_d + λ_stab`, `Λ_mod = [ρ_f1 λ_mod, ρ_f2 λ_mod]` | `InertialStabilization` |
//! | [`force_control`] | hybrid position/force control with an explicit compliant contact model (3.2)–(3.4) | `HybridForceControl` |
//! | [`ik`] | velocity-level IK with W-weighted pseudo-inverse and null-space gradient (3.5), joint → motor | `InverseKinematicsBlock` |
//! | [`feedforward`] | joint velocity feedforward (3.11)–(3.13) and its learning policy (3.14) | `JointVelocityFeedforward` |
//!
//! Data flow: `w_d, λ_d, ρ (PatternSampler) + IMU inclination → InertialStabilization → Λ_mod
//! → HybridForceControl (+ measured foot wrenches) → w_mod → InverseKinematicsBlock → q_d, q̇_d,
//! θ_d, θ̇_d → JointVelocityFeedforward → θ̇_ff`. The CoG height feedback of (3.1) uses the IK
//! output of the previous tick: `InertialStabilization` declares no direct feedthrough when
//! its `cog_feedback` param is on, so the loop stab → force control → IK → stab is not
//! algebraic.
//!
//! Every algorithm is a plain Rust type without framework types in its API; each file wraps it
//! in one thin block adapter.

pub mod feedforward;
pub mod force_control;
pub mod ik;
pub mod stabilization;
pub mod wrench_array;
pub mod wrench_to_array;

pub use feedforward::{FeedforwardLearner, JointVelocityFeedforward, LOLA_JOINTS, VelocityFeedforward, table_a1_gain};
pub use force_control::{ForceControlParams, HybridForceControl, HybridForceController};
pub use ik::{IkParams, IkStatus, InverseKinematics, InverseKinematicsBlock, NJ, NT, NV};
pub use stabilization::{InertialStabilization, InertialStabilizer, StabilizationGains};

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};

/// Joint-space vector of LOLA's 24 joints (joint index order of the URDF model).
pub type JointVector = SVector<f64, 24>;

/// Contact wrenches of both feet, `Λ = [λ_f1, λ_f2]` (thesis section 3.2.3): force and moment
/// of foot `i` about its own reference point (sole centre), planning frame, `[right, left]`.
/// Used both for the desired `Λ_mod` and the measured `Λ` (FTS, transformed to the sole).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FootWrenches {
    /// Contact forces `[right, left]`, N.
    pub force_n: [Vector3<f64>; 2],
    /// Contact moments about the foot reference points `[right, left]`, N·m.
    pub torque_nm: [Vector3<f64>; 2],
}
gaitflow_framework::impl_signal!(FootWrenches, "gaitflow::FootWrenches");

impl FootWrenches {
    /// Each foot's wrench turned about the vertical by `yaw_rad[i]` (`R_z(ψ_i)` applied to force
    /// and moment). Exact at 0 (c = 1, s = 0): the wrenches are then returned bit for bit.
    pub fn turned(&self, yaw_rad: [f64; 2]) -> FootWrenches {
        let mut out = *self;
        for (i, yaw) in yaw_rad.iter().enumerate() {
            let (s, c) = yaw.sin_cos();
            for v in [&mut out.force_n[i], &mut out.torque_nm[i]] {
                let (x, y) = (v.x, v.y);
                v.x = c * x - s * y;
                v.y = s * x + c * y;
            }
        }
        out
    }

    /// The planned heading of each foot in the planning frame: the upper body's heading plus the
    /// foot's heading relative to it (`w.pos`); 0 where it is not finite.
    pub fn planned_headings(w: &crate::signals::TaskSpaceSample) -> [f64; 2] {
        [0, 1].map(|i| {
            let psi = w.pos.body_orient_rad.z + w.pos.foot_orient_rad[i].z;
            if psi.is_finite() { psi } else { 0.0 }
        })
    }

    /// True if every number is finite.
    pub fn is_finite(&self) -> bool {
        self.force_n.iter().chain(self.torque_nm.iter()).all(|v| v.iter().all(|x| x.is_finite()))
    }
}

/// Registers the local-control block kinds and their signal types.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add_signal::<FootWrenches>().add_signal::<JointVector>().add_signal::<Vector3<f64>>().add_signal::<nalgebra::Vector2<f64>>();
    r.add::<InertialStabilization>().add::<HybridForceControl>().add::<InverseKinematicsBlock>().add::<JointVelocityFeedforward>();
}
