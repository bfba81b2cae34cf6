//! Generic blocks every control engineer expects. One block per file.
//!
//! | area | blocks |
//! |---|---|
//! | sources | [`Constant`], [`Step`], [`Ramp`], [`Sine`], [`Chirp`], [`Sequence`], [`CsvSource`] |
//! | math | [`Gain`], [`Sum`], [`Product`], [`Switch`], [`Any`] |
//! | vectors | [`Mux`], [`Demux`], [`Selector`] |
//! | nonlinear | [`Saturation`], [`DeadZone`], [`RateLimiter`] |
//! | discrete / dynamic | [`UnitDelay`], [`ZeroOrderHold`], [`LowPass`], [`Pid`], [`MassSpringDamper`] |
//! | events and sinks | [`EventCounter`], [`CsvSink`] |
//!
//! Generic blocks carry the signal type the wires give them (see
//! [`GenericKind`](crate::registry::GenericKind)): `UnitDelay`, `ZeroOrderHold`, `Switch` and
//! `Constant` any registered signal type; `Gain`, `Sum`, `Saturation`, `LowPass` and `Step`
//! f64 and fixed-size vectors, element by element ([`elementwise`]); `Mux`, `Demux` and
//! `Selector` vectors of 1 to 12 and 24 elements. A generic block whose type no wire, wired
//! port set or value param tells is f64 if its kind has an f64 instance (`Mux`, `Demux` and
//! `Selector` have none: for them it is an error).

use crate::registry::Registry;

pub mod any;
pub mod chirp;
pub mod constant;
pub mod csv_sink;
pub mod csv_source;
pub mod dead_zone;
pub mod demux;
pub mod elementwise;
pub mod event_counter;
pub mod gain;
pub mod low_pass;
pub mod mass_spring_damper;
pub mod mux;
pub mod pid;
pub mod product;
pub mod ramp;
pub mod rate_limiter;
pub mod saturation;
pub mod selector;
pub mod sequence;
pub mod sine;
pub mod step;
pub mod sum;
pub mod switch;
pub mod unit_delay;
pub mod zero_order_hold;

pub use any::Any;
pub use chirp::Chirp;
pub use constant::Constant;
pub use csv_sink::CsvSink;
pub use csv_source::CsvSource;
pub use dead_zone::DeadZone;
pub use demux::Demux;
pub use event_counter::EventCounter;
pub use gain::Gain;
pub use low_pass::LowPass;
pub use mass_spring_damper::MassSpringDamper;
pub use mux::Mux;
pub use pid::Pid;
pub use product::Product;
pub use ramp::Ramp;
pub use rate_limiter::RateLimiter;
pub use saturation::Saturation;
pub use selector::Selector;
pub use sequence::Sequence;
pub use sine::Sine;
pub use step::Step;
pub use sum::Sum;
pub use switch::Switch;
pub use unit_delay::UnitDelay;
pub use zero_order_hold::ZeroOrderHold;

#[cfg(test)]
pub(crate) use crate::testing;

/// Registers the generic blocks and the basic signal types.
// The registry's constructors and methods that need the block library live here, with the
// library, so the registry itself (a lower layer) knows no block.
impl Registry {
    /// A registry with the framework's generic blocks and basic signal types.
    pub fn with_generic_blocks() -> Self {
        let mut r = Self::new();
        register(&mut r);
        r.add::<crate::replay::McapReplay>();
        r
    }

    /// Registers a signal type so replay sources can create ports of it by name, and so the
    /// framework's blocks that work on any signal type (`UnitDelay`, `ZeroOrderHold`,
    /// `Switch`, `Constant`) can carry it.
    pub fn add_signal<T: crate::signal::Signal>(&mut self) -> &mut Self {
        self.insert_signal::<T>();
        // Event cells travel on event wires, which these blocks do not have.
        if T::default().__event_seq().is_none() {
            add_any_signal_kinds::<T>(self);
        }
        self
    }
}

pub fn register(r: &mut Registry) {
    r.add_signal::<f64>().add_signal::<bool>().add_signal::<i64>().add_signal::<u64>().add_signal::<u32>();
    r.add_signal::<crate::port::EventCell<()>>().add_signal::<crate::port::EventCell<f64>>();
    r.add::<Ramp>().add::<Sine>().add::<Chirp>().add::<Sequence>().add::<CsvSource>();
    r.add::<Product>().add::<Any>();
    r.add::<DeadZone>().add::<RateLimiter>();
    r.add::<Pid>().add::<MassSpringDamper>();
    r.add::<EventCounter>().add::<CsvSink>();
    // The arithmetic blocks on f64 and vectors; every vector type is a signal (so the blocks
    // of any signal type carry it too, and replay can create it).
    macro_rules! arithmetic {
        ($t:ty) => {
            r.add_signal::<$t>();
            r.add_generic::<Gain<$t>>().add_generic::<Sum<$t>>().add_generic::<Saturation<$t>>();
            r.add_generic::<LowPass<$t>>().add_generic::<Step<$t>>();
        };
    }
    elementwise::for_each_elementwise!(arithmetic);
    macro_rules! vectors {
        ($n:literal) => {
            r.add_generic::<Mux<$n>>().add_generic::<Demux<$n>>().add_generic::<Selector<$n>>();
        };
    }
    elementwise::for_each_len!(vectors);
}

/// Adds `T` to the framework's blocks that work on any signal type (called by
/// [`Registry::add_signal`]).
pub(crate) fn add_any_signal_kinds<T: crate::signal::Signal>(r: &mut Registry) {
    r.add_generic::<UnitDelay<T>>().add_generic::<ZeroOrderHold<T>>().add_generic::<Switch<T>>().add_generic::<Constant<T>>();
}

/// Most inputs a block with a counted input list (`Sum`, `Product`, `Switch`) may declare;
/// a guard against a typo declaring thousands of required ports.
pub(crate) const MAX_INPUTS: usize = 64;

/// `Ok(v)` if `v` is finite, else an error naming the param and the value found.
pub(crate) fn finite(name: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() { Ok(v) } else { Err(format!("{name} must be finite, found {v}")) }
}

/// `Ok(v)` if `v` is finite and > 0, else an error naming the param and the value found.
pub(crate) fn positive(name: &str, v: f64) -> Result<f64, String> {
    if v.is_finite() && v > 0.0 { Ok(v) } else { Err(format!("{name} must be a finite number > 0, found {v}")) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_a_summary_line_and_printable_default_params() {
        let r = Registry::with_generic_blocks();
        let names: Vec<&str> = r.kind_names().collect();
        for k in [
            "Any",
            "Chirp",
            "Constant",
            "CsvSink",
            "CsvSource",
            "DeadZone",
            "Demux",
            "EventCounter",
            "Gain",
            "LowPass",
            "MassSpringDamper",
            "Mux",
            "Pid",
            "Product",
            "Ramp",
            "RateLimiter",
            "Saturation",
            "Selector",
            "Sequence",
            "Sine",
            "Step",
            "Sum",
            "Switch",
            "UnitDelay",
            "ZeroOrderHold",
        ] {
            let Some(k) = r.kind(k) else { panic!("{k} is not registered: {names:?}") };
            let s = k.summary();
            assert!(s.starts_with(&format!("{}:", k.name)), "{}: summary {s:?} should start with the kind name", k.name);
            assert!(k.doc.contains("Ports:") && k.doc.contains("Params:"), "{}: doc lacks Ports/Params:\n{}", k.name, k.doc);
            assert!(!k.default_params.starts_with('<'), "{}: {}", k.name, k.default_params);
        }
    }

    #[test]
    fn printed_default_params_parse_back() {
        // What `gaitflow blocks KIND` prints as default params must be valid params text.
        use crate::registry::{ParamsText, parse_params};
        fn check<B: crate::BlockKind>() {
            let r = Registry::with_generic_blocks();
            let text = ParamsText { text: r.kind(B::KIND).expect("registered").default_params.clone(), origin: None, edited: false };
            if let Err(e) = parse_params::<B::Params>(&text) {
                panic!("{}: default params {:?} do not parse: {e:?}", B::KIND, text.text);
            }
        }
        check::<Constant>();
        check::<Step>();
        check::<Ramp>();
        check::<Sine>();
        check::<Chirp>();
        check::<Sequence>();
        check::<CsvSource>();
        check::<Sum>();
        check::<Any>();
        check::<Product>();
        check::<Switch>();
        check::<Saturation>();
        check::<DeadZone>();
        check::<RateLimiter>();
        check::<UnitDelay>();
        check::<ZeroOrderHold>();
        check::<LowPass>();
        check::<Pid>();
        check::<MassSpringDamper>();
        check::<EventCounter>();
        check::<CsvSink>();
    }

    /// Runs a graph text in a temp dir for `ticks` ticks and returns the rows of `log.csv`.
    fn run_graph(graph: &str, ticks: u64) -> Vec<Vec<f64>> {
        let tmp = tempfile::tempdir().expect("tempdir");
        let spec = crate::graph::load_str(graph, "test.ron", tmp.path(), &[]).unwrap_or_else(|e| panic!("load: {e:?}"));
        let mut program = crate::build(spec, &Registry::with_generic_blocks()).unwrap_or_else(|e| panic!("build: {e:?}"));
        program
            .run_lockstep::<std::io::Cursor<Vec<u8>>>(ticks, None, &crate::RunOptions::default())
            .unwrap_or_else(|e| panic!("run: {e:?}"));
        let text = std::fs::read_to_string(tmp.path().join("log.csv")).expect("log written");
        text.lines().skip(1).map(|l| l.split(',').map(|v| v.parse::<f64>().expect("number")).collect()).collect()
    }

    #[test]
    fn unit_delay_breaks_an_algebraic_loop_in_a_graph() {
        // acc = 1 + z, z = acc delayed: acc counts 1, 2, 3, ...
        let rows = run_graph(
            r#"(
                rates: { "fast": 1000 },
                blocks: [
                    (name: "one", kind: "Constant", rate: "fast", params: (value: 1.0)),
                    (name: "acc", kind: "Sum", rate: "fast"),
                    (name: "z", kind: "UnitDelay", rate: "fast"),
                    (name: "log", kind: "CsvSink", rate: "fast", params: (file: "log.csv", columns: ["acc", "z"])),
                ],
                wires: ["one.y -> acc.u0", "z.y -> acc.u1", "acc.y -> z.u", "acc.y -> log.acc", "z.y -> log.z"],
            )"#,
            5,
        );
        let want: Vec<Vec<f64>> = (0..5).map(|k| vec![k as f64 / 1000.0, k as f64 + 1.0, k as f64]).collect();
        assert_eq!(rows, want);
    }

    #[test]
    fn pid_controls_the_mass_spring_damper_in_a_graph() {
        // Setpoint step to 1 m at 0.1 s from a 50 Hz planner; PID at 1 kHz on the plant, gains
        // placing the closed-loop poles of s³ + (2 + kd) s² + kp s + ki at −5 (triple).
        let rows = run_graph(
            r#"(
                rates: { "local": 1000, "global": 50 },
                blocks: [
                    (name: "plan", kind: "Sequence", rate: "global", params: (points: [(0.1, 1.0)])),
                    (name: "pid", kind: "Pid", rate: "local", params: (kp: 75.0, ki: 125.0, kd: 13.0, u_min: -100.0, u_max: 100.0)),
                    (name: "plant", kind: "MassSpringDamper", rate: "local"),
                    (name: "log", kind: "CsvSink", rate: "local", params: (file: "log.csv", columns: ["x", "r"])),
                ],
                wires: [
                    "plan.y -> pid.setpoint", "plant.position_m -> pid.measurement", "pid.u -> plant.force",
                    "plant.position_m -> log.x", "plan.y -> log.r",
                ],
            )"#,
            8000,
        );
        assert_eq!(rows.len(), 8000);
        let last = &rows[7999];
        assert_eq!(last[2], 1.0);
        assert!((last[1] - 1.0).abs() < 1e-4, "x(8 s) = {}", last[1]);
        // The plant does not move before the setpoint step reaches it.
        assert!(rows[..100].iter().all(|r| r[1] == 0.0));
    }
}
