//! Generic blocks every control engineer expects. One block per file.

use crate::registry::Registry;

pub mod gain;

pub use gain::Gain;

#[cfg(test)]
pub(crate) use crate::testing;

/// Registers the generic blocks and the basic signal types.
pub fn register(r: &mut Registry) {
    r.add_signal::<f64>().add_signal::<bool>().add_signal::<i64>().add_signal::<u64>().add_signal::<u32>();
    r.add_signal::<crate::port::EventCell<()>>().add_signal::<crate::port::EventCell<f64>>();
    r.add::<Gain>();
    r.add_signal::<nalgebra::Vector2<f64>>().add_signal::<nalgebra::Vector3<f64>>().add_signal::<nalgebra::Vector6<f64>>();
}
