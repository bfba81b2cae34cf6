//! Swept-sphere volumes (SSV) of the environment model and their ground projection (thesis
//! section 6.6.1, Figure 6.22b; the SSV map of section 3.3.2): "the SSV-objects are projected
//! on the ground, and then the three types of SSV-Objects (sphere, line and triangle SSV) are
//! represented as polytopes" — one convex polygon per object (6.90).
//!
//! An SSV is the Minkowski sum of a point, segment or triangle with a sphere of radius `r`.
//! Its ground projection is the convex hull of discs of radius `r` around the projected
//! vertices. The discs are replaced by *circumscribed* regular polygons with
//! [`ARC_SEGMENTS`] sides, so the polygon contains the exact projection (conservative: a
//! foothold outside the polygon is outside the obstacle) and exceeds it by at most
//! `r (1/cos(π/ARC_SEGMENTS) − 1)` (8 % of `r` for 8 sides).

use super::polygon::{ConvexPolygon, MAX_VERTICES};
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Sides of the polygon that replaces a projected sphere.
pub const ARC_SEGMENTS: usize = 8;

/// The core of a swept-sphere volume, in world coordinates, m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SsvShape {
    /// Sphere SSV (point swept by the sphere).
    Point([f64; 3]),
    /// Line SSV (capsule).
    Line([f64; 3], [f64; 3]),
    /// Triangle SSV.
    Triangle([f64; 3], [f64; 3], [f64; 3]),
}

/// A swept-sphere volume: core shape and radius, m.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ssv {
    pub shape: SsvShape,
    pub radius_m: f64,
}

impl Ssv {
    fn core(&self) -> ([Vector3<f64>; 3], usize) {
        let v = |p: [f64; 3]| Vector3::new(p[0], p[1], p[2]);
        match self.shape {
            SsvShape::Point(a) => ([v(a), v(a), v(a)], 1),
            SsvShape::Line(a, b) => ([v(a), v(b), v(b)], 2),
            SsvShape::Triangle(a, b, c) => ([v(a), v(b), v(c)], 3),
        }
    }

    /// Highest point of the volume, m (its top: core height plus radius).
    pub fn top_m(&self) -> f64 {
        let (pts, n) = self.core();
        pts[..n].iter().map(|p| p.z).fold(f64::NEG_INFINITY, f64::max) + self.radius_m
    }

    /// Checks that all numbers are finite and the radius is non-negative; the error names the
    /// offending field.
    pub fn validate(&self) -> Result<(), String> {
        let (pts, n) = self.core();
        if pts[..n].iter().any(|p| !p.iter().all(|x| x.is_finite())) {
            return Err(format!("SSV {:?}: vertex coordinates must be finite", self.shape));
        }
        if !(self.radius_m.is_finite() && self.radius_m >= 0.0) {
            return Err(format!("SSV radius_m must be finite and >= 0, found {}", self.radius_m));
        }
        Ok(())
    }

    /// The conservative ground projection (module doc). `None` for invalid input.
    pub fn ground_polygon(&self) -> Option<ConvexPolygon> {
        self.validate().ok()?;
        let (pts, n) = self.core();
        let mut buf = [Vector2::zeros(); 3 * ARC_SEGMENTS];
        let mut k = 0;
        let r = self.radius_m / (std::f64::consts::PI / ARC_SEGMENTS as f64).cos();
        for p in &pts[..n] {
            if self.radius_m == 0.0 {
                buf[k] = p.xy();
                k += 1;
                continue;
            }
            for s in 0..ARC_SEGMENTS {
                let a = 2.0 * std::f64::consts::PI * (s as f64 + 0.5) / ARC_SEGMENTS as f64;
                buf[k] = p.xy() + Vector2::new(a.cos(), a.sin()) * r;
                k += 1;
            }
        }
        let h = ConvexPolygon::hull(&buf[..k])?;
        debug_assert!(h.vertices().len() <= MAX_VERTICES);
        Some(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projected_sphere_contains_the_disc_and_stays_close_to_it() {
        let s = Ssv { shape: SsvShape::Point([1.0, 2.0, 0.3]), radius_m: 0.1 };
        let p = s.ground_polygon().unwrap();
        let c = Vector2::new(1.0, 2.0);
        for k in 0..360 {
            let a = (k as f64).to_radians();
            let on_disc = c + Vector2::new(a.cos(), a.sin()) * 0.1;
            assert!(p.contains(&on_disc), "disc point {on_disc:?} outside");
        }
        let far = p.vertices().iter().map(|v| (v - c).norm()).fold(0.0, f64::max);
        assert!(far <= 0.1 / (std::f64::consts::PI / 8.0).cos() + 1e-12);
        assert!((s.top_m() - 0.4).abs() < 1e-15);
    }

    #[test]
    fn projected_capsule_and_triangle() {
        let l = Ssv { shape: SsvShape::Line([0.0, 0.0, 0.0], [1.0, 0.0, 0.5]), radius_m: 0.05 };
        let p = l.ground_polygon().unwrap();
        assert!(p.contains(&Vector2::new(0.5, 0.049)) && !p.contains(&Vector2::new(0.5, 0.06)));
        let t = Ssv { shape: SsvShape::Triangle([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), radius_m: 0.0 };
        let p = t.ground_polygon().unwrap();
        assert_eq!(p.vertices().len(), 3);
        assert!((p.area() - 0.5).abs() < 1e-12);
        assert!(Ssv { shape: SsvShape::Point([f64::NAN, 0.0, 0.0]), radius_m: 0.1 }.ground_polygon().is_none());
    }
}
