//! The spatial three-DoF prediction model of thesis section 4.5 (`prediction::spatial`),
//! eqs. (4.59)–(4.67), and the arm/wall contact (4.56)–(4.58).
//!
//! What each test compares with:
//! - `rotation_matches_4_60_and_4_61`: the columns of `A_IT` against (4.60) (`e_z = e_x × e_y`)
//!   and, for `φy = 0`, against `A_y(−φx)` of (4.6)/(4.9); the contact distance against (4.65).
//! - `reduces_to_the_planar_reduced_model`: with all masses in the `x–z` plane (`y = 0`) and
//!   `φy = 0`, the accelerations `φ̈x, z̈` against the planar reduced model (4.21)–(4.24)
//!   written out independently in this file from (4.9) (mass matrix as (4.14); second row of
//!   `h` with `m̄(zẍ − xz̈)` as Lagrange's equations give it).
//! - `planar_motion_keeps_the_lateral_inclination_zero`: a sagittal walking-like motion
//!   (`y = 0`) integrated for 1.6 s: φy and φ̇y stay exactly zero by symmetry.
//! - `energy_is_conserved_without_damping`: total mechanical energy (kinetic (4.63), gravity and
//!   contact springs (4.12), plus `½ K_p φ²` of an unsaturated P stabiliser) for a pose at
//!   rest in `T` with contact and stabiliser damping off; classic RK4 (test-local) shows
//!   conservation to integration accuracy, Euler shows first-order drift.
//! - `small_inclination_recovers_large_one_falls`: thesis defaults, Euler at the thesis's
//!   `Δt = 3 ms` (4.5): 0.03 rad recovers (sagittal and lateral), 0.3 rad falls.
//! - `equations_of_motion_satisfy_lagranges_equations`: for a time-varying 3-D motion with the
//!   feet in the air, `d/dt ∂L/∂q̇ − ∂L/∂q = 0` by finite differences of a Lagrangian written
//!   out in the test from (4.62)–(4.64).
//! - `input_from_a_planned_sample`: the mapping of `MotionSample` to the model input.
//! - `wall_contact_catches_a_fall`: (4.56)–(4.58): the generalised force equals `J_aᵀ F_a`
//!   and a hand on a wall keeps the 0.3 rad case from falling.
//! - `spatial_model_matches_the_matrix_reference` and
//!   `closed_form_matches_the_matrix_reference_at_random_states`: the closed-form `M_s`, `h_s`
//!   from precomputed mass moments (made for speed) against the point-mass form with full
//!   3×3 matrices and an LU solve written out in this file: ≤ 1e-12 relative (rounding only),
//!   along 267-step trajectories and at 4000 random states and 3-D inputs.
//! - `grid_rows_equal_the_row_per_step`: the index-based Euler path on a `SpatialGrid`'s
//!   precomputed rows against the row computed from the input at every step: bitwise.
//! - `lane_kernel_equals_the_previous_implementation`: the lane-wise right-hand side (made for
//!   speed: pairs of the same operations in the two lanes of a register) against the
//!   previous scalar implementation kept as `SpatialModel::derivative_reference`: bitwise, at
//!   4000 random states and 3-D inputs and along 267-step Euler trajectories (standing,
//!   swaying, on a wall, large lateral, walking in place on the grid), for the SIMD lanes
//!   (AVX-512, AVX or SSE2 as the processor has them, and SSE2 alone) and the portable lanes.
//! - `grid_from_a_planned_motion`: `SpatialGrid::fill_from` against `SpatialInput::from_sample`
//!   of `local_sample_at` (equal) and its interpolation between grid points.
//!
//! Run: `cargo test -p gaitflow-blocks --test prediction_spatial -- --nocapture`.

use gaitflow_blocks::prediction::spatial::{
    SpatialGrid, SpatialInput, SpatialModel, SpatialMotion, SpatialParams, SpatialState, WallContact, a_it, euler_step, integrate_euler,
    integrate_euler_portable, integrate_euler_reference, integrate_euler_without_avx,
};
use gaitflow_blocks::signals::{Kin3, MotionSample};
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};
mod common;
mod prediction_support;
use common::allocations;

#[global_allocator]
static A: common::Counting = common::Counting;

fn point(x: f64, y: f64, z: f64) -> Kin3 {
    Kin3 { p: Vector3::new(x, y, z), ..Default::default() }
}

/// Standing in double support: feet at `y = ±0.1 m`, body at 0.9 m, limits `±F l/2`, `±F w/2`.
fn standing(params: &SpatialParams) -> SpatialInput {
    let f = params.total_mass_kg() * params.gravity_m_per_s2;
    let (lx, ly) = (0.5 * f * params.foot_length_m, 0.5 * f * params.foot_width_m);
    SpatialInput {
        body: point(0.0, 0.0, 0.9),
        feet: [point(0.0, -0.1, 0.0), point(0.0, 0.1, 0.0)],
        torque_limits_nm: [[-lx, lx], [-ly, ly]],
        ..Default::default()
    }
}

fn start(model: &SpatialModel, phi_x: f64, phi_y: f64, u: &SpatialInput) -> SpatialState {
    let z = model.equilibrium_height(phi_x, phi_y, u).unwrap();
    SpatialState { q: Vector3::new(phi_x, phi_y, z), qd: Vector3::zeros() }
}

#[test]
fn rotation_matches_4_60_and_4_61() {
    let (px, py) = (0.3, -0.2);
    let a = a_it(px, py);
    let ex = Vector3::new(px.cos(), 0.0, -px.sin());
    let ey = Vector3::new(0.0, py.cos(), py.sin());
    assert!((a.column(0) - ex).norm() < 1e-15 && (a.column(1) - ey).norm() < 1e-15);
    assert!((a.column(2) - ex.cross(&ey)).norm() < 1e-15);
    println!("A_IT(0.3, -0.2): e_x·e_y = {:.6} (= −sin φx sin φy = {:.6}; (4.61) is not orthonormal)", ex.dot(&ey), -px.sin() * py.sin());
    // φy = 0: (4.9), I r = [x cφ + z sφ, y, −x sφ + z cφ].
    let a0 = a_it(px, 0.0);
    let (x, y, z) = (0.2, 0.1, 0.9);
    let r = a0 * Vector3::new(x, y, z);
    let r49 = Vector3::new(x * px.cos() + z * px.sin(), y, -x * px.sin() + z * px.cos());
    assert!((r - r49).norm() < 1e-15);
    // (4.65) through the model's contact distances.
    let model = SpatialModel::default();
    let mut u = standing(&model.params);
    u.feet[0] = point(0.07, -0.1, 0.02);
    let st = SpatialState { q: Vector3::new(px, py, 0.01), qd: Vector3::zeros() };
    let e = model.eval(&st, &u);
    let f = u.feet[0].p;
    let d465 = 0.01 - f[0] * px.sin() + f[1] * py.sin() + f[2] * px.cos() * py.cos() - model.params.z0_m;
    assert!((e.contact_distance_m[0] - d465).abs() < 1e-15, "{} vs {d465}", e.contact_distance_m[0]);
}

/// The planar reduced model (4.21)–(4.24) in generalised coordinates `[z, φ]`, written out from
/// (4.9) here so that the comparison does not share code with the spatial model.
fn planar_reduced(p: &SpatialParams, z: f64, phi: f64, zd: f64, phid: f64, u: &SpatialInput) -> (f64, f64) {
    let (s, c) = phi.sin_cos();
    let g = p.gravity_m_per_s2;
    let mut sum = [0.0f64; 10]; // m, mx, mz, mxd, mzd, mxdd, mzdd, mr2, mrrd, m(zẍ − xz̈)
    for (m, k) in [(p.body_mass_kg, &u.body), (p.foot_mass_kg, &u.feet[0]), (p.foot_mass_kg, &u.feet[1])] {
        let (x, zz) = (k.p[0], k.p[2]);
        let v = [1.0, x, zz, k.v[0], k.v[2], k.a[0], k.a[2], x * x + zz * zz, x * k.v[0] + zz * k.v[2], zz * k.a[0] - x * k.a[2]];
        for i in 0..10 {
            sum[i] += m * v[i];
        }
    }
    let [m, mx, mz, mxd, mzd, mxdd, mzdd, mr2, mrrd, mzx] = sum;
    let off = -(mx * c + mz * s);
    let mm = Matrix2::new(m, off, off, mr2 + p.theta_yy_kg_m2);
    let h = Vector2::new(
        m * g + mzdd * c - mxdd * s - phid * phid * (mz * c - mx * s) - 2.0 * phid * (mxd * c + mzd * s),
        mzx + 2.0 * phid * mrrd - g * (mx * c + mz * s),
    );
    let mut lam = Vector2::zeros();
    for f in &u.feet {
        let (x, zf) = (f.p[0], f.p[2]);
        let dz = z - x * s + zf * c - p.z0_m; // (4.21)
        let dzd = zd - f.v[0] * s - x * phid * c + f.v[2] * c - zf * phid * s; // (4.22)
        if dz < 0.0 {
            let fz = (-p.contact_stiffness_n_per_m * dz - p.contact_damping_n_s_per_m * dzd).max(0.0);
            lam += Vector2::new(1.0, -x * c - zf * s) * fz;
        }
    }
    let t = (u.t_id_nm[0] + p.kp_nm_per_rad[0] * (u.inclination_d_rad[0] - phi) - p.kd_nm_s_per_rad[0] * phid)
        .clamp(u.torque_limits_nm[0][0], u.torque_limits_nm[0][1]); // (4.20)
    let qdd = mm.lu().solve(&(lam + Vector2::new(0.0, t) - h)).unwrap();
    (qdd[0], qdd[1])
}

#[test]
fn reduces_to_the_planar_reduced_model() {
    let model = SpatialModel::default();
    let p = model.params;
    let mut worst = 0.0f64;
    let mut cases = 0;
    for k in 0..200 {
        let f = k as f64;
        let w = |a: f64, b: f64| a * (b * f).sin();
        let kin = |x: f64, z: f64, i: f64| Kin3 {
            p: Vector3::new(x + w(0.05, 0.3 + i), 0.0, z + w(0.02, 0.7 + i)),
            v: Vector3::new(w(0.3, 1.1 + i), 0.0, w(0.2, 0.9 + i)),
            a: Vector3::new(w(2.0, 1.7 + i), 0.0, w(1.5, 2.3 + i)),
        };
        let mut u = standing(&p);
        u.body = kin(0.02, 0.9, 0.0);
        u.feet = [kin(0.1, 0.01, 0.1), kin(-0.1, 0.02, 0.2)];
        u.t_id_nm = [w(20.0, 0.37), 0.0];
        u.inclination_d_rad = [w(0.01, 0.53), 0.0];
        let st =
            SpatialState { q: Vector3::new(w(0.3, 0.13), 0.0, w(0.004, 0.41) - 0.002), qd: Vector3::new(w(1.0, 0.29), 0.0, w(0.1, 0.61)) };
        let e = model.eval(&st, &u);
        let (zdd, phidd) = planar_reduced(&p, st.q[2], st.q[0], st.qd[2], st.qd[0], &u);
        let d = (e.derivative.qd[0] - phidd).abs().max((e.derivative.qd[2] - zdd).abs());
        assert_eq!(e.derivative.qd[1], 0.0, "lateral acceleration for a planar motion");
        worst = worst.max(d / (1.0 + phidd.abs().max(zdd.abs())));
        cases += 1;
    }
    println!("planar reduction: {cases} random states, largest relative difference of (φ̈x, z̈) vs the planar (4.23): {worst:.3e}");
    assert!(worst < 1e-10, "{worst}");
}

#[test]
fn planar_motion_keeps_the_lateral_inclination_zero() {
    let model = SpatialModel::default();
    let p = model.params;
    let base = standing(&p);
    // Sagittal walking-in-place-like motion in the x–z plane (side view: both feet at x = 0):
    // the body sways slightly in x, the feet lift in turn.
    let motion = move |t: f64| {
        let mut u = base;
        let w = 2.0 * std::f64::consts::PI / 1.6;
        u.body = Kin3 {
            p: Vector3::new(0.01 * (w * t).sin(), 0.0, 0.9),
            v: Vector3::new(0.01 * w * (w * t).cos(), 0.0, 0.0),
            a: Vector3::new(-0.01 * w * w * (w * t).sin(), 0.0, 0.0),
        };
        let lift = |t0: f64, t1: f64, x: f64| {
            if t > t0 && t < t1 {
                let v = std::f64::consts::PI / (t1 - t0);
                let s = (v * (t - t0)).sin();
                let c = (v * (t - t0)).cos();
                Kin3 {
                    p: Vector3::new(x, 0.0, 0.04 * s * s),
                    v: Vector3::new(0.0, 0.0, 0.08 * s * c * v),
                    a: Vector3::new(0.0, 0.0, 0.08 * v * v * (c * c - s * s)),
                }
            } else {
                point(x, 0.0, 0.0)
            }
        };
        u.feet = [lift(0.16, 0.8, 0.0), lift(0.96, 1.6, 0.0)];
        u
    };
    let z0 = start(&model, 0.02, 0.0, &motion(0.0));
    let mut max_y = 0.0f64;
    let mut max_x = 0.0f64;
    let end = integrate_euler(&model, 0.0, z0, &motion, 0.001, 1600, |_, _, z| {
        max_y = max_y.max(z.q[1].abs()).max(z.qd[1].abs());
        max_x = max_x.max(z.q[0].abs());
    });
    println!(
        "planar motion, 1.6 s Euler 1 ms from φx = 0.02: max |φy|,|φ̇y| = {max_y:e}, max |φx| = {max_x:.4}, final φx = {:.5}",
        end.q[0]
    );
    assert_eq!(max_y, 0.0);
    assert!(end.is_finite() && max_x < 0.1);
}

fn rk4<M: Fn(f64) -> SpatialInput>(model: &SpatialModel, t: f64, z: &SpatialState, m: &M, h: f64) -> SpatialState {
    let k1 = model.rhs(t, z, m);
    let k2 = model.rhs(t + 0.5 * h, &z.add_scaled(&k1, 0.5 * h), m);
    let k3 = model.rhs(t + 0.5 * h, &z.add_scaled(&k2, 0.5 * h), m);
    let k4 = model.rhs(t + h, &z.add_scaled(&k3, h), m);
    SpatialState {
        q: z.q + (k1.q + k2.q * 2.0 + k3.q * 2.0 + k4.q) * (h / 6.0),
        qd: z.qd + (k1.qd + k2.qd * 2.0 + k3.qd * 2.0 + k4.qd) * (h / 6.0),
    }
}

#[test]
fn energy_is_conserved_without_damping() {
    let params = SpatialParams {
        contact_damping_n_s_per_m: 0.0,
        kd_nm_s_per_rad: [0.0; 2],
        theta_xx_kg_m2: 3.0,
        theta_yy_kg_m2: 5.0,
        ..Default::default()
    };
    let model = SpatialModel::new(params);
    let mut u = standing(&params);
    u.body = point(0.02, 0.01, 0.9);
    u.feet = [point(0.05, -0.1, 0.0), point(-0.03, 0.1, 0.01)];
    u.torque_limits_nm = [[f64::NEG_INFINITY, f64::INFINITY]; 2];
    let motion = move |_t: f64| u;
    let energy = |z: &SpatialState| {
        let e = model.energy(z, &u);
        e.total() + 0.5 * params.kp_nm_per_rad[0] * z.q[0] * z.q[0] + 0.5 * params.kp_nm_per_rad[1] * z.q[1] * z.q[1]
    };
    let z0 = start(&model, 0.03, -0.02, &u);
    let z0 = SpatialState { qd: Vector3::new(0.1, 0.05, 0.0), ..z0 };
    let e0 = energy(&z0);
    let scale = model.energy(&z0, &u).kinetic + 0.5 * params.kp_nm_per_rad[0] * 0.03f64.powi(2);
    let run = |h: f64, use_rk4: bool| {
        let n = (2.0 / h).round() as usize;
        let mut z = z0;
        let mut drift = 0.0f64;
        let mut min_phi_y = 0.0f64;
        for k in 0..n {
            let t = k as f64 * h;
            z = if use_rk4 { rk4(&model, t, &z, &motion, h) } else { euler_step(&model, t, &z, &motion, h) };
            drift = drift.max((energy(&z) - e0).abs());
            min_phi_y = min_phi_y.min(z.q[1]);
        }
        (drift, min_phi_y)
    };
    let (rk, phi_y) = run(1e-4, true);
    let (eu1, _) = run(1e-4, false);
    let (eu2, _) = run(5e-5, false);
    println!(
        "energy over 2 s (oscillation energy scale {scale:.3} J, total {e0:.3} J): RK4 1e-4 s max |ΔE| = {rk:.3e} J; Euler 1e-4 s {eu1:.3e} J, 5e-5 s {eu2:.3e} J (ratio {:.2}); min φy {phi_y:.4}",
        eu1 / eu2
    );
    assert!(rk < 1e-6 * scale.max(1.0), "{rk}");
    assert!(eu1 / eu2 > 1.7 && eu1 / eu2 < 2.3, "Euler drift is first order");
}

#[test]
fn small_inclination_recovers_large_one_falls() {
    let model = SpatialModel::default();
    let u = standing(&model.params);
    let motion = move |_t: f64| u;
    let dt = 0.003;
    let mut report = Vec::new();
    for (axis, phi0, expect_fall) in [(0usize, 0.03, false), (0, 0.3, true), (1, 0.03, false), (1, 0.3, true)] {
        let (px, py) = if axis == 0 { (phi0, 0.0) } else { (0.0, phi0) };
        let z0 = start(&model, px, py, &u);
        let mut max_abs = 0.0f64;
        let end = integrate_euler(&model, 0.0, z0, &motion, dt, 1000, |_, _, z| max_abs = max_abs.max(z.q[axis].abs()));
        report.push(format!("axis {axis} φ0 = {phi0}: max |φ| = {max_abs:.4} rad, φ(3 s) = {:.3e} rad", end.q[axis]));
        if expect_fall {
            assert!(max_abs > 1.0, "{}", report.last().unwrap());
        } else {
            assert!(end.q[axis].abs() < 1e-3 && max_abs <= phi0 + 1e-9, "{}", report.last().unwrap());
        }
    }
    println!("Euler Δt = 3 ms, 3 s, standing in DS with thesis defaults:\n  {}", report.join("\n  "));
}

/// A wall 0.5 m ahead (normal −x, 5000 N/m, 500 N s/m) and the standing input with the hand at
/// (0.2, 0, 1.2) m touching it: the wall-leaning case of the model-equivalence tests below.
fn leaning_on_a_wall() -> (SpatialParams, SpatialInput) {
    let wall = WallContact {
        normal: Vector3::new(-1.0, 0.0, 0.0),
        neutral_point_m: Vector3::new(0.5, 0.0, 0.0),
        stiffness_n_per_m: 5000.0,
        damping_n_s_per_m: 500.0,
    };
    let with_wall = SpatialParams { wall: Some(wall), ..Default::default() };
    let mut on_wall = standing(&with_wall);
    on_wall.hand = Some(point(0.2, 0.0, 1.2));
    (with_wall, on_wall)
}

#[test]
fn wall_contact_catches_a_fall() {
    let wall = WallContact {
        normal: Vector3::new(-1.0, 0.0, 0.0),
        neutral_point_m: Vector3::new(0.5, 0.0, 0.0),
        stiffness_n_per_m: 5000.0,
        damping_n_s_per_m: 500.0,
    };
    let params = SpatialParams { wall: Some(wall), ..Default::default() };
    let model = SpatialModel::new(params);
    let mut u = standing(&params);
    u.hand = Some(point(0.2, 0.0, 1.2));
    // (4.57): the generalised wall force is J_aᵀ F_a (J_a by central differences here).
    let st = SpatialState { q: Vector3::new(0.3, 0.05, -0.001), qd: Vector3::new(0.2, -0.1, 0.01) };
    let with = model.eval(&st, &u);
    let without = model.eval(&st, &SpatialInput { hand: None, ..u });
    assert!(with.wall_force_n[0] < 0.0, "pushes out of the wall: {:?}", with.wall_force_n);
    let r = |q: Vector3<f64>| Vector3::new(0.0, 0.0, q[2]) + a_it(q[0], q[1]) * Vector3::new(0.2, 0.0, 1.2);
    let mut j = Matrix3::zeros();
    for c in 0..3 {
        let mut e = Vector3::zeros();
        e[c] = 1e-6;
        j.set_column(c, &((r(st.q + e) - r(st.q - e)) / 2e-6));
    }
    let m = model.mass_matrix(&st, &u);
    let lam = m * (with.derivative.qd - without.derivative.qd);
    let expect = j.transpose() * with.wall_force_n;
    println!("wall force {:?} N; M Δq̈ = {:?}, J_aᵀ F_a = {:?}", with.wall_force_n.as_slice(), lam.as_slice(), expect.as_slice());
    assert!((lam - expect).norm() < 1e-6 * expect.norm().max(1.0));
    // The 0.3 rad forward lean that falls without the wall is caught by the hand.
    let motion = move |_t: f64| u;
    let z0 = start(&model, 0.3, 0.0, &u);
    let mut max_phi = 0.0f64;
    let end = integrate_euler(&model, 0.0, z0, &motion, 0.001, 3000, |_, _, z| max_phi = max_phi.max(z.q[0]));
    println!(
        "leaning on the wall from φx = 0.3: max φx = {max_phi:.4} rad, φx(3 s) = {:.4} rad, hand force {:.1} N",
        end.q[0],
        model.eval(&end, &u).wall_force_n.norm()
    );
    assert!(max_phi < 0.4 && end.q[0] > 0.2);
}

#[test]
fn right_hand_side_does_not_allocate() {
    let model = SpatialModel::default();
    let u = standing(&model.params);
    let motion = move |_t: f64| u;
    let z0 = start(&model, 0.05, -0.03, &u);
    let before = allocations();
    let mut acc = 0.0;
    for k in 0..100 {
        acc += model.rhs(k as f64 * 0.003, &z0, &motion).qd[0];
    }
    let end = integrate_euler(&model, 0.0, z0, &motion, 0.003, 300, |_, _, _| {});
    assert_eq!(allocations() - before, 0, "allocations in rhs / Euler");
    assert!(acc.is_finite() && end.is_finite());
    let v: Vec<u8> = Vec::with_capacity(8);
    assert!(allocations() > before, "{}", v.capacity());
}

/// The equations of motion satisfy Lagrange's equations (4.7) for a time-varying 3-D motion:
/// the Lagrangian `L = E_kin − E_grav` is written out here from (4.62)–(4.64) (velocities from
/// central differences of [`a_it`], rotational energy with `Tω = A_ITᵀ [φ̇y, φ̇x, 0]ᵀ`), and
/// `d/dt ∂L/∂q̇ − ∂L/∂q` is evaluated by finite differences along the model's own
/// acceleration. Feet in the air and the stabiliser off, so there are no other forces: the
/// residual must vanish. This checks the Coriolis, time-varying and rotational terms that the
/// planar and the static energy tests do not reach.
#[test]
fn equations_of_motion_satisfy_lagranges_equations() {
    let params = SpatialParams {
        kp_nm_per_rad: [0.0; 2],
        kd_nm_s_per_rad: [0.0; 2],
        theta_xx_kg_m2: 3.0,
        theta_yy_kg_m2: 5.0,
        ..Default::default()
    };
    let model = SpatialModel::new(params);
    let sin_kin = |o: [f64; 3], a: [f64; 3], w: [f64; 3], t: f64| {
        let mut k = Kin3::default();
        for c in 0..3 {
            k.p[c] = o[c] + a[c] * (w[c] * t).sin();
            k.v[c] = a[c] * w[c] * (w[c] * t).cos();
            k.a[c] = -a[c] * w[c] * w[c] * (w[c] * t).sin();
        }
        k
    };
    let motion = move |t: f64| SpatialInput {
        body: sin_kin([0.02, 0.01, 0.9], [0.05, 0.04, 0.02], [3.0, 2.1, 5.3], t),
        feet: [
            sin_kin([0.1, -0.1, 0.3], [0.1, 0.02, 0.05], [2.0, 3.3, 4.1], t),
            sin_kin([-0.1, 0.1, 0.35], [0.08, 0.03, 0.04], [2.7, 1.9, 3.6], t),
        ],
        torque_limits_nm: [[-1e9, 1e9]; 2],
        ..Default::default()
    };
    let lagrangian = |q: Vector3<f64>, qd: Vector3<f64>, t: f64| {
        let u = motion(t);
        let a = a_it(q[0], q[1]);
        let h = 1e-5;
        let da = |k: usize| {
            let mut e = [0.0; 2];
            e[k] = h;
            (a_it(q[0] + e[0], q[1] + e[1]) - a_it(q[0] - e[0], q[1] - e[1])) / (2.0 * h)
        };
        let (ax, ay) = (da(0), da(1));
        let mut l = 0.0;
        for (m, k) in [(params.body_mass_kg, &u.body), (params.foot_mass_kg, &u.feet[0]), (params.foot_mass_kg, &u.feet[1])] {
            let v = ax * k.p * qd[0] + ay * k.p * qd[1] + Vector3::new(0.0, 0.0, qd[2]) + a * k.v;
            let r_z = q[2] + (a * k.p)[2];
            l += 0.5 * m * v.norm_squared() - m * params.gravity_m_per_s2 * r_z;
        }
        let w = a.transpose() * Vector3::new(qd[1], qd[0], 0.0);
        l + 0.5 * (params.theta_xx_kg_m2 * w[0] * w[0] + params.theta_yy_kg_m2 * w[1] * w[1])
    };
    let mut worst = 0.0f64;
    for (i, (q, qd)) in [
        (Vector3::new(0.2, -0.15, 0.0), Vector3::new(0.5, -0.4, 0.1)),
        (Vector3::new(-0.4, 0.3, 0.05), Vector3::new(-1.0, 0.7, -0.2)),
        (Vector3::new(0.05, 0.02, -0.01), Vector3::new(0.1, 0.2, 0.0)),
    ]
    .into_iter()
    .enumerate()
    {
        let t0 = 0.37 * i as f64;
        let st = SpatialState { q, qd };
        let e = model.eval(&st, &motion(t0));
        assert!(e.contact_force_n == [0.0, 0.0], "feet must be in the air");
        let qdd = e.derivative.qd;
        let momentum = |tau: f64| {
            let (qq, qv) = (q + qd * tau + qdd * (0.5 * tau * tau), qd + qdd * tau);
            let mut p = Vector3::zeros();
            for c in 0..3 {
                let mut d = Vector3::zeros();
                d[c] = 1e-3;
                p[c] = (lagrangian(qq, qv + d, t0 + tau) - lagrangian(qq, qv - d, t0 + tau)) / 2e-3;
            }
            p
        };
        let h = 1e-4;
        let dp = (momentum(h) - momentum(-h)) / (2.0 * h);
        let mut dl = Vector3::zeros();
        for c in 0..3 {
            let mut d = Vector3::zeros();
            d[c] = 1e-4;
            dl[c] = (lagrangian(q + d, qd, t0) - lagrangian(q - d, qd, t0)) / 2e-4;
        }
        let r = dp - dl;
        let rel = r.norm() / dl.norm().max(dp.norm());
        println!("state {i}: d/dt ∂L/∂q̇ = {:?}, ∂L/∂q = {:?}, relative residual {rel:.3e}", dp.as_slice(), dl.as_slice());
        worst = worst.max(rel);
    }
    assert!(worst < 1e-6, "{worst}");
}

#[test]
fn input_from_a_planned_sample() {
    let p = SpatialParams::default();
    let s = MotionSample {
        body: point(0.01, 0.02, 0.9),
        t_id_nm: Vector2::new(1.0, 2.0),
        inclination_d_rad: Vector2::new(0.1, 0.2),
        force_n: Vector3::new(0.0, 0.0, 600.0),
        ..Default::default()
    };
    let u = SpatialInput::from_sample(&s, &p);
    assert_eq!(u.body, s.body);
    assert_eq!(u.t_id_nm, [2.0, 1.0], "moment about y acts on φx, about x on φy");
    assert_eq!(u.inclination_d_rad, [-0.1, 0.2], "stabilisation convention to (4.60)");
    // The sole reaches from 0.08 m behind to 0.16 m in front of the ankle: T_y = −p_x F_z ∈
    // [−0.16·600, 0.08·600]; laterally ±0.055·600.
    let want = [[-96.0, 48.0], [-33.0, 33.0]];
    for (got, want) in u.torque_limits_nm.iter().flatten().zip(want.iter().flatten()) {
        assert!((got - want).abs() < 1e-9, "{:?}", u.torque_limits_nm);
    }
}

/// The right-hand side (4.66)–(4.67) written with full 3×3 matrices, independently of the
/// model's sparse, fused evaluation: `A_IT` from [`a_it`] with `f64::sin_cos`, its first and
/// second partial derivatives written out from (4.61), `J_j = [∂A/∂φx p_j, ∂A/∂φy p_j, e_z]`,
/// `M_s = Σ m_j J_jᵀ J_j + diag(Θyy cy², Θxx cx², 0)`, `h_s = Σ m_j J_jᵀ (b_j + g e_z) +`
/// the rotational bias, point-foot contacts (4.65), saturated `T_stab` (4.20), the wall
/// contact (4.56)–(4.58), and an LU solve.
fn reference_rhs(p: &SpatialParams, z: &SpatialState, u: &SpatialInput) -> SpatialState {
    let (fx, fy) = (z.q[0], z.q[1]);
    let (wx, wy) = (z.qd[0], z.qd[1]);
    let (sx, cx) = fx.sin_cos();
    let (sy, cy) = fy.sin_cos();
    let a = a_it(fx, fy);
    let ax = Matrix3::new(-sx, 0.0, cx * cy, 0.0, 0.0, sx * sy, -cx, 0.0, -sx * cy);
    let ay = Matrix3::new(0.0, 0.0, -sx * sy, 0.0, -sy, -cx * cy, 0.0, cy, -cx * sy);
    let axx = Matrix3::new(-cx, 0.0, -sx * cy, 0.0, 0.0, cx * sy, sx, 0.0, -cx * cy);
    let axy = Matrix3::new(0.0, 0.0, -cx * sy, 0.0, 0.0, sx * cy, 0.0, 0.0, sx * sy);
    let ayy = Matrix3::new(0.0, 0.0, -sx * cy, 0.0, -cy, cx * sy, 0.0, -sy, -cx * cy);
    let jac = |q: &Vector3<f64>| Matrix3::from_columns(&[ax * q, ay * q, Vector3::z()]);
    let mut m = Matrix3::from_diagonal(&Vector3::new(p.theta_yy_kg_m2 * cy * cy, p.theta_xx_kg_m2 * cx * cx, 0.0));
    let mut h = Vector3::new(
        -2.0 * p.theta_yy_kg_m2 * cy * sy * wx * wy + p.theta_xx_kg_m2 * cx * sx * wy * wy,
        -2.0 * p.theta_xx_kg_m2 * cx * sx * wx * wy + p.theta_yy_kg_m2 * cy * sy * wx * wx,
        0.0,
    );
    for (mass, k) in [(p.body_mass_kg, &u.body), (p.foot_mass_kg, &u.feet[0]), (p.foot_mass_kg, &u.feet[1])] {
        let j = jac(&k.p);
        let b = (axx * (wx * wx) + axy * (2.0 * wx * wy) + ayy * (wy * wy)) * k.p
            + (ax * wx + ay * wy) * k.v * 2.0
            + a * k.a
            + Vector3::new(0.0, 0.0, p.gravity_m_per_s2);
        m += j.transpose() * j * mass;
        h += j.transpose() * b * mass;
    }
    let mut rhs = -h;
    for f in &u.feet {
        let j = jac(&f.p);
        let grad = Vector3::new(j[(2, 0)], j[(2, 1)], 1.0);
        let dz = z.q[2] + (a * f.p)[2] - p.z0_m;
        let rate = grad.dot(&z.qd) + (a * f.v)[2];
        if dz < 0.0 {
            rhs += grad * (-p.contact_stiffness_n_per_m * dz - p.contact_damping_n_s_per_m * rate).max(0.0);
        }
    }
    for i in 0..2 {
        let raw = u.t_id_nm[i] + p.kp_nm_per_rad[i] * (u.inclination_d_rad[i] - z.q[i]) - p.kd_nm_s_per_rad[i] * z.qd[i];
        rhs[i] += raw.clamp(u.torque_limits_nm[i][0], u.torque_limits_nm[i][1]);
    }
    if let (Some(w), Some(hand)) = (p.wall, u.hand) {
        let j = jac(&hand.p);
        let r = Vector3::new(0.0, 0.0, z.q[2]) + a * hand.p;
        let v = j * z.qd + a * hand.v;
        let d = w.normal.dot(&(r - w.neutral_point_m));
        let mag = -(w.stiffness_n_per_m * d + w.damping_n_s_per_m * w.normal.dot(&v));
        if d < 0.0 && mag > 0.0 {
            rhs += j.transpose() * (w.normal * (mag / w.normal.norm_squared()));
        }
    }
    let qdd = m.lu().solve(&rhs).expect("M_s is positive definite");
    SpatialState { q: z.qd, qd: qdd }
}

/// A walking-like spatial motion with the feet on the ground: body swaying in `x`, `y` and
/// `z`, a foot sliding in the plane of the sole (velocities and accelerations consistent),
/// planned moments and inclinations non-zero.
fn swaying(params: &SpatialParams) -> Box<dyn Fn(f64) -> SpatialInput> {
    let base = standing(params);
    Box::new(move |t: f64| {
        let mut u = base;
        let s = |a: f64, w: f64| Kin3 {
            p: Vector3::new(a * (w * t).sin(), 0.0, 0.0),
            v: Vector3::new(a * w * (w * t).cos(), 0.0, 0.0),
            a: Vector3::new(-a * w * w * (w * t).sin(), 0.0, 0.0),
        };
        let (bx, by, bz) = (s(0.05, 4.0), s(0.04, 3.9), s(0.01, 7.8));
        u.body.p += Vector3::new(bx.p.x, by.p.x, bz.p.x);
        u.body.v = Vector3::new(bx.v.x, by.v.x, bz.v.x);
        u.body.a = Vector3::new(bx.a.x, by.a.x, bz.a.x);
        let f = s(0.03, 2.5);
        u.feet[1].p.x += f.p.x;
        u.feet[1].v.x = f.v.x;
        u.feet[1].a.x = f.a.x;
        u.t_id_nm = [10.0 * (3.0 * t).sin(), -5.0 * (2.0 * t).cos()];
        u.inclination_d_rad = [0.01, -0.005];
        u
    })
}

/// The model's evaluation (fast `sin_cos` ≤ 1 ulp from `f64::sin_cos`, sparse `A_IT` products,
/// the feet's contact geometry shared with their mass terms, adjugate solve — made for
/// speed) against [`reference_rhs`]: 267 Euler steps of 3 ms (the benchmark's 0.8 s) from
/// disturbed states standing, swaying, leaning on a wall and with a large lateral inclination;
/// every state component agrees to 1e-12 relative to the largest magnitude of that component
/// over the trajectory (the two differ by rounding only).
#[test]
fn spatial_model_matches_the_matrix_reference() {
    let (with_wall, on_wall) = leaning_on_a_wall();
    let sway = swaying(&SpatialParams::default());
    type Case<'a> = (&'a str, SpatialParams, Box<dyn Fn(f64) -> SpatialInput + 'a>, [f64; 2], [f64; 2]);
    let stand = standing(&SpatialParams::default());
    let cases: Vec<Case> = vec![
        ("standing, bench start", SpatialParams::default(), Box::new(move |_| stand), [0.05, -0.03], [0.0, 0.0]),
        ("standing, moving start", SpatialParams::default(), Box::new(move |_| stand), [-0.02, 0.04], [0.3, -0.2]),
        ("swaying", SpatialParams::default(), sway, [0.02, 0.01], [0.1, 0.1]),
        ("leaning on a wall", with_wall, Box::new(move |_| on_wall), [0.3, 0.0], [0.0, 0.0]),
        ("large lateral", SpatialParams::default(), Box::new(move |_| stand), [0.0, 0.2], [0.0, 0.5]),
    ];
    let (dt, n) = (3e-3, 267);
    let mut worst = 0.0f64;
    for (name, params, motion, phi, phid) in &cases {
        let model = SpatialModel::new(*params);
        let u0 = motion(0.0);
        let z = model.equilibrium_height(phi[0], phi[1], &u0).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        let mut fast = vec![z0];
        integrate_euler(&model, 0.0, z0, &|t: f64| motion(t), dt, n, |k, _, z| {
            if k > 0 {
                fast.push(*z)
            }
        });
        let mut reference = vec![z0];
        let mut zr = z0;
        for k in 0..n {
            zr = zr.add_scaled(&reference_rhs(params, &zr, &motion(k as f64 * dt)), dt);
            reference.push(zr);
        }
        assert_eq!(fast.len(), reference.len(), "{name}: the model's integration stopped early");
        let mut rel = 0.0f64;
        for c in 0..6 {
            let get = |s: &SpatialState| if c < 3 { s.q[c] } else { s.qd[c - 3] };
            let scale = reference.iter().map(|s| get(s).abs()).fold(0.0, f64::max).max(1e-300);
            let diff = fast.iter().zip(&reference).map(|(a, b)| (get(a) - get(b)).abs()).fold(0.0, f64::max);
            rel = rel.max(diff / scale);
        }
        let end = reference.last().unwrap();
        println!("{name}: max relative state difference {rel:.2e} (final φx {:.4}, φy {:.4})", end.q[0], end.q[1]);
        worst = worst.max(rel);
    }
    assert!(worst <= 1e-12, "{worst}");
}

/// `SpatialModel::derivative` (the Euler hot path: no by-products) against `eval`, bitwise, on
/// the states of a swaying and a wall-leaning integration; and a constant input read by
/// reference (`SpatialMotion for SpatialInput`) against the same input returned by a closure
/// (copied per step), bitwise over 267 Euler steps.
#[test]
fn derivative_equals_eval_and_a_constant_input_equals_its_closure() {
    let (with_wall, on_wall) = leaning_on_a_wall();
    let sway = swaying(&SpatialParams::default());
    let bits = |s: &SpatialState| [s.q.x, s.q.y, s.q.z, s.qd.x, s.qd.y, s.qd.z].map(f64::to_bits);
    let mut compared = 0;
    for (params, phi, phid) in [(SpatialParams::default(), [0.02, 0.01], [0.1, 0.1]), (with_wall, [0.3, 0.0], [0.0, 0.0])] {
        let model = SpatialModel::new(params);
        let motion = |t: f64| if params.wall.is_some() { on_wall } else { sway(t) };
        let u0 = motion(0.0);
        let z = model.equilibrium_height(phi[0], phi[1], &u0).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        integrate_euler(&model, 0.0, z0, &motion, 3e-3, 267, |_, t, z| {
            let u = motion(t);
            let e = model.eval(z, &u);
            let (d, singular) = model.derivative(z, &u);
            assert_eq!(bits(&d), bits(&e.derivative), "t = {t}");
            assert_eq!(singular, e.singular);
            compared += 1;
        });
    }
    assert_eq!(compared, 2 * 268);
    for params in [SpatialParams::default(), with_wall] {
        let model = SpatialModel::new(params);
        let u = if params.wall.is_some() { on_wall } else { standing(&params) };
        let z0 = start(&model, 0.05, -0.03, &u);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        integrate_euler(&model, 0.0, z0, &u, 3e-3, 267, |_, _, z| a.push(bits(z)));
        integrate_euler(&model, 0.0, z0, &move |_t: f64| u, 3e-3, 267, |_, _, z| b.push(bits(z)));
        assert_eq!(a.len(), 268);
        assert_eq!(a, b);
    }
}

/// The closed-form mass matrix and bias (4.66) from precomputed mass moments against
/// [`reference_rhs`] (point masses, full matrices, LU) at random states and random 3-D inputs:
/// inclinations up to ±0.6 rad (both branches of the fast `sin_cos`), rates up to ±3 rad/s,
/// every mass moving in `x`, `y` and `z` with independent velocities and accelerations, feet
/// in and out of contact, planned moments and inclinations non-zero. The accelerations agree
/// to 1e-12 relative to the largest reference acceleration of the state (rounding only).
#[test]
fn closed_form_matches_the_matrix_reference_at_random_states() {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let wall = WallContact {
        normal: Vector3::new(-1.0, 0.2, 0.0),
        neutral_point_m: Vector3::new(0.4, 0.0, 0.0),
        stiffness_n_per_m: 5000.0,
        damping_n_s_per_m: 500.0,
    };
    let (mut worst, mut contacts, mut n) = (0.0f64, 0, 0);
    for k in 0..4000 {
        let params = if k % 4 == 3 { SpatialParams { wall: Some(wall), ..Default::default() } } else { SpatialParams::default() };
        let model = SpatialModel::new(params);
        let mut kin = |x: f64, y: f64, z: f64| Kin3 {
            p: Vector3::new(x + 0.1 * rnd(), y + 0.05 * rnd(), z + 0.05 * rnd()),
            v: Vector3::new(rnd(), 0.5 * rnd(), 0.5 * rnd()),
            a: Vector3::new(5.0 * rnd(), 3.0 * rnd(), 4.0 * rnd()),
        };
        let mut u = standing(&params);
        u.body = kin(0.02, 0.0, 0.9);
        u.feet = [kin(0.1, -0.1, 0.02), kin(-0.1, 0.1, 0.02)];
        u.hand = (k % 4 == 3).then(|| kin(0.35, 0.0, 1.1));
        let mut r2 = || [rnd(), rnd()];
        let [t0, t1] = r2();
        u.t_id_nm = [30.0 * t0, 20.0 * t1];
        let [d0, d1] = r2();
        u.inclination_d_rad = [0.02 * d0, 0.02 * d1];
        let q = Vector3::new(0.6 * rnd(), 0.6 * rnd(), 0.0);
        let z_eq = model.equilibrium_height(q[0], q[1], &u).unwrap_or(0.0);
        let st = SpatialState {
            q: Vector3::new(q[0], q[1], z_eq + 0.002 * rnd() - 0.001),
            qd: Vector3::new(3.0 * rnd(), 3.0 * rnd(), 0.3 * rnd()),
        };
        let e = model.eval(&st, &u);
        assert!(!e.singular);
        contacts += e.contact_force_n.iter().filter(|f| **f > 0.0).count();
        let want = reference_rhs(&params, &st, &u);
        let scale = want.qd.amax();
        let rel = (e.derivative.qd - want.qd).amax() / scale;
        assert!(rel <= 1e-12, "state {k}: {:?} vs {:?} ({rel:.2e})", e.derivative.qd, want.qd);
        assert_eq!(e.derivative.q, st.qd);
        worst = worst.max(rel);
        n += 1;
    }
    println!("closed form vs matrix reference: {n} random states ({contacts} closed contacts), worst relative difference {worst:.2e}");
    assert!(contacts > 1000, "too few closed contacts: {contacts}");
}

/// `SpatialGrid` with precomputed rows (the index-based Euler path of `integrate_euler`)
/// against the same inputs returned by a closure at the grid times (the row computed from the
/// input at every step): bitwise equal states, standing, swaying and on a wall, starting on
/// the grid's first point and later, running past its end (held last input); started between
/// grid points, with another Euler step or with rows of other masses the general path is taken
/// (then trivially equal, checked too).
#[test]
fn grid_rows_equal_the_row_per_step() {
    let (with_wall, on_wall) = leaning_on_a_wall();
    let sway = swaying(&SpatialParams::default());
    let stand = standing(&SpatialParams::default());
    let bits = |s: &SpatialState| [s.q.x, s.q.y, s.q.z, s.qd.x, s.qd.y, s.qd.z].map(f64::to_bits);
    let (dt, n) = (3e-3, 267);
    let mut compared = 0;
    let mut grid = SpatialGrid::with_capacity(300);
    type Case<'a> = (SpatialParams, Box<dyn Fn(f64) -> SpatialInput + 'a>, [f64; 2], [f64; 2]);
    let cases: Vec<Case> = vec![
        (SpatialParams::default(), Box::new(move |_| stand), [0.05, -0.03], [0.0, 0.0]),
        (SpatialParams::default(), sway, [0.02, 0.01], [0.1, 0.1]),
        (with_wall, Box::new(move |_| on_wall), [0.3, 0.0], [0.0, 0.0]),
    ];
    for (params, motion, phi, phid) in &cases {
        let model = SpatialModel::new(*params);
        let t_grid = 0.25;
        grid.fill_with(&model, t_grid, dt, 200, motion);
        // The closure the general path reads: the grid's input at the nearest grid point, held
        // outside the grid (what `SpatialGrid::input_ref` returns at the grid times).
        let held = |t: f64| motion(t_grid + ((t - t_grid) / dt).round().clamp(0.0, 199.0) * dt);
        let u0 = motion(t_grid);
        let z = model.equilibrium_height(phi[0], phi[1], &u0).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        let starts = [
            (t_grid, dt, false, true),
            (t_grid + 17.0 * dt, dt, false, true),
            (t_grid + 1e-3, dt, false, false),
            (t_grid, 1e-3, false, false),
            (t_grid, dt, true, true),
        ];
        for (t0, step, other_masses, on_grid) in starts {
            let m2 = if other_masses { SpatialModel::new(SpatialParams { foot_mass_kg: 2.5, ..*params }) } else { model };
            let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
            integrate_euler(&m2, t0, z0, &grid, step, n, |_, _, z| a.push(bits(z)));
            integrate_euler(&m2, t0, z0, &|t: f64| grid.input_at(t), step, n, |_, _, z| b.push(bits(z)));
            assert_eq!(a.len(), n + 1);
            assert_eq!(a, b, "t0 {t0} step {step} other masses {other_masses}");
            // The AVX build of the loop (where the processor has it) against the baseline one.
            let mut d = Vec::new();
            integrate_euler_without_avx(&m2, t0, z0, &grid, step, n, |_, _, z| d.push(bits(z)));
            assert_eq!(a, d, "t0 {t0} step {step} other masses {other_masses}: with vs without AVX");
            if on_grid {
                integrate_euler(&m2, t0, z0, &held, step, n, |_, _, z| c.push(bits(z)));
                assert_eq!(a, c, "t0 {t0}: grid vs closure");
            }
            compared += a.len();
        }
    }
    // A constant input as a one-point grid equals the input read by reference.
    let model = SpatialModel::default();
    let u = standing(&model.params);
    let z0 = start(&model, 0.05, -0.03, &u);
    let (mut a, mut b) = (Vec::new(), Vec::new());
    integrate_euler(&model, 0.0, z0, &SpatialGrid::constant(&model, &u), dt, n, |_, _, z| a.push(bits(z)));
    integrate_euler(&model, 0.0, z0, &u, dt, n, |_, _, z| b.push(bits(z)));
    assert_eq!(a, b);
    println!("grid rows vs row per step: {compared} states bitwise equal");
}

/// `SpatialGrid::fill_from` on a planned walking motion: its inputs are
/// `SpatialInput::from_sample` of `local_sample_at` at the grid times (equal), and
/// between grid points `input_at` interpolates (exact on the grid points).
#[test]
fn grid_from_a_planned_motion() {
    let m = prediction_support::walking_in_place();
    let model = SpatialModel::default();
    let mut grid = SpatialGrid::with_capacity(300);
    let (t0, dt) = (m.t0_s + 0.01, 3e-3);
    grid.fill_from(&model, &m, t0, 0.8, dt);
    assert!(!grid.beyond_motion);
    assert_eq!(grid.inputs().len(), 268);
    for (i, u) in grid.inputs().iter().enumerate() {
        let want = SpatialInput::from_sample(&m.local_sample_at(t0 + i as f64 * dt).0, &model.params);
        assert_eq!(*u, want, "grid point {i}");
    }
    let mid = grid.input_at(t0 + 10.5 * dt);
    let (a, b) = (&grid.inputs()[10], &grid.inputs()[11]);
    assert!(mid.body.p.z > a.body.p.z.min(b.body.p.z) - 1e-9 && mid.body.p.z < a.body.p.z.max(b.body.p.z) + 1e-9);
    assert_eq!(grid.input_at(t0 + 10.0 * dt), *a);
}

/// The walking-in-place planned motion on the 3 ms grid (the `spatial3w` case of
/// `benches/prediction.rs`) and per step by a closure: `integrate_euler` (AVX where present)
/// and `integrate_euler_without_avx` give bitwise the same states; and `SpatialState::
/// is_finite` is false exactly when an entry is ±∞ or NaN.
#[test]
fn walking_with_and_without_avx_are_bitwise_equal() {
    let m = prediction_support::walking_in_place();
    let model = SpatialModel::default();
    let bits = |s: &SpatialState| [s.q.x, s.q.y, s.q.z, s.qd.x, s.qd.y, s.qd.z].map(f64::to_bits);
    let mut walk = SpatialGrid::with_capacity(300);
    walk.fill_from(&model, &m, m.t0_s, 0.8, 3e-3);
    let mut compared = 0;
    for (phi, phid) in [([0.03, 0.02], [0.1, -0.1]), ([0.0, 0.0], [0.0, 0.0]), ([0.2, -0.1], [1.0, 0.5])] {
        let z = model.equilibrium_height(phi[0], phi[1], &walk.inputs()[0]).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        let (mut a, mut b, mut c, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        integrate_euler(&model, m.t0_s, z0, &walk, 3e-3, 267, |_, _, z| a.push(bits(z)));
        integrate_euler_without_avx(&model, m.t0_s, z0, &walk, 3e-3, 267, |_, _, z| b.push(bits(z)));
        let per_step = |t: f64| walk.input_at(t);
        integrate_euler(&model, m.t0_s, z0, &per_step, 3e-3, 267, |_, _, z| c.push(bits(z)));
        integrate_euler_without_avx(&model, m.t0_s, z0, &per_step, 3e-3, 267, |_, _, z| d.push(bits(z)));
        assert_eq!(a.len(), 268);
        assert_eq!(a, b, "phi {phi:?}: grid, with vs without AVX");
        assert_eq!(a, c, "phi {phi:?}: grid vs per step");
        assert_eq!(c, d, "phi {phi:?}: per step, with vs without AVX");
        compared += a.len();
    }
    let z = SpatialState { q: Vector3::new(0.1, -0.2, 0.3), qd: Vector3::new(-1.0, 2.0, -3.0) };
    assert!(z.is_finite());
    for i in 0..6 {
        for v in [f64::INFINITY, f64::NEG_INFINITY, f64::NAN] {
            let mut w = z;
            if i < 3 {
                w.q[i] = v
            } else {
                w.qd[i - 3] = v
            }
            assert!(!w.is_finite(), "entry {i} = {v}");
        }
    }
    println!("walking in place: {compared} states bitwise equal with and without AVX");
}

/// The lane-wise kernel (`integrate_euler` with the SIMD lanes, on the grid's rows and per
/// step from the input; `integrate_euler_without_avx`; `integrate_euler_portable` with the
/// scalar lanes) against the previous scalar implementation (`integrate_euler_reference`, the
/// input looked up by time and `derivative_reference`): bitwise equal states along 267 Euler
/// steps of 3 ms for the benchmark's cases and more, and bitwise equal derivatives at random
/// states (the same random inputs as `closed_form_matches_the_matrix_reference_at_random_states`,
/// contacts open and closed, both branches of the fast `sin_cos`, wall contact).
#[test]
fn lane_kernel_equals_the_previous_implementation() {
    let bits = |s: &SpatialState| [s.q.x, s.q.y, s.q.z, s.qd.x, s.qd.y, s.qd.z].map(f64::to_bits);
    let (with_wall, on_wall) = leaning_on_a_wall();
    let sway = swaying(&SpatialParams::default());
    let stand = standing(&SpatialParams::default());
    let walk_motion = prediction_support::walking_in_place();
    let mut walk = SpatialGrid::with_capacity(300);
    walk.fill_from(&SpatialModel::default(), &walk_motion, walk_motion.t0_s, 0.8, 3e-3);
    let walk_t0 = walk_motion.t0_s;
    type Case<'a> = (&'a str, SpatialParams, Box<dyn Fn(f64) -> SpatialInput + 'a>, [f64; 2], [f64; 2]);
    let cases: Vec<Case> = vec![
        ("standing", SpatialParams::default(), Box::new(move |_| stand), [0.05, -0.03], [0.0, 0.0]),
        ("standing, moving", SpatialParams::default(), Box::new(move |_| stand), [-0.02, 0.04], [0.3, -0.2]),
        ("swaying", SpatialParams::default(), sway, [0.02, 0.01], [0.1, 0.1]),
        ("leaning on a wall", with_wall, Box::new(move |_| on_wall), [0.3, 0.0], [0.0, 0.0]),
        ("large lateral", SpatialParams::default(), Box::new(move |_| stand), [0.0, 0.2], [0.0, 0.5]),
        ("falling", SpatialParams::default(), Box::new(move |_| stand), [0.3, -0.1], [0.5, 0.0]),
    ];
    let (dt, n) = (3e-3, 267);
    let mut compared = 0;
    for (name, params, motion, phi, phid) in &cases {
        let model = SpatialModel::new(*params);
        let z = model.equilibrium_height(phi[0], phi[1], &motion(0.0)).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        let m = |t: f64| motion(t);
        let (mut a, mut b, mut c, mut d) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        integrate_euler_reference(&model, 0.0, z0, &m, dt, n, |_, _, z| a.push(bits(z)));
        integrate_euler(&model, 0.0, z0, &m, dt, n, |_, _, z| b.push(bits(z)));
        integrate_euler_without_avx(&model, 0.0, z0, &m, dt, n, |_, _, z| c.push(bits(z)));
        integrate_euler_portable(&model, 0.0, z0, &m, dt, n, |_, _, z| d.push(bits(z)));
        assert!(a.len() > 10, "{name}");
        assert_eq!(a, b, "{name}: lanes vs reference");
        assert_eq!(a, c, "{name}: SSE2 lanes vs reference");
        assert_eq!(a, d, "{name}: portable lanes vs reference");
        // On a grid of the same inputs (rows precomputed, the index-based loop).
        let mut grid = SpatialGrid::with_capacity(300);
        grid.fill_with(&model, 0.0, dt, n + 1, &m);
        let (mut e, mut f, mut g) = (Vec::new(), Vec::new(), Vec::new());
        integrate_euler(&model, 0.0, z0, &grid, dt, n, |_, _, z| e.push(bits(z)));
        integrate_euler_without_avx(&model, 0.0, z0, &grid, dt, n, |_, _, z| f.push(bits(z)));
        integrate_euler_portable(&model, 0.0, z0, &grid, dt, n, |_, _, z| g.push(bits(z)));
        assert_eq!(a, e, "{name}: grid vs reference");
        assert_eq!(a, f, "{name}: grid, SSE2 lanes vs reference");
        assert_eq!(a, g, "{name}: grid, portable lanes vs reference");
        compared += a.len();
    }
    // Walking in place on the 3 ms grid (the benchmark's `spatial3w`) from several states.
    let model = SpatialModel::default();
    for (phi, phid) in [([0.03, 0.02], [0.1, -0.1]), ([0.0, 0.0], [0.0, 0.0]), ([0.2, -0.1], [1.0, 0.5])] {
        let z = model.equilibrium_height(phi[0], phi[1], &walk.inputs()[0]).expect("a foot touches");
        let z0 = SpatialState { q: Vector3::new(phi[0], phi[1], z), qd: Vector3::new(phid[0], phid[1], 0.0) };
        let (mut a, mut b, mut c) = (Vec::new(), Vec::new(), Vec::new());
        integrate_euler_reference(&model, walk_t0, z0, &walk, 3e-3, 267, |_, _, z| a.push(bits(z)));
        integrate_euler(&model, walk_t0, z0, &walk, 3e-3, 267, |_, _, z| b.push(bits(z)));
        integrate_euler_portable(&model, walk_t0, z0, &walk, 3e-3, 267, |_, _, z| c.push(bits(z)));
        assert_eq!(a.len(), 268);
        assert_eq!(a, b, "walking {phi:?}: lanes vs reference");
        assert_eq!(a, c, "walking {phi:?}: portable lanes vs reference");
        compared += a.len();
    }
    // Random states and inputs.
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let wall = WallContact {
        normal: Vector3::new(-1.0, 0.2, 0.0),
        neutral_point_m: Vector3::new(0.4, 0.0, 0.0),
        stiffness_n_per_m: 5000.0,
        damping_n_s_per_m: 500.0,
    };
    let mut contacts = 0;
    for k in 0..4000 {
        let params = if k % 4 == 3 { SpatialParams { wall: Some(wall), ..Default::default() } } else { SpatialParams::default() };
        let model = SpatialModel::new(params);
        let mut kin = |x: f64, y: f64, z: f64| Kin3 {
            p: Vector3::new(x + 0.1 * rnd(), y + 0.05 * rnd(), z + 0.05 * rnd()),
            v: Vector3::new(rnd(), 0.5 * rnd(), 0.5 * rnd()),
            a: Vector3::new(5.0 * rnd(), 3.0 * rnd(), 4.0 * rnd()),
        };
        let mut u = standing(&params);
        u.body = kin(0.02, 0.0, 0.9);
        u.feet = [kin(0.1, -0.1, 0.02), kin(-0.1, 0.1, 0.02)];
        u.hand = (k % 4 == 3).then(|| kin(0.35, 0.0, 1.1));
        u.t_id_nm = [30.0 * rnd(), 20.0 * rnd()];
        u.inclination_d_rad = [0.02 * rnd(), 0.02 * rnd()];
        let q = Vector3::new(0.6 * rnd(), 0.6 * rnd(), 0.0);
        let z_eq = model.equilibrium_height(q[0], q[1], &u).unwrap_or(0.0);
        let st = SpatialState {
            q: Vector3::new(q[0], q[1], z_eq + 0.002 * rnd() - 0.001),
            qd: Vector3::new(3.0 * rnd(), 3.0 * rnd(), 0.3 * rnd()),
        };
        let (want, ws) = model.derivative_reference(&st, &u);
        let (got, gs) = model.derivative(&st, &u);
        let e = model.eval(&st, &u);
        contacts += e.contact_force_n.iter().filter(|f| **f > 0.0).count();
        assert_eq!(bits(&got), bits(&want), "state {k}: {got:?} vs {want:?}");
        assert_eq!(gs, ws);
        compared += 1;
    }
    assert!(contacts > 1000, "too few closed contacts: {contacts}");
    println!(
        "lane-wise kernel vs previous implementation: {compared} states / derivatives bitwise equal ({contacts} closed contacts at the random states)"
    );
}
