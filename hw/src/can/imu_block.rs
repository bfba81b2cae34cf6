//! CanImu: the upper-body IMU read from the CAN gateway (thesis section 3.2.2: an iMAR
//! iVRU-FC-C167, 200 Hz, "accessed with a CAN-gateway running with 1000 kBd"), decoded with a
//! DBC file into the signals the walking controller takes from the simulated robot.
//!
//! Each step the block receives up to `max_frames_per_step` frames from its transport,
//! decodes the four IMU messages (`IMU_Info`, `IMU_Acc`, `IMU_Rate`, `IMU_Rpy`; layout,
//! identifiers and scaling in the DBC file, default `graphs/can/ivru_imu.dbc`; ids shifted by
//! `id_offset`) and converts roll/pitch/yaw and the body rates to the inclinations
//! `[φx, φy]` (3.9)–(3.10) and their rates (see [`crate::can::imu`]). Frames with other ids
//! are ignored (the bus is shared with the foot boards).
//!
//! Integrity: a message not received for more than `timeout_s` (default 11 ms, two missed
//! 200 Hz samples) makes the IMU `stale`; outputs then hold the last accepted values — a
//! stale IMU never looks fresh, and it is stale until all four messages have arrived once.
//! `fault` is raised while stale, while an `Err*` flag of `IMU_Info` is set, and in a step
//! in which a sample-counter gap or repeat, an undecodable or out-of-range frame (dropped;
//! the value is held) or a transport error occurred. `errors` counts those events.
//! Decoding is allocation-free (preallocated buffers).
//!
//! Outputs: `inclination_rad` (Vector2 `[φx, φy]`, rad), `inclination_rate_rad_per_s`
//! (Vector2), `angular_velocity_rad_per_s` (Vector3, IMU axes), `acceleration_m_per_s2`
//! (Vector3, specific force, IMU axes), `rpy_rad` (Vector3), `status` (u32: bit i = i-th
//! `Err*` flag), `fault` (bool), `stale` (bool), `errors` (u64, cumulative).
//! Optional input `after` (u64, value unused): an ordering wire — connect the producer of the
//! frames (e.g. `SimCanGateway.sent`) so this block runs after it within the tick and
//! receives its frames in the same tick.
//! Params: `transport` (`InMemory(name: "can0")` (default), `Udp(bind: "0.0.0.0:20000",
//! peer: "192.168.0.20:20000")` — cannelloni v2 — or `SocketCan(interface: "can0")`), `dbc`
//! (path relative to the graph file's folder, default `"can/ivru_imu.dbc"`), `id_offset` (0),
//! `timeout_s` (0.011), `max_frames_per_step` (64). Building fails with the reason if the DBC
//! lacks a message or signal or the transport cannot be opened.

use super::dbc::CanDatabase;
use super::imu::ImuDecoder;
use super::monitor::timeout_ticks;
use super::transport::{CanError, CanTransport, DeferredTransport, TransportParams, drain};
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

/// Params of [`CanImu`] (see the module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanImuParams {
    pub transport: TransportParams,
    /// DBC file, relative to the graph file's folder.
    pub dbc: String,
    /// Added to every DBC message id (a second IMU, a different base id).
    pub id_offset: u32,
    /// A message older than this makes the IMU stale, s.
    pub timeout_s: f64,
    /// At most this many frames are received per step.
    pub max_frames_per_step: usize,
}

impl Default for CanImuParams {
    fn default() -> Self {
        CanImuParams {
            transport: TransportParams::default(),
            dbc: "can/ivru_imu.dbc".into(),
            id_offset: 0,
            timeout_s: 0.011,
            max_frames_per_step: 64,
        }
    }
}

/// The IMU block (ports in the module doc).
pub struct CanImu {
    dec: ImuDecoder,
    transport: DeferredTransport,
    max_frames: usize,
    frames: u64,
    last_error: Option<CanError>,
    o_incl: Out<Vector2<f64>>,
    o_incl_rate: Out<Vector2<f64>>,
    o_gyro: Out<Vector3<f64>>,
    o_acc: Out<Vector3<f64>>,
    o_rpy: Out<Vector3<f64>>,
    o_status: Out<u32>,
    o_fault: Out<bool>,
    o_stale: Out<bool>,
    o_errors: Out<u64>,
    _after: In<u64>,
}

impl BlockKind for CanImu {
    const KIND: &'static str = "CanImu";
    const SOURCE: &'static str = include_str!("imu_block.rs");
    type Params = CanImuParams;

    fn build(p: CanImuParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.max_frames_per_step == 0 {
            return Err("max_frames_per_step must be at least 1".into());
        }
        let ticks = timeout_ticks(p.timeout_s, b.base_rate_hz)?;
        let db = CanDatabase::load(&b.path(&p.dbc)).map_err(|e| e.to_string())?;
        let dec = ImuDecoder::new(&db, p.id_offset, ticks).map_err(|e| e.to_string())?;
        let transport = DeferredTransport::new(p.transport.clone()).map_err(|e| format!("transport: {e}"))?;
        Ok(CanImu {
            dec,
            transport,
            max_frames: p.max_frames_per_step,
            frames: 0,
            last_error: None,
            o_incl: b.output("inclination_rad", "IMU inclination [φx, φy] (3.9)-(3.10), rad"),
            o_incl_rate: b.output("inclination_rate_rad_per_s", "IMU inclination rate, rad/s"),
            o_gyro: b.output("angular_velocity_rad_per_s", "IMU angular velocity (IMU axes), rad/s"),
            o_acc: b.output("acceleration_m_per_s2", "IMU specific force (IMU axes), m/s²"),
            o_rpy: b.output("rpy_rad", "IMU roll, pitch, yaw (Z-Y-X), rad"),
            o_status: b.output("status", "IMU_Info Err* flags (bit i = i-th flag in the DBC)"),
            o_fault: b.output("fault", "stale, an Err* flag set, or a counter gap / bad frame / transport error in this step"),
            o_stale: b.output("stale", "a message timed out or was never received: values are held"),
            o_errors: b.output("errors", "cumulative count of gaps, repeats, bad frames and transport errors"),
            _after: b.input_or(
                "after",
                0u64,
                "ordering only (value unused): wire SimCanGateway.sent here so this block runs after the gateway in the tick",
            ),
        })
    }
}

impl Block for CanImu {
    /// Opens the transport (a socket) before the run's first release.
    fn prepare(&mut self) -> Result<(), Fault> {
        self.transport.open().map_err(|e| Fault::new(format!("transport: {e}")))
    }

    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let tick = cx.tick();
        let before = self.dec.errors.total();
        let dec = &mut self.dec;
        let d = drain(&mut self.transport, self.max_frames, |f| {
            dec.handle(f, tick);
        });
        self.frames += d.frames as u64;
        if let Some(e) = d.error {
            self.dec.errors.transport += 1;
            self.last_error = Some(e);
        }
        let event = self.dec.errors.total() != before;
        let stale = self.dec.stale(tick);
        let r = *self.dec.reading();
        cx.set(&self.o_incl, r.inclination_rad);
        cx.set(&self.o_incl_rate, r.inclination_rate_rad_per_s);
        cx.set(&self.o_gyro, r.angular_velocity_rad_per_s);
        cx.set(&self.o_acc, r.acceleration_m_per_s2);
        cx.set(&self.o_rpy, r.rpy_rad);
        cx.set(&self.o_status, r.status);
        cx.set(&self.o_fault, stale || event || r.status != 0);
        cx.set(&self.o_stale, stale);
        cx.set(&self.o_errors, self.dec.errors.total());
        Ok(())
    }

    fn reset(&mut self) {
        self.dec.reset();
        self.frames = 0;
        self.last_error = None;
        // Frames queued before the reset belong to the previous run.
        while let Ok(Some(_)) = self.transport.try_recv() {}
    }

    fn summary(&self) -> Option<String> {
        let last = self.last_error.as_ref().map(|e| e as &dyn std::fmt::Display);
        Some(self.dec.errors.summary(&self.transport.describe(), self.frames, last))
    }
}
