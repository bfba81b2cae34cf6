//! CAN I/O: frames, transports, DBC decoding and the sensor blocks of LOLA's CAN gateway.
//!
//! On LOLA the IMU (iMAR iVRU-FC-C167) and the two foot sensor boards (6-axis force/torque
//! sensor and contact switches per foot, read by a Cortex-M4 board) are "accessed with a
//! CAN-gateway running with 1000 kBd" (thesis section 3.2.2). This module provides
//!
//! - [`CanFrame`]/[`CanId`]: classic CAN frames (≤ 8 bytes, 11/29-bit ids);
//! - [`CanTransport`] with [`InMemoryBus`] (deterministic test double), [`UdpTransport`]
//!   (cannelloni v2 over UDP) and [`SocketCanTransport`] (Linux), selected by
//!   [`TransportParams`];
//! - [`CanDatabase`]: DBC files (parsed by `can-dbc`) compiled into allocation-free
//!   decoders/encoders;
//! - [`MessageMonitor`]: per-message timeout and sample-counter gap detection;
//! - the plain decoders [`ImuDecoder`] and [`FootDecoder`] and their blocks [`CanImu`] and
//!   [`CanFootSensors`], and their simulated counterpart [`SimCanGateway`] (encodes the
//!   simulated robot's sensors onto a bus for hardware-in-the-loop runs). The DBC layouts they expect are in `graphs/can/*.dbc`.

pub mod dbc;
pub mod foot;
pub mod foot_block;
pub mod frame;
pub mod imu;
pub mod imu_block;
pub mod memory;
pub mod monitor;
pub mod sim_gateway;
pub mod socketcan;
pub mod transport;
pub mod udp;

pub use dbc::{ByteOrder, CanDatabase, DbcError, DecodeError, DecodeStatus, EncodeError, MessageSpec, Mux, SignalSpec, ValueKind};
pub use foot::{FootDecoder, FootReading};
pub use foot_block::CanFootSensors;
pub use frame::{CanFrame, CanId};
pub use imu::{ErrorCounts, ImuDecoder, ImuReading, inclination_rates, inclinations_from_rpy};
pub use imu_block::CanImu;
pub use memory::{InMemoryBus, InMemoryEndpoint};
pub use monitor::{Accepted, CounterCheck, Freshness, MessageMonitor, TrackedMessage};
pub use sim_gateway::{FootEncoder, ImuEncoder, ImuSample, SimCanGateway, roll_pitch_from_inclinations};
pub use socketcan::SocketCanTransport;
pub use transport::{CanError, CanTransport, DeferredTransport, Drained, TransportParams, drain};
pub use udp::{UdpStats, UdpTransport};
