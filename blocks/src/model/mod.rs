//! Robot model: URDF loading, spatial algebra, floating-base kinematics and dynamics.
//!
//! Plain Rust on nalgebra (f64), no framework types; shared by the inverse kinematics
//! (thesis section 3.2.3, eq. (3.5): task space `w ∈ R^22`, joint space `q ∈ R^30` = 6 base +
//! 24 joints), the state estimator and the simulator. The robot itself is
//! `graphs/robots/lola.urdf` (thesis section 3.2.1, Figure 3.1, Table 3.1).
//!
//! - [`urdf`]: [`Model::from_urdf_file`] builds a [`Model`] — a tree of bodies in
//!   parent-before-child order; fixed joints are merged into their parent body for dynamics,
//!   while every link stays a named [`Frame`].
//! - [`spatial`]: 6-D motion/force vectors, Plücker transforms, spatial inertias, ordered
//!   **[angular; linear]** (Featherstone, *Rigid Body Dynamics Algorithms*, 2008, ch. 2).
//! - [`kinematics`]: [`Configuration`] (base position + unit quaternion + joint angles), forward
//!   kinematics of all frames, world-aligned frame Jacobians 6 × (6+n), CoG and CoG Jacobian.
//!   The base velocity is the base twist **in base (body) coordinates**.
//! - [`dynamics`]: RNEA inverse dynamics with floating base and gravity, CRBA mass matrix,
//!   bias forces; allocation-free after construction.
//!
//! ```no_run
//! use gaitflow_blocks::model::{Configuration, Dynamics, Kinematics, Model};
//! # fn main() -> Result<(), gaitflow_blocks::model::ModelError> {
//! let model = Model::from_urdf_file("graphs/robots/lola.urdf")?;
//! let sole = model.frame_id("l_sole")?; // look names up once ...
//! let mut kin = Kinematics::new(&model);
//! let mut dynamics = Dynamics::new(&model);
//! let q = Configuration::zero(&model);
//! kin.update(&model, &q)?; // ... then use indices on the hot path
//! let mut jac = nalgebra::Matrix6xX::zeros(model.nv());
//! kin.frame_jacobian(&model, sole, &mut jac)?;
//! let mut m = nalgebra::DMatrix::zeros(model.nv(), model.nv());
//! dynamics.mass_matrix(&model, &q, &mut m)?;
//! # Ok(()) }
//! ```

pub mod dynamics;
pub mod error;
pub mod kinematics;
pub mod spatial;
pub mod tree;
pub mod urdf;

pub use dynamics::{Dynamics, GRAVITY};
pub use error::ModelError;
pub use kinematics::{Configuration, Kinematics};
pub use spatial::{ForceVector, MotionVector, SpatialInertia, SpatialTransform};
pub use tree::{Body, BodyId, FixedJoint, Frame, FrameId, Joint, JointId, JointKind, JointLimits, Model};

#[cfg(test)]
pub(crate) mod test_util;
