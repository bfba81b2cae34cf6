//! Subsystems: a graph file's exported ports (`inputs:`, `outputs:`), instances of other graph
//! files (`instances:`), and their flattening into `instance/block` names, so that the builder,
//! the scheduler and the recorder see one flat graph.

use super::load::{Ordered, Source, load_rec};
use super::{ExportIn, ExportOut, GraphSpec, InstanceSpec, PortRef, WireSpec, ron_options, valid_ident};
use crate::diag::{Diagnostic, Diagnostics, Location, suggest};
use ron::value::RawValue;
use serde::Deserialize;
use std::path::{Path, PathBuf};

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct InstanceRaw<'a> {
    #[serde(borrow)]
    file: &'a RawValue,
    #[serde(borrow, default)]
    set: Option<&'a RawValue>,
}

/// The instance `name` of `spec` declared in this graph (not one nested in another instance).
fn direct<'s>(spec: &'s GraphSpec, name: &str) -> Option<&'s InstanceSpec> {
    spec.instances.iter().find(|i| i.path == name)
}

fn under(block: &str, inst: &str) -> bool {
    block.strip_prefix(inst).is_some_and(|r| r.starts_with('/'))
}

fn unexported(inst: &InstanceSpec, port: &str, output: bool, loc: &Option<Location>) -> Diagnostic {
    let (want, other): (Vec<&str>, Vec<&str>) = if output {
        (inst.outputs.iter().map(|o| o.name.as_str()).collect(), inst.inputs.iter().map(|i| i.name.as_str()).collect())
    } else {
        (inst.inputs.iter().map(|i| i.name.as_str()).collect(), inst.outputs.iter().map(|o| o.name.as_str()).collect())
    };
    let (dir, odir) = if output { ("output", "input") } else { ("input", "output") };
    let list = if want.is_empty() { "none".to_string() } else { want.join(", ") };
    let hint = if other.contains(&port) {
        format!(" (`{port}` is one of its {odir}s)")
    } else if want.is_empty() {
        String::new()
    } else {
        suggest(port, want.iter().copied())
    };
    Diagnostic::new(
        loc.clone(),
        format!("instance `{}` ({}) exports no {dir} `{port}`; its exported {dir}s: {list}{hint}", inst.path, inst.file.display()),
    )
}

/// Resolves a wire written against exported ports of instances of `spec` into the wires
/// between flattened blocks (an exported input may feed several inputs, or none).
pub(super) fn resolve_wire(spec: &GraphSpec, w: WireSpec) -> Result<Vec<WireSpec>, Diagnostic> {
    let mut through = false;
    let from = match direct(spec, &w.from.block) {
        Some(inst) => {
            through = true;
            inst.outputs.iter().find(|o| o.name == w.from.port).ok_or_else(|| unexported(inst, &w.from.port, true, &w.loc))?.source.clone()
        }
        None => w.from.clone(),
    };
    let targets = match direct(spec, &w.to.block) {
        Some(inst) => {
            through = true;
            inst.inputs.iter().find(|i| i.name == w.to.port).ok_or_else(|| unexported(inst, &w.to.port, false, &w.loc))?.targets.clone()
        }
        None => vec![w.to.clone()],
    };
    let via = if through { Some((w.from.clone(), w.to.clone())) } else { w.via.clone() };
    Ok(targets.into_iter().map(|to| WireSpec { from: from.clone(), to, loc: w.loc.clone(), via: via.clone() }).collect())
}

/// Resolves a trigger `instance.event` through the instance's exported outputs.
pub(super) fn resolve_trigger(spec: &GraphSpec, t: PortRef, loc: &Option<Location>) -> Result<PortRef, Diagnostic> {
    match direct(spec, &t.block) {
        Some(inst) => {
            Ok(inst.outputs.iter().find(|o| o.name == t.port).ok_or_else(|| unexported(inst, &t.port, true, loc))?.source.clone())
        }
        None => Ok(t),
    }
}

/// Removes instance `name` (its blocks, its internal wires and every wire to or from it);
/// returns the wires to it as written, so that a replacement can re-resolve them. `None` if
/// there is no such instance.
pub(super) fn remove_instance(spec: &mut GraphSpec, name: &str) -> Option<Vec<WireSpec>> {
    direct(spec, name)?;
    let mut external: Vec<WireSpec> = Vec::new();
    for w in &spec.wires {
        if let Some((f, t)) = &w.via
            && (f.block == name || t.block == name)
            && !external.iter().any(|x| x.from == *f && x.to == *t)
        {
            external.push(WireSpec { from: f.clone(), to: t.clone(), loc: w.loc.clone(), via: None });
        }
    }
    spec.blocks.retain(|b| !under(&b.name, name));
    spec.wires.retain(|w| !under(&w.from.block, name) && !under(&w.to.block, name));
    spec.instances.retain(|i| i.path != name && !under(&i.path, name));
    Some(external)
}

fn in_instance(d: Diagnostics, full: &str, at: &Location) -> Diagnostics {
    Diagnostics(
        d.0.into_iter()
            .map(|mut x| {
                if !x.message.starts_with("in instance `") {
                    x.message = format!("in instance `{full}` (instantiated at {at}): {}", x.message);
                }
                x
            })
            .collect(),
    )
}

/// What a file's `instances:` section needs from the file being parsed.
pub(super) struct Ctx<'a, 's> {
    pub src: &'a Source<'s>,
    pub dir: &'a Path,
    /// Instance path of the file being parsed (empty at the top), for messages.
    pub inst: &'a str,
    /// Whether the file includes another (then an instance may replace an included one).
    pub has_include: bool,
}

/// Instantiates every entry of an `instances: { name: (file: "...", set: {...}) }` map into
/// `spec`.
pub(super) fn instantiate_all(cx: &Ctx, raw: &RawValue, stack: &mut Vec<PathBuf>, spec: &mut GraphSpec, errs: &mut Vec<Diagnostic>) {
    let list = match ron_options().from_str::<Ordered>(raw.get_ron()) {
        Ok(Ordered(l)) => l,
        Err(e) => return errs.push(cx.src.err_at(raw, e)),
    };
    let mut seen: Vec<(String, Location)> = Vec::new();
    for (name, v) in list {
        let loc = cx.src.raw_loc(v);
        if let Some((_, first)) = seen.iter().find(|(n, _)| *n == name) {
            errs.push(Diagnostic::new(Some(loc), format!("instance {name:?} declared twice (first at {first})")));
            continue;
        }
        seen.push((name.clone(), loc.clone()));
        if let Err(e) = instantiate(cx, &name, v, loc, stack, spec) {
            errs.extend(e.0);
        }
    }
}

fn instantiate(
    cx: &Ctx,
    name: &str,
    v: &RawValue,
    loc: Location,
    stack: &mut Vec<PathBuf>,
    spec: &mut GraphSpec,
) -> Result<(), Diagnostics> {
    let src = cx.src;
    if !valid_ident(name) {
        return Err(Diagnostic::new(Some(loc), format!("instance name {name:?} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)")).into());
    }
    if spec.block(name).is_some() {
        return Err(Diagnostic::new(
            Some(loc),
            format!("instance {name:?} has the name of a block of this graph (a wire `{name}.port` would be ambiguous)"),
        )
        .into());
    }
    let ir: InstanceRaw = ron_options().from_str(v.get_ron()).map_err(|e| src.err_at(v, e))?;
    let file = src.string(ir.file, "the subsystem's graph file")?;
    let path = cx.dir.join(&file);
    let full = if cx.inst.is_empty() { name.to_string() } else { format!("{}/{name}", cx.inst) };

    // An including file may replace an included instance; the wires to it are kept.
    let rewire = if direct(spec, name).is_some() {
        if !cx.has_include {
            return Err(Diagnostic::new(Some(loc), format!("instance {name:?} declared twice")).into());
        }
        remove_instance(spec, name).unwrap_or_default()
    } else {
        Vec::new()
    };

    let mut part = load_rec(&path, stack, Some(src.raw_loc(ir.file)), &full, "instance").map_err(|d| in_instance(d, &full, &loc))?;
    let mut errs = Vec::new();
    if let Some(set) = ir.set {
        match ron_options().from_str::<Ordered>(set.get_ron()) {
            Ok(Ordered(list)) => {
                for (p, v) in list {
                    let vloc = src.raw_loc(v);
                    if let Err(e) = super::load::apply_set(&mut part, &p, v.get_ron().trim(), Some(vloc.clone())) {
                        errs.push(Diagnostic::new(Some(vloc), format!("in instance `{full}` ({}): set {p:?}: {e}", path.display())));
                    }
                }
            }
            Err(e) => errs.push(src.err_at(set, e)),
        }
    }

    // Rate groups are global: a subsystem's groups join the parent's, and must agree.
    for r in &part.rates {
        match spec.rates.iter().find(|x| x.name == r.name) {
            Some(x) if x.hz != r.hz => errs.push(Diagnostic::new(
                Some(loc.clone()),
                format!(
                    "instance `{full}`: rate group {:?} is {} Hz in {} but {} Hz here{}",
                    r.name,
                    r.hz,
                    r.loc.as_ref().map_or_else(|| path.display().to_string(), |l| l.to_string()),
                    x.hz,
                    x.loc.as_ref().map(|l| format!(" ({l})")).unwrap_or_default()
                ),
            )),
            Some(_) => {}
            None => spec.rates.push(r.clone()),
        }
    }

    let pre = |p: &PortRef| PortRef { block: format!("{name}/{}", p.block), port: p.port.clone() };
    for mut b in part.blocks {
        b.name = format!("{name}/{}", b.name);
        b.trigger = b.trigger.as_ref().map(pre);
        if let Some(old) = spec.block(&b.name) {
            errs.push(Diagnostic::new(
                b.loc.clone(),
                format!("block {:?} of instance `{full}` clashes with block {:?} declared at {}", b.name, old.name, fmt_loc(&old.loc)),
            ));
            continue;
        }
        spec.blocks.push(b);
    }
    for w in part.wires {
        let via = w.via.as_ref().map(|(f, t)| (pre(f), pre(t)));
        spec.wires.push(WireSpec { from: pre(&w.from), to: pre(&w.to), loc: w.loc, via });
    }
    for mut i in part.instances {
        i.path = format!("{name}/{}", i.path);
        for e in &mut i.inputs {
            e.targets = e.targets.iter().map(pre).collect();
        }
        for e in &mut i.outputs {
            e.source = pre(&e.source);
        }
        spec.instances.push(i);
    }
    spec.instances.push(InstanceSpec {
        path: name.to_string(),
        file: path.clone(),
        loc: Some(loc),
        inputs: part.inputs.into_iter().map(|e| ExportIn { targets: e.targets.iter().map(pre).collect(), ..e }).collect(),
        outputs: part.outputs.into_iter().map(|e| ExportOut { source: pre(&e.source), ..e }).collect(),
    });
    for w in rewire {
        match resolve_wire(spec, w) {
            Ok(ws) => spec.wires.extend(ws),
            Err(e) => errs.push(e),
        }
    }
    if errs.is_empty() { Ok(()) } else { Err(Diagnostics(errs)) }
}

fn fmt_loc(l: &Option<Location>) -> String {
    l.as_ref().map(|l| l.to_string()).unwrap_or_else(|| "?".into())
}

/// Checks an export's target: a block of this graph, or an exported port of one of its
/// instances (resolved through it).
fn export_target(spec: &GraphSpec, p: PortRef, output: bool, loc: &Location) -> Result<Vec<PortRef>, Diagnostic> {
    if let Some(inst) = direct(spec, &p.block) {
        let l = Some(loc.clone());
        return if output {
            Ok(vec![inst.outputs.iter().find(|o| o.name == p.port).ok_or_else(|| unexported(inst, &p.port, true, &l))?.source.clone()])
        } else {
            Ok(inst.inputs.iter().find(|i| i.name == p.port).ok_or_else(|| unexported(inst, &p.port, false, &l))?.targets.clone())
        };
    }
    if spec.block(&p.block).is_none() {
        let names = spec
            .blocks
            .iter()
            .map(|b| b.name.as_str())
            .chain(spec.instances.iter().filter(|i| !i.path.contains('/')).map(|i| i.path.as_str()));
        return Err(Diagnostic::new(
            Some(loc.clone()),
            format!("no block or instance named {:?} in this graph{}", p.block, suggest(&p.block, names)),
        ));
    }
    Ok(vec![p])
}

/// The entries of an `inputs:`/`outputs:` map (`what`: "input" or "output") whose names are
/// identifiers, with their locations; a map that does not parse, or a bad name, is reported.
fn export_entries<'a>(src: &Source, raw: &'a RawValue, what: &str, errs: &mut Vec<Diagnostic>) -> Vec<(String, &'a RawValue, Location)> {
    let list = match ron_options().from_str::<Ordered>(raw.get_ron()) {
        Ok(Ordered(l)) => l,
        Err(e) => {
            errs.push(src.err_at(raw, e));
            return Vec::new();
        }
    };
    let mut out = Vec::with_capacity(list.len());
    for (name, v) in list {
        let loc = src.raw_loc(v);
        if valid_ident(&name) {
            out.push((name, v, loc));
        } else {
            errs.push(Diagnostic::new(Some(loc), format!("exported {what} name {name:?} is not an identifier")));
        }
    }
    out
}

/// Parses `inputs: { "name": "block.port" | ["block.port", ...] }`.
pub(super) fn parse_inputs(src: &Source, raw: &RawValue, spec: &mut GraphSpec, errs: &mut Vec<Diagnostic>) {
    for (name, v, loc) in export_entries(src, raw, "input", errs) {
        let texts: Vec<String> = match ron_options().from_str::<String>(v.get_ron()) {
            Ok(s) => vec![s],
            Err(_) => match ron_options().from_str::<Vec<String>>(v.get_ron()) {
                Ok(l) => l,
                Err(_) => {
                    errs.push(Diagnostic::new(
                        Some(loc),
                        format!(
                            "exported input {name:?}: expected \"block.port\" or a list [\"block.port\", ...], found `{}`",
                            v.get_ron().trim()
                        ),
                    ));
                    continue;
                }
            },
        };
        let mut targets = Vec::new();
        let mut ok = true;
        for t in texts {
            match PortRef::parse(&t).map_err(|e| Diagnostic::new(Some(loc.clone()), format!("exported input {name:?}: {e}"))).and_then(
                |p| {
                    export_target(spec, p, false, &loc)
                        .map_err(|d| Diagnostic::new(d.loc, format!("exported input {name:?}: {}", d.message)))
                },
            ) {
                Ok(ps) => targets.extend(ps),
                Err(e) => {
                    errs.push(e);
                    ok = false;
                }
            }
        }
        if ok {
            let e = ExportIn { name, targets, loc: Some(loc) };
            match spec.inputs.iter_mut().find(|x| x.name == e.name) {
                Some(old) => *old = e,
                None => spec.inputs.push(e),
            }
        }
    }
}

/// Parses `outputs: { "name": "block.port" }`.
pub(super) fn parse_outputs(src: &Source, raw: &RawValue, spec: &mut GraphSpec, errs: &mut Vec<Diagnostic>) {
    for (name, v, loc) in export_entries(src, raw, "output", errs) {
        let r = src
            .string(v, "an exported output \"block.port\"")
            .and_then(|s| PortRef::parse(&s).map_err(|e| Diagnostic::new(Some(loc.clone()), format!("exported output {name:?}: {e}"))))
            .and_then(|p| {
                export_target(spec, p, true, &loc).map_err(|d| Diagnostic::new(d.loc, format!("exported output {name:?}: {}", d.message)))
            });
        match r {
            Ok(mut ps) => {
                let e = ExportOut { name, source: ps.remove(0), loc: Some(loc) };
                match spec.outputs.iter_mut().find(|x| x.name == e.name) {
                    Some(old) => *old = e,
                    None => spec.outputs.push(e),
                }
            }
            Err(e) => errs.push(e),
        }
    }
}
