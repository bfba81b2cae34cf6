//! EtherCAT I/O: LOLA's servo drives (ELMO Gold, CiA 402) on an EtherCAT bus cycling at
//! 4 kHz while the controller produces targets at 1 kHz (thesis sections 3.2.2, 3.3.4).
//!
//! - [`cia402`]: the drive profile's state machine (both sides);
//! - [`esc`], [`drive`], [`segment`]: the virtual segment — emulated SubDevice controllers
//!   with simulated CiA 402 drives that answer ethercrab's frames in process;
//! - [`master`]: an ethercrab MainDevice over a frame link (the virtual segment in process,
//!   or a Linux raw socket), run synchronously cycle by cycle;
//! - [`raw`]: the Linux raw-socket link (ethercrab's AF_PACKET `tx_rx_task` on its own
//!   thread) and [`raw::serve_segment`], which puts a virtual segment behind a network
//!   interface (e.g. the far end of a veth pair);
//! - [`bus_block`]: the `EthercatBus` block.
//!
//! Timing: the block runs one bus cycle per step in a 4 kHz rate group of its own (evenly
//! spaced frames in a real-time run) or four per step in the 1 kHz group (burst); see
//! [`bus_block`]. Distributed clocks: SYNC0 configured through ethercrab (see [`master`]),
//! emulated by the virtual segment's ESCs (see [`esc`]).

pub mod bus_block;
pub mod cia402;
pub mod drive;
pub mod esc;
pub mod master;
pub mod raw;
pub mod segment;

pub use bus_block::{BusCore, EthercatBus, EthercatBusParams, LinkParams, TickInputs};
pub use cia402::{DriveState, next_controlword};
pub use drive::{DriveParams, DriveSnapshot, SimDrive};
pub use esc::{DcLine, DcSnapshot, Esc, EscApplication, Identity};
pub use master::{BusError, BusMaster, BusOptions, CycleOutcome, DcOptions, DriveInputs, DriveOutputs, Link, MAX_DRIVES};
pub use segment::{CycleWindow, DriveFault, FaultPlan, SegmentClock, SegmentParams, SharedSegment, VirtualSegment};
