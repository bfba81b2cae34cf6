//! Constraints from obstacle avoidance (thesis section 6.6): which footholds the footstep
//! adaptation may choose, as plain geometry in the ground plane, and one block.
//!
//! | file | what (thesis) | block kind |
//! |---|---|---|
//! | [`polygon`] | convex polygons / half-planes (6.86): hull, clipping, closest point, Minkowski sum | — |
//! | [`ssv`] | sphere, line and triangle SSVs and their conservative ground projection (6.90, Fig. 6.22b) | — |
//! | [`scene`] | invalid area `Ā_S` of one step: kinematic limits (6.89), obstacles enlarged by the rotated foot outline and large obstacles by their shadow (6.87)–(6.90), Fig. 6.22 | — |
//! | [`regions`] | safe convex regions from a grid of seeds, ideal foothold first (Algorithm 4) | — |
//! | [`foothold`] | closest valid foothold (best projection onto the regions, 6.6.2), penalty (6.92), exact reference | — |
//! | [`safe_footholds`] | per step: scene and regions; at 50 Hz: a proposed footstep modification ΔL → the closest valid one (6.85), "restrict optimization result" of 6.6.3 | `SafeFootholds` |

//! Frames: obstacles (SSVs), the scene, the regions, footholds and `ΔL*` of `valid_modification_m`
//! are in the planning frame `P`; the kinematic limits (6.89) are given in the stance foot's
//! frame and turned by its heading; Γ's `ΔL` (`modification`, `valid_modification`) is in the
//! step frame `T` of its `origin_yaw_rad`. Two parts do not turn with the scene: a sphere's
//! ground projection is an octagon of fixed orientation in `P` (`ssv`, an approximation), and
//! Algorithm 4's interior seed grid lies along `P`'s axes (`regions`).

pub mod foothold;
pub mod polygon;
pub mod regions;
pub mod safe_footholds;
pub mod scene;
pub mod ssv;

pub use foothold::{closest_valid, closest_valid_exact, closest_valid_plain, penalty};
pub use polygon::{ConvexPolygon, HalfPlane};
pub use regions::{SafeRegions, find_convex_regions};
pub use safe_footholds::{SafeFootholds, SafeFootholdsParams};
pub use scene::{FootOutline, KinematicLimits, Scene, SceneError, SceneParams, SwingSide};
pub use ssv::{Ssv, SsvShape};

/// Registers the obstacle block kinds.
pub fn register(r: &mut gaitflow_framework::Registry) {
    r.add::<SafeFootholds>();
}

#[cfg(test)]
mod yaw_invariance;
