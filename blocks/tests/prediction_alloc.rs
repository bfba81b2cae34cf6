//! A prediction allocates nothing once its buffers are sized: sampling the planned motion
//! onto the grid (6.4.1), Algorithm 1, and integrating the full, reduced and LIPM models with
//! Euler and RK23 (thesis 4.3.5), fall detection included.

mod common;
mod prediction_support;

use common::allocations;
use gaitflow_blocks::prediction::{
    FallCriteria, FullModel, IntegratorSetup, Lipm, LipmVariant, ModelParams, Plane, PredictionInput, ReducedModel, Trajectory, init_full,
    init_reduced, predict,
};

#[global_allocator]
static A: common::Counting = common::Counting;

#[test]
fn prediction_allocates_nothing() {
    let m = prediction_support::walking_in_place();
    let horizon = 1.2;
    let mut input = PredictionInput::with_capacity(PredictionInput::grid_len(horizon, 1e-3));
    let mut t4 = Trajectory::<4>::new(1e-3, 1300);
    let mut t6 = Trajectory::<6>::new(1e-3, 1300);
    let mut t2 = Trajectory::<2>::new(1e-3, 1300);
    let fall = FallCriteria::default();
    let mut checksum = 0.0;
    let mut before = 0;
    for round in 0..3 {
        if round == 1 {
            before = allocations();
        }
        for plane in [Plane::Sagittal, Plane::Lateral] {
            let p = ModelParams::for_plane(plane);
            let reduced = ReducedModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
            let full = FullModel::new(p.clone()).unwrap_or_else(|e| panic!("{e}"));
            let lipm = Lipm::new(p.clone(), LipmVariant::PdSaturated).unwrap_or_else(|e| panic!("{e}"));
            input.fill_from(&m, plane, m.t0_s, horizon, 1e-3, p.sole());
            let s0 = input.samples[0];
            for setup in IntegratorSetup::ALL {
                let integ = setup.integrator();
                let (xr, _) = init_reduced(&reduced, &s0, 0.03, 0.1);
                checksum += predict(&reduced.system(&input), xr, input.t0_s, horizon, &integ, &fall, &mut t4).max_abs_inclination_rad;
                let (xf, _) = init_full(&full, &s0, 0.03, 0.1);
                checksum += predict(&full.system(&input), xf, input.t0_s, horizon, &integ, &fall, &mut t6).max_abs_inclination_rad;
                let xl = lipm.initial_state(&s0, 0.03, 0.1);
                checksum += predict(&lipm.system(&input), xl, input.t0_s, horizon, &integ, &fall, &mut t2).max_abs_inclination_rad;
            }
        }
    }
    let n = allocations() - before;
    println!("allocations in two rounds of 24 predictions (after warm-up, model construction included): {n}; checksum {checksum:.6}");
    assert_eq!(n, 0);
}
