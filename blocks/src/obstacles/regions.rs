//! Safe convex regions, thesis section 6.6.2, Algorithm 4 ("Dividing A_S in convex regions"):
//! the valid area `A_S` is covered by convex valid regions `C_V` grown around seed points, so
//! that the closest valid foothold to any point is the best of the projections onto the
//! regions ([`super::foothold`]).
//!
//! Seeds: the ideal footstep location first ("valid per definition"), then points along every
//! boundary of `Ā_S` (obstacle edges just outside the obstacle, kinematic edges just inside,
//! every `grid_step_m` and at the corners), then a grid over the reachable area `A` (the
//! kinematic polygon's bounding box). Frame: the scene and the regions are in the planning
//! frame `P`, and so is this interior grid (along `P`'s axes, not the stance foot's): which
//! seeds are tried, and possibly which regions are found, depends on the walking direction.
//! The boundary seeds turn with the scene; in the tested scene (`yaw_invariance.rs`) the
//! regions and the closest valid footholds did too, but the seed count did not.
//! `blocks/tests/obstacles_footholds.rs` pins this grid bit for bit against its reference. Corners where two boundaries cross get a seed on the
//! bisector of their valid sides. The boundary and corner seeds are our addition: the closest valid
//! point to an infeasible foothold always lies on such a boundary, and an interior grid alone
//! leaves thin uncovered slivers along the obstacles (measured on random scenes: the best
//! projection was then up to 8.5 mm farther than the exact closest point in 4 % of the cases). A seed is used if it is valid
//! and not inside a region found before (line 13, "remove C_Vk from A_S": searching again
//! there would only repeat a region). For one seed (lines 6–12): start from the kinematic
//! polygon; repeatedly take the obstacle boundary closest to the seed (line 8), add its
//! supporting line — through the closest point, normal to the seed-to-point direction — as an
//! inequality of `C_Vk` (line 9; by the obstacle's convexity this line keeps the whole
//! obstacle out), and drop every obstacle that no longer overlaps the region (line 10), until
//! none is left (line 12). The result is convex, valid, and contains the seed.
//!
//! Regions are computed once per physical step (6.6.4); [`SafeRegions`] has a fixed capacity
//! and reuses its storage.

use super::foothold::segment_intersection;
use super::polygon::{ConvexPolygon, EPS_M, HalfPlane, farther_than};
use super::scene::{MAX_OBSTACLES, Scene, intersects};
use nalgebra::Vector2;

/// Region capacity.
pub const MAX_REGIONS: usize = 64;

/// The set of convex valid regions `C_V` of one step.
#[derive(Clone, Debug, PartialEq)]
pub struct SafeRegions {
    regions: [ConvexPolygon; MAX_REGIONS],
    count: usize,
    /// Seeds tried (valid or not) in the last [`find_convex_regions`].
    pub seeds_tried: usize,
    /// The capacity was reached before all seeds were tried.
    pub truncated: bool,
}

impl Default for SafeRegions {
    fn default() -> Self {
        SafeRegions { regions: [ConvexPolygon::default(); MAX_REGIONS], count: 0, seeds_tried: 0, truncated: false }
    }
}

impl SafeRegions {
    pub fn regions(&self) -> &[ConvexPolygon] {
        &self.regions[..self.count]
    }

    /// `x` lies in one of the regions.
    pub fn covers(&self, x: &Vector2<f64>) -> bool {
        self.regions().iter().any(|r| r.contains(x))
    }
}

/// Algorithm 4 for `scene`, seeded with `ideal` first and then a grid of spacing
/// `grid_step_m` over the reachable area; fills `out`. Regions thinner than 1 mm² are dropped.
pub fn find_convex_regions(scene: &Scene, ideal: &Vector2<f64>, grid_step_m: f64, out: &mut SafeRegions) {
    out.count = 0;
    out.seeds_tried = 0;
    out.truncated = false;
    let mut hint = 0;
    // Line 7 for every seed: the obstacles overlapping the kinematic polygon, where each
    // region starts.
    let mut active = [false; MAX_OBSTACLES];
    for (a, o) in active.iter_mut().zip(scene.obstacles()) {
        *a = intersects(o, &scene.kinematic);
    }
    let grow_from = |p: &Vector2<f64>, out: &mut SafeRegions, hint: &mut usize| grow_from(scene, &active, p, out, hint);
    grow_from(ideal, out, &mut hint);
    if !(grid_step_m.is_finite() && grid_step_m > 0.0) {
        return;
    }
    // Boundary seeds, offset by 0.1 mm to the valid side of each edge.
    let offset = 1e-4;
    for (poly, outward) in std::iter::once((&scene.kinematic, -1.0)).chain(scene.obstacles().iter().map(|o| (o, 1.0))) {
        for j in 0..poly.vertices().len() {
            let (a, b) = poly.edge(j);
            let Some(h) = poly.half_plane(j) else { continue };
            let len = (b - a).norm();
            let n = ((len / grid_step_m).ceil() as usize).clamp(1, 1000);
            for k in 0..=n {
                if out.count == MAX_REGIONS {
                    out.truncated = true;
                    return;
                }
                let p = a + (b - a) * (k as f64 / n as f64) + h.n * (outward * offset);
                grow_from(&p, out, &mut hint);
            }
        }
    }
    // Corners of the arrangement: where an obstacle edge crosses the kinematic boundary or
    // another obstacle's edge, a seed on the bisector of the two valid sides.
    let polys = || std::iter::once((&scene.kinematic, -1.0)).chain(scene.obstacles().iter().map(|o| (o, 1.0)));
    for (i, (p1, s1)) in polys().enumerate() {
        for (p2, s2) in polys().skip(i + 1) {
            let (Some((lo1, hi1)), Some((lo2, hi2))) = (p1.bounds(), p2.bounds()) else { continue };
            if lo1.x > hi2.x || lo2.x > hi1.x || lo1.y > hi2.y || lo2.y > hi1.y {
                // Disjoint bounding boxes: no edges cross. (The kinematic polygon contains or
                // overlaps every obstacle in the scene, so it is never skipped wrongly.)
                continue;
            }
            for (a, b, h1) in p1.edges() {
                let Some(h1) = h1 else { continue };
                for (c, d, h2) in p2.edges() {
                    let Some(h2) = h2 else { continue };
                    let Some(x) = segment_intersection(&a, &b, &c, &d) else { continue };
                    let dir = h1.n * s1 + h2.n * s2;
                    if dir.norm() < 1e-9 {
                        continue;
                    }
                    if out.count == MAX_REGIONS {
                        out.truncated = true;
                        return;
                    }
                    grow_from(&(x + dir.normalize() * offset), out, &mut hint);
                }
            }
        }
    }
    let Some((lo, hi)) = scene.kinematic.bounds() else { return };
    let nx = (((hi.x - lo.x) / grid_step_m).floor() as usize).min(1000);
    let ny = (((hi.y - lo.y) / grid_step_m).floor() as usize).min(1000);
    for i in 0..=nx {
        for j in 0..=ny {
            if out.count == MAX_REGIONS {
                out.truncated = true;
                return;
            }
            let seed = Vector2::new(lo.x + (i as f64 + 0.5) * grid_step_m, lo.y + (j as f64 + 0.5) * grid_step_m);
            grow_from(&seed, out, &mut hint);
        }
    }
}

/// Region `hint` covers `x` (consecutive seeds are neighbours, so mostly in the same region).
fn hint_covers(out: &SafeRegions, x: &Vector2<f64>, hint: usize) -> bool {
    out.regions().get(hint).is_some_and(|r| r.contains(x))
}

/// A region other than `hint` covers `x`; its index is left in `hint`. With
/// [`hint_covers`]: [`SafeRegions::covers`] (an `any` over the regions in another order).
fn others_cover(out: &SafeRegions, x: &Vector2<f64>, hint: &mut usize) -> bool {
    match out.regions().iter().enumerate().position(|(i, r)| i != *hint && r.contains(x)) {
        Some(i) => {
            *hint = i;
            true
        }
        None => false,
    }
}

/// Lines 5–14 for one seed: skipped if it is invalid or covered (line 13) — tested in the
/// order cheapest for the usual seed, a neighbour's region first — else grown from the
/// kinematic polygon with the obstacles `active0` overlapping it (line 7; `hint`:
/// [`hint_covers`]).
fn grow_from(scene: &Scene, active0: &[bool; MAX_OBSTACLES], seed: &Vector2<f64>, out: &mut SafeRegions, hint: &mut usize) {
    out.seeds_tried += 1;
    if out.count == MAX_REGIONS || hint_covers(out, seed, *hint) || !scene.is_valid(seed) || others_cover(out, seed, hint) {
        return;
    }
    let obstacles = scene.obstacles();
    let mut region = scene.kinematic;
    let mut active = *active0;
    loop {
        // Line 8: the closest boundary of an active obstacle.
        let mut best: Option<(f64, usize, Vector2<f64>)> = None;
        for (k, o) in obstacles.iter().enumerate() {
            if !active[k] {
                continue;
            }
            // The box distance bounds the boundary distance from below (0 inside the box):
            // an obstacle farther than the best by the margin cannot be the closest.
            if let Some((bd, _, _)) = best
                && farther_than(o.box_distance(seed), bd * bd)
            {
                continue;
            }
            let Some(c) = o.closest_boundary_point(seed) else { continue };
            let d = (c - seed).norm();
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, k, c));
            }
        }
        let Some((d, k, c)) = best else { break };
        // Line 9: the supporting line at c. On the boundary (d ≈ 0) the seed-to-point
        // direction is undefined; use the outward normal of the obstacle edge the seed is on.
        let normal = if d > EPS_M { c - seed } else { edge_normal_at(&obstacles[k], &c).unwrap_or(Vector2::x()) * -1.0 };
        let Some(h) = HalfPlane::through(&c, &normal) else { break };
        region = region.clip(&h);
        active[k] = false;
        // Line 10: obstacles that no longer overlap the region are inactive.
        for (a, o) in active.iter_mut().zip(obstacles) {
            if *a && !intersects(o, &region) {
                *a = false;
            }
        }
    }
    if region.vertices().len() >= 3 && region.area() > 1e-6 {
        out.regions[out.count] = region;
        *hint = out.count;
        out.count += 1;
    }
}

/// Outward unit normal of the edge of `o` that `c` lies on (the closest edge).
fn edge_normal_at(o: &ConvexPolygon, c: &Vector2<f64>) -> Option<Vector2<f64>> {
    (0..o.vertices().len()).filter_map(|j| o.half_plane(j)).min_by(|a, b| a.excess(c).abs().total_cmp(&b.excess(c).abs())).map(|h| h.n)
}
