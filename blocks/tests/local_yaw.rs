//! Heading invariance of the local control and the simulator's terrain: each algorithm's whole
//! input is turned by a yaw ψ about the planning frame's z axis — P-frame positions about the
//! origin, P-frame vectors, headings + ψ; body- and heading-frame quantities (inclinations,
//! foot orientation relative to the upper body) unchanged — and the output must turn by ψ
//! (P-frame outputs) or stay the same (heading-frame outputs, joint angles), for
//! ψ ∈ {0, π/2, π, −π/2, 3}. At heading 0 these mixes of world and heading axes are invisible,
//! which is how turning on the spot came to fall once the heading had passed ≈ 1 rad.

use gaitflow_blocks::local::ik::{IkParams, InverseKinematics};
use gaitflow_blocks::local::stabilization::StabilizationInput;
use gaitflow_blocks::local::{FootWrenches, ForceControlParams, HybridForceController, InertialStabilizer, StabilizationGains};
use gaitflow_blocks::model::Configuration;
use gaitflow_blocks::signals::{ContactWrench, ForceDistribution, TaskSpace, TaskSpaceSample};
use gaitflow_blocks::sim::terrain::{Board, Incline, Terrain, TerrainFeature};
use nalgebra::{UnitQuaternion, Vector2, Vector3};
use std::f64::consts::{FRAC_PI_2, PI};

const YAWS: [f64; 5] = [0.0, FRAC_PI_2, PI, -FRAC_PI_2, 3.0];

fn rz(psi: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (s, c) = psi.sin_cos();
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// A task-space vector turned by ψ: CoG about the origin, foot offsets as vectors, the
/// upper-body heading + ψ; inclinations, foot orientations relative to the upper body, toes
/// and camera unchanged. `rates` = the vector holds time derivatives (the heading rate is not
/// shifted).
fn turn_task(t: &TaskSpace, psi: f64, rates: bool) -> TaskSpace {
    let mut o = *t;
    o.cog_m = rz(psi, &t.cog_m);
    o.foot_rel_cog_m = [rz(psi, &t.foot_rel_cog_m[0]), rz(psi, &t.foot_rel_cog_m[1])];
    if !rates {
        o.body_orient_rad.z += psi;
    }
    o
}

fn turn_sample(w: &TaskSpaceSample, psi: f64) -> TaskSpaceSample {
    TaskSpaceSample { pos: turn_task(&w.pos, psi, false), vel: turn_task(&w.vel, psi, true), acc: turn_task(&w.acc, psi, true), ..*w }
}

fn turn_feet(f: &FootWrenches, psi: f64) -> FootWrenches {
    FootWrenches {
        force_n: [rz(psi, &f.force_n[0]), rz(psi, &f.force_n[1])],
        torque_nm: [rz(psi, &f.torque_nm[0]), rz(psi, &f.torque_nm[1])],
    }
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Largest difference of two task vectors, angles (indices 6–11 and 15–17) wrapped.
fn task_diff(a: &TaskSpace, b: &TaskSpace) -> f64 {
    let d = a.to_vector() - b.to_vector();
    d.iter()
        .enumerate()
        .map(|(i, x)| if (6..12).contains(&i) || (15..18).contains(&i) { wrap(*x).abs() } else { x.abs() })
        .fold(0.0, f64::max)
}

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).norm() <= tol * (1.0 + b.norm())
}

#[test]
fn stabilising_wrench_turns_with_the_heading() {
    let alg = InertialStabilizer::new(StabilizationGains::default());
    // A forward and sideways lean with rates, CoG height error; a DS wrench off the origin.
    let s0 = StabilizationInput {
        inclination: Vector2::new(-0.03, 0.02),
        inclination_rate: Vector2::new(-0.1, 0.05),
        dz_cog: 0.004,
        dz_cog_rate: -0.01,
        ..Default::default()
    };
    let lambda = ContactWrench {
        force_n: Vector3::new(12.0, -5.0, 590.0),
        torque_nm: Vector3::new(3.0, -7.0, 1.5),
        point_m: Vector3::new(0.3, 0.05, 0.0),
    };
    let rho = ForceDistribution { rho: [0.3, 0.7], planned_contact: [true, true] };
    let base = alg.step(&lambda, &rho, &s0);
    assert!(base.stab.x != 0.0 && base.stab.y != 0.0);
    for psi in YAWS {
        let lt =
            ContactWrench { force_n: rz(psi, &lambda.force_n), torque_nm: rz(psi, &lambda.torque_nm), point_m: rz(psi, &lambda.point_m) };
        let out = alg.step(&lt, &rho, &StabilizationInput { heading_rad: psi, ..s0 });
        assert!(!out.fault);
        // λ_stab is about the heading axes: the same numbers at every heading.
        assert!(close(&out.stab, &base.stab, 1e-12), "ψ = {psi}: λ_stab {} vs {}", out.stab, base.stab);
        // λ_mod and Λ_mod are in P: the unturned ones, turned.
        let l = &base.lambda_mod;
        assert!(close(&out.lambda_mod.torque_nm, &rz(psi, &l.torque_nm), 1e-12), "ψ = {psi}: T_mod {}", out.lambda_mod.torque_nm);
        assert!(close(&out.lambda_mod.force_n, &rz(psi, &l.force_n), 1e-12));
        assert!(close(&out.lambda_mod.point_m, &rz(psi, &l.point_m), 1e-12));
        let f = turn_feet(&base.feet, psi);
        for i in 0..2 {
            assert!(close(&out.feet.torque_nm[i], &f.torque_nm[i], 1e-12), "ψ = {psi}, foot {i}");
            assert!(close(&out.feet.force_n[i], &f.force_n[i], 1e-12));
        }
    }
}

#[test]
fn force_control_offsets_do_not_depend_on_the_heading() {
    // 400 ticks of a DS with the right foot turned 0.15 rad against the upper body, targets and
    // measurements that move (so the integrated offsets, weights and limits all act).
    let run = |psi: f64| {
        let mut fc = HybridForceController::new(ForceControlParams::default());
        let mut out = Vec::new();
        for k in 0..400 {
            let t = k as f64 * 1e-3;
            let mut w_d = TaskSpaceSample { valid: true, ..Default::default() };
            w_d.pos.cog_m = Vector3::new(0.4, 0.02, 0.9);
            w_d.pos.foot_rel_cog_m = [Vector3::new(0.1, -0.12, -0.9), Vector3::new(-0.2, 0.08, -0.9)];
            w_d.pos.foot_orient_rad = [Vector3::new(0.0, 0.0, 0.15), Vector3::new(0.0, 0.0, -0.05)];
            w_d.pos.body_orient_rad = Vector3::new(0.0, 0.0, 0.3);
            w_d.vel.cog_m = Vector3::new(0.4, -0.05, 0.0);
            let target = FootWrenches {
                force_n: [Vector3::new(5.0, 2.0, 300.0 + 100.0 * t), Vector3::new(-3.0, 1.0, 290.0 - 100.0 * t)],
                torque_nm: [Vector3::new(4.0, -9.0 + 10.0 * t, 0.5), Vector3::new(-2.0, 6.0, 0.0)],
            };
            let measured = FootWrenches {
                force_n: [Vector3::new(4.0, 1.0, 250.0 + 30.0 * (7.0 * t).sin()), Vector3::new(-2.0, 0.5, 320.0)],
                torque_nm: [Vector3::new(1.0 + 2.0 * (5.0 * t).cos(), -3.0, 0.2), Vector3::new(0.5, 9.0 * (3.0 * t).sin(), 0.1)],
            };
            let rho = ForceDistribution { rho: [0.5 + 0.5 * t, 0.5 - 0.5 * t], planned_contact: [true, true] };
            let mut w_mod = TaskSpaceSample::default();
            fc.step(1e-3, &turn_sample(&w_d, psi), &turn_feet(&target, psi), &turn_feet(&measured, psi), &rho, &mut w_mod);
            out.push((*fc.offsets(), w_mod));
        }
        out
    };
    let base = run(0.0);
    assert!(base.last().unwrap().0.iter().all(|o| o.y != 0.0 && o.z != 0.0), "the moments were not controlled");
    for psi in YAWS {
        let r = run(psi);
        for (k, ((o, w), (ob, wb))) in r.iter().zip(&base).enumerate() {
            for i in 0..2 {
                assert!(close(&o[i], &ob[i], 1e-9), "ψ = {psi}, tick {k}, foot {i}: offset {} vs {}", o[i], ob[i]);
            }
            let expected = turn_sample(wb, psi);
            let d = task_diff(&w.pos, &expected.pos).max(task_diff(&w.vel, &expected.vel));
            assert!(d < 1e-9, "ψ = {psi}, tick {k}: w_mod differs from the turned one by {d:e}");
        }
    }
}

#[test]
fn inverse_kinematics_gives_the_same_joints_at_every_heading() {
    let urdf = concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf");
    let p = IkParams::default();
    // A double-support pose with the feet turned against each other and a forward lean.
    let mut w = TaskSpaceSample { valid: true, ..Default::default() };
    w.pos.cog_m = Vector3::new(0.05, 0.01, 0.88);
    w.pos.foot_rel_cog_m = [Vector3::new(0.1, -0.11, -0.88), Vector3::new(-0.12, 0.1, -0.87)];
    w.pos.foot_orient_rad = [Vector3::new(0.02, -0.03, -0.1), Vector3::new(0.0, 0.04, 0.08)];
    w.pos.body_orient_rad = Vector3::new(-0.02, 0.01, 0.0);
    w.vel.cog_m = Vector3::new(0.3, 0.05, 0.0);
    let mut ik0 = InverseKinematics::from_urdf(std::path::Path::new(urdf), &p).unwrap_or_else(|e| panic!("{e}"));
    for _ in 0..5 {
        ik0.solve(&w, 1e-3);
    }
    assert!(ik0.status().task_error < 1e-6, "did not converge: {:?}", ik0.status());
    let c0: Configuration = ik0.configuration().clone();
    // Then 50 ticks of a moving target, from the converged pose.
    let track = |ik: &mut InverseKinematics, psi: f64| {
        let mut out = Vec::new();
        for k in 0..50 {
            let mut wk = w;
            wk.pos.cog_m += w.vel.cog_m * (k as f64 * 1e-3);
            wk.pos.foot_rel_cog_m[0] -= w.vel.cog_m * (k as f64 * 1e-3);
            wk.pos.foot_rel_cog_m[1] -= w.vel.cog_m * (k as f64 * 1e-3);
            let st = *ik.solve(&turn_sample(&wk, psi), 1e-3);
            assert!(!st.fault, "ψ = {psi}: {st:?}");
            out.push((ik.configuration().joints.clone(), ik.cog().0));
        }
        out
    };
    let mut ikb = InverseKinematics::from_urdf(std::path::Path::new(urdf), &p).unwrap();
    ikb.set_configuration(&c0).unwrap();
    let base = track(&mut ikb, 0.0);
    for psi in YAWS {
        let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), psi);
        let c = Configuration {
            base_position: turn * c0.base_position,
            base_orientation: turn * c0.base_orientation,
            joints: c0.joints.clone(),
        };
        let mut ik = InverseKinematics::from_urdf(std::path::Path::new(urdf), &p).unwrap();
        ik.set_configuration(&c).unwrap();
        let r = track(&mut ik, psi);
        for (k, ((q, cog), (qb, cogb))) in r.iter().zip(&base).enumerate() {
            let dq = (q - qb).amax();
            assert!(dq < 1e-9, "ψ = {psi}, tick {k}: joints differ by {dq:e}");
            assert!(close(cog, &rz(psi, cogb), 1e-9), "ψ = {psi}, tick {k}: CoG {cog} vs turned {}", rz(psi, cogb));
        }
    }
}

#[test]
fn turned_terrain_is_the_terrain_turned() {
    let features = vec![
        TerrainFeature::Board(Board { x_min: 0.5, x_max: 1.5, y_min: -0.3, y_max: 0.4, height_m: 0.05 }),
        TerrainFeature::Incline(Incline { angle_rad: 0.087, direction: [1.0, 0.3], start: [2.0, 0.0] }),
    ];
    let flat = Terrain { features: features.clone(), yaw_rad: 0.0 };
    let probes = [
        Vector3::new(0.7, 0.1, 0.03),
        Vector3::new(0.52, 0.0, 0.04),
        Vector3::new(2.5, 0.2, 0.02),
        Vector3::new(3.0, -1.0, 0.2),
        Vector3::new(-1.0, 0.0, -0.001),
    ];
    for psi in YAWS {
        let t = Terrain { features: features.clone(), yaw_rad: 0.0 }.turned(psi);
        for p in &probes {
            let (d0, n0) = flat.penetration(p);
            let (d, n) = t.penetration(&rz(psi, p));
            assert!((d - d0).abs() < 1e-12, "ψ = {psi}, {p}: depth {d} vs {d0}");
            assert!(close(&n, &rz(psi, &n0), 1e-12), "ψ = {psi}, {p}: normal {n} vs {}", rz(psi, &n0));
            let (h0, m0) = flat.surface(p.x, p.y);
            let q = rz(psi, p);
            let (h, m) = t.surface(q.x, q.y);
            assert!((h - h0).abs() < 1e-12 && close(&m, &rz(psi, &m0), 1e-12), "ψ = {psi}, {p}: surface");
        }
    }
}
