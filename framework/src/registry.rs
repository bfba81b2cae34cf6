//! The registry of block kinds and signal types.

use crate::block::{Block, BlockKind, Build, module_doc};
use crate::diag::Location;
use crate::port::{AnySlot, Slot};
use crate::signal::Signal;
use std::collections::BTreeMap;
use std::sync::Arc;

/// The RON text of a block's params and where it came from.
#[derive(Clone, Debug)]
pub struct ParamsText {
    /// RON text of the params struct; empty means "all defaults".
    pub text: String,
    /// Where `text` starts in its file.
    pub origin: Option<Location>,
    /// True when an override edited the text (positions inside it are then approximate).
    pub edited: bool,
}

/// Why a block could not be built.
#[derive(Clone, Debug)]
pub enum BuildError {
    /// Params failed to deserialise; `loc` points into the graph file where possible.
    Params { message: String, loc: Option<Location> },
    /// The constructor refused the params (message from the block).
    Block(String),
}

type BuildFn = fn(&ParamsText, &mut Build<'_>) -> Result<Box<dyn Block>, BuildError>;

/// One registered block kind.
pub struct KindEntry {
    pub name: &'static str,
    /// The module doc of the block's source file.
    pub doc: String,
    /// Default params, pretty RON.
    pub default_params: String,
    pub(crate) build: BuildFn,
}

impl KindEntry {
    /// The first sentence of the doc's first paragraph, on one line (for listings).
    pub fn summary(&self) -> String {
        let para: Vec<&str> = self.doc.split("\n\n").next().unwrap_or("").lines().map(str::trim).collect();
        let para = para.join(" ");
        match para.find(". ") {
            Some(i) => para[..=i].to_string(),
            None => para,
        }
    }
}

/// Maps `kind` names to constructors, and signal type names to prototypes.
#[derive(Default)]
pub struct Registry {
    kinds: BTreeMap<&'static str, KindEntry>,
    signals: BTreeMap<String, Arc<dyn AnySlot>>,
}

/// Parses params of type `P` from their text, mapping error positions back to the file.
pub fn parse_params<P: serde::de::DeserializeOwned + Default>(p: &ParamsText) -> Result<P, BuildError> {
    if p.text.trim().is_empty() {
        return Ok(P::default());
    }
    match crate::graph::ron_options().from_str::<P>(&p.text) {
        Ok(v) => Ok(v),
        Err(e) => {
            let loc = p.origin.as_ref().map(|o| if p.edited { o.clone() } else { o.relative(e.span.start.line, e.span.start.col) });
            Err(BuildError::Params { message: e.code.to_string(), loc })
        }
    }
}

fn build_erased<B: BlockKind>(p: &ParamsText, b: &mut Build<'_>) -> Result<Box<dyn Block>, BuildError> {
    let params: B::Params = parse_params(p)?;
    B::build(params, b).map(|blk| Box::new(blk) as Box<dyn Block>).map_err(BuildError::Block)
}

impl Registry {
    /// An empty registry.
    pub fn new() -> Self {
        Self::default()
    }

    /// A registry with the framework's generic blocks and basic signal types.
    pub fn with_generic_blocks() -> Self {
        let mut r = Self::new();
        crate::blocks::register(&mut r);
        r.add::<crate::replay::McapReplay>();
        r
    }

    /// Registers a block kind. A later registration of the same name replaces the earlier.
    pub fn add<B: BlockKind>(&mut self) -> &mut Self {
        let default_params = ron::ser::to_string_pretty(&B::Params::default(), ron::ser::PrettyConfig::default())
            .unwrap_or_else(|e| format!("<params do not serialise: {e}>"));
        self.kinds.insert(B::KIND, KindEntry { name: B::KIND, doc: module_doc(B::SOURCE), default_params, build: build_erased::<B> });
        self
    }

    /// Registers a signal type so replay sources can create ports of it by name.
    pub fn add_signal<T: Signal>(&mut self) -> &mut Self {
        self.signals.insert(T::type_name().into_owned(), Slot::new(T::default()));
        self
    }

    pub fn kind(&self, name: &str) -> Option<&KindEntry> {
        self.kinds.get(name)
    }

    pub fn kinds(&self) -> impl Iterator<Item = &KindEntry> {
        self.kinds.values()
    }

    pub fn kind_names(&self) -> impl Iterator<Item = &str> {
        self.kinds.keys().copied()
    }

    /// Prototype slot of a registered signal type.
    pub fn signal(&self, type_name: &str) -> Option<&Arc<dyn AnySlot>> {
        self.signals.get(type_name)
    }

    pub fn signal_names(&self) -> impl Iterator<Item = &str> {
        self.signals.keys().map(|s| s.as_str())
    }
}
