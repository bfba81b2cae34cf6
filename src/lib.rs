//! gaitflow: the umbrella crate. It registers every block kind (the framework's generic
//! blocks, the walking stack and the hardware I/O blocks) and hosts the `gaitflow` CLI.

pub use gaitflow_blocks as blocks;
pub use gaitflow_framework as framework;
pub use gaitflow_hw as hw;

use gaitflow_framework::Registry;

/// A registry with every block kind and signal type this build knows.
pub fn registry() -> Registry {
    let mut r = Registry::with_generic_blocks();
    gaitflow_blocks::register(&mut r);
    gaitflow_hw::register(&mut r);
    r
}
pub mod sweep;
