//! gaitflow-blocks: the walking-control stack of a LOLA-class biped and its simulated robot, one block per file (see DESIGN.md for the catalogue).

use gaitflow_framework::Registry;

pub mod adaptation;
pub mod estimation;
pub mod global;
pub mod local;
pub mod model;
pub mod obstacles;
pub mod prediction;
pub mod signals;
pub mod sim;
pub mod viz;

/// Registers this crate's block kinds and signal types.
pub fn register(r: &mut Registry) {
    signals::register(r);
    global::register(r);
    local::register(r);
    prediction::register(r);
    obstacles::register(r);
    estimation::register(r);
    adaptation::register(r);
    viz::register(r);
    r.add::<sim::robot::SimulatedRobot>().add::<sim::monitor::WalkingMonitor>();
    r.add::<local::wrench_array::FootWrenchesFromArray>();
    r.add::<local::wrench_to_array::FootWrenchesToArray>();
}
