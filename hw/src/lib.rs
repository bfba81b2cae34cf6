//! gaitflow-hw: EtherCAT and CAN I/O blocks and their test doubles.

use gaitflow_framework::Registry;

/// Registers this crate's block kinds and signal types.
pub fn register(_r: &mut Registry) {}
