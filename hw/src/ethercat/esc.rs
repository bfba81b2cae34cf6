//! An emulated EtherCAT SubDevice controller (ESC): register memory, SII EEPROM, sync
//! managers, FMMUs, the AL state machine and a CoE mailbox with expedited SDO transfers —
//! what ethercrab's discovery and configuration sequence touches, answered the way an ESC
//! answers it (ETG.1000.4 datagram semantics, working counter increments per addressed
//! device: read +1, write +1, read-write +3; LRW +1 for a read FMMU and +2 for a write FMMU).
//!
//! The device application behind the ESC (the CiA 402 drive of [`super::drive`]) implements
//! [`EscApplication`]: it answers SDOs, says how many process-data bytes its PDO mapping
//! takes, and runs once per received process-data frame (SM-synchronous, as drives run when
//! no distributed clock is configured): it consumes the outputs the MainDevice wrote into
//! the SM2 buffer and produces the inputs the next frame reads from the SM3 buffer.
//!
//! Memory map (the usual one of ET1100-class ESCs): registers below 0x1000, mailbox out
//! (SM0, MainDevice → device) at 0x1000, mailbox in (SM1) at 0x1080, both 128 bytes; outputs
//! (SM2) at 0x1100 and inputs (SM3) at 0x1180.
//!
//! Distributed clocks ([`Esc::enable_dc`]): off by default — the device reports no DC support
//! and does not count accesses to the DC registers (0x0900..), so ethercrab skips DC
//! configuration. On, the feature register 0x0008 claims 64-bit DC with enhanced sync
//! activation, and the DC registers answer what ethercrab's configuration sequence reads and
//! writes: a write to 0x0900 latches the receive times of ports 0 and 1 (0x0900/0x0904,
//! local clock, low 32 bits) and of the processing unit (0x0918, 64 bits) for the frame's
//! pass through this device; 0x0910 reads the local clock plus the system time offset
//! (0x0920); writes to 0x0910 (the reference clock's time distributed by FRMW) are counted,
//! not stored (no drift is emulated); the offset, the transmission delay (0x0928), the SYNC0
//! activation (0x0981), start time (0x0990) and cycle times (0x09A0/0x09A4) are stored as
//! written. The local clock is the segment's clock ([`Esc::set_clock`]) plus a per-device
//! offset. SYNC0 is emulated as far as a pulse count ([`DcSnapshot::sync0_pulses`]): pulses
//! of the configured cycle since the start time in system time; the application still runs
//! once per process-data frame.

/// Size of the emulated ESC address space (registers + 4 KiB process RAM).
pub const MEM_SIZE: usize = 0x2000;
pub const MBX_OUT: u16 = 0x1000;
pub const MBX_IN: u16 = 0x1080;
pub const MBX_LEN: u16 = 128;
pub const PD_OUT: u16 = 0x1100;
pub const PD_IN: u16 = 0x1180;

const REG_STATION: usize = 0x0010;
const REG_DL_STATUS: usize = 0x0110;
const REG_AL_CONTROL: usize = 0x0120;
const REG_AL_STATUS: usize = 0x0130;
const REG_AL_CODE: usize = 0x0134;
const REG_SII_CONTROL: usize = 0x0502;
const REG_SII_ADDRESS: usize = 0x0504;
const REG_SII_DATA: usize = 0x0508;
const REG_FMMU: usize = 0x0600;
const REG_SM: usize = 0x0800;
const DC_REGS: std::ops::Range<usize> = 0x0900..0x0A00;
const REG_DC_PORT_TIMES: usize = 0x0900;
const REG_DC_SYSTEM_TIME: usize = 0x0910;
const REG_DC_RECEIVE_TIME: usize = 0x0918;
const REG_DC_OFFSET: usize = 0x0920;
const REG_DC_DELAY: usize = 0x0928;
const REG_DC_ACTIVATION: usize = 0x0981;
const REG_DC_START_TIME: usize = 0x0990;
const REG_DC_SYNC0_CYCLE: usize = 0x09A0;
const REG_DC_SYNC1_CYCLE: usize = 0x09A4;

/// Where a frame passes one device: the device's position in the line and the line's length
/// (for the emulated receive times: 100 ns per hop).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DcLine {
    pub position: usize,
    pub devices: usize,
    /// This device's local clock minus the segment's clock, ns.
    pub clock_offset_ns: u64,
}

/// What the MainDevice configured in one device's DC registers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DcSnapshot {
    /// 0x0920: system time minus local time, ns.
    pub system_time_offset_ns: i64,
    /// 0x0928: transmission delay from the reference clock, ns.
    pub transmission_delay_ns: u32,
    /// 0x0981: bit 0 cyclic operation, bit 1 SYNC0, bit 2 SYNC1.
    pub activation: u8,
    /// 0x0990: first SYNC0 pulse, system time, ns.
    pub start_time_ns: u64,
    /// 0x09A0 / 0x09A4: SYNC0 / SYNC1 cycle, ns.
    pub sync0_cycle_ns: u32,
    pub sync1_cycle_ns: u32,
    /// Writes to 0x0900 (receive-time latches).
    pub latches: u64,
    /// Reads of the system time 0x0910, and writes to it (FRMW time distribution).
    pub system_time_reads: u64,
    pub system_time_writes: u64,
    /// The system time now, ns.
    pub system_time_ns: u64,
    /// SYNC0 pulses generated up to now (0 unless cyclic operation and SYNC0 are active).
    pub sync0_pulses: u64,
}

/// AL states (AL control / AL status low nibble).
pub mod al {
    pub const INIT: u8 = 0x01;
    pub const PREOP: u8 = 0x02;
    pub const SAFEOP: u8 = 0x04;
    pub const OP: u8 = 0x08;
}

/// AL status codes used here (ETG.1000.6 table 11).
pub mod al_code {
    pub const INVALID_REQUESTED_STATE: u16 = 0x0011;
    pub const INVALID_MAILBOX_CONFIG: u16 = 0x0016;
    pub const INVALID_OUTPUT_CONFIG: u16 = 0x001D;
    pub const INVALID_INPUT_CONFIG: u16 = 0x001E;
}

/// SDO abort codes used here (ETG.1000.6 table 41).
pub mod abort {
    pub const TOGGLE: u32 = 0x0503_0000;
    pub const UNSUPPORTED_ACCESS: u32 = 0x0601_0000;
    pub const READ_ONLY: u32 = 0x0601_0002;
    pub const NO_OBJECT: u32 = 0x0602_0000;
    pub const NOT_MAPPABLE: u32 = 0x0604_0041;
    pub const PDO_LENGTH: u32 = 0x0604_0042;
    pub const NO_SUBINDEX: u32 = 0x0609_0011;
    pub const VALUE_RANGE: u32 = 0x0609_0030;
    pub const VALUE_TOO_LOW: u32 = 0x0609_0032;
    pub const STATE: u32 = 0x0800_0022;
}

/// The application behind an emulated ESC.
pub trait EscApplication: Send {
    /// Expedited SDO upload: up to 4 data bytes and their count, or an abort code.
    fn sdo_upload(&mut self, index: u16, sub: u8) -> Result<([u8; 4], u8), u32>;
    /// Expedited SDO download (`al_state` is the device's AL state, PDO mappings can only be
    /// changed in PRE-OP).
    fn sdo_download(&mut self, index: u16, sub: u8, data: &[u8], al_state: u8) -> Result<(), u32>;
    /// Output (RxPDO) and input (TxPDO) bytes of the current PDO mapping.
    fn process_data_sizes(&self) -> (u16, u16);
    /// One application cycle: `outputs` are the RxPDO bytes the MainDevice wrote (None in
    /// SAFE-OP, where outputs are not applied); `inputs` receives the TxPDO bytes.
    fn cycle(&mut self, outputs: Option<&[u8]>, inputs: &mut [u8]);
    /// Called when the AL state changes.
    fn al_state_changed(&mut self, _state: u8) {}
}

/// Identity in the SII EEPROM (word 0x0008) and object 0x1018.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    pub serial: u32,
}

/// Builds the SII EEPROM image of a CoE device with two mailbox and two process-data sync
/// managers (ETG.2010 layout: identity at word 0x0008, standard mailbox at 0x0018, size at
/// 0x003E, categories from word 0x0040: strings 10, general 30, FMMU 40, SM 41, end).
pub fn sii_image(id: Identity, name: &str) -> Vec<u8> {
    let mut w = vec![0u8; 0x80];
    let put16 = |w: &mut Vec<u8>, word: usize, v: u16| w[word * 2..word * 2 + 2].copy_from_slice(&v.to_le_bytes());
    let put32 = |w: &mut Vec<u8>, word: usize, v: u32| w[word * 2..word * 2 + 4].copy_from_slice(&v.to_le_bytes());
    put32(&mut w, 0x08, id.vendor_id);
    put32(&mut w, 0x0A, id.product_code);
    put32(&mut w, 0x0C, id.revision);
    put32(&mut w, 0x0E, id.serial);
    put16(&mut w, 0x18, MBX_OUT);
    put16(&mut w, 0x19, MBX_LEN);
    put16(&mut w, 0x1A, MBX_IN);
    put16(&mut w, 0x1B, MBX_LEN);
    put16(&mut w, 0x1C, 0x0004); // CoE
    put16(&mut w, 0x3E, 7); // (7 + 1) * 128 bytes = 1 KiB
    put16(&mut w, 0x3F, 1);
    let cat = |w: &mut Vec<u8>, kind: u16, mut data: Vec<u8>| {
        if data.len() % 2 == 1 {
            data.push(0);
        }
        w.extend_from_slice(&kind.to_le_bytes());
        w.extend_from_slice(&((data.len() / 2) as u16).to_le_bytes());
        w.extend_from_slice(&data);
    };
    // Strings: one, the device name.
    let mut s = vec![1u8, name.len().min(255) as u8];
    s.extend_from_slice(&name.as_bytes()[..name.len().min(255)]);
    cat(&mut w, 10, s);
    // General: name and order string 1, CoE with SDO, PDO assign and PDO config; ports 0
    // and 1 MII.
    let mut g = vec![0u8; 32];
    g[2] = 1; // order string
    g[3] = 1; // name string
    g[5] = 0x01 | 0x04 | 0x08; // CoE details
    g[12..14].copy_from_slice(&0x0011u16.to_le_bytes()); // port descriptors
    cat(&mut w, 30, g);
    // FMMU usage: FMMU0 outputs, FMMU1 inputs, FMMU2 SM status.
    cat(&mut w, 40, vec![0x01, 0x02, 0x03, 0x00]);
    // Sync managers: start, length, control, status, enable, type.
    let mut sm = Vec::new();
    for (start, len, control, kind) in
        [(MBX_OUT, MBX_LEN, 0x26u8, 1u8), (MBX_IN, MBX_LEN, 0x22, 2), (PD_OUT, 0, 0x64, 3), (PD_IN, 0, 0x20, 4)]
    {
        sm.extend_from_slice(&start.to_le_bytes());
        sm.extend_from_slice(&len.to_le_bytes());
        sm.extend_from_slice(&[control, 0, 0x01, kind]);
    }
    cat(&mut w, 41, sm);
    w.extend_from_slice(&0xFFFFu16.to_le_bytes());
    w.extend_from_slice(&0u16.to_le_bytes());
    w.resize(1024, 0xFF);
    w
}

/// Counters of one emulated ESC.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EscStats {
    pub datagrams: u64,
    pub sdo_requests: u64,
    pub sdo_aborts: u64,
    pub process_cycles: u64,
    pub refused_transitions: u64,
}

/// One emulated ESC with its application.
pub struct Esc {
    mem: Box<[u8; MEM_SIZE]>,
    eeprom: Vec<u8>,
    al_state: u8,
    al_error: bool,
    al_code: u16,
    mbx_in_full: bool,
    last: bool,
    /// Outputs written by the current frame (the application runs at the end of the frame).
    pd_written: bool,
    pd_read: bool,
    app: Box<dyn EscApplication>,
    pub stats: EscStats,
    /// DC emulation (module doc); `None`: no DC support.
    dc: Option<DcLine>,
    /// The segment's clock, ns.
    clock_ns: u64,
    dc_latches: u64,
    dc_reads: u64,
    dc_writes: u64,
}

fn rd16(m: &[u8], a: usize) -> u16 {
    u16::from_le_bytes([m[a], m[a + 1]])
}

impl Esc {
    pub fn new(eeprom: Vec<u8>, app: Box<dyn EscApplication>) -> Esc {
        let mut e = Esc {
            mem: Box::new([0u8; MEM_SIZE]),
            eeprom,
            al_state: al::INIT,
            al_error: false,
            al_code: 0,
            mbx_in_full: false,
            last: true,
            pd_written: false,
            pd_read: false,
            app,
            stats: EscStats::default(),
            dc: None,
            clock_ns: 0,
            dc_latches: 0,
            dc_reads: 0,
            dc_writes: 0,
        };
        e.refresh();
        e
    }

    /// Marks whether this device is the last in the line (port 1 closed).
    pub fn set_last(&mut self, last: bool) {
        self.last = last;
        self.refresh();
    }

    /// Turns on the DC emulation (module doc).
    pub fn enable_dc(&mut self, line: DcLine) {
        self.dc = Some(line);
        self.refresh();
    }

    /// Sets the segment's clock (ns) for the frame about to pass.
    pub fn set_clock(&mut self, ns: u64) {
        self.clock_ns = ns;
    }

    fn local_ns(&self, hops: usize) -> u64 {
        let off = self.dc.map_or(0, |d| d.clock_offset_ns);
        self.clock_ns.wrapping_add(off).wrapping_add(100 * hops as u64)
    }

    fn system_ns(&self) -> u64 {
        let off = i64::from_le_bytes(self.mem[REG_DC_OFFSET..REG_DC_OFFSET + 8].try_into().unwrap_or([0; 8]));
        self.local_ns(self.dc.map_or(0, |d| d.position)).wrapping_add_signed(off)
    }

    /// The DC registers as configured (None without DC support).
    pub fn dc(&self) -> Option<DcSnapshot> {
        self.dc?;
        let m = &self.mem[..];
        let u32_at = |a: usize| u32::from_le_bytes([m[a], m[a + 1], m[a + 2], m[a + 3]]);
        let u64_at = |a: usize| u64::from_le_bytes(m[a..a + 8].try_into().unwrap_or([0; 8]));
        let activation = m[REG_DC_ACTIVATION];
        let start = u64_at(REG_DC_START_TIME);
        let cycle = u32_at(REG_DC_SYNC0_CYCLE);
        let now = self.system_ns();
        let sync0_pulses = if activation & 0x03 == 0x03 && cycle > 0 && now >= start { (now - start) / u64::from(cycle) + 1 } else { 0 };
        Some(DcSnapshot {
            system_time_offset_ns: u64_at(REG_DC_OFFSET) as i64,
            transmission_delay_ns: u32_at(REG_DC_DELAY),
            activation,
            start_time_ns: start,
            sync0_cycle_ns: cycle,
            sync1_cycle_ns: u32_at(REG_DC_SYNC1_CYCLE),
            latches: self.dc_latches,
            system_time_reads: self.dc_reads,
            system_time_writes: self.dc_writes,
            system_time_ns: now,
            sync0_pulses,
        })
    }

    pub fn al_state(&self) -> u8 {
        self.al_state
    }

    pub fn station_address(&self) -> u16 {
        rd16(&self.mem[..], REG_STATION)
    }

    pub fn app(&self) -> &dyn EscApplication {
        self.app.as_ref()
    }

    pub fn app_mut(&mut self) -> &mut dyn EscApplication {
        self.app.as_mut()
    }

    /// Re-applies the read-only registers an ESC computes itself.
    fn refresh(&mut self) {
        let m = &mut self.mem[..];
        m[0x0000] = 0x11; // type
        m[0x0001] = 0x02; // revision
        m[0x0004] = 8; // FMMUs
        m[0x0005] = 8; // SMs
        m[0x0006] = 8; // RAM KiB
        m[0x0007] = 0x0F; // ports 0, 1 MII
        // FMMU bit ops; with DC: DC supported, 64-bit system time, enhanced DC sync activation.
        let features: u16 = if self.dc.is_some() { 0x0001 | 0x0004 | 0x0008 | 0x0100 } else { 0x0001 };
        m[0x0008..0x000A].copy_from_slice(&features.to_le_bytes());
        let dl: u16 = if self.last { 0x0001 | 0x0010 | 0x0200 } else { 0x0001 | 0x0010 | 0x0020 | 0x0200 | 0x0800 };
        m[REG_DL_STATUS..REG_DL_STATUS + 2].copy_from_slice(&dl.to_le_bytes());
        let st = u16::from(self.al_state) | if self.al_error { 0x10 } else { 0 };
        m[REG_AL_STATUS..REG_AL_STATUS + 2].copy_from_slice(&st.to_le_bytes());
        m[REG_AL_CODE..REG_AL_CODE + 2].copy_from_slice(&self.al_code.to_le_bytes());
        // SII control: 8-byte reads, 16-bit addresses, never busy.
        m[REG_SII_CONTROL] = 0x40 | 0x80 | (m[REG_SII_CONTROL] & 0x01);
        m[REG_SII_CONTROL + 1] = 0;
        // SM status bytes: SM0 (mailbox out) always empty (processed at once), SM1 full when
        // a response waits.
        m[REG_SM + 5] = 0;
        m[REG_SM + 8 + 5] = if self.mbx_in_full { 0x08 } else { 0 };
    }

    fn sm(&self, i: usize) -> (u16, u16, bool) {
        let b = REG_SM + 8 * i;
        (rd16(&self.mem[..], b), rd16(&self.mem[..], b + 2), self.mem[b + 6] & 1 != 0)
    }

    /// Register/memory read for a datagram: `data` gets bytes at `ado..`. Returns whether
    /// the device counts the access.
    pub fn read(&mut self, ado: u16, data: &mut [u8], or: bool) -> bool {
        let a = usize::from(ado);
        if DC_REGS.contains(&a) {
            if self.dc.is_none() {
                return false;
            }
            if a < REG_DC_SYSTEM_TIME + 8 && a + data.len() > REG_DC_SYSTEM_TIME {
                self.dc_reads += 1;
                let now = self.system_ns();
                self.mem[REG_DC_SYSTEM_TIME..REG_DC_SYSTEM_TIME + 8].copy_from_slice(&now.to_le_bytes());
            }
        }
        for (i, d) in data.iter_mut().enumerate() {
            let v = self.mem.get(a + i).copied().unwrap_or(0);
            *d = if or { *d | v } else { v };
        }
        // Reading the last byte of the mailbox-in buffer empties it.
        let (start, len, _) = self.sm(1);
        let end = usize::from(start) + usize::from(len);
        if self.mbx_in_full && len > 0 && a < end && a + data.len() >= end {
            self.mbx_in_full = false;
            self.refresh();
        }
        true
    }

    /// Register/memory write for a datagram. Returns whether the device counts the access.
    pub fn write(&mut self, ado: u16, data: &[u8]) -> bool {
        let a = usize::from(ado);
        if DC_REGS.contains(&a) {
            let Some(line) = self.dc else { return false };
            if a == REG_DC_PORT_TIMES {
                // Latch: port 0 receives the frame on its way out, port 1 (open unless last)
                // on its way back from the end of the line.
                self.dc_latches += 1;
                let fwd = self.local_ns(line.position);
                let back = if self.last { 0 } else { self.local_ns(2 * (line.devices - 1) - line.position) };
                let m = &mut self.mem[..];
                m[REG_DC_PORT_TIMES..REG_DC_PORT_TIMES + 16].fill(0);
                m[REG_DC_PORT_TIMES..REG_DC_PORT_TIMES + 4].copy_from_slice(&(fwd as u32).to_le_bytes());
                m[REG_DC_PORT_TIMES + 4..REG_DC_PORT_TIMES + 8].copy_from_slice(&(back as u32).to_le_bytes());
                m[REG_DC_RECEIVE_TIME..REG_DC_RECEIVE_TIME + 8].copy_from_slice(&fwd.to_le_bytes());
                return true;
            }
            if a == REG_DC_SYSTEM_TIME {
                self.dc_writes += 1;
                return true;
            }
        }
        let n = data.len().min(MEM_SIZE.saturating_sub(a));
        self.mem[a..a + n].copy_from_slice(&data[..n]);
        let touches = |r: usize, l: usize| a < r + l && a + data.len() > r;
        if touches(REG_AL_CONTROL, 1) {
            let req = self.mem[REG_AL_CONTROL];
            self.al_control(req & 0x0F, req & 0x10 != 0);
        }
        if touches(REG_SII_CONTROL + 1, 1) {
            self.sii_command();
        }
        let (start, len, enabled) = self.sm(0);
        let end = usize::from(start) + usize::from(len);
        if enabled && len > 0 && a < end && a + data.len() >= end && a <= usize::from(start) {
            self.mailbox_request();
        }
        self.refresh();
        true
    }

    fn sii_command(&mut self) {
        let c = self.mem[REG_SII_CONTROL + 1];
        let word = usize::from(rd16(&self.mem[..], REG_SII_ADDRESS));
        if c & 0x01 != 0 {
            for i in 0..8 {
                self.mem[REG_SII_DATA + i] = self.eeprom.get(word * 2 + i).copied().unwrap_or(0xFF);
            }
        } else if c & 0x02 != 0 && word * 2 + 1 < self.eeprom.len() {
            self.eeprom[word * 2] = self.mem[REG_SII_DATA];
            self.eeprom[word * 2 + 1] = self.mem[REG_SII_DATA + 1];
        }
    }

    fn refuse(&mut self, code: u16) {
        self.al_error = true;
        self.al_code = code;
        self.stats.refused_transitions += 1;
    }

    /// AL control: the requested state is entered if the configuration allows it, else the
    /// device stays, sets the error bit and an AL status code.
    fn al_control(&mut self, req: u8, ack: bool) {
        if ack {
            self.al_error = false;
            self.al_code = 0;
        }
        if req == self.al_state {
            return;
        }
        let from = self.al_state;
        let ok = match req {
            al::INIT => Ok(()),
            al::PREOP if from == al::INIT || from >= al::PREOP => {
                let (s0, l0, e0) = self.sm(0);
                let (s1, l1, e1) = self.sm(1);
                if from == al::INIT && !(e0 && e1 && s0 == MBX_OUT && s1 == MBX_IN && l0 == MBX_LEN && l1 == MBX_LEN) {
                    Err(al_code::INVALID_MAILBOX_CONFIG)
                } else {
                    Ok(())
                }
            }
            al::SAFEOP if from == al::PREOP || from == al::OP => {
                let (rx, tx) = self.app.process_data_sizes();
                let (s2, l2, _) = self.sm(2);
                let (s3, l3, _) = self.sm(3);
                if s2 != PD_OUT || l2 != rx {
                    Err(al_code::INVALID_OUTPUT_CONFIG)
                } else if s3 != PD_IN || l3 != tx {
                    Err(al_code::INVALID_INPUT_CONFIG)
                } else {
                    Ok(())
                }
            }
            al::OP if from == al::SAFEOP => Ok(()),
            _ => Err(al_code::INVALID_REQUESTED_STATE),
        };
        match ok {
            Ok(()) => {
                self.al_state = req;
                if req == al::INIT {
                    self.mbx_in_full = false;
                }
                self.app.al_state_changed(req);
            }
            Err(code) => self.refuse(code),
        }
    }

    /// Handles a CoE request in the mailbox-out buffer and puts the response in mailbox-in.
    fn mailbox_request(&mut self) {
        let b = usize::from(MBX_OUT);
        let m = &self.mem[..];
        let mbx_type = m[b + 5] & 0x0F;
        let counter = (m[b + 5] >> 4) & 0x07;
        let service = rd16(m, b + 6) >> 12;
        if mbx_type != 0x03 || service != 0x02 {
            return; // only CoE SDO requests are served
        }
        self.stats.sdo_requests += 1;
        let sdo = m[b + 8];
        let index = rd16(m, b + 9);
        let sub = m[b + 11];
        let payload = [m[b + 12], m[b + 13], m[b + 14], m[b + 15]];
        let command = sdo >> 5;
        let complete_access = sdo & 0x10 != 0;
        let result: Result<(u8, [u8; 4]), u32> = if complete_access {
            Err(abort::UNSUPPORTED_ACCESS)
        } else {
            match command {
                // upload request
                2 => self.app.sdo_upload(index, sub).map(|(d, n)| {
                    let n = n.clamp(1, 4);
                    (0x40 | 0x02 | 0x01 | ((4 - n) << 2), d)
                }),
                // download request (expedited only)
                1 if sdo & 0x02 != 0 => {
                    let n = if sdo & 0x01 != 0 { 4 - ((sdo >> 2) & 0x03) } else { 4 };
                    self.app.sdo_download(index, sub, &payload[..usize::from(n)], self.al_state).map(|()| (0x60, [0; 4]))
                }
                1 => Err(abort::UNSUPPORTED_ACCESS),
                _ => Err(abort::TOGGLE),
            }
        };
        let (byte, data) = match result {
            Ok(r) => r,
            Err(code) => {
                self.stats.sdo_aborts += 1;
                (0x80, code.to_le_bytes())
            }
        };
        let o = usize::from(MBX_IN);
        let out = &mut self.mem[o..o + usize::from(MBX_LEN)];
        out.fill(0);
        out[0..2].copy_from_slice(&10u16.to_le_bytes());
        out[5] = 0x03 | (counter << 4);
        let service = if byte == 0x80 { 0x02u16 } else { 0x03 };
        out[6..8].copy_from_slice(&(service << 12).to_le_bytes());
        out[8] = byte;
        out[9..11].copy_from_slice(&index.to_le_bytes());
        out[11] = sub;
        out[12..16].copy_from_slice(&data);
        self.mbx_in_full = true;
    }

    /// Logical read/write through the FMMUs for an LRD/LWR/LRW datagram at logical address
    /// `addr`. Returns the working-counter increment.
    pub fn logical(&mut self, addr: u32, data: &mut [u8], allow_read: bool, allow_write: bool) -> u16 {
        let mut wkc = 0;
        let (mut did_r, mut did_w) = (false, false);
        let lo = u64::from(addr);
        let hi = lo + data.len() as u64;
        for f in 0..16 {
            let r = REG_FMMU + 16 * f;
            let m = &self.mem[..];
            if m[r + 12] & 1 == 0 {
                continue;
            }
            let log = u64::from(u32::from_le_bytes([m[r], m[r + 1], m[r + 2], m[r + 3]]));
            let len = u64::from(rd16(m, r + 4));
            let phys = u64::from(rd16(m, r + 8));
            let (fr, fw) = (m[r + 11] & 0x01 != 0, m[r + 11] & 0x02 != 0);
            let s = lo.max(log);
            let e = hi.min(log + len);
            if s >= e {
                continue;
            }
            for k in s..e {
                let di = (k - lo) as usize;
                let pa = (phys + (k - log)) as usize;
                if pa >= MEM_SIZE {
                    continue;
                }
                if fr && allow_read {
                    data[di] = self.mem[pa];
                    did_r = true;
                }
                if fw && allow_write {
                    self.mem[pa] = data[di];
                    did_w = true;
                }
            }
        }
        if did_r {
            wkc += 1;
            self.pd_read = true;
        }
        if did_w {
            wkc += 2;
            self.pd_written = true;
        }
        wkc
    }

    /// End of a frame: run the application once if process data passed this device.
    pub fn end_of_frame(&mut self) {
        if !(self.pd_written || self.pd_read) {
            return;
        }
        self.pd_written = false;
        self.pd_read = false;
        if self.al_state < al::SAFEOP {
            return;
        }
        let (rx, tx) = self.app.process_data_sizes();
        let (rx, tx) = (usize::from(rx), usize::from(tx));
        let (o, i) = (usize::from(PD_OUT), usize::from(PD_IN));
        let (lo, hi) = self.mem.split_at_mut(i);
        let outputs = if self.al_state == al::OP { Some(&lo[o..o + rx]) } else { None };
        self.app.cycle(outputs, &mut hi[..tx]);
        self.stats.process_cycles += 1;
    }
}
