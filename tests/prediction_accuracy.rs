//! Prediction accuracy against the simulated robot (thesis section 4.3.6, Figures 4.3, 4.12,
//! 4.13): the closed-loop stack walks in place and is pushed from behind at 1.2 m height with a
//! half-sine of 0.2244 s and three peak forces in the thesis's range of 130–160 N. At the end of
//! the push, the full (4.19) and reduced (4.24) models, the LIPM (4.5) and the PD-controlled
//! saturated LIPM (4.35) are initialised from the simulator's true sagittal inclination and
//! rate (the thesis uses the MBS state; Algorithm 1 for `z(t0)`), driven by the planned motion
//! the pattern generator published for that step, integrated with `euler-f` (as for Fig. 4.12)
//! over 0.8 s, and compared with the simulated inclination: RMSE (4.32) of `φ`.
//!
//! Thesis claims checked: "the prediction model performs better than the LIPM for all three
//! cases" (Fig. 4.12) — asserted for the full and the reduced model, in every case — and "the
//! full model performs slightly better than the reduced one" (Fig. 4.15) — asserted. The table
//! is printed (`--nocapture`).
//!
//! Not reproduced: Fig. 4.13's claim that the nonlinear models also beat the PD-controlled
//! LIPM (4.35) with the same gains and limits. Measured on our simulator (RMSE of φ over
//! 0.8 s, rad; full / reduced / LIPM / PD-LIPM): 130 N 0.030 / 0.034 / 0.288 / 0.026,
//! 145 N 0.052 / 0.054 / 0.334 / 0.037, 160 N 0.073 / 0.074 / 0.362 / 0.052. The simulated
//! robot returns to upright about twice as fast as the nonlinear models predict (after the
//! 130 N push its φ crosses zero 0.45 s after the push; the full model's only after 0.8 s):
//! we have not isolated the cause. The likely one: the models assume the planned body and feet
//! motion is tracked perfectly (4.3.1), while the stack's inertial stabilisation also shifts
//! the body (its horizontal force and CoG feedback, `local::stabilization`), which no model
//! here represents; the PD-LIPM's faster decay would then match by its structure, not by
//! modelling it. A longer model foot (0.30 m instead of the robot's
//! 0.24 m sole) would let the nonlinear models win, but that would be a fit, not a model.
//! The measurement is printed, not asserted.
//!
//! Second test, Fig. 4.23: the two planar reduced models against the spatial model (4.67)
//! after a diagonal push (see the test's doc).

use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, IntegratorSetup, Lipm, LipmVariant, ModelParams, Plane, PredictionInput, ReducedModel, Trajectory, init_full,
    init_reduced, predict,
};
use gaitflow_blocks::signals::PlannedMotion;
use gaitflow_framework::golden::Recording;
use gaitflow_framework::{RunOptions, build, load_file};
use std::path::Path;

const PUSH_START_S: f64 = 5.8;
const PUSH_DURATION_S: f64 = 0.2244;
const HORIZON_S: f64 = 0.8;

/// The simulated run: the planned motions and the true sagittal inclination (model
/// convention `φ = −φx`, see `prediction::input`) and rate at 1 kHz.
struct SimRun {
    motions: Vec<(f64, PlannedMotion)>,
    phi: Vec<f64>,
    phid: Vec<f64>,
    t_first: f64,
}

impl SimRun {
    fn at(&self, series: &[f64], t: f64) -> f64 {
        let k = ((t - self.t_first) * 1000.0).round().max(0.0) as usize;
        series[k.min(series.len() - 1)]
    }
}

/// The simulated run of a push with `peak_force_n` from `direction_rad` (0: from behind, π/2:
/// from the right): the planned motions and the true inclinations `[φx, φy]` (stabilisation
/// convention (3.9)–(3.10)) and rates at 1 kHz.
struct SimRun2 {
    motions: Vec<(f64, PlannedMotion)>,
    incl: Vec<[f64; 2]>,
    rate: Vec<[f64; 2]>,
    t_first: f64,
}

impl SimRun2 {
    fn index(&self, t: f64) -> usize {
        let k = ((t - self.t_first) * 1000.0).round().max(0.0) as usize;
        k.min(self.incl.len() - 1)
    }

    fn motion_at(&self, t: f64) -> &PlannedMotion {
        &self.motions.iter().rev().find(|(tm, _)| *tm <= t).expect("a motion before t").1
    }
}

fn simulate_push(peak_force_n: f64, direction_rad: f64) -> SimRun2 {
    let graph = Path::new(env!("CARGO_MANIFEST_DIR")).join("graphs").join("push_in_place.ron");
    let sets = [
        format!("duration_s={}", PUSH_START_S + PUSH_DURATION_S + HORIZON_S + 0.5),
        format!(
            "blocks.robot.params.pushes=[(start_s: {PUSH_START_S}, duration_s: {PUSH_DURATION_S}, peak_force_n: {peak_force_n}, direction_rad: {direction_rad}, height_m: 1.2, profile: HalfSine)]"
        ),
        "record=Only([\"pattern.motion\", \"robot.true_inclination_rad\", \"robot.true_inclination_rate_rad_per_s\"])".into(),
    ];
    let spec = load_file(&graph, &sets).unwrap_or_else(|e| panic!("{e}"));
    let mut p = build(spec, &gaitflow::registry()).unwrap_or_else(|e| panic!("{e}"));
    let ticks = p.default_ticks(10.0);
    let (_, bytes) = p.run_to_mcap(ticks, None, &RunOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let rec = Recording::from_mcap(&bytes).unwrap();
    let motions = rec
        .series("/pattern/motion")
        .expect("pattern.motion recorded")
        .iter()
        .map(|(t, v)| (*t, serde_json::from_value::<PlannedMotion>((*v).clone()).expect("PlannedMotion decodes")))
        .collect();
    let pairs = |topic: &str| -> (f64, Vec<[f64; 2]>) {
        let s = rec.series(topic).unwrap_or_else(|| panic!("{topic} recorded"));
        let t0 = s.first().map(|(t, _)| *t).unwrap_or(0.0);
        (t0, s.iter().map(|(_, v)| [v[0].as_f64().unwrap(), v[1].as_f64().unwrap()]).collect())
    };
    let (t_first, incl) = pairs("/robot/true_inclination_rad");
    let (_, rate) = pairs("/robot/true_inclination_rate_rad_per_s");
    SimRun2 { motions, incl, rate, t_first }
}

fn simulate(peak_force_n: f64) -> SimRun {
    let r = simulate_push(peak_force_n, 0.0);
    let sagittal = |v: &[[f64; 2]]| v.iter().map(|a| Plane::Sagittal.model_angle(*a)).collect();
    SimRun { phi: sagittal(&r.incl), phid: sagittal(&r.rate), motions: r.motions, t_first: r.t_first }
}

/// RMSE of `φ` (state index `i_phi`, or `phi_of` for the LIPM) against the simulation over
/// the trajectory's grid.
fn rmse<const N: usize>(run: &SimRun, tr: &Trajectory<N>, phi_of: impl Fn(f64, &nalgebra::SVector<f64, N>) -> f64) -> f64 {
    let n = tr.states.len();
    assert!(n > 1, "empty prediction");
    let sum: f64 = tr.states.iter().enumerate().map(|(k, x)| (phi_of(tr.time(k), x) - run.at(&run.phi, tr.time(k))).powi(2)).sum();
    let rmse = (sum / n as f64).sqrt();
    // A prediction that stopped early (numerical failure) must not look accurate.
    assert!((tr.time(n - 1) - tr.t0_s - HORIZON_S).abs() < 2.0 * tr.dt_s, "prediction ended at {} s", tr.time(n - 1) - tr.t0_s);
    rmse
}

#[test]
fn nonlinear_models_predict_the_pushed_robot_better_than_the_lipms() {
    // The models must use the stabilisation the stack runs: `InertialStabilization`'s
    // sagittal defaults, the moment about y per φx error of (3.1), K_p,y = 2000 N·m/rad,
    // K_d,y = 300 N·m·s/rad (local::stabilization), which `ModelParams::for_plane` takes.
    let stab = gaitflow_blocks::local::StabilizationGains::default();
    let p = ModelParams::for_plane(Plane::Sagittal).with_stabilization(Plane::Sagittal, &stab);
    let full = FullModel::new(p.clone()).unwrap();
    let reduced = ReducedModel::new(p.clone()).unwrap();
    let lipm = Lipm::new(p.clone(), LipmVariant::Plain).unwrap();
    let pd_lipm = Lipm::new(p.clone(), LipmVariant::PdSaturated).unwrap();
    let integ = IntegratorSetup::EulerFine.integrator();
    // Compare whole trajectories: no early stop at a predicted fall.
    let fall = FallCriteria { max_abs_inclination_rad: 10.0, max_flight_s: 10.0, stop_on_fall: false };
    let dt = 1e-3;
    let mut table = Vec::new();
    for peak in [130.0, 145.0, 160.0] {
        let run = simulate(peak);
        let t0 = ((PUSH_START_S + PUSH_DURATION_S) * 1000.0).ceil() / 1000.0;
        let motion = &run.motions.iter().rev().find(|(t, _)| *t <= t0).expect("a motion before t0").1;
        let mut input = PredictionInput::with_capacity(1000);
        input.fill_from(motion, Plane::Sagittal, t0, HORIZON_S, dt, p.sole());
        assert!(!input.beyond_motion, "the planned motion must cover the horizon");
        let (phi0, phid0) = (run.at(&run.phi, t0), run.at(&run.phid, t0));
        let s0 = input.samples[0];

        let mut t6 = Trajectory::<6>::new(dt, 1000);
        let (x0, ir_full) = init_full(&full, &s0, phi0, phid0);
        predict(&full.system(&input), x0, t0, HORIZON_S, &integ, &fall, &mut t6);
        let e_full = rmse(&run, &t6, |_, x| x[1]);

        let mut t4 = Trajectory::<4>::new(dt, 1000);
        let (x0, ir_red) = init_reduced(&reduced, &s0, phi0, phid0);
        predict(&reduced.system(&input), x0, t0, HORIZON_S, &integ, &fall, &mut t4);
        let e_red = rmse(&run, &t4, |_, x| x[1]);

        let lipm_rmse = |m: &Lipm| {
            let mut t2 = Trajectory::<2>::new(dt, 1000);
            predict(&m.system(&input), m.initial_state(&s0, phi0, phid0), t0, HORIZON_S, &integ, &fall, &mut t2);
            rmse(&run, &t2, |t, x| m.inclination(&input.at(t), x))
        };
        let (e_lipm, e_pd) = (lipm_rmse(&lipm), lipm_rmse(&pd_lipm));
        let phi_end = run.at(&run.phi, t0 + HORIZON_S);
        table.push((peak, phi0, phid0, phi_end, e_full, e_red, e_lipm, e_pd, ir_full.iterations, ir_red.iterations));
    }
    println!("prediction accuracy vs the simulated robot, pushed from behind (half-sine {PUSH_DURATION_S} s at 1.2 m), euler-f, 0.8 s:");
    println!(
        "  peak N   phi(t0) rad  phid(t0) rad/s  phi(t0+0.8) rad | RMSE of phi, rad: full    reduced  LIPM     PD-LIPM | Alg.1 iters full/red"
    );
    for (peak, phi0, phid0, phi_end, f, r, l, pd, i_f, i_r) in &table {
        println!(
            "  {peak:6.0}   {phi0:+.4}       {phid0:+.4}         {phi_end:+.4}          |                   {f:.5}  {r:.5}  {l:.5}  {pd:.5}  | {i_f}/{i_r}"
        );
    }
    for (peak, _, _, _, f, r, l, pd, _, _) in &table {
        for (name, e) in [("full", f), ("reduced", r)] {
            // Fig. 4.12: better than the LIPM in every case (measured: 5-9x better).
            assert!(2.0 * e < *l, "{peak} N: the {name} model (RMSE {e:.5} rad) must clearly beat the LIPM ({l:.5})");
            // Fig. 4.13 claims the nonlinear models also beat the PD-LIPM; that does NOT
            // reproduce on our simulated robot (see the module doc): printed, not asserted.
            if e >= pd {
                println!("  {peak} N: {name} model RMSE {e:.5} >= PD-LIPM {pd:.5} (Fig. 4.13 not reproduced)");
            }
        }
        // Fig. 4.15: "the full model performs slightly better than the reduced one".
        assert!(f <= r, "{peak} N: full model RMSE {f:.5} worse than the reduced model's {r:.5}");
    }
}

/// Fig. 4.23 (section 4.5): "both model types (2D and 3D) generate similar predictions whereas
/// the spatial prediction model performs better in this example". A push from behind-right
/// (45°, 145 N peak, the half-sine at 1.2 m) excites both planes. At three instants after the
/// push (its end, +0.1 s, +0.2 s) the two planar reduced models (4.24) — sagittal and lateral,
/// each with its plane's stabilisation gains — and the spatial model (4.66)–(4.67) are
/// initialised from the true inclinations and rates (the spatial height from its static
/// contact equilibrium, as Problem A's coupled setup does; the planar ones by Algorithm 1),
/// driven by the planned motion, integrated with forward Euler at 1 ms over 0.8 s, and
/// compared with the simulated `φx` and `φy` (RMSE, rad). Asserted: each prediction is better
/// than predicting "upright" (RMSE below the inclination's own RMS over the horizon) and the
/// two kinds are similar (within a factor 2 of each other, per axis and instant); which one is
/// better is printed, not asserted. Measured: φx 2-D 0.0103 / 0.0088 / 0.0068, 3-D 0.0102 /
/// 0.0088 / 0.0068 (the same); φy 2-D 0.067 / 0.011 / 0.020, 3-D 0.036 / 0.010 / 0.014 — the
/// spatial model is better laterally, as in Fig. 4.23. (This push makes the stack lean 0.27
/// rad sideways; both models' φx errors are near the motion's size, see the module doc.)
#[test]
fn planar_and_spatial_models_predict_a_diagonal_push_similarly() {
    use gaitflow_blocks::prediction::spatial::{SpatialInput, SpatialModel, SpatialParams, SpatialState};
    let stab = gaitflow_blocks::local::StabilizationGains::default();
    let planar = |plane| ReducedModel::new(ModelParams::for_plane(plane).with_stabilization(plane, &stab)).unwrap();
    let (sag, lat) = (planar(Plane::Sagittal), planar(Plane::Lateral));
    let spatial = SpatialModel::new(SpatialParams::default());
    let integ = IntegratorSetup::EulerFine.integrator();
    let fall = FallCriteria { max_abs_inclination_rad: 10.0, max_flight_s: 10.0, stop_on_fall: false };
    let dt = 1e-3;
    let n = (HORIZON_S / dt).round() as usize;
    let run = simulate_push(145.0, std::f64::consts::FRAC_PI_4);
    let t_end = ((PUSH_START_S + PUSH_DURATION_S) * 1000.0).ceil() / 1000.0;
    println!("2-D (two planar reduced models) vs 3-D (spatial model), push 145 N from 45°, euler 1 ms, 0.8 s; RMSE in rad:");
    println!("  t0 s     phi_x(t0)  phi_y(t0) | RMS phi_x  RMS phi_y | 2-D phi_x  3-D phi_x | 2-D phi_y  3-D phi_y");
    for t0 in [t_end, t_end + 0.1, t_end + 0.2] {
        let motion = run.motion_at(t0);
        let k0 = run.index(t0);
        let (incl, rate) = (run.incl[k0], run.rate[k0]);
        let truth = |k: usize, axis: usize| run.incl[run.index(t0 + k as f64 * dt)][axis];
        // 2-D: one reduced model per plane, the plane's model angle back to (3.9)-(3.10).
        let mut e2 = [0.0; 2];
        for (axis, plane, model) in [(0, Plane::Sagittal, &sag), (1, Plane::Lateral, &lat)] {
            let mut input = PredictionInput::with_capacity(1000);
            input.fill_from(motion, plane, t0, HORIZON_S, dt, model.params().sole());
            assert!(!input.beyond_motion, "the planned motion must cover the horizon");
            let (x0, _) = init_reduced(model, &input.samples[0], plane.model_angle(incl), plane.model_angle(rate));
            let mut tr = Trajectory::<4>::new(dt, 1000);
            predict(&model.system(&input), x0, t0, HORIZON_S, &integ, &fall, &mut tr);
            assert!(tr.states.len() > n, "2-D prediction ended early");
            // model_angle is ±φ of the stabilisation convention: recover the sign from a unit vector.
            let mut unit = [0.0; 2];
            unit[axis] = 1.0;
            let sign = plane.model_angle(unit);
            let sq: f64 = (0..=n).map(|k| (sign * tr.states[k][1] - truth(k, axis)).powi(2)).sum();
            e2[axis] = (sq / (n + 1) as f64).sqrt();
        }
        // 3-D: the spatial model, (4.60): φx = −φx,stab, φy = φy,stab.
        let u_at = |t: f64| SpatialInput::from_sample(&motion.local_sample_at(t).0, &spatial.params);
        let (phx, phy) = (-incl[0], incl[1]);
        let z0 = spatial.equilibrium_height(phx, phy, &u_at(t0)).expect("a static contact height");
        let mut z = SpatialState { q: nalgebra::Vector3::new(phx, phy, z0), qd: nalgebra::Vector3::new(-rate[0], rate[1], 0.0) };
        let mut sq3 = [0.0; 2];
        for k in 0..=n {
            let t = t0 + k as f64 * dt;
            sq3[0] += (-z.q[0] - truth(k, 0)).powi(2);
            sq3[1] += (z.q[1] - truth(k, 1)).powi(2);
            let e = spatial.eval(&z, &u_at(t));
            assert!(!e.singular, "singular spatial mass matrix at {t} s");
            z = z.add_scaled(&e.derivative, dt);
            assert!(z.is_finite(), "the spatial prediction diverged at {t} s");
        }
        let e3 = sq3.map(|v| (v / (n + 1) as f64).sqrt());
        let rms = [0, 1].map(|a| ((0..=n).map(|k| truth(k, a).powi(2)).sum::<f64>() / (n + 1) as f64).sqrt());
        println!(
            "  {t0:.3}   {:+.4}    {:+.4}   | {:.5}    {:.5}    | {:.5}    {:.5}    | {:.5}    {:.5}",
            incl[0], incl[1], rms[0], rms[1], e2[0], e3[0], e2[1], e3[1]
        );
        for a in 0..2 {
            let axis = ["phi_x", "phi_y"][a];
            for (name, e) in [("2-D", e2[a]), ("3-D", e3[a])] {
                assert!(e < rms[a], "t0 {t0}: {name} {axis} RMSE {e:.5} not below the motion's RMS {:.5}", rms[a]);
            }
            let ratio = e3[a] / e2[a];
            assert!((0.5..=2.0).contains(&ratio), "t0 {t0}: {axis} 3-D/2-D RMSE ratio {ratio:.2}: not similar");
            println!("    {axis}: {} better (3-D/2-D = {ratio:.2})", if ratio < 1.0 { "3-D" } else { "2-D" });
        }
    }
}
