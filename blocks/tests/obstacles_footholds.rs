//! Safe regions and closest valid footholds (thesis section 6.6.2, Algorithm 4) on randomised
//! scenes: up to four SSV obstacles (spheres, capsules, triangles; low ones that can be
//! over-stepped and high ones that shadow the area behind them, Fig. 6.22) around a random
//! stance-foot pose, and infeasible footholds (inside obstacles or beyond the reach).
//!
//! Checked against a brute-force oracle at 1 mm resolution (the acceptance check):
//! every region is valid, the returned foothold is valid, and no valid grid point is closer to
//! the proposed foothold than the returned one (up to the grid's half-diagonal, 0.71 mm).

use gaitflow_blocks::obstacles::{
    ConvexPolygon, SafeRegions, Scene, SceneParams, Ssv, SsvShape, SwingSide, closest_valid, closest_valid_exact, closest_valid_plain,
    find_convex_regions, penalty,
};
use nalgebra::Vector2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Uniform draws from the seeded generator.
trait Draw {
    fn random_range(&mut self, r: std::ops::Range<f64>) -> f64;
    fn random_bool(&mut self, p: f64) -> bool;
    fn index(&mut self, n: usize) -> usize;
}

impl Draw for ChaCha8Rng {
    fn random_range(&mut self, r: std::ops::Range<f64>) -> f64 {
        r.start + (r.end - r.start) * ((self.next_u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    fn random_bool(&mut self, p: f64) -> bool {
        self.random_range(0.0..1.0) < p
    }
    fn index(&mut self, n: usize) -> usize {
        ((self.random_range(0.0..1.0) * n as f64) as usize).min(n - 1)
    }
}

fn random_ssv(rng: &mut ChaCha8Rng, around: Vector2<f64>) -> Ssv {
    let mut p = || {
        let high = rng.random_bool(0.3);
        [around.x + rng.random_range(-0.3..0.7), around.y + rng.random_range(-0.5..0.5), if high { 0.3 } else { 0.0 }]
    };
    let (a, b, c) = (p(), p(), p());
    let small = |q: [f64; 3], r: &mut ChaCha8Rng| {
        [a[0] + (q[0] - a[0]) * r.random_range(0.05..0.3), a[1] + (q[1] - a[1]) * r.random_range(0.05..0.3), a[2]]
    };
    let shape = match rng.index(3) {
        0 => SsvShape::Point(a),
        1 => SsvShape::Line(a, small(b, rng)),
        _ => SsvShape::Triangle(a, small(b, rng), small(c, rng)),
    };
    Ssv { shape, radius_m: rng.random_range(0.0..0.06) }
}

struct Scenario {
    scene: Scene,
    ideal: Vector2<f64>,
}

fn scenario(rng: &mut ChaCha8Rng) -> Option<Scenario> {
    let stance = Vector2::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
    let yaw = rng.random_range(-0.6..0.6);
    let side = if rng.random_bool(0.5) { SwingSide::Left } else { SwingSide::Right };
    let n = 1 + rng.index(4);
    let ssvs: Vec<Ssv> = (0..n).map(|_| random_ssv(rng, stance)).collect();
    let scene = Scene::build(&SceneParams::default(), stance, yaw, side, yaw + rng.random_range(-0.3..0.3), &ssvs).ok()?;
    // The ideal foothold: a valid point near the nominal step (as the step planner gives).
    let sign = if side == SwingSide::Left { 1.0 } else { -1.0 };
    let (s, c) = yaw.sin_cos();
    for _ in 0..200 {
        let local = Vector2::new(rng.random_range(-0.2..0.5), sign * rng.random_range(0.16..0.4));
        let ideal = stance + Vector2::new(c * local.x - s * local.y, s * local.x + c * local.y);
        if scene.is_valid(&ideal) {
            return Some(Scenario { scene, ideal });
        }
    }
    None
}

/// Smallest distance from `target` to a valid point of the 1 mm grid, searched within
/// `radius` (`None` if there is none that close).
fn oracle(scene: &Scene, target: &Vector2<f64>, radius: f64) -> Option<f64> {
    let h = 1e-3;
    let n = (radius / h).ceil() as i64 + 1;
    let (gx, gy) = ((target.x / h).round() as i64, (target.y / h).round() as i64);
    let mut best: Option<f64> = None;
    for i in gx - n..=gx + n {
        for j in gy - n..=gy + n {
            let p = Vector2::new(i as f64 * h, j as f64 * h);
            let d = (p - target).norm();
            if d <= radius && best.is_none_or(|b| d < b) && scene.is_valid(&p) {
                best = Some(d);
            }
        }
    }
    best
}

#[test]
fn closest_valid_foothold_is_valid_and_no_valid_grid_point_is_closer() {
    let mut rng = ChaCha8Rng::seed_from_u64(6_6_2);
    let mut regions = SafeRegions::default();
    let (mut scenes, mut targets, mut region_counts, mut exact_better) = (0, 0, Vec::new(), 0);
    let mut worst_gap: f64 = 0.0;
    while scenes < 100 {
        let Some(sc) = scenario(&mut rng) else { continue };
        scenes += 1;
        find_convex_regions(&sc.scene, &sc.ideal, 0.02, &mut regions);
        region_counts.push(regions.regions().len());
        assert!(!regions.regions().is_empty(), "the ideal foothold is valid, so its region exists");
        assert!(regions.regions()[0].contains(&sc.ideal), "the first region grows around the ideal foothold");
        // Every region is valid: its vertices and a grid inside it.
        for r in regions.regions() {
            let (lo, hi) = r.bounds().unwrap();
            for i in 0..=20 {
                for j in 0..=20 {
                    let p = lo + Vector2::new((hi.x - lo.x) * i as f64 / 20.0, (hi.y - lo.y) * j as f64 / 20.0);
                    if r.contains_strictly(&p) {
                        assert!(sc.scene.is_valid(&p), "region point {p:?} is invalid");
                    }
                }
            }
        }
        // Infeasible footholds: inside an obstacle or beyond the reach.
        for _ in 0..4 {
            let target = if !sc.scene.obstacles().is_empty() && rng.random_bool(0.7) {
                let o = &sc.scene.obstacles()[rng.index(sc.scene.obstacles().len())];
                let vs = o.vertices();
                let w: Vec<f64> = vs.iter().map(|_| rng.random_range(0.0..1.0)).collect();
                let sum: f64 = w.iter().sum();
                vs.iter().zip(&w).fold(Vector2::zeros(), |acc, (v, wi)| acc + v * (wi / sum))
            } else {
                sc.ideal + Vector2::new(rng.random_range(-0.3..0.3), rng.random_range(-0.3..0.3))
            };
            if sc.scene.is_valid(&target) {
                continue;
            }
            targets += 1;
            let got = closest_valid(&sc.scene, &regions, &target).expect("a region exists");
            assert!(sc.scene.is_valid(&got), "returned foothold {got:?} is invalid");
            let d = (got - target).norm();
            let exact = closest_valid_exact(&sc.scene, &target).expect("the valid area is not empty");
            let de = (exact - target).norm();
            assert!(sc.scene.is_valid(&exact));
            // The oracle: no valid 1 mm grid point closer than the returned foothold.
            if let Some(dg) = oracle(&sc.scene, &target, d) {
                assert!(d <= dg + 0.71e-3, "a valid grid point is {dg:.4} m from {target:?}, the returned foothold {d:.4} m");
            }
            assert!(de <= d + 1e-9, "the exact method must not be worse than the regions");
            if d > de + 1e-6 {
                exact_better += 1;
            }
            worst_gap = worst_gap.max(d - de);
            // (6.92): the penalty is β times the squared distance to the valid point.
            let beta = 1e4;
            assert!((penalty(&sc.scene, &regions, &target, beta) - beta * d * d).abs() <= 1e-9 * beta);
            assert_eq!(penalty(&sc.scene, &regions, &got, beta), 0.0);
        }
    }
    region_counts.sort();
    println!(
        "{scenes} scenes, {targets} infeasible footholds; regions per scene: median {}, max {}; region method worse than exact in {exact_better} cases (worst by {:.2} mm)",
        region_counts[region_counts.len() / 2],
        region_counts.last().unwrap(),
        worst_gap * 1e3
    );
}

#[test]
fn a_small_obstacle_can_be_over_stepped() {
    // A low 0.1 m box right in front of the ideal foothold: footholds beyond it stay valid and
    // a proposed foothold inside it goes to the nearer side — here the far side.
    let stance = Vector2::new(0.0, -0.1);
    let box_ = Ssv { shape: SsvShape::Triangle([0.30, -0.05, 0.0], [0.40, 0.15, 0.0], [0.30, 0.15, 0.0]), radius_m: 0.02 };
    let scene = Scene::build(&SceneParams::default(), stance, 0.0, SwingSide::Left, 0.0, &[box_]).unwrap();
    let ideal = Vector2::new(0.0, 0.1);
    let mut regions = SafeRegions::default();
    find_convex_regions(&scene, &ideal, 0.02, &mut regions);
    let beyond = Vector2::new(0.58, 0.1);
    assert!(scene.is_valid(&beyond) && regions.covers(&beyond), "the area beyond the low obstacle is reachable");
    let got = closest_valid(&scene, &regions, &Vector2::new(0.50, 0.1)).unwrap();
    assert!(got.x > 0.5, "projected beyond the obstacle: {got:?}");
    // The same obstacle 0.3 m high cannot be over-stepped.
    let high = Ssv { shape: SsvShape::Triangle([0.30, -0.05, 0.3], [0.40, 0.15, 0.3], [0.30, 0.15, 0.3]), radius_m: 0.02 };
    let scene = Scene::build(&SceneParams::default(), stance, 0.0, SwingSide::Left, 0.0, &[high]).unwrap();
    find_convex_regions(&scene, &ideal, 0.02, &mut regions);
    assert!(!scene.is_valid(&beyond));
    let got = closest_valid(&scene, &regions, &Vector2::new(0.50, 0.1)).unwrap();
    assert!(got.x < 0.3, "stays in front of a high obstacle: {got:?}");
}

/// The pruned `closest_valid` (regions nearest box first, farther boxes skipped) returns bit
/// for bit what projecting onto every region in order returns, on random scenes and targets
/// (infeasible ones inside obstacles or beyond the reach, and valid ones).
#[test]
fn pruned_closest_valid_equals_projecting_onto_every_region_bitwise() {
    let mut rng = ChaCha8Rng::seed_from_u64(77);
    let (mut scenes, mut targets) = (0, 0);
    while scenes < 150 {
        let Some(sc) = scenario(&mut rng) else { continue };
        let mut regions = SafeRegions::default();
        find_convex_regions(&sc.scene, &sc.ideal, 0.05, &mut regions);
        scenes += 1;
        for _ in 0..60 {
            let t = sc.ideal + Vector2::new(rng.random_range(-0.6..0.6), rng.random_range(-0.6..0.6));
            let got = closest_valid(&sc.scene, &regions, &t).map(|c| (c.x.to_bits(), c.y.to_bits()));
            let want = closest_valid_plain(&sc.scene, &regions, &t).map(|c| (c.x.to_bits(), c.y.to_bits()));
            assert_eq!(got, want, "target {t:?}");
            targets += 1;
        }
    }
    assert_eq!(targets, 150 * 60);
}

/// Algorithm 4 as written before the seed test was reordered and the initial overlap test
/// hoisted (regions.rs at 0c91ab0, without its pruning and hint, which were proven equal to
/// their plain forms then): the reference of the next test.
fn reference_regions(scene: &Scene, ideal: &Vector2<f64>, grid_step_m: f64) -> (Vec<ConvexPolygon>, usize) {
    use gaitflow_blocks::obstacles::HalfPlane;
    use gaitflow_blocks::obstacles::polygon::{EPS_M, cross};
    use gaitflow_blocks::obstacles::scene::intersects;
    fn segment_intersection(a: &Vector2<f64>, b: &Vector2<f64>, c: &Vector2<f64>, d: &Vector2<f64>) -> Option<Vector2<f64>> {
        let (r, s) = (b - a, d - c);
        let den = cross(&r, &s);
        if den.abs() < 1e-15 {
            return None;
        }
        let t = cross(&(c - a), &s) / den;
        let u = cross(&(c - a), &r) / den;
        ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then(|| a + r * t)
    }
    let mut out: Vec<ConvexPolygon> = Vec::new();
    let mut tried = 0;
    let mut grow = |seed: &Vector2<f64>, out: &mut Vec<ConvexPolygon>| {
        tried += 1;
        if out.len() == 64 || !scene.is_valid(seed) || out.iter().any(|r| r.contains(seed)) {
            return;
        }
        let obstacles = scene.obstacles();
        let mut region = scene.kinematic;
        let mut active: Vec<bool> = obstacles.iter().map(|o| intersects(o, &region)).collect();
        loop {
            let mut best: Option<(f64, usize, Vector2<f64>)> = None;
            for (k, o) in obstacles.iter().enumerate() {
                if !active[k] {
                    continue;
                }
                let Some(c) = o.closest_boundary_point(seed) else { continue };
                let d = (c - seed).norm();
                if best.is_none_or(|(bd, _, _)| d < bd) {
                    best = Some((d, k, c));
                }
            }
            let Some((d, k, c)) = best else { break };
            let normal = if d > EPS_M {
                c - seed
            } else {
                let o = &obstacles[k];
                let n = (0..o.vertices().len())
                    .filter_map(|j| o.half_plane(j))
                    .min_by(|a, b| a.excess(&c).abs().total_cmp(&b.excess(&c).abs()))
                    .map(|h| h.n);
                n.unwrap_or(Vector2::x()) * -1.0
            };
            let Some(h) = HalfPlane::through(&c, &normal) else { break };
            region = region.clip(&h);
            active[k] = false;
            for (a, o) in active.iter_mut().zip(obstacles) {
                if *a && !intersects(o, &region) {
                    *a = false;
                }
            }
        }
        if region.vertices().len() >= 3 && region.area() > 1e-6 {
            out.push(region);
        }
    };
    grow(ideal, &mut out);
    let offset = 1e-4;
    let polys = || std::iter::once((&scene.kinematic, -1.0)).chain(scene.obstacles().iter().map(|o| (o, 1.0)));
    for (poly, outward) in polys() {
        for j in 0..poly.vertices().len() {
            let (a, b) = poly.edge(j);
            let Some(h) = poly.half_plane(j) else { continue };
            let n = (((b - a).norm() / grid_step_m).ceil() as usize).clamp(1, 1000);
            for k in 0..=n {
                if out.len() == 64 {
                    return (out, tried);
                }
                grow(&(a + (b - a) * (k as f64 / n as f64) + h.n * (outward * offset)), &mut out);
            }
        }
    }
    for (i, (p1, s1)) in polys().enumerate() {
        for (p2, s2) in polys().skip(i + 1) {
            let (Some((lo1, hi1)), Some((lo2, hi2))) = (p1.bounds(), p2.bounds()) else { continue };
            if lo1.x > hi2.x || lo2.x > hi1.x || lo1.y > hi2.y || lo2.y > hi1.y {
                continue;
            }
            for j1 in 0..p1.vertices().len() {
                let (a, b) = p1.edge(j1);
                let Some(h1) = p1.half_plane(j1) else { continue };
                for j2 in 0..p2.vertices().len() {
                    let (c, d) = p2.edge(j2);
                    let Some(h2) = p2.half_plane(j2) else { continue };
                    let Some(x) = segment_intersection(&a, &b, &c, &d) else { continue };
                    let dir = h1.n * s1 + h2.n * s2;
                    if dir.norm() < 1e-9 {
                        continue;
                    }
                    if out.len() == 64 {
                        return (out, tried);
                    }
                    grow(&(x + dir.normalize() * offset), &mut out);
                }
            }
        }
    }
    let (lo, hi) = scene.kinematic.bounds().unwrap();
    let nx = (((hi.x - lo.x) / grid_step_m).floor() as usize).min(1000);
    let ny = (((hi.y - lo.y) / grid_step_m).floor() as usize).min(1000);
    for i in 0..=nx {
        for j in 0..=ny {
            if out.len() == 64 {
                return (out, tried);
            }
            grow(&Vector2::new(lo.x + (i as f64 + 0.5) * grid_step_m, lo.y + (j as f64 + 0.5) * grid_step_m), &mut out);
        }
    }
    (out, tried)
}

/// `find_convex_regions` returns bit for bit the regions of the reference above (and tries as
/// many seeds), on random scenes with 5 cm and 2 cm seed grids.
#[test]
fn safe_regions_equal_the_reference_algorithm_bitwise() {
    let mut rng = ChaCha8Rng::seed_from_u64(4_4);
    let mut regions = SafeRegions::default();
    let (mut scenes, mut total) = (0, 0);
    let bits = |r: &ConvexPolygon| r.vertices().iter().map(|v| (v.x.to_bits(), v.y.to_bits())).collect::<Vec<_>>();
    while scenes < 120 {
        let Some(sc) = scenario(&mut rng) else { continue };
        scenes += 1;
        for step in [0.05, 0.02] {
            find_convex_regions(&sc.scene, &sc.ideal, step, &mut regions);
            let (want, tried) = reference_regions(&sc.scene, &sc.ideal, step);
            assert_eq!(regions.seeds_tried, tried);
            assert_eq!(regions.regions().len(), want.len());
            for (a, b) in regions.regions().iter().zip(&want) {
                assert_eq!(bits(a), bits(b));
            }
            total += want.len();
        }
    }
    assert!(total > 500, "{total} regions compared");
}
