//! Obstacle constraints of thesis section 6.6 against the thesis's QNX figures (Table 6.5:
//! "Comp. A_S" avg 600 µs / max 2000 µs for at most 4 obstacles, "Find closest point" avg
//! 4 µs / max 250 µs; our targets: ≤ 60 µs and ≤ 0.5 µs). A fixed scene: stance foot at the
//! origin, left swing foot, four SSV obstacles in the reachable area (two low boxes as
//! triangles, a capsule, a high sphere that shadows the area behind it).
//!
//! - `scene_4`: building the invalid area (projection, foot enlargement, shadow).
//! - `regions_4`: Algorithm 4 on that scene (ideal foothold, boundary and corner seeds, 5 cm
//!   grid) — "Comp. A_S".
//! - `closest_regions`: closest valid foothold by projecting onto the regions — "Find closest
//!   point"; 16 infeasible footholds per iteration, reported per foothold.
//! - `closest_exact` (baseline, same footholds): the exact closest point by testing all
//!   boundaries and their intersections, the alternative the thesis names in 6.6.2.

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::obstacles::{
    SafeRegions, Scene, SceneParams, Ssv, SsvShape, SwingSide, closest_valid, closest_valid_exact, find_convex_regions,
};
use nalgebra::Vector2;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let ssvs = [
        Ssv { shape: SsvShape::Triangle([0.30, 0.10, 0.0], [0.40, 0.10, 0.0], [0.40, 0.25, 0.0]), radius_m: 0.01 },
        Ssv { shape: SsvShape::Triangle([-0.30, 0.20, 0.0], [-0.15, 0.20, 0.0], [-0.20, 0.35, 0.0]), radius_m: 0.01 },
        Ssv { shape: SsvShape::Line([0.10, 0.40, 0.02], [0.30, 0.45, 0.02]), radius_m: 0.03 },
        Ssv { shape: SsvShape::Point([0.55, 0.35, 0.30]), radius_m: 0.06 },
    ];
    let params = SceneParams::default();
    let stance = Vector2::new(0.0, 0.0);
    let scene = Scene::build(&params, stance, 0.0, SwingSide::Left, 0.0, &ssvs).expect("scene");
    let ideal = Vector2::new(0.0, 0.22);
    let mut regions = SafeRegions::default();
    find_convex_regions(&scene, &ideal, 0.05, &mut regions);
    let targets: Vec<Vector2<f64>> = (0..16)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            Vector2::new(0.3 + 0.35 * a.cos(), 0.28 + 0.2 * a.sin())
        })
        .collect();
    let mut g = c.benchmark_group("obstacles");
    g.bench_function("scene_4", |b| {
        b.iter_custom(|n| {
            util::timed("scene", n, || drop(black_box(Scene::build(&params, stance, 0.0, SwingSide::Left, 0.0, black_box(&ssvs)))))
        })
    });
    g.bench_function("regions_4", |b| {
        b.iter_custom(|n| util::timed("regions", n, || find_convex_regions(&scene, black_box(&ideal), 0.05, &mut regions)))
    });
    g.bench_function("closest_regions", |b| {
        b.iter_custom(|n| {
            util::timed("closest", n, || {
                for t in &targets {
                    black_box(closest_valid(&scene, &regions, black_box(t)));
                }
            })
        })
    });
    g.bench_function("closest_exact", |b| {
        b.iter_custom(|n| {
            util::timed("exact", n, || {
                for t in &targets {
                    black_box(closest_valid_exact(&scene, black_box(t)));
                }
            })
        })
    });
    g.finish();
    let per = |k: &str| util::mean_ns(k) / 1e3;
    println!("obstacle constraints (4 obstacles, {} safe regions, {} seeds tried):", regions.regions().len(), regions.seeds_tried);
    println!("  scene (invalid area):            {:8.2} us", per("scene"));
    let (a_s, closest) = (per("scene") + per("regions"), per("closest") / 16.0);
    println!(
        "  Comp. A_S (scene + regions):     {a_s:8.2} us   thesis avg 600 us (ratio thesis/ours {:.1}x), target <= 60 us: {}",
        600.0 / a_s,
        if a_s <= 60.0 { "met" } else { "NOT met" }
    );
    println!(
        "  find closest point (regions):    {closest:8.3} us   thesis avg 4 us (ratio thesis/ours {:.1}x), target <= 0.5 us: {}",
        4.0 / closest,
        if closest <= 0.5 { "met" } else { "NOT met" }
    );
    println!(
        "  find closest point (exact, baseline): {:8.3} us   regions are {:.1}x faster",
        per("exact") / 16.0,
        per("exact") / per("closest")
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
