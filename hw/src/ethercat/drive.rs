//! A simulated CiA 402 servo drive: the application behind an emulated ESC in the virtual
//! segment, standing in for one of LOLA's ELMO Gold drives (thesis section 3.2.2).
//!
//! - Object dictionary: identity 0x1018, PDO assignment 0x1C12/0x1C13 and mappings
//!   0x1600/0x1A00 (changeable in PRE-OP, checked against the mappable objects and their
//!   bit lengths), controlword 0x6040, statusword 0x6041, modes 0x6060/0x6061, position
//!   actual 0x6064, following-error window 0x6065, velocity actual 0x606C, current actual
//!   0x6078, target position 0x607A, velocity offset 0x60B1, torque offset 0x60B2,
//!   interpolation period 0x60C2, error code 0x603F, and the sync-manager parameters
//!   0x1C32/0x1C33 (ETG.1020: synchronization type, cycle time, shift time, supported types,
//!   minimum cycle time; type and cycle time writable in PRE-OP only, DC SYNC0 refused by a
//!   drive built without DC support, cycle times below the minimum refused).
//! - The CiA 402 power state machine of [`super::cia402`].
//! - Motor model, first order, the servo model of thesis section 3.3.3: in operation enabled
//!   and CSP the position follows `ṗ = v_off + (p_target − p)/τ` (exact discretisation per
//!   cycle), which gives the tracking error `e = τ θ̇_d` of a ramp with `τ = k_e = 0.005 s`.
//!   In quick stop active the drive holds the position it had when the quick stop began.
//!   Outside operation enabled the motor is not driven and stands still (no load model).
//!   Current actual (‰ of rated) is the torque offset plus `current_per_count` times the
//!   position error — a proxy, not a torque model.
//! - Faults: following error beyond 0x6065 (error code 0x8611), or injected (0x2310); both
//!   pass through fault reaction active into fault and need a fault-reset edge.
//!
//! By default the drive maps only controlword + target position / statusword + position
//! actual; the bus block writes the full CSP mapping over SDO in PRE-OP.

use super::cia402::{DriveState, MODE_CSP, obj, sync_type};
use super::esc::{EscApplication, Identity, abort, al};

/// Mappable objects: (index, bits, in RxPDO?).
const MAPPABLE: [(u16, u8, bool); 11] = [
    (obj::CONTROLWORD, 16, true),
    (obj::MODES_OF_OPERATION, 8, true),
    (obj::TARGET_POSITION, 32, true),
    (obj::VELOCITY_OFFSET, 32, true),
    (obj::TORQUE_OFFSET, 16, true),
    (obj::STATUSWORD, 16, false),
    (obj::MODES_DISPLAY, 8, false),
    (obj::POSITION_ACTUAL, 32, false),
    (obj::VELOCITY_ACTUAL, 32, false),
    (obj::CURRENT_ACTUAL, 16, false),
    (obj::ERROR_CODE, 16, false),
];

/// Parameters of a simulated drive.
#[derive(Debug, Clone, Copy)]
pub struct DriveParams {
    pub identity: Identity,
    /// Application cycle (the bus cycle; the drive runs once per process-data frame), s.
    pub cycle_s: f64,
    /// Position-loop time constant τ, s (thesis 3.3.3: k_e = 0.005 s).
    pub tau_s: f64,
    /// Following-error window (0x6065 default), counts.
    pub following_error_window: u32,
    /// Initial motor position, counts.
    pub initial_position_counts: f64,
    /// Current-actual proxy gain, ‰ per count of position error.
    pub current_per_count: f64,
    /// The drive accepts DC SYNC0 as synchronization type in 0x1C32/0x1C33.
    pub dc_sync: bool,
    /// Minimum cycle time (0x1C32:05), ns.
    pub min_cycle_ns: u32,
}

/// What a drive holds in one sync manager's parameter object (0x1C32 or 0x1C33).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SyncParams {
    /// Synchronization type (sub 1), see [`super::cia402::sync_type`].
    pub sync_type: u16,
    /// Cycle time (sub 2), ns.
    pub cycle_ns: u32,
    /// SDO writes to sub 1 or 2 accepted so far.
    pub writes: u32,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            identity: Identity { vendor_id: 0x0000_009A, product_code: 0x0003_0924, revision: 0x0001_0000, serial: 0 },
            cycle_s: 0.00025,
            tau_s: 0.005,
            following_error_window: 50_000,
            initial_position_counts: 0.0,
            current_per_count: 0.5,
            dc_sync: true,
            min_cycle_ns: 125_000,
        }
    }
}

/// What the drive is doing, for tests and the HIL coupling.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct DriveSnapshot {
    pub state: DriveState,
    pub position_counts: f64,
    pub velocity_counts_per_s: f64,
    pub target_counts: i32,
    pub velocity_offset: i32,
    pub torque_offset: i16,
    pub controlword: u16,
    pub error_code: u16,
    pub cycles: u64,
    /// 0x1C32 (outputs) and 0x1C33 (inputs) as the MainDevice left them.
    pub sync_outputs: SyncParams,
    pub sync_inputs: SyncParams,
}

/// The simulated drive (module doc).
pub struct SimDrive {
    p: DriveParams,
    rx_map: [u32; 8],
    rx_n: u8,
    tx_map: [u32; 8],
    tx_n: u8,
    rx_assign: u16,
    tx_assign: u16,
    mode: i8,
    state: DriveState,
    cw: u16,
    prev_cw: u16,
    target: i32,
    vel_off: i32,
    torque_off: i16,
    pos: f64,
    vel: f64,
    hold: f64,
    error_code: u16,
    fe_window: u32,
    interp: (u8, i8),
    inject_fault: bool,
    external_position: Option<f64>,
    cycles: u64,
    target_log: [i32; 8],
    /// 0x1C32, 0x1C33.
    sync: [SyncParams; 2],
}

fn map_entry(index: u16, bits: u8) -> u32 {
    (u32::from(index) << 16) | u32::from(bits)
}

impl SimDrive {
    pub fn new(p: DriveParams) -> SimDrive {
        let mut rx_map = [0; 8];
        rx_map[0] = map_entry(obj::CONTROLWORD, 16);
        rx_map[1] = map_entry(obj::TARGET_POSITION, 32);
        let mut tx_map = [0; 8];
        tx_map[0] = map_entry(obj::STATUSWORD, 16);
        tx_map[1] = map_entry(obj::POSITION_ACTUAL, 32);
        SimDrive {
            p,
            rx_map,
            rx_n: 2,
            tx_map,
            tx_n: 2,
            rx_assign: obj::RXPDO_MAP,
            tx_assign: obj::TXPDO_MAP,
            mode: 0,
            state: DriveState::NotReadyToSwitchOn,
            cw: 0,
            prev_cw: 0,
            target: p.initial_position_counts.round() as i32,
            vel_off: 0,
            torque_off: 0,
            pos: p.initial_position_counts,
            vel: 0.0,
            hold: p.initial_position_counts,
            error_code: 0,
            fe_window: p.following_error_window,
            interp: (0, 0),
            inject_fault: false,
            external_position: None,
            cycles: 0,
            target_log: [0; 8],
            sync: [
                SyncParams { sync_type: sync_type::SM, ..SyncParams::default() },
                SyncParams { sync_type: sync_type::SM2_EVENT, ..SyncParams::default() },
            ],
        }
    }

    /// Makes the drive fault in its next cycle (error code 0x2310, overcurrent).
    pub fn inject_fault(&mut self) {
        self.inject_fault = true;
    }

    /// Hardware-in-the-loop: the motor position comes from outside (a simulated robot) in
    /// the next cycles instead of the first-order model; `None` returns to the model.
    pub fn set_external_position(&mut self, counts: Option<f64>) {
        self.external_position = counts;
    }

    /// The target positions of the last 8 cycles, oldest first.
    pub fn target_history(&self) -> [i32; 8] {
        let mut h = [0; 8];
        for (k, v) in h.iter_mut().enumerate() {
            *v = self.target_log[(self.cycles as usize + k) % 8];
        }
        h
    }

    pub fn snapshot(&self) -> DriveSnapshot {
        DriveSnapshot {
            state: self.state,
            position_counts: self.pos,
            velocity_counts_per_s: self.vel,
            target_counts: self.target,
            velocity_offset: self.vel_off,
            torque_offset: self.torque_off,
            controlword: self.cw,
            error_code: self.error_code,
            cycles: self.cycles,
            sync_outputs: self.sync[0],
            sync_inputs: self.sync[1],
        }
    }

    fn statusword(&self) -> u16 {
        let mut sw = self.state.statusword_bits() | 0x0200; // remote
        let err = f64::from(self.target) - self.pos;
        if err.abs() < 10.0 {
            sw |= 0x0400; // target reached
        }
        if self.state == DriveState::OperationEnabled && self.mode == MODE_CSP {
            sw |= 0x1000; // drive follows the target
        }
        if self.error_code == 0x8611 {
            sw |= 0x2000; // following error
        }
        sw
    }

    fn read_obj(&self, index: u16) -> Option<(i64, u8)> {
        Some(match index {
            obj::CONTROLWORD => (i64::from(self.cw), 16),
            obj::STATUSWORD => (i64::from(self.statusword()), 16),
            obj::MODES_OF_OPERATION => (i64::from(self.mode), 8),
            obj::MODES_DISPLAY => (i64::from(if self.mode == MODE_CSP { self.mode } else { 0 }), 8),
            obj::POSITION_ACTUAL => (self.pos.round() as i32 as i64, 32),
            obj::VELOCITY_ACTUAL => (self.vel.round() as i32 as i64, 32),
            obj::CURRENT_ACTUAL => {
                let i = f64::from(self.torque_off) + self.p.current_per_count * (f64::from(self.target) - self.pos);
                (i.clamp(-3000.0, 3000.0).round() as i64, 16)
            }
            obj::TARGET_POSITION => (i64::from(self.target), 32),
            obj::VELOCITY_OFFSET => (i64::from(self.vel_off), 32),
            obj::TORQUE_OFFSET => (i64::from(self.torque_off), 16),
            obj::ERROR_CODE => (i64::from(self.error_code), 16),
            obj::FOLLOWING_ERROR_WINDOW => (i64::from(self.fe_window), 32),
            _ => return None,
        })
    }

    fn write_obj(&mut self, index: u16, v: i64) {
        match index {
            obj::CONTROLWORD => self.cw = v as u16,
            obj::MODES_OF_OPERATION => self.mode = v as i8,
            obj::TARGET_POSITION => self.target = v as i32,
            obj::VELOCITY_OFFSET => self.vel_off = v as i32,
            obj::TORQUE_OFFSET => self.torque_off = v as i16,
            _ => {}
        }
    }

    fn map_bytes(map: &[u32], n: u8) -> u16 {
        map[..usize::from(n)].iter().map(|e| u16::from((e & 0xFF) as u8)).sum::<u16>().div_ceil(8)
    }

    fn step_model(&mut self) {
        let dt = self.p.cycle_s;
        let prev = self.pos;
        if self.inject_fault && !matches!(self.state, DriveState::Fault | DriveState::FaultReactionActive) {
            self.inject_fault = false;
            self.error_code = 0x2310;
            self.state = DriveState::FaultReactionActive;
        }
        match self.state {
            DriveState::OperationEnabled if self.mode == MODE_CSP => {
                let tau = self.p.tau_s.max(1e-6);
                let goal = f64::from(self.target) + f64::from(self.vel_off) * tau;
                self.pos = goal - (goal - self.pos) * (-dt / tau).exp();
                self.hold = self.pos;
                if (f64::from(self.target) - self.pos).abs() > f64::from(self.fe_window) {
                    self.error_code = 0x8611;
                    self.state = DriveState::FaultReactionActive;
                }
            }
            DriveState::QuickStopActive => {
                let tau = self.p.tau_s.max(1e-6);
                self.pos = self.hold - (self.hold - self.pos) * (-dt / tau).exp();
            }
            _ => self.hold = self.pos,
        }
        if let Some(x) = self.external_position {
            self.pos = x;
        }
        self.vel = (self.pos - prev) / dt;
    }
}

impl EscApplication for SimDrive {
    fn sdo_upload(&mut self, index: u16, sub: u8) -> Result<([u8; 4], u8), u32> {
        let id = self.p.identity;
        let v32 = |v: u32| Ok((v.to_le_bytes(), 4));
        let v16 = |v: u16| Ok(((u32::from(v)).to_le_bytes(), 2));
        let v8 = |v: u8| Ok(((u32::from(v)).to_le_bytes(), 1));
        match (index, sub) {
            (0x1000, 0) => v32(0x0002_0192),
            (0x1018, 0) => v8(4),
            (0x1018, 1) => v32(id.vendor_id),
            (0x1018, 2) => v32(id.product_code),
            (0x1018, 3) => v32(id.revision),
            (0x1018, 4) => v32(id.serial),
            (obj::RXPDO_ASSIGN, 0) | (obj::TXPDO_ASSIGN, 0) => v8(1),
            (obj::RXPDO_ASSIGN, 1) => v16(self.rx_assign),
            (obj::TXPDO_ASSIGN, 1) => v16(self.tx_assign),
            (obj::RXPDO_MAP, 0) => v8(self.rx_n),
            (obj::TXPDO_MAP, 0) => v8(self.tx_n),
            (obj::RXPDO_MAP, s @ 1..=8) => v32(self.rx_map[usize::from(s - 1)]),
            (obj::TXPDO_MAP, s @ 1..=8) => v32(self.tx_map[usize::from(s - 1)]),
            (obj::SM_OUTPUT_PARAMS | obj::SM_INPUT_PARAMS, sub) => {
                let sp = self.sync[usize::from(index == obj::SM_INPUT_PARAMS)];
                let cycle = if sp.cycle_ns == 0 { (self.p.cycle_s * 1e9).round() as u32 } else { sp.cycle_ns };
                match sub {
                    0 => v8(5),
                    1 => v16(sp.sync_type),
                    2 => v32(cycle),
                    3 => v32(0),
                    // Free run, SM-synchronous, and with DC support DC SYNC0 (bits 2..4 = 001).
                    4 => v16(0x0003 | if self.p.dc_sync { 0x0004 } else { 0 }),
                    5 => v32(self.p.min_cycle_ns),
                    _ => Err(abort::NO_SUBINDEX),
                }
            }
            (obj::INTERPOLATION_PERIOD, 0) => v8(2),
            (obj::INTERPOLATION_PERIOD, 1) => v8(self.interp.0),
            (obj::INTERPOLATION_PERIOD, 2) => v8(self.interp.1 as u8),
            (idx, 0) => match self.read_obj(idx) {
                Some((v, 8)) => v8(v as u8),
                Some((v, 16)) => v16(v as u16),
                Some((v, _)) => v32(v as u32),
                None => Err(abort::NO_OBJECT),
            },
            (idx, _) if self.read_obj(idx).is_some() => Err(abort::NO_SUBINDEX),
            _ => Err(abort::NO_OBJECT),
        }
    }

    fn sdo_download(&mut self, index: u16, sub: u8, data: &[u8], al_state: u8) -> Result<(), u32> {
        let mut b = [0u8; 4];
        b[..data.len().min(4)].copy_from_slice(&data[..data.len().min(4)]);
        let raw = u32::from_le_bytes(b);
        let is_map = index == obj::RXPDO_MAP || index == obj::TXPDO_MAP;
        let is_assign = index == obj::RXPDO_ASSIGN || index == obj::TXPDO_ASSIGN;
        if (is_map || is_assign) && al_state != al::PREOP {
            return Err(abort::STATE);
        }
        match (index, sub) {
            (i, 0) if is_map => {
                let rx = i == obj::RXPDO_MAP;
                let n = raw as u8;
                if n > 8 {
                    return Err(abort::VALUE_RANGE);
                }
                let map = if rx { &self.rx_map } else { &self.tx_map };
                if Self::map_bytes(map, n) > 32 {
                    return Err(abort::PDO_LENGTH);
                }
                if rx {
                    self.rx_n = n
                } else {
                    self.tx_n = n
                }
                Ok(())
            }
            (i, s @ 1..=8) if is_map => {
                let rx = i == obj::RXPDO_MAP;
                if (rx && self.rx_n != 0) || (!rx && self.tx_n != 0) {
                    return Err(abort::STATE); // sub 0 must be 0 while entries change
                }
                let (idx, bits) = ((raw >> 16) as u16, raw as u8);
                if !MAPPABLE.iter().any(|&(o, b, r)| o == idx && b == bits && r == rx) {
                    return Err(abort::NOT_MAPPABLE);
                }
                if rx {
                    self.rx_map[usize::from(s - 1)] = raw
                } else {
                    self.tx_map[usize::from(s - 1)] = raw
                }
                Ok(())
            }
            (_, 0) if is_assign => {
                if raw <= 1 {
                    Ok(())
                } else {
                    Err(abort::VALUE_RANGE)
                }
            }
            (i, 1) if is_assign => {
                let want = if i == obj::RXPDO_ASSIGN { obj::RXPDO_MAP } else { obj::TXPDO_MAP };
                if raw as u16 == want { Ok(()) } else { Err(abort::VALUE_RANGE) }
            }
            (obj::MODES_OF_OPERATION, 0) => {
                self.mode = raw as u8 as i8;
                Ok(())
            }
            (obj::FOLLOWING_ERROR_WINDOW, 0) => {
                self.fe_window = raw;
                Ok(())
            }
            (obj::SM_OUTPUT_PARAMS | obj::SM_INPUT_PARAMS, 1 | 2) => {
                if al_state != al::PREOP {
                    return Err(abort::STATE);
                }
                let inputs = index == obj::SM_INPUT_PARAMS;
                let sp = &mut self.sync[usize::from(inputs)];
                if sub == 1 {
                    let t = raw as u16;
                    let ok = match t {
                        sync_type::FREE_RUN | sync_type::SM => true,
                        sync_type::DC_SYNC0 => self.p.dc_sync,
                        sync_type::SM2_EVENT => inputs,
                        _ => false,
                    };
                    if !ok {
                        return Err(abort::VALUE_RANGE);
                    }
                    sp.sync_type = t;
                } else {
                    if raw < self.p.min_cycle_ns {
                        return Err(abort::VALUE_TOO_LOW);
                    }
                    sp.cycle_ns = raw;
                }
                sp.writes += 1;
                Ok(())
            }
            (obj::SM_OUTPUT_PARAMS | obj::SM_INPUT_PARAMS, _) => Err(abort::READ_ONLY),
            (obj::INTERPOLATION_PERIOD, 1) => {
                self.interp.0 = raw as u8;
                Ok(())
            }
            (obj::INTERPOLATION_PERIOD, 2) => {
                self.interp.1 = raw as u8 as i8;
                Ok(())
            }
            (obj::CONTROLWORD | obj::TARGET_POSITION | obj::VELOCITY_OFFSET | obj::TORQUE_OFFSET, 0) => {
                let bits = MAPPABLE.iter().find(|m| m.0 == index).map_or(32, |m| m.1);
                let v = match bits {
                    16 => i64::from(raw as u16 as i16),
                    _ => i64::from(raw as i32),
                };
                self.write_obj(index, if index == obj::CONTROLWORD { i64::from(raw as u16) } else { v });
                Ok(())
            }
            (idx, _) if self.read_obj(idx).is_some() => Err(abort::READ_ONLY),
            _ => Err(abort::NO_OBJECT),
        }
    }

    fn process_data_sizes(&self) -> (u16, u16) {
        (Self::map_bytes(&self.rx_map, self.rx_n), Self::map_bytes(&self.tx_map, self.tx_n))
    }

    fn cycle(&mut self, outputs: Option<&[u8]>, inputs: &mut [u8]) {
        self.cycles += 1;
        if let Some(out) = outputs {
            let mut at = 0usize;
            for k in 0..usize::from(self.rx_n) {
                let e = self.rx_map[k];
                let (idx, bytes) = ((e >> 16) as u16, usize::from((e & 0xFF) as u8 / 8));
                let Some(src) = out.get(at..at + bytes) else { break };
                let v = match bytes {
                    1 => i64::from(src[0] as i8),
                    2 => i64::from(u16::from_le_bytes([src[0], src[1]])),
                    _ => i64::from(i32::from_le_bytes([src[0], src[1], src[2], src[3]])),
                };
                let v = if idx == obj::TORQUE_OFFSET { i64::from(v as u16 as i16) } else { v };
                self.write_obj(idx, v);
                at += bytes;
            }
        } else {
            // SAFE-OP: outputs are not applied; the drive stays where it is.
            self.target = self.pos.round() as i32;
        }
        self.target_log[(self.cycles as usize - 1) % 8] = self.target;
        let next = self.state.device_transition(self.cw, self.prev_cw);
        if next == DriveState::SwitchOnDisabled && self.state == DriveState::Fault {
            self.error_code = 0;
        }
        if next == DriveState::QuickStopActive && self.state != DriveState::QuickStopActive {
            self.hold = self.pos;
        }
        self.state = next;
        self.prev_cw = self.cw;
        self.step_model();
        let mut at = 0usize;
        for k in 0..usize::from(self.tx_n) {
            let e = self.tx_map[k];
            let (idx, bytes) = ((e >> 16) as u16, usize::from((e & 0xFF) as u8 / 8));
            let v = self.read_obj(idx).map_or(0, |(v, _)| v);
            let Some(dst) = inputs.get_mut(at..at + bytes) else { break };
            match bytes {
                1 => dst[0] = v as u8,
                2 => dst.copy_from_slice(&(v as u16).to_le_bytes()),
                _ => dst.copy_from_slice(&(v as u32).to_le_bytes()),
            }
            at += bytes;
        }
    }

    fn al_state_changed(&mut self, state: u8) {
        if state < al::OP && self.state == DriveState::OperationEnabled {
            // Leaving OP: outputs are no longer valid, the drive switches off.
            self.state = DriveState::SwitchOnDisabled;
        }
    }
}
