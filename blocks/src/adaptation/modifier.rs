//! FootTrajectoryModifier: applies the adaptation's Γ to the ideal task-space target at the
//! local control rate — continuous replanning of the leg modifications (thesis 6.4.4,
//! (6.32)–(6.34)) — and hands the modified foothold over to the pattern generator.
//!
//! Per foot five coordinates are modified (`Δx`, `Δy` horizontal in the planning frame, `Δz`,
//! roll, pitch), each a C² [`Replanned`] quintic. When a new [`FootModification`] for the
//! current step arrives (a new `sequence`, same `step_index` as the current motion, before the
//! touch-down), the coordinates are replanned from their current state:
//!
//! - swing foot: `Δx`, `Δy` to `ΔL` (rotated from `T` into the planning frame), ending
//!   `lead_horizontal_s` (`t_lead,h`) before the touch-down; `Δz` to `Δz_sw` (6.31) = the
//!   geometric part + `Δz_st`; roll/pitch to the compensation of (6.28), (6.29); those end
//!   `lead_s` (`t_lead`) before the touch-down;
//! - stance foot: `Δz` to `Δz_st` of (6.30) from its landing height `Δz_sw,last` (latched when
//!   the step starts) over the same interval; its orientation modification is kept;
//! - in DS the coordinates at rest stay constant until lift-off ("a constant polynomial is added
//!   until the end of the DS phase"); a replan with less than `min_replan_s` left is skipped.
//!
//! Early contact (event `step_start` with `early_contact`): every moving coordinate is brought
//! to rest within `early_contact_stop_s` ("stopped in a few timesteps").
//!
//! Early landing (step timing, `touch_down_advance_s = τ > 0` in Γ): the swing foot is to
//! stand on `L_id + ΔL`, on the ground, from `t1' = t1 − τ`. Its coordinates then end at
//! `t1'` (instead of `t1 − t_lead`), and a term `e(t) = b(t) (p_1 − p(t))` is added to its
//! position, where `p(t)` is the foot's planned position, `p_1` the planned landing point
//! (`p(t1)`) and `b` a C² [`Replanned`] blend from 0 to 1 at `t1'` (velocity and acceleration
//! by the product rule). From `t1'` on, `p + e = p_1`: the foot stands at rest at the
//! modified foothold at the planned landing height; where no ground is found there (no
//! contact), it waits there and the step ends as planned at `t1` (`e(t1) = 0`). A Γ with
//! `τ = 0` while the foot is still on its way down blends back to the plan. The hand-over:
//! at the early contact (or at the next planned motion) `e` is added to the foot's
//! coordinates, and its horizontal and vertical parts are in `foot_offset` (its `z` is
//! otherwise 0), so the pattern generator plans on from the landed foot's real position —
//! also its height, which its own plan has in the air at `t1'` — and the coordinates are
//! rebased by the same amount (`pattern_absorbs_offsets`).
//!
//! Output (6.34): `w_adapted = w_d + [Δw_legs; 0]` for position, velocity and acceleration
//! (feet relative to the CoG and foot orientations; the CoG and upper body unchanged).
//! Foothold hand-over (see `adaptation` module doc): output `foot_offset` is the horizontal
//! offset of both feet; when a new planned motion arrives the pattern generator has added the
//! previous tick's `foot_offset` to its initial feet, so it is subtracted from `Δx`, `Δy`
//! here (`pattern_absorbs_offsets`, true; set false when `foot_offset` is not wired back, the
//! modification then lives only in this block). All offsets are clamped to `max_offset_m`
//! (`[x, y, z]`) / `max_angle_rad` (kinematic limits, estimates). A non-finite value holds the
//! last good modification and raises `fault`; nothing allocates.
//!
//! Ports: inputs `w_d` (`gaitflow::TaskSpaceSample`, required), `motion`
//! (`gaitflow::PlannedMotion`, required), `modification` (`gaitflow::FootModification`,
//! default none), event `step_start` (`gaitflow::StepEvent`, optional). Outputs `w_adapted`
//! (`gaitflow::TaskSpaceSample`), `foot_offset` (`gaitflow::FootholdOffset`), `delta_x_m`,
//! `delta_y_m`, `delta_z_m` (`[f64; 2]`, `[right, left]`, for plots), `replans` (u64) and
//! `fault` (bool).
//!
//! Params: `lead_horizontal_s` (0.04 s, as the pattern's `swing_lead_s`), `lead_s` (0.01 s),
//! `min_replan_s` (0.03 s), `early_contact_stop_s` (0.005 s), `dz_min_m` (0.005 m, (6.30); the
//! thesis gives no value), `apply_height`, `apply_orientation` (true), `pattern_absorbs_offsets`
//! (true), `max_offset_m` (`[0.3, 0.25, 0.05]`), `max_angle_rad` (0.15). Estimates unless
//! noted.

use super::inclination::{foot_roll_pitch, stance_height};
use super::replanning::Replanned;
use super::{FootModification, FootholdOffset};
use crate::signals::{Kin1, PlannedMotion, StepEvent, TaskSpaceSample};
use gaitflow_framework::prelude::*;
use nalgebra::Vector3;

/// Parameters (module doc).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModifierParams {
    pub lead_horizontal_s: f64,
    pub lead_s: f64,
    pub min_replan_s: f64,
    pub early_contact_stop_s: f64,
    pub dz_min_m: f64,
    pub apply_height: bool,
    pub apply_orientation: bool,
    pub pattern_absorbs_offsets: bool,
    pub max_offset_m: [f64; 3],
    pub max_angle_rad: f64,
}

impl Default for ModifierParams {
    fn default() -> Self {
        ModifierParams {
            lead_horizontal_s: 0.04,
            lead_s: 0.01,
            min_replan_s: 0.03,
            early_contact_stop_s: 0.005,
            dz_min_m: 0.005,
            apply_height: true,
            apply_orientation: true,
            pattern_absorbs_offsets: true,
            max_offset_m: [0.3, 0.25, 0.05],
            max_angle_rad: 0.15,
        }
    }
}

impl ModifierParams {
    pub fn validate(&self) -> Result<(), String> {
        let nonneg = [
            ("lead_horizontal_s", self.lead_horizontal_s),
            ("lead_s", self.lead_s),
            ("min_replan_s", self.min_replan_s),
            ("dz_min_m", self.dz_min_m),
            ("max_angle_rad", self.max_angle_rad),
        ];
        for (n, v) in nonneg.into_iter().chain(self.max_offset_m.iter().map(|v| ("max_offset_m", *v))) {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{n}: expected a finite value >= 0, found {v}"));
            }
        }
        if !(self.early_contact_stop_s.is_finite() && self.early_contact_stop_s > 0.0) {
            return Err(format!("early_contact_stop_s: expected > 0, found {}", self.early_contact_stop_s));
        }
        Ok(())
    }
}

/// Coordinate indices of a foot's modification.
pub const X: usize = 0;
pub const Y: usize = 1;
pub const Z: usize = 2;
pub const ROLL: usize = 3;
pub const PITCH: usize = 4;

/// The modification state of both legs (plain Rust; the block below feeds it).
#[derive(Clone, Debug)]
pub struct LegModifier {
    pub params: ModifierParams,
    coords: [[Replanned; 5]; 2],
    motion_t0: Option<f64>,
    motion_step: u64,
    last_sequence: Option<u64>,
    published: [Vector3<f64>; 2],
    dz_last: [f64; 2],
    good: [[Kin1; 5]; 2],
    replans: u64,
    /// Step timing (module doc, "Early landing"): the landing being advanced, the blend
    /// `b(t)` from 0 to 1, the last term `e(t)` added (`[x, y, z]`, planning frame) and the
    /// vertical offsets of the feet the pattern generator is to absorb at its next plan.
    advance: Option<Advance>,
    blend: Replanned,
    e: [Kin1; 3],
    absorb_z: [f64; 2],
}

/// An advanced landing (module doc, "Early landing").
#[derive(Clone, Copy, Debug)]
struct Advance {
    foot: usize,
    /// Planned touch-down `t1` and advanced one `t1'`, s.
    t1_s: f64,
    land_s: f64,
    /// The foot's planned landing point (the motion's at `t1`), planning frame; `None` until
    /// the first evaluation with the motion.
    p1: Option<Vector3<f64>>,
}

impl LegModifier {
    pub fn new(params: ModifierParams) -> Result<Self, String> {
        params.validate()?;
        Ok(LegModifier {
            params,
            coords: [[Replanned::at_rest(0.0); 5]; 2],
            motion_t0: None,
            motion_step: 0,
            last_sequence: None,
            published: [Vector3::zeros(); 2],
            dz_last: [0.0; 2],
            good: [[Kin1::default(); 5]; 2],
            replans: 0,
            advance: None,
            blend: Replanned::at_rest(0.0),
            e: [Kin1::default(); 3],
            absorb_z: [0.0; 2],
        })
    }

    /// Replans so far (coordinates × updates).
    pub fn replans(&self) -> u64 {
        self.replans
    }

    /// A new planned motion (step start): rebase the horizontal coordinates by what the
    /// pattern generator absorbed and latch each foot's landing height.
    pub fn on_motion(&mut self, now: f64, motion: &PlannedMotion) {
        if motion.samples.is_empty() || self.motion_t0 == Some(motion.t0_s) {
            return;
        }
        // An advanced landing belongs to the previous motion: its term joins the coordinates
        // (the pattern generator got it with the published offset).
        self.fold_advance();
        if self.motion_t0.is_some() && self.params.pattern_absorbs_offsets {
            for (c, d) in self.coords.iter_mut().zip(self.published) {
                c[X].shift(d.x);
                c[Y].shift(d.y);
                c[Z].shift(d.z);
            }
        }
        self.absorb_z = [0.0; 2];
        for (z, c) in self.dz_last.iter_mut().zip(&self.coords) {
            *z = c[Z].eval(now).p;
        }
        self.motion_t0 = Some(motion.t0_s);
        self.motion_step = motion.step_index;
    }

    /// Ends an advanced landing: its last term `e` is added to the foot's coordinates, which
    /// then hold it; its vertical part stays published for the pattern generator's next plan.
    fn fold_advance(&mut self) {
        let Some(a) = self.advance.take() else { return };
        for (ax, e) in [X, Y, Z].into_iter().zip(self.e) {
            self.coords[a.foot][ax].shift(-e.p);
        }
        if self.params.pattern_absorbs_offsets {
            self.absorb_z[a.foot] = self.e[2].p;
        }
        self.e = [Kin1::default(); 3];
        self.blend = Replanned::at_rest(0.0);
    }

    /// The advanced landing in progress: `(foot, t1', t1)`.
    pub fn advance(&self) -> Option<(usize, f64, f64)> {
        self.advance.map(|a| (a.foot, a.land_s, a.t1_s))
    }

    /// The early-landing term `e(t) = b(t) (p_1 − p(t))` at `now` for the foot of the advance
    /// (module doc), from the current motion; kept for [`apply`](Self::apply). Zero without
    /// an advance.
    pub fn advance_term(&mut self, now: f64, motion: &PlannedMotion) -> [Kin1; 3] {
        let Some(a) = self.advance.as_mut() else {
            self.e = [Kin1::default(); 3];
            return self.e;
        };
        let p1 = *a.p1.get_or_insert_with(|| motion.sample_at(a.t1_s).0.feet[a.foot].p);
        let f = motion.sample_at(now).0.feet[a.foot];
        let b = self.blend.eval(now);
        let mut e = [Kin1::default(); 3];
        for (i, ei) in e.iter_mut().enumerate() {
            let (d, dd, ddd) = (p1[i] - f.p[i], -f.v[i], -f.a[i]);
            *ei = Kin1 { p: b.p * d, v: b.v * d + b.p * dd, a: b.a * d + 2.0 * b.v * dd + b.p * ddd };
        }
        if e.iter().all(|k| k.p.is_finite() && k.v.is_finite() && k.a.is_finite()) {
            self.e = e;
        }
        self.e
    }

    /// Early contact: stop every coordinate within `early_contact_stop_s`.
    pub fn on_early_contact(&mut self, now: f64) {
        self.fold_advance();
        let t = self.params.early_contact_stop_s;
        for c in self.coords.iter_mut().flatten() {
            c.stop(now, t);
        }
    }

    /// A modification Γ (module doc); returns true if it was taken.
    pub fn on_modification(&mut self, now: f64, m: &FootModification) -> bool {
        if !m.valid
            || self.last_sequence == Some(m.sequence)
            || self.motion_t0.is_none()
            || m.step_index != self.motion_step
            || now >= m.touch_down_s
        {
            return false;
        }
        let vals = [m.dl_m[0], m.dl_m[1], m.dc_phi[0], m.dc_phi[1], m.dz_sw_geometric_m, m.origin_yaw_rad, m.lift_off_s, m.touch_down_s];
        if !vals.iter().all(|v| v.is_finite()) {
            return false;
        }
        self.last_sequence = Some(m.sequence);
        let p = &self.params;
        let sw = m.swing_foot.index();
        let st = 1 - sw;
        let (sn, cs) = m.origin_yaw_rad.sin_cos();
        let lim = |v: f64, l: f64| v.clamp(-l, l);
        let dx = lim(cs * m.dl_m[0] - sn * m.dl_m[1], p.max_offset_m[0]);
        let dy = lim(sn * m.dl_m[0] + cs * m.dl_m[1], p.max_offset_m[1]);
        let (t_ds, t_c) = (m.lift_off_s, m.touch_down_s);
        let tau = if m.touch_down_advance_s.is_finite() { m.touch_down_advance_s.clamp(0.0, (t_c - t_ds).max(0.0)) } else { 0.0 };
        // Step timing: the foot is to stand on L_id + ΔL at t1' = t1 − τ, so the modification
        // ends there (module doc, "Early landing").
        let t_land = t_c - tau;
        let (end_h, end) = ((t_c - p.lead_horizontal_s).min(t_land), (t_c - p.lead_s).min(t_land));
        let minr = p.min_replan_s;
        // A foot whose advanced landing is (nearly) reached stays where it is put down.
        if self.advance.is_some_and(|a| a.foot == sw && now >= a.land_s - minr) {
            return true;
        }
        let mut n = 0u64;
        n += u64::from(self.coords[sw][X].replan(now, t_ds, end_h, dx, minr));
        n += u64::from(self.coords[sw][Y].replan(now, t_ds, end_h, dy, minr));
        if p.apply_height {
            let dz_st = stance_height(self.dz_last[st], p.dz_min_m);
            let dz_sw = lim(m.dz_sw_geometric_m + dz_st, p.max_offset_m[2]);
            n += u64::from(self.coords[sw][Z].replan(now, t_ds, end, dz_sw, minr));
            n += u64::from(self.coords[st][Z].replan(now, t_ds, end, lim(dz_st, p.max_offset_m[2]), minr));
        }
        if p.apply_orientation {
            let (roll, pitch) = foot_roll_pitch(m.dc_phi[0], m.dc_phi[1]);
            n += u64::from(self.coords[sw][ROLL].replan(now, t_ds, end, lim(roll, p.max_angle_rad), minr));
            n += u64::from(self.coords[sw][PITCH].replan(now, t_ds, end, lim(pitch, p.max_angle_rad), minr));
        }
        if tau > 0.0 {
            if self.blend.replan(now, t_ds, t_land, 1.0, minr) {
                n += 1;
                let p1 = self.advance.filter(|a| a.foot == sw && a.t1_s == t_c).and_then(|a| a.p1);
                self.advance = Some(Advance { foot: sw, t1_s: t_c, land_s: t_land, p1 });
            }
        } else if self.advance.is_some() && now < self.advance.map(|a| a.land_s).unwrap_or(now) {
            // Back to the planned timing while the foot is still on its way down: the blend
            // returns to 0 (a foot already standing at t1' stays there).
            if self.blend.replan(now, t_ds, t_c - p.lead_s, 0.0, minr) {
                n += 1;
                if let Some(a) = self.advance.as_mut() {
                    a.land_s = t_c;
                }
            }
        }
        self.replans += n;
        true
    }

    /// The modification of every coordinate at `now` (the last good one if any is not
    /// finite; the flag says so).
    pub fn eval(&mut self, now: f64) -> ([[Kin1; 5]; 2], bool) {
        let mut d = [[Kin1::default(); 5]; 2];
        for (df, cf) in d.iter_mut().zip(&self.coords) {
            for (dk, ck) in df.iter_mut().zip(cf) {
                *dk = ck.eval(now);
            }
        }
        let ok = d.iter().flatten().all(|k| k.p.is_finite() && k.v.is_finite() && k.a.is_finite());
        if ok {
            self.good = d;
        }
        (self.good, !ok)
    }

    /// Adds the modification `d` to `w` (6.34) if `w` is valid, and records the published
    /// foothold offset (always: the pattern generator reads it).
    pub fn apply(&mut self, d: &[[Kin1; 5]; 2], w: &mut TaskSpaceSample) -> FootholdOffset {
        let adv = self.advance.map(|a| a.foot);
        for (i, di) in d.iter().enumerate() {
            let e = if adv == Some(i) { self.e } else { [Kin1::default(); 3] };
            let z = if adv == Some(i) && self.params.pattern_absorbs_offsets { e[2].p } else { self.absorb_z[i] };
            self.published[i] = Vector3::new(di[X].p + e[0].p, di[Y].p + e[1].p, z);
            if !w.valid {
                continue;
            }
            for (k, pick) in [(0usize, 0u8), (1, 1), (2, 2)] {
                let s = match pick {
                    0 => &mut w.pos,
                    1 => &mut w.vel,
                    _ => &mut w.acc,
                };
                let g = |c: &Kin1| match k {
                    0 => c.p,
                    1 => c.v,
                    _ => c.a,
                };
                s.foot_rel_cog_m[i] += Vector3::new(g(&di[X]) + g(&e[0]), g(&di[Y]) + g(&e[1]), g(&di[Z]) + g(&e[2]));
                s.foot_orient_rad[i].x += g(&di[ROLL]);
                s.foot_orient_rad[i].y += g(&di[PITCH]);
            }
        }
        FootholdOffset { feet_m: self.published }
    }
}

/// Block: see the module doc.
pub struct FootTrajectoryModifier {
    core: LegModifier,
    w_d: In<TaskSpaceSample>,
    motion: In<PlannedMotion>,
    modification: In<FootModification>,
    step_start: EventIn<StepEvent>,
    o_w: Out<TaskSpaceSample>,
    o_offset: Out<FootholdOffset>,
    o_dx: Out<[f64; 2]>,
    o_dy: Out<[f64; 2]>,
    o_dz: Out<[f64; 2]>,
    o_replans: Out<u64>,
    o_fault: Out<bool>,
    faults: u64,
}

impl BlockKind for FootTrajectoryModifier {
    const KIND: &'static str = "FootTrajectoryModifier";
    const SOURCE: &'static str = include_str!("modifier.rs");
    type Params = ModifierParams;

    fn build(p: ModifierParams, b: &mut Build<'_>) -> Result<Self, String> {
        Ok(FootTrajectoryModifier {
            core: LegModifier::new(p)?,
            w_d: b.input("w_d", "ideal task-space target (sampler)"),
            motion: b.input("motion", "planned motion (pattern generator): phases, replans"),
            modification: b.input_or("modification", FootModification::default(), "footstep modification Γ (FootstepOptimizer)"),
            step_start: b.event_in("step_start", "step start (state machine): early-contact stop"),
            o_w: b.output("w_adapted", "w_d + Δw (6.34)"),
            o_offset: b.output("foot_offset", "horizontal foot modification for the pattern generator (through a UnitDelay)"),
            o_dx: b.output("delta_x_m", "Δx of [right, left], planning frame, m"),
            o_dy: b.output("delta_y_m", "Δy of [right, left], planning frame, m"),
            o_dz: b.output("delta_z_m", "Δz of [right, left], m"),
            o_replans: b.output("replans", "coordinate replans so far"),
            o_fault: b.output("fault", "a non-finite modification (last good one held)"),
            faults: 0,
        })
    }
}

impl Block for FootTrajectoryModifier {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let now = cx.time_s();
        let early = cx.event(&self.step_start).map(|e| e.early_contact).unwrap_or(false);
        let m = *cx.get(&self.modification);
        self.core.on_motion(now, cx.get(&self.motion));
        if early {
            self.core.on_early_contact(now);
        }
        self.core.on_modification(now, &m);
        self.core.advance_term(now, cx.get(&self.motion));
        let (d, bad) = self.core.eval(now);
        let mut w = *cx.get(&self.w_d);
        let offset = self.core.apply(&d, &mut w);
        if bad {
            self.faults += 1;
        }
        cx.set(&self.o_w, w);
        cx.set(&self.o_offset, offset);
        cx.set(&self.o_dx, [d[0][X].p, d[1][X].p]);
        cx.set(&self.o_dy, [d[0][Y].p, d[1][Y].p]);
        cx.set(&self.o_dz, [d[0][Z].p, d[1][Z].p]);
        cx.set(&self.o_replans, self.core.replans());
        cx.set(&self.o_fault, bad);
        Ok(())
    }

    fn summary(&self) -> Option<String> {
        Some(format!("{} coordinate replans, {} ticks with a non-finite modification", self.core.replans(), self.faults))
    }

    fn reset(&mut self) {
        if let Ok(c) = LegModifier::new(self.core.params.clone()) {
            self.core = c;
        }
        self.faults = 0;
    }
}
