//! An ethercrab MainDevice over a frame link, run cycle by cycle.
//!
//! [`BusMaster::open`] discovers the SubDevices, checks their number, writes the CSP
//! configuration of every drive over CoE in PRE-OP (mode 8 in 0x6060, the interpolation
//! period 0x60C2, and the PDO mapping below via 0x1C12/0x1C13, 0x1600/0x1A00), lets
//! ethercrab size the sync managers and FMMUs from that mapping, and brings the group to OP.
//! [`BusMaster::cycle`] writes the drive outputs, exchanges one process-data frame (LRW of
//! the whole image plus the AL status of every SubDevice) and reads the inputs back.
//!
//! PDO mapping (CSP with the offsets of section 3.3.4's feedforward): outputs (RxPDO 0x1600,
//! 12 bytes) target position 0x607A i32, velocity offset 0x60B1 i32, torque offset 0x60B2
//! i16, controlword 0x6040 u16; inputs (TxPDO 0x1A00, 13 bytes) position actual 0x6064 i32,
//! velocity actual 0x606C i32, statusword 0x6041 u16, modes display 0x6061 i8, current
//! actual 0x6078 i16. Expected working counter per cycle: 3 per drive (LRW read + write).
//!
//! Links: [`Link::Virtual`] runs ethercrab's futures on the calling thread and hands every
//! frame to the in-process [`super::VirtualSegment`] and its reply straight back — fully
//! deterministic: a frame that gets no reply is known to be lost as soon as nothing is left
//! to send, and the cycle's future is dropped (ethercrab releases the frame) instead of
//! waiting for a timeout. [`Link::RawSocket`] sends through a Linux AF_PACKET socket
//! (ethercrab's `tx_rx_task` on its own thread; needs CAP_NET_RAW) and waits for replies
//! with ethercrab's PDU timeout.
//!
//! Distributed clocks ([`BusOptions::dc`]): in PRE-OP, after the CSP configuration, every
//! drive's sync-manager parameters (ETG.1020) get synchronization type DC SYNC0 (2) and the
//! bus cycle as cycle time, ns: 0x1C32:01/02 (outputs), 0x1C33:01/02 (inputs); a drive that
//! refuses either write stops the opening with a [`BusError::Device`] naming the drive, the
//! object and the SDO abort. The shift times (0x1C32:03) are left to the drive (read-only on
//! many). Then ethercrab measures the propagation delays and
//! writes every DC-capable SubDevice's system time offset and delay during discovery, runs
//! `static_sync_iterations` rounds of static drift compensation (FRMW of the reference
//! clock's system time), and — after the CoE configuration, with the process-data image
//! mapped (PRE-OP with PDI) — [`SubDeviceGroup::configure_dc_sync`] sets every drive to
//! SYNC0 with the bus cycle as SYNC0 period (registers 0x0981, 0x0990, 0x09A0, 0x0981).
//! Each cycle then also distributes the reference clock's time (ethercrab's `tx_rx_dc`: an
//! FRMW of 0x0910 in the process-data frame); [`BusMaster::dc_system_time_ns`] is the
//! reference clock's system time of the last good cycle.
//!
//! ethercrab's MainDevice borrows its frame storage for its whole life, so each BusMaster
//! allocates the storage and the MainDevice once and never frees them (about 20 KiB per
//! opened bus; a bus is opened once per block build).

use super::cia402::{MODE_CSP, obj, sync_type};
use super::segment::SharedSegment;
use ethercrab::std::ethercat_now;
use ethercrab::subdevice_group::{DcConfiguration, HasDc, Op};
use ethercrab::{
    DcSync, DefaultLock, MainDevice, MainDeviceConfig, PduRx, PduStorage, PduTx, RetryBehaviour, SubDeviceGroup, SubDeviceState, Timeouts,
};
use std::future::Future;
use std::pin::pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Wake, Waker};
use std::time::{Duration, Instant};

/// Most drives one bus block handles (LOLA: 24 joints).
pub const MAX_DRIVES: usize = 24;
const MAX_PDI: usize = 1024;
/// Group capacity (ethercrab needs a power of two).
const GROUP_CAP: usize = 32;
const FRAMES: usize = 16;
const FRAME_DATA: usize = PduStorage::element_size(1100);
/// Bytes of the outputs and inputs of one drive.
pub const OUT_BYTES: usize = 12;
pub const IN_BYTES: usize = 13;

type Storage = PduStorage<FRAMES, FRAME_DATA>;
type OpGroup = SubDeviceGroup<GROUP_CAP, MAX_PDI, DefaultLock, Op>;
type OpGroupDc = SubDeviceGroup<GROUP_CAP, MAX_PDI, DefaultLock, Op, HasDc>;

/// The group in OP, with or without a DC configuration.
enum Group {
    Plain(OpGroup),
    Dc(OpGroupDc),
}

/// What the bus block writes to one drive each bus cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DriveOutputs {
    pub target_position: i32,
    pub velocity_offset: i32,
    pub torque_offset: i16,
    pub controlword: u16,
}

/// What one drive reports each bus cycle.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DriveInputs {
    pub position_actual: i32,
    pub velocity_actual: i32,
    pub statusword: u16,
    pub mode_display: i8,
    pub current_actual: i16,
}

/// Result of one bus cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CycleOutcome {
    /// The frame came back with the expected working counter; inputs are fresh.
    Ok,
    /// The frame came back with another working counter; inputs are not used.
    BadWkc { got: u16, expected: u16 },
    /// No reply (lost frame, timeout).
    Lost,
    /// ethercrab reported an error (the text is in [`BusMaster::last_error`]).
    Error,
}

/// Errors opening the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("EtherCAT link {link}: {reason}")]
    Link { link: String, reason: String },
    #[error("EtherCAT discovery: expected {expected} SubDevices, found {found}")]
    Count { expected: usize, found: usize },
    #[error("EtherCAT {stage}: {source}")]
    Ethercrab {
        stage: String,
        #[source]
        source: ethercrab::error::Error,
    },
    #[error("EtherCAT {stage}: no answer within {timeout_ms} ms")]
    Timeout { stage: String, timeout_ms: u64 },
    #[error("EtherCAT SubDevice {index} ({name}): {what}")]
    Device { index: usize, name: String, what: String },
}

/// Frame link of a bus.
pub enum Link {
    /// The in-process virtual segment.
    Virtual(SharedSegment),
    /// A Linux network interface (raw AF_PACKET socket, CAP_NET_RAW).
    RawSocket { interface: String },
}

/// Options of [`BusMaster::open`].
#[derive(Debug, Clone)]
pub struct BusOptions {
    /// Expected number of drives.
    pub drives: usize,
    /// Bus cycle, s (written to 0x60C2).
    pub cycle_s: f64,
    /// PDU timeout on the raw socket link.
    pub pdu_timeout: Duration,
    /// Time allowed for discovery and the state transitions.
    pub init_timeout: Duration,
    /// Distributed clocks: SYNC0 on every drive (module doc); `None`: SM-synchronous.
    pub dc: Option<DcOptions>,
}

/// Distributed-clock configuration of [`BusOptions::dc`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DcOptions {
    /// SYNC0 period (the bus cycle).
    pub sync0_period: Duration,
    /// SYNC0 shift: how long after the pulse the MainDevice's next frame is due.
    pub sync0_shift: Duration,
    /// Delay of the first SYNC0 pulse after configuration.
    pub start_delay: Duration,
    /// Rounds of static drift compensation during discovery.
    pub static_sync_iterations: u32,
}

impl Default for BusOptions {
    fn default() -> Self {
        BusOptions {
            drives: 24,
            cycle_s: 0.00025,
            pdu_timeout: Duration::from_micros(1000),
            init_timeout: Duration::from_secs(10),
            dc: None,
        }
    }
}

/// The in-process frame pump of the virtual link. It is also the waker ethercrab calls when a
/// frame becomes sendable, so a frame is answered before its future first waits for the
/// reply — no PDU timer is armed (and nothing allocated) in a normal cycle.
struct Pump {
    inner: Mutex<PumpInner>,
}

struct PumpInner {
    tx: PduTx<'static>,
    rx: PduRx<'static>,
    seg: SharedSegment,
    reply: Vec<u8>,
    waker: Option<Waker>,
}

impl PumpInner {
    /// Sends every sendable frame; gives whether anything was sent.
    fn pump(&mut self) -> bool {
        let mut sent = false;
        while let Some(frame) = self.tx.next_sendable_frame() {
            let mut answer = None;
            let (seg, reply) = (&self.seg, &mut self.reply);
            let r = frame.send_blocking(|bytes| {
                answer = seg.lock().process_frame(bytes, reply);
                Ok(bytes.len())
            });
            sent = true;
            if r.is_ok()
                && let Some(n) = answer
            {
                let _ = self.rx.receive_frame(&self.reply[..n]);
            }
        }
        // ethercrab takes the waker when it wakes it: register again.
        if let Some(w) = &self.waker {
            self.tx.replace_waker(w);
        }
        sent
    }
}

impl Wake for Pump {
    fn wake(self: Arc<Self>) {
        self.wake_by_ref();
    }

    fn wake_by_ref(self: &Arc<Self>) {
        // Re-entrant wakes (from inside a pump) are skipped: the running pump sends the frame.
        if let Ok(mut g) = self.inner.try_lock() {
            g.pump();
        }
    }
}

impl Pump {
    fn pump(&self) -> bool {
        match self.inner.try_lock() {
            Ok(mut g) => g.pump(),
            Err(_) => false,
        }
    }
}

enum Driver {
    Virtual(Arc<Pump>),
    Raw,
}

/// The MainDevice and its group of drives in OP (module doc).
pub struct BusMaster {
    md: &'static MainDevice<'static>,
    group: Group,
    driver: Driver,
    dc_time: Option<u64>,
    /// SYNC0 phase error of the last good DC cycle, ns (see [`BusMaster::sync0_phase_error_ns`]).
    phase_error: Option<i64>,
    /// SYNC0 period and shift, ns.
    dc_period_ns: u64,
    dc_shift_ns: u64,
    /// The DC time relates to the host's time (a real link, or a virtual segment on a host clock).
    dc_follows_host: bool,
    n: usize,
    pub last_error: Option<String>,
    pub names: Vec<String>,
}

impl Driver {
    fn pump(&mut self) -> bool {
        match self {
            Driver::Virtual(p) => p.pump(),
            Driver::Raw => false,
        }
    }

    /// Runs a future to completion. Virtual link: polls and pumps until done, or until
    /// nothing is left to send (`None`: a frame got no reply) — or, with `patient`, keeps
    /// polling until `deadline` (ethercrab's wait loops poll timers). Raw link: blocks.
    fn run<F: Future>(&mut self, fut: F, patient: bool, deadline: Instant) -> Option<F::Output> {
        match self {
            Driver::Raw => {
                let fut = pin!(fut);
                futures_lite::future::block_on(futures_lite::future::or(async { Some(fut.await) }, async {
                    async_io::Timer::at(deadline).await;
                    None
                }))
            }
            Driver::Virtual(_) => {
                let mut fut = pin!(fut);
                let mut cx = Context::from_waker(Waker::noop());
                loop {
                    if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
                        return Some(v);
                    }
                    if !self.pump() {
                        if let Poll::Ready(v) = fut.as_mut().poll(&mut cx) {
                            return Some(v);
                        }
                        if !patient || Instant::now() > deadline {
                            return None;
                        }
                        std::thread::yield_now();
                    }
                }
            }
        }
    }
}

fn crab(stage: &str) -> impl FnOnce(ethercrab::error::Error) -> BusError + '_ {
    move |source| BusError::Ethercrab { stage: stage.to_string(), source }
}

impl BusMaster {
    /// Discovers and configures the drives and brings them to OP (module doc).
    pub fn open(link: Link, o: &BusOptions) -> Result<BusMaster, BusError> {
        if o.drives == 0 || o.drives > MAX_DRIVES {
            return Err(BusError::Count { expected: o.drives, found: 0 });
        }
        let storage: &'static Storage = Box::leak(Box::new(Storage::new()));
        let (tx, rx, pdu_loop) =
            storage.try_split().map_err(|()| BusError::Link { link: "storage".into(), reason: "frame storage already split".into() })?;
        let virtual_link = matches!(link, Link::Virtual(_));
        let dc_follows_host = match &link {
            Link::Virtual(seg) => seg.lock().follows_host_time(),
            Link::RawSocket { .. } => true,
        };
        let timeouts = Timeouts {
            // In process a reply is there before the future is polled again; the timeout only
            // guards against a stalled process (lost frames are detected without it).
            pdu: if virtual_link { Duration::from_secs(2) } else { o.pdu_timeout },
            state_transition: o.init_timeout,
            mailbox_response: Duration::from_millis(1000),
            // An EEPROM wait spans PDU round trips: not shorter than one PDU timeout (ethercrab's
            // 10 ms default times out on a loaded machine).
            eeprom: o.pdu_timeout.max(Duration::from_millis(10)),
            ..Timeouts::default()
        };
        let config = MainDeviceConfig {
            dc_static_sync_iterations: o.dc.map_or(0, |d| d.static_sync_iterations),
            retry_behaviour: RetryBehaviour::None,
        };
        let md: &'static MainDevice<'static> = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, config)));
        let mut driver = match link {
            Link::Virtual(seg) => {
                let pump = Arc::new(Pump { inner: Mutex::new(PumpInner { tx, rx, seg, reply: vec![0u8; 1600], waker: None }) });
                let waker = Waker::from(pump.clone());
                if let Ok(mut g) = pump.inner.lock() {
                    g.tx.replace_waker(&waker);
                    g.waker = Some(waker);
                }
                Driver::Virtual(pump)
            }
            Link::RawSocket { interface } => {
                super::raw::spawn_tx_rx(&interface, tx, rx)?;
                Driver::Raw
            }
        };
        let deadline = Instant::now() + o.init_timeout;
        let tmo = |stage: &str| BusError::Timeout { stage: stage.into(), timeout_ms: o.init_timeout.as_millis() as u64 };
        let group = driver
            .run(md.init_single_group::<GROUP_CAP, MAX_PDI>(ethercat_now), true, deadline)
            .ok_or_else(|| tmo("discovery"))?
            .map_err(crab("discovery"))?;
        if group.len() != o.drives {
            return Err(BusError::Count { expected: o.drives, found: group.len() });
        }
        let mut group = group;
        let mut names = Vec::with_capacity(group.len());
        let period_us = (o.cycle_s * 1e6).round().clamp(1.0, 255.0) as u8;
        for i in 0..group.len() {
            let sd = group.subdevice(md, i).map_err(crab("subdevice"))?;
            names.push(sd.name().to_string());
            let stage = format!("CoE configuration of SubDevice {i}");
            let rx_map: [u32; 4] = [0x607A_0020, 0x60B1_0020, 0x60B2_0010, 0x6040_0010];
            let tx_map: [u32; 5] = [0x6064_0020, 0x606C_0020, 0x6041_0010, 0x6061_0008, 0x6078_0010];
            let fut = async {
                sd.sdo_write(obj::MODES_OF_OPERATION, 0, MODE_CSP).await?;
                sd.sdo_write(obj::INTERPOLATION_PERIOD, 1, period_us).await?;
                sd.sdo_write(obj::INTERPOLATION_PERIOD, 2, -6i8).await?;
                for (assign, map, entries) in
                    [(obj::RXPDO_ASSIGN, obj::RXPDO_MAP, &rx_map[..]), (obj::TXPDO_ASSIGN, obj::TXPDO_MAP, &tx_map[..])]
                {
                    sd.sdo_write(assign, 0, 0u8).await?;
                    sd.sdo_write(map, 0, 0u8).await?;
                    for (k, e) in entries.iter().enumerate() {
                        sd.sdo_write(map, k as u8 + 1, *e).await?;
                    }
                    sd.sdo_write(map, 0, entries.len() as u8).await?;
                    sd.sdo_write(assign, 1, map).await?;
                    sd.sdo_write(assign, 0, 1u8).await?;
                }
                Ok::<(), ethercrab::error::Error>(())
            };
            driver.run(fut, true, deadline).ok_or_else(|| tmo(&stage))?.map_err(crab(&stage))?;
            if let Some(dc) = o.dc {
                // ETG.1020 sync-manager parameters: outputs (SM2) and inputs (SM3) on SYNC0
                // with the bus cycle, in PRE-OP before SAFE-OP.
                let cycle_ns = u32::try_from(dc.sync0_period.as_nanos()).unwrap_or(u32::MAX);
                let name = sd.name().to_string();
                for index in [obj::SM_OUTPUT_PARAMS, obj::SM_INPUT_PARAMS] {
                    let refused = |what: String| {
                        let name = name.clone();
                        move |e: ethercrab::error::Error| BusError::Device { index: i, name, what: format!("{what} ({e})") }
                    };
                    let st = format!("sync mode of SubDevice {i} ({index:#06X})");
                    driver
                        .run(sd.sdo_write(index, 1, sync_type::DC_SYNC0), true, deadline)
                        .ok_or_else(|| tmo(&st))?
                        .map_err(refused(format!("refused synchronization type DC SYNC0 (2) in {index:#06X}:01")))?;
                    driver
                        .run(sd.sdo_write(index, 2, cycle_ns), true, deadline)
                        .ok_or_else(|| tmo(&st))?
                        .map_err(refused(format!("refused the cycle time {cycle_ns} ns in {index:#06X}:02")))?;
                }
            }
        }
        let group = match o.dc {
            None => Group::Plain(
                driver.run(group.into_op(md), true, deadline).ok_or_else(|| tmo("transition to OP"))?.map_err(crab("transition to OP"))?,
            ),
            Some(dc) => {
                for mut sd in group.iter_mut(md) {
                    sd.set_dc_sync(DcSync::Sync0);
                }
                let pdi = driver
                    .run(group.into_pre_op_pdi(md), true, deadline)
                    .ok_or_else(|| tmo("process-data mapping"))?
                    .map_err(crab("process-data mapping"))?;
                let conf = DcConfiguration { start_delay: dc.start_delay, sync0_period: dc.sync0_period, sync0_shift: dc.sync0_shift };
                let pdi = driver
                    .run(pdi.configure_dc_sync(md, conf), true, deadline)
                    .ok_or_else(|| tmo("SYNC0 configuration"))?
                    .map_err(crab("SYNC0 configuration"))?;
                Group::Dc(
                    driver
                        .run(pdi.into_op(md), true, deadline)
                        .ok_or_else(|| tmo("transition to OP"))?
                        .map_err(crab("transition to OP"))?,
                )
            }
        };
        match &group {
            Group::Plain(g) => check_sizes(g, md, &names)?,
            Group::Dc(g) => check_sizes(g, md, &names)?,
        }
        let (dc_period_ns, dc_shift_ns) = o.dc.map_or((0, 0), |d| (d.sync0_period.as_nanos() as u64, d.sync0_shift.as_nanos() as u64));
        Ok(BusMaster {
            md,
            group,
            driver,
            dc_time: None,
            phase_error: None,
            dc_period_ns,
            dc_shift_ns,
            dc_follows_host,
            n: o.drives,
            last_error: None,
            names,
        })
    }

    pub fn len(&self) -> usize {
        self.n
    }

    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Whether the drives run on SYNC0 (distributed clocks configured).
    pub fn has_dc(&self) -> bool {
        matches!(self.group, Group::Dc(_))
    }

    /// The DC reference clock's system time of the last cycle that read it, ns.
    pub fn dc_system_time_ns(&self) -> Option<u64> {
        self.dc_time
    }

    /// How late the last good cycle's frame passed the DC reference clock against where
    /// ethercrab's cycle timing wants it — `sync0_shift` after a SYNC0 pulse (its
    /// `next_cycle_wait` is one period exactly then) — in ns, wrapped to ±half a period;
    /// positive: late. `None` without distributed clocks, or when the DC time does not relate
    /// to when the frame was sent (a virtual segment on its deterministic frame clock).
    pub fn sync0_phase_error_ns(&self) -> Option<i64> {
        self.phase_error.filter(|_| self.dc_follows_host)
    }

    /// Working counter of a good cycle.
    pub fn expected_wkc(&self) -> u16 {
        3 * self.n as u16
    }

    /// One bus cycle: writes `outputs`, exchanges the process data, and on success reads
    /// `inputs` and the AL state of every SubDevice (`al_op[i]`: SubDevice i reported OP).
    pub fn cycle(&mut self, outputs: &[DriveOutputs], inputs: &mut [DriveInputs], al_op: &mut [bool]) -> CycleOutcome {
        match &self.group {
            Group::Plain(g) => write_outputs(g, self.md, outputs),
            Group::Dc(g) => write_outputs(g, self.md, outputs),
        }
        let deadline = Instant::now() + Duration::from_secs(2);
        let (md, driver) = (self.md, &mut self.driver);
        let r = match &self.group {
            Group::Plain(g) => driver.run(g.tx_rx(md), false, deadline).map(|r| r.map(|x| (x.working_counter, x.subdevice_states, None))),
            Group::Dc(g) => driver
                .run(g.tx_rx_dc(md), false, deadline)
                .map(|r| r.map(|x| (x.working_counter, x.subdevice_states, Some((x.extra.dc_system_time, x.extra.cycle_start_offset))))),
        };
        let (wkc, states, dc_time) = match r {
            None => return CycleOutcome::Lost,
            Some(Err(ethercrab::error::Error::Timeout(_))) => return CycleOutcome::Lost,
            Some(Err(e)) => {
                self.last_error = Some(e.to_string());
                return CycleOutcome::Error;
            }
            Some(Ok(resp)) => resp,
        };
        let expected = self.expected_wkc();
        if wkc != expected {
            return CycleOutcome::BadWkc { got: wkc, expected };
        }
        if let Some((t, offset)) = dc_time {
            self.dc_time = Some(t);
            let p = self.dc_period_ns as i64;
            let e = (offset.as_nanos() as i64 - self.dc_shift_ns as i64).rem_euclid(p.max(1));
            self.phase_error = Some(if e >= p / 2 { e - p } else { e });
        }
        for (i, st) in states.iter().enumerate() {
            if let Some(a) = al_op.get_mut(i) {
                *a = *st == SubDeviceState::Op;
            }
        }
        match &self.group {
            Group::Plain(g) => read_inputs(g, self.md, inputs),
            Group::Dc(g) => read_inputs(g, self.md, inputs),
        }
        CycleOutcome::Ok
    }
}

type AnyGroup<DC> = SubDeviceGroup<GROUP_CAP, MAX_PDI, DefaultLock, Op, DC>;

fn check_sizes<DC>(group: &AnyGroup<DC>, md: &MainDevice<'_>, names: &[String]) -> Result<(), BusError> {
    for (i, sd) in group.iter(md).enumerate() {
        let io = sd.io_raw();
        if io.outputs().len() != OUT_BYTES || io.inputs().len() != IN_BYTES {
            return Err(BusError::Device {
                index: i,
                name: names.get(i).cloned().unwrap_or_default(),
                what: format!(
                    "expected {OUT_BYTES} output and {IN_BYTES} input bytes of the CSP mapping, found {} and {}",
                    io.outputs().len(),
                    io.inputs().len()
                ),
            });
        }
    }
    Ok(())
}

fn write_outputs<DC>(group: &AnyGroup<DC>, md: &MainDevice<'_>, outputs: &[DriveOutputs]) {
    for (i, sd) in group.iter(md).enumerate() {
        let Some(o) = outputs.get(i) else { break };
        let mut io = sd.io_raw_mut();
        let b = io.outputs();
        if b.len() >= OUT_BYTES {
            b[0..4].copy_from_slice(&o.target_position.to_le_bytes());
            b[4..8].copy_from_slice(&o.velocity_offset.to_le_bytes());
            b[8..10].copy_from_slice(&o.torque_offset.to_le_bytes());
            b[10..12].copy_from_slice(&o.controlword.to_le_bytes());
        }
    }
}

fn read_inputs<DC>(group: &AnyGroup<DC>, md: &MainDevice<'_>, inputs: &mut [DriveInputs]) {
    for (i, sd) in group.iter(md).enumerate() {
        let Some(d) = inputs.get_mut(i) else { break };
        let io = sd.io_raw();
        let b = io.inputs();
        if b.len() >= IN_BYTES {
            *d = DriveInputs {
                position_actual: i32::from_le_bytes([b[0], b[1], b[2], b[3]]),
                velocity_actual: i32::from_le_bytes([b[4], b[5], b[6], b[7]]),
                statusword: u16::from_le_bytes([b[8], b[9]]),
                mode_display: b[10] as i8,
                current_actual: i16::from_le_bytes([b[11], b[12]]),
            };
        }
    }
}
