//! Problem B in MPC operation (thesis 6.5.4): the 50 Hz core `CogMpcCore` (warm start (6.81),
//! three iterations, bounds, fault handling) and the 1 kHz integration (6.82)–(6.83) of
//! `CogTrajectoryModifier`.

mod common;
mod prediction_support;

use common::allocations;
use gaitflow_blocks::adaptation::cog_modifier::CogIntegrator;
use gaitflow_blocks::adaptation::{COG_U_LEN, CogModification, CogMpcCore, CogMpcParams, ParamUpdate};
use gaitflow_blocks::prediction::Plane;

#[global_allocator]
static A: common::Counting = common::Counting;

/// Consecutive 50 Hz calls after a push-like state (model φ = 0.15 rad, φ̇ = 0.35 rad/s, the
/// section 6.5.1 example state; the block's inputs are in the stabilisation convention,
/// `φ = −φx`, so a push from behind reads `φx = −0.15`): every output finite, `|u| ≤ 3` (U), `p` within the box P, a
/// forward footstep (push from behind), no fault, no allocation after the first call; the warm
/// start (6.81) makes the 3-iteration solve of the second call reach a lower cost than a cold
/// start on the same state.
#[test]
fn mpc_calls_are_bounded_finite_warm_started_and_do_not_allocate() {
    let motion = prediction_support::walking_in_place();
    let t0 = motion.t0_s;
    let (incl, rate) = ([-0.15, 0.0], [-0.35, 0.0]);
    let mut warm = CogMpcCore::new(CogMpcParams::default()).unwrap();
    let (c0, f0) = warm.update(&motion, t0, incl, rate, [0.0; 4]);
    let before = allocations();
    let (c1, _) = warm.update(&motion, t0 + 0.02, incl, rate, [0.0; 4]);
    let n_alloc = allocations() - before;
    let mut cold = CogMpcCore::new(CogMpcParams::default()).unwrap();
    let (c1_cold, _) = cold.update(&motion, t0 + 0.02, incl, rate, [0.0; 4]);
    println!(
        "call 0: J_B [{:.2}, {:.2}], p {:?} m, evaluations {:?}; call 1 warm J_B {:.2}, cold {:.2}; allocations in call 1: {n_alloc}",
        c0.cost[0], c0.cost[1], c0.p_m, c0.evaluations, c1.cost[0], c1_cold.cost[0]
    );
    println!("footstep modification: valid {}, ΔL {:?}, Δc_φ {:?}", f0.valid, f0.dl_m, f0.dc_phi);
    for c in [c0, c1, c1_cold] {
        assert!(c.valid && !c.fault);
        assert!(c.u.iter().flatten().all(|u| u.is_finite() && u.abs() <= 3.0));
        assert!(c.cost.iter().chain(&c.p_m).all(|v| v.is_finite()));
        assert!(c.iterations.iter().all(|i| *i <= 3));
        assert!(c.p_m[0] > 0.0 && c.p_m[0] <= 0.3, "p_x {} (forward step after a push from behind)", c.p_m[0]);
    }
    assert!(warm.input_trajectory(Plane::Sagittal).iter().all(|u| u.abs() <= 3.0));
    assert!(c1.cost[0] < c1_cold.cost[0], "warm {} vs cold {}", c1.cost[0], c1_cold.cost[0]);
    assert_eq!(n_alloc, 0, "allocations in a warm MPC call");
}

/// Adversarial states: non-finite estimates raise `fault` and keep the previous (shifted)
/// solution; a huge inclination (1 rad) still gives finite, bounded outputs; the p-free
/// variant keeps `p` at the heuristic (6.47) clamped to P.
#[test]
fn mpc_never_emits_nan() {
    let motion = prediction_support::walking_in_place();
    let t0 = motion.t0_s;
    let mut core = CogMpcCore::new(CogMpcParams::default()).unwrap();
    let (good, _) = core.update(&motion, t0, [0.1, 0.02], [0.2, 0.0], [0.0; 4]);
    let (bad, fm) = core.update(&motion, t0 + 0.02, [f64::NAN, 0.0], [f64::INFINITY, 0.0], [f64::NAN; 4]);
    assert!(bad.fault, "non-finite estimate must raise the fault flag");
    assert!(bad.u.iter().flatten().chain(&bad.p_m).chain(&bad.cost).all(|v| v.is_finite()));
    assert!(fm.dl_m.iter().chain(&fm.dc_phi).all(|v| v.is_finite()));
    // Kept: the previous solution shifted by 20 ms = 5 grid steps.
    for i in 0..COG_U_LEN - 5 {
        assert_eq!(bad.u[0][i], good.u[0][i + 5], "sample {i}");
    }
    assert_eq!(bad.p_m[0], good.p_m[0]);
    let (huge, fm) = core.update(&motion, t0 + 0.04, [1.0, -1.0], [5.0, -5.0], [0.1, -0.1, 0.5, -0.5]);
    println!("1 rad: fault {}, p {:?}, J_B {:?}", huge.fault, huge.p_m, huge.cost);
    assert!(huge.u.iter().flatten().all(|u| u.is_finite() && u.abs() <= 3.0));
    assert!(huge.p_m.iter().chain(&fm.dl_m).all(|v| v.is_finite() && v.abs() <= 0.3));
    let mut fixed = CogMpcCore::new(CogMpcParams {
        cog: gaitflow_blocks::adaptation::CogParams { parameter: ParamUpdate::Fixed, max_iterations: 3, ..Default::default() },
        ..CogMpcParams::default()
    })
    .unwrap();
    let (f, _) = fixed.update(&motion, t0, [-0.15, 0.0], [-0.35, 0.0], [0.0; 4]);
    println!("p-free variant: p {:?} (heuristic (6.47), clamped to P)", f.p_m);
    assert!(f.p_m.iter().all(|v| v.is_finite()) && !f.fault);
}

/// (6.82), (6.83): `Δẋ_b(t_k) = Δẋ_b(t_{k−1}) + t_c u`, `Δx_b(t_k) = Δx_b(t_{k−1}) + t_c Δẋ_b(t_k)`
/// with `u(t_k − t_a)` read from the solution's grid; beyond the carried samples `u = 0`; the
/// CoG target moves and the feet stay (6.84).
#[test]
fn integration_of_the_cog_input() {
    let mut m = CogModification { valid: true, time_s: 1.0, dt_s: 0.004, ..Default::default() };
    m.u[0] = [1.0; COG_U_LEN];
    m.u[1] = [-2.0; COG_U_LEN];
    let mut integ = CogIntegrator::default();
    integ.params.max_offset_m = 0.15;
    integ.params.max_velocity_m_per_s = 1.0;
    let tc = 0.001;
    for k in 1..=20 {
        let t = 1.0 + k as f64 * tc;
        let u = CogIntegrator::input_at(&m, t);
        integ.step(u, tc);
    }
    // 20 ticks of u = 1: v = 0.02, x = tc² Σ k = 1e-6 · 210.
    assert!((integ.vel[0] - 0.02).abs() < 1e-12 && (integ.pos[0] - 210e-6).abs() < 1e-12, "{:?} {:?}", integ.vel, integ.pos);
    assert!((integ.vel[1] + 0.04).abs() < 1e-12 && (integ.pos[1] + 420e-6).abs() < 1e-12);
    assert_eq!(CogIntegrator::input_at(&m, 1.0 + COG_U_LEN as f64 * 0.004 + 1e-3), [0.0; 2]);
    assert_eq!(CogIntegrator::input_at(&CogModification::default(), 1.01), [0.0; 2]);
    let mut w = gaitflow_blocks::signals::TaskSpaceSample { valid: true, ..Default::default() };
    w.pos.foot_rel_cog_m[0].x = 0.1;
    integ.apply([1.0, -2.0], &mut w);
    assert!((w.pos.cog_m.x - 210e-6).abs() < 1e-15 && (w.pos.foot_rel_cog_m[0].x - (0.1 - 210e-6)).abs() < 1e-15);
    assert!((w.acc.cog_m.y + 2.0).abs() < 1e-15);
    // Non-finite input: state held, flagged.
    let keep = integ.pos;
    let (_, ok) = integ.step([f64::NAN, 0.0], tc);
    assert!(!ok && integ.pos == keep);
}
