//! EthercatBus: LOLA's joint drives on EtherCAT — CiA 402 servo drives in cyclic synchronous
//! position mode behind an ethercrab MainDevice (thesis section 3.2.2: ELMO Gold drives on
//! EtherCAT; section 3.3.4: target data generated at 1 kHz, the bus cycling at 4 kHz and
//! interpolating between the control ticks).
//!
//! Each step takes the controller's motor-side targets `theta_d` (rad, URDF joint order, the
//! same ports the simulated robot takes), runs `bus_cycles_per_tick` bus cycles and publishes
//! the drives' feedback. A target holds for `cycles_per_target` bus cycles (the interpolation
//! period; default: `bus_cycles_per_tick`); over them the target position is interpolated
//! linearly from the previous target to the new one (reached at the period's last cycle), the
//! velocity offset 0x60B1 (`theta_dot_ff`) and torque offset 0x60B2 (`torque_ff`, in ‰ of
//! `rated_torque_nm`) are held.
//!
//! Bus timing — two ways to run the 4 kHz bus under the 1 kHz control:
//! - **paced** (the shipped graphs): the block in a 4 kHz rate group of its own,
//!   `bus_cycles_per_tick: 1, cycles_per_target: 4` — one bus cycle per 250 µs release, so in
//!   a real-time run the frames leave evenly spaced. The 1 kHz targets reach the block
//!   through the framework's logical execution time: a target of the control tick at k ms is
//!   visible from (k + 1) ms on, and the block takes its inputs as a new target at the first
//!   cycle of each interpolation period (releases whose index is a multiple of 4, i.e. at
//!   whole milliseconds), so the producer must run at the bus rate / `cycles_per_target` with
//!   its default latency. The drives receive exactly the frames of the burst timing (same
//!   targets, same cycles; `hw/tests/ethercat_block.rs` compares them bit for bit). What
//!   changes is when 1 kHz consumers see the feedback: the cycle at k + 0.75 ms is visible
//!   at (k + 1) ms, one control tick later than in the burst timing, where the feedback of
//!   the four cycles was available within the same logical tick.
//! - **burst**: the block in the 1 kHz group, `bus_cycles_per_tick: 4`: the four cycles run
//!   back to back inside one step (in a real-time run: four frames within microseconds, then
//!   nothing for ~0.9 ms).
//!
//! Conversion per drive `i`: `counts = direction_i · θ · counts_per_rev_i / 2π + offset_counts_i`; joint angles
//! `q = θ / gear_ratio_i` (Table 3.1 gear ratios, 11520 counts per motor revolution in
//! section 3.2.2; LOLA's values are in `graphs/lola_hw.ron`). A commanded position never
//! moves faster than `max_motor_speed_rad_s`, and a drive that becomes enabled starts from
//! its actual position, so enabling never makes a jump.
//!
//! CiA 402: every cycle each drive's controlword follows its statusword (shutdown → switch
//! on → enable operation); `drive_state` publishes the state codes (0 not ready, 1 switch-on
//! disabled, 2 ready, 3 switched on, 4 operation enabled, 5 quick stop, 6 fault reaction,
//! 7 fault; 255 for unused slots).
//!
//! Watchdog: a cycle is good if its frame came back with working counter 3 × drives (every
//! drive read and wrote its process data) and every SubDevice reported OP. Up to
//! `watchdog_cycles − 1` consecutive bad or missing cycles are ridden through (feedback held).
//! `watchdog_cycles` in a row, a drive in fault, or a SubDevice that left OP latch the bus
//! fault: targets are frozen at the last commanded positions (velocity and torque offsets
//! 0) for `quick_stop_after_cycles`, then every drive is commanded quick stop; `fault` is
//! raised and `fault_event` fires once (payload: the reason code, 1 watchdog, 2 drive fault,
//! 3 SubDevice left OP). The bus never resumes by itself: only a pulse on `reset` clears the
//! latch, after which faulted drives get a fault-reset edge, quick-stopped drives are
//! switched off, and all are enabled again from their actual positions.
//!
//! Timing: the block has no direct feedthrough — like the simulated robot, its outputs at tick
//! k come from the inputs of tick k − 1 (the 1 ms transport of targets and feedback), which
//! also breaks the loops controller → drives → controller.
//!
//! Determinism: the bus cycles run inside `step()` on the thread of the block's rate group,
//! so a lockstep and a real-time run see the same frames in the same order; with the virtual
//! segment the whole exchange is in process and bit-reproducible. On the raw socket the bus
//! is opened when the block is prepared (`Block::prepare`: before the run's first release,
//! on the bus group's thread; not at build, so `gaitflow check` works without the robot),
//! which blocks until the drives are in OP; the runner starts its release clock only after
//! that, so the first cycles are as evenly spaced as the later ones.
//!
//! Distributed clocks (`distributed_clocks: true`): ethercrab configures every drive for
//! SYNC0 with the bus cycle as period (`sync0_shift_us` after the pulse the frame is due,
//! first pulse `dc_start_delay_us` after configuration, `dc_static_sync_iterations` rounds
//! of static drift compensation at discovery — see [`super::master`]), and every cycle
//! distributes the reference clock's time; in PRE-OP each drive's sync-manager parameters
//! 0x1C32/0x1C33 are set to DC SYNC0 with the bus cycle. The virtual segment then emulates
//! DC-capable ESCs (see [`super::esc`]).
//!
//! Following SYNC0 (`follow_sync0`, on by default with distributed clocks): the runner
//! releases the bus group by its own clock (`CLOCK_MONOTONIC`), the drives latch at SYNC0 by
//! the reference drive's clock, and the two drift apart (tens of ppm: a cycle of slip within
//! seconds to minutes). So each step the block reports how late its first frame passed the
//! reference clock against where ethercrab's DC cycle timing wants it (`sync0_shift_us`
//! after a SYNC0 pulse, the point where ethercrab's `next_cycle_wait` is exactly one period;
//! wrapped to ± half a cycle) with `Cx::follow_clock`, and a paced real-time run moves the
//! release clock of the whole program to keep that error near zero (the framework's
//! `PhaseLock`). Reported only when the DC time relates to when frames are sent: on a raw
//! socket, or on a virtual segment with `clock: Host(drift_ppm)`; on the default
//! deterministic frame clock the phase is constant and nothing is reported. The summary
//! gives the phase errors after the first second.
//!
//! Hardware in the loop (virtual link only): outputs `sim_theta_d` / `sim_theta_dot_ff` are
//! the target position / velocity offset the virtual drives received in the tick's last
//! cycle (motor rad, rad/s) — wire them to a simulated robot's servo inputs — and input
//! `sim_theta` (optional) makes the drives report that motor position instead of their own
//! first-order model.
//!
//! Inputs: `theta_d` (Vector24, required), `theta_dot_ff`, `torque_ff`, `sim_theta`
//! (Vector24, optional), `reset` (pulse). Outputs: `theta`, `theta_dot` (motor rad, rad/s),
//! `q` (joint rad), `current` (‰ of rated, as the drives report it) (Vector24), `drive_state`
//! ([u8; 24]), `fault` (bool, latched), `fault_event` (event, u32 reason), `bus_ok` (bool:
//! every cycle of this step good), `bad_cycles` (u64, cumulative), `sim_theta_d`,
//! `sim_theta_dot_ff` (Vector24).
//! Params: `link` (`Virtual(drives: 24, cycle_s: 0.00025, tau_s: 0.005, ...)` — see
//! [`super::SegmentParams`] — or `RawSocket(interface: "eth0")`), `drives` (24),
//! `bus_cycles_per_tick` (4), `cycles_per_target` (0: = `bus_cycles_per_tick`), `counts_per_rev` (per drive, default 11520), `gear_ratio`
//! (per drive, default 100), `direction` (±1, default 1), `offset_counts` (0), `rated_torque_nm`
//! (1.0), `max_motor_speed_rad_s` (700), `watchdog_cycles` (4), `quick_stop_after_cycles` (4),
//! `pdu_timeout_us` (raw socket, 1000), `distributed_clocks` (false), `sync0_shift_us` (0),
//! `dc_start_delay_us` (100000), `dc_static_sync_iterations` (1000), `follow_sync0` (true).

use super::cia402::{DriveState, next_controlword};
use super::master::{BusMaster, BusOptions, CycleOutcome, DcOptions, DriveInputs, DriveOutputs, Link, MAX_DRIVES};
use super::segment::{SegmentParams, SharedSegment, VirtualSegment};
use gaitflow_framework::prelude::*;
use nalgebra::SVector;
use std::f64::consts::TAU;
use std::time::Duration;

type V24 = SVector<f64, 24>;

/// Frame link of the bus block.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub enum LinkParams {
    /// The in-process virtual segment (simulated drives).
    Virtual(SegmentParams),
    /// A network interface (Linux raw socket, CAP_NET_RAW).
    RawSocket { interface: String },
}

impl Default for LinkParams {
    fn default() -> Self {
        LinkParams::Virtual(SegmentParams::default())
    }
}

/// Params of [`EthercatBus`] (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EthercatBusParams {
    pub link: LinkParams,
    pub drives: usize,
    /// Bus cycles per step of the block: 4 runs four cycles back to back in a 1 kHz step
    /// (burst timing), 1 runs one cycle per step of a 4 kHz block (paced timing).
    pub bus_cycles_per_tick: u32,
    /// Bus cycles per control target (the interpolation period in cycles); 0: as many as
    /// `bus_cycles_per_tick` (a new target every step).
    pub cycles_per_target: u32,
    /// Encoder counts per motor revolution (one value for all, or one per drive).
    pub counts_per_rev: Vec<f64>,
    /// Gear ratios motor : joint (one value or one per drive).
    pub gear_ratio: Vec<f64>,
    /// +1 or −1 per drive (one value or one per drive).
    pub direction: Vec<f64>,
    /// Counts at θ = 0 (one value or one per drive).
    pub offset_counts: Vec<i32>,
    /// Rated motor torque for the 0x60B2 ‰ scaling, N·m (one value or one per drive).
    pub rated_torque_nm: Vec<f64>,
    pub max_motor_speed_rad_s: f64,
    pub watchdog_cycles: u32,
    pub quick_stop_after_cycles: u32,
    pub pdu_timeout_us: u64,
    /// Distributed clocks: every drive on SYNC0 with the bus cycle as period (module doc).
    pub distributed_clocks: bool,
    /// SYNC0 shift, µs (0 ≤ shift < bus cycle).
    pub sync0_shift_us: f64,
    /// Delay of the first SYNC0 pulse after configuration, µs.
    pub dc_start_delay_us: f64,
    /// Rounds of static drift compensation during discovery.
    pub dc_static_sync_iterations: u32,
    /// With distributed clocks: make the runner's release clock follow SYNC0 (module doc).
    pub follow_sync0: bool,
}

impl Default for EthercatBusParams {
    fn default() -> Self {
        EthercatBusParams {
            link: LinkParams::default(),
            drives: 24,
            bus_cycles_per_tick: 4,
            cycles_per_target: 0,
            counts_per_rev: vec![11520.0],
            gear_ratio: vec![100.0],
            direction: vec![1.0],
            offset_counts: vec![0],
            rated_torque_nm: vec![1.0],
            max_motor_speed_rad_s: 700.0,
            watchdog_cycles: 4,
            quick_stop_after_cycles: 4,
            pdu_timeout_us: 1000,
            distributed_clocks: false,
            sync0_shift_us: 0.0,
            dc_start_delay_us: 100_000.0,
            dc_static_sync_iterations: 1000,
            follow_sync0: true,
        }
    }
}

fn per_drive<T: Copy + std::fmt::Debug>(name: &str, v: &[T], n: usize) -> Result<[T; MAX_DRIVES], String> {
    match v.len() {
        1 => Ok([v[0]; MAX_DRIVES]),
        l if l == n => {
            let mut a = [v[0]; MAX_DRIVES];
            a[..n].copy_from_slice(v);
            Ok(a)
        }
        l => Err(format!("{name}: expected 1 value or one per drive ({n}), found {l}")),
    }
}

/// Per-drive unit conversion (module doc).
#[derive(Debug, Clone)]
pub struct Conversion {
    counts_per_rad: [f64; MAX_DRIVES],
    gear: [f64; MAX_DRIVES],
    offset: [i32; MAX_DRIVES],
    per_mille_per_nm: [f64; MAX_DRIVES],
}

impl Conversion {
    pub fn new(p: &EthercatBusParams) -> Result<Conversion, String> {
        let n = p.drives;
        let cpr = per_drive("counts_per_rev", &p.counts_per_rev, n)?;
        let gear = per_drive("gear_ratio", &p.gear_ratio, n)?;
        let dir = per_drive("direction", &p.direction, n)?;
        let offset = per_drive("offset_counts", &p.offset_counts, n)?;
        let rated = per_drive("rated_torque_nm", &p.rated_torque_nm, n)?;
        let mut c = Conversion { counts_per_rad: [0.0; MAX_DRIVES], gear, offset, per_mille_per_nm: [0.0; MAX_DRIVES] };
        for i in 0..n {
            if !(cpr[i].is_finite() && cpr[i] > 0.0) {
                return Err(format!("counts_per_rev of drive {i} must be > 0, found {}", cpr[i]));
            }
            if !(gear[i].is_finite() && gear[i] != 0.0) {
                return Err(format!("gear_ratio of drive {i} must be finite and non-zero, found {}", gear[i]));
            }
            if dir[i] != 1.0 && dir[i] != -1.0 {
                return Err(format!("direction of drive {i} must be 1 or -1, found {}", dir[i]));
            }
            if !(rated[i].is_finite() && rated[i] > 0.0) {
                return Err(format!("rated_torque_nm of drive {i} must be > 0, found {}", rated[i]));
            }
            c.counts_per_rad[i] = dir[i] * cpr[i] / TAU;
            c.per_mille_per_nm[i] = 1000.0 / rated[i];
        }
        Ok(c)
    }

    /// Motor angle → counts (continuous).
    pub fn counts(&self, i: usize, theta_rad: f64) -> f64 {
        theta_rad * self.counts_per_rad[i] + f64::from(self.offset[i])
    }

    /// Counts → motor angle.
    pub fn theta(&self, i: usize, counts: f64) -> f64 {
        (counts - f64::from(self.offset[i])) / self.counts_per_rad[i]
    }

    pub fn counts_per_s(&self, i: usize, rad_per_s: f64) -> f64 {
        rad_per_s * self.counts_per_rad[i]
    }

    pub fn rad_per_s(&self, i: usize, counts_per_s: f64) -> f64 {
        counts_per_s / self.counts_per_rad[i]
    }

    pub fn per_mille(&self, i: usize, torque_nm: f64) -> f64 {
        torque_nm * self.per_mille_per_nm[i]
    }

    pub fn joint(&self, i: usize, theta_rad: f64) -> f64 {
        theta_rad / self.gear[i]
    }
}

fn sat_i32(x: f64) -> i32 {
    if x.is_finite() { x.round().clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32 } else { 0 }
}

fn sat_i16(x: f64) -> i16 {
    if x.is_finite() { x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16 } else { 0 }
}

/// Why the bus fault latched (`fault_event` payload).
pub mod reason {
    pub const WATCHDOG: u32 = 1;
    pub const DRIVE_FAULT: u32 = 2;
    pub const LEFT_OP: u32 = 3;
}

/// Counters of the bus block (its summary line).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusCounters {
    pub cycles: u64,
    pub lost: u64,
    pub bad_wkc: u64,
    pub errors: u64,
    pub longest_bad_run: u32,
    pub faults: u64,
    pub resets: u64,
}

/// The bus logic without the framework: interpolation, CiA 402 sequencing, watchdog.
pub struct BusCore {
    pub master: Option<BusMaster>,
    pending_link: Option<(String, BusOptions)>,
    conv: Conversion,
    n: usize,
    k: u32,
    /// The bus cycle, s.
    pub cycle_s: f64,
    /// Bus cycles per control target.
    cpt: u32,
    /// Position of the next cycle within the interpolation period, 0..cpt.
    phase: u32,
    max_step_counts: [f64; MAX_DRIVES],
    watchdog: u32,
    qs_after: u32,
    out: [DriveOutputs; MAX_DRIVES],
    inp: [DriveInputs; MAX_DRIVES],
    al_op: [bool; MAX_DRIVES],
    /// Commanded position, counts (continuous).
    cmd: [f64; MAX_DRIVES],
    /// The interpolation segment: from the previous target to the current one, counts.
    seg_from: [f64; MAX_DRIVES],
    seg_to: [f64; MAX_DRIVES],
    /// Velocity and torque offsets of the current target, held over its period.
    vel: [i32; MAX_DRIVES],
    tq: [i16; MAX_DRIVES],
    /// The current target had a non-finite component.
    nan_target: bool,
    have_target: bool,
    have_feedback: bool,
    bad_run: u32,
    latched: Option<u32>,
    latched_cycles: u32,
    resetting: bool,
    pub counters: BusCounters,
    follow_sync0: bool,
    pub sync0_phase: PhaseStats,
    pub segment: Option<SharedSegment>,
    last_sim: ([f64; MAX_DRIVES], [f64; MAX_DRIVES]),
}

/// One tick's inputs to [`BusCore::tick`].
pub struct TickInputs<'a> {
    pub theta_d: &'a V24,
    pub theta_dot_ff: &'a V24,
    pub torque_ff: &'a V24,
    pub sim_theta: Option<&'a V24>,
    pub reset: bool,
}

/// One tick's result.
#[derive(Debug, Clone, Copy, Default)]
pub struct TickResult {
    pub all_good: bool,
    /// Set in the tick the fault latched: the reason.
    pub new_fault: Option<u32>,
    pub nan_target: bool,
    /// SYNC0 phase error of the step's first cycle, ns (module doc), when it is followed.
    pub phase_error_ns: Option<i64>,
}

/// The SYNC0 phase errors the block reported (module doc).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct PhaseStats {
    pub reports: u64,
    pub last_ns: i64,
    /// Over the reports after the first second of cycles (the lock-in).
    pub max_abs_ns: u64,
    pub sum_sq_ns2: f64,
    pub counted: u64,
}

impl PhaseStats {
    pub fn rms_ns(&self) -> f64 {
        if self.counted == 0 { 0.0 } else { (self.sum_sq_ns2 / self.counted as f64).sqrt() }
    }
}

impl BusCore {
    pub fn new(p: &EthercatBusParams, period_s: f64) -> Result<BusCore, String> {
        if p.drives == 0 || p.drives > MAX_DRIVES {
            return Err(format!("drives must be 1..={MAX_DRIVES}, found {}", p.drives));
        }
        if p.bus_cycles_per_tick == 0 {
            return Err("bus_cycles_per_tick must be at least 1 (4 for a 4 kHz bus under 1 kHz control)".into());
        }
        let cpt = if p.cycles_per_target == 0 { p.bus_cycles_per_tick } else { p.cycles_per_target };
        if cpt % p.bus_cycles_per_tick != 0 {
            return Err(format!(
                "cycles_per_target ({cpt}) must be a multiple of bus_cycles_per_tick ({}): a new target may only arrive at the start of a step",
                p.bus_cycles_per_tick
            ));
        }
        if p.watchdog_cycles == 0 {
            return Err("watchdog_cycles must be at least 1".into());
        }
        if !(p.max_motor_speed_rad_s.is_finite() && p.max_motor_speed_rad_s > 0.0) {
            return Err(format!("max_motor_speed_rad_s must be > 0, found {}", p.max_motor_speed_rad_s));
        }
        let conv = Conversion::new(p)?;
        let cycle_s = period_s / f64::from(p.bus_cycles_per_tick);
        let mut max_step_counts = [0.0; MAX_DRIVES];
        for (i, m) in max_step_counts.iter_mut().enumerate().take(p.drives) {
            *m = conv.counts_per_s(i, p.max_motor_speed_rad_s).abs() * cycle_s;
        }
        let dc = if p.distributed_clocks {
            let cycle_us = cycle_s * 1e6;
            if !(p.sync0_shift_us.is_finite() && p.sync0_shift_us >= 0.0 && p.sync0_shift_us < cycle_us) {
                return Err(format!("sync0_shift_us must be >= 0 and below the bus cycle ({cycle_us} µs), found {}", p.sync0_shift_us));
            }
            if !(p.dc_start_delay_us.is_finite() && p.dc_start_delay_us >= 0.0 && p.dc_start_delay_us < 4.0e6) {
                return Err(format!("dc_start_delay_us must be in 0..4e6 (SYNC0 times are 32-bit ns), found {}", p.dc_start_delay_us));
            }
            Some(DcOptions {
                sync0_period: Duration::from_nanos((cycle_s * 1e9).round() as u64),
                sync0_shift: Duration::from_nanos((p.sync0_shift_us * 1e3).round() as u64),
                start_delay: Duration::from_nanos((p.dc_start_delay_us * 1e3).round() as u64),
                static_sync_iterations: p.dc_static_sync_iterations,
            })
        } else {
            None
        };
        let opts =
            BusOptions { drives: p.drives, cycle_s, pdu_timeout: Duration::from_micros(p.pdu_timeout_us), dc, ..BusOptions::default() };
        let mut core = BusCore {
            master: None,
            pending_link: None,
            conv,
            n: p.drives,
            k: p.bus_cycles_per_tick,
            cycle_s,
            cpt,
            phase: 0,
            max_step_counts,
            watchdog: p.watchdog_cycles,
            qs_after: p.quick_stop_after_cycles,
            out: [DriveOutputs::default(); MAX_DRIVES],
            inp: [DriveInputs::default(); MAX_DRIVES],
            al_op: [false; MAX_DRIVES],
            cmd: [0.0; MAX_DRIVES],
            seg_from: [0.0; MAX_DRIVES],
            seg_to: [0.0; MAX_DRIVES],
            vel: [0; MAX_DRIVES],
            tq: [0; MAX_DRIVES],
            nan_target: false,
            have_target: false,
            have_feedback: false,
            bad_run: 0,
            latched: None,
            latched_cycles: 0,
            resetting: false,
            counters: BusCounters::default(),
            follow_sync0: p.follow_sync0 && p.distributed_clocks,
            sync0_phase: PhaseStats::default(),
            segment: None,
            last_sim: ([0.0; MAX_DRIVES], [0.0; MAX_DRIVES]),
        };
        match &p.link {
            LinkParams::Virtual(sp) => {
                if sp.drives != p.drives {
                    return Err(format!("link: the virtual segment has {} drives but the bus expects {}", sp.drives, p.drives));
                }
                let mut sp = sp.clone();
                sp.cycle_s = cycle_s;
                // The virtual drives support distributed clocks when the bus uses them.
                sp.distributed_clocks |= p.distributed_clocks;
                let seg = VirtualSegment::new(&sp).shared();
                core.master = Some(BusMaster::open(Link::Virtual(seg.clone()), &opts).map_err(|e| e.to_string())?);
                core.segment = Some(seg);
            }
            LinkParams::RawSocket { interface } => {
                if interface.is_empty() {
                    return Err("link: RawSocket needs an interface name".into());
                }
                if interface.len() >= 16 || interface.contains(['/', ' ', '\0']) {
                    return Err(format!("link: {interface:?} is not a Linux interface name (at most 15 bytes, no '/', space or NUL)"));
                }
                core.pending_link = Some((interface.clone(), opts));
            }
        }
        Ok(core)
    }

    /// Forgets counters, the latch and the interpolation state (the drives are re-enabled
    /// from their actual positions).
    pub fn reset_logic(&mut self) {
        self.counters = BusCounters::default();
        self.latched = None;
        self.latched_cycles = 0;
        self.resetting = true;
        self.bad_run = 0;
        self.have_target = false;
        self.phase = 0;
    }

    /// Opens a raw-socket bus if that has not happened yet.
    pub fn connect(&mut self) -> Result<(), String> {
        if let Some((iface, opts)) = self.pending_link.take() {
            self.master = Some(BusMaster::open(Link::RawSocket { interface: iface }, &opts).map_err(|e| e.to_string())?);
        }
        Ok(())
    }

    pub fn latched(&self) -> Option<u32> {
        self.latched
    }

    pub fn drives(&self) -> usize {
        self.n
    }

    pub fn inputs(&self) -> &[DriveInputs] {
        &self.inp[..self.n]
    }

    pub fn outputs(&self) -> &[DriveOutputs] {
        &self.out[..self.n]
    }

    pub fn conversion(&self) -> &Conversion {
        &self.conv
    }

    pub fn state(&self, i: usize) -> DriveState {
        DriveState::from_statusword(self.inp[i].statusword)
    }

    /// Target and velocity offset the drives got in the last cycle (motor rad, rad/s).
    pub fn sim_targets(&self) -> (&[f64; MAX_DRIVES], &[f64; MAX_DRIVES]) {
        (&self.last_sim.0, &self.last_sim.1)
    }

    /// Bus cycles per control target (the interpolation period in cycles).
    pub fn cycles_per_target(&self) -> u32 {
        self.cpt
    }

    /// One step of the block: `bus_cycles_per_tick` bus cycles (module doc). The inputs are
    /// taken as a new target when the step starts an interpolation period (every step if
    /// `cycles_per_target` = `bus_cycles_per_tick`, every fourth step of a 4 kHz block
    /// under 1 kHz targets) and held over the period.
    pub fn tick(&mut self, u: &TickInputs<'_>) -> TickResult {
        let mut r = TickResult { all_good: true, ..TickResult::default() };
        let n = self.n;
        if u.reset && self.latched.is_some() {
            self.latched = None;
            self.latched_cycles = 0;
            self.resetting = true;
            self.bad_run = 0;
            self.counters.resets += 1;
        }
        if self.phase == 0 {
            self.nan_target = false;
            let mut target = [0.0; MAX_DRIVES];
            for (i, tg) in target.iter_mut().enumerate().take(n) {
                let t = u.theta_d[i];
                *tg = if t.is_finite() {
                    self.conv.counts(i, t)
                } else {
                    self.nan_target = true;
                    if self.have_target { self.seg_to[i] } else { self.cmd[i] }
                };
            }
            self.seg_from = if self.have_target { self.seg_to } else { target };
            self.seg_to = target;
            self.have_target = true;
            for i in 0..n {
                self.vel[i] = sat_i32(self.conv.counts_per_s(i, u.theta_dot_ff[i]));
                self.tq[i] = sat_i16(self.conv.per_mille(i, u.torque_ff[i]));
            }
        }
        r.nan_target = self.nan_target;
        if let (Some(seg), Some(th)) = (&self.segment, u.sim_theta) {
            let mut s = seg.lock();
            for i in 0..n {
                let x = th[i];
                if let Some(d) = s.drive_mut(i) {
                    d.set_external_position(if x.is_finite() { Some(self.conv.counts(i, x)) } else { None });
                }
            }
        }
        let first_phase = self.phase;
        self.phase = (self.phase + self.k) % self.cpt;
        if self.master.is_none() {
            r.all_good = false;
            return r;
        }
        for j in 1..=self.k {
            let a = f64::from(first_phase + j) / f64::from(self.cpt);
            for i in 0..n {
                let st = DriveState::from_statusword(self.inp[i].statusword);
                let enabled = st == DriveState::OperationEnabled && self.have_feedback;
                if let Some(_why) = self.latched {
                    // Hold, then quick stop.
                    let qs = self.latched_cycles >= self.qs_after;
                    self.out[i].controlword = if !qs && st == DriveState::OperationEnabled {
                        super::cia402::cw::ENABLE_OPERATION // hold the frozen target
                    } else {
                        next_controlword(st, false, true, false, self.out[i].controlword)
                    };
                    self.out[i].velocity_offset = 0;
                    self.out[i].torque_offset = 0;
                } else {
                    let reset = self.resetting;
                    self.out[i].controlword = next_controlword(st, true, false, reset, self.out[i].controlword);
                    if enabled {
                        let goal = self.seg_from[i] + (self.seg_to[i] - self.seg_from[i]) * a;
                        let m = self.max_step_counts[i];
                        self.cmd[i] += (goal - self.cmd[i]).clamp(-m, m);
                        self.out[i].velocity_offset = self.vel[i];
                        self.out[i].torque_offset = self.tq[i];
                    } else {
                        // Not enabled: track the actual position so enabling starts there.
                        self.cmd[i] = f64::from(self.inp[i].position_actual);
                        self.out[i].velocity_offset = 0;
                        self.out[i].torque_offset = 0;
                    }
                }
                self.out[i].target_position = sat_i32(self.cmd[i]);
            }
            if self.resetting
                && self.inp[..n].iter().all(|d| {
                    !matches!(
                        DriveState::from_statusword(d.statusword),
                        DriveState::Fault | DriveState::FaultReactionActive | DriveState::QuickStopActive
                    )
                })
            {
                self.resetting = false;
            }
            let Some(master) = self.master.as_mut() else { break };
            let outcome = master.cycle(&self.out[..n], &mut self.inp[..n], &mut self.al_op[..n]);
            self.counters.cycles += 1;
            if j == 1
                && self.follow_sync0
                && outcome == CycleOutcome::Ok
                && let Some(e) = master.sync0_phase_error_ns()
            {
                r.phase_error_ns = Some(e);
                let ph = &mut self.sync0_phase;
                ph.reports += 1;
                ph.last_ns = e;
                if ph.reports as f64 * self.cycle_s * f64::from(self.k) > 1.0 {
                    ph.max_abs_ns = ph.max_abs_ns.max(e.unsigned_abs());
                    ph.sum_sq_ns2 += (e as f64) * (e as f64);
                    ph.counted += 1;
                }
            }
            let good = match outcome {
                CycleOutcome::Ok => {
                    self.have_feedback = true;
                    true
                }
                CycleOutcome::BadWkc { .. } => {
                    self.counters.bad_wkc += 1;
                    false
                }
                CycleOutcome::Lost => {
                    self.counters.lost += 1;
                    false
                }
                CycleOutcome::Error => {
                    self.counters.errors += 1;
                    false
                }
            };
            if good {
                self.bad_run = 0;
            } else {
                r.all_good = false;
                self.bad_run += 1;
                self.counters.longest_bad_run = self.counters.longest_bad_run.max(self.bad_run);
            }
            if self.latched.is_some() {
                self.latched_cycles = self.latched_cycles.saturating_add(1);
            } else {
                let why = if self.bad_run >= self.watchdog {
                    Some(reason::WATCHDOG)
                } else if good
                    && !self.resetting
                    && self.inp[..n]
                        .iter()
                        .any(|d| matches!(DriveState::from_statusword(d.statusword), DriveState::Fault | DriveState::FaultReactionActive))
                {
                    Some(reason::DRIVE_FAULT)
                } else if good && (0..n).any(|i| !self.al_op[i]) {
                    Some(reason::LEFT_OP)
                } else {
                    None
                };
                if let Some(w) = why {
                    self.latched = Some(w);
                    self.latched_cycles = 0;
                    self.resetting = false;
                    self.counters.faults += 1;
                    r.new_fault = Some(w);
                    // Freeze at the last commanded positions.
                }
            }
        }
        for i in 0..n {
            self.last_sim.0[i] = self.conv.theta(i, f64::from(self.out[i].target_position));
            self.last_sim.1[i] = self.conv.rad_per_s(i, f64::from(self.out[i].velocity_offset));
        }
        r
    }
}

/// The bus block (module doc).
pub struct EthercatBus {
    core: BusCore,
    params: EthercatBusParams,
    period: f64,
    link: String,
    theta_d: In<V24>,
    theta_dot_ff: In<V24>,
    torque_ff: In<V24>,
    sim_theta: In<V24>,
    reset: PulseIn,
    o_theta: Out<V24>,
    o_theta_dot: Out<V24>,
    o_q: Out<V24>,
    o_current: Out<V24>,
    o_state: Out<[u8; 24]>,
    o_fault: Out<bool>,
    o_fault_event: EventOut<u32>,
    o_ok: Out<bool>,
    o_bad: Out<u64>,
    o_sim_theta_d: Out<V24>,
    o_sim_theta_dot: Out<V24>,
    connect_error: Option<String>,
}

impl BlockKind for EthercatBus {
    const KIND: &'static str = "EthercatBus";
    const SOURCE: &'static str = include_str!("bus_block.rs");
    type Params = EthercatBusParams;

    fn build(p: EthercatBusParams, b: &mut Build<'_>) -> Result<Self, String> {
        let period = b.require_period()?;
        let link = match &p.link {
            LinkParams::Virtual(s) => format!("EtherCAT virtual segment ({} drives)", s.drives),
            LinkParams::RawSocket { interface } => format!("EtherCAT on {interface}"),
        };
        let core = BusCore::new(&p, period)?;
        // The bus is a transport delay, like the simulated robot's one tick: outputs at tick
        // k come from inputs of tick k − 1, which also breaks the loops through the drives.
        b.no_direct_feedthrough();
        Ok(EthercatBus {
            core,
            params: p,
            period,
            link,
            theta_d: b.input("theta_d", "motor angle targets (URDF joint order), rad"),
            theta_dot_ff: b.input_or("theta_dot_ff", V24::zeros(), "motor velocity feedforward → 0x60B1, rad/s"),
            torque_ff: b.input_or("torque_ff", V24::zeros(), "motor torque feedforward → 0x60B2, N·m"),
            sim_theta: b.input_or(
                "sim_theta",
                V24::from_element(f64::NAN),
                "HIL: motor angles of a simulated robot the virtual drives report, rad",
            ),
            reset: b.pulse_in("reset", "clears a latched bus fault: fault reset, re-enable"),
            o_theta: b.output("theta", "motor angles (position actual), rad"),
            o_theta_dot: b.output("theta_dot", "motor velocities (velocity actual), rad/s"),
            o_q: b.output("q", "joint angles θ / gear ratio, rad"),
            o_current: b.output("current", "current actual, ‰ of rated"),
            o_state: b.output("drive_state", "CiA 402 state per drive (0..7, 255 unused)"),
            o_fault: b.output("fault", "bus fault latched (watchdog, drive fault, SubDevice left OP) or a NaN target this tick"),
            o_fault_event: b.event_out("fault_event", "fires when the bus fault latches; payload 1 watchdog, 2 drive fault, 3 left OP"),
            o_ok: b.output("bus_ok", "every bus cycle of this tick was good"),
            o_bad: b.output("bad_cycles", "cumulative lost, bad-working-counter and failed cycles"),
            o_sim_theta_d: b.output("sim_theta_d", "HIL: target position the drives got, motor rad"),
            o_sim_theta_dot: b.output("sim_theta_dot_ff", "HIL: velocity offset the drives got, motor rad/s"),
            connect_error: None,
        })
    }
}

impl Block for EthercatBus {
    /// Opens a raw-socket bus (discovery, CoE configuration, distributed clocks, OP) before
    /// the run's first release, on the bus group's thread (so ethercrab's frame thread
    /// inherits its priority). A virtual segment is open from the build on.
    fn prepare(&mut self) -> Result<(), Fault> {
        if let Some(e) = &self.connect_error {
            return Err(Fault::new(e.clone()));
        }
        if self.core.master.is_none()
            && let Err(e) = self.core.connect()
        {
            self.connect_error = Some(e.clone());
            return Err(Fault::new(e));
        }
        Ok(())
    }

    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let reset = cx.pulses(&self.reset) > 0;
        let sim = *cx.get(&self.sim_theta);
        let sim_wired = sim.iter().all(|x| x.is_finite());
        let r = self.core.tick(&TickInputs {
            theta_d: cx.get(&self.theta_d),
            theta_dot_ff: cx.get(&self.theta_dot_ff),
            torque_ff: cx.get(&self.torque_ff),
            sim_theta: if sim_wired { Some(&sim) } else { None },
            reset,
        });
        if let Some(e) = r.phase_error_ns {
            cx.follow_clock(e);
        }
        let n = self.core.drives();
        let conv = self.core.conversion();
        let mut theta = V24::zeros();
        let mut theta_dot = V24::zeros();
        let mut q = V24::zeros();
        let mut cur = V24::zeros();
        let mut st = [255u8; 24];
        for (i, d) in self.core.inputs().iter().enumerate() {
            theta[i] = conv.theta(i, f64::from(d.position_actual));
            theta_dot[i] = conv.rad_per_s(i, f64::from(d.velocity_actual));
            q[i] = conv.joint(i, theta[i]);
            cur[i] = f64::from(d.current_actual);
            st[i] = DriveState::from_statusword(d.statusword).code();
        }
        let (sd, sv) = self.core.sim_targets();
        let mut sim_d = V24::zeros();
        let mut sim_v = V24::zeros();
        sim_d.as_mut_slice()[..n].copy_from_slice(&sd[..n]);
        sim_v.as_mut_slice()[..n].copy_from_slice(&sv[..n]);
        cx.set(&self.o_theta, theta);
        cx.set(&self.o_theta_dot, theta_dot);
        cx.set(&self.o_q, q);
        cx.set(&self.o_current, cur);
        cx.set(&self.o_state, st);
        cx.set(&self.o_fault, self.core.latched().is_some() || r.nan_target);
        if let Some(w) = r.new_fault {
            cx.emit(&self.o_fault_event, w);
        }
        cx.set(&self.o_ok, r.all_good);
        let c = self.core.counters;
        cx.set(&self.o_bad, c.lost + c.bad_wkc + c.errors);
        cx.set(&self.o_sim_theta_d, sim_d);
        cx.set(&self.o_sim_theta_dot, sim_v);
        Ok(())
    }

    fn reset(&mut self) {
        // A virtual segment starts over (drives powered up anew, fault plan from cycle 0);
        // a real bus keeps its drives and only forgets counters and latches.
        if matches!(self.params.link, LinkParams::Virtual(_)) {
            match BusCore::new(&self.params, self.period) {
                Ok(c) => self.core = c,
                Err(e) => self.connect_error = Some(e),
            }
        } else {
            self.core.reset_logic();
        }
    }

    fn summary(&self) -> Option<String> {
        let c = self.core.counters;
        let mut s = format!(
            "{}: {} bus cycles, {} lost, {} bad working counter, {} errors, longest bad run {}, {} faults latched, {} resets",
            self.link, c.cycles, c.lost, c.bad_wkc, c.errors, c.longest_bad_run, c.faults, c.resets
        );
        if let Some(m) = &self.core.master
            && m.has_dc()
        {
            s.push_str(&format!(", distributed clocks: SYNC0 every {} µs", self.core.cycle_s * 1e6));
            let ph = self.core.sync0_phase;
            if ph.reports > 0 {
                s.push_str(&format!(
                    "; SYNC0 phase error of the frames (followed by the release clock): last {:.1} µs, after the first second rms {:.1} µs, max |e| {:.1} µs ({} cycles)",
                    ph.last_ns as f64 / 1e3,
                    ph.rms_ns() / 1e3,
                    ph.max_abs_ns as f64 / 1e3,
                    ph.counted
                ));
            }
        }
        if let Some(w) = self.core.latched() {
            s.push_str(&format!(" (fault latched at the end, reason {w})"));
        }
        if let Some(e) = &self.connect_error {
            s.push_str(&format!(" (could not open: {e})"));
        }
        Some(s)
    }
}
