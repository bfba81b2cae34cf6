//! gaitflow: the umbrella crate. It registers every block kind (the framework's generic
//! blocks, the walking stack and the hardware I/O blocks) and hosts the `gaitflow` CLI
//! ([`cli::main`], which a downstream binary calls with its own registry).

pub use gaitflow_blocks as blocks;
pub use gaitflow_framework as framework;
pub use gaitflow_hw as hw;

use gaitflow_framework::Registry;

/// A registry with every block kind and signal type this build knows.
pub fn registry() -> Registry {
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    gaitflow_hw::register(&mut r);
    // EthercatBus.fault_event: every output type of a shipped block is replayable
    // (tests/graphs.rs checks them all).
    r.add_signal::<gaitflow_framework::port::EventCell<u32>>();
    r
}
pub mod cli;
mod font;
pub mod live;
pub mod plot;
mod robot;
pub mod sweep;
pub mod tune;
