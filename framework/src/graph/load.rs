//! RON loading: syntax, includes, ablation edits and `--set` paths, with file/line/column on
//! every error.

use super::subsys::{self, Ctx};
use super::{BlockSpec, GraphSpec, PortRef, RateSpec, RecordSpec, WireSpec, ron_options, valid_block_name, valid_ident};
use crate::diag::{Diagnostic, Diagnostics, Location, suggest};
use crate::registry::ParamsText;
use ron::value::RawValue;
use serde::Deserialize;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Graph files larger than this are refused (a graph is a few kB; this catches a wrong file).
pub const MAX_FILE_BYTES: usize = 16 << 20;
/// Maximum depth of `include` chains.
pub const MAX_INCLUDE_DEPTH: usize = 16;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRaw<'a> {
    #[serde(borrow, default)]
    include: Option<&'a RawValue>,
    #[serde(borrow, default)]
    rates: Option<&'a RawValue>,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(borrow, default)]
    duration_s: Option<&'a RawValue>,
    #[serde(borrow, default)]
    blocks: Vec<&'a RawValue>,
    #[serde(borrow, default)]
    wires: Vec<&'a RawValue>,
    #[serde(default)]
    record: Option<RecordSpec>,
    #[serde(borrow, default)]
    remove: Vec<&'a RawValue>,
    #[serde(borrow, default)]
    remove_wires: Vec<&'a RawValue>,
    #[serde(borrow, default)]
    set: Option<&'a RawValue>,
    #[serde(borrow, default)]
    instances: Option<&'a RawValue>,
    #[serde(borrow, default)]
    inputs: Option<&'a RawValue>,
    #[serde(borrow, default)]
    outputs: Option<&'a RawValue>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BlockRaw<'a> {
    name: String,
    #[serde(borrow)]
    kind: &'a RawValue,
    #[serde(borrow, default)]
    rate: Option<&'a RawValue>,
    #[serde(borrow, default)]
    trigger: Option<&'a RawValue>,
    #[serde(default)]
    latency: Option<u32>,
    #[serde(borrow, default)]
    params: Option<&'a RawValue>,
}

/// A RON map kept in declaration order, with raw values.
pub(crate) struct Ordered<'a>(pub Vec<(String, &'a RawValue)>);

impl<'de: 'a, 'a> Deserialize<'de> for Ordered<'a> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = Ordered<'de>;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map or struct")
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, mut m: A) -> Result<Self::Value, A::Error> {
                let mut v = Vec::new();
                while let Some(k) = m.next_key::<String>()? {
                    v.push((k, m.next_value::<&'de RawValue>()?));
                }
                Ok(Ordered(v))
            }
        }
        d.deserialize_any(V)
    }
}

/// One source text with its name and line index.
pub(super) struct Source<'s> {
    file: Arc<str>,
    text: &'s str,
    /// Byte offset of the start of every line (so locating is O(log n), not O(n)).
    line_starts: Vec<usize>,
}

impl<'s> Source<'s> {
    fn new(file: &str, text: &'s str) -> Self {
        let line_starts = std::iter::once(0).chain(text.match_indices('\n').map(|(i, _)| i + 1)).collect();
        Source { file: Arc::from(file), text, line_starts }
    }

    /// Location of a sub-slice of `text`.
    fn loc_of(&self, sub: &str) -> Location {
        let start = self.text.as_ptr() as usize;
        let p = sub.as_ptr() as usize;
        let off = if p >= start && p <= start + self.text.len() { p - start } else { 0 };
        let line = self.line_starts.partition_point(|&s| s <= off).max(1);
        let ls = self.line_starts[line - 1];
        let col = self.text.get(ls..off).map_or(1, |seg| seg.chars().count() + 1);
        Location::new(&self.file, line, col)
    }
    pub(super) fn raw_loc(&self, raw: &RawValue) -> Location {
        let t = raw.get_ron();
        let trimmed = t.trim_start();
        self.loc_of(&t[t.len() - trimmed.len()..])
    }
    pub(super) fn err_at(&self, raw: &RawValue, e: ron::error::SpannedError) -> Diagnostic {
        Diagnostic::new(Some(self.raw_loc(raw).relative(e.span.start.line, e.span.start.col)), e.code.to_string())
    }
    pub(super) fn string(&self, raw: &RawValue, what: &str) -> Result<String, Diagnostic> {
        ron_options()
            .from_str::<String>(raw.get_ron())
            .map_err(|_| Diagnostic::new(Some(self.raw_loc(raw)), format!("expected {what} as a string, found `{}`", raw.get_ron().trim())))
    }
}

/// Reads and parses a graph file with its includes; `sets` are `--set path=value` overrides
/// applied last.
pub fn load_file(path: &Path, sets: &[String]) -> Result<GraphSpec, Diagnostics> {
    let mut stack = Vec::new();
    let mut spec = load_rec(path, &mut stack, None, "", "include")?;
    spec.file = path.display().to_string();
    apply_cli_sets(&mut spec, sets)?;
    Ok(spec)
}

/// Parses a graph from a string (`name` is used in messages; includes resolve against `dir`).
pub fn load_str(text: &str, name: &str, dir: &Path, sets: &[String]) -> Result<GraphSpec, Diagnostics> {
    let mut stack = Vec::new();
    let mut spec = parse_text(text, name, dir, &mut stack, "")?;
    spec.file = name.to_string();
    apply_cli_sets(&mut spec, sets)?;
    Ok(spec)
}

fn apply_cli_sets(spec: &mut GraphSpec, sets: &[String]) -> Result<(), Diagnostics> {
    let errs: Vec<Diagnostic> = sets
        .iter()
        .filter_map(|s| {
            spec.apply_set_arg(s)
                .err()
                .map(|e| Diagnostic::new(Some(Location { file: "--set".into(), line: 0, col: 0 }), format!("{s}: {e}")))
        })
        .collect();
    if errs.is_empty() { Ok(()) } else { Err(Diagnostics(errs)) }
}

fn read_text(path: &Path, from: Option<Location>) -> Result<String, Diagnostic> {
    let name = path.display().to_string();
    let meta = std::fs::metadata(path).map_err(|e| Diagnostic::new(from.clone(), format!("cannot read graph file {name}: {e}")))?;
    if !meta.is_file() {
        return Err(Diagnostic::new(from, format!("{name} is not a file")));
    }
    if meta.len() > MAX_FILE_BYTES as u64 {
        return Err(Diagnostic::new(from, format!("{name} is {} bytes; graph files are limited to {MAX_FILE_BYTES} bytes", meta.len())));
    }
    let bytes = std::fs::read(path).map_err(|e| Diagnostic::new(from.clone(), format!("cannot read graph file {name}: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        let good = e.utf8_error().valid_up_to();
        let text = String::from_utf8_lossy(&e.as_bytes()[..good]).into_owned();
        let loc = Location::new(&Arc::from(name.as_str()), 1, 1).advance(&text, good);
        Diagnostic::new(Some(loc), "graph file is not valid UTF-8 text (is this a binary file?)")
    })
}

/// Loads `path` as an include or (`what` = "instance") as a subsystem instance with instance
/// path `inst`; `stack` holds the files being loaded, so a cycle through includes or instances
/// is an error.
pub(super) fn load_rec(
    path: &Path,
    stack: &mut Vec<PathBuf>,
    from: Option<Location>,
    inst: &str,
    what: &str,
) -> Result<GraphSpec, Diagnostics> {
    let canon = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    if let Some(i) = stack.iter().position(|p| *p == canon) {
        let chain: Vec<String> = stack[i..].iter().chain(std::iter::once(&canon)).map(|p| p.display().to_string()).collect();
        return Err(Diagnostic::new(from, format!("{what} cycle: {}", chain.join(" -> "))).into());
    }
    if stack.len() >= MAX_INCLUDE_DEPTH {
        return Err(Diagnostic::new(from, format!("includes nested deeper than {MAX_INCLUDE_DEPTH} files")).into());
    }
    let text = read_text(path, from)?;
    stack.push(canon);
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let r = parse_text(&text, &path.display().to_string(), &dir, stack, inst);
    stack.pop();
    r
}

fn parse_text(text: &str, name: &str, dir: &Path, stack: &mut Vec<PathBuf>, inst: &str) -> Result<GraphSpec, Diagnostics> {
    let src = Source::new(name, text);
    let raw: FileRaw = ron_options()
        .from_str(text)
        .map_err(|e| Diagnostic::new(Some(Location::new(&src.file, e.span.start.line, e.span.start.col)), e.code.to_string()))?;
    let mut errs = Vec::new();

    // Start from the included graph, or from nothing.
    let mut spec = match raw.include {
        Some(inc) => {
            let loc = src.raw_loc(inc);
            let p = src.string(inc, "an include path")?;
            let path = dir.join(&p);
            load_rec(&path, stack, Some(loc), inst, "include")?
        }
        None => GraphSpec::default(),
    };

    // Ablation edits on the included graph.
    for r in &raw.remove {
        match src.string(r, "a block name") {
            Ok(n) if subsys::remove_instance(&mut spec, &n).is_some() => {}
            Ok(n) => {
                if spec.block(&n).is_none() {
                    errs.push(Diagnostic::new(
                        Some(src.raw_loc(r)),
                        format!("cannot remove block {n:?}: no such block{}", suggest(&n, spec.blocks.iter().map(|b| b.name.as_str()))),
                    ));
                }
                spec.blocks.retain(|b| b.name != n);
                spec.wires.retain(|w| w.from.block != n && w.to.block != n);
                for b in &mut spec.blocks {
                    if b.trigger.as_ref().is_some_and(|t| t.block == n) {
                        errs.push(Diagnostic::new(
                            Some(src.raw_loc(r)),
                            format!("cannot remove block {n:?}: block {:?} is triggered by it", b.name),
                        ));
                    }
                }
            }
            Err(e) => errs.push(e),
        }
    }
    for r in &raw.remove_wires {
        let w = src.string(r, "a wire").and_then(|s| WireSpec::parse(&s, None).map_err(|e| Diagnostic::new(Some(src.raw_loc(r)), e)));
        let w = w.and_then(|w| {
            let text = w.text();
            subsys::resolve_wire(&spec, WireSpec { loc: Some(src.raw_loc(r)), ..w }).map(|ws| (text, ws))
        });
        match w {
            Ok((text, ws)) => {
                let before = spec.wires.len();
                spec.wires.retain(|x| !ws.iter().any(|w| x.from == w.from && x.to == w.to));
                if spec.wires.len() == before {
                    errs.push(Diagnostic::new(
                        Some(src.raw_loc(r)),
                        format!("cannot remove wire \"{text}\": the included graph has no such wire"),
                    ));
                }
            }
            Err(e) => errs.push(e),
        }
    }

    if let Some(rates) = raw.rates {
        match ron_options().from_str::<Ordered>(rates.get_ron()) {
            Ok(Ordered(list)) => {
                for (n, v) in list {
                    let loc = src.raw_loc(v);
                    if !valid_ident(&n) {
                        errs.push(Diagnostic::new(Some(loc.clone()), format!("rate group name {n:?} is not an identifier")));
                    }
                    match ron_options().from_str::<u32>(v.get_ron()) {
                        Ok(hz) => upsert_rate(&mut spec, RateSpec { name: n, hz, loc: Some(loc) }),
                        Err(_) => errs.push(Diagnostic::new(
                            Some(loc),
                            format!("rate of group {n:?}: expected a whole number of Hz (e.g. 1000), found `{}`", v.get_ron().trim()),
                        )),
                    }
                }
            }
            Err(e) => errs.push(src.err_at(rates, e)),
        }
    }
    if let Some(s) = raw.seed {
        spec.seed = s;
    }
    if let Some(d) = raw.duration_s {
        match duration_value(d.get_ron().trim()) {
            Ok(d) => spec.duration_s = Some(d),
            Err(e) => errs.push(Diagnostic::new(Some(src.raw_loc(d)), format!("duration_s: {e}"))),
        }
    }
    if let Some(r) = raw.record {
        spec.record = r;
    }

    if let Some(insts) = raw.instances {
        let cx = Ctx { src: &src, dir, inst, has_include: raw.include.is_some() };
        subsys::instantiate_all(&cx, insts, stack, &mut spec, &mut errs);
    }

    for b in &raw.blocks {
        match parse_block(&src, b, dir).and_then(|mut bs| {
            if let Some(t) = bs.trigger.take() {
                bs.trigger = Some(subsys::resolve_trigger(&spec, t, &bs.loc)?);
            }
            if spec.instances.iter().any(|i| i.path == bs.name) {
                return Err(Diagnostic::new(
                    bs.loc.clone(),
                    format!("block {:?} has the name of an instance of this graph (a wire `{}.port` would be ambiguous)", bs.name, bs.name),
                ));
            }
            Ok(bs)
        }) {
            Ok(bs) => {
                if let Some(old) = spec.blocks.iter_mut().find(|x| x.name == bs.name) {
                    if raw.include.is_none() {
                        errs.push(Diagnostic::new(
                            bs.loc.clone(),
                            format!(
                                "block {:?} declared twice (first at {})",
                                bs.name,
                                old.loc.as_ref().map(|l| l.to_string()).unwrap_or_default()
                            ),
                        ));
                    }
                    *old = bs;
                } else {
                    spec.blocks.push(bs);
                }
            }
            Err(e) => errs.push(e),
        }
    }
    for w in &raw.wires {
        let loc = src.raw_loc(w);
        match src
            .string(w, "a wire \"producer.port -> consumer.port\"")
            .and_then(|s| WireSpec::parse(&s, Some(loc.clone())).map_err(|e| Diagnostic::new(Some(loc), e)))
        {
            Ok(w) => match subsys::resolve_wire(&spec, w) {
                Ok(ws) => spec.wires.extend(ws),
                Err(e) => errs.push(e),
            },
            Err(e) => errs.push(e),
        }
    }

    if let Some(set) = raw.set {
        match ron_options().from_str::<Ordered>(set.get_ron()) {
            Ok(Ordered(list)) => {
                for (path, v) in list {
                    let loc = src.raw_loc(v);
                    if let Err(e) = apply_set(&mut spec, &path, v.get_ron().trim(), Some(loc.clone())) {
                        errs.push(Diagnostic::new(Some(loc), format!("set {path:?}: {e}")));
                    }
                }
            }
            Err(e) => errs.push(src.err_at(set, e)),
        }
    }

    // Exported ports, checked against the blocks and instances declared above.
    if let Some(i) = raw.inputs {
        subsys::parse_inputs(&src, i, &mut spec, &mut errs);
    }
    if let Some(o) = raw.outputs {
        subsys::parse_outputs(&src, o, &mut spec, &mut errs);
    }

    if errs.is_empty() { Ok(spec) } else { Err(Diagnostics(errs)) }
}

fn upsert_rate(spec: &mut GraphSpec, r: RateSpec) {
    match spec.rates.iter_mut().find(|x| x.name == r.name) {
        Some(old) => *old = r,
        None => spec.rates.push(r),
    }
}

fn parse_block(src: &Source, raw: &RawValue, dir: &Path) -> Result<BlockSpec, Diagnostic> {
    let loc = src.raw_loc(raw);
    let b: BlockRaw = ron_options().from_str(raw.get_ron()).map_err(|e| src.err_at(raw, e))?;
    if !valid_block_name(&b.name) {
        return Err(Diagnostic::new(Some(loc), format!("block name {:?} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)", b.name)));
    }
    let kind = src.string(b.kind, "the block kind")?;
    let rate = b.rate.map(|r| src.string(r, "a rate group name")).transpose()?;
    let trigger = match b.trigger {
        Some(t) => {
            let s = src.string(t, "a trigger \"block.event_port\"")?;
            Some(PortRef::parse(&s).map_err(|e| Diagnostic::new(Some(src.raw_loc(t)), format!("trigger of block {:?}: {e}", b.name)))?)
        }
        None => None,
    };
    if rate.is_some() && trigger.is_some() {
        return Err(Diagnostic::new(Some(loc), format!("block {:?} has both `rate` and `trigger`; give one", b.name)));
    }
    let params = match b.params {
        Some(p) => ParamsText { text: p.get_ron().trim().to_string(), origin: Some(src.raw_loc(p)), edited: false },
        None => ParamsText { text: String::new(), origin: Some(loc.clone()), edited: false },
    };
    Ok(BlockSpec {
        name: b.name,
        kind,
        rate,
        trigger,
        latency: b.latency,
        params,
        kind_loc: Some(src.raw_loc(b.kind)),
        loc: Some(loc),
        dir: dir.to_path_buf(),
    })
}

/// A run length in simulated seconds: finite and positive (a negative, zero or NaN length
/// would load and run no tick at all, which looks like a run that did nothing wrong).
fn duration_value(v: &str) -> Result<f64, String> {
    let d: f64 = ron_options().from_str(v).map_err(|_| format!("expected a positive number of seconds, found `{v}`"))?;
    if d.is_finite() && d > 0.0 { Ok(d) } else { Err(format!("expected a positive, finite number of seconds, found {d}")) }
}

/// A string-valued override: a RON string, or a bare identifier for shell convenience
/// (`--set blocks.est.kind=LowPass`).
fn string_value(v: &str) -> Result<String, String> {
    match ron_options().from_str::<String>(v) {
        Ok(s) => Ok(s),
        Err(_) if valid_ident(v) => Ok(v.to_string()),
        Err(_) => Err(format!("expected a string, found `{v}`")),
    }
}

pub(crate) fn apply_set(spec: &mut GraphSpec, path: &str, value: &str, origin: Option<Location>) -> Result<(), String> {
    let parts: Vec<&str> = path.split('.').collect();
    let parse_err = |what: &str| format!("expected {what}, found `{value}`");
    match parts.as_slice() {
        ["seed"] => spec.seed = ron_options().from_str(value).map_err(|_| parse_err("a whole number"))?,
        ["duration_s"] => spec.duration_s = Some(duration_value(value)?),
        ["record"] => spec.record = ron_options().from_str(value).map_err(|_| parse_err("All, None or Only([\"block.port\", ...])"))?,
        ["rates", name] => {
            let hz = ron_options().from_str(value).map_err(|_| parse_err("a whole number of Hz"))?;
            upsert_rate(spec, RateSpec { name: name.to_string(), hz, loc: origin });
        }
        ["blocks", name, rest @ ..] => {
            let names: Vec<String> = spec.blocks.iter().map(|b| b.name.clone()).collect();
            let b = spec
                .blocks
                .iter_mut()
                .find(|b| b.name == *name)
                .ok_or_else(|| format!("no block named {name:?}{}", suggest(name, names.iter().map(String::as_str))))?;
            match rest {
                ["kind"] => b.kind = string_value(value)?,
                ["rate"] => {
                    b.rate = Some(string_value(value)?);
                    b.trigger = None;
                }
                ["trigger"] => {
                    b.trigger = Some(PortRef::parse(&string_value(value)?)?);
                    b.rate = None;
                }
                ["latency"] => b.latency = Some(ron_options().from_str(value).map_err(|_| parse_err("a whole number of base ticks"))?),
                ["params"] => {
                    RawValue::from_ron(value).map_err(|e| format!("params are not valid RON: {e}"))?;
                    b.params = ParamsText { text: value.to_string(), origin, edited: false };
                }
                ["params", fields @ ..] if !fields.is_empty() => {
                    b.params.text = super::set_param_field(&b.params.text, fields, value)?;
                    b.params.edited = true;
                    if origin.is_some() {
                        b.params.origin = origin;
                    }
                }
                _ => {
                    return Err(format!(
                        "unknown block setting `{}`; expected kind, rate, trigger, latency, params or params.FIELD",
                        rest.join(".")
                    ));
                }
            }
        }
        _ => {
            return Err(format!(
                "unknown path {path:?}; expected seed, duration_s, record, rates.NAME or blocks.NAME.(kind|rate|trigger|latency|params[.FIELD…])"
            ));
        }
    }
    Ok(())
}
