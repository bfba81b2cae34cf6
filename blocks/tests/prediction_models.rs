//! Prediction models of thesis section 4.3 against the thesis's claims: the reduction of the
//! reduced model to the LIPM (4.30) (section 4.3.4), energy conservation of the equations of
//! motion (4.14) without damping and control, Algorithm 1 ("for most cases the algorithm
//! converges after 2–3 iterations", (4.33)/(4.34) met), recovery of a small and fall after a
//! large initial inclination error, and the LIPM diverging where the nonlinear models recover
//! (Figures 4.3 and 4.12: the pendulum "predicts divergence for cases where the robot remains
//! stable"). The planned motion is steady walking in place from the global control
//! (`prediction_support`).
//!
//! `cargo test -p gaitflow-blocks --test prediction_models -- --nocapture` prints the numbers.

mod prediction_support;

use gaitflow_blocks::prediction::{
    FallCause, FallCriteria, FullModel, Integrator, IntegratorSetup, Lipm, LipmVariant, ModelParams, OdeSystem, PlanarKin, PlanarSample,
    Plane, PredictionInput, PredictionReport, ReducedModel, Trajectory, algorithm1, init_full, init_reduced, predict,
};
use gaitflow_blocks::signals::PlannedMotion;
use nalgebra::{Vector2, Vector4, Vector6};

const G: f64 = 9.81;

fn input_for(m: &PlannedMotion, plane: Plane, horizon: f64, dt: f64) -> PredictionInput {
    let mut input = PredictionInput::default();
    input.fill_from(m, plane, m.t0_s, horizon, dt, ModelParams::for_plane(plane).sole());
    input
}

/// Reduced-model prediction from `φ0`, `φ̇0` at the input's start.
fn run_reduced(input: &PredictionInput, p: &ModelParams, phi0: f64, phid0: f64, horizon: f64) -> (Trajectory<4>, PredictionReport) {
    let model = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
    let mut tr = Trajectory::new(0.01, 200);
    let r =
        predict(&model.system(input), x0, input.t0_s, horizon, &IntegratorSetup::EulerFine.integrator(), &FallCriteria::default(), &mut tr);
    (tr, r)
}

fn run_full(input: &PredictionInput, p: &ModelParams, phi0: f64, phid0: f64, horizon: f64) -> (Trajectory<6>, PredictionReport) {
    let model = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let (x0, _) = init_full(&model, &input.samples[0], phi0, phid0);
    let mut tr = Trajectory::new(0.01, 200);
    let r =
        predict(&model.system(input), x0, input.t0_s, horizon, &IntegratorSetup::EulerFine.integrator(), &FallCriteria::default(), &mut tr);
    (tr, r)
}

fn run_lipm(input: &PredictionInput, p: &ModelParams, v: LipmVariant, phi0: f64, phid0: f64, horizon: f64) -> PredictionReport {
    let model = Lipm::new(p.clone(), v).unwrap_or_else(|e| panic!("{e}"));
    let x0 = model.initial_state(&input.samples[0], phi0, phid0);
    let mut tr = Trajectory::new(0.01, 200);
    predict(&model.system(input), x0, input.t0_s, horizon, &IntegratorSetup::EulerFine.integrator(), &FallCriteria::default(), &mut tr)
}

/// Section 4.3.4: with `Θ = 0`, `z = ż = z̈ = 0` and `φ = φ̇ = φ̈ = 0` the second row of the
/// reduced model's EoM (4.23) becomes `z_c/g ẍ_c − x_c = T_φ/(m g)` (4.30). Checked on a CoG
/// motion that solves the LIPM (4.5) for a varying `T_id`: the model's φ-row residual
/// `h_φ − T_stab` vanishes (so `φ̈ = 0`: φ stays removed) and the CoG acceleration the row
/// implies equals the LIPM's.
#[test]
fn reduced_model_reduces_to_lipm() {
    let p = ModelParams { foot_mass_kg: 0.0, inertia_kg_m2: 0.0, ..ModelParams::default() };
    let (m, zc) = (p.total_mass_kg, 0.9);
    let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
    let lipm = Lipm::new(p.clone(), LipmVariant::Plain).unwrap_or_else(|e| panic!("{e}"));
    let t_id = |t: f64| 40.0 * (3.0 * t).sin() - 10.0;
    // LIPM solution by fine RK4 on a 1 ms grid; the acceleration is that of (4.5) at each sample.
    let (mut x, mut v) = (0.01, -0.02);
    let f = |t: f64, x: f64| G / zc * x + t_id(t) / (m * zc);
    let mut max_res = 0.0f64;
    let mut max_acc_diff = 0.0f64;
    let mut max_phidd = 0.0f64;
    for k in 0..1000 {
        let t = k as f64 * 1e-3;
        let a = f(t, x);
        let s = PlanarSample {
            body: PlanarKin { x, z: zc, xd: v, zd: 0.0, xdd: a, zdd: 0.0 },
            cog: PlanarKin { x, z: zc, xd: v, zd: 0.0, xdd: a, zdd: 0.0 },
            t_id_nm: t_id(t),
            t_min_nm: -1e6,
            t_max_nm: 1e6,
            ..Default::default()
        };
        let q = Vector4::zeros();
        let eom = reduced.eom(&s, &q);
        let t_stab = reduced.stabilization_torque(&s, 0.0, 0.0);
        max_res = max_res.max((eom.h2 - t_stab).abs());
        // With z held (z̈ = 0) the second row gives φ̈ = (T_stab − h_φ)/M_φφ.
        max_phidd = max_phidd.max(((t_stab - eom.h2) / eom.m22).abs());
        // Solving the φ-row for ẍ_c at φ = 0 (h_φ = m z_c ẍ_c − m g x_c) against (4.5)/(4.30).
        let xdd_model = (t_stab + m * G * x) / (m * zc);
        let xdd_lipm = lipm.derivative(&s, &Vector2::new(x, v))[1];
        max_acc_diff = max_acc_diff.max((xdd_model - xdd_lipm).abs());
        // RK4 step.
        let h = 1e-3;
        let (k1x, k1v) = (v, f(t, x));
        let (k2x, k2v) = (v + 0.5 * h * k1v, f(t + 0.5 * h, x + 0.5 * h * k1x));
        let (k3x, k3v) = (v + 0.5 * h * k2v, f(t + 0.5 * h, x + 0.5 * h * k2x));
        let (k4x, k4v) = (v + h * k3v, f(t + h, x + h * k3x));
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        v += h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    }
    println!(
        "(4.30) reduction: max |h_phi - T_stab| = {max_res:.3e} N m, max |phi_dd| = {max_phidd:.3e} rad/s^2, max |xdd_model - xdd_lipm| = {max_acc_diff:.3e} m/s^2"
    );
    assert!(max_res < 1e-9 && max_phidd < 1e-9 && max_acc_diff < 1e-12, "{max_res} {max_phidd} {max_acc_diff}");
}

/// A standing pose (constant input) with the feet at `x = ±d`.
fn standing(plane_feet_x: [f64; 2]) -> PlanarSample {
    PlanarSample {
        body: PlanarKin { x: 0.01, z: 1.0, ..Default::default() },
        feet: [PlanarKin { x: plane_feet_x[0], ..Default::default() }, PlanarKin { x: plane_feet_x[1], ..Default::default() }],
        cog: PlanarKin { x: 0.01, z: 0.9, ..Default::default() },
        rho: [0.5, 0.5],
        t_min_nm: -100.0,
        t_max_nm: 100.0,
        contact: [true, true],
        ..Default::default()
    }
}

fn conservative(plane: Plane) -> ModelParams {
    ModelParams {
        contact_damping_ns_per_m: 0.0,
        kp_nm_per_rad: 0.0,
        kd_nms_per_rad: 0.0,
        k_force_per_s: 0.0,
        k_position_per_s: 0.0,
        ..ModelParams::for_plane(plane)
    }
}

const TIGHT: Integrator = Integrator::Rk23 { abs_tol: 1e-12, rel_tol: 1e-10, max_step_s: 0.0 };

/// Energy (4.8) + (4.12) of the full model is conserved with damping and control off and a
/// constant planned pose: toe/heel contacts stay closed (sagittal, feet side by side).
#[test]
fn energy_is_conserved_full_model() {
    let p = conservative(Plane::Sagittal);
    // The soles (centred `sole_centre_m` ahead of the feet's reference points) under the body,
    // so that the small rocking keeps toes and heels on the ground.
    let c = p.sole_centre_m;
    let model = FullModel::new(p).unwrap_or_else(|e| panic!("{e}"));
    let mut input = PredictionInput::default();
    let s = standing([-c, -c]);
    input.fill_with(0.0, 0.01, 101, |_| s);
    let (mut x0, _) = init_full(&model, &s, 0.004, 0.0);
    x0[2] = 0.01;
    let mut tr = Trajectory::<6>::new(0.01, 101);
    let r = predict(&model.system(&input), x0, 0.0, 1.0, &TIGHT, &FallCriteria::default(), &mut tr);
    let e0 = model.energy(&s, &x0);
    let mut drift = 0.0f64;
    let mut all_closed = true;
    for x in &tr.states {
        drift = drift.max((model.energy(&s, x) - e0).abs() / e0.abs());
        all_closed &= model.derivative(&s, x).1 == 0b1111;
    }
    let phi_range = tr.states.iter().map(|x| x[1]).fold((f64::INFINITY, f64::NEG_INFINITY), |a, v| (a.0.min(v), a.1.max(v)));
    println!(
        "full model energy: E0 = {e0:.6} J, max relative drift over 1 s = {drift:.3e}, phi in [{:.5}, {:.5}], {} steps",
        phi_range.0, phi_range.1, r.steps
    );
    assert!(all_closed, "a contact opened");
    assert!(drift < 1e-6, "{drift}");
}

/// The same for the reduced model in the lateral plane (point feet at `y = ±0.1 m`, which give
/// it a rotational stiffness; in the sagittal plane walking in place its feet are in line).
#[test]
fn energy_is_conserved_reduced_model() {
    let p = conservative(Plane::Lateral);
    let model = ReducedModel::new(p).unwrap_or_else(|e| panic!("{e}"));
    let mut input = PredictionInput::default();
    let s = standing([-0.1, 0.1]);
    input.fill_with(0.0, 0.01, 101, |_| s);
    let (mut x0, _) = init_reduced(&model, &s, 0.003, 0.0);
    x0[2] = 0.01;
    let mut tr = Trajectory::<4>::new(0.01, 101);
    let r = predict(&model.system(&input), x0, 0.0, 1.0, &TIGHT, &FallCriteria::default(), &mut tr);
    let e0 = model.energy(&s, &x0);
    let mut drift = 0.0f64;
    let mut all_closed = true;
    for x in &tr.states {
        drift = drift.max((model.energy(&s, x) - e0).abs() / e0.abs());
        all_closed &= model.derivative(&s, x).1 == 0b11;
    }
    println!("reduced model energy: E0 = {e0:.6} J, max relative drift over 1 s = {drift:.3e}, {} steps", r.steps);
    assert!(all_closed, "a contact opened");
    assert!(drift < 1e-6, "{drift}");
}

/// Algorithm 1 ("Model Initialization (Reduced Model)") over a sweep of initial inclinations
/// (±0.1 rad) and phases (every 20 ms of the two-step walking-in-place horizon), both planes:
/// at most 3 iterations (the thesis: "for most cases the algorithm converges after
/// 2–3 iterations") for the reduced model with (4.34) and for the full model with (4.33) (its
/// line 3 from the reduced model's solution, `init` module doc), and the final `z` meets
/// (4.34)/(4.33) to 1e-9 N. The full model's `z(t0)` must equal, bit for bit, the one the loop
/// reaches from the thesis's line 3 `z_0 − m g/(4 k_c)`, whose pass counts are printed too
/// (up to 4 before the change).
#[test]
fn algorithm1_converges_within_three_iterations() {
    let m = prediction_support::walking_in_place();
    let mut hist = [[0usize; 6]; 4];
    let mut worst_res = 0.0f64;
    let mut cases = 0;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let input = input_for(&m, plane, 1.6, 0.02);
        let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let (k, mg) = (p.contact_stiffness_n_per_m, p.total_mass_kg * G);
        for s in &input.samples {
            for kk in -10..=10 {
                let phi = 0.01 * f64::from(kk);
                let (_, a) = init_reduced(&reduced, s, phi, 0.0);
                let (_, b) = init_full(&full, s, phi, 0.0);
                let offsets: [f64; 4] = std::array::from_fn(|i| full.contact_offset(s, i, phi, [p.alpha_d_rad; 2]));
                let thesis = algorithm1(&offsets, k, mg, p.ground_height_m - mg / (4.0 * k));
                assert!(a.converged && a.iterations <= 3, "reduced {plane:?} phi {phi}: {a:?}");
                assert!(b.converged && b.iterations <= 3, "full {plane:?} phi {phi}: {b:?}");
                assert!(thesis.converged && thesis.z_m == b.z_m, "full {plane:?} phi {phi}: {b:?} vs thesis start {thesis:?}");
                cases += 1;
                for (j, it) in [a.iterations, b.iterations, b.start_iterations, thesis.iterations].into_iter().enumerate() {
                    hist[j][(it as usize).min(5)] += 1;
                }
                worst_res = worst_res.max(a.residual_n.abs()).max(b.residual_n.abs());
            }
        }
    }
    let h = |j: usize| format!("{}/{}/{}/{}", hist[j][1], hist[j][2], hist[j][3], hist[j][4] + hist[j][5]);
    println!(
        "Algorithm 1: {cases} cases per model; passes 1/2/3/>=4: reduced {}; full {} (its reduced-model start {}); full from the thesis's line 3 {}; worst |residual| = {worst_res:.3e} N",
        h(0),
        h(1),
        h(2),
        h(3)
    );
    assert!(worst_res < 1e-9, "{worst_res}");
}

/// A small inclination error is predicted to recover, a large one to fall, by both models in
/// both planes (walking in place, Euler 1 ms, 1.2 s).
#[test]
fn small_error_recovers_large_error_falls() {
    let m = prediction_support::walking_in_place();
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let input = input_for(&m, plane, 1.2, 1e-3);
        for (phi0, expect_fall) in [(0.02, false), (0.2, true)] {
            let (tr, rr) = run_reduced(&input, &p, phi0, 0.0, 1.2);
            let (tf, rf) = run_full(&input, &p, phi0, 0.0, 1.2);
            let end_r = tr.last().map(|x| x[1]).unwrap_or(f64::NAN);
            let end_f = tf.last().map(|x| x[1]).unwrap_or(f64::NAN);
            println!(
                "{plane:?} phi0 = {phi0}: reduced fell {} ({:?} at +{:.3} s) final phi {end_r:.4}; full fell {} ({:?} at +{:.3} s) final phi {end_f:.4}",
                rr.fell,
                rr.cause,
                rr.fall_time_s - input.t0_s,
                rf.fell,
                rf.cause,
                rf.fall_time_s - input.t0_s
            );
            assert_eq!(rr.fell, expect_fall, "reduced {plane:?} {phi0}: {rr:?}");
            assert_eq!(rf.fell, expect_fall, "full {plane:?} {phi0}: {rf:?}");
            if !expect_fall {
                // Recovered: the error against the undisturbed prediction has decayed.
                let (tr0, _) = run_reduced(&input, &p, 0.0, 0.0, 1.2);
                let (tf0, _) = run_full(&input, &p, 0.0, 0.0, 1.2);
                let d_r = (end_r - tr0.last().map(|x| x[1]).unwrap_or(f64::NAN)).abs();
                let d_f = (end_f - tf0.last().map(|x| x[1]).unwrap_or(f64::NAN)).abs();
                println!("  final error against the undisturbed prediction: reduced {d_r:.4} rad, full {d_f:.4} rad");
                assert!(d_r < 0.5 * phi0 && d_f < 0.5 * phi0, "{d_r} {d_f}");
            }
        }
    }
}

/// Figures 4.3/4.12: the LIPM (4.5) predicts divergence for a disturbance the robot — here
/// the nonlinear controlled models — recovers from. The PD-LIPM (4.35) result is printed.
#[test]
fn lipm_diverges_where_nonlinear_model_recovers() {
    let m = prediction_support::walking_in_place();
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let input = input_for(&m, plane, 1.2, 1e-3);
        let (phi0, phid0) = (0.02, 0.05);
        let (_, rr) = run_reduced(&input, &p, phi0, phid0, 1.2);
        let (_, rf) = run_full(&input, &p, phi0, phid0, 1.2);
        let rl = run_lipm(&input, &p, LipmVariant::Plain, phi0, phid0, 1.2);
        let rp = run_lipm(&input, &p, LipmVariant::PdSaturated, phi0, phid0, 1.2);
        println!(
            "{plane:?} phi0 = {phi0} rad, phid0 = {phid0} rad/s: LIPM fell {} (+{:.3} s), PD-LIPM fell {} (max |phi| {:.4}), reduced fell {} (max |phi| {:.4}), full fell {} (max |phi| {:.4})",
            rl.fell,
            rl.fall_time_s - input.t0_s,
            rp.fell,
            rp.max_abs_inclination_rad,
            rr.fell,
            rr.max_abs_inclination_rad,
            rf.fell,
            rf.max_abs_inclination_rad
        );
        assert!(rl.fell && rl.cause == FallCause::Inclination, "{rl:?}");
        assert!(!rr.fell && !rf.fell, "{rr:?} {rf:?}");
    }
}

/// A prediction whose feet are all planned off the ground falls by flight.
#[test]
fn flight_is_a_fall() {
    let p = ModelParams::default();
    let model = ReducedModel::new(p).unwrap_or_else(|e| panic!("{e}"));
    let mut s = standing([0.0, 0.0]);
    for f in &mut s.feet {
        f.z = 0.05;
    }
    let mut input = PredictionInput::default();
    input.fill_with(0.0, 1e-3, 501, |_| s);
    let x0 = Vector4::new(0.0, 0.0, 0.0, 0.0);
    let mut tr = Trajectory::<4>::new(1e-3, 501);
    let r = predict(&model.system(&input), x0, 0.0, 0.5, &IntegratorSetup::EulerFine.integrator(), &FallCriteria::default(), &mut tr);
    println!("flight: {r:?}");
    assert!(r.fell && r.cause == FallCause::Flight, "{r:?}");
    assert!(r.fall_time_s > 0.1 && r.fall_time_s < 0.12, "{}", r.fall_time_s);
}

/// The setups are selected by the thesis's names.
#[test]
fn integrator_setups_by_name() {
    for s in IntegratorSetup::ALL {
        let j = serde_json::to_string(&s).unwrap_or_default();
        assert_eq!(j, format!("\"{}\"", s.name()));
        let back: IntegratorSetup = serde_json::from_str(&j).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(back, s);
    }
    let full = FullModel::new(ModelParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let _ = Vector6::<f64>::zeros();
    assert!(full.params().validate().is_ok());
}

/// The fast `sin_cos` of the models' hot paths (`eom::sin_cos`, Taylor polynomials for
/// `|x| ≤ 0.5`) is within 1 ulp of `f64::sin_cos` on a dense grid of `[−0.6, 0.6]` rad
/// (libm beyond 0.5).
#[test]
fn fast_sin_cos_within_one_ulp() {
    let ulps = |a: f64, b: f64| (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs();
    let (mut worst, mut differing, n) = (0u64, 0usize, 240_001);
    for i in 0..n {
        let x = -0.6 + 1.2 * i as f64 / (n - 1) as f64;
        let (s, c) = gaitflow_blocks::prediction::eom::sin_cos(x);
        let (s0, c0) = x.sin_cos();
        let d = ulps(s, s0).max(ulps(c, c0));
        worst = worst.max(d);
        differing += usize::from(d > 0);
    }
    println!("fast sin_cos on [-0.6, 0.6] ({n} points): worst {worst} ulp, {differing} points differ from f64::sin_cos");
    assert!(worst <= 1, "{worst} ulp");
}

/// The reduced model (4.24) exactly as printed, mass by mass, with `f64::sin_cos` and a
/// division by `det M` (the form before the speed-ups of `eom`/`reduced`): reference for
/// [`reduced_model_matches_reference_formulation`].
struct ReferenceReduced<'a> {
    p: ModelParams,
    input: &'a PredictionInput,
}

impl OdeSystem<4> for ReferenceReduced<'_> {
    fn eval(&self, t: f64, x: &Vector4<f64>) -> (Vector4<f64>, u32) {
        let s = self.input.at(t);
        let p = &self.p;
        let (k, d) = (2.0 * p.contact_stiffness_n_per_m, 2.0 * p.contact_damping_ns_per_m);
        let (z, phi, zd, phid) = (x[0], x[1], x[2], x[3]);
        let (sn, c) = phi.sin_cos();
        let (mut lz, mut lphi, mut mask) = (0.0, 0.0, 0);
        for (i, ft) in s.feet.iter().enumerate() {
            let dz = z - ft.x * sn + ft.z * c - p.ground_height_m;
            let dzd = zd - ft.xd * sn - ft.x * phid * c + ft.zd * c - ft.z * phid * sn;
            let f = -k * dz - d * dzd;
            if dz < 0.0 && f > 0.0 {
                lz += f;
                lphi += f * (-ft.x * c - ft.z * sn);
                mask |= 1 << i;
            }
        }
        if mask != 0 {
            let u = s.t_id_nm + p.kp_nm_per_rad * (s.phi_d_rad - phi) - p.kd_nms_per_rad * phid;
            lphi += u.max(s.t_min_nm).min(s.t_max_nm);
        }
        let mb = p.total_mass_kg - 2.0 * p.foot_mass_kg;
        let (mut m, mut mx, mut mz, mut mxd, mut mzd, mut mxdd, mut mzdd, mut mr2, mut mrrd, mut mzx) =
            (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (kk, mj) in [(&s.body, mb), (&s.feet[0], p.foot_mass_kg), (&s.feet[1], p.foot_mass_kg)] {
            m += mj;
            mx += mj * kk.x;
            mz += mj * kk.z;
            mxd += mj * kk.xd;
            mzd += mj * kk.zd;
            mxdd += mj * kk.xdd;
            mzdd += mj * kk.zdd;
            mr2 += mj * (kk.x * kk.x + kk.z * kk.z);
            mrrd += mj * (kk.x * kk.xd + kk.z * kk.zd);
            mzx += mj * (kk.z * kk.xdd - kk.x * kk.zdd);
        }
        let g = p.gravity_m_per_s2;
        let a = mx * c + mz * sn;
        let m22 = mr2 + p.inertia_kg_m2;
        let h1 = m * g + mzdd * c - mxdd * sn - phid * phid * (mz * c - mx * sn) - 2.0 * phid * (mxd * c + mzd * sn);
        let h2 = mzx + 2.0 * phid * mrrd - g * a;
        let (r1, r2) = (lz - h1, lphi - h2);
        let det = m * m22 - a * a;
        (Vector4::new(zd, phid, (m22 * r1 + a * r2) / det, (m * r2 + a * r1) / det), mask)
    }
    fn inclination(&self, _t: f64, x: &Vector4<f64>) -> f64 {
        x[1]
    }
}

/// The reduced model's right-hand side as implemented (fast `sin_cos`, feet summed before the
/// mass, reassociated contact sums, `1/det` — changes made for speed) against the
/// printed form evaluated term by term ([`ReferenceReduced`]): the Euler predictions of the
/// benchmark (0.8 s, 3 ms and 1 ms, walking in place, `φ0 = 0.03`, `φ̇0 = 0.1`, and an
/// undisturbed and a falling one) agree to 1e-12 in every state component.
#[test]
fn reduced_model_matches_reference_formulation() {
    let m = prediction_support::walking_in_place();
    let mut worst = 0.0f64;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams::for_plane(plane);
        let model = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        for dt in [3e-3, 1e-3] {
            let input = input_for(&m, plane, 0.8, dt);
            let reference = ReferenceReduced { p: p.clone(), input: &input };
            for (phi0, phid0) in [(0.03, 0.1), (0.0, 0.0), (0.2, 0.0)] {
                let (x0, _) = init_reduced(&model, &input.samples[0], phi0, phid0);
                let integ = Integrator::Euler { dt_s: dt };
                let (mut a, mut b) = (Trajectory::<4>::new(dt, 300), Trajectory::<4>::new(dt, 300));
                predict(&model.system(&input), x0, input.t0_s, 0.8, &integ, &FallCriteria::default(), &mut a);
                predict(&reference, x0, input.t0_s, 0.8, &integ, &FallCriteria::default(), &mut b);
                assert_eq!(a.states.len(), b.states.len(), "{plane:?} {dt} {phi0}");
                for (u, v) in a.states.iter().zip(&b.states) {
                    worst = worst.max((u - v).amax());
                }
            }
        }
    }
    println!("reduced model vs the term-by-term reference: max |state difference| over 12 Euler predictions = {worst:.2e}");
    assert!(worst < 1e-12, "{worst}");
}

/// The models predict the stabilisation that runs: the default `K_p`, `K_d` of (4.16)/(4.20)
/// are the `InertialStabilization` block's defaults for the same inclination — (3.1):
/// `T_y,stab = K_p,y (φx − φx,d) + …`, so the sagittal (x–z) models use `K_p,y`, `K_d,y` and
/// the lateral (y–z) ones `K_p,x`, `K_d,x`; the spatial model (φx about `y`, φy about `x`,
/// (4.60)) `[K_p,y, K_p,x]`. Values: 2000 / 1500 N·m/rad, 300 / 300 N·m·s/rad.
#[test]
fn model_gains_are_the_running_stabilisations() {
    use gaitflow_blocks::local::StabilizationGains;
    use gaitflow_blocks::prediction::spatial::SpatialParams;
    let g = StabilizationGains::default();
    let sag = ModelParams::for_plane(Plane::Sagittal);
    let lat = ModelParams::for_plane(Plane::Lateral);
    assert_eq!((sag.kp_nm_per_rad, sag.kd_nms_per_rad), (g.kp_y_nm_per_rad, g.kd_y_nms_per_rad));
    assert_eq!((lat.kp_nm_per_rad, lat.kd_nms_per_rad), (g.kp_x_nm_per_rad, g.kd_x_nms_per_rad));
    assert_eq!(ModelParams::default(), sag);
    assert_eq!((sag.kp_nm_per_rad, lat.kp_nm_per_rad), (2000.0, 1500.0));
    let sp = SpatialParams::default();
    assert_eq!(sp.kp_nm_per_rad, [g.kp_y_nm_per_rad, g.kp_x_nm_per_rad]);
    assert_eq!(sp.kd_nm_s_per_rad, [g.kd_y_nms_per_rad, g.kd_x_nms_per_rad]);
    // Other gains follow the mapping too.
    let other = StabilizationGains { kp_x_nm_per_rad: 1.0, kd_x_nms_per_rad: 2.0, kp_y_nm_per_rad: 3.0, kd_y_nms_per_rad: 4.0, ..g };
    let s = ModelParams::default().with_stabilization(Plane::Sagittal, &other);
    let l = ModelParams::default().with_stabilization(Plane::Lateral, &other);
    assert_eq!((s.kp_nm_per_rad, s.kd_nms_per_rad, l.kp_nm_per_rad, l.kd_nms_per_rad), (3.0, 4.0, 1.0, 2.0));
}

/// `eom::saturate`, the models' hot-path saturation, against `Saturation::apply`: the hard
/// saturation by comparisons equals `u.max(lo).min(hi)` bitwise for finite limits `lo ≤ hi`
/// and any `u` (random, on and beyond the limits, ±∞, NaN → `lo`); the smooth one is `apply`.
#[test]
fn hot_path_saturation_equals_apply() {
    use gaitflow_blocks::prediction::Saturation;
    use gaitflow_blocks::prediction::eom::saturate;
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let mut n = 0;
    for _ in 0..20_000 {
        let (a, b) = (100.0 * rnd(), 100.0 * rnd());
        let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
        for u in [150.0 * rnd(), lo, hi, 0.5 * (lo + hi), f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let want = Saturation::Hard.apply(u, lo, hi);
            let got = saturate(Saturation::Hard, u, lo, hi);
            assert_eq!(got.to_bits(), want.to_bits(), "u {u} in [{lo}, {hi}]: {got} vs {want}");
            let smooth = Saturation::Smooth { kappa_per_nm: 0.05 };
            assert_eq!(saturate(smooth, u, lo, hi).to_bits(), smooth.apply(u, lo, hi).to_bits(), "smooth u {u} in [{lo}, {hi}]");
            n += 1;
        }
    }
    // Equal limits (double support with a zero range) clamp to the limit.
    assert_eq!(saturate(Saturation::Hard, 3.0, 1.0, 1.0), 1.0);
    assert_eq!(saturate(Saturation::Hard, f64::NAN, 1.0, 1.0), 1.0);
    println!("{n} saturations bitwise equal");
}
