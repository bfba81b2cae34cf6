//! From a [`GraphSpec`] to a checked, scheduled [`Program`]: instantiates blocks through the
//! [`Registry`], resolves wires, checks types, drivers, rates and triggers, orders every rate
//! group topologically (declaration order breaks ties) and rejects algebraic loops.

use crate::block::{Block, Build, Rng, block_rng};
use crate::diag::{Diagnostic, Diagnostics, Location, suggest};
use crate::graph::{GraphSpec, PortRef};
use crate::port::{AnySlot, AnyValue, Dir, PortDecl, Ports};
use crate::registry::{BuildError, BuildFn, Generic, Registry};
use petgraph::graph::{DiGraph, NodeIndex};
use std::cmp::Reverse;
use std::collections::{BTreeMap, BinaryHeap};
use std::sync::Arc;

/// A value on its way to another rate group: visible there from base tick `visible` on.
/// (Declared here, with the program that holds the values in flight between runs.)
pub(crate) struct Transfer {
    pub visible: u64,
    pub mirror: usize,
    pub value: Box<dyn AnyValue>,
}

/// A rate group of a built program.
#[derive(Clone, Debug)]
pub struct GroupInfo {
    pub name: String,
    pub hz: u32,
    /// Period in base ticks.
    pub period: u32,
}

/// A recorded output.
#[derive(Clone, Debug)]
pub struct ChannelInfo {
    /// `/block/port`
    pub topic: String,
    pub block: String,
    pub port: String,
    pub type_name: String,
    pub schema: serde_json::Value,
    /// Recorded without the `{"value": ...}` wrapper ([`crate::Signal::bare_message`]).
    pub bare: bool,
    pub event: bool,
}

/// A block ready to run, with everything the runtime needs around it.
pub(crate) struct BlockRt {
    pub name: String,
    pub block: Box<dyn Block>,
    pub rng: Rng,
    pub seed: u64,
    /// Trigger slot and the pulse count last seen.
    pub trigger: Option<(Arc<dyn AnySlot>, u64)>,
    /// `(producer slot, latch)`: copied at the end of every group tick.
    pub latches: Vec<Latch>,
    /// Outgoing cross-group links (indices into the group's `out_links`).
    pub sends: Vec<usize>,
    /// Recorded outputs.
    pub records: Vec<Recorded>,
    /// Every slot this block owns (outputs), for reset.
    pub outputs: Vec<Arc<dyn AnySlot>>,
}

/// `(producer slot, latch slot)` of an input of a block without direct feedthrough.
pub(crate) type Latch = (Arc<dyn AnySlot>, Arc<dyn AnySlot>);

/// One recorded output of a block.
pub(crate) struct Recorded {
    pub channel: usize,
    pub slot: Arc<dyn AnySlot>,
    /// For event outputs: the pulse count last recorded (events are recorded when they fire).
    pub last_seq: Option<u64>,
}

/// A cross-group transfer source.
pub(crate) struct OutLink {
    pub slot: Arc<dyn AnySlot>,
    pub to_group: usize,
    pub mirror: usize,
    pub latency: u32,
    /// Producer period in base ticks; `None` for a triggered producer (always send).
    pub producer_period: Option<u32>,
    pub consumer_period: u32,
}

impl OutLink {
    /// Whether the value produced at release `m` is the one some consumer release will read:
    /// with logical execution time the consumer released at `r` reads the latest producer
    /// release `k` with `k + latency <= r`, so only snapshots whose visibility window
    /// `[m + L, m + P + L)` contains a consumer release need to travel.
    #[inline]
    pub fn needed(&self, m: u64) -> bool {
        match self.producer_period {
            None => true,
            Some(p) => {
                let c = u64::from(self.consumer_period);
                let from = m + u64::from(self.latency);
                let first = from.div_ceil(c) * c;
                first < from + u64::from(p)
            }
        }
    }
}

/// The blocks of one rate group in execution order, with their inbound mirrors.
pub(crate) struct GroupExec {
    pub info: GroupInfo,
    pub blocks: Vec<BlockRt>,
    pub mirrors: Vec<Arc<dyn AnySlot>>,
    pub out_links: Vec<OutLink>,
    /// Smallest latency of any link from group `g` into this group, per producer group.
    pub inbound_min_latency: BTreeMap<usize, u32>,
    /// The external-clock error a block reported in the last release ([`crate::Cx::follow_clock`]).
    pub clock_error: Option<i64>,
}

/// A checked, scheduled graph, ready for a runner.
pub struct Program {
    pub spec: GraphSpec,
    pub base_rate_hz: u32,
    pub groups: Vec<GroupInfo>,
    pub channels: Vec<ChannelInfo>,
    /// `(group, block names in execution order)`
    pub schedule: Vec<Vec<String>>,
    pub(crate) execs: Vec<GroupExec>,
    pub(crate) pending: Vec<Vec<Transfer>>,
    pub(crate) next_tick: u64,
}

struct Inst {
    ports: Ports,
    block: Option<Box<dyn Block>>,
    group: Option<usize>,
    loc: Option<Location>,
}

fn port_index(ports: &Ports, name: &str) -> Option<usize> {
    ports.decls.iter().position(|d| d.name == name)
}

/// "f64, Vector2<f64>, …" (at most a dozen, then a count).
fn type_list(g: &Generic) -> String {
    let names: Vec<&str> = g.instances.iter().map(|i| i.type_name.as_str()).collect();
    if names.len() <= 14 { names.join(", ") } else { format!("{} and {} more types", names[..12].join(", "), names.len() - 12) }
}

fn describe(d: &PortDecl) -> String {
    format!("{} {}{} ({})", if d.dir == Dir::In { "input" } else { "output" }, if d.event { "event " } else { "" }, d.name, d.info.name)
}

/// Builds and checks a program. All errors found are reported together.
pub fn build(spec: GraphSpec, registry: &Registry) -> Result<Program, Diagnostics> {
    let mut errs: Vec<Diagnostic> = Vec::new();

    // ---- rate groups -----------------------------------------------------------------
    if spec.rates.is_empty() {
        return Err(Diagnostic::new(
            Some(Location { file: spec.file.as_str().into(), line: 0, col: 0 }),
            "the graph declares no rate groups; add e.g. `rates: { \"local\": 1000 }`",
        )
        .into());
    }
    for r in &spec.rates {
        if r.hz == 0 {
            errs.push(Diagnostic::new(r.loc.clone(), format!("rate group {:?} has 0 Hz; rates must be positive", r.name)));
        }
    }
    if !errs.is_empty() {
        return Err(Diagnostics(errs));
    }
    let base = spec.rates.iter().map(|r| r.hz).max().unwrap_or(1);
    for r in &spec.rates {
        if base % r.hz != 0 {
            errs.push(Diagnostic::new(r.loc.clone(), format!("rate group {:?} runs at {} Hz, which does not divide the base rate {base} Hz (every group must be a whole number of base ticks)", r.name, r.hz)));
        }
    }
    // Group order: fastest first, declaration order among equals.
    let mut order: Vec<usize> = (0..spec.rates.len()).collect();
    order.sort_by_key(|&i| (Reverse(spec.rates[i].hz), i));
    let groups: Vec<GroupInfo> = order
        .iter()
        .map(|&i| GroupInfo { name: spec.rates[i].name.clone(), hz: spec.rates[i].hz, period: base / spec.rates[i].hz.max(1) })
        .collect();
    let group_of = |name: &str| groups.iter().position(|g| g.name == name);

    // ---- instantiate blocks -----------------------------------------------------------
    let mut insts: Vec<Inst> = Vec::with_capacity(spec.blocks.len());
    let mut names: BTreeMap<&str, usize> = BTreeMap::new();
    let mut generic: Vec<usize> = Vec::new();
    let instantiate = |b: &crate::graph::BlockSpec, build: BuildFn, inst: &mut Inst, errs: &mut Vec<Diagnostic>| {
        let period_s = if b.trigger.is_some() { None } else { inst.group.map(|g| f64::from(groups[g].period) / f64::from(base)) };
        let mut bx = Build { name: &b.name, period_s, base_rate_hz: base, dir: &b.dir, registry, ports: Ports::default() };
        match build(&b.params, &mut bx) {
            Ok(blk) => inst.block = Some(blk),
            Err(BuildError::Params { message, loc }) => {
                errs.push(Diagnostic::new(loc.or(b.loc.clone()), format!("block {:?} ({}): invalid params: {message}", b.name, b.kind)))
            }
            Err(BuildError::Block(m)) => errs.push(Diagnostic::new(b.loc.clone(), format!("block {:?} ({}): {m}", b.name, b.kind))),
        }
        for e in &bx.ports.errors {
            errs.push(Diagnostic::new(b.loc.clone(), format!("block {:?} ({}): {e}", b.name, b.kind)));
        }
        inst.ports = bx.ports;
    };
    for (i, b) in spec.blocks.iter().enumerate() {
        if let Some(j) = names.insert(&b.name, i) {
            errs.push(Diagnostic::new(
                b.loc.clone(),
                format!(
                    "block {:?} declared twice (also at {})",
                    b.name,
                    spec.blocks[j].loc.as_ref().map(|l| l.to_string()).unwrap_or_default()
                ),
            ));
        }
        let mut group = None;
        match (&b.rate, &b.trigger) {
            (Some(r), _) => match group_of(r) {
                Some(g) => group = Some(g),
                None => errs.push(Diagnostic::new(
                    b.loc.clone(),
                    format!(
                        "block {:?} uses rate group {r:?}, which is not declared in `rates`{}",
                        b.name,
                        suggest(r, groups.iter().map(|g| g.name.as_str()))
                    ),
                )),
            },
            (None, Some(_)) => {}
            (None, None) if groups.len() == 1 => group = Some(0),
            (None, None) => errs.push(Diagnostic::new(
                b.loc.clone(),
                format!(
                    "block {:?} has neither `rate` nor `trigger` (the graph has {} rate groups: {})",
                    b.name,
                    groups.len(),
                    groups.iter().map(|g| g.name.as_str()).collect::<Vec<_>>().join(", ")
                ),
            )),
        }
        let mut inst = Inst { ports: Ports::default(), block: None, group, loc: b.loc.clone() };
        let Some(kind) = registry.kind(&b.kind) else {
            errs.push(Diagnostic::new(
                b.kind_loc.clone().or(b.loc.clone()),
                format!("block {:?}: unknown block kind {:?}{}", b.name, b.kind, suggest(&b.kind, registry.kind_names())),
            ));
            insts.push(inst);
            continue;
        };
        if kind.generic.is_some() {
            // Built once the wires tell its signal type (below).
            generic.push(i);
        } else {
            instantiate(b, kind.build, &mut inst, &mut errs);
        }
        insts.push(inst);
    }

    // ---- generic blocks: the signal type from the wires ---------------------------------
    // A generic block takes the type of the ports its typed ports are wired to (or the one
    // instance its wired ports fit, see `GenericKind::fits`). Blocks whose typed peers are all
    // known go first; only when none is left, the first (in declaration order) of those
    // with some peers known, so types flow along chains of generic blocks.
    let mut settled: Vec<bool> = vec![false; spec.blocks.len()];
    loop {
        let mut chosen: Option<(usize, Vec<(crate::signal::SignalInfo, String)>)> = None;
        let mut partial: Option<(usize, Vec<(crate::signal::SignalInfo, String)>)> = None;
        for &i in &generic {
            if settled[i] {
                continue;
            }
            let b = &spec.blocks[i];
            let g = registry.kind(&b.kind).and_then(|k| k.generic.as_ref()).expect("generic kind");
            // (type, what fixed it)
            let mut found: Vec<(crate::signal::SignalInfo, String)> = Vec::new();
            let mut complete = true;
            let mut wired: Vec<&str> = Vec::new();
            for w in &spec.wires {
                let (own, peer) = if w.to.block == b.name {
                    (&w.to, &w.from)
                } else if w.from.block == b.name {
                    (&w.from, &w.to)
                } else {
                    continue;
                };
                wired.push(own.port.as_str());
                if !g.type_port(&own.port) {
                    continue;
                }
                let Some(&pi) = names.get(peer.block.as_str()) else { continue };
                if insts[pi].block.is_none() {
                    complete &= !generic.contains(&pi) || settled[pi];
                    continue;
                }
                let Some(k) = port_index(&insts[pi].ports, &peer.port) else { continue };
                let d = &insts[pi].ports.decls[k];
                if d.event || d.any_event {
                    continue; // the wire check reports an event wired to a data port
                }
                if !found.iter().any(|(t, _)| t.id == d.info.id) {
                    let at = w.loc.as_ref().map(|l| format!(" (at {l})")).unwrap_or_default();
                    found.push((d.info.clone(), format!("{peer} on wire \"{}\"{at}", w.text())));
                }
            }
            let mut fit: Vec<&crate::registry::Instance> = g.instances.iter().filter(|inst| (inst.fits)(&wired)).collect();
            if fit.is_empty() {
                fit = g.instances.iter().filter(|inst| (inst.fits_params)(&b.params)).collect();
                // A plain number is an f64 (it also parses as other number types).
                if fit.len() > 1
                    && let Some(f) = fit.iter().find(|inst| inst.id == std::any::TypeId::of::<f64>())
                {
                    fit = vec![*f];
                }
            }
            if let [inst] = fit.as_slice()
                && !found.iter().any(|(t, _)| t.id == inst.id)
            {
                let info = g.instance(inst.id).map(|x| x.type_name.clone()).unwrap_or_default();
                let ports = wired.join(", ");
                found.push((
                    crate::signal::SignalInfo { id: inst.id, name: info, schema: serde_json::Value::Null, bare: false },
                    if (inst.fits)(&wired) { format!("its wired ports ({ports})") } else { "its params".to_string() },
                ));
            }
            if found.is_empty() {
                continue;
            }
            if complete {
                chosen = Some((i, found));
                break;
            }
            if partial.is_none() {
                partial = Some((i, found));
            }
        }
        // Nothing tells the type of what is left: the first of it (in declaration order) that
        // has an f64 instance is f64, the type of every number a graph file writes (a chain of
        // generic blocks with no typed port, e.g. a loop of gains, stays what it always was).
        let fallback = || {
            generic.iter().copied().find(|&i| {
                !settled[i]
                    && registry
                        .kind(&spec.blocks[i].kind)
                        .and_then(|k| k.generic.as_ref())
                        .is_some_and(|g| g.instance(std::any::TypeId::of::<f64>()).is_some())
            })
        };
        let Some((i, found)) = chosen.or(partial).or_else(|| {
            fallback().map(|i| {
                let info = crate::signal::SignalInfo::of::<f64>();
                (i, vec![(info, "nothing else: f64 is the default".to_string())])
            })
        }) else {
            break;
        };
        settled[i] = true;
        let b = &spec.blocks[i];
        let g = registry.kind(&b.kind).and_then(|k| k.generic.as_ref()).expect("generic kind");
        match found.as_slice() {
            [(t, why)] => match g.instance(t.id) {
                Some(inst) => instantiate(b, inst.build, &mut insts[i], &mut errs),
                None => errs.push(Diagnostic::new(
                    b.loc.clone(),
                    format!(
                        "block {:?} ({}): its signal type is {} (from {why}), but {} works on {}",
                        b.name,
                        b.kind,
                        t.name,
                        b.kind,
                        type_list(g)
                    ),
                )),
            },
            [(t1, why1), (t2, why2), ..] => errs.push(Diagnostic::new(
                b.loc.clone(),
                format!(
                    "block {:?} ({}): its signal type is inferred twice, differently: {} from {why1}, and {} from {why2}",
                    b.name, b.kind, t1.name, t2.name
                ),
            )),
            [] => {}
        }
    }
    for &i in &generic {
        if settled[i] {
            continue;
        }
        let b = &spec.blocks[i];
        let Some(kind) = registry.kind(&b.kind) else { continue };
        let g = kind.generic.as_ref().expect("generic kind");
        // Its params are checked all the same (with the default instance), so a typo in them
        // is reported with the rest.
        let mut bx = Build { name: &b.name, period_s: None, base_rate_hz: base, dir: &b.dir, registry, ports: Ports::default() };
        if let Err(BuildError::Params { message, loc }) = (kind.build)(&b.params, &mut bx) {
            errs.push(Diagnostic::new(loc.or(b.loc.clone()), format!("block {:?} ({}): invalid params: {message}", b.name, b.kind)));
        }
        // A peer that failed to build has its own error, which explains this one.
        let peer_failed = spec.wires.iter().any(|w| {
            let peer = if w.to.block == b.name {
                &w.from.block
            } else if w.from.block == b.name {
                &w.to.block
            } else {
                return false;
            };
            names.get(peer.as_str()).is_some_and(|&p| insts[p].block.is_none() && (!generic.contains(&p) || settled[p]))
        });
        if !peer_failed {
            errs.push(Diagnostic::new(
                b.loc.clone(),
                format!(
                    "block {:?} ({}): cannot infer its signal type: no wire connects the ports that carry it to a port of known type; wire one of them to a block with typed ports ({} works on {})",
                    b.name,
                    b.kind,
                    b.kind,
                    type_list(g)
                ),
            ));
        }
    }

    // ---- triggers: a triggered block runs in its event producer's group ------------------
    let trig_port = |t: &PortRef, errs: &mut Vec<Diagnostic>, who: &str, loc: &Option<Location>| -> Option<(usize, usize)> {
        let Some(&pi) = names.get(t.block.as_str()) else {
            errs.push(Diagnostic::new(
                loc.clone(),
                format!("block {who:?}: trigger names unknown block {:?}{}", t.block, suggest(&t.block, names.keys().copied())),
            ));
            return None;
        };
        insts[pi].block.as_ref()?;
        let ports = &insts[pi].ports;
        match port_index(ports, &t.port) {
            Some(k) if ports.decls[k].dir == Dir::Out && ports.decls[k].event => Some((pi, k)),
            Some(k) => {
                errs.push(Diagnostic::new(
                    loc.clone(),
                    format!("block {who:?}: trigger {t} is not an event output (it is the {})", describe(&ports.decls[k])),
                ));
                None
            }
            None => {
                let evs = ports.decls.iter().filter(|d| d.event && d.dir == Dir::Out).map(|d| d.name.as_str());
                errs.push(Diagnostic::new(
                    loc.clone(),
                    format!("block {who:?}: trigger {t}: block {:?} has no port {:?}{}", t.block, t.port, suggest(&t.port, evs)),
                ));
                None
            }
        }
    };
    let mut triggers: Vec<Option<(usize, usize)>> = vec![None; insts.len()];
    for (i, b) in spec.blocks.iter().enumerate() {
        if let Some(t) = &b.trigger {
            triggers[i] = trig_port(t, &mut errs, &b.name, &b.loc);
        }
    }
    // Resolve groups along trigger chains.
    for _ in 0..insts.len() {
        let mut changed = false;
        for i in 0..insts.len() {
            if insts[i].group.is_none()
                && let Some((p, _)) = triggers[i]
                && let Some(g) = insts[p].group
            {
                insts[i].group = Some(g);
                changed = true;
            }
        }
        if !changed {
            break;
        }
    }
    for (i, b) in spec.blocks.iter().enumerate() {
        if b.trigger.is_some() && triggers[i].is_some() && insts[i].group.is_none() {
            errs.push(Diagnostic::new(
                b.loc.clone(),
                format!("block {:?}: its trigger chain never reaches a block with a rate (a cycle of triggers?)", b.name),
            ));
        }
    }

    // ---- wires ------------------------------------------------------------------------
    struct Conn {
        from: (usize, usize),
        to: (usize, usize),
    }
    let mut conns: Vec<Conn> = Vec::new();
    let mut driven: BTreeMap<(usize, usize), usize> = BTreeMap::new(); // input -> wire index
    for (wi, w) in spec.wires.iter().enumerate() {
        let end = |r: &PortRef, want: Dir, errs: &mut Vec<Diagnostic>| -> Option<(usize, usize)> {
            let Some(&bi) = names.get(r.block.as_str()) else {
                errs.push(Diagnostic::new(
                    w.loc.clone(),
                    format!("wire \"{}\": no block named {:?}{}", w.text(), r.block, suggest(&r.block, names.keys().copied())),
                ));
                return None;
            };
            insts[bi].block.as_ref()?;
            let ports = &insts[bi].ports;
            match port_index(ports, &r.port) {
                Some(k) if ports.decls[k].dir == want => Some((bi, k)),
                Some(k) => {
                    errs.push(Diagnostic::new(
                        w.loc.clone(),
                        format!(
                            "wire \"{}\": {r} is the {} of block {:?} ({}), but a wire goes from an output to an input",
                            w.text(),
                            describe(&ports.decls[k]),
                            r.block,
                            spec.blocks[bi].kind
                        ),
                    ));
                    None
                }
                None => {
                    let cands = ports.decls.iter().filter(|d| d.dir == want).map(|d| d.name.as_str());
                    errs.push(Diagnostic::new(
                        w.loc.clone(),
                        format!(
                            "wire \"{}\": block {:?} ({}) has no {} port {:?}{}",
                            w.text(),
                            r.block,
                            spec.blocks[bi].kind,
                            if want == Dir::In { "input" } else { "output" },
                            r.port,
                            suggest(&r.port, cands)
                        ),
                    ));
                    None
                }
            }
        };
        let a = end(&w.from, Dir::Out, &mut errs);
        let b = end(&w.to, Dir::In, &mut errs);
        let (Some(a), Some(b)) = (a, b) else { continue };
        let (da, db) = (&insts[a.0].ports.decls[a.1], &insts[b.0].ports.decls[b.1]);
        let compatible = if db.any_event { da.event } else { da.info.id == db.info.id && da.event == db.event };
        if !compatible {
            errs.push(Diagnostic::new(
                w.loc.clone(),
                format!(
                    "wire \"{}\": type mismatch: {} is {}{}, but {} expects {}{}",
                    w.text(),
                    w.from,
                    if da.event { "event " } else { "" },
                    da.info.name,
                    w.to,
                    if db.event { "event " } else { "" },
                    db.info.name
                ),
            ));
            continue;
        }
        if let Some(prev) = driven.insert(b, wi) {
            let p = &spec.wires[prev];
            errs.push(Diagnostic::new(
                w.loc.clone(),
                format!(
                    "input {} is driven twice: by \"{}\" and by \"{}\" (at {})",
                    w.to,
                    w.text(),
                    p.text(),
                    p.loc.as_ref().map(|l| l.to_string()).unwrap_or_default()
                ),
            ));
            continue;
        }
        conns.push(Conn { from: a, to: b });
    }
    for (bi, inst) in insts.iter().enumerate() {
        if inst.block.is_none() {
            continue;
        }
        for (k, d) in inst.ports.decls.iter().enumerate() {
            if d.dir == Dir::In && d.required && !driven.contains_key(&(bi, k)) {
                errs.push(Diagnostic::new(
                    inst.loc.clone(),
                    format!(
                        "input {}.{} ({}) is required but not wired (block kind {})",
                        spec.blocks[bi].name, d.name, d.info.name, spec.blocks[bi].kind
                    ),
                ));
            }
        }
    }
    for b in &spec.blocks {
        if b.latency == Some(0) {
            errs.push(Diagnostic::new(
                b.loc.clone(),
                format!("block {:?}: latency must be at least 1 base tick (outputs cross rate groups with a logical delay)", b.name),
            ));
        }
    }
    if !errs.is_empty() {
        return Err(Diagnostics(errs));
    }

    // ---- schedule each group ----------------------------------------------------------
    let ng = groups.len();
    let group = |i: usize| insts[i].group.unwrap_or(0);
    let mut schedule_idx: Vec<Vec<usize>> = vec![Vec::new(); ng];
    for g in 0..ng {
        let members: Vec<usize> = (0..insts.len()).filter(|&i| group(i) == g).collect();
        let mut dg: DiGraph<usize, ()> = DiGraph::new();
        let node: BTreeMap<usize, NodeIndex> = members.iter().map(|&i| (i, dg.add_node(i))).collect();
        for c in &conns {
            let (p, q) = (c.from.0, c.to.0);
            if group(p) == g && group(q) == g && insts[q].ports.feedthrough {
                dg.update_edge(node[&p], node[&q], ());
            }
        }
        for &i in &members {
            if let Some((p, _)) = triggers[i]
                && group(p) == g
            {
                dg.update_edge(node[&p], node[&i], ());
            }
        }
        // Algebraic loops: strongly connected components with more than one block, or a
        // feedthrough self-loop.
        let mut looped = false;
        for scc in petgraph::algo::tarjan_scc(&dg) {
            let selfloop = scc.len() == 1 && dg.contains_edge(scc[0], scc[0]);
            if scc.len() > 1 || selfloop {
                looped = true;
                let mut ids: Vec<usize> = scc.iter().map(|n| dg[*n]).collect();
                ids.sort_unstable();
                let list: Vec<String> = ids.iter().map(|&i| format!("{} ({})", spec.blocks[i].name, spec.blocks[i].kind)).collect();
                errs.push(Diagnostic::new(spec.blocks[ids[0]].loc.clone(), format!("algebraic loop in rate group {:?}: {} feed each other within one tick with no delaying block; insert a UnitDelay (or a block without direct feedthrough) on the cycle", groups[g].name, list.join(" -> "))));
            }
        }
        if looped {
            continue;
        }
        // Kahn's algorithm, smallest declaration index first.
        let mut indeg: BTreeMap<NodeIndex, usize> =
            node.values().map(|&n| (n, dg.neighbors_directed(n, petgraph::Direction::Incoming).count())).collect();
        let mut ready: BinaryHeap<Reverse<usize>> = members.iter().filter(|&&i| indeg[&node[&i]] == 0).map(|&i| Reverse(i)).collect();
        while let Some(Reverse(i)) = ready.pop() {
            schedule_idx[g].push(i);
            let mut next: Vec<NodeIndex> = dg.neighbors_directed(node[&i], petgraph::Direction::Outgoing).collect();
            next.sort_by_key(|n| dg[*n]);
            next.dedup();
            for n in next {
                let d = indeg.get_mut(&n).expect("node");
                *d -= 1;
                if *d == 0 {
                    ready.push(Reverse(dg[n]));
                }
            }
        }
    }
    if !errs.is_empty() {
        return Err(Diagnostics(errs));
    }

    // ---- bind wires: direct, latched, or mirrored across groups -----------------------------
    let latency_of = |i: usize| spec.blocks[i].latency.unwrap_or(groups[group(i)].period);
    let mut latches: Vec<Vec<Latch>> = vec![Vec::new(); insts.len()];
    let mut mirrors: Vec<Vec<Arc<dyn AnySlot>>> = vec![Vec::new(); ng];
    let mut mirror_of: BTreeMap<((usize, usize), usize), usize> = BTreeMap::new();
    let mut out_links: Vec<Vec<OutLink>> = (0..ng).map(|_| Vec::new()).collect();
    let mut sends: Vec<Vec<usize>> = vec![Vec::new(); insts.len()];
    let mut inbound_min: Vec<BTreeMap<usize, u32>> = vec![BTreeMap::new(); ng];
    for c in &conns {
        let src = insts[c.from.0].ports.decls[c.from.1].slot.clone().expect("output slot");
        let link = insts[c.to.0].ports.decls[c.to.1].link.clone().expect("input link");
        let (gp, gc) = (group(c.from.0), group(c.to.0));
        let ok = if gp == gc {
            if insts[c.to.0].ports.feedthrough {
                link.bind(&src)
            } else {
                let latch = src.new_like();
                latches[c.to.0].push((src.clone(), latch.clone()));
                link.bind(&latch)
            }
        } else {
            let m = *mirror_of.entry((c.from, gc)).or_insert_with(|| {
                mirrors[gc].push(src.new_like());
                let idx = mirrors[gc].len() - 1;
                let lat = latency_of(c.from.0);
                out_links[gp].push(OutLink {
                    slot: src.clone(),
                    to_group: gc,
                    mirror: idx,
                    latency: lat,
                    producer_period: if spec.blocks[c.from.0].trigger.is_some() { None } else { Some(groups[gp].period) },
                    consumer_period: groups[gc].period,
                });
                sends[c.from.0].push(out_links[gp].len() - 1);
                let e = inbound_min[gc].entry(gp).or_insert(lat);
                *e = (*e).min(lat);
                idx
            });
            link.bind(&mirrors[gc][m])
        };
        debug_assert!(ok, "types were checked");
    }

    // ---- recorded channels -------------------------------------------------------------
    let mut channels = Vec::new();
    let mut records: Vec<Vec<Recorded>> = (0..insts.len()).map(|_| Vec::new()).collect();
    for (i, inst) in insts.iter().enumerate() {
        for d in inst.ports.decls.iter().filter(|d| d.dir == Dir::Out) {
            if spec.record.matches(&spec.blocks[i].name, &d.name) {
                records[i].push(Recorded { channel: channels.len(), slot: d.slot.clone().expect("slot"), last_seq: d.event.then_some(0) });
                channels.push(ChannelInfo {
                    topic: format!("/{}/{}", spec.blocks[i].name, d.name),
                    block: spec.blocks[i].name.clone(),
                    port: d.name.clone(),
                    type_name: d.info.name.clone(),
                    schema: d.info.schema.clone(),
                    bare: d.info.bare,
                    event: d.event,
                });
            }
        }
    }

    // ---- assemble ---------------------------------------------------------------------
    let trig_slots: Vec<Option<Arc<dyn AnySlot>>> =
        triggers.iter().map(|t| t.map(|(p, k)| insts[p].ports.decls[k].slot.clone().expect("event output slot"))).collect();
    let mut slots_of: Vec<Option<BlockRt>> = insts
        .into_iter()
        .enumerate()
        .map(|(i, inst)| {
            let b = &spec.blocks[i];
            Some(BlockRt {
                name: b.name.clone(),
                block: inst.block.expect("built"),
                rng: block_rng(spec.seed, &b.name),
                seed: spec.seed,
                trigger: trig_slots[i].clone().map(|s| (s, 0)),
                latches: std::mem::take(&mut latches[i]),
                sends: std::mem::take(&mut sends[i]),
                records: std::mem::take(&mut records[i]),
                outputs: inst.ports.decls.iter().filter_map(|d| d.slot.clone()).collect(),
            })
        })
        .collect();
    let mut execs = Vec::with_capacity(ng);
    let mut schedule = Vec::with_capacity(ng);
    let mut mirrors_it = mirrors.into_iter();
    let mut links_it = out_links.into_iter();
    let mut inbound_it = inbound_min.into_iter();
    for (g, info) in groups.iter().enumerate() {
        let blocks: Vec<BlockRt> = schedule_idx[g].iter().map(|&i| slots_of[i].take().expect("scheduled once")).collect();
        schedule.push(blocks.iter().map(|b| b.name.clone()).collect());
        execs.push(GroupExec {
            info: info.clone(),
            blocks,
            mirrors: mirrors_it.next().unwrap_or_default(),
            out_links: links_it.next().unwrap_or_default(),
            inbound_min_latency: inbound_it.next().unwrap_or_default(),
            clock_error: None,
        });
    }
    Ok(Program {
        spec,
        base_rate_hz: base,
        groups,
        channels,
        schedule,
        execs,
        pending: (0..ng).map(|_| Vec::new()).collect(),
        next_tick: 0,
    })
}

/// The ports of a block kind built with its default params, one line each (for `gaitflow
/// blocks KIND`); relative file params resolve against `dir`.
pub fn describe_ports(registry: &Registry, kind: &str, dir: &std::path::Path) -> Result<Vec<String>, String> {
    let k = registry.kind(kind).ok_or_else(|| format!("unknown kind {kind:?}"))?;
    let params = crate::registry::ParamsText { text: String::new(), origin: None, edited: false };
    let mut b = Build { name: "probe", period_s: Some(0.001), base_rate_hz: 1000, dir, registry, ports: Ports::default() };
    (k.build)(&params, &mut b).map_err(|e| match e {
        BuildError::Params { message, .. } | BuildError::Block(message) => message,
    })?;
    let mut out: Vec<String> = b
        .ports
        .decls
        .iter()
        .map(|d| {
            let req = if d.dir == Dir::In { if d.required { " (required)" } else { " (optional)" } } else { "" };
            format!(
                "{:<6} {:<16} {:<22} {}{}",
                if d.dir == Dir::In { "in" } else { "out" },
                d.name,
                if d.event { format!("event {}", d.info.name) } else { d.info.name.clone() },
                d.doc,
                req
            )
        })
        .collect();
    if !b.ports.feedthrough {
        out.push("(no direct feedthrough: same-rate inputs are read one tick late, so this block breaks algebraic loops)".into());
    }
    Ok(out)
}
