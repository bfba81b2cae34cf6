//! gaitflow-framework: a deterministic, fixed-rate dataflow runtime for robot control.
//!
//! Blocks with typed ports are wired by RON graph files, scheduled in rate groups that are
//! integer multiples of one base tick, and run either in lockstep (one thread, as fast as
//! possible) or in real time (one thread per rate group) with identical results: values cross
//! rate groups with logical-execution-time semantics. Every wire can be recorded to MCAP.
//! This crate knows nothing about robots.
//!
//! Its modules form layers, each using only lower ones (foundation → signals and ports → block
//! → registry → block library → graph model → build → execution → recording → runners);
//! docs/design.md ("Layers") draws them and tests/layers.rs enforces the order.

pub mod block;
pub mod blocks;
pub mod build;
pub mod diag;
pub mod dot;
pub mod exec;
pub mod golden;
pub mod graph;
pub mod port;
pub mod record;
pub mod registry;
pub mod replay;
pub mod report;
pub mod rt;
pub mod runner;
pub mod signal;
pub mod testing;
pub mod text;

pub use block::{Block, BlockKind, Build, Cx, Fault, Rng};
pub use build::{ChannelInfo, GroupInfo, Program, build};
pub use diag::{Diagnostic, Diagnostics, Location};
pub use exec::RunError;
pub use graph::{GraphSpec, load_file, load_str};
pub use port::{ErasedOut, EventIn, EventOut, In, Out, Ports, PulseIn};
pub use record::{McapRecorder, RecordTap};
pub use registry::{GenericKind, Registry};
pub use report::RunReport;
pub use runner::{RealTimeOptions, RunOptions};
pub use signal::Signal;

/// Re-exports for block authors.
pub mod prelude {
    pub use crate::block::{Block, BlockKind, Build, Cx, Fault};
    pub use crate::port::{EventIn, EventOut, In, Out, PulseIn};
    pub use crate::registry::GenericKind;
    pub use crate::signal::Signal;
    pub use serde::{Deserialize, Serialize};
}
