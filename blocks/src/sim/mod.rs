//! Simulator core of the LOLA-class biped: plain Rust (no framework types), f64, deterministic,
//! allocation-free per step after construction.
//!
//! The thesis validates its estimators and controllers "with the multibody simulation of LOLA
//! which considers compliant unilateral contacts and the motor dynamics combined with the joint
//! control loop" (R. Wittmann 2017, section 5.5.2). This module provides that core:
//!
//! - [`aba`]: the floating-base articulated-body algorithm (Featherstone, *Rigid Body Dynamics
//!   Algorithms*, 2008, Table 7.1 and section 9.4 for the floating base), its own code path,
//!   with hooks for *implicit* terms: a joint-space diagonal added to the articulated inertia
//!   `D_i` (motor inertia, servo damping/stiffness) and "added point masses" on bodies (contact
//!   damping/stiffness and friction, see [`contact`]).
//! - [`servo`]: the joint servo, position/velocity cascade with velocity feedforward and the
//!   velocity-proportional tracking error of section 3.3.3, reflected motor inertia, folded
//!   implicitly into the ABA, saturated at the URDF effort and velocity limits; joint end
//!   stops at the URDF position limits.
//! - [`contact`]: compliant unilateral spring–damper point contacts (sole and body points)
//!   against the terrain, anchored stick–slip Coulomb friction, integrated implicitly.
//! - [`terrain`]: the floor `z = 0` with boards, height fields and inclines.
//! - [`simulator`]: [`Simulator`], the state `(q, ν)` and a semi-implicit Euler step
//!   `ν ← ν + h ν̇`, `q ← q ⊕ h ν` (quaternion re-normalised).
//!
//! Conventions are those of [`crate::model`]: spatial vectors `[angular; linear]`, generalized
//! velocity `ν = [ω_b; v_b; q̇]` with the base twist in base (body) coordinates.

pub mod aba;
pub mod contact;
pub mod monitor;
pub mod robot;
pub mod sensors;
pub mod servo;
pub mod simulator;
pub mod terrain;

pub use aba::Aba;
pub use contact::{ContactKind, ContactParams, ContactPoint, ContactSpec};
pub use servo::ServoParams;
pub use simulator::{LOLA_BODY_CONTACTS, LOLA_CONTACT_FRAMES, SimParams, Simulator, lola_contacts};
pub use terrain::{Board, HeightField, Incline, Terrain, TerrainFeature};

use crate::model::ModelError;
use thiserror::Error;

/// Errors of the simulator core.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum SimError {
    /// A model call failed (dimension mismatch, unknown frame, ...).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// A vector or parameter list has the wrong length.
    #[error("{what}: expected length {expected}, found {found}")]
    Dimension {
        /// What was checked.
        what: &'static str,
        /// Expected length.
        expected: usize,
        /// Found length.
        found: usize,
    },
    /// A parameter is out of its valid range.
    #[error("invalid simulator parameter {what}: {problem}")]
    InvalidParameter {
        /// The parameter.
        what: String,
        /// What is wrong.
        problem: String,
    },
    /// The articulated inertia is not positive definite (a massless chain end without motor
    /// inertia, or corrupted state).
    #[error("articulated-body inertia not positive definite at {what}")]
    Singular {
        /// Joint or body name.
        what: String,
    },
    /// A NaN or infinity appeared in the state; the step was rejected.
    #[error("non-finite {what} at t = {time_s} s")]
    NonFinite {
        /// Which quantity.
        what: &'static str,
        /// Simulation time of the failed step.
        time_s: f64,
    },
}
