//! Problem A (thesis 6.4.1) on a planned motion of walking in place from the real global
//! control (state machine, step planner, ideal pattern generator), after a push from behind.

#[path = "prediction_support/mod.rs"]
mod prediction_support;

use gaitflow_blocks::adaptation::coupled::to_planning;
use gaitflow_blocks::adaptation::footstep::{MotionGrid, PlanarFootstep, PredictorModel, ProblemAParams, StepWindows};
use gaitflow_blocks::adaptation::newton::Iterates;
use gaitflow_blocks::adaptation::optimizer::{FootstepOptimizerCore, OptimizerParams, ProblemAMode};
use gaitflow_blocks::obstacles::scene::intersects;
use gaitflow_blocks::obstacles::{ConvexPolygon, SafeFootholdsParams, Ssv, SsvShape, closest_valid, penalty};
use gaitflow_blocks::prediction::{ModelParams, Plane, PredictionInput};
use gaitflow_blocks::signals::{Foot, PlannedMotion};
use nalgebra::Vector2;

/// The state right after a push from behind: a 10 N s push at 1.2 m height gives an angular
/// momentum of 12 N·m·s about the stance foot, on ≈ 60 kg · (0.9 m)² that is φ̇ ≈ 0.25 rad/s;
/// we take a slightly stronger one (model convention: positive = forward).
const PHI: f64 = 0.02;
const PHID: f64 = 0.3;

/// Problem A on the chapter-4 foot, centred on the ankle (the thesis's model, Fig. 6.3).
fn thesis_foot(p: ProblemAParams) -> ProblemAParams {
    ProblemAParams { model_params: Some(ModelParams { sole_centre_m: 0.0, ..ModelParams::for_plane(Plane::Sagittal) }), ..p }
}

fn motion_and_t0() -> (PlannedMotion, f64) {
    let m = prediction_support::walking_in_place();
    // 0.6 s into the 0.8 s step (its SS, 0.2 s before the touch-down t1); the next step ends
    // at t2.
    let t0 = m.t0_s + 0.6;
    (m, t0)
}

#[test]
fn newton_reaches_the_sampled_minimum_within_1_mm_in_4_iterations() {
    // Thesis Fig. 6.3 (Table 6.1 weights): "the optimization is able to converge almost to the
    // minimum of J_A" in four iterations. Claim checked: |ΔL_x* − argmin_sampled J_A| ≤ 1 mm
    // with at most 4 Newton iterations (Algorithm 2 line search).
    // The thesis's model: the chapter-4 foot centred on the ankle (`sole_centre_m = 0`). With the
    // robot's sole (0.08 m heel, 0.16 m toe) the same state needs no step (the toe holds it; the
    // sampled minimum is at −3 mm), and for stronger pushes the landscape has a kink where the
    // toe saturates: Newton then stops 2–5 mm short of the sampled minimum after four
    // iterations (measured: 0.03 rad, 0.45 rad/s: 1.8 mm; 0.035 rad, 0.5 rad/s: 4.9 mm).
    let (motion, t0) = motion_and_t0();
    let w = StepWindows::find(&motion, t0).expect("a swing is planned");
    let mut pa = PlanarFootstep::new(Plane::Sagittal, thesis_foot(ProblemAParams::default())).unwrap();
    let rep = pa.setup(&motion, &w, t0, PHI, PHID).unwrap();
    eprintln!(
        "t0 = {t0:.3} s, t1 = {:.3} s, t2 = {:.3} s; z_r(t1) = [{:.5}, {:.4}, {:.4}, {:.4}], heuristic p0 = {:.4} m",
        w.t1_s, w.t2_s, rep.z1[0], rep.z1[1], rep.z1[2], rep.z1[3], rep.p0_m
    );
    // The cost landscape sampled at 1 mm (as Fig. 6.3).
    let (mut best_p, mut best_j) = (0.0, f64::INFINITY);
    let mut table = String::new();
    for i in 0..=500 {
        let p = -0.1 + i as f64 * 1e-3;
        let j = pa.cost(p);
        if j < best_j {
            best_j = j;
            best_p = p;
        }
        if i % 50 == 0 {
            table += &format!("  J_A({p:+.3}) = {j:.5}\n");
        }
    }
    eprintln!("sampled landscape:\n{table}  sampled minimum: J_A({best_p:+.4}) = {best_j:.6}");
    let mut tr = Iterates::<1>::default();
    let sol = pa.solve(-0.2, 0.3, Some(&mut tr));
    for k in 0..tr.count {
        eprintln!("  iteration {k}: ΔL_x = {:+.5} m, J_A = {:.6}", tr.p[k][0], tr.cost[k]);
    }
    eprintln!(
        "Newton: ΔL_x = {:+.5} m, J_A = {:.6} (from {:.6}), {} iterations, {} evaluations, {} steepest-descent steps, {:?}",
        sol.p[0], sol.cost, sol.cost0, sol.iterations, sol.evaluations, sol.steepest_descent_steps, sol.status
    );
    assert!(sol.iterations <= 4, "{sol:?}");
    assert!((sol.p[0] - best_p).abs() <= 1e-3 + 0.5e-3, "Newton {:.4} vs sampled minimum {best_p:.4}", sol.p[0]);
    assert!(sol.cost <= best_j * (1.0 + 1e-3), "{} > {best_j}", sol.cost);
    // A push from behind is answered by a step forward.
    assert!(sol.p[0] > 0.01, "{sol:?}");
    // And the optimised step reduces the cost markedly (Fig. 6.5: "the costs are significantly
    // reduced by the optimization right after the disturbance").
    let j0 = pa.cost(0.0);
    eprintln!("J_A(0) = {j0:.5} (ideal foothold) -> {:.5}", sol.cost);
    assert!(sol.cost < 0.8 * j0);
}

#[test]
fn undisturbed_costs_and_modifications_are_small() {
    // Thesis Fig. 6.5: "in the undisturbed case initial and optimized costs are close to zero".
    let (motion, t0) = motion_and_t0();
    let mut core = FootstepOptimizerCore::new(OptimizerParams::default()).unwrap();
    let calm = core.update(&motion, t0, [0.0, 0.0], [0.0, 0.0]);
    // Pushed from behind: φx < 0 in the stabilisation's convention (forward inclination). Harder
    // than PHI, PHID, which the robot's 0.16 m toe holds without a step.
    let pushed = core.update(&motion, t0, [-0.03, 0.0], [-0.45, 0.0]);
    for (n, m) in [("undisturbed", calm), ("pushed", pushed)] {
        eprintln!(
            "{n}: ΔL = [{:+.4}, {:+.4}] m, cost0 = [{:.5}, {:.5}], cost = [{:.5}, {:.5}], evaluations {:?}, iterations {:?}, \
             φ(t1) = [{:+.4}, {:+.4}] rad, Δc_φ = [{:+.4}, {:+.4}], Δz_sw(geom) = {:+.4} m, fall {}",
            m.dl_m[0],
            m.dl_m[1],
            m.cost0[0],
            m.cost0[1],
            m.cost[0],
            m.cost[1],
            m.evaluations,
            m.iterations,
            m.predicted_inclination_t1_rad[0],
            m.predicted_inclination_t1_rad[1],
            m.dc_phi[0],
            m.dc_phi[1],
            m.dz_sw_geometric_m,
            m.fall_predicted
        );
    }
    assert!(calm.valid && pushed.valid);
    assert!(calm.dl_m[0].abs() < 0.02 && calm.dl_m[1].abs() < 0.02, "{calm:?}");
    assert!(pushed.cost0[0] > 20.0 * calm.cost0[0].max(1e-6), "{pushed:?}");
    assert!(pushed.dl_m[0] > 0.02);
    // The budget of the thesis: at most six evaluations per iteration (+1 for the result).
    for k in 0..2 {
        assert!(pushed.evaluations[k] <= 6 * pushed.iterations[k] + 2, "{pushed:?}");
    }
}

#[test]
fn adversarial_states_give_no_nan() {
    // Robustness: huge inclinations and rates must neither panic nor produce NaN.
    let (motion, t0) = motion_and_t0();
    let mut core = FootstepOptimizerCore::new(OptimizerParams::default()).unwrap();
    for (incl, rate) in
        [([1.2, -1.0], [5.0, -5.0]), ([f64::NAN, 0.0], [0.0, 0.0]), ([0.0, 0.0], [f64::INFINITY, 0.0]), ([-0.4, 0.3], [-3.0, 2.0])]
    {
        let m = core.update(&motion, t0, incl, rate);
        let v = serde_json::to_value(m).unwrap();
        eprintln!("{incl:?} {rate:?}: ΔL = {:?}, fault {}, fall {}", m.dl_m, m.fault, m.fall_predicted);
        assert!(!v.to_string().contains("null"), "{v}");
        assert!(m.dl_m[0] >= -0.2 && m.dl_m[0] <= 0.3, "bounded to P: {m:?}");
    }
    // An empty motion: no modification.
    let none = core.update(&PlannedMotion::default(), 0.0, [0.0; 2], [0.0; 2]);
    assert!(!none.valid);
}

#[test]
fn newton_versus_the_sampled_minimum_over_push_states() {
    // Study (printed): how close Newton + Algorithm 2 (Table 6.1, 4 iterations) gets to the
    // sampled minimum over a range of post-push states and solve times. The landscape is not
    // smooth (contacts open and close with ΔL), so the claim asserted is only the one that
    // holds for every state: the result never costs more than the heuristic guess p⁰, and it
    // stays in P.
    let (motion, t_start) = motion_and_t0();
    let mut rows = String::from("t0-step  φ0     φ̇0    φ(t1)   p0      sampled  J*       Newton   J        it ev  status\n");
    let mut within_1mm = 0;
    let mut n = 0;
    for dt0 in [0.0, 0.3, 0.5] {
        for (phi, phid) in [(0.02, 0.3), (0.02, 0.35), (0.03, 0.4), (0.01, 0.4)] {
            let t0 = t_start - 0.6 + 0.1 + dt0;
            let w = StepWindows::find(&motion, t0).unwrap();
            let mut pa = PlanarFootstep::new(Plane::Sagittal, ProblemAParams::default()).unwrap();
            let rep = pa.setup(&motion, &w, t0, phi, phid).unwrap();
            let (mut bp, mut bj) = (0.0, f64::INFINITY);
            for i in 0..=500 {
                let p = -0.2 + i as f64 * 1e-3;
                let j = pa.cost(p);
                if j < bj {
                    bj = j;
                    bp = p;
                }
            }
            let sol = pa.solve(-0.2, 0.3, None);
            n += 1;
            within_1mm += usize::from((sol.p[0] - bp).abs() <= 1.5e-3);
            rows += &format!(
                "{:.2}     {phi:.2}  {phid:.2}  {:+.3}  {:+.4} {bp:+.4}  {bj:.5}  {:+.4}  {:.5}  {}  {:>2}  {:?}\n",
                0.1 + dt0,
                rep.z1[1],
                rep.p0_m,
                sol.p[0],
                sol.cost,
                sol.iterations,
                sol.evaluations,
                sol.status
            );
            assert!(sol.cost <= sol.cost0 && sol.p[0] >= -0.2 && sol.p[0] <= 0.3, "{sol:?}");
        }
    }
    eprintln!("{rows}Newton within 1 mm (+ sampling) of the sampled minimum in {within_1mm} of {n} states");
}

#[test]
fn the_shared_motion_grid_projects_as_the_prediction_input_does() {
    // MotionGrid samples the motion once for both planes; its projection must equal
    // PredictionInput::fill_from on the same grid (prediction::input), sample by sample.
    let (motion, t0) = motion_and_t0();
    let dt = 0.003;
    let mut grid = MotionGrid::default();
    grid.sample(&motion, t0, 200, dt);
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let l = ModelParams::for_plane(plane).sole();
        let mut a = PredictionInput::default();
        grid.project(10, 199, plane, l, &mut a);
        let mut b = PredictionInput::default();
        b.fill_from(&motion, plane, t0 + 10.0 * dt, 189.0 * dt, dt, l);
        assert_eq!(a.samples.len(), b.samples.len());
        assert!((a.t0_s - b.t0_s).abs() < 1e-12);
        // Equal up to the rounding of the grid times (t0 + k dt computed two ways).
        let flat = |s: &gaitflow_blocks::prediction::PlanarSample| {
            let mut v = vec![s.t_id_nm, s.t_min_nm, s.t_max_nm, s.phi_d_rad, s.cbar_m, s.rho[0], s.rho[1]];
            for k in [&s.body, &s.feet[0], &s.feet[1], &s.cog] {
                v.extend([k.x, k.z, k.xd, k.zd, k.xdd, k.zdd]);
            }
            v
        };
        for (x, y) in a.samples.iter().zip(&b.samples) {
            assert_eq!(x.contact, y.contact);
            for (u, w) in flat(x).iter().zip(flat(y)) {
                assert!((u - w).abs() <= 1e-9 * (1.0 + w.abs()), "{plane:?}: {x:?} vs {y:?}");
            }
        }
    }
}

/// Pushed states for the coupled problem: `[φx, φy]`, `[φ̇x, φ̇y]` in the stabilisation's
/// convention (a push from behind gives φx < 0, from the right φy > 0 — see `Plane`).
const COUPLED_STATES: [([f64; 2], [f64; 2]); 4] =
    [([-0.02, 0.0], [-0.3, 0.0]), ([-0.02, 0.01], [-0.3, 0.1]), ([-0.01, -0.01], [-0.4, -0.15]), ([-0.03, 0.0], [-0.35, 0.05])];

fn coupled_core(mode: ProblemAMode) -> FootstepOptimizerCore {
    FootstepOptimizerCore::new(OptimizerParams { mode, ..Default::default() }).unwrap()
}

#[test]
fn coupled_newton_and_bfgs_over_pushed_states() {
    // Thesis 6.4.2, Fig. 6.6 (Table 6.2 weights): Newton with the Hessian (6.24) — nine
    // integrations per iteration — "almost" reaches the minimum in three iterations; BFGS is
    // suggested to save evaluations. Printed: evaluations per solve of both, against the
    // 2-D landscape sampled at 5 mm. Asserted: both never cost more than the heuristic guess,
    // stay in P, answer a push from behind with a step forward, BFGS needs fewer evaluations
    // per iteration, and both come within 3 % of the sampled minimum's cost (the landscape is
    // "very flat in the region around the minimum", so the distance is printed, not asserted).
    let (motion, t_start) = motion_and_t0();
    let mut rows = String::from(
        "state                        p0               Newton            J      it ev | BFGS              J      it ev | sampled min       J\n",
    );
    let (mut ev_n, mut ev_b, mut it_n, mut it_b) = (0, 0, 0, 0);
    for (incl, rate) in COUPLED_STATES {
        let mut res = Vec::new();
        for mode in [ProblemAMode::Coupled, ProblemAMode::CoupledBfgs] {
            let mut core = coupled_core(mode);
            let m = core.update(&motion, t_start, incl, rate);
            assert!(m.valid && !m.fault, "{m:?}");
            res.push(m);
        }
        let (n, b) = (res[0], res[1]);
        // The landscape of the setup of the last call (BFGS core: identical setup).
        let mut core = coupled_core(ProblemAMode::Coupled);
        let _ = core.update(&motion, t_start, incl, rate);
        let sp = core.spatial();
        let (mut best, mut bj) = ([0.0; 2], f64::INFINITY);
        for i in 0..=60 {
            for k in 0..=40 {
                let p = [-0.05 + i as f64 * 0.005, -0.1 + k as f64 * 0.005];
                let j = sp.cost(&p);
                if j < bj {
                    (best, bj) = (p, j);
                }
            }
        }
        rows += &format!(
            "{incl:+.2?} {rate:+.2?}  [{:+.4}, {:+.4}] {:.5} {} {:>2} | [{:+.4}, {:+.4}] {:.5} {} {:>2} | [{:+.3}, {:+.3}] {bj:.5}\n",
            n.dl_m[0],
            n.dl_m[1],
            n.cost[0],
            n.iterations[0],
            n.evaluations[0],
            b.dl_m[0],
            b.dl_m[1],
            b.cost[0],
            b.iterations[0],
            b.evaluations[0],
            best[0],
            best[1]
        );
        for m in [n, b] {
            assert!(m.cost[0] <= m.cost0[0] + 1e-12, "{m:?}");
            assert!(m.dl_m[0] >= -0.2 && m.dl_m[0] <= 0.3 && m.dl_m[1].abs() <= 0.2, "{m:?}");
            assert!(m.dl_m[0] > 0.0, "a push from behind is answered by a step forward: {m:?}");
            assert!(m.cost[0] <= bj * 1.03, "{} vs sampled {bj}: {m:?}", m.cost[0]);
        }
        ev_n += n.evaluations[0];
        ev_b += b.evaluations[0];
        it_n += n.iterations[0];
        it_b += b.iterations[0];
    }
    eprintln!("{rows}");
    eprintln!(
        "evaluations per solve: Newton {:.1} ({:.1} per iteration), BFGS {:.1} ({:.1} per iteration), over {} states",
        ev_n as f64 / 4.0,
        ev_n as f64 / it_n.max(1) as f64,
        ev_b as f64 / 4.0,
        ev_b as f64 / it_b.max(1) as f64,
        COUPLED_STATES.len()
    );
    assert!((ev_b as f64 / it_b.max(1) as f64) < (ev_n as f64 / it_n.max(1) as f64));
}

#[test]
fn coupled_and_decoupled_agree_on_the_direction_of_a_sideways_push() {
    // The coupled problem (6.19) and the decoupled ones (6.4.1) model the same robot: for a
    // push from behind and to the side both step forward and to the same side.
    let (motion, t0) = motion_and_t0();
    let (incl, rate) = ([-0.03, 0.03], [-0.45, 0.4]);
    let d = coupled_core(ProblemAMode::Decoupled).update(&motion, t0, incl, rate);
    let c = coupled_core(ProblemAMode::Coupled).update(&motion, t0, incl, rate);
    eprintln!(
        "decoupled ΔL = {:+.4?} (φ(t1) {:+.4?}), coupled ΔL = {:+.4?} (φ(t1) {:+.4?})",
        d.dl_m, d.predicted_inclination_t1_rad, c.dl_m, c.predicted_inclination_t1_rad
    );
    assert!(d.dl_m[0] > 0.0 && c.dl_m[0] > 0.0, "{d:?} {c:?}");
    assert!(d.dl_m[1] * c.dl_m[1] > 0.0, "{d:?} {c:?}");
    for k in 0..2 {
        assert!(d.predicted_inclination_t1_rad[k] * c.predicted_inclination_t1_rad[k] > 0.0, "{d:?} {c:?}");
    }
}

#[test]
fn lipm_predictors_answer_a_push_with_a_step_forward() {
    // Ablation predictors: Problem A with the LIPM (4.5) and the PD-LIPM (4.35) in
    // place of the reduced model, on the thesis's centred foot as Fig. 6.3 (the robot's toe holds
    // this push without a step). Printed beside the reduced model's result; asserted: a step
    // forward that lowers the cost below the ideal foothold's, no NaN.
    let (motion, t0) = motion_and_t0();
    let w = StepWindows::find(&motion, t0).unwrap();
    for model in [PredictorModel::Reduced, PredictorModel::Lipm, PredictorModel::PdLipm] {
        let mut pa = PlanarFootstep::new(Plane::Sagittal, thesis_foot(ProblemAParams { model, ..Default::default() })).unwrap();
        let rep = pa.setup(&motion, &w, t0, PHI, PHID).unwrap();
        let sol = pa.solve(-0.2, 0.3, None);
        let j0 = pa.cost(0.0);
        eprintln!(
            "{model:?}: φ(t1) = {:+.4}, p0 = {:+.4}, ΔL_x = {:+.4} m, J {:.5} (ideal foothold {j0:.5}), {} iterations, {} evaluations, {:?}",
            rep.z1[1], rep.p0_m, sol.p[0], sol.cost, sol.iterations, sol.evaluations, sol.status
        );
        assert!(sol.p[0].is_finite() && sol.cost.is_finite());
        assert!(sol.p[0] > 0.01, "{model:?}: {sol:?}");
        assert!(sol.cost < j0, "{model:?}: {sol:?}");
    }
}

#[test]
fn the_penalty_moves_the_optimum_out_of_an_obstacle() {
    // Thesis 6.6.3, (6.91)-(6.92): with an obstacle on the unconstrained optimum, the penalised
    // optimum lies (almost: "not necessarily valid ... at least close to A_S") outside the
    // invalid area, and the validated result (projection, 6.6.3) is valid.
    let (motion, t0) = motion_and_t0();
    let (incl, rate) = ([-0.02, 0.0], [-0.3, 0.0]);
    let free = coupled_core(ProblemAMode::Coupled).update(&motion, t0, incl, rate);
    // The unconstrained optimum in the planning frame.
    let w = StepWindows::find(&motion, t0).unwrap();
    let (s1, _) = motion.sample_at(w.t1_s);
    let ideal = s1.feet[w.swing_foot].p.xy();
    let lm = ideal + to_planning(motion.origin.yaw_rad, &Vector2::new(free.dl_m[0], free.dl_m[1]));
    // A low stone (over-steppable: top 0.02 m < 0.04 m) right there.
    let stone = Ssv { shape: SsvShape::Point([lm.x, lm.y, 0.01]), radius_m: 0.01 };
    let obstacles = SafeFootholdsParams { obstacles: vec![stone], ..Default::default() };
    let mut core =
        FootstepOptimizerCore::new(OptimizerParams { mode: ProblemAMode::Coupled, obstacles: Some(obstacles), ..Default::default() })
            .unwrap();
    let out = core.update(&motion, t0, incl, rate);
    let (g, regions) = core.step_scene().map(|(g, r)| (*g, r.clone())).expect("a scene");
    assert!(!g.scene.is_valid(&lm), "the unconstrained optimum must lie in the invalid area");
    // The penalised optimum itself (before the validation), solved again on the same setup.
    let beta = core.params.penalty_beta;
    let yaw = motion.origin.yaw_rad;
    let sp = core.spatial();
    let h = |p: &[f64; 2]| penalty(&g.scene, &regions, &(g.ideal + to_planning(yaw, &Vector2::new(p[0], p[1]))), beta);
    // The optimiser's box P for this swing foot (OptimizerParams defaults).
    let (lo_y, hi_y) = if Foot::from_index(w.swing_foot).side() > 0.0 { (-0.05, 0.2) } else { (-0.2, 0.05) };
    let pen = sp.solve([-0.2, lo_y], [0.3, hi_y], false, h, None);
    let lp = g.ideal + to_planning(yaw, &Vector2::new(pen.p[0], pen.p[1]));
    let closest = closest_valid(&g.scene, &regions, &lp).unwrap();
    let lo = g.ideal + to_planning(yaw, &Vector2::new(out.dl_m[0], out.dl_m[1]));
    eprintln!(
        "unconstrained ΔL = {:+.4?} (invalid); penalised ΔL = {:+.4?}, {:.2} mm from the valid area, {} evaluations; validated ΔL = {:+.4?}; obstacle (enlarged) {:?}",
        free.dl_m,
        pen.p,
        (closest - lp).norm() * 1e3,
        pen.evaluations,
        out.dl_m,
        g.scene.obstacles()[0].vertices()
    );
    assert!((closest - lp).norm() < 2e-3, "penalised optimum {lp:?} is {} m inside", (closest - lp).norm());
    assert!(g.scene.is_valid(&lo), "validated result {lo:?} invalid");
    assert!((out.dl_m[0] - free.dl_m[0]).hypot(out.dl_m[1] - free.dl_m[1]) > 0.05, "{out:?} vs {free:?}");
    // The thesis's other check: the foot outline at the result does not intersect the stone.
    let foot = ConvexPolygon::rectangle(lo.x - 0.12, lo.x + 0.12, lo.y - 0.055, lo.y + 0.055);
    let stone_poly = stone.ground_polygon().unwrap();
    assert!(!intersects(&foot, &stone_poly), "foot at {lo:?} touches the stone");
}

#[test]
fn shooting_cost_with_precomputed_rows_equals_the_sample_path_bitwise() {
    // `PlanarFootstep::cost` integrates the reduced model in its own Euler loop on rows
    // (mass sums, m g, M₂₂ per grid point) built for the modification `p` from terms computed
    // once per setup, summing (6.1) and running the fall monitor on the way (for speed).
    // Reference: the same shooting problem built by hand from the public pieces — the motion
    // grid projected onto the plane, the landed foot moved by `p` with the ρ-weighted point
    // and moment range recomputed as `prediction::input` does, integrated by `predict` on
    // `ReducedModel::system` (each step evaluates the model from the sample) and (6.1) summed
    // on the grid. Cost and fall flag must be bitwise equal, also for a state that falls;
    // `PlanarFootstep::prediction` (the path the pendulum predictors take) gives the
    // reference's trajectory and report.
    use gaitflow_blocks::prediction::integrate::{FallCriteria, Integrator, Trajectory, predict};
    use gaitflow_blocks::prediction::{ReducedModel, ReducedRows};
    use nalgebra::Vector4;
    let (motion, t0) = motion_and_t0();
    let w = StepWindows::find(&motion, t0).expect("a swing is planned");
    let prm = ProblemAParams::default();
    let dt = prm.integrator_dt_s;
    let mut checked = 0;
    let mut fell = 0;
    for (plane, phi, phid) in
        [(Plane::Sagittal, PHI, PHID), (Plane::Lateral, PHI, PHID), (Plane::Sagittal, 0.06, 0.9), (Plane::Lateral, -0.05, -0.8)]
    {
        let mp = ModelParams::for_plane(plane);
        let model = ReducedModel::new(mp.clone()).unwrap();
        let mut pa = PlanarFootstep::new(plane, prm.clone()).unwrap();
        let rep = pa.setup(&motion, &w, t0, phi, phid).unwrap();
        let mut grid = MotionGrid::default();
        let n1 = PlanarFootstep::sample_grid(&mut grid, &motion, &w, t0, dt);
        let n2 = grid.len() - 1;
        let mut ideal = PredictionInput::default();
        grid.project(n1, n2, plane, mp.sole(), &mut ideal);
        let landed = w.swing_foot.min(1);
        let sole = mp.sole();
        let crit = FallCriteria { max_abs_inclination_rad: prm.fall_inclination_rad, max_flight_s: 0.1, stop_on_fall: false };
        let quad = |x: &Vector4<f64>, wgt: &[f64; 4]| 0.5 * (0..4).map(|i| wgt[i] * x[i] * x[i]).sum::<f64>();
        for p in [0.0, 0.031, -0.045, 0.12, 0.031] {
            let mut input = ideal.clone();
            for (s, m) in input.samples.iter_mut().zip(&grid.samples()[n1..=n2]) {
                s.feet[landed].x += p;
                let cbar = s.rho[0] * s.feet[0].x + s.rho[1] * s.feet[1].x;
                let (mut lo, mut up) = (f64::INFINITY, f64::NEG_INFINITY);
                for (f, c) in s.feet.iter().zip(s.contact) {
                    if c {
                        lo = lo.min(f.x + sole.back_m);
                        up = up.max(f.x + sole.front_m);
                    }
                }
                if !lo.is_finite() {
                    (lo, up) = (cbar, cbar);
                }
                let fz = m.force_n[2].max(0.0);
                s.cbar_m = cbar;
                s.t_min_nm = -(up - cbar) * fz;
                s.t_max_nm = -(lo - cbar) * fz;
            }
            let mut traj = Trajectory::<4>::new(dt, 1000);
            let t1 = input.t0_s;
            predict(
                &model.system(&input),
                Vector4::from(rep.z1),
                t1,
                input.end_s() - t1,
                &Integrator::Euler { dt_s: dt },
                &crit,
                &mut traj,
            );
            let n = traj.states.len();
            let mut j = 0.0;
            for x in &traj.states[..n - 1] {
                j += quad(x, &prm.q) * dt;
            }
            j += quad(&traj.states[n - 1], &prm.s_z);
            j += 0.5 * prm.s_p * p * p;
            let got = pa.cost(p);
            assert_eq!(got.to_bits(), j.to_bits(), "{plane:?} p = {p}: {got:e} vs reference {j:e}");
            assert_eq!(pa.last_fell(), traj.report.fell, "{plane:?} p = {p}: {:?}", traj.report);
            fell += usize::from(traj.report.fell);
            let (tr, report) = pa.prediction(p).unwrap();
            assert_eq!(report, traj.report);
            assert!(tr.states.iter().zip(&traj.states).all(|(a, b)| a.iter().zip(b.iter()).all(|(u, v)| u.to_bits() == v.to_bits())));
            assert_eq!(tr.states.len(), traj.states.len());
            // The rows of the modified input, filled from its samples, integrate bitwise as
            // the samples do.
            let mut rows = ReducedRows::default();
            rows.fill(&model, &input);
            let mut tr2 = Trajectory::<4>::new(dt, 1000);
            predict(
                &model.system_with_rows(&input, &rows),
                Vector4::from(rep.z1),
                t1,
                input.end_s() - t1,
                &Integrator::Euler { dt_s: dt },
                &crit,
                &mut tr2,
            );
            assert_eq!(tr2.report, traj.report);
            assert!(tr2.states.iter().zip(&traj.states).all(|(a, b)| a.iter().zip(b.iter()).all(|(u, v)| u.to_bits() == v.to_bits())));
            checked += 1;
        }
    }
    assert_eq!(checked, 20);
    assert!((2..20).contains(&fell), "{fell} of the predictions fall: both flags must be checked");
}

#[test]
fn costs_in_one_pass_and_the_batched_solve_equal_one_by_one_evaluation_bitwise() {
    // `PlanarFootstep::costs` integrates up to four modifications in one pass over the
    // horizon (an AVX pass, a lane per point; without AVX up to three interleaved scalar
    // lanes) and `solve` gives it the points that do not depend on each other (the
    // central differences (6.12)-(6.13) of an iteration, the guess with the first
    // iteration's, the line-search trial with the next central differences around it): each
    // cost must be bitwise `cost(p)` (the scalar lane, itself bitwise `predict`: the test
    // above), and the solve bitwise the Newton solve evaluating point by point
    // (newton::minimize on `cost`), with the same fall flag. The states include ones that
    // fall past |φ| = 0.5 rad (the lanes where `sin_cos` leaves its polynomial).
    use gaitflow_blocks::adaptation::newton::minimize;
    let (motion, t_start) = motion_and_t0();
    let mut solves = 0;
    for plane in [Plane::Sagittal, Plane::Lateral] {
        for (dt0, phi, phid) in
            [(0.0, PHI, PHID), (-0.3, 0.03, 0.4), (0.1, -0.02, -0.35), (-0.5, 0.0, 0.0), (0.0, 0.08, 1.2), (-0.4, 0.2, 2.5)]
        {
            let t0 = t_start + dt0;
            let w = StepWindows::find(&motion, t0).unwrap();
            let mut pa = PlanarFootstep::new(plane, ProblemAParams::default()).unwrap();
            let rep = pa.setup(&motion, &w, t0, phi, phid).unwrap();
            #[cfg(target_arch = "x86_64")]
            if std::arch::is_x86_feature_detected!("avx") {
                assert!(pa.wide(), "the vector pass is the one tested");
            }
            if phid > 2.0 {
                let (tr, _) = pa.prediction(0.0).unwrap();
                assert!(tr.states.iter().any(|x| x[1].abs() > 0.5), "a lane leaves |φ| <= 0.5");
            }
            let ps = [0.0, 0.031, -0.045, 0.12, 0.031, 0.2999, -0.19, f64::NAN, 0.01];
            for n in 1..=ps.len() {
                let mut out = vec![0.0; n];
                pa.costs(&ps[..n], &mut out);
                for (p, j) in ps[..n].iter().zip(&out) {
                    assert_eq!(j.to_bits(), pa.cost(*p).to_bits(), "{plane:?} p = {p}");
                }
            }
            let sol = pa.solve(-0.2, 0.3, None);
            let fell = pa.last_fell();
            let mut one = PlanarFootstep::new(plane, ProblemAParams::default()).unwrap();
            one.setup(&motion, &w, t0, phi, phid).unwrap();
            let prm = ProblemAParams::default();
            let seq = minimize(|p: &[f64; 1]| one.cost(p[0]), [rep.p0_m], [-0.2], [0.3], [prm.s_p], &prm.newton, None);
            eprintln!(
                "{plane:?} t0 {dt0:+.1} φ {phi:+.2} φ̇ {phid:+.2}: ΔL = {:+.4} J = {:.5} {} it {} ev {:?} fell {fell}",
                sol.p[0], sol.cost, sol.iterations, sol.evaluations, sol.status
            );
            assert_eq!(
                (sol.p[0].to_bits(), sol.cost.to_bits(), sol.cost0.to_bits()),
                (seq.p[0].to_bits(), seq.cost.to_bits(), seq.cost0.to_bits())
            );
            assert_eq!((sol.iterations, sol.status, sol.steepest_descent_steps), (seq.iterations, seq.status, seq.steepest_descent_steps));
            // + 1: the result integrated again when the solver's last evaluation was not it.
            assert!(sol.evaluations == seq.evaluations || sol.evaluations == seq.evaluations + 1, "{sol:?} {seq:?}");
            let _ = one.cost(sol.p[0]);
            assert_eq!(fell, one.last_fell());
            solves += 1;
        }
    }
    assert_eq!(solves, 12);
}
