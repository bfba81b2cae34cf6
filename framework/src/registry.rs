//! The registry of block kinds and signal types.

use crate::block::{Block, BlockKind, Build, module_doc};
use crate::diag::Location;
use crate::port::{AnySlot, Slot};
use crate::signal::Signal;
use std::any::TypeId;
use std::collections::BTreeMap;
use std::sync::Arc;

/// A block kind generic over a signal type: one [`BlockKind`] per type it works on (e.g.
/// `UnitDelay<f64>`, `UnitDelay<Vector3<f64>>`), all with the same `KIND`. A graph names
/// only the kind; the builder infers the type from the wires on the ports that carry it
/// ([`GenericKind::type_port`]) and builds that instance. Register instances with
/// [`Registry::add_generic`].
pub trait GenericKind: BlockKind {
    /// The type parameter this instance was built for.
    type Of: Signal;
    /// Whether port `name` carries the type parameter (`Of`), so a wire on it fixes the type.
    /// Ports of other, fixed types (a `select` input, a `bool` flag) do not.
    fn type_port(name: &str) -> bool;

    /// Whether this instance is the one for a block whose wired ports are `wired`, when no
    /// wire on a typed port tells the type (e.g. `Mux` with `u0`, `u1`, `u2` wired is the
    /// `Vector3<f64>` one). Consulted only after the wires; none by default.
    fn fits(wired: &[&str]) -> bool {
        let _ = wired;
        false
    }

    /// Whether the block's params write out a value of type `Of` (a `Constant`'s `value:
    /// true` is a `bool`, `value: 1.5` an `f64`): consulted, like [`GenericKind::fits`], only
    /// when no wire tells the type. None by default.
    fn fits_params(params: &ParamsText) -> bool {
        let _ = params;
        false
    }
}

/// Whether `params` set the field `field` to a value that parses as a `T` (for
/// [`GenericKind::fits_params`] of blocks with a value param of the generic type).
pub fn params_value_is<T: Signal>(params: &ParamsText, field: &str) -> bool {
    let Ok(ron::Value::Map(m)) = crate::text::ron_options().from_str::<ron::Value>(&params.text) else { return false };
    m.iter().any(|(k, v)| matches!(k, ron::Value::String(s) if s == field) && v.clone().into_rust::<T>().is_ok())
}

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

pub(crate) type BuildFn = fn(&ParamsText, &mut Build<'_>) -> Result<Box<dyn Block>, BuildError>;

/// One instance of a generic kind: the type it works on and its constructor.
#[derive(Clone)]
pub struct Instance {
    pub type_name: String,
    pub(crate) id: TypeId,
    pub(crate) build: BuildFn,
    pub(crate) fits: fn(&[&str]) -> bool,
    pub(crate) fits_params: fn(&ParamsText) -> bool,
}

/// What makes a kind generic: the instances by type, and which ports carry the type.
#[derive(Clone)]
pub struct Generic {
    /// In registration order (f64 first for the framework's kinds).
    pub instances: Vec<Instance>,
    pub(crate) type_port: fn(&str) -> bool,
}

impl Generic {
    /// The instance for the signal type `id`.
    pub(crate) fn instance(&self, id: TypeId) -> Option<&Instance> {
        self.instances.iter().find(|i| i.id == id)
    }
    /// Whether port `name` carries the type parameter.
    pub fn type_port(&self, name: &str) -> bool {
        (self.type_port)(name)
    }
}

/// One registered block kind.
#[derive(Clone)]
pub struct KindEntry {
    pub name: &'static str,
    /// The module doc of the block's source file.
    pub doc: String,
    /// Default params, pretty RON (of the `f64` instance for generic kinds, else the first).
    pub default_params: String,
    /// For a generic kind: the constructor of its default instance (see `default_params`).
    pub(crate) build: BuildFn,
    /// `Some` for a kind generic over its signal type.
    pub generic: Option<Generic>,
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
#[derive(Default, Clone)]
pub struct Registry {
    kinds: BTreeMap<&'static str, KindEntry>,
    signals: BTreeMap<String, Arc<dyn AnySlot>>,
}

/// Parses params of type `P` from their text, mapping error positions back to the file.
pub fn parse_params<P: serde::de::DeserializeOwned + Default>(p: &ParamsText) -> Result<P, BuildError> {
    if p.text.trim().is_empty() {
        return Ok(P::default());
    }
    match crate::text::ron_options().from_str::<P>(&p.text) {
        Ok(v) => Ok(v),
        Err(e) => {
            let loc = p.origin.as_ref().map(|o| if p.edited { o.clone() } else { o.relative(e.span.start.line, e.span.start.col) });
            Err(BuildError::Params { message: e.code.to_string(), loc })
        }
    }
}

fn default_params<B: BlockKind>() -> String {
    ron::ser::to_string_pretty(&B::Params::default(), ron::ser::PrettyConfig::default())
        .unwrap_or_else(|e| format!("<params do not serialise: {e}>"))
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

    /// Registers a block kind. A later registration of the same name replaces the earlier.
    pub fn add<B: BlockKind>(&mut self) -> &mut Self {
        self.kinds.insert(
            B::KIND,
            KindEntry {
                name: B::KIND,
                doc: module_doc(B::SOURCE),
                default_params: default_params::<B>(),
                build: build_erased::<B>,
                generic: None,
            },
        );
        self
    }

    /// Registers one instance of a generic kind (see [`GenericKind`]): `B::KIND` becomes a
    /// generic kind if it is not one yet (replacing a plain kind of that name), and gains the
    /// type `B::Of` (replacing an earlier instance of the same type).
    pub fn add_generic<B: GenericKind>(&mut self) -> &mut Self {
        let inst = Instance {
            type_name: B::Of::type_name().into_owned(),
            id: TypeId::of::<B::Of>(),
            build: build_erased::<B>,
            fits: B::fits,
            fits_params: B::fits_params,
        };
        let is_f64 = inst.id == TypeId::of::<f64>();
        match self.kinds.get_mut(B::KIND) {
            Some(KindEntry { generic: Some(g), default_params, build, .. }) => {
                if is_f64 {
                    *default_params = self::default_params::<B>();
                    *build = inst.build;
                }
                match g.instances.iter_mut().find(|i| i.id == inst.id) {
                    Some(old) => *old = inst,
                    None if is_f64 => g.instances.insert(0, inst),
                    None => g.instances.push(inst),
                }
            }
            _ => {
                let entry = KindEntry {
                    name: B::KIND,
                    doc: module_doc(B::SOURCE),
                    default_params: default_params::<B>(),
                    build: inst.build,
                    generic: Some(Generic { instances: vec![inst], type_port: B::type_port }),
                };
                self.kinds.insert(B::KIND, entry);
            }
        }
        self
    }

    /// Registers a signal type by name only; [`Registry::add_signal`] (in the block library's
    /// layer, `blocks/mod.rs`) also adds the any-type kinds for it.
    pub(crate) fn insert_signal<T: Signal>(&mut self) {
        self.signals.insert(T::type_name().into_owned(), Slot::new(T::default()));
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

impl crate::block::SignalTypes for Registry {
    fn signal(&self, type_name: &str) -> Option<&Arc<dyn AnySlot>> {
        Registry::signal(self, type_name)
    }
    fn signal_names(&self) -> Box<dyn Iterator<Item = &str> + '_> {
        Box::new(Registry::signal_names(self))
    }
}
