//! Support polygon and ZMP margin (thesis 2.2.1, Figure 2.3: "Defining the support polygon as
//! the minimal convex hull of all active contact points ... the robot is dynamically balanced
//! ... if the ZMP lies strictly inside it").
//!
//! Feet are rectangles `sole_length × sole_width` centred at the foot reference point and
//! turned by the foot heading. Everything is fixed-size (at most 8 corners), no allocation.

use nalgebra::Vector2;

/// Sole dimensions of a foot, m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sole {
    pub length_m: f64,
    pub width_m: f64,
}

impl Default for Sole {
    /// 0.24 m × 0.11 m: an estimate of LOLA's sole until the robot model provides it.
    fn default() -> Self {
        Sole { length_m: 0.24, width_m: 0.11 }
    }
}

/// A convex polygon of at most 8 vertices, counter-clockwise.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Polygon {
    pub v: [Vector2<f64>; 8],
    pub n: usize,
}

fn cross(o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
}

impl Polygon {
    /// Convex hull (Andrew's monotone chain) of up to 8 points.
    pub fn hull(points: &[Vector2<f64>]) -> Polygon {
        let mut pts = [Vector2::zeros(); 8];
        let m = points.len().min(8);
        pts[..m].copy_from_slice(&points[..m]);
        let pts = &mut pts[..m];
        pts.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
        let mut h = [Vector2::zeros(); 17];
        let mut k = 0;
        for p in pts.iter() {
            while k >= 2 && cross(&h[k - 2], &h[k - 1], p) <= 0.0 {
                k -= 1;
            }
            h[k] = *p;
            k += 1;
        }
        let lower = k + 1;
        for p in pts.iter().rev().skip(1) {
            while k >= lower && cross(&h[k - 2], &h[k - 1], p) <= 0.0 {
                k -= 1;
            }
            h[k] = *p;
            k += 1;
        }
        let n = k.saturating_sub(1).min(8);
        let mut poly = Polygon::default();
        poly.v[..n].copy_from_slice(&h[..n]);
        poly.n = n;
        poly
    }

    /// Signed distance of `p` to the boundary: positive inside, negative outside.
    pub fn signed_distance(&self, p: &Vector2<f64>) -> f64 {
        if self.n < 3 {
            return f64::NEG_INFINITY;
        }
        let mut inside = true;
        let mut d_min = f64::INFINITY;
        for i in 0..self.n {
            let a = self.v[i];
            let b = self.v[(i + 1) % self.n];
            let e = b - a;
            let len = e.norm();
            if len <= 0.0 {
                continue;
            }
            // Left of a CCW edge is inside.
            if cross(&a, &b, p) < 0.0 {
                inside = false;
            }
            let s = ((p - a).dot(&e) / (len * len)).clamp(0.0, 1.0);
            d_min = d_min.min((p - (a + e * s)).norm());
        }
        if inside { d_min } else { -d_min }
    }
}

/// Corners of a sole at `(x, y)` with heading `yaw`.
pub fn sole_corners(x: f64, y: f64, yaw: f64, sole: &Sole) -> [Vector2<f64>; 4] {
    let (s, c) = yaw.sin_cos();
    let (l, w) = (0.5 * sole.length_m, 0.5 * sole.width_m);
    let f = |dx: f64, dy: f64| Vector2::new(x + c * dx - s * dy, y + s * dx + c * dy);
    [f(l, w), f(-l, w), f(-l, -w), f(l, -w)]
}

/// The support polygon of the feet in contact; `feet[i] = (x, y, yaw)`.
pub fn support_polygon(feet: &[(f64, f64, f64); 2], contact: [bool; 2], sole: &Sole) -> Polygon {
    let mut pts = [Vector2::zeros(); 8];
    let mut n = 0;
    for i in 0..2 {
        if contact[i] {
            let (x, y, yaw) = feet[i];
            pts[n..n + 4].copy_from_slice(&sole_corners(x, y, yaw, sole));
            n += 4;
        }
    }
    Polygon::hull(&pts[..n])
}

/// Signed distance of the ZMP to the support polygon, m (positive inside); `-∞` in flight.
pub fn zmp_margin(zmp: &Vector2<f64>, feet: &[(f64, f64, f64); 2], contact: [bool; 2], sole: &Sole) -> f64 {
    support_polygon(feet, contact, sole).signed_distance(zmp)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn single_foot_margin() {
        let sole = Sole::default();
        let feet = [(0.0, -0.1, 0.0), (0.0, 0.1, 0.0)];
        let m = zmp_margin(&Vector2::new(0.0, -0.1), &feet, [true, false], &sole);
        assert!((m - 0.055).abs() < 1e-12, "{m}");
        let out = zmp_margin(&Vector2::new(0.0, 0.0), &feet, [true, false], &sole);
        assert!((out + 0.045).abs() < 1e-12, "{out}");
    }

    #[test]
    fn double_support_hull_spans_both_feet() {
        let sole = Sole::default();
        let feet = [(0.0, -0.1, 0.0), (0.4, 0.1, 0.0)];
        let p = support_polygon(&feet, [true, true], &sole);
        assert_eq!(p.n, 6);
        let mid = zmp_margin(&Vector2::new(0.2, 0.0), &feet, [true, true], &sole);
        assert!(mid > 0.05, "{mid}");
        assert!(zmp_margin(&Vector2::new(0.2, 0.2), &feet, [true, true], &sole) < 0.0);
        assert_eq!(zmp_margin(&Vector2::zeros(), &feet, [false, false], &sole), f64::NEG_INFINITY);
    }
}
