//! SimCanGateway: the sensor side of LOLA's CAN gateway, simulated — it takes the simulated
//! robot's IMU sample and foot sensor readings, ENCODES them with the same DBC files the
//! decoders use (`graphs/can/ivru_imu.dbc`, `graphs/can/foot_sensors.dbc`) and sends the
//! frames onto a CAN transport (normally a named in-memory bus), so that a
//! hardware-in-the-loop graph reads its sensors through [`CanImu`](super::CanImu) and
//! [`CanFootSensors`](super::CanFootSensors) exactly as on the robot (thesis section 3.2.2:
//! IMU and foot sensors "accessed with a CAN-gateway running with 1000 kBd").
//!
//! What goes on the wire (the decoders' contract, see the DBC comments):
//! - IMU (iVRU-style continuous mode, relative ids base+0..3 shifted by `imu_id_offset`):
//!   `IMU_Info` (counter, `Err*` flags from the optional `imu_status` input — bit i = i-th
//!   `Err*` signal, as `CanImu.status` decodes it —, `Aligned` = 1), `IMU_Acc`, `IMU_Rate`,
//!   `IMU_Rpy`; the same u16 sample counter (bytes 0..1) in the four messages of one sample,
//!   +1 per sample, wrapping.
//!   Roll/pitch are reconstructed from the inclinations (3.9)–(3.10) so that `CanImu` decodes
//!   them back: with `R = Rz(ψ) Ry(θ) Rx(φ)`, `φx = asin(R_20) = −θ` and `φy = asin(R_21) =
//!   asin(cos θ sin φ)`, hence `θ = −φx`, `φ = asin(sin φy / cos θ)`; yaw ψ (optional input
//!   `yaw_rad`, default 0) does not enter the inclinations or their rates (row 2 of R does not
//!   depend on ψ). The decoder recomputes the inclination rates from roll/pitch and the body
//!   rates, `φ̇_j = Ṙ_2j / √(1 − R_2j²)`, `Ṙ = R[ω]×`: the same formula the simulated IMU uses,
//!   evaluated at the quantised angles.
//! - Foot boards (`{right}_Force`, `{right}_Torque`, `{right}_Status`, then left; ids shifted by
//!   `foot_id_offset`): forces and moments from the `wrench` input (`[f64; 12]`, right
//!   `Fx Fy Fz Tx Ty Tz` then left — the layout of `CanFootSensors.wrench`), one u16 counter
//!   per board; `Contact1` = the foot's `contact_switch` (the simulated sole has six contact
//!   elements per foot, the board four switches; the controller uses only the per-foot OR,
//!   which `CanFootSensors.contact_switch` reproduces exactly), `Contact2..4` open; `Err*`
//!   flags from the optional `foot_status` input (right bits 0..15, left 16..31, as decoded).
//!
//! Quantisation is real: every value is rounded to its DBC raw step (defaults 1e-4 rad,
//! 2e-4 rad/s, 2e-3 m/s², 0.1 N, 0.01 N·m) and stored as the DBC's i16. A value outside the
//! DBC range is saturated to the range (as a sensor's converter clips), counted in `saturated`
//! and raises `fault` for that tick. A non-finite value is never put on the wire: its message
//! is not sent in that tick (the decoder then sees a counter gap or, if it persists, a
//! timeout) and `fault` is raised.
//!
//! Timing. The simulated sensors already model their own sampling and transport (IMU: 200 Hz
//! sample-and-hold and 2 ms for fusion + CAN + bus cycle; FTS and switches: 1 ms — see
//! `gaitflow-blocks`' `sim::sensors`), so by default the gateway forwards every tick
//! (`imu_period_ticks` = `foot_period_ticks` = 1, counted in the block's own steps, so a
//! faster base rate of the graph — a 4 kHz EtherCAT group — does not change them) and the decoders receive the frames in the
//! same tick: wire the gateway's `sent` output to the decoders' ordering input `after` so the
//! schedule runs robot → gateway → decoders within the tick (without that wire their order
//! within the tick is not specified by the graph and the decoders may read the frames one tick
//! late). With `imu_period_ticks: 5` the gateway re-samples the IMU at the DBC's 5 ms cycle
//! instead (adds up to 4 ms of sample-and-hold on top of the model's; the 1 kHz load is then
//! 4 frames per 5 ms as in the DBC comment). Sending all ten frames every millisecond is about
//! 1.1 ms of a real 1000 kBd bus — fine for the in-memory bus, too much for the real one.
//!
//! Fault injection (tests): `imu_silent_from_s` / `feet_silent_from_s` stop sending the IMU /
//! the foot boards from that time on (a cut cable): the decoders go stale after their timeout.
//!
//! Ports: inputs `inclination_rad` (Vector2, required), `angular_velocity_rad_per_s` (Vector3,
//! required), `acceleration_m_per_s2` (Vector3, required), `yaw_rad` (f64, default 0),
//! `imu_status` (u32, default 0), `wrench` (`[f64; 12]`, required), `contact_switch`
//! (`[bool; 2]`, required), `foot_status` (u32, default 0).
//! Outputs `sent` (u64, cumulative frames sent; also the ordering wire), `saturated` (u64,
//! cumulative saturated values), `fault` (bool: a value saturated or non-finite, or a send
//! failed, in this tick).
//! Params: `transport` (default `InMemory(name: "can0")`), `imu_dbc` (`"can/ivru_imu.dbc"`),
//! `foot_dbc` (`"can/foot_sensors.dbc"`, both relative to the graph file's folder),
//! `imu_id_offset` (0), `foot_id_offset` (0), `right` (`"FootR"`), `left` (`"FootL"`),
//! `imu_period_ticks` (1), `foot_period_ticks` (1), `imu_silent_from_s`,
//! `feet_silent_from_s` (none). Building fails with the reason if a DBC lacks a message or
//! signal the decoders need. `step` is allocation-free (preallocated value buffers).

use super::dbc::{CanDatabase, DbcError, MessageSpec};
use super::frame::{CanFrame, CanId};
use super::transport::{CanError, CanTransport, DeferredTransport, TransportParams};
use gaitflow_framework::prelude::*;
use nalgebra::{Vector2, Vector3};

/// Params of [`SimCanGateway`] (see the module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimCanGatewayParams {
    pub transport: TransportParams,
    pub imu_dbc: String,
    pub foot_dbc: String,
    pub imu_id_offset: u32,
    pub foot_id_offset: u32,
    pub right: String,
    pub left: String,
    /// The IMU sample set is sent every this many steps of the block (1: every step).
    pub imu_period_ticks: u64,
    /// The foot boards' messages are sent every this many steps of the block.
    pub foot_period_ticks: u64,
    /// Fault injection: no IMU frame is sent from this time on, s.
    pub imu_silent_from_s: Option<f64>,
    /// Fault injection: no foot-board frame is sent from this time on, s.
    pub feet_silent_from_s: Option<f64>,
}

impl Default for SimCanGatewayParams {
    fn default() -> Self {
        SimCanGatewayParams {
            transport: TransportParams::default(),
            imu_dbc: "can/ivru_imu.dbc".into(),
            foot_dbc: "can/foot_sensors.dbc".into(),
            imu_id_offset: 0,
            foot_id_offset: 0,
            right: "FootR".into(),
            left: "FootL".into(),
            imu_period_ticks: 1,
            foot_period_ticks: 1,
            imu_silent_from_s: None,
            feet_silent_from_s: None,
        }
    }
}

/// One message the gateway encodes: spec, bus id, value buffer and its counter signal.
#[derive(Clone, Debug)]
pub struct OutgoingMessage {
    pub spec: MessageSpec,
    pub id: CanId,
    counter: usize,
    values: Vec<f64>,
}

/// What went wrong while filling one message.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct EncodeCounts {
    /// Values clipped to their DBC range.
    pub saturated: u64,
    /// Messages not sent because a value was not finite (or did not encode).
    pub dropped: u64,
}

impl OutgoingMessage {
    /// Message `name` of `db` with its `Counter` signal, id shifted by `id_offset`.
    pub fn new(db: &CanDatabase, name: &str, id_offset: u32) -> Result<Self, DbcError> {
        let spec = db.message(name)?.clone();
        let counter = spec.require_signal("Counter")?;
        let id = spec
            .id
            .offset(id_offset)
            .ok_or_else(|| DbcError(format!("message {name:?}: id {} + offset {id_offset} is out of range", spec.id)))?;
        let values = vec![0.0; spec.signals.len()];
        Ok(OutgoingMessage { spec, id, counter, values })
    }

    /// Index of signal `name` (the error names the message and lists its signals).
    pub fn signal(&self, name: &str) -> Result<usize, DbcError> {
        self.spec.require_signal(name)
    }

    /// Indices of the signals whose names start with `prefix`, in DBC order.
    pub fn signals_with_prefix(&self, prefix: &str) -> Vec<usize> {
        self.spec.signals.iter().enumerate().filter(|(_, s)| s.name.starts_with(prefix)).map(|(i, _)| i).collect()
    }

    /// Sets signal `i` to physical value `v`, saturated to the DBC range. Returns false if
    /// `v` is not finite (the message must not be sent).
    fn put(&mut self, i: usize, v: f64, counts: &mut EncodeCounts) -> bool {
        if !v.is_finite() {
            return false;
        }
        let s = &self.spec.signals[i];
        let mut x = v;
        if s.has_range() && !s.in_range(v) {
            x = v.clamp(s.min, s.max);
            counts.saturated += 1;
        }
        self.values[i] = x;
        true
    }

    /// Encodes the buffered values with `counter` into a frame (`None`: did not encode).
    fn frame(&mut self, counter: u16) -> Option<CanFrame> {
        self.values[self.counter] = f64::from(counter);
        let mut data = [0u8; 8];
        self.spec.encode_into(&self.values, &mut data).ok()?;
        Some(CanFrame::from_array(self.id, data, self.spec.size))
    }
}

/// One IMU sample as the gateway takes it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ImuSample {
    pub inclination_rad: Vector2<f64>,
    pub angular_velocity_rad_per_s: Vector3<f64>,
    pub acceleration_m_per_s2: Vector3<f64>,
    pub yaw_rad: f64,
    /// Bit i: the i-th `Err*` flag of `IMU_Info`.
    pub status: u32,
}

/// Roll and pitch `[φ, θ]` whose inclinations (3.9)–(3.10) are `incl = [φx, φy]` (see the
/// module doc); `None` if not finite.
pub fn roll_pitch_from_inclinations(incl: &Vector2<f64>) -> Option<[f64; 2]> {
    let pitch = -incl.x;
    let c = pitch.cos();
    if !(incl.iter().all(|v| v.is_finite()) && c > 1e-9) {
        return None;
    }
    let roll = (incl.y.sin() / c).clamp(-1.0, 1.0).asin();
    Some([roll, pitch])
}

/// The IMU side: four messages and their sample counter (plain Rust, no framework types).
#[derive(Clone, Debug)]
pub struct ImuEncoder {
    msgs: [OutgoingMessage; 4],
    idx: [[usize; 3]; 4],
    err_flags: Vec<usize>,
    aligned: Option<usize>,
    counter: u16,
}

impl ImuEncoder {
    pub fn new(db: &CanDatabase, id_offset: u32) -> Result<Self, DbcError> {
        let m = |n| OutgoingMessage::new(db, n, id_offset);
        let msgs = [m("IMU_Info")?, m("IMU_Acc")?, m("IMU_Rate")?, m("IMU_Rpy")?];
        let three = |k: usize, n: [&str; 3]| -> Result<[usize; 3], DbcError> {
            Ok([msgs[k].signal(n[0])?, msgs[k].signal(n[1])?, msgs[k].signal(n[2])?])
        };
        let idx =
            [[0; 3], three(1, ["AccX", "AccY", "AccZ"])?, three(2, ["RateX", "RateY", "RateZ"])?, three(3, ["Roll", "Pitch", "Yaw"])?];
        let err_flags = msgs[0].signals_with_prefix("Err");
        if err_flags.len() > 32 {
            return Err(DbcError(format!("IMU_Info has {} Err* flags, at most 32 are supported", err_flags.len())));
        }
        let aligned = msgs[0].spec.signal("Aligned");
        Ok(ImuEncoder { msgs, idx, err_flags, aligned, counter: 0 })
    }

    /// Encodes one sample into up to four frames (`out`), in the order info, acc, rate, rpy;
    /// returns how many were written. A message with a non-finite value is left out.
    pub fn encode(&mut self, s: &ImuSample, out: &mut [CanFrame; 4], counts: &mut EncodeCounts) -> usize {
        let rp = roll_pitch_from_inclinations(&s.inclination_rad);
        let counter = self.counter;
        self.counter = self.counter.wrapping_add(1);
        let mut n = 0;
        for k in 0..4 {
            let ok = match k {
                0 => {
                    for (bit, &i) in self.err_flags.iter().enumerate() {
                        self.msgs[0].values[i] = f64::from((s.status >> bit) & 1);
                    }
                    if let Some(i) = self.aligned {
                        self.msgs[0].values[i] = 1.0;
                    }
                    true
                }
                _ => {
                    let v = match k {
                        1 => [s.acceleration_m_per_s2.x, s.acceleration_m_per_s2.y, s.acceleration_m_per_s2.z],
                        2 => [s.angular_velocity_rad_per_s.x, s.angular_velocity_rad_per_s.y, s.angular_velocity_rad_per_s.z],
                        _ => match rp {
                            Some([r, p]) => [r, p, s.yaw_rad],
                            None => [f64::NAN; 3],
                        },
                    };
                    let [a, b, c] = self.idx[k];
                    let m = &mut self.msgs[k];
                    m.put(a, v[0], counts) & m.put(b, v[1], counts) & m.put(c, v[2], counts)
                }
            };
            match ok.then(|| self.msgs[k].frame(counter)).flatten() {
                Some(f) => {
                    out[n] = f;
                    n += 1;
                }
                None => counts.dropped += 1,
            }
        }
        n
    }

    pub fn reset(&mut self) {
        self.counter = 0;
    }
}

/// The foot boards' side: six messages, one counter per board.
#[derive(Clone, Debug)]
pub struct FootEncoder {
    /// `[R force, R torque, R status, L force, L torque, L status]`.
    msgs: [OutgoingMessage; 6],
    idx: [[usize; 3]; 6],
    contacts: [Vec<usize>; 2],
    err_flags: [Vec<usize>; 2],
    counter: [u16; 2],
}

impl FootEncoder {
    pub fn new(db: &CanDatabase, prefixes: [&str; 2], id_offset: u32) -> Result<Self, DbcError> {
        let m = |p: &str, s: &str| OutgoingMessage::new(db, &format!("{p}_{s}"), id_offset);
        let [r, l] = prefixes;
        let msgs = [m(r, "Force")?, m(r, "Torque")?, m(r, "Status")?, m(l, "Force")?, m(l, "Torque")?, m(l, "Status")?];
        let three = |k: usize, n: [&str; 3]| -> Result<[usize; 3], DbcError> {
            Ok([msgs[k].signal(n[0])?, msgs[k].signal(n[1])?, msgs[k].signal(n[2])?])
        };
        let (f, t) = (["Fx", "Fy", "Fz"], ["Tx", "Ty", "Tz"]);
        let idx = [three(0, f)?, three(1, t)?, [0; 3], three(3, f)?, three(4, t)?, [0; 3]];
        let contacts = [msgs[2].signals_with_prefix("Contact"), msgs[5].signals_with_prefix("Contact")];
        let err_flags = [msgs[2].signals_with_prefix("Err"), msgs[5].signals_with_prefix("Err")];
        for foot in 0..2 {
            if contacts[foot].is_empty() {
                return Err(DbcError(format!("{}_Status has no Contact* signal", prefixes[foot])));
            }
            if err_flags[foot].len() > 16 {
                return Err(DbcError(format!(
                    "{}_Status has {} Err* flags, at most 16 are supported",
                    prefixes[foot],
                    err_flags[foot].len()
                )));
            }
        }
        Ok(FootEncoder { msgs, idx, contacts, err_flags, counter: [0; 2] })
    }

    /// Encodes both boards' readings into up to six frames (board order right, left; per board
    /// force, torque, status); returns how many were written.
    pub fn encode(
        &mut self,
        wrench: &[f64; 12],
        switch: [bool; 2],
        status: u32,
        out: &mut [CanFrame; 6],
        counts: &mut EncodeCounts,
    ) -> usize {
        let mut n = 0;
        for (foot, &closed) in switch.iter().enumerate() {
            let counter = self.counter[foot];
            self.counter[foot] = counter.wrapping_add(1);
            for part in 0..3 {
                let k = 3 * foot + part;
                let ok = if part == 2 {
                    for (j, &i) in self.contacts[foot].iter().enumerate() {
                        self.msgs[k].values[i] = if j == 0 && closed { 1.0 } else { 0.0 };
                    }
                    let bits = status >> (16 * foot);
                    for (bit, &i) in self.err_flags[foot].iter().enumerate() {
                        self.msgs[k].values[i] = f64::from((bits >> bit) & 1);
                    }
                    true
                } else {
                    let base = 6 * foot + 3 * part;
                    let [a, b, c] = self.idx[k];
                    let m = &mut self.msgs[k];
                    m.put(a, wrench[base], counts) & m.put(b, wrench[base + 1], counts) & m.put(c, wrench[base + 2], counts)
                };
                match ok.then(|| self.msgs[k].frame(counter)).flatten() {
                    Some(f) => {
                        out[n] = f;
                        n += 1;
                    }
                    None => counts.dropped += 1,
                }
            }
        }
        n
    }

    pub fn reset(&mut self) {
        self.counter = [0; 2];
    }
}

/// The gateway block (ports in the module doc).
pub struct SimCanGateway {
    imu: ImuEncoder,
    feet: FootEncoder,
    transport: DeferredTransport,
    imu_period: u64,
    foot_period: u64,
    /// The block's own period in base ticks (the send periods count the block's steps).
    own_period: u64,
    imu_silent_from: Option<u64>,
    feet_silent_from: Option<u64>,
    frames: [CanFrame; 10],
    sent: u64,
    saturated: u64,
    dropped: u64,
    send_errors: u64,
    last_error: Option<CanError>,
    incl: In<Vector2<f64>>,
    gyro: In<Vector3<f64>>,
    acc: In<Vector3<f64>>,
    yaw: In<f64>,
    imu_status: In<u32>,
    wrench: In<[f64; 12]>,
    switch: In<[bool; 2]>,
    foot_status: In<u32>,
    o_sent: Out<u64>,
    o_saturated: Out<u64>,
    o_fault: Out<bool>,
}

fn silent_tick(what: &str, t: Option<f64>, hz: u32) -> Result<Option<u64>, String> {
    match t {
        None => Ok(None),
        Some(t) if t.is_finite() && t >= 0.0 => Ok(Some((t * f64::from(hz)).round() as u64)),
        Some(t) => Err(format!("{what} must be finite and >= 0, found {t}")),
    }
}

impl BlockKind for SimCanGateway {
    const KIND: &'static str = "SimCanGateway";
    const SOURCE: &'static str = include_str!("sim_gateway.rs");
    type Params = SimCanGatewayParams;

    fn build(p: SimCanGatewayParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.imu_period_ticks == 0 || p.foot_period_ticks == 0 {
            return Err(format!(
                "imu_period_ticks and foot_period_ticks must be at least 1, found {} and {}",
                p.imu_period_ticks, p.foot_period_ticks
            ));
        }
        let imu_db = CanDatabase::load(&b.path(&p.imu_dbc)).map_err(|e| e.to_string())?;
        let foot_db = CanDatabase::load(&b.path(&p.foot_dbc)).map_err(|e| e.to_string())?;
        let imu = ImuEncoder::new(&imu_db, p.imu_id_offset).map_err(|e| format!("{}: {e}", p.imu_dbc))?;
        let feet = FootEncoder::new(&foot_db, [&p.right, &p.left], p.foot_id_offset).map_err(|e| format!("{}: {e}", p.foot_dbc))?;
        let hz = b.base_rate_hz;
        let imu_silent_from = silent_tick("imu_silent_from_s", p.imu_silent_from_s, hz)?;
        let feet_silent_from = silent_tick("feet_silent_from_s", p.feet_silent_from_s, hz)?;
        let transport = DeferredTransport::new(p.transport.clone()).map_err(|e| format!("transport: {e}"))?;
        let blank = CanFrame::from_array(CanId::Standard(0), [0; 8], 0);
        Ok(SimCanGateway {
            imu,
            feet,
            transport,
            imu_period: p.imu_period_ticks,
            foot_period: p.foot_period_ticks,
            own_period: b.period_s.map_or(1, |s| ((s * f64::from(hz)).round() as u64).max(1)),
            imu_silent_from,
            feet_silent_from,
            frames: [blank; 10],
            sent: 0,
            saturated: 0,
            dropped: 0,
            send_errors: 0,
            last_error: None,
            incl: b.input("inclination_rad", "IMU inclination [φx, φy] (3.9)-(3.10), rad"),
            gyro: b.input("angular_velocity_rad_per_s", "IMU angular velocity (IMU axes), rad/s"),
            acc: b.input("acceleration_m_per_s2", "IMU specific force (IMU axes), m/s²"),
            yaw: b.input_or("yaw_rad", 0.0, "IMU yaw, rad (does not enter the inclinations; default 0)"),
            imu_status: b.input_or("imu_status", 0u32, "IMU_Info Err* flags to send (bit i = i-th flag; default 0)"),
            wrench: b.input("wrench", "foot wrenches [right Fx Fy Fz Tx Ty Tz, left ...], N and N·m"),
            switch: b.input("contact_switch", "per foot contact switch [right, left] (sent as Contact1)"),
            foot_status: b.input_or("foot_status", 0u32, "foot boards' Err* flags to send (right bits 0..15, left 16..31)"),
            o_sent: b.output("sent", "cumulative frames sent (wire to the decoders' `after` to order them after the gateway)"),
            o_saturated: b.output("saturated", "cumulative values clipped to their DBC range"),
            o_fault: b.output("fault", "in this tick: a value saturated or not finite (message not sent), or a send failed"),
        })
    }
}

impl Block for SimCanGateway {
    /// Opens the transport (a socket) before the run's first release.
    fn prepare(&mut self) -> Result<(), Fault> {
        self.transport.open().map_err(|e| Fault::new(format!("transport: {e}")))
    }

    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let tick = cx.tick();
        let mut counts = EncodeCounts::default();
        let mut n = 0;
        let live = |from: Option<u64>| from.is_none_or(|t| tick < t);
        let step = tick / self.own_period;
        if step.is_multiple_of(self.imu_period) && live(self.imu_silent_from) {
            let s = ImuSample {
                inclination_rad: *cx.get(&self.incl),
                angular_velocity_rad_per_s: *cx.get(&self.gyro),
                acceleration_m_per_s2: *cx.get(&self.acc),
                yaw_rad: *cx.get(&self.yaw),
                status: *cx.get(&self.imu_status),
            };
            let out = self.frames.first_chunk_mut::<4>().ok_or_else(|| Fault::new("frame buffer"))?;
            n += self.imu.encode(&s, out, &mut counts);
        }
        if step.is_multiple_of(self.foot_period) && live(self.feet_silent_from) {
            let (w, sw, st) = (*cx.get(&self.wrench), *cx.get(&self.switch), *cx.get(&self.foot_status));
            let out = self.frames[n..].first_chunk_mut::<6>().ok_or_else(|| Fault::new("frame buffer"))?;
            n += self.feet.encode(&w, sw, st, out, &mut counts);
        }
        let mut send_failed = false;
        if n > 0 {
            match self.transport.send_all(&self.frames[..n]) {
                Ok(()) => self.sent += n as u64,
                Err(e) => {
                    self.send_errors += 1;
                    self.last_error = Some(e);
                    send_failed = true;
                }
            }
        }
        self.saturated += counts.saturated;
        self.dropped += counts.dropped;
        cx.set(&self.o_sent, self.sent);
        cx.set(&self.o_saturated, self.saturated);
        cx.set(&self.o_fault, send_failed || counts != EncodeCounts::default());
        Ok(())
    }

    fn reset(&mut self) {
        self.imu.reset();
        self.feet.reset();
        self.sent = 0;
        self.saturated = 0;
        self.dropped = 0;
        self.send_errors = 0;
        self.last_error = None;
    }

    fn summary(&self) -> Option<String> {
        let mut s = format!(
            "{}: {} frames sent, {} values saturated, {} messages not sent (non-finite value), {} send errors",
            self.transport.describe(),
            self.sent,
            self.saturated,
            self.dropped,
            self.send_errors
        );
        if let Some(e) = &self.last_error {
            s.push_str(&format!(" (last: {e})"));
        }
        Some(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::{FootDecoder, ImuDecoder};

    fn db(name: &str) -> CanDatabase {
        let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../graphs/can").join(name);
        CanDatabase::load(&p).unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn imu_sample_round_trips_through_the_decoder_within_half_a_raw_step() {
        let mut enc = ImuEncoder::new(&db("ivru_imu.dbc"), 0).unwrap();
        let mut dec = ImuDecoder::new(&db("ivru_imu.dbc"), 0, 11).unwrap();
        let s = ImuSample {
            inclination_rad: Vector2::new(-0.0321, 0.0173),
            angular_velocity_rad_per_s: Vector3::new(0.1234, -0.0456, 0.0078),
            acceleration_m_per_s2: Vector3::new(0.31, -0.12, 9.8123),
            yaw_rad: 0.25,
            status: 0b0100,
        };
        let blank = CanFrame::from_array(CanId::Standard(0), [0; 8], 0);
        let mut out = [blank; 4];
        let mut c = EncodeCounts::default();
        for tick in 0..3u64 {
            assert_eq!(enc.encode(&s, &mut out, &mut c), 4);
            for f in &out {
                assert!(dec.handle(f, tick));
            }
        }
        assert_eq!(c, EncodeCounts::default());
        assert_eq!(dec.errors.total(), 0, "counters in sequence: {:?}", dec.errors);
        assert!(!dec.stale(2));
        let r = dec.reading();
        // DBC raw steps: 1e-4 rad, 2e-4 rad/s, 2e-3 m/s² → errors ≤ half a step (angles: the
        // roll/pitch steps map ~1:1 onto the inclinations near upright).
        assert!((r.inclination_rad - s.inclination_rad).amax() < 0.6e-4, "{} vs {}", r.inclination_rad, s.inclination_rad);
        assert!((r.angular_velocity_rad_per_s - s.angular_velocity_rad_per_s).amax() <= 1e-4 + 1e-12);
        assert!((r.acceleration_m_per_s2 - s.acceleration_m_per_s2).amax() <= 1e-3 + 1e-12);
        assert!((r.rpy_rad.z - 0.25).abs() <= 0.5e-4 + 1e-12);
        assert_eq!(r.status, 0b0100, "ErrFusion set");
        // The inclination rate CanImu recomputes equals J(φ) ω of the simulated IMU to
        // quantisation: with upright-ish angles J ≈ [[0, −1, 0], [1, 0, 0]].
        assert!((r.inclination_rate_rad_per_s.x + s.angular_velocity_rad_per_s.y).abs() < 2e-3, "{}", r.inclination_rate_rad_per_s);
        assert!((r.inclination_rate_rad_per_s.y - s.angular_velocity_rad_per_s.x).abs() < 2e-3, "{}", r.inclination_rate_rad_per_s);
    }

    #[test]
    fn foot_readings_round_trip_saturate_and_never_send_nan() {
        let d = db("foot_sensors.dbc");
        let mut enc = FootEncoder::new(&d, ["FootR", "FootL"], 0).unwrap();
        let mut dec = FootDecoder::new(&d, ["FootR", "FootL"], 0, 3).unwrap();
        let mut w = [12.34, -5.67, 401.26, 1.234, -2.345, 0.056, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0];
        let blank = CanFrame::from_array(CanId::Standard(0), [0; 8], 0);
        let mut out = [blank; 6];
        let mut c = EncodeCounts::default();
        assert_eq!(enc.encode(&w, [true, false], 1 << 17, &mut out, &mut c), 6);
        for f in &out {
            dec.handle(f, 0);
        }
        let r = dec.reading();
        for (i, (got, want)) in r.wrench.iter().zip(&w).enumerate() {
            let step = if i % 6 < 3 { 0.1 } else { 0.01 };
            assert!((got - want).abs() <= 0.5 * step + 1e-9, "{i}: {got} vs {want}");
        }
        assert_eq!(r.contact_switch(), [true, false]);
        assert_eq!(r.status, 1 << 17, "left ErrOverload");
        // 5000 N exceeds the ±3276.7 N range: clipped and counted; NaN: the message is dropped.
        w[2] = 5000.0;
        w[9] = f64::NAN;
        assert_eq!(enc.encode(&w, [true, true], 0, &mut out, &mut c), 5);
        assert_eq!(c, EncodeCounts { saturated: 1, dropped: 1 });
        for f in &out[..5] {
            dec.handle(f, 1);
        }
        assert!((dec.reading().wrench[2] - 3276.7).abs() < 1e-9);
        assert!((dec.reading().wrench[9]).abs() < 1e-12, "left torque held at its last value (0)");
        assert_eq!(dec.errors.total(), 0);
    }

    #[test]
    fn roll_pitch_inverts_the_inclinations() {
        let incl = Vector2::new(0.2, -0.3);
        let [r, p] = roll_pitch_from_inclinations(&incl).unwrap();
        let back = crate::can::inclinations_from_rpy(&Vector3::new(r, p, 1.1));
        assert!((back - incl).amax() < 1e-12, "{back}");
        assert!(roll_pitch_from_inclinations(&Vector2::new(f64::NAN, 0.0)).is_none());
    }
}
