//! The capture-point peer method (thesis (2.19)) on a realistic walking-in-place motion: the
//! Γ it publishes for the current swing, the formula with the CoG height from the motion, the
//! sign conventions shared with Problem A's heuristic (6.16)–(6.18), the bounds of the box `P`,
//! and bad input.

mod prediction_support;

use gaitflow_blocks::adaptation::footstep::{PlanarFootstep, ProblemAParams, StepWindows};
use gaitflow_blocks::adaptation::{CapturePointCore, CapturePointParams, CapturePointStepper, FootModification, capture_point_offset};
use gaitflow_blocks::prediction::input::Plane;
use gaitflow_blocks::signals::{Foot, PlannedMotion};
use gaitflow_framework::testing::Harness;
use nalgebra::Vector2;

fn motion_and_t0() -> (PlannedMotion, f64) {
    let m = prediction_support::walking_in_place();
    // 0.6 s into the 0.8 s step: its SS, 0.2 s before the touch-down.
    let t0 = m.t0_s + 0.6;
    (m, t0)
}

#[test]
fn gamma_follows_the_capture_point_and_is_bounded() {
    let (motion, t0) = motion_and_t0();
    let w = StepWindows::find(&motion, t0).expect("a swing is planned");
    let mut core = CapturePointCore::new(CapturePointParams::default()).unwrap();
    // Stabilisation convention [φx, φy]: φx < 0 is a forward lean (model angle φ = −φx > 0,
    // prediction::input), as after a push from behind.
    let (incl, rate) = ([-0.02, 0.0], [-0.3, 0.0]);
    let g = core.update(&motion, t0, incl, rate);
    assert!(g.valid && !g.fault);
    assert_eq!((g.step_index, g.swing_foot.index(), g.touch_down_s), (w.step_index, w.swing_foot, w.t1_s));
    // h_c: planned CoG height above the stance foot at t0.
    let (s, _) = motion.sample_at(t0);
    let h = s.cog.p.z - s.feet[1 - w.swing_foot].p.z;
    let (dp, omega) = capture_point_offset(0.02, 0.3, h, 9.81, 0.0);
    eprintln!("h_c = {h:.4} m, ω = {omega:.4} 1/s, Δp = {dp:.4} m, ΔL = {:?}", g.dl_m);
    assert!(h > 0.5 && h < 1.2, "CoG height {h}");
    assert!((g.dl_m[0] - dp).abs() < 1e-12 && dp > 0.05, "forward lean → forward step: {:?} vs {dp}", g.dl_m);
    assert_eq!(g.dl_m[1], 0.0);
    // The same direction as Problem A's heuristic guess (6.16) for the same state.
    let mut pa = PlanarFootstep::new(Plane::Sagittal, ProblemAParams::default()).unwrap();
    let rep = pa.setup(&motion, &w, t0, Plane::Sagittal.model_angle(incl), Plane::Sagittal.model_angle(rate)).unwrap();
    eprintln!("Problem A heuristic p0 (k_step,a = 0.5, predicted to t1) = {:.4} m", rep.p0_m);
    assert!(rep.p0_m > 0.0);
    // Lateral: φy < 0 moves the body towards +y; the step goes outward or inward by side,
    // bounded by the box (0.2 outward / 0.05 inward).
    let g = core.update(&motion, t0, [0.0, -0.2], [0.0, -1.0]);
    let side = g.swing_foot.side();
    let b = if side > 0.0 { (-0.05, 0.2) } else { (-0.2, 0.05) };
    assert_eq!(g.dl_m[1], b.1, "clamped to the +y bound for the {:?} foot", g.swing_foot);
    let g = core.update(&motion, t0, [0.0, 0.2], [0.0, 1.0]);
    assert_eq!(g.dl_m[1], b.0);
    // Huge forward lean: clamped to bounds_x_m = [-0.2, 0.3].
    let g = core.update(&motion, t0, [-0.5, 0.0], [-3.0, 0.0]);
    assert_eq!(g.dl_m[0], 0.3);
    assert!(core.unbounded_m[0] > 0.3);
    // Gain and offset; fixed height.
    let p = CapturePointParams { gain: [0.5, 1.0], offset_m: [0.01, 0.0], com_height_m: Some(0.9), ..Default::default() };
    let mut c2 = CapturePointCore::new(p).unwrap();
    let g = c2.update(&motion, t0, incl, rate);
    let (dp9, _) = capture_point_offset(0.02, 0.3, 0.9, 9.81, 0.0);
    assert!((g.dl_m[0] - (0.5 * dp9 + 0.01)).abs() < 1e-12);
    // Extrapolated to the touch-down 0.2 s later: larger by e^{ω·0.2}.
    let p = CapturePointParams { com_height_m: Some(0.9), extrapolate_to_touch_down: true, ..Default::default() };
    let g = CapturePointCore::new(p).unwrap().update(&motion, t0, incl, rate);
    let (_, om9) = capture_point_offset(0.0, 0.0, 0.9, 9.81, 0.0);
    let expect = (dp9 * (om9 * (w.t1_s - t0)).exp()).min(0.3);
    assert!((g.dl_m[0] - expect).abs() < 1e-9, "{} vs {expect}", g.dl_m[0]);
    // A count of modified steps: one per step.
    assert_eq!(core.modifications(), 1);
}

#[test]
fn block_holds_on_bad_input_and_reports_no_swing() {
    let (motion, _) = motion_and_t0();
    let mut h = Harness::new::<CapturePointStepper>("()", 50);
    let (m, incl, rate) = (
        h.input::<PlannedMotion>("motion"),
        h.input::<Vector2<f64>>("inclination_rad"),
        h.input::<Vector2<f64>>("inclination_rate_rad_per_s"),
    );
    let (out, fault, count) = (h.output::<FootModification>("modification"), h.output::<bool>("fault"), h.output::<u64>("modifications"));
    // No motion: Γ invalid, not a fault.
    h.step();
    assert!(!h.get(&out).valid && !h.get(&fault));
    h.set(&m, motion);
    h.set(&incl, Vector2::new(-0.02, 0.0));
    h.set(&rate, Vector2::new(-0.3, 0.0));
    h.step();
    let good = h.get(&out);
    assert!(good.valid && good.dl_m[0] > 0.05 && !h.get(&fault), "{good:?}");
    assert_eq!(h.get(&count), 1);
    // NaN rate: the previous ΔL of the same step is held, fault raised, nothing non-finite.
    h.set(&rate, Vector2::new(f64::NAN, 0.0));
    h.step();
    let held = h.get(&out);
    assert!(h.get(&fault) && held.fault && held.dl_m == good.dl_m, "{held:?}");
    assert!(held.dc_phi.iter().chain(held.dl_m.iter()).all(|v| v.is_finite()));
    assert_eq!(held.swing_foot, good.swing_foot);
    // Bad params fail at load with the field named.
    let e = CapturePointCore::new(CapturePointParams { com_height_m: Some(f64::NAN), ..Default::default() }).err().unwrap();
    assert!(e.contains("com_height_m"), "{e}");
}

#[test]
fn capture_point_is_position_plus_velocity_over_omega() {
    // (2.19): p = x_c + ẋ_c/ω, ω = √(g/h). h = 0.9 m, g = 9.81: ω = 3.3015 1/s.
    let (h, g) = (0.9, 9.81);
    let (phi, phid) = (0.02, 0.3);
    let (dp, omega) = capture_point_offset(phi, phid, h, g, 0.0);
    assert!((omega - (g / h).sqrt()).abs() < 1e-12);
    let expect = h * phi.sin() + h * phi.cos() * phid / omega;
    assert!((dp - expect).abs() < 1e-12, "{dp} vs {expect}");
    // Small angles: x_c ≈ h φ; here 0.018 + 0.0818 = 0.0998 m.
    assert!((dp - (h * phi + h * phid / omega)).abs() < 1e-4, "{dp}");
    // At rest upright the capture point is under the CoG: no modification.
    assert_eq!(capture_point_offset(0.0, 0.0, h, g, 0.0).0, 0.0);
    // Extrapolation to touch-down grows it by e^{ω Δt} (divergent component).
    let (dp1, _) = capture_point_offset(phi, phid, h, g, 0.2);
    assert!((dp1 / dp - (omega * 0.2).exp()).abs() < 1e-12);
    // A pure velocity error is captured by a step of ẋ/ω: symmetric in sign.
    let (a, _) = capture_point_offset(0.0, 0.5, h, g, 0.0);
    let (b, _) = capture_point_offset(0.0, -0.5, h, g, 0.0);
    assert!(a > 0.0 && (a + b).abs() < 1e-15);
}

#[test]
fn bounds_follow_the_swing_side_and_bad_params_are_rejected() {
    let c = CapturePointCore::new(CapturePointParams::default()).unwrap();
    assert_eq!(c.bounds(Foot::Left), [(-0.2, 0.3), (-0.05, 0.2)]);
    assert_eq!(c.bounds(Foot::Right), [(-0.2, 0.3), (-0.2, 0.05)]);
    let bad = |f: fn(&mut CapturePointParams)| {
        let mut p = CapturePointParams::default();
        f(&mut p);
        CapturePointCore::new(p).err().unwrap_or_default()
    };
    assert!(bad(|p| p.com_height_m = Some(0.0)).contains("com_height_m"));
    assert!(bad(|p| p.gain = [f64::NAN, 1.0]).contains("gain"));
    assert!(bad(|p| p.bounds_x_m = [0.1, 0.3]).contains("bounds_x_m"));
    assert!(bad(|p| p.gravity_m_per_s2 = -1.0).contains("gravity"));
}
