//! Thesis 4.3.5, Table 4.2: the four integrator setups on a disturbed prediction, RMSE (4.32)
//! against the `ode23-f` reference on the `euler-c` grid (3 ms), for the full (4.19) and the
//! reduced model (4.24).
//!
//! Thesis values (its own planned motion and disturbance, which this test cannot reproduce):
//! full 0.000707 / 0.000708 / 0.002171, reduced ("simple") 0.007508 / 0.006175 / 0.025704 for
//! ode23-c / euler-f / euler-c; "for both models the order from best to worst RMSE is
//! `ode23-c > euler-f > euler-c`" with ode23-c and euler-f nearly equal. Checked here: ode23-c
//! and euler-f within a factor 3 of each other, euler-c worse than both. As in the thesis the
//! foot masses are zero; the planned motion is steady walking in place from the global control
//! and the disturbance an initial inclination error of 0.03 rad at 0.1 rad/s.
//!
//! `cargo test -p gaitflow-blocks --test prediction_integrators -- --nocapture` prints the table.

mod prediction_support;

use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, IntegratorSetup, ModelParams, OdeSystem, Plane, PredictionInput, PredictionReport, ReducedModel, Trajectory,
    init_full, init_reduced, predict,
};
use nalgebra::SVector;

const HORIZON: f64 = 1.2;
const GRID: f64 = 3e-3;

/// RMSE (4.32) over `q = states[..2]`, `q̇ = states[2..4]` on the common grid.
fn rmse<const N: usize>(a: &Trajectory<N>, r: &Trajectory<N>) -> f64 {
    let n = a.states.len().min(r.states.len());
    let mut s = 0.0;
    for k in 0..n {
        for i in 0..4 {
            let d = a.states[k][i] - r.states[k][i];
            s += d * d;
        }
    }
    (s / n as f64).sqrt()
}

fn run_all<const N: usize, S: OdeSystem<N>>(sys: &S, x0: SVector<f64, N>, t0: f64) -> Vec<(Trajectory<N>, PredictionReport)> {
    let fall = FallCriteria { stop_on_fall: false, ..Default::default() };
    IntegratorSetup::ALL
        .iter()
        .map(|s| {
            let mut tr = Trajectory::new(GRID, 500);
            let r = predict(sys, x0, t0, HORIZON, &s.integrator(), &fall, &mut tr);
            (tr, r)
        })
        .collect()
}

#[test]
fn table_4_2_integrator_ordering() {
    let m = prediction_support::walking_in_place();
    let (phi0, phid0) = (0.03, 0.1);
    println!("Table 4.2 (RMSE (4.32) vs ode23-f, walking in place, phi0 = {phi0} rad, phid0 = {phid0} rad/s, {HORIZON} s):");
    println!(
        "{:<10} {:<8} {:>10} {:>10} {:>10}   steps ode23-f/ode23-c/euler-f/euler-c, evaluations",
        "plane", "model", "ode23-c", "euler-f", "euler-c"
    );
    for plane in [Plane::Sagittal, Plane::Lateral] {
        let p = ModelParams { foot_mass_kg: 0.0, ..ModelParams::for_plane(plane) };
        let mut input = PredictionInput::default();
        input.fill_from(&m, plane, m.t0_s, HORIZON, 1e-3, p.sole());
        let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
        let (xf, _) = init_full(&full, &input.samples[0], phi0, phid0);
        let (xr, _) = init_reduced(&reduced, &input.samples[0], phi0, phid0);
        let rf = run_all(&full.system(&input), xf, input.t0_s);
        let rr = run_all(&reduced.system(&input), xr, input.t0_s);
        let ef: Vec<f64> = rf[1..].iter().map(|(t, _)| rmse(t, &rf[0].0)).collect();
        let er: Vec<f64> = rr[1..].iter().map(|(t, _)| rmse(t, &rr[0].0)).collect();
        for (name, e, runs) in
            [("full", &ef, rf.iter().map(|(_, r)| *r).collect::<Vec<_>>()), ("reduced", &er, rr.iter().map(|(_, r)| *r).collect())]
        {
            println!(
                "{:<10} {:<8} {:>10.6} {:>10.6} {:>10.6}   {}/{}/{}/{}, {}/{}/{}/{} (ode23-f min step {:.2e} s, rejected {})",
                format!("{plane:?}"),
                name,
                e[0],
                e[1],
                e[2],
                runs[0].steps,
                runs[1].steps,
                runs[2].steps,
                runs[3].steps,
                runs[0].evaluations,
                runs[1].evaluations,
                runs[2].evaluations,
                runs[3].evaluations,
                runs[0].min_step_s,
                runs[0].rejected
            );
            assert!(runs.iter().all(|r| !r.fell), "{name} {plane:?}: {runs:?}");
            let ratio = e[0].max(e[1]) / e[0].min(e[1]);
            assert!(ratio < 3.0, "{name} {plane:?}: ode23-c {} vs euler-f {}", e[0], e[1]);
            assert!(e[2] > e[0] && e[2] > e[1], "{name} {plane:?}: euler-c {} not worst", e[2]);
        }
    }
}
