//! Convex polygons in the ground plane (thesis section 6.6.1): the representation of both the
//! kinematic limits and the obstacles, "to allow fast calculations convex polytopes are chosen
//! ... They allow a fast projection to a feasible region".
//!
//! A [`ConvexPolygon`] keeps its vertices counter-clockwise; its half-plane form is
//! `{x | n_jᵀ x ≤ d_j}` for every edge `j` with the outward unit normal `n_j` — the complement
//! of the thesis's inequalities `a_jᵀ x > b_j` (6.86), which describe the outside of the edge.
//! All routines are plain `f64` geometry with fixed capacities ([`MAX_VERTICES`]); nothing
//! allocates.

use nalgebra::Vector2;

/// Vertex capacity of a polygon. A projected triangle SSV approximated with
/// [`super::ssv::ARC_SEGMENTS`] segments per vertex arc, enlarged by a rectangular foot, has
/// at most `3 (ARC_SEGMENTS + 1) + 4` vertices.
pub const MAX_VERTICES: usize = 40;

/// Numerical tolerance for "on the boundary", m.
pub const EPS_M: f64 = 1e-9;

/// A half-plane `{x | nᵀ x ≤ d}` with unit normal `n`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfPlane {
    pub n: Vector2<f64>,
    pub d: f64,
}

impl HalfPlane {
    /// Signed distance of `x` to the boundary line, positive outside.
    pub fn excess(&self, x: &Vector2<f64>) -> f64 {
        self.n.dot(x) - self.d
    }

    /// The half-plane through `p` with outward normal `n` (normalised here). `None` for a zero
    /// normal.
    pub fn through(p: &Vector2<f64>, n: &Vector2<f64>) -> Option<HalfPlane> {
        let len = n.norm();
        if !(len > 0.0 && len.is_finite()) {
            return None;
        }
        let n = n / len;
        Some(HalfPlane { n, d: n.dot(p) })
    }
}

/// A convex polygon with counter-clockwise vertices (possibly empty), with the half-plane of
/// every edge cached (`None` for a degenerate edge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ConvexPolygon {
    len: usize,
    v: [Vector2<f64>; MAX_VERTICES],
    h: [Option<HalfPlane>; MAX_VERTICES],
    /// Bounding box `[min, max]` (empty polygon: `[+∞, −∞]`).
    bb: [Vector2<f64>; 2],
}

impl Default for ConvexPolygon {
    fn default() -> Self {
        let inf = Vector2::repeat(f64::INFINITY);
        ConvexPolygon { len: 0, v: [Vector2::zeros(); MAX_VERTICES], h: [None; MAX_VERTICES], bb: [inf, -inf] }
    }
}

/// Margin of the pruning tests (distance lower bounds), m: far above the rounding of distances
/// at the scale of a step (1e-16 m), so a pruned candidate is farther for certain.
pub const SKIP_MARGIN_M: f64 = 1e-9;

/// A candidate whose distance is at least `lower_bound` is farther than the squared distance
/// `best_sq` by more than [`SKIP_MARGIN_M`].
#[inline]
pub fn farther_than(lower_bound: f64, best_sq: f64) -> bool {
    let l = lower_bound - SKIP_MARGIN_M;
    l > 0.0 && l * l > best_sq
}

/// Cross product `a × b` of two plane vectors.
pub fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Closest point to `p` on the segment `a`–`b`.
pub fn closest_on_segment(p: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>) -> Vector2<f64> {
    let ab = b - a;
    let l2 = ab.norm_squared();
    if l2 <= 0.0 {
        return *a;
    }
    let t = ((p - a).dot(&ab) / l2).clamp(0.0, 1.0);
    a + ab * t
}

impl ConvexPolygon {
    /// The vertices.
    pub fn vertices(&self) -> &[Vector2<f64>] {
        &self.v[..self.len]
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// The convex hull of `points` (Andrew's monotone chain; collinear points dropped). Points
    /// beyond [`MAX_VERTICES`] hull vertices are not representable: returns `None` then, or
    /// for non-finite input.
    pub fn hull(points: &[Vector2<f64>]) -> Option<ConvexPolygon> {
        if points.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
            return None;
        }
        // Sort a fixed-size copy by (x, y), in place (no allocation), ties by input position:
        // the order of a stable sort (the insertion sort used before, quadratic in the up to
        // 80 points of a shadow).
        let mut keyed = [(Vector2::zeros(), 0usize); 4 * MAX_VERTICES];
        if points.len() > keyed.len() {
            return None;
        }
        let n = points.len();
        for (i, (k, p)) in keyed.iter_mut().zip(points).enumerate() {
            *k = (*p, i);
        }
        let sorted = &mut keyed[..n];
        sorted.sort_unstable_by(|(a, i), (b, j)| (a.x, a.y).partial_cmp(&(b.x, b.y)).unwrap_or(std::cmp::Ordering::Equal).then(i.cmp(j)));
        let mut buf = [Vector2::zeros(); 4 * MAX_VERTICES];
        for (b, (p, _)) in buf.iter_mut().zip(sorted.iter()) {
            *b = *p;
        }
        let pts = &buf[..n];
        let mut out = ConvexPolygon::default();
        if n == 0 {
            return Some(out);
        }
        let mut hull = [Vector2::zeros(); 4 * MAX_VERTICES + 1];
        let mut k = 0usize;
        for p in pts.iter() {
            while k >= 2 && cross(&(hull[k - 1] - hull[k - 2]), &(p - hull[k - 2])) <= 0.0 {
                k -= 1;
            }
            hull[k] = *p;
            k += 1;
        }
        let lower = k + 1;
        for p in pts.iter().rev().skip(1) {
            while k >= lower && cross(&(hull[k - 1] - hull[k - 2]), &(p - hull[k - 2])) <= 0.0 {
                k -= 1;
            }
            hull[k] = *p;
            k += 1;
        }
        let count = if n == 1 { 1 } else { k - 1 };
        if count > MAX_VERTICES {
            return None;
        }
        out.v[..count].copy_from_slice(&hull[..count]);
        out.len = count;
        out.update_planes();
        Some(out)
    }

    /// The axis-aligned rectangle `[x0, x1] × [y0, y1]`.
    pub fn rectangle(x0: f64, x1: f64, y0: f64, y1: f64) -> ConvexPolygon {
        let mut p = ConvexPolygon::default();
        for (i, (x, y)) in [(x0, y0), (x1, y0), (x1, y1), (x0, y1)].into_iter().enumerate() {
            p.v[i] = Vector2::new(x, y);
        }
        p.len = 4;
        p.update_planes();
        p
    }

    /// Recomputes the cached edge half-planes and the bounding box.
    fn update_planes(&mut self) {
        let inf = Vector2::repeat(f64::INFINITY);
        self.bb = self.v[..self.len].iter().fold([inf, -inf], |[lo, hi], p| [lo.inf(p), hi.sup(p)]);
        for j in 0..self.len {
            let (a, b) = self.edge(j);
            let t = b - a;
            self.h[j] = HalfPlane::through(&a, &Vector2::new(t.y, -t.x));
        }
    }

    /// Edge `j` from vertex `j` to vertex `j + 1`.
    pub fn edge(&self, j: usize) -> (Vector2<f64>, Vector2<f64>) {
        (self.v[j], self.v[(j + 1) % self.len])
    }

    /// The edges `(from, to, half-plane)` in order, as [`edge`](Self::edge) and
    /// [`half_plane`](Self::half_plane) give them.
    pub fn edges(&self) -> impl Iterator<Item = (Vector2<f64>, Vector2<f64>, Option<HalfPlane>)> + '_ {
        let v = self.vertices();
        (0..v.len()).map(move |j| (v[j], v[if j + 1 == v.len() { 0 } else { j + 1 }], self.h[j]))
    }

    /// The half-plane of edge `j` (outward normal). `None` for a degenerate edge.
    pub fn half_plane(&self, j: usize) -> Option<HalfPlane> {
        self.h[j]
    }

    /// Largest signed distance of `x` outside the edges' lines: `≤ 0` inside (for a polygon
    /// with at least three vertices; `+∞` for fewer).
    pub fn excess(&self, x: &Vector2<f64>) -> f64 {
        if self.len < 3 {
            return f64::INFINITY;
        }
        self.h[..self.len].iter().flatten().map(|h| h.excess(x)).fold(f64::NEG_INFINITY, f64::max)
    }

    /// Distance from `x` to the bounding box (0 inside): a lower bound of the distance to the
    /// polygon. `+∞` for an empty polygon.
    pub fn box_distance(&self, x: &Vector2<f64>) -> f64 {
        if self.len == 0 {
            return f64::INFINITY;
        }
        let dx = (self.bb[0].x - x.x).max(x.x - self.bb[1].x).max(0.0);
        let dy = (self.bb[0].y - x.y).max(x.y - self.bb[1].y).max(0.0);
        dx.hypot(dy)
    }

    /// `x` is more than `margin` outside the bounding box (a cheap rejection test).
    fn outside_box(&self, x: &Vector2<f64>, margin: f64) -> bool {
        x.x < self.bb[0].x - margin || x.y < self.bb[0].y - margin || x.x > self.bb[1].x + margin || x.y > self.bb[1].y + margin
    }

    /// `x` lies strictly inside (more than [`EPS_M`] from every edge): `excess(x) < −EPS_M`,
    /// stopping at the first edge that fails (a NaN excess is skipped, as `f64::max` does).
    pub fn contains_strictly(&self, x: &Vector2<f64>) -> bool {
        self.len >= 3 && !self.outside_box(x, 0.0) && !self.h[..self.len].iter().flatten().any(|h| h.excess(x) >= -EPS_M)
    }

    /// `x` lies inside or on the boundary (within [`EPS_M`]): `excess(x) <= EPS_M`, stopping at
    /// the first edge that fails.
    pub fn contains(&self, x: &Vector2<f64>) -> bool {
        self.len >= 3 && !self.outside_box(x, 2.0 * EPS_M) && !self.h[..self.len].iter().flatten().any(|h| h.excess(x) > EPS_M)
    }

    /// The point of the polygon closest to `x` (`x` itself inside). `None` if empty.
    pub fn closest_point(&self, x: &Vector2<f64>) -> Option<Vector2<f64>> {
        match self.len {
            0 => None,
            1 => Some(self.v[0]),
            2 => Some(closest_on_segment(x, &self.v[0], &self.v[1])),
            _ if self.contains(x) => Some(*x),
            _ => self.closest_boundary_point(x),
        }
    }

    /// The point of the boundary closest to `x` (also for `x` inside): the first edge's
    /// closest point at the smallest distance. An edge farther than the best so far by more
    /// than [`SKIP_MARGIN_M`] already along its normal (the distance to its line bounds the
    /// distance to it from below) is not projected onto: the same result.
    pub fn closest_boundary_point(&self, x: &Vector2<f64>) -> Option<Vector2<f64>> {
        let mut best: Option<(f64, Vector2<f64>)> = None;
        for j in 0..self.len {
            if let (Some((bd, _)), Some(h)) = (best, self.h[j])
                && farther_than(h.excess(x).abs(), bd)
            {
                continue;
            }
            let (a, b) = self.edge(j);
            let c = closest_on_segment(x, &a, &b);
            let d = (c - x).norm_squared();
            if best.is_none_or(|(bd, _)| d < bd) {
                best = Some((d, c));
            }
        }
        best.map(|(_, c)| c)
    }

    /// `self ∩ h` (Sutherland–Hodgman against one half-plane).
    pub fn clip(&self, h: &HalfPlane) -> ConvexPolygon {
        let mut out = ConvexPolygon::default();
        for j in 0..self.len {
            let (a, b) = self.edge(j);
            let (ea, eb) = (h.excess(&a), h.excess(&b));
            if ea <= 0.0 {
                out.push(a);
            }
            if (ea < 0.0 && eb > 0.0) || (ea > 0.0 && eb < 0.0) {
                out.push(a + (b - a) * (ea / (ea - eb)));
            }
        }
        out.dedup();
        out.update_planes();
        out
    }

    fn push(&mut self, p: Vector2<f64>) {
        if self.len < MAX_VERTICES {
            self.v[self.len] = p;
            self.len += 1;
        }
    }

    /// Drops consecutive duplicate vertices (within [`EPS_M`]).
    fn dedup(&mut self) {
        let mut k = 0;
        for i in 0..self.len {
            let p = self.v[i];
            if k == 0 || (p - self.v[k - 1]).norm() > EPS_M {
                self.v[k] = p;
                k += 1;
            }
        }
        while k > 1 && (self.v[k - 1] - self.v[0]).norm() <= EPS_M {
            k -= 1;
        }
        self.len = k;
    }

    /// Minkowski sum `self ⊕ other`: the edges of both polygons merged by angle, starting at
    /// the sum of their lowest vertices (linear time). `None` if the operands have more than
    /// [`MAX_VERTICES`] vertices together or one is empty.
    pub fn minkowski_sum(&self, other: &ConvexPolygon) -> Option<ConvexPolygon> {
        let (n, m) = (self.len, other.len);
        if n == 0 || m == 0 || n + m > MAX_VERTICES {
            return None;
        }
        let lowest = |p: &ConvexPolygon| {
            (0..p.len)
                .min_by(|&i, &j| (p.v[i].y, p.v[i].x).partial_cmp(&(p.v[j].y, p.v[j].x)).unwrap_or(std::cmp::Ordering::Equal))
                .unwrap_or(0)
        };
        let (i0, j0) = (lowest(self), lowest(other));
        let mut out = ConvexPolygon::default();
        let (mut i, mut j) = (0, 0);
        while i < n || j < m {
            out.push(self.v[(i0 + i) % n] + other.v[(j0 + j) % m]);
            let ea = self.v[(i0 + i + 1) % n] - self.v[(i0 + i) % n];
            let eb = other.v[(j0 + j + 1) % m] - other.v[(j0 + j) % m];
            let c = cross(&ea, &eb);
            if j >= m || (i < n && c > 0.0) {
                i += 1;
            } else if i >= n || c < 0.0 {
                j += 1;
            } else {
                i += 1;
                j += 1;
            }
        }
        // Merge collinear runs (parallel edges of the operands) and duplicates.
        out.dedup();
        let mut k = 0;
        let len = out.len;
        let mut keep = [Vector2::zeros(); MAX_VERTICES];
        for t in 0..len {
            let (prev, cur, next) = (out.v[(t + len - 1) % len], out.v[t], out.v[(t + 1) % len]);
            if cross(&(cur - prev), &(next - cur)).abs() > 1e-15 {
                keep[k] = cur;
                k += 1;
            }
        }
        out.v[..k].copy_from_slice(&keep[..k]);
        out.len = k;
        out.update_planes();
        Some(out)
    }

    /// The polygon moved by `t` and turned by `yaw` about the origin first.
    pub fn transformed(&self, yaw_rad: f64, t: &Vector2<f64>) -> ConvexPolygon {
        let (s, c) = yaw_rad.sin_cos();
        let mut out = *self;
        for p in out.v[..out.len].iter_mut() {
            *p = Vector2::new(c * p.x - s * p.y, s * p.x + c * p.y) + t;
        }
        out.update_planes();
        out
    }

    /// Area (shoelace).
    pub fn area(&self) -> f64 {
        0.5 * (0..self.len)
            .map(|j| {
                let (a, b) = self.edge(j);
                cross(&a, &b)
            })
            .sum::<f64>()
    }

    /// Axis-aligned bounding box `(min, max)`; `None` if empty.
    pub fn bounds(&self) -> Option<(Vector2<f64>, Vector2<f64>)> {
        (self.len > 0).then_some((self.bb[0], self.bb[1]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64) -> Vector2<f64> {
        Vector2::new(x, y)
    }

    #[test]
    fn hull_of_a_square_with_an_interior_point_is_the_square_ccw() {
        let h = ConvexPolygon::hull(&[v(1.0, 1.0), v(0.0, 0.0), v(0.5, 0.5), v(1.0, 0.0), v(0.0, 1.0), v(0.5, 0.0)]).unwrap();
        assert_eq!(h.vertices().len(), 4);
        assert!((h.area() - 1.0).abs() < 1e-12, "ccw area {}", h.area());
    }

    #[test]
    fn closest_point_and_containment() {
        let sq = ConvexPolygon::rectangle(0.0, 1.0, 0.0, 1.0);
        assert!(sq.contains_strictly(&v(0.5, 0.5)));
        assert!(!sq.contains_strictly(&v(1.0, 0.5)) && sq.contains(&v(1.0, 0.5)));
        assert_eq!(sq.closest_point(&v(2.0, 0.5)).unwrap(), v(1.0, 0.5));
        assert_eq!(sq.closest_point(&v(2.0, 3.0)).unwrap(), v(1.0, 1.0));
        assert_eq!(sq.closest_point(&v(0.2, 0.3)).unwrap(), v(0.2, 0.3));
        assert!((sq.excess(&v(0.5, -0.25)) - 0.25).abs() < 1e-15);
    }

    #[test]
    fn clipping_halves_a_square() {
        let sq = ConvexPolygon::rectangle(0.0, 1.0, 0.0, 1.0);
        let h = HalfPlane::through(&v(0.5, 0.0), &v(1.0, 0.0)).unwrap();
        let c = sq.clip(&h);
        assert!((c.area() - 0.5).abs() < 1e-12);
        let diag = HalfPlane::through(&v(0.0, 0.0), &v(1.0, 1.0)).unwrap();
        assert!(sq.clip(&diag).area() < 1e-12, "only the corner (0,0) stays");
    }

    #[test]
    fn minkowski_sum_of_two_squares_adds_the_sides() {
        let a = ConvexPolygon::rectangle(0.0, 1.0, 0.0, 1.0);
        let b = ConvexPolygon::rectangle(-0.1, 0.1, -0.2, 0.2);
        let s = a.minkowski_sum(&b).unwrap();
        assert!((s.area() - 1.2 * 1.4).abs() < 1e-12);
        // Same as the hull of all pairwise vertex sums, for polygons in general position.
        let tri = ConvexPolygon::hull(&[v(0.0, 0.0), v(1.0, 0.2), v(0.3, 0.9)]).unwrap();
        let rot = b.transformed(0.3, &v(0.0, 0.0));
        let mut sums = Vec::new();
        for p in tri.vertices() {
            for q in rot.vertices() {
                sums.push(p + q);
            }
        }
        let reference = ConvexPolygon::hull(&sums).unwrap();
        let merged = tri.minkowski_sum(&rot).unwrap();
        assert_eq!(merged.vertices().len(), reference.vertices().len());
        assert!((merged.area() - reference.area()).abs() < 1e-12);
        let r = b.transformed(std::f64::consts::FRAC_PI_2, &v(1.0, 0.0));
        assert!((r.area() - 0.08).abs() < 1e-12);
        let (lo, hi) = r.bounds().unwrap();
        assert!((lo - v(0.8, -0.1)).norm() < 1e-12 && (hi - v(1.2, 0.1)).norm() < 1e-12);
    }

    /// A small deterministic generator (no dependency in unit tests).
    fn lcg(state: &mut u64) -> f64 {
        *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*state >> 11) as f64 / (1u64 << 53) as f64
    }

    /// The hull as computed before the in-place sort: insertion sort, then the same chain.
    fn hull_insertion_sorted(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
        let mut pts = points.to_vec();
        for i in 1..pts.len() {
            let mut j = i;
            while j > 0 && (pts[j - 1].x, pts[j - 1].y) > (pts[j].x, pts[j].y) {
                pts.swap(j - 1, j);
                j -= 1;
            }
        }
        let mut hull: Vec<Vector2<f64>> = Vec::new();
        for p in &pts {
            while hull.len() >= 2 && cross(&(hull[hull.len() - 1] - hull[hull.len() - 2]), &(p - hull[hull.len() - 2])) <= 0.0 {
                hull.pop();
            }
            hull.push(*p);
        }
        let lower = hull.len() + 1;
        for p in pts.iter().rev().skip(1) {
            while hull.len() >= lower && cross(&(hull[hull.len() - 1] - hull[hull.len() - 2]), &(p - hull[hull.len() - 2])) <= 0.0 {
                hull.pop();
            }
            hull.push(*p);
        }
        if pts.len() > 1 {
            hull.pop();
        }
        hull
    }

    /// The pruned/early-out routines return bit for bit what their plain definitions return:
    /// the hull (sorted in place vs insertion sort, duplicates and ±0 included), `contains`
    /// and `contains_strictly` (vs `excess`), `closest_boundary_point` (vs projecting onto
    /// every edge), on random polygons (hulls, clipped, Minkowski sums) and query points.
    #[test]
    fn pruned_routines_equal_their_plain_definitions_bitwise() {
        let mut st = 7u64;
        let mut checked = 0;
        for case in 0..400 {
            let n = 1 + (lcg(&mut st) * 60.0) as usize;
            let mut pts: Vec<Vector2<f64>> = (0..n).map(|_| v(lcg(&mut st) - 0.5, lcg(&mut st) - 0.5)).collect();
            if case % 3 == 0 {
                // duplicates, ±0 and collinear points
                pts.push(pts[0]);
                pts.push(v(0.0, 0.1));
                pts.push(v(-0.0, 0.1));
                pts.push(v(0.2, 0.0));
                pts.push(v(0.2, -0.0));
            }
            let h = ConvexPolygon::hull(&pts).unwrap();
            let r = hull_insertion_sorted(&pts);
            let b = |w: &[Vector2<f64>]| w.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect::<Vec<_>>();
            assert_eq!(b(h.vertices()), b(&r), "hull of case {case}");
            let cut = HalfPlane::through(&v(lcg(&mut st) - 0.5, lcg(&mut st) - 0.5), &v(lcg(&mut st) - 0.5, lcg(&mut st) - 0.5)).unwrap();
            let foot = ConvexPolygon::rectangle(-0.14, 0.14, -0.075, 0.075).transformed(lcg(&mut st), &v(0.0, 0.0));
            let polys = [h, h.clip(&cut), h.minkowski_sum(&foot).unwrap_or(h)];
            for p in &polys {
                for _ in 0..50 {
                    let x = v(1.6 * lcg(&mut st) - 0.8, 1.6 * lcg(&mut st) - 0.8);
                    let plain_in = !p.outside_box(&x, 2.0 * EPS_M) && p.excess(&x) <= EPS_M;
                    let plain_strict = !p.outside_box(&x, 0.0) && p.excess(&x) < -EPS_M;
                    assert_eq!(p.contains(&x), plain_in);
                    assert_eq!(p.contains_strictly(&x), plain_strict);
                    let mut best: Option<(f64, Vector2<f64>)> = None;
                    for j in 0..p.len {
                        let (a, e) = p.edge(j);
                        let c = closest_on_segment(&x, &a, &e);
                        let d = (c - x).norm_squared();
                        if best.is_none_or(|(bd, _)| d < bd) {
                            best = Some((d, c));
                        }
                    }
                    let got = p.closest_boundary_point(&x).map(|c| (c.x.to_bits(), c.y.to_bits()));
                    assert_eq!(got, best.map(|(_, c)| (c.x.to_bits(), c.y.to_bits())));
                    assert!(p.box_distance(&x) <= p.closest_point(&x).map_or(f64::INFINITY, |c| (c - x).norm()) + 1e-15);
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 400 * 3 * 50);
    }
}
