//! The invalid area `Ā_S` of one step (thesis section 6.6.1, (6.86)–(6.90), Figure 6.22): the
//! kinematically unreachable area around the stance foot (6.89) and the obstacles (6.90), each
//! obstacle projected to the ground (an SSV, [`super::ssv`]), enlarged by the rotated foot
//! outline (Fig. 6.22c) so that a single point — the foothold, the sole centre — can be
//! checked, and, if it is too high to be over-stepped, enlarged away from the stance foot over
//! the region behind it, which the swing leg cannot reach (Fig. 6.22d: "the obstacle's
//! representation is enlarged ... that way the obstacle approximation as well as the
//! representation of the inaccessible region remains convex").
//!
//! The valid area is `A_S = A − Ā_S` (6.88): a point is valid if it is inside (or on) the
//! kinematic polygon and not strictly inside any enlarged obstacle. "Only obstacles within
//! this kinematically reachable area are considered."

use super::polygon::{ConvexPolygon, MAX_VERTICES};
use super::ssv::Ssv;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

/// Obstacle capacity of a scene.
pub const MAX_OBSTACLES: usize = 16;

/// Kinematically reachable footholds of the swing foot, in the stance foot's frame (x
/// forward along the stance foot's heading, y to the left), for a LEFT swing foot; mirrored
/// (`y → −y`) for a right swing foot. A convex polygon given by its vertices (any order; the
/// hull is used). Default: an estimate for a LOLA-class robot — steps from −0.45 to 0.65 m,
/// the swing foot 0.14 to 0.45 m beside the stance foot, corners cut (our choice; the thesis
/// gives no numbers for Fig. 6.22a).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicLimits {
    pub vertices_m: Vec<[f64; 2]>,
}

impl Default for KinematicLimits {
    fn default() -> Self {
        KinematicLimits { vertices_m: vec![[-0.45, 0.14], [0.65, 0.14], [0.65, 0.32], [0.45, 0.45], [-0.30, 0.45], [-0.45, 0.32]] }
    }
}

/// The foot outline that enlarges the obstacles (Fig. 6.22c): a rectangle centred at the
/// foothold point plus a safety margin on every side, m (sole 0.24 m × 0.11 m, URDF).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FootOutline {
    pub length_m: f64,
    pub width_m: f64,
    pub margin_m: f64,
}

impl Default for FootOutline {
    fn default() -> Self {
        FootOutline { length_m: 0.24, width_m: 0.11, margin_m: 0.02 }
    }
}

/// Which foot swings.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SwingSide {
    Left,
    Right,
}

/// Why a scene could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SceneError {
    #[error("kinematic limits: expected at least 3 finite vertices spanning an area, found {0:?}")]
    Kinematics(Vec<[f64; 2]>),
    #[error("foot outline: length_m, width_m must be > 0 and margin_m >= 0, found {0:?}")]
    Foot(FootOutline),
    #[error("obstacle {index}: {reason}")]
    Obstacle { index: usize, reason: String },
    #[error("too many obstacles inside the reachable area: at most {MAX_OBSTACLES}, found {0}")]
    TooMany(usize),
}

/// Settings of the scene construction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneParams {
    pub kinematics: KinematicLimits,
    pub foot: FootOutline,
    /// Obstacles whose top is higher than this cannot be over-stepped (Fig. 6.22d), m (our
    /// choice: below the 0.05–0.07 m swing height of the walking graphs).
    pub max_step_over_height_m: f64,
    /// How far a large obstacle is extended away from the stance foot, m (beyond the reach).
    pub shadow_length_m: f64,
}

impl Default for SceneParams {
    fn default() -> Self {
        SceneParams {
            kinematics: KinematicLimits::default(),
            foot: FootOutline::default(),
            max_step_over_height_m: 0.04,
            shadow_length_m: 1.5,
        }
    }
}

/// The invalid area of one step (module doc), in the planning frame.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Scene {
    pub kinematic: ConvexPolygon,
    obstacles: [ConvexPolygon; MAX_OBSTACLES],
    count: usize,
}

impl Scene {
    /// Builds the scene for a step: stance foot at `stance` (`[x, y]`, heading `stance_yaw_rad`),
    /// swing foot `side`, planned swing-foot heading `swing_yaw_rad` (rotates the foot outline),
    /// obstacles `ssvs` in the planning frame.
    pub fn build(
        params: &SceneParams,
        stance: Vector2<f64>,
        stance_yaw_rad: f64,
        side: SwingSide,
        swing_yaw_rad: f64,
        ssvs: &[Ssv],
    ) -> Result<Scene, SceneError> {
        let kin_err = || SceneError::Kinematics(params.kinematics.vertices_m.clone());
        let mirror = if side == SwingSide::Left { 1.0 } else { -1.0 };
        let mut pts = [Vector2::zeros(); MAX_VERTICES];
        let kv = &params.kinematics.vertices_m;
        if kv.len() < 3 || kv.len() > MAX_VERTICES || kv.iter().any(|v| !(v[0].is_finite() && v[1].is_finite())) {
            return Err(kin_err());
        }
        for (p, v) in pts.iter_mut().zip(kv) {
            *p = Vector2::new(v[0], mirror * v[1]);
        }
        let local = ConvexPolygon::hull(&pts[..kv.len()]).ok_or_else(kin_err)?;
        if local.area() <= 1e-6 {
            return Err(kin_err());
        }
        if !stance.iter().chain([stance_yaw_rad, swing_yaw_rad].iter()).all(|v| v.is_finite()) {
            return Err(SceneError::Kinematics(kv.clone()));
        }
        let kinematic = local.transformed(stance_yaw_rad, &stance);
        let f = params.foot;
        if !(f.length_m > 0.0
            && f.width_m > 0.0
            && f.margin_m >= 0.0
            && f.length_m.is_finite()
            && f.width_m.is_finite()
            && f.margin_m.is_finite())
        {
            return Err(SceneError::Foot(f));
        }
        let (hl, hw) = (0.5 * f.length_m + f.margin_m, 0.5 * f.width_m + f.margin_m);
        // The foot occupies L + R(α) F; it touches obstacle O iff L ∈ O ⊕ (−R(α) F) = O ⊕ R(α) F
        // (the rectangle is symmetric about the foothold).
        let foot = ConvexPolygon::rectangle(-hl, hl, -hw, hw).transformed(swing_yaw_rad, &Vector2::zeros());
        let mut scene = Scene { kinematic, ..Default::default() };
        let mut relevant = 0;
        for (index, ssv) in ssvs.iter().enumerate() {
            let err = |reason: String| SceneError::Obstacle { index, reason };
            ssv.validate().map_err(err)?;
            let ground = ssv.ground_polygon().ok_or_else(|| err("projection failed".into()))?;
            let mut o = ground.minkowski_sum(&foot).ok_or_else(|| err(format!("more than {MAX_VERTICES} vertices after enlargement")))?;
            if ssv.top_m() > params.max_step_over_height_m {
                o = shadow(&o, &stance, params.shadow_length_m).ok_or_else(|| err("large-obstacle enlargement failed".into()))?;
            }
            if !intersects(&o, &scene.kinematic) {
                continue;
            }
            relevant += 1;
            if scene.count == MAX_OBSTACLES {
                continue;
            }
            scene.obstacles[scene.count] = o;
            scene.count += 1;
        }
        if relevant > MAX_OBSTACLES {
            return Err(SceneError::TooMany(relevant));
        }
        Ok(scene)
    }

    /// The enlarged obstacles inside the reachable area.
    pub fn obstacles(&self) -> &[ConvexPolygon] {
        &self.obstacles[..self.count]
    }

    /// `x ∈ A_S` (6.88).
    pub fn is_valid(&self, x: &Vector2<f64>) -> bool {
        self.kinematic.contains(x) && !self.obstacles().iter().any(|o| o.contains_strictly(x))
    }
}

/// `o` extended away from `from` by `length` (Fig. 6.22d): the hull of `o` and of each vertex
/// moved along its ray from `from`.
fn shadow(o: &ConvexPolygon, from: &Vector2<f64>, length: f64) -> Option<ConvexPolygon> {
    let mut pts = [Vector2::zeros(); 2 * MAX_VERTICES];
    let n = o.vertices().len();
    for (i, v) in o.vertices().iter().enumerate() {
        let d = v - from;
        let len = d.norm();
        pts[i] = *v;
        pts[n + i] = if len > 1e-9 { v + d * (length / len) } else { *v };
    }
    let h = ConvexPolygon::hull(&pts[..2 * n]);
    match h {
        Some(h) => Some(h),
        // Too many vertices: fall back to the hull of the original and the moved centroid
        // corners of its bounding box (still convex, still a superset).
        None => {
            let (lo, hi) = o.bounds()?;
            let corners = [lo, Vector2::new(hi.x, lo.y), hi, Vector2::new(lo.x, hi.y)];
            let mut q = [Vector2::zeros(); 8];
            for (i, c) in corners.iter().enumerate() {
                let d = c - from;
                let len = d.norm().max(1e-9);
                q[i] = *c;
                q[4 + i] = c + d * (length / len);
            }
            ConvexPolygon::hull(&q)
        }
    }
}

/// Two convex polygons overlap with positive area (separating-axis test over the edges of
/// both; touching boundaries do not count).
pub fn intersects(a: &ConvexPolygon, b: &ConvexPolygon) -> bool {
    if a.vertices().len() < 3 || b.vertices().len() < 3 {
        return false;
    }
    // Bounding boxes apart by more than the margin: the polygons are disjoint, and for two
    // disjoint convex polygons one of their edges separates them (the test below would find
    // it) — the same answer without the edge loop.
    if let (Some((alo, ahi)), Some((blo, bhi))) = (a.bounds(), b.bounds()) {
        let m = super::polygon::SKIP_MARGIN_M;
        if alo.x > bhi.x + m || blo.x > ahi.x + m || alo.y > bhi.y + m || blo.y > ahi.y + m {
            return false;
        }
    }
    for (p, q) in [(a, b), (b, a)] {
        for j in 0..p.vertices().len() {
            let Some(h) = p.half_plane(j) else { continue };
            // q entirely on the outer side of p's edge j: separated.
            if q.vertices().iter().all(|v| h.excess(v) >= -super::polygon::EPS_M) {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::obstacles::ssv::SsvShape;

    #[test]
    fn kinematic_area_is_mirrored_for_the_right_foot_and_obstacles_enlarged() {
        let p = SceneParams::default();
        let left = Scene::build(&p, Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[]).unwrap();
        let right = Scene::build(&p, Vector2::zeros(), 0.0, SwingSide::Right, 0.0, &[]).unwrap();
        assert!(left.is_valid(&Vector2::new(0.0, 0.2)) && !left.is_valid(&Vector2::new(0.0, -0.2)));
        assert!(right.is_valid(&Vector2::new(0.0, -0.2)) && !right.is_valid(&Vector2::new(0.0, 0.2)));
        // A low box of 0.1 m side at x = 0.4, y = 0.2: the foot centre must keep half a foot
        // length + margin (0.14 m) from it in x.
        let low = Ssv { shape: SsvShape::Triangle([0.35, 0.15, 0.0], [0.45, 0.15, 0.0], [0.45, 0.25, 0.0]), radius_m: 0.0 };
        let s = Scene::build(&p, Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[low]).unwrap();
        assert_eq!(s.obstacles().len(), 1);
        assert!(!s.is_valid(&Vector2::new(0.30, 0.2)) && !s.is_valid(&Vector2::new(0.58, 0.16)));
        assert!(s.is_valid(&Vector2::new(0.20, 0.2)) && s.is_valid(&Vector2::new(0.60, 0.2)));
        // The same obstacle 0.2 m high cannot be over-stepped: the region behind it is invalid.
        let high = Ssv { shape: SsvShape::Triangle([0.35, 0.15, 0.2], [0.45, 0.15, 0.2], [0.45, 0.25, 0.2]), radius_m: 0.0 };
        let s = Scene::build(&p, Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[high]).unwrap();
        assert!(!s.is_valid(&Vector2::new(0.62, 0.2)), "behind a large obstacle");
        assert!(s.is_valid(&Vector2::new(0.20, 0.2)));
    }

    #[test]
    fn bad_input_names_the_problem() {
        let mut p = SceneParams::default();
        p.kinematics.vertices_m = vec![[0.0, 0.0], [1.0, 0.0]];
        assert!(matches!(Scene::build(&p, Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[]), Err(SceneError::Kinematics(_))));
        let bad = Ssv { shape: SsvShape::Point([0.3, 0.2, 0.0]), radius_m: -1.0 };
        let e = Scene::build(&SceneParams::default(), Vector2::zeros(), 0.0, SwingSide::Left, 0.0, &[bad]).unwrap_err();
        assert!(e.to_string().contains("obstacle 0") && e.to_string().contains("radius_m"), "{e}");
    }

    /// The bounding-box rejection in `intersects` gives the separating-axis test's answer:
    /// random convex polygons (hulls of random points) at random offsets, near and far.
    #[test]
    fn box_rejection_equals_the_separating_axis_test() {
        let plain = |a: &ConvexPolygon, b: &ConvexPolygon| {
            if a.vertices().len() < 3 || b.vertices().len() < 3 {
                return false;
            }
            for (p, q) in [(a, b), (b, a)] {
                for j in 0..p.vertices().len() {
                    let Some(h) = p.half_plane(j) else { continue };
                    if q.vertices().iter().all(|v| h.excess(v) >= -crate::obstacles::polygon::EPS_M) {
                        return false;
                    }
                }
            }
            true
        };
        let mut st = 11u64;
        let r = &mut || {
            st = st.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (st >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut apart, mut overlapping) = (0, 0);
        fn poly(r: &mut impl FnMut() -> f64, c: Vector2<f64>, s: f64) -> ConvexPolygon {
            let pts: Vec<Vector2<f64>> = (0..3 + (r() * 8.0) as usize).map(|_| c + Vector2::new(r() - 0.5, r() - 0.5) * s).collect();
            ConvexPolygon::hull(&pts).unwrap()
        }
        for _ in 0..20000 {
            let a = poly(r, Vector2::zeros(), 0.4);
            let off = Vector2::new(r() - 0.5, r() - 0.5) * 0.9;
            let b = poly(r, off, 0.3);
            let want = plain(&a, &b);
            assert_eq!(intersects(&a, &b), want);
            if want { overlapping += 1 } else { apart += 1 }
        }
        assert!(apart > 1000 && overlapping > 1000, "{apart} apart, {overlapping} overlapping");
    }
}
