//! MassSpringDamper: the plant `m ẍ + c ẋ + k x = force + disturbance`, integrated exactly.
//!
//! The state `z = (x, ẋ)` follows `ż = A z + B f` with `A = [[0, 1], [−k/m, −c/m]]`,
//! `B = [0, 1/m]`. The block discretises it exactly for an input held over each period:
//! `z_k = Φ z_{k−1} + Γ f_{k−1}` with `Φ = e^(A h)`, `Γ = ∫₀ʰ e^(Aτ) dτ B`, both from one 3×3
//! matrix exponential computed at build time. The outputs are the state, so the block has no
//! direct feedthrough: it breaks algebraic loops, and the force it integrates over
//! `(t_{k−1}, t_k]` is the one of the previous tick. At the first step the outputs are
//! `(x0_m, v0_m_per_s)`. A non-finite force is a fault (the run stops with a message).
//!
//! Needs a fixed rate (`rate:`).
//!
//! Ports: inputs `force` (f64 in N, required), `disturbance` (f64 in N, optional, default 0);
//! outputs `position_m` (f64 in m), `velocity_m_per_s` (f64 in m/s).
//! Params: `mass_kg` — m > 0 (default 1.0); `damping_n_s_per_m` — c ≥ 0 (default 2.0);
//! `stiffness_n_per_m` — k ≥ 0 (default 0.0); `x0_m` — initial position (default 0.0);
//! `v0_m_per_s` — initial velocity (default 0.0).

use super::{finite, positive};
use crate::prelude::*;
use nalgebra::{Matrix2, Matrix3, Vector2};

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MassSpringDamperParams {
    /// Mass in kg.
    pub mass_kg: f64,
    /// Viscous damping in N·s/m.
    pub damping_n_s_per_m: f64,
    /// Spring stiffness in N/m.
    pub stiffness_n_per_m: f64,
    /// Initial position in m.
    pub x0_m: f64,
    /// Initial velocity in m/s.
    pub v0_m_per_s: f64,
}

impl Default for MassSpringDamperParams {
    fn default() -> Self {
        MassSpringDamperParams { mass_kg: 1.0, damping_n_s_per_m: 2.0, stiffness_n_per_m: 0.0, x0_m: 0.0, v0_m_per_s: 0.0 }
    }
}

/// Exact ZOH discretisation `(Φ, Γ)` of `m ẍ + c ẋ + k x = f` for period `h`.
pub fn discretise(m: f64, c: f64, k: f64, h: f64) -> (Matrix2<f64>, Vector2<f64>) {
    #[rustfmt::skip]
    let aug = Matrix3::new(
        0.0,    1.0,    0.0,
        -k / m, -c / m, 1.0 / m,
        0.0,    0.0,    0.0,
    ) * h;
    let e = aug.exp();
    (e.fixed_view::<2, 2>(0, 0).into_owned(), e.fixed_view::<2, 1>(0, 2).into_owned())
}

pub struct MassSpringDamper {
    phi: Matrix2<f64>,
    gamma: Vector2<f64>,
    z0: Vector2<f64>,
    z: Vector2<f64>,
    started: bool,
    force: In<f64>,
    disturbance: In<f64>,
    x: Out<f64>,
    v: Out<f64>,
}

impl BlockKind for MassSpringDamper {
    const KIND: &'static str = "MassSpringDamper";
    const SOURCE: &'static str = include_str!("mass_spring_damper.rs");
    type Params = MassSpringDamperParams;

    fn build(p: MassSpringDamperParams, b: &mut Build<'_>) -> Result<Self, String> {
        let m = positive("mass_kg", p.mass_kg)?;
        for (name, v) in [("damping_n_s_per_m", p.damping_n_s_per_m), ("stiffness_n_per_m", p.stiffness_n_per_m)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} must be a finite number ≥ 0, found {v}"));
            }
        }
        let z0 = Vector2::new(finite("x0_m", p.x0_m)?, finite("v0_m_per_s", p.v0_m_per_s)?);
        let h = b.require_period()?;
        let (phi, gamma) = discretise(m, p.damping_n_s_per_m, p.stiffness_n_per_m, h);
        if !(phi.iter().chain(gamma.iter()).all(|v| v.is_finite())) {
            return Err(format!(
                "mass_kg = {m}, damping_n_s_per_m = {}, stiffness_n_per_m = {} give a non-finite discretisation at period {h} s",
                p.damping_n_s_per_m, p.stiffness_n_per_m
            ));
        }
        b.no_direct_feedthrough();
        Ok(MassSpringDamper {
            phi,
            gamma,
            z0,
            z: z0,
            started: false,
            force: b.input("force", "applied force in N (read one tick late)"),
            disturbance: b.input_or("disturbance", 0.0, "added force in N (read one tick late)"),
            x: b.output("position_m", "position x in m"),
            v: b.output("velocity_m_per_s", "velocity ẋ in m/s"),
        })
    }
}

impl Block for MassSpringDamper {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        if self.started {
            // Latched by the runtime: the force of the previous tick, held over the period.
            let f = *cx.get(&self.force) + *cx.get(&self.disturbance);
            if !f.is_finite() {
                return Err(Fault::new(format!("force + disturbance is not finite ({f})")));
            }
            let z = self.phi * self.z + self.gamma * f;
            if !(z[0].is_finite() && z[1].is_finite()) {
                return Err(Fault::new(format!("state overflowed (x = {}, v = {})", z[0], z[1])));
            }
            self.z = z;
        }
        self.started = true;
        cx.set(&self.x, self.z[0]);
        cx.set(&self.v, self.z[1]);
        Ok(())
    }

    fn reset(&mut self) {
        self.z = self.z0;
        self.started = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blocks::testing::{Harness, HarnessOptions};

    #[test]
    fn has_no_direct_feedthrough() {
        assert!(!Harness::new::<MassSpringDamper>("", 1000).direct_feedthrough());
    }

    #[test]
    fn damped_mass_under_constant_force_matches_the_analytic_solution() {
        // m = 1, c = 2, k = 0, F = 1: v = ½ − (3/2) e^(−2t), x = ½ + ½ t − ¾ (1 − e^(−2t)).
        let mut h = Harness::new::<MassSpringDamper>("(x0_m: 0.5, v0_m_per_s: -1.0)", 1000);
        let (f, x, v) = (h.input::<f64>("force"), h.output::<f64>("position_m"), h.output::<f64>("velocity_m_per_s"));
        h.set(&f, 1.0);
        for n in 0..=3000 {
            h.step();
            let t = n as f64 / 1000.0;
            let e = (-2.0 * t).exp();
            let (xa, va) = (0.5 + 0.5 * t - 0.75 * (1.0 - e), 0.5 - 1.5 * e);
            assert!(
                (h.get(&x) - xa).abs() < 1e-12 && (h.get(&v) - va).abs() < 1e-12,
                "t={t}: ({}, {}) vs ({xa}, {va})",
                h.get(&x),
                h.get(&v)
            );
        }
    }

    #[test]
    fn underdamped_free_response_matches_the_analytic_solution() {
        // m = 2, c = 0.4, k = 50: ωn = 5, ζ = 0.02; x0 = 1, v0 = 0.
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: Some(2), dir: ".".into(), seed: 0 };
        let mut h = Harness::with::<MassSpringDamper>("(mass_kg: 2.0, damping_n_s_per_m: 0.4, stiffness_n_per_m: 50.0, x0_m: 1.0)", opts)
            .expect("builds");
        let (_f, x) = (h.input::<f64>("force"), h.output::<f64>("position_m"));
        let (wn, zeta) = (5.0f64, 0.02f64);
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        for n in 0..=2000 {
            h.step();
            let t = n as f64 * 0.002;
            let xa = (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin());
            assert!((h.get(&x) - xa).abs() < 1e-10, "t={t}: {} vs {xa}", h.get(&x));
        }
    }

    #[test]
    fn disturbance_adds_to_the_force() {
        let mut h = Harness::new::<MassSpringDamper>("(damping_n_s_per_m: 0.0)", 100);
        let (f, d, v) = (h.input::<f64>("force"), h.input::<f64>("disturbance"), h.output::<f64>("velocity_m_per_s"));
        h.set(&f, 1.0);
        h.set(&d, 2.0);
        h.step_n(11); // 10 periods of 3 N on 1 kg: v = 3 · 0.1
        assert!((h.get(&v) - 0.3).abs() < 1e-14, "{}", h.get(&v));
    }

    #[test]
    fn non_finite_force_is_a_fault() {
        let mut h = Harness::new::<MassSpringDamper>("", 1000);
        let f = h.input::<f64>("force");
        h.set(&f, f64::NAN);
        h.step(); // the first step only outputs the initial state
        let e = h.try_step().expect_err("must fault");
        assert!(e.0.contains("not finite"), "{e}");
    }

    #[test]
    fn rejects_bad_params() {
        for (p, name) in [
            ("(mass_kg: 0.0)", "mass_kg"),
            ("(damping_n_s_per_m: -1.0)", "damping_n_s_per_m"),
            ("(stiffness_n_per_m: inf)", "stiffness_n_per_m"),
            ("(x0_m: NaN)", "x0_m"),
        ] {
            let e = Harness::try_new::<MassSpringDamper>(p, 1000).err().unwrap_or_else(|| panic!("{p} must fail"));
            assert!(e.contains(name), "{p}: {e}");
        }
        let opts = HarnessOptions { base_rate_hz: 1000, period_ticks: None, dir: ".".into(), seed: 0 };
        assert!(Harness::with::<MassSpringDamper>("", opts).is_err(), "triggered must fail");
    }
}
