//! Yaw invariance of the obstacle handling (6.6): a step scene (stance foot, swing heading,
//! obstacles) rotated by `ψ` about the planning frame's origin must give the rotated safe
//! regions' answers — the closest valid foothold (6.85) rotated, the penalty (6.92) unchanged.
//! Obstacles here are triangle SSVs of radius 0: a sphere's ground projection is a polygon of
//! fixed orientation in the planning frame (`ssv`, an approximation, not a frame error), which
//! would make the comparison depend on that approximation.

use super::foothold::{closest_valid, closest_valid_exact, penalty};
use super::regions::{SafeRegions, find_convex_regions};
use super::scene::{Scene, SceneParams, SwingSide};
use super::ssv::{Ssv, SsvShape};
use crate::global::yaw_support::{YAWS, assert_close, assert_close_n, rot2};
use nalgebra::Vector2;

fn rot(psi: f64, v: &Vector2<f64>) -> Vector2<f64> {
    let r = rot2(psi, [v.x, v.y]);
    Vector2::new(r[0], r[1])
}

fn rot_ssv(psi: f64, o: &Ssv) -> Ssv {
    let r = |p: [f64; 3]| {
        let q = rot2(psi, [p[0], p[1]]);
        [q[0], q[1], p[2]]
    };
    let shape = match o.shape {
        SsvShape::Point(a) => SsvShape::Point(r(a)),
        SsvShape::Line(a, b) => SsvShape::Line(r(a), r(b)),
        SsvShape::Triangle(a, b, c) => SsvShape::Triangle(r(a), r(b), r(c)),
    };
    Ssv { shape, ..*o }
}

/// Seed grid step (a non-divisor of the kinematic polygon's 1.1 m × 0.31 m extent).
const GRID_M: f64 = 0.047;

/// Scene (6.86)–(6.90), Algorithm 4 regions and the closest valid foothold; tolerance 1e-9 m
/// (the regions are exact polygon operations).
#[test]
fn closest_valid_foothold_rotates_with_the_scene() {
    let (stance, stance_yaw, swing_yaw) = (Vector2::new(0.4, -0.2), 0.35, 0.45);
    let obstacles = [
        Ssv { shape: SsvShape::Triangle([0.75, 0.0, 0.02], [0.95, 0.05, 0.02], [0.8, 0.2, 0.02]), radius_m: 0.0 },
        Ssv { shape: SsvShape::Triangle([0.45, 0.2, 0.03], [0.6, 0.25, 0.03], [0.5, 0.35, 0.03]), radius_m: 0.0 },
    ];
    let params = SceneParams::default();
    let ideal = Vector2::new(0.78, 0.1);
    let targets = [Vector2::new(0.85, 0.1), Vector2::new(0.52, 0.27), Vector2::new(1.6, 0.0), Vector2::new(0.7, 0.05)];
    let solve = |psi: f64| {
        let obs: Vec<Ssv> = obstacles.iter().map(|o| rot_ssv(psi, o)).collect();
        let scene = Scene::build(&params, rot(psi, &stance), stance_yaw + psi, SwingSide::Left, swing_yaw + psi, &obs)
            .unwrap_or_else(|e| panic!("{e}"));
        let mut regions = SafeRegions::default();
        find_convex_regions(&scene, &rot(psi, &ideal), GRID_M, &mut regions);
        let out: Vec<_> = targets
            .iter()
            .map(|t| {
                let t = rot(psi, t);
                let v = closest_valid(&scene, &regions, &t).unwrap_or_else(|| panic!("no valid foothold"));
                let e = closest_valid_exact(&scene, &t).unwrap_or_else(|| panic!("no exact foothold"));
                (v, e, penalty(&scene, &regions, &t, 1000.0), scene.is_valid(&t))
            })
            .collect();
        let areas: Vec<f64> = regions.regions().iter().map(|r| r.area()).collect();
        (out, areas, scene.obstacles().len())
    };
    let (base, areas, n_obstacles) = solve(0.0);
    let n_regions = areas.len();
    assert!(n_obstacles == 2 && n_regions > 2, "{n_obstacles} obstacles, {n_regions} regions");
    assert!(base.iter().any(|b| !b.3), "some targets are invalid");
    for psi in YAWS {
        let (out, a, _) = solve(psi);
        // The same regions, found in the same order (their areas). (Not the same seeds: the
        // interior seed grid is along the planning frame's axes, see `regions`.)
        assert_close_n(&areas, &a, 1e-9, &format!("ψ = {psi}: region areas"));
        for (k, (b, o)) in base.iter().zip(&out).enumerate() {
            let what = format!("ψ = {psi}, target {k}");
            assert_eq!(b.3, o.3, "{what}: validity");
            assert_close_n(rot(psi, &b.0).as_slice(), o.0.as_slice(), 1e-9, &format!("{what}: closest valid"));
            assert_close_n(rot(psi, &b.1).as_slice(), o.1.as_slice(), 1e-9, &format!("{what}: exact"));
            assert_close(b.2, o.2, 1e-9, &format!("{what}: penalty"));
        }
    }
}
