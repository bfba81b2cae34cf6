//! gaitflow-hw: EtherCAT and CAN I/O blocks and their test doubles.
//!
//! - [`can`]: CAN transports (in-memory, cannelloni/UDP, SocketCAN), DBC decoding, and the
//!   sensor blocks `CanImu` and `CanFootSensors`.

pub mod can;
pub mod ethercat;

use gaitflow_framework::Registry;

/// Registers this crate's block kinds and signal types.
pub fn register(r: &mut Registry) {
    r.add::<can::CanImu>();
    r.add::<can::CanFootSensors>();
    r.add_signal::<[f64; 12]>();
    r.add_signal::<[bool; 8]>();
}
