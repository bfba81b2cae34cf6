//! The virtual EtherCAT segment: a line of emulated SubDevices that answers EtherCAT frames
//! in process (a test double for the bus, usable without hardware and without privileges).
//!
//! [`VirtualSegment::process_frame`] takes one Ethernet frame as the MainDevice sent it and
//! returns it as it would come back from the end of the line: every datagram passed through
//! every device in order (auto-increment addresses counted up, configured addresses
//! matched, broadcast reads OR-ed, logical datagrams mapped by each device's FMMUs), working
//! counters incremented, and the source MAC with the locally-administered bit set, as the
//! first real SubDevice does. Each device is an [`Esc`] running a [`SimDrive`] — a CiA 402
//! servo drive with a first-order motor model.
//!
//! Fault injection ([`FaultPlan`], or the manual calls on the segment): drop process-data
//! frames (the frame is lost before it reaches the devices: no reply, the drives do not
//! run), corrupt the working counter of process-data datagrams (the frame comes back with a
//! count one lower), and make a drive fault at a given cycle. "Cycle" counts the frames
//! that carried logical (process-data) datagrams, including dropped ones.
//!
//! Clock ([`SegmentClock`]): by default the ESCs' time base advances one bus cycle per
//! process-data frame and 20 µs per other frame — deterministic, whenever the frames come.
//! `Host(drift_ppm)` makes it follow the host's monotonic clock instead, running `drift_ppm`
//! parts per million fast (a drive's crystal against the MainDevice's), so that the phase of
//! the MainDevice's frames against SYNC0 means what it means on a real bus; a test can drive
//! that host time itself ([`VirtualSegment::set_host_time_source`]).

use super::drive::{DriveParams, DriveSnapshot, SimDrive};
use super::esc::{DcLine, DcSnapshot, Esc, EscStats, Identity, sii_image};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex, MutexGuard};

const ETHERTYPE: u16 = 0x88A4;

/// A window of process-data cycles `[from_cycle, from_cycle + count)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CycleWindow {
    pub from_cycle: u64,
    pub count: u64,
}

impl CycleWindow {
    fn contains(&self, c: u64) -> bool {
        c >= self.from_cycle && c < self.from_cycle.saturating_add(self.count)
    }
}

/// A drive fault injected at a process-data cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveFault {
    pub drive: usize,
    pub cycle: u64,
}

/// Scheduled fault injection.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultPlan {
    /// Process-data frames lost in these cycles.
    pub drop_frames: Vec<CycleWindow>,
    /// Process-data frames whose working counter comes back one too low.
    pub corrupt_wkc: Vec<CycleWindow>,
    pub drive_faults: Vec<DriveFault>,
}

/// Time base of the segment's ESCs (module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub enum SegmentClock {
    /// One bus cycle per process-data frame, 20 µs per other frame (deterministic).
    #[default]
    Frames,
    /// The host's monotonic clock, `drift_ppm` parts per million fast.
    Host(f64),
}

/// Params of a virtual segment.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentParams {
    /// Number of drives in the line.
    pub drives: usize,
    /// Drive application cycle (= bus cycle), s.
    pub cycle_s: f64,
    /// Position-loop time constant of the drives, s (thesis 3.3.3: 0.005).
    pub tau_s: f64,
    /// Following-error window of the drives, counts.
    pub following_error_window: u32,
    /// Initial motor positions, counts (missing entries: 0).
    pub initial_position_counts: Vec<f64>,
    pub faults: FaultPlan,
    /// The drives' ESCs support distributed clocks (see [`super::esc`]); the bus block sets
    /// this when its `distributed_clocks` is on.
    pub distributed_clocks: bool,
    /// Drives (indices) whose firmware has no DC synchronization type: their 0x1C32/0x1C33
    /// refuse DC SYNC0 (as every drive of a segment without `distributed_clocks` does).
    pub no_dc_sync: Vec<usize>,
    /// The ESCs' time base (module doc).
    pub clock: SegmentClock,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            drives: 24,
            cycle_s: 0.00025,
            tau_s: 0.005,
            following_error_window: 50_000,
            initial_position_counts: Vec::new(),
            faults: FaultPlan::default(),
            distributed_clocks: false,
            no_dc_sync: Vec::new(),
            clock: SegmentClock::Frames,
        }
    }
}

/// Frame counters of the segment.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SegmentStats {
    pub frames: u64,
    pub cycles: u64,
    pub dropped: u64,
    pub corrupted: u64,
    pub malformed: u64,
}

/// The virtual segment (module doc).
pub struct VirtualSegment {
    devices: Vec<Esc>,
    drives: Vec<*mut SimDrive>,
    plan: FaultPlan,
    drop_next: u64,
    corrupt_next: u64,
    capture: Option<Vec<Vec<u8>>>,
    /// The segment's clock (the ESCs' DC time base), ns: one bus cycle per process-data
    /// frame, 20 µs per other frame — deterministic, not the wall clock.
    clock_ns: u64,
    cycle_ns: u64,
    clock: SegmentClock,
    /// Host time of the first frame, ns, and where the host time comes from.
    host_epoch: Option<u64>,
    host_time: Box<dyn FnMut() -> u64 + Send>,
    pub stats: SegmentStats,
}

// SAFETY: the raw pointers point into the boxed applications owned by `devices`, which live
// as long as the segment and are only reached through `&mut self`.
unsafe impl Send for VirtualSegment {}

impl VirtualSegment {
    pub fn new(p: &SegmentParams) -> VirtualSegment {
        let mut devices = Vec::with_capacity(p.drives);
        let mut drives = Vec::with_capacity(p.drives);
        for i in 0..p.drives {
            let identity = Identity { vendor_id: 0x0000_009A, product_code: 0x0003_0924, revision: 0x0001_0000, serial: i as u32 + 1 };
            let dp = DriveParams {
                identity,
                cycle_s: p.cycle_s,
                tau_s: p.tau_s,
                following_error_window: p.following_error_window,
                initial_position_counts: p.initial_position_counts.get(i).copied().unwrap_or(0.0),
                dc_sync: p.distributed_clocks && !p.no_dc_sync.contains(&i),
                ..DriveParams::default()
            };
            let mut app = Box::new(SimDrive::new(dp));
            drives.push(&mut *app as *mut SimDrive);
            let mut esc = Esc::new(sii_image(identity, "gaitflow virtual CiA402 drive"), app);
            esc.set_last(i + 1 == p.drives);
            if p.distributed_clocks {
                // Distinct, deterministic local clocks: device i is (i + 1) ms and 137·i ns ahead.
                esc.enable_dc(DcLine { position: i, devices: p.drives, clock_offset_ns: 1_000_000 * (i as u64 + 1) + 137 * i as u64 });
            }
            devices.push(esc);
        }
        VirtualSegment {
            devices,
            drives,
            plan: p.faults.clone(),
            drop_next: 0,
            corrupt_next: 0,
            capture: None,
            clock_ns: 0,
            cycle_ns: (p.cycle_s * 1e9).round().max(1.0) as u64,
            clock: p.clock,
            host_epoch: None,
            host_time: Box::new(gaitflow_framework::rt::now_ns),
            stats: SegmentStats::default(),
        }
    }

    /// A shareable handle (the bus block owns the segment; tests keep a clone to inject
    /// faults and read the drives).
    pub fn shared(self) -> SharedSegment {
        SharedSegment(Arc::new(Mutex::new(self)))
    }

    pub fn len(&self) -> usize {
        self.devices.len()
    }

    pub fn is_empty(&self) -> bool {
        self.devices.is_empty()
    }

    /// The DC registers of device `i` (None without DC support).
    pub fn dc(&self, i: usize) -> Option<DcSnapshot> {
        self.devices.get(i).and_then(Esc::dc)
    }

    /// Where a `Host` clock reads the host's time, ns (default: the monotonic clock); a test
    /// simulating hours of drift in seconds hands in its own.
    pub fn set_host_time_source(&mut self, f: impl FnMut() -> u64 + Send + 'static) {
        self.host_time = Box::new(f);
        self.host_epoch = None;
    }

    /// Whether the ESCs' clock follows the host's time (`SegmentClock::Host`), so that a
    /// frame's phase against SYNC0 depends on when it was sent.
    pub fn follows_host_time(&self) -> bool {
        matches!(self.clock, SegmentClock::Host(_))
    }

    /// The segment's clock, ns.
    pub fn clock_ns(&self) -> u64 {
        self.clock_ns
    }

    pub fn drive(&self, i: usize) -> Option<DriveSnapshot> {
        // SAFETY: see the Send impl; shared access through &self.
        self.drives.get(i).map(|&d| unsafe { &*d }.snapshot())
    }

    pub fn drive_mut(&mut self, i: usize) -> Option<&mut SimDrive> {
        // SAFETY: see the Send impl; exclusive access through &mut self.
        self.drives.get(i).map(|&d| unsafe { &mut *d })
    }

    pub fn esc_stats(&self, i: usize) -> Option<EscStats> {
        self.devices.get(i).map(|d| d.stats)
    }

    pub fn al_state(&self, i: usize) -> Option<u8> {
        self.devices.get(i).map(|d| d.al_state())
    }

    /// Starts (or stops) keeping a copy of every frame received (benchmarks, debugging).
    pub fn set_capture(&mut self, on: bool) {
        self.capture = if on { Some(Vec::new()) } else { None };
    }

    /// The frames kept since capture started or since the last call.
    pub fn take_captured(&mut self) -> Vec<Vec<u8>> {
        self.capture.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Loses the next `n` process-data frames.
    pub fn drop_next_frames(&mut self, n: u64) {
        self.drop_next += n;
    }

    /// Corrupts the working counter of the next `n` process-data frames.
    pub fn corrupt_next_frames(&mut self, n: u64) {
        self.corrupt_next += n;
    }

    /// Processes one Ethernet frame; writes the returning frame into `reply` and gives its
    /// length, or `None` if the frame is lost (dropped by fault injection, not EtherCAT,
    /// malformed, or `reply` too short).
    pub fn process_frame(&mut self, frame: &[u8], reply: &mut [u8]) -> Option<usize> {
        if frame.len() < 16 || reply.len() < frame.len() {
            return None;
        }
        if u16::from_be_bytes([frame[12], frame[13]]) != ETHERTYPE {
            return None;
        }
        self.stats.frames += 1;
        if let Some(c) = self.capture.as_mut() {
            c.push(frame.to_vec());
        }
        let n = frame.len();
        let buf = &mut reply[..n];
        buf.copy_from_slice(frame);
        let hdr = u16::from_le_bytes([buf[14], buf[15]]);
        let payload_len = usize::from(hdr & 0x07FF);
        if hdr >> 12 != 1 || 16 + payload_len > n {
            self.stats.malformed += 1;
            return None;
        }
        // Pass 1: is this a process-data frame? (for the fault plan)
        let has_logical = walk(&buf[16..16 + payload_len], |cmd, _, _| matches!(cmd, 10..=12));
        let mut corrupt = false;
        if has_logical {
            let c = self.stats.cycles;
            self.stats.cycles += 1;
            for f in &self.plan.drive_faults {
                if f.cycle == c
                    && let Some(&d) = self.drives.get(f.drive)
                {
                    // SAFETY: see the Send impl.
                    unsafe { &mut *d }.inject_fault();
                }
            }
            let drop = self.drop_next > 0 || self.plan.drop_frames.iter().any(|w| w.contains(c));
            if drop {
                self.drop_next = self.drop_next.saturating_sub(1);
                self.stats.dropped += 1;
                return None;
            }
            corrupt = self.corrupt_next > 0 || self.plan.corrupt_wkc.iter().any(|w| w.contains(c));
            if corrupt {
                self.corrupt_next = self.corrupt_next.saturating_sub(1);
                self.stats.corrupted += 1;
            }
        }
        self.clock_ns = match self.clock {
            SegmentClock::Frames => self.clock_ns + if has_logical { self.cycle_ns } else { 20_000 },
            SegmentClock::Host(ppm) => {
                let now = (self.host_time)();
                let t0 = *self.host_epoch.get_or_insert(now);
                let t = now.saturating_sub(t0) as f64 * (1.0 + ppm * 1e-6);
                // A small start value, as after a power-up; never backwards.
                (1_000_000 + t as u64).max(self.clock_ns + 1)
            }
        };
        for dev in self.devices.iter_mut() {
            dev.set_clock(self.clock_ns);
        }
        // Pass 2: run every datagram through every device.
        let mut at = 16usize;
        let end = 16 + payload_len;
        while at + 12 <= end {
            let cmd = buf[at];
            let len = usize::from(u16::from_le_bytes([buf[at + 6], buf[at + 7]]) & 0x07FF);
            let more = u16::from_le_bytes([buf[at + 6], buf[at + 7]]) & 0x8000 != 0;
            if at + 10 + len + 2 > end {
                self.stats.malformed += 1;
                return None;
            }
            let (head, rest) = buf[at..].split_at_mut(10);
            let (data, tail) = rest.split_at_mut(len);
            let mut wkc = u16::from_le_bytes([tail[0], tail[1]]);
            let mut adp = u16::from_le_bytes([head[2], head[3]]);
            let ado = u16::from_le_bytes([head[4], head[5]]);
            let laddr = u32::from_le_bytes([head[2], head[3], head[4], head[5]]);
            for dev in self.devices.iter_mut() {
                dev.stats.datagrams += 1;
                let inc = match cmd {
                    // APRD, APWR, APRW: the device whose position counter is 0
                    1..=3 => {
                        let me = adp == 0;
                        adp = adp.wrapping_add(1);
                        if me { rw(dev, cmd, ado, data) } else { 0 }
                    }
                    // FPRD, FPWR, FPRW: configured station address
                    4..=6 if dev.station_address() == adp => rw(dev, cmd - 3, ado, data),
                    4..=6 => 0,
                    // BRD (OR), BWR, BRW
                    7 => {
                        adp = adp.wrapping_add(1);
                        u16::from(dev.read(ado, data, true))
                    }
                    8 => {
                        adp = adp.wrapping_add(1);
                        u16::from(dev.write(ado, data))
                    }
                    9 => {
                        adp = adp.wrapping_add(1);
                        rw(dev, 3, ado, data)
                    }
                    10 => dev.logical(laddr, data, true, false),
                    11 => dev.logical(laddr, data, false, true),
                    12 => dev.logical(laddr, data, true, true),
                    // FRMW: the addressed device reads, all others write
                    14 => {
                        if dev.station_address() == adp {
                            u16::from(dev.read(ado, data, false))
                        } else {
                            u16::from(dev.write(ado, data))
                        }
                    }
                    _ => 0,
                };
                wkc = wkc.wrapping_add(inc);
            }
            if matches!(cmd, 1..=3 | 7..=9) {
                head[2..4].copy_from_slice(&adp.to_le_bytes());
            }
            if corrupt && matches!(cmd, 10..=12) {
                wkc = wkc.wrapping_sub(1);
            }
            tail[0..2].copy_from_slice(&wkc.to_le_bytes());
            at += 10 + len + 2;
            if !more {
                break;
            }
        }
        for dev in self.devices.iter_mut() {
            dev.end_of_frame();
        }
        // Source MAC: locally administered bit set by the first SubDevice.
        buf[6] |= 0x02;
        Some(n)
    }
}

/// `kind`: 1 read, 2 write, 3 read-write (read first). Working counter: +1, +1, +3.
fn rw(dev: &mut Esc, kind: u8, ado: u16, data: &mut [u8]) -> u16 {
    match kind {
        1 => u16::from(dev.read(ado, data, false)),
        2 => u16::from(dev.write(ado, data)),
        _ => {
            let mut tmp = [0u8; 1500];
            let n = data.len().min(tmp.len());
            tmp[..n].copy_from_slice(&data[..n]);
            if !dev.read(ado, data, false) {
                return 0;
            }
            dev.write(ado, &tmp[..n]);
            3
        }
    }
}

/// Calls `f(cmd, len, data)` for each datagram until it returns true; gives whether it did.
fn walk(p: &[u8], mut f: impl FnMut(u8, usize, &[u8]) -> bool) -> bool {
    let mut at = 0;
    while at + 12 <= p.len() {
        let cmd = p[at];
        let lf = u16::from_le_bytes([p[at + 6], p[at + 7]]);
        let len = usize::from(lf & 0x07FF);
        if at + 12 + len > p.len() {
            return false;
        }
        if f(cmd, len, &p[at + 10..at + 10 + len]) {
            return true;
        }
        at += 12 + len;
        if lf & 0x8000 == 0 {
            break;
        }
    }
    false
}

/// A segment shared between the bus block (which drives it) and a test or HIL coupling.
#[derive(Clone)]
pub struct SharedSegment(Arc<Mutex<VirtualSegment>>);

impl SharedSegment {
    pub fn lock(&self) -> MutexGuard<'_, VirtualSegment> {
        match self.0.lock() {
            Ok(g) => g,
            Err(p) => p.into_inner(),
        }
    }
}
