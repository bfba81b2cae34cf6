//! A crate of your own with one block kind, `Hysteresis`, and a registry that adds it to
//! every kind gaitflow ships (see `src/main.rs` for the CLI binary built on it).

use gaitflow::framework::Registry;

pub mod hysteresis;
pub use hysteresis::Hysteresis;

/// gaitflow's registry plus the block kinds of this crate.
pub fn registry() -> Registry {
    let mut r = gaitflow::registry();
    r.add::<Hysteresis>();
    r
}
