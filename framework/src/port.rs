//! Typed ports and the storage cells behind wires.
//!
//! Every output port owns a [`Slot`]: one heap cell holding the current value. An input port
//! holds a link that the builder points at the producer's slot (same rate group), at a mirror
//! slot that the runtime refreshes with logical-execution-time semantics (other rate group), at
//! a latch (input of a block without direct feedthrough), or at its own default slot
//! (unconnected optional input). Reading an input in `step()` is two pointer loads: no
//! allocation, hashing or string look-up.
//!
//! Soundness: a slot is only ever touched by the thread that runs its rate group (cross-group
//! values travel as snapshots through the runtime, never by shared access), and blocks reach
//! slots only through [`Cx`](crate::Cx), whose borrows forbid holding a `&T` from an input
//! while writing an output.

use crate::signal::{Signal, SignalInfo};
use serde_json::Value as Json;
use std::any::Any;
use std::cell::{Cell, UnsafeCell};
use std::sync::Arc;

/// The storage cell of one output port (or of a mirror/latch/default).
pub struct Slot<T> {
    value: UnsafeCell<T>,
}

// SAFETY: see the module doc: a slot is accessed by one thread at a time (the thread of its
// rate group); Arc clones are made and dropped during build/teardown only.
unsafe impl<T: Send> Sync for Slot<T> {}
unsafe impl<T: Send> Send for Slot<T> {}

impl<T: Signal> Slot<T> {
    pub(crate) fn new(v: T) -> Arc<Self> {
        Arc::new(Slot { value: UnsafeCell::new(v) })
    }
    /// SAFETY: caller guarantees no live `&mut` to this slot.
    #[inline(always)]
    pub(crate) unsafe fn get(&self) -> &T {
        unsafe { &*self.value.get() }
    }
    /// SAFETY: caller guarantees exclusive access.
    #[inline(always)]
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn get_mut(&self) -> &mut T {
        unsafe { &mut *self.value.get() }
    }
}

/// A snapshot of a signal value, type-erased (cross-group transfer, recording, replay).
pub trait AnyValue: Send {
    fn as_any(&self) -> &dyn Any;
    fn write_json(&self, out: &mut Vec<u8>) -> Result<(), serde_json::Error>;
}

impl<T: Signal> AnyValue for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
    fn write_json(&self, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        write_message(self, out)
    }
}

/// Every recorded message is a JSON object `{"value": ...}` (Foxglove and the mcap tools want
/// objects at the top level), except for [`Signal::bare_message`] signals, which are objects
/// already and are written as they are.
pub fn write_message<T: Signal>(v: &T, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
    if T::bare_message() {
        return serde_json::to_writer(&mut *out, v);
    }
    out.extend_from_slice(b"{\"value\":");
    serde_json::to_writer(&mut *out, v)?;
    out.push(b'}');
    Ok(())
}

/// The JSON Schema of a recorded message wrapping a signal of schema `inner` (`bare`: the
/// signal's own schema, see [`Signal::bare_message`]).
pub fn message_schema(inner: &Json, bare: bool) -> Json {
    if bare {
        return inner.clone();
    }
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "type": "object",
        "properties": {"value": inner},
        "required": ["value"]
    })
}

/// Type-erased access to a slot, used by the runtime outside `step()`.
///
/// All methods are to be called only from the thread that owns the slot's rate group, while no
/// block of that group is stepping.
pub trait AnySlot: Any + Send + Sync {
    fn info(&self) -> SignalInfo;
    /// A new slot of the same type holding the default value.
    fn new_like(&self) -> Arc<dyn AnySlot>;
    /// `self ← other` (clone_from; allocation-free for fixed-size types). False on type mismatch.
    fn copy_from(&self, other: &dyn AnySlot) -> bool;
    fn snapshot(&self) -> Box<dyn AnyValue>;
    /// Reserves the storage of growable parts ([`Signal::preallocate`]).
    fn preallocate(&self);
    /// `self ← v`; false if `v` has another type.
    fn restore(&self, v: &dyn AnyValue) -> bool;
    fn write_json(&self, out: &mut Vec<u8>) -> Result<(), serde_json::Error>;
    /// Decodes the JSON of one value (a recorded message's `value`, see
    /// [`crate::golden::Recording::series`]) into a value of this slot's type.
    fn decode(&self, value: &[u8]) -> Result<Box<dyn AnyValue>, serde_json::Error>;
    fn reset(&self);
    /// Pulse counter if this is an event slot.
    fn event_seq(&self) -> Option<u64>;
}

impl<T: Signal> AnySlot for Slot<T> {
    fn info(&self) -> SignalInfo {
        SignalInfo::of::<T>()
    }
    fn new_like(&self) -> Arc<dyn AnySlot> {
        Slot::new(T::default())
    }
    fn copy_from(&self, other: &dyn AnySlot) -> bool {
        match (other as &dyn Any).downcast_ref::<Slot<T>>() {
            // SAFETY: runtime-only, owning thread, no block stepping; distinct slots.
            Some(o) if !std::ptr::eq(o, self) => unsafe { self.get_mut().clone_from(o.get()) },
            Some(_) => {}
            None => return false,
        }
        true
    }
    fn preallocate(&self) {
        // SAFETY: as above.
        unsafe { self.get_mut() }.preallocate()
    }
    fn snapshot(&self) -> Box<dyn AnyValue> {
        // SAFETY: as above.
        Box::new(unsafe { self.get() }.clone())
    }
    fn restore(&self, v: &dyn AnyValue) -> bool {
        match v.as_any().downcast_ref::<T>() {
            Some(v) => {
                // SAFETY: as above.
                unsafe { self.get_mut().clone_from(v) };
                true
            }
            None => false,
        }
    }
    fn write_json(&self, out: &mut Vec<u8>) -> Result<(), serde_json::Error> {
        // SAFETY: as above.
        write_message(unsafe { self.get() }, out)
    }
    fn decode(&self, value: &[u8]) -> Result<Box<dyn AnyValue>, serde_json::Error> {
        Ok(Box::new(serde_json::from_slice::<T>(value)?))
    }
    fn reset(&self) {
        // SAFETY: as above.
        unsafe { *self.get_mut() = T::default() }
    }
    fn event_seq(&self) -> Option<u64> {
        // SAFETY: as above.
        unsafe { self.get() }.__event_seq()
    }
}

/// Downcasts an erased slot to its typed slot.
pub(crate) fn downcast_slot<T: Signal>(s: &Arc<dyn AnySlot>) -> Option<Arc<Slot<T>>> {
    (s.clone() as Arc<dyn Any + Send + Sync>).downcast::<Slot<T>>().ok()
}

/// Where an input currently reads from. Rebound by the builder, never during a run.
pub(crate) struct Link<T> {
    target: UnsafeCell<Arc<Slot<T>>>,
}
// SAFETY: rebinding happens during build only (single thread, before the run starts).
unsafe impl<T: Send> Sync for Link<T> {}
unsafe impl<T: Send> Send for Link<T> {}

/// Type-erased handle on an input's link (builder side).
pub(crate) trait AnyLink: Send + Sync {
    /// Points the input at `slot`; false on type mismatch.
    fn bind(&self, slot: &Arc<dyn AnySlot>) -> bool;
}

impl<T: Signal> AnyLink for Link<T> {
    fn bind(&self, slot: &Arc<dyn AnySlot>) -> bool {
        match downcast_slot::<T>(slot) {
            Some(s) => {
                // SAFETY: build time only.
                unsafe { *self.target.get() = s };
                true
            }
            None => false,
        }
    }
}

/// Typed handle on an input port. Read it with [`Cx::get`](crate::Cx::get).
pub struct In<T> {
    pub(crate) link: Arc<Link<T>>,
}

impl<T: Signal> In<T> {
    /// SAFETY: no live `&mut` to the target slot (guaranteed by `Cx` borrows).
    #[inline(always)]
    pub(crate) unsafe fn read(&self) -> &T {
        unsafe { (*self.link.target.get()).get() }
    }
}

/// Typed handle on an output port. Write it with [`Cx::set`](crate::Cx::set) or
/// [`Cx::out`](crate::Cx::out).
pub struct Out<T> {
    pub(crate) slot: Arc<Slot<T>>,
}

/// The value carried by an event port: a pulse counter and the payload of the latest pulse.
/// (`clone_from` forwards to the payload's, so a growable payload keeps its storage.)
#[derive(Default, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EventCell<P> {
    /// Number of pulses fired since the start of the run.
    pub seq: u64,
    /// Payload of the latest pulse (default before the first).
    pub payload: P,
}

impl<P: Clone> Clone for EventCell<P> {
    fn clone(&self) -> Self {
        EventCell { seq: self.seq, payload: self.payload.clone() }
    }
    fn clone_from(&mut self, o: &Self) {
        self.seq = o.seq;
        self.payload.clone_from(&o.payload);
    }
}

impl<P: Signal> Signal for EventCell<P> {
    fn type_name() -> std::borrow::Cow<'static, str> {
        std::borrow::Cow::Owned(format!("Event<{}>", P::type_name()))
    }
    fn schema() -> Json {
        serde_json::json!({"type": "object",
            "properties": {"seq": {"type": "integer"}, "payload": P::schema()},
            "required": ["seq", "payload"]})
    }
    fn preallocate(&mut self) {
        self.payload.preallocate()
    }
    fn __event_seq(&self) -> Option<u64> {
        Some(self.seq)
    }
}

/// Typed handle on an event output. Fire it with [`Cx::emit`](crate::Cx::emit).
pub struct EventOut<P = ()> {
    pub(crate) slot: Arc<Slot<EventCell<P>>>,
}

/// Typed handle on an event input. Poll it with [`Cx::event`](crate::Cx::event) or
/// [`Cx::pulses`](crate::Cx::pulses).
pub struct EventIn<P = ()> {
    pub(crate) inner: In<EventCell<P>>,
    pub(crate) seen: Cell<u64>,
}

/// Handle on an event input that accepts events of any payload type and only counts pulses.
/// Poll it with [`Cx::pulses`](crate::Cx::pulses).
pub struct PulseIn {
    pub(crate) link: Arc<PulseLink>,
    pub(crate) seen: Cell<u64>,
}

impl PulseIn {
    /// See [`EventIn::rearm`].
    pub fn rearm(&self) {
        self.seen.set(0);
    }
}

/// Where a pulse input reads its event cell from (any payload type).
pub(crate) struct PulseLink {
    target: UnsafeCell<Arc<dyn AnySlot>>,
}
// SAFETY: as for `Link`: rebinding happens during build only.
unsafe impl Sync for PulseLink {}
unsafe impl Send for PulseLink {}

impl AnyLink for PulseLink {
    fn bind(&self, slot: &Arc<dyn AnySlot>) -> bool {
        if slot.event_seq().is_none() {
            return false;
        }
        // SAFETY: build time only.
        unsafe { *self.target.get() = slot.clone() };
        true
    }
}

/// Anything `Cx::pulses` can count: typed event inputs and pulse inputs.
pub trait PulseSource {
    #[doc(hidden)]
    fn current_seq(&self) -> u64;
    #[doc(hidden)]
    fn seen_cell(&self) -> &Cell<u64>;
}

impl<P: Signal> PulseSource for EventIn<P> {
    #[inline(always)]
    fn current_seq(&self) -> u64 {
        // SAFETY: called through `Cx` (shared borrow), owning thread.
        unsafe { self.inner.read() }.seq
    }
    fn seen_cell(&self) -> &Cell<u64> {
        &self.seen
    }
}

impl PulseSource for PulseIn {
    #[inline(always)]
    fn current_seq(&self) -> u64 {
        // SAFETY: as above; the target is an event slot (checked at bind).
        unsafe { (*self.link.target.get()).event_seq().unwrap_or(0) }
    }
    fn seen_cell(&self) -> &Cell<u64> {
        &self.seen
    }
}

impl<P> EventIn<P> {
    /// Forgets the pulses this input has seen. Blocks with event inputs call it from
    /// `Block::reset`: a reset sets every event cell back to pulse count 0.
    pub fn rearm(&self) {
        self.seen.set(0);
    }
}

/// Direction of a port.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dir {
    In,
    Out,
}

/// One declared port, as the builder and the registry see it.
pub struct PortDecl {
    pub name: String,
    pub dir: Dir,
    pub event: bool,
    /// Required inputs must be wired; optional ones read their default when not.
    pub required: bool,
    /// A pulse input: accepts an event output of any payload type.
    pub any_event: bool,
    pub doc: String,
    pub info: SignalInfo,
    pub(crate) slot: Option<Arc<dyn AnySlot>>,
    pub(crate) link: Option<Arc<dyn AnyLink>>,
}

/// Port declarations of one block, filled by its constructor.
pub struct Ports {
    pub(crate) decls: Vec<PortDecl>,
    pub(crate) feedthrough: bool,
    pub(crate) errors: Vec<String>,
}

impl Default for Ports {
    fn default() -> Self {
        Ports { decls: Vec::new(), feedthrough: true, errors: Vec::new() }
    }
}

impl Ports {
    fn check_name(&mut self, name: &str) {
        if !crate::text::valid_ident(name) {
            self.errors.push(format!("port name {name:?} is not an identifier ([A-Za-z_][A-Za-z0-9_]*)"));
        } else if self.decls.iter().any(|d| d.name == name) {
            self.errors.push(format!("port {name:?} declared twice"));
        }
    }

    fn push_input<T: Signal>(&mut self, name: &str, default: T, required: bool, event: bool, doc: &str) -> In<T> {
        self.check_name(name);
        let link = Arc::new(Link { target: UnsafeCell::new(Slot::new(default)) });
        self.decls.push(PortDecl {
            name: name.to_string(),
            dir: Dir::In,
            event,
            required,
            any_event: false,
            doc: doc.to_string(),
            info: SignalInfo::of::<T>(),
            slot: None,
            link: Some(link.clone() as Arc<dyn AnyLink>),
        });
        In { link }
    }

    fn push_output<T: Signal>(&mut self, name: &str, event: bool, doc: &str) -> Out<T> {
        self.check_name(name);
        let slot = Slot::new(T::default());
        self.decls.push(PortDecl {
            name: name.to_string(),
            dir: Dir::Out,
            event,
            required: false,
            any_event: false,
            doc: doc.to_string(),
            info: SignalInfo::of::<T>(),
            slot: Some(slot.clone() as Arc<dyn AnySlot>),
            link: None,
        });
        Out { slot }
    }

    /// A required input: the graph must wire it.
    pub fn input<T: Signal>(&mut self, name: &str, doc: &str) -> In<T> {
        self.push_input(name, T::default(), true, false, doc)
    }

    /// An optional input that reads `default` while unwired.
    pub fn input_or<T: Signal>(&mut self, name: &str, default: T, doc: &str) -> In<T> {
        self.push_input(name, default, false, false, doc)
    }

    pub fn output<T: Signal>(&mut self, name: &str, doc: &str) -> Out<T> {
        self.push_output(name, false, doc)
    }

    /// An event input (optional: an unwired event input never fires).
    pub fn event_in<P: Signal>(&mut self, name: &str, doc: &str) -> EventIn<P> {
        EventIn { inner: self.push_input(name, EventCell::default(), false, true, doc), seen: Cell::new(0) }
    }

    /// An event input that accepts events of any payload type and only counts pulses
    /// (optional: an unwired pulse input never fires).
    pub fn pulse_in(&mut self, name: &str, doc: &str) -> PulseIn {
        self.check_name(name);
        let default: Arc<dyn AnySlot> = Slot::new(EventCell::<()>::default());
        let link = Arc::new(PulseLink { target: UnsafeCell::new(default) });
        self.decls.push(PortDecl {
            name: name.to_string(),
            dir: Dir::In,
            event: true,
            required: false,
            any_event: true,
            doc: doc.to_string(),
            info: SignalInfo {
                id: std::any::TypeId::of::<PulseIn>(),
                name: "Event<any>".into(),
                schema: serde_json::json!({}),
                bare: false,
            },
            slot: None,
            link: Some(link.clone() as Arc<dyn AnyLink>),
        });
        PulseIn { link, seen: Cell::new(0) }
    }

    pub fn event_out<P: Signal>(&mut self, name: &str, doc: &str) -> EventOut<P> {
        let Out { slot } = self.push_output::<EventCell<P>>(name, true, doc);
        EventOut { slot }
    }

    /// Declares that no output at tick k depends on an input at tick k (a unit delay, an
    /// integrator, a plant). Same-rate inputs of such a block read the value of the previous
    /// tick, so the block breaks algebraic loops.
    pub fn no_direct_feedthrough(&mut self) {
        self.feedthrough = false;
    }

    /// An output created from a run-time type description (replay sources).
    pub fn output_erased(&mut self, name: &str, like: &Arc<dyn AnySlot>, event: bool, doc: &str) -> ErasedOut {
        self.check_name(name);
        let slot = like.new_like();
        self.decls.push(PortDecl {
            name: name.to_string(),
            dir: Dir::Out,
            event,
            required: false,
            any_event: false,
            doc: doc.to_string(),
            info: slot.info(),
            slot: Some(slot.clone()),
            link: None,
        });
        ErasedOut { slot }
    }

    pub fn decls(&self) -> &[PortDecl] {
        &self.decls
    }
}

/// Output handle of a run-time typed port; written with [`Cx::set_erased`](crate::Cx::set_erased).
pub struct ErasedOut {
    pub(crate) slot: Arc<dyn AnySlot>,
}
