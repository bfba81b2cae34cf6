//! Graph files: the resolved graph model, RON loading with `include` and overrides, and
//! `--set` paths.
//!
//! A graph file is one RON struct:
//!
//! ```ron
//! (
//!     include: "base.ron",                 // optional: start from another graph
//!     rates: { "local": 1000, "global": 50 },   // rate groups in Hz; the fastest is the base tick
//!     seed: 7,
//!     duration_s: 5.0,
//!     blocks: [
//!         (name: "plant", kind: "MassSpringDamper", rate: "local", params: (mass_kg: 2.0)),
//!         (name: "count", kind: "EventCounter", trigger: "planner.changed"),
//!         (name: "plan", kind: "Sequence", rate: "global", latency: 20),
//!     ],
//!     wires: [ "pid.u -> plant.force" ],
//!     record: All,                         // or Off, or Only(["plant.*", "pid.u"])
//!     // ablation edits, applied to the included graph in this order:
//!     remove: ["blockname"],
//!     remove_wires: ["a.x -> b.y"],
//!     set: { "blocks.pid.params.kp": 2.5, "blocks.est.kind": "LowPass" },
//!     // subsystems: instances of other graph files, flattened to `left/block` names
//!     instances: { "left": (file: "leg.ron", set: { "blocks.pid.params.kp": 2.0 }) },
//!     // this file's exported ports, when another graph instantiates it
//!     inputs: { "setpoint": "pid.setpoint", "w": ["a.w", "b.w"] },
//!     outputs: { "force": "pid.u" },
//! )
//! ```
//!
//! Blocks in an including file replace included blocks of the same name (keeping their
//! wires) or are appended; wires are appended. Wires may name an instance's exported ports
//! (`left.force -> plant.force`); see `subsys.rs` and docs/design.md ("Subsystems").

mod edit;
mod emit;
mod load;
mod subsys;

pub use crate::text::{ron_options, valid_block_name, valid_ident};
pub use edit::set_param_field;
pub use load::{MAX_FILE_BYTES, MAX_INCLUDE_DEPTH, load_file, load_str};

use crate::diag::Location;
use crate::registry::ParamsText;
use std::path::PathBuf;

/// What to record.
#[derive(Clone, Debug, PartialEq, serde::Deserialize, serde::Serialize, Default)]
pub enum RecordSpec {
    /// Every output of every block.
    All,
    /// Nothing.
    #[default]
    Off,
    /// Outputs matching any pattern `block.port`, where either side may be `*` or end in `*`.
    Only(Vec<String>),
}

impl RecordSpec {
    pub fn matches(&self, block: &str, port: &str) -> bool {
        match self {
            RecordSpec::All => true,
            RecordSpec::Off => false,
            RecordSpec::Only(pats) => pats.iter().any(|p| {
                let (b, q) = p.split_once('.').unwrap_or((p.as_str(), "*"));
                glob(b, block) && glob(q, port)
            }),
        }
    }
}

fn glob(pat: &str, s: &str) -> bool {
    match pat.strip_suffix('*') {
        Some(prefix) => s.starts_with(prefix),
        None => pat == s,
    }
}

/// A rate group.
#[derive(Clone, Debug)]
pub struct RateSpec {
    pub name: String,
    pub hz: u32,
    pub loc: Option<Location>,
}

/// One block of a resolved graph.
#[derive(Clone, Debug)]
pub struct BlockSpec {
    pub name: String,
    pub kind: String,
    pub rate: Option<String>,
    pub trigger: Option<PortRef>,
    /// Logical delay, in base ticks, before outputs are visible to other rate groups.
    pub latency: Option<u32>,
    pub params: ParamsText,
    /// Where the block is declared (or overridden).
    pub loc: Option<Location>,
    pub kind_loc: Option<Location>,
    /// Folder of the file that declared the block.
    pub dir: PathBuf,
}

/// `block.port`.
#[derive(Clone, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct PortRef {
    pub block: String,
    pub port: String,
}

impl std::fmt::Display for PortRef {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}", self.block, self.port)
    }
}

impl PortRef {
    /// Parses `block.port`.
    pub fn parse(s: &str) -> Result<PortRef, String> {
        let s = s.trim();
        match s.split_once('.') {
            Some((b, p)) if valid_block_name(b) && valid_ident(p) => Ok(PortRef { block: b.into(), port: p.into() }),
            _ => Err(format!("expected `block.port` (identifiers; a block in an instance is `instance/block`), found {s:?}")),
        }
    }
}

/// A wire `from -> to`.
#[derive(Clone, Debug)]
pub struct WireSpec {
    pub from: PortRef,
    pub to: PortRef,
    pub loc: Option<Location>,
    /// For a wire written against an instance's exported ports: the wire as written
    /// (`robot.feet -> estimator.feet`), so that replacing the instance can re-resolve it.
    pub via: Option<(PortRef, PortRef)>,
}

impl WireSpec {
    /// Parses `"a.out -> b.in"`.
    pub fn parse(s: &str, loc: Option<Location>) -> Result<WireSpec, String> {
        let (a, b) = s.split_once("->").ok_or_else(|| format!("expected a wire \"producer.port -> consumer.port\", found {s:?}"))?;
        Ok(WireSpec { from: PortRef::parse(a)?, to: PortRef::parse(b)?, loc, via: None })
    }
    pub fn text(&self) -> String {
        format!("{} -> {}", self.from, self.to)
    }
}

/// A graph with includes and overrides resolved: what the builder checks and instantiates.
#[derive(Clone, Debug, Default)]
pub struct GraphSpec {
    /// The top-level file (or `<string>`).
    pub file: String,
    pub rates: Vec<RateSpec>,
    pub seed: u64,
    pub duration_s: Option<f64>,
    pub blocks: Vec<BlockSpec>,
    pub wires: Vec<WireSpec>,
    pub record: RecordSpec,
    /// Every instance of a subsystem, nested ones included (`left`, `left/inner`), in
    /// declaration order; their blocks are already flattened into `blocks`.
    pub instances: Vec<InstanceSpec>,
    /// Exported input ports of this graph (when it is instantiated as a subsystem).
    pub inputs: Vec<ExportIn>,
    /// Exported output ports of this graph.
    pub outputs: Vec<ExportOut>,
}

/// One instance of a subsystem graph file, flattened into its parent.
#[derive(Clone, Debug)]
pub struct InstanceSpec {
    /// Instance path: `left`, or `left/inner` for an instance nested in `left`.
    pub path: String,
    /// The subsystem file, as resolved.
    pub file: PathBuf,
    /// Where the instance is declared.
    pub loc: Option<Location>,
    /// Its exported inputs and outputs, resolved to flattened block names.
    pub inputs: Vec<ExportIn>,
    pub outputs: Vec<ExportOut>,
}

/// An exported input: one name fanned out to the inputs it feeds (possibly none: an input a
/// variant of the subsystem accepts and ignores).
#[derive(Clone, Debug)]
pub struct ExportIn {
    pub name: String,
    pub targets: Vec<PortRef>,
    pub loc: Option<Location>,
}

/// An exported output: one name for one output port.
#[derive(Clone, Debug)]
pub struct ExportOut {
    pub name: String,
    pub source: PortRef,
    pub loc: Option<Location>,
}

impl GraphSpec {
    pub fn block(&self, name: &str) -> Option<&BlockSpec> {
        self.blocks.iter().find(|b| b.name == name)
    }

    /// The resolved graph as one self-contained RON file (MCAP metadata, `gaitflow check
    /// --print`).
    pub fn to_ron(&self) -> String {
        emit::to_ron(self)
    }

    /// Applies one `path=value` override (the `--set` syntax); see [`GraphSpec::set`].
    pub fn apply_set_arg(&mut self, arg: &str) -> Result<(), String> {
        let (path, value) =
            arg.split_once('=').ok_or_else(|| format!("expected `path=value` (e.g. blocks.pid.params.kp=2.0), found {arg:?}"))?;
        let origin = Location { file: "--set".into(), line: 0, col: 0 };
        self.set(path.trim(), value.trim(), Some(origin))
    }

    /// Sets `path` to the RON `value`. Paths: `seed`, `duration_s`, `record`, `rates.NAME`,
    /// `blocks.NAME.kind|rate|trigger|latency|params`, `blocks.NAME.params.FIELD[.FIELD…]`.
    pub fn set(&mut self, path: &str, value: &str, origin: Option<Location>) -> Result<(), String> {
        load::apply_set(self, path, value, origin)
    }
}
