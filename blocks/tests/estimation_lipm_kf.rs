//! `LipmKalman` (thesis (5.28)–(5.34)): the exact discretisation against a series matrix
//! exponential, force and velocity estimation on a synthetic LIPM, the divergence guard
//! (NaN, spikes: fault, fallback, re-initialisation, recovery), and the block on the
//! simulated robot's sensors (standing; no allocation per step; NaN recovery).

use gaitflow_blocks::estimation::lipm_kf::{LipmAxisKf, LipmKalmanFilter, LipmKalmanParams};
use gaitflow_blocks::estimation::{LipmKalman, OdometrySample};
use gaitflow_blocks::local::ik::{IkParams, InverseKinematics};
use gaitflow_blocks::local::{FootWrenches, JointVector};
use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::robot::SimulatedRobot;
use gaitflow_framework::testing::{Harness, HarnessOptions};
use nalgebra::{Matrix2, Matrix4, Vector2, Vector3};
mod common;

#[global_allocator]
static A: common::Counting = common::Counting;

const URDF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../graphs/robots/lola.urdf");

#[test]
fn zoh_transition_equals_the_matrix_exponential() {
    let (dt, omega, m) = (1e-3, (9.81f64 / 0.9).sqrt(), 60.0);
    let (f, g) = LipmAxisKf::transition(dt, omega, m);
    // exp([[A_l, B_l]; [0, 0]] Δt) by its Taylor series (A_l, B_l of (5.29), u = x_zmp).
    let mut a: Matrix4<f64> = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(1, 0)] = omega * omega;
    a[(1, 2)] = 1.0 / m;
    a[(1, 3)] = -omega * omega;
    let (mut e, mut t): (Matrix4<f64>, Matrix4<f64>) = (Matrix4::identity(), Matrix4::identity());
    for k in 1..20 {
        t = t * a * dt / k as f64;
        e += t;
    }
    let mut worst: f64 = 0.0;
    for i in 0..3 {
        for j in 0..3 {
            worst = worst.max((e[(i, j)] - f[(i, j)]).abs());
        }
        worst = worst.max((e[(i, 3)] - g[i]).abs());
    }
    println!("ZOH transition vs series exp: max |Δ| = {worst:.3e}");
    assert!(worst < 1e-13, "{worst:e}");
}

/// A deterministic normal-ish generator (sum of 12 uniforms − 6).
struct Noise(u64);
impl Noise {
    fn next(&mut self) -> f64 {
        (0..12)
            .map(|_| {
                self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                (self.0 >> 11) as f64 / (1u64 << 53) as f64
            })
            .sum::<f64>()
            - 6.0
    }
}

#[test]
fn estimates_the_external_force_and_smooths_the_velocity_on_a_synthetic_lipm() {
    // Truth: a LIPM (h = 0.9 m, 60 kg) whose ZMP is a PD on the CoG, pushed by 30 N from 1 s.
    let (dt, h, m) = (1e-3, 0.9, 60.0);
    let omega = (9.81f64 / h).sqrt();
    let (f, g) = LipmAxisKf::transition(dt, omega, m);
    let p = LipmKalmanParams::default();
    let q = nalgebra::Matrix3::from_diagonal(&Vector3::from(p.q_f));
    let r = Matrix2::from_diagonal(&Vector2::from(p.r_f));
    let (sx, sv) = (0.002, 0.02); // measurement noise std (m, m/s)
    let mut n = Noise(7);
    let mut z = Vector3::new(0.0, 0.0, 0.0);
    let mut kf = LipmAxisKf::init(&Vector2::zeros(), &p.r_f, p.initial_force_variance_n2);
    let (mut e_meas, mut e_kf, mut cnt) = (0.0, 0.0, 0);
    for k in 0..4000 {
        z.z = if k >= 1000 { 30.0 } else { 0.0 };
        let zmp = 2.0 * z.x + 0.5 * z.y;
        z = f * z + g * zmp;
        let y = Vector2::new(z.x + sx * n.next(), z.y + sv * n.next());
        kf.predict(&f, &g, zmp, &q);
        let nis = kf.correct(&y, &r).unwrap();
        assert!(nis.is_finite());
        if k >= 2000 {
            e_meas += (y.y - z.y).powi(2);
            e_kf += (kf.z.y - z.y).powi(2);
            cnt += 1;
        }
    }
    let (e_meas, e_kf) = ((e_meas / cnt as f64).sqrt(), (e_kf / cnt as f64).sqrt());
    println!(
        "synthetic LIPM: f̂ = {:.2} N (true 30 N); velocity RMSE measured {e_meas:.4} m/s, filtered {e_kf:.4} m/s; tr P = {:.3}",
        kf.z.z,
        kf.p.trace()
    );
    assert!((kf.z.z - 30.0).abs() < 5.0, "{}", kf.z.z);
    assert!(e_kf < 0.5 * e_meas, "{e_kf} vs {e_meas}");
}

fn sample(x: f64, v: f64) -> OdometrySample {
    OdometrySample {
        soles_m: [Vector3::new(0.0, -0.1, 0.0), Vector3::new(0.0, 0.1, 0.0)],
        cog_m: Vector3::new(x, x, 0.9),
        cog_velocity_m_per_s: Vector3::new(v, v, 0.0),
        cog_t_m: Vector3::new(0.0, 0.1, 0.9),
        cog_t_velocity_m_per_s: Vector3::zeros(),
        cog_upright_m: Vector3::new(0.0, 0.0, 0.9),
        dcog_dphi_m: Vector2::new(-0.9, -0.9),
        stance: 0,
    }
}

#[test]
fn divergence_guard_falls_back_reinitialises_and_recovers() {
    let p = LipmKalmanParams { settle_steps: 20, ..LipmKalmanParams::default() };
    let mut kf = LipmKalmanFilter::new(p, 1e-3, 60.0).unwrap();
    let zmp = Some(Vector2::zeros());
    let still = |kf: &mut LipmKalmanFilter, n: usize| {
        let mut last = None;
        for _ in 0..n {
            last = Some(kf.step(&Vector2::zeros(), &Vector2::zeros(), Some(&sample(0.0, 0.0)), zmp, true));
        }
        last.unwrap()
    };
    let e = still(&mut kf, 10);
    assert!(!e.active && !e.fault, "settling after the initialisation");
    let e = still(&mut kf, 100);
    assert!(e.active && !e.fault, "{e:?}");
    // NaN inclination rate: fault, fallback output, finite.
    let e = kf.step(&Vector2::zeros(), &Vector2::new(f64::NAN, 0.0), Some(&sample(0.0, 0.0)), zmp, true);
    assert!(e.fault && !e.active);
    assert!(e.inclination_rate_rad_per_s.iter().chain(e.inclination_rad.iter()).all(|v| v.is_finite()));
    // Odometry not finite (None) or a non-finite FTS: fault.
    assert!(kf.step(&Vector2::zeros(), &Vector2::zeros(), None, zmp, true).fault);
    assert!(kf.step(&Vector2::zeros(), &Vector2::zeros(), Some(&sample(0.0, 0.0)), zmp, false).fault);
    // Sane again: re-initialised, settles, active again.
    let e = still(&mut kf, 5);
    assert!(!e.fault && !e.active);
    let e = still(&mut kf, 30);
    assert!(e.active && !e.fault, "recovered: {e:?}");
    // A 2 m spike of the CoG measurement: innovation far outside S → fault, re-initialise.
    let e = kf.step(&Vector2::zeros(), &Vector2::zeros(), Some(&sample(2.0, 0.0)), zmp, true);
    assert!(e.fault && !e.active, "{e:?}");
    let e = still(&mut kf, 1);
    assert!(!e.fault && !e.active, "re-initialised at the sane sample");
    let e = still(&mut kf, 30);
    assert!(e.active && !e.fault && e.inclination_rate_rad_per_s.norm() < 1e-9, "{e:?}");
    // trace(P) bound.
    let p = LipmKalmanParams { max_trace: 1.0, ..LipmKalmanParams::default() };
    let mut kf = LipmKalmanFilter::new(p, 1e-3, 60.0).unwrap();
    still(&mut kf, 1);
    assert!(still(&mut kf, 1).fault, "tr P > max_trace (force variance 100 N²) must fault");
    // Unloaded feet (no ZMP): fallback, not a fault.
    let e = kf.step(&Vector2::zeros(), &Vector2::new(0.5, 0.5), Some(&sample(0.0, 0.0)), None, true);
    assert!(!e.fault && !e.active && e.inclination_rate_rad_per_s.iter().all(|v| v.is_finite()), "{e:?}");
    assert!(LipmKalmanFilter::new(LipmKalmanParams { r_f: [0.0, 1.0], ..LipmKalmanParams::default() }, 1e-3, 60.0).is_err());
}

fn standing_theta() -> JointVector {
    let m = Model::from_urdf_file(URDF).unwrap_or_else(|e| panic!("{e}"));
    let ik = InverseKinematics::new(m, &IkParams::default()).unwrap_or_else(|e| panic!("{e}"));
    let q = &ik.configuration().joints;
    JointVector::from_fn(|i, _| q[i] * ik.gear_ratios()[i])
}

#[test]
fn block_on_the_standing_robot_is_active_finite_allocation_free_and_recovers_from_nan() {
    let opts = || HarnessOptions { base_rate_hz: 1000, period_ticks: Some(1), dir: ".".into(), seed: 3 };
    let mut robot = Harness::with::<SimulatedRobot>(&format!("(urdf: {URDF:?}, release_s: 0.05)"), opts()).unwrap();
    let mut est = Harness::with::<LipmKalman>(&format!("(urdf: {URDF:?})"), opts()).unwrap();
    let th = robot.input::<JointVector>("theta_d");
    let (feet, incl, rate, theta, theta_dot, t_rate) = (
        robot.output::<FootWrenches>("feet"),
        robot.output::<Vector2<f64>>("inclination_rad"),
        robot.output::<Vector2<f64>>("inclination_rate_rad_per_s"),
        robot.output::<JointVector>("theta"),
        robot.output::<JointVector>("theta_dot"),
        robot.output::<Vector2<f64>>("true_inclination_rate_rad_per_s"),
    );
    let i_feet = est.input::<FootWrenches>("feet");
    let (i_incl, i_rate) = (est.input::<Vector2<f64>>("inclination_rad"), est.input::<Vector2<f64>>("inclination_rate_rad_per_s"));
    let (i_th, i_thd) = (est.input::<JointVector>("theta"), est.input::<JointVector>("theta_dot"));
    let (o_rate, o_incl) =
        (est.output::<Vector2<f64>>("estimated_inclination_rate_rad_per_s"), est.output::<Vector2<f64>>("estimated_inclination_rad"));
    let (o_fault, o_active, o_zmp) = (est.output::<bool>("fault"), est.output::<bool>("active"), est.output::<Vector2<f64>>("zmp_m"));
    robot.set(&th, standing_theta());
    let step = |robot: &mut Harness, est: &mut Harness, nan: bool| {
        robot.step();
        est.set(&i_feet, robot.get(&feet));
        est.set(&i_incl, robot.get(&incl));
        est.set(&i_rate, if nan { Vector2::new(f64::NAN, 0.0) } else { robot.get(&rate) });
        est.set(&i_th, robot.get(&theta));
        est.set(&i_thd, robot.get(&theta_dot));
        est.step();
        let (r, i) = (est.get(&o_rate), est.get(&o_incl));
        assert!(r.iter().chain(i.iter()).all(|v| v.is_finite()), "{r} {i}");
    };
    // Release at 50 ms: the joints jump to the commanded pose, so the encoder rates (a
    // difference of the angles) spike for one tick and the guard rejects that CoG velocity
    // (a fault, then a re-initialisation). From then on no fault.
    let mut faults = 0;
    for k in 0..1500 {
        step(&mut robot, &mut est, false);
        faults += est.get(&o_fault) as usize;
        assert!(k < 100 || !est.get(&o_fault), "tick {k}: zmp {:?}", est.get(&o_zmp));
    }
    assert!(est.get(&o_active), "active while standing");
    println!("faults in the first 1.5 s (set-down at 0.05 s): {faults}");
    let before = common::allocations();
    let mut worst: f64 = 0.0;
    for _ in 0..500 {
        step(&mut robot, &mut est, false);
        worst = worst.max((est.get(&o_rate) - robot.get(&t_rate)).norm());
    }
    // Only the estimator is measured: the robot allocates nothing either (sim_block.rs).
    assert_eq!(common::allocations(), before, "allocations in LipmKalman::step");
    println!("standing: ZMP {:?}, max |φ̂̇ − φ̇_true| over 1.5..2 s = {worst:.4} rad/s", est.get(&o_zmp));
    assert!(worst < 0.05, "{worst}");
    for _ in 0..5 {
        step(&mut robot, &mut est, true);
        assert!(est.get(&o_fault) && !est.get(&o_active));
    }
    for _ in 0..100 {
        step(&mut robot, &mut est, false);
    }
    assert!(est.get(&o_active) && !est.get(&o_fault), "recovered after the NaNs");
}
