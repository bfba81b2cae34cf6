//! gaitflow-hw: EtherCAT and CAN I/O blocks and their test doubles.
//!
//! - [`can`]: CAN transports (in-memory, cannelloni/UDP, SocketCAN), DBC decoding, and the
//!   sensor blocks `CanImu` and `CanFootSensors`.
//! - [`ethercat`]: the `EthercatBus` block (CiA 402 drives over ethercrab), the virtual
//!   EtherCAT segment with simulated drives, and the raw-socket link.

pub mod can;
pub mod ethercat;

use gaitflow_framework::Registry;

/// Registers this crate's block kinds and signal types.
pub fn register(r: &mut Registry) {
    r.add::<can::CanImu>();
    r.add::<can::CanFootSensors>();
    r.add::<can::SimCanGateway>();
    r.add::<ethercat::EthercatBus>();
    r.add_signal::<[u8; 24]>();
    r.add_signal::<nalgebra::SVector<f64, 24>>();
    r.add_signal::<[f64; 12]>();
    r.add_signal::<[bool; 8]>();
}
