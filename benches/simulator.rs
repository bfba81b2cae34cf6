//! `Simulator::step` (1 ms) of LOLA standing on the floor with the servos holding the zero
//! pose, 12 sole + 18 body contact points (the contact, servo and end-stop laws, re-solve
//! rounds), against the baseline of one bare ABA forward-dynamics solve (no contacts, no
//! implicit terms) at the same state. Prints the ratio and the real-time factor
//! `1 ms / step time` (target ≥ 50×, i.e. a step ≤ 20 µs).

mod util;

use criterion::{Criterion, criterion_group, criterion_main};
use gaitflow_blocks::model::Model;
use gaitflow_blocks::sim::{Aba, Simulator};
use nalgebra::DVector;

fn bench(c: &mut Criterion) {
    let m = Model::from_urdf_file(concat!(env!("CARGO_MANIFEST_DIR"), "/graphs/robots/lola.urdf")).expect("lola.urdf");
    let mut sim = Simulator::lola(m.clone()).expect("simulator");
    // Settle on the floor first, so that the sole points are loaded and sticking.
    for _ in 0..500 {
        sim.step().expect("step");
    }
    let mut fresh = sim.clone();
    let nv = m.nv();
    let q = sim.configuration().clone();
    let nu = sim.velocity().clone();
    let tau = DVector::zeros(nv);
    let mut nudot = DVector::zeros(nv);
    let mut aba = Aba::new(&m);

    let mut g = c.benchmark_group("simulator");
    g.bench_function("aba_forward_dynamics", |b| {
        b.iter_custom(|n| util::timed("aba", n, || aba.forward_dynamics(&m, &q, &nu, &tau, &[], &mut nudot).expect("aba")))
    });
    g.bench_function("step_lola_standing", |b| {
        b.iter_custom(|n| {
            // Restart from the settled state every batch so the run stays a standing robot.
            fresh.clone_from(&sim);
            util::timed("step", n, || fresh.step().expect("step"))
        })
    });
    g.finish();
    std::hint::black_box((&nudot, fresh.configuration()));
    let (aba_ns, step_ns) = (util::mean_ns("aba"), util::mean_ns("step"));
    let active = sim.contacts().iter().filter(|c| c.active).count();
    println!(
        "simulator (LOLA, {nv} DoF, {} contact points, {active} active): bare ABA {:.2} us (baseline), Simulator::step {:.2} us ({:.2}x); real-time factor {:.0}x (1 ms step)",
        sim.contacts().len(),
        aba_ns / 1e3,
        step_ns / 1e3,
        step_ns / aba_ns,
        1e6 / step_ns
    );
}

criterion_group!(benches, bench);
criterion_main!(benches);
