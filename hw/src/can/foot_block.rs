//! CanFootSensors: the two foot sensor boards (6-axis force/torque sensor and contact
//! switches per foot, thesis section 3.2.2) read from the CAN gateway and decoded with a DBC
//! file.
//!
//! Each step the block receives up to `max_frames_per_step` frames from its transport and
//! decodes, per foot, `{P}_Force`, `{P}_Torque` and `{P}_Status` with `P` the prefixes `right`
//! and `left` (default `"FootR"`, `"FootL"`; layout, ids and scaling in the DBC file, default
//! `graphs/can/foot_sensors.dbc`; ids shifted by `id_offset`). Frames with other ids are
//! ignored (the bus is shared with the IMU). Wrenches are in sensor axes, as measured.
//!
//! Integrity: a message not received for more than `timeout_s` (default 3 ms at the boards'
//! 1 kHz) makes its foot stale (`foot_stale`, and `stale` if any foot is); outputs then hold
//! the last accepted values, and a board is stale until all three of its messages have
//! arrived once. `fault` is raised while stale, while an `Err*` flag is set, and in a step
//! with a sample-counter gap or repeat, an undecodable or out-of-range frame (dropped; the
//! value is held) or a transport error. `errors` counts those events. Decoding is
//! allocation-free.
//!
//! Outputs: `wrench` (`[f64; 12]`: right `Fx Fy Fz Tx Ty Tz`, then left, N and N·m, sensor
//! axes), `foot_force_z_n` (`[f64; 2]`, `[right, left]`), `contact_switch` (`[bool; 2]`: any
//! contact element of the foot closed, like the simulated robot's port), `contact_elements`
//! (`[bool; 8]`: right 1..4, left 1..4), `status` (u32: right board's `Err*` flags in bits
//! 0..15, left in 16..31), `fault` (bool), `stale` (bool), `foot_stale` (`[bool; 2]`),
//! `errors` (u64, cumulative).
//! Optional input `after` (u64, value unused): an ordering wire — connect the producer of the
//! frames (e.g. `SimCanGateway.sent`) so this block runs after it within the tick and
//! receives its frames in the same tick.
//! Params: `transport` (`InMemory(name: "can0")` (default), `Udp(bind, peer)` — cannelloni
//! v2 — or `SocketCan(interface)`), `dbc` (relative to the graph file's folder, default
//! `"can/foot_sensors.dbc"`), `right` (`"FootR"`), `left` (`"FootL"`), `id_offset` (0), `timeout_s`
//! (0.003), `max_frames_per_step` (64).

use super::dbc::CanDatabase;
use super::foot::FootDecoder;
use super::monitor::timeout_ticks;
use super::transport::{CanError, CanTransport, DeferredTransport, TransportParams, drain};
use gaitflow_framework::prelude::*;

/// Params of [`CanFootSensors`] (see the module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CanFootSensorsParams {
    pub transport: TransportParams,
    /// DBC file, relative to the graph file's folder.
    pub dbc: String,
    /// Message name prefix of the right foot's board.
    pub right: String,
    /// Message name prefix of the left foot's board.
    pub left: String,
    /// Added to every DBC message id.
    pub id_offset: u32,
    /// A message older than this makes its foot stale, s.
    pub timeout_s: f64,
    /// At most this many frames are received per step.
    pub max_frames_per_step: usize,
}

impl Default for CanFootSensorsParams {
    fn default() -> Self {
        CanFootSensorsParams {
            transport: TransportParams::default(),
            dbc: "can/foot_sensors.dbc".into(),
            right: "FootR".into(),
            left: "FootL".into(),
            id_offset: 0,
            timeout_s: 0.003,
            max_frames_per_step: 64,
        }
    }
}

/// The foot sensor block (ports in the module doc).
pub struct CanFootSensors {
    dec: FootDecoder,
    transport: DeferredTransport,
    max_frames: usize,
    frames: u64,
    last_error: Option<CanError>,
    o_wrench: Out<[f64; 12]>,
    o_fz: Out<[f64; 2]>,
    o_switch: Out<[bool; 2]>,
    o_elements: Out<[bool; 8]>,
    o_status: Out<u32>,
    o_fault: Out<bool>,
    o_stale: Out<bool>,
    o_foot_stale: Out<[bool; 2]>,
    o_errors: Out<u64>,
    _after: In<u64>,
}

impl BlockKind for CanFootSensors {
    const KIND: &'static str = "CanFootSensors";
    const SOURCE: &'static str = include_str!("foot_block.rs");
    type Params = CanFootSensorsParams;

    fn build(p: CanFootSensorsParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.max_frames_per_step == 0 {
            return Err("max_frames_per_step must be at least 1".into());
        }
        let ticks = timeout_ticks(p.timeout_s, b.base_rate_hz)?;
        let db = CanDatabase::load(&b.path(&p.dbc)).map_err(|e| e.to_string())?;
        let dec = FootDecoder::new(&db, [&p.right, &p.left], p.id_offset, ticks).map_err(|e| e.to_string())?;
        let transport = DeferredTransport::new(p.transport.clone()).map_err(|e| format!("transport: {e}"))?;
        Ok(CanFootSensors {
            dec,
            transport,
            max_frames: p.max_frames_per_step,
            frames: 0,
            last_error: None,
            o_wrench: b.output("wrench", "foot wrenches [right Fx Fy Fz Tx Ty Tz, left ...], sensor axes, N and N·m"),
            o_fz: b.output("foot_force_z_n", "vertical foot forces [right, left] (sensor z), N"),
            o_switch: b.output("contact_switch", "per foot: any contact element closed [right, left]"),
            o_elements: b.output("contact_elements", "contact elements [right 1..4, left 1..4]"),
            o_status: b.output("status", "Err* flags: right board bits 0..15, left 16..31"),
            o_fault: b.output("fault", "stale, an Err* flag set, or a counter gap / bad frame / transport error in this step"),
            o_stale: b.output("stale", "a foot board timed out or was never received: values are held"),
            o_foot_stale: b.output("foot_stale", "per board [right, left]: stale"),
            o_errors: b.output("errors", "cumulative count of gaps, repeats, bad frames and transport errors"),
            _after: b.input_or(
                "after",
                0u64,
                "ordering only (value unused): wire SimCanGateway.sent here so this block runs after the gateway in the tick",
            ),
        })
    }
}

impl Block for CanFootSensors {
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
        let feet_stale = self.dec.stale_feet(tick);
        let stale = feet_stale[0] || feet_stale[1];
        let r = *self.dec.reading();
        cx.set(&self.o_wrench, r.wrench);
        cx.set(&self.o_fz, r.force_z_n());
        cx.set(&self.o_switch, r.contact_switch());
        cx.set(&self.o_elements, r.contact_elements);
        cx.set(&self.o_status, r.status);
        cx.set(&self.o_fault, stale || event || r.status != 0);
        cx.set(&self.o_stale, stale);
        cx.set(&self.o_foot_stale, feet_stale);
        cx.set(&self.o_errors, self.dec.errors.total());
        Ok(())
    }

    fn reset(&mut self) {
        self.dec.reset();
        self.frames = 0;
        self.last_error = None;
        while let Ok(Some(_)) = self.transport.try_recv() {}
    }

    fn summary(&self) -> Option<String> {
        let last = self.last_error.as_ref().map(|e| e as &dyn std::fmt::Display);
        Some(self.dec.errors.summary(&self.transport.describe(), self.frames, last))
    }
}
