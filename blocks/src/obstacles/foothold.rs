//! The closest valid foothold and the penalty of the constrained footstep optimisation (thesis
//! sections 6.6.2–6.6.3).
//!
//! - [`closest_valid`]: the thesis's method — "in each of these valid and convex regions, the
//!   closest point to the invalid point `L_m` can be determined separately and, because of the
//!   regions' convexity, very efficiently ... The best one is chosen". Used for both
//!   strategies of 6.6.3: projecting the unconstrained optimum ("restrict optimization
//!   result", closest-distance criterion) and validating the result of the penalty method.
//! - [`penalty`]: `h(ΔL)` of (6.92), `β |L_m − L_p|²` for an invalid `L_m` (with `L_p` its
//!   closest valid point), 0 for a valid one; added to the cost (6.91).
//! - [`closest_valid_exact`]: the "geometric testing of all boundaries" alternative the thesis
//!   names (6.6.2), exact for the union of convex obstacles: the closest valid point is `L_m`
//!   itself, or lies on a boundary — on an edge (the projection onto it) or at a vertex of the
//!   arrangement (a polygon vertex or an intersection of two edges). Slower; the reference the
//!   tests compare the region method with, and a fallback when no region was found.

use super::polygon::{ConvexPolygon, closest_on_segment, cross, farther_than};
use super::regions::{MAX_REGIONS, SafeRegions};
use super::scene::Scene;
use nalgebra::Vector2;

/// The closest point to `target` in the union of `regions` (`target` itself if the scene
/// says it is valid): the first region's projection at the smallest distance. `None` if there
/// is no region.
///
/// The regions are visited nearest bounding box first, and a region whose box is farther than
/// the best projection so far (by more than [`SKIP_MARGIN_M`](super::polygon::SKIP_MARGIN_M)) is not projected onto; ties
/// go to the lower region index, so the result is that of projecting onto every region in
/// order ([`closest_valid_plain`], compared in `blocks/tests/obstacles_footholds.rs`).
pub fn closest_valid(scene: &Scene, regions: &SafeRegions, target: &Vector2<f64>) -> Option<Vector2<f64>> {
    if scene.is_valid(target) {
        return Some(*target);
    }
    let rs = regions.regions();
    let mut order = [(0.0, 0usize); MAX_REGIONS];
    let order = &mut order[..rs.len()];
    for (i, (o, r)) in order.iter_mut().zip(rs).enumerate() {
        *o = (r.box_distance(target), i);
    }
    // Insertion sort: a handful of regions, nearly sorted by construction.
    for i in 1..order.len() {
        let mut j = i;
        while j > 0 && order[j - 1].0.total_cmp(&order[j].0).then(order[j - 1].1.cmp(&order[j].1)).is_gt() {
            order.swap(j - 1, j);
            j -= 1;
        }
    }
    let mut best: Option<(f64, usize, Vector2<f64>)> = None;
    for &(lb, i) in order.iter() {
        if let Some((bd, _, _)) = best
            && farther_than(lb, bd)
        {
            break;
        }
        let Some(c) = rs[i].closest_point(target) else { continue };
        let d = (c - target).norm_squared();
        if best.is_none_or(|(bd, bi, _)| d < bd || (d == bd && i < bi)) {
            best = Some((d, i, c));
        }
    }
    best.map(|(_, _, c)| c)
}

/// [`closest_valid`] by projecting onto every region in order (the reference).
pub fn closest_valid_plain(scene: &Scene, regions: &SafeRegions, target: &Vector2<f64>) -> Option<Vector2<f64>> {
    if scene.is_valid(target) {
        return Some(*target);
    }
    let mut best: Option<(f64, Vector2<f64>)> = None;
    for r in regions.regions() {
        let Some(c) = r.closest_point(target) else { continue };
        let d = (c - target).norm_squared();
        if best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// The penalty `h(ΔL)` of (6.92) for the modified foothold `l_m`: `β |L_m − L_p|²` outside
/// the valid area (no region at all: `β` times the squared distance to the exact closest
/// valid point, or `β` if there is none), 0 inside.
pub fn penalty(scene: &Scene, regions: &SafeRegions, l_m: &Vector2<f64>, beta: f64) -> f64 {
    if scene.is_valid(l_m) {
        return 0.0;
    }
    match closest_valid(scene, regions, l_m).or_else(|| closest_valid_exact(scene, l_m)) {
        Some(p) => beta * (l_m - p).norm_squared(),
        None => beta,
    }
}

/// Every edge of the scene: kinematic polygon first, then the obstacles.
fn edges(scene: &Scene) -> impl Iterator<Item = (Vector2<f64>, Vector2<f64>)> + '_ {
    std::iter::once(&scene.kinematic)
        .chain(scene.obstacles().iter())
        .flat_map(|p: &ConvexPolygon| (0..p.vertices().len()).map(move |j| p.edge(j)))
}

/// The exact closest valid point by testing all boundaries (module doc). `None` if the valid
/// area is empty.
pub fn closest_valid_exact(scene: &Scene, target: &Vector2<f64>) -> Option<Vector2<f64>> {
    if scene.is_valid(target) {
        return Some(*target);
    }
    let mut best: Option<(f64, Vector2<f64>)> = None;
    let mut consider = |c: Vector2<f64>| {
        let d = (c - target).norm_squared();
        if best.is_none_or(|(bd, _)| d < bd) && scene.is_valid(&c) {
            best = Some((d, c));
        }
    };
    for (a, b) in edges(scene) {
        consider(closest_on_segment(target, &a, &b));
        consider(a);
    }
    for (i, (a, b)) in edges(scene).enumerate() {
        for (c, d) in edges(scene).skip(i + 1) {
            if let Some(x) = segment_intersection(&a, &b, &c, &d) {
                consider(x);
            }
        }
    }
    best.map(|(_, c)| c)
}

/// Intersection point of segments `a`–`b` and `c`–`d` (`None` if parallel or disjoint).
pub(crate) fn segment_intersection(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>, d: &Vector2<f64>) -> Option<Vector2<f64>> {
    let (r, s) = (b - a, d - c);
    let den = cross(&r, &s);
    if den.abs() < 1e-15 {
        return None;
    }
    let t = cross(&(c - a), &s) / den;
    let u = cross(&(c - a), &r) / den;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then(|| a + r * t)
}
