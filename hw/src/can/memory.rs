//! A deterministic in-memory CAN bus with any number of endpoints (test double and
//! simulation transport).
//!
//! A frame sent by one endpoint is appended, in send order, to the receive queue of every
//! *other* endpoint (like a real bus, the sender does not see its own frame). Each queue is
//! bounded (`capacity`, preallocated); on overflow the newest frame is dropped and the
//! receiver's next [`try_recv`](CanTransport::try_recv) reports [`CanError::Overrun`] once.
//! A process-wide registry maps names to buses so that graph blocks and test code can meet
//! on `InMemory(name: "...")`. The queues sit behind one mutex, taken once per call and
//! never contended in lockstep runs; this is a test double, not a real-time transport.

use super::frame::CanFrame;
use super::transport::{CanError, CanTransport};
use std::collections::{BTreeMap, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard, OnceLock};

/// Default receive-queue capacity per endpoint, frames.
pub const DEFAULT_QUEUE_CAPACITY: usize = 4096;

struct Queue {
    frames: VecDeque<CanFrame>,
    dropped: u64,
    open: bool,
}

struct Inner {
    name: String,
    capacity: usize,
    queues: Mutex<Vec<Queue>>,
}

/// A shared in-memory bus; clone it to share, call [`InMemoryBus::endpoint`] to attach.
#[derive(Clone)]
pub struct InMemoryBus {
    inner: Arc<Inner>,
}

fn registry() -> &'static Mutex<BTreeMap<String, InMemoryBus>> {
    static R: OnceLock<Mutex<BTreeMap<String, InMemoryBus>>> = OnceLock::new();
    R.get_or_init(Default::default)
}

impl InMemoryBus {
    /// A new, unnamed bus with the default queue capacity.
    pub fn new() -> Self {
        Self::with_capacity("anonymous", DEFAULT_QUEUE_CAPACITY)
    }

    pub fn with_capacity(name: &str, capacity: usize) -> Self {
        InMemoryBus { inner: Arc::new(Inner { name: name.to_string(), capacity: capacity.max(1), queues: Mutex::new(Vec::new()) }) }
    }

    /// The process-wide bus called `name`, created on first use. It lives until
    /// [`InMemoryBus::remove`] (tests should use unique names).
    pub fn named(name: &str) -> Self {
        let mut r = registry().lock().unwrap_or_else(|e| e.into_inner());
        r.entry(name.to_string()).or_insert_with(|| Self::with_capacity(name, DEFAULT_QUEUE_CAPACITY)).clone()
    }

    /// Forgets the named bus (existing endpoints keep working on the old one).
    pub fn remove(name: &str) {
        registry().lock().unwrap_or_else(|e| e.into_inner()).remove(name);
    }

    pub fn name(&self) -> &str {
        &self.inner.name
    }

    fn lock(&self) -> MutexGuard<'_, Vec<Queue>> {
        self.inner.queues.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Attaches a new endpoint (its queue is preallocated to the bus capacity).
    pub fn endpoint(&self) -> InMemoryEndpoint {
        let mut q = self.lock();
        q.push(Queue { frames: VecDeque::with_capacity(self.inner.capacity), dropped: 0, open: true });
        InMemoryEndpoint { bus: self.clone(), index: q.len() - 1 }
    }

    /// Number of attached endpoints (including dropped ones).
    pub fn endpoints(&self) -> usize {
        self.lock().len()
    }
}

impl Default for InMemoryBus {
    fn default() -> Self {
        Self::new()
    }
}

/// One node on an [`InMemoryBus`].
pub struct InMemoryEndpoint {
    bus: InMemoryBus,
    index: usize,
}

impl InMemoryEndpoint {
    pub fn bus(&self) -> &InMemoryBus {
        &self.bus
    }

    /// Frames waiting in this endpoint's queue.
    pub fn pending(&self) -> usize {
        self.bus.lock()[self.index].frames.len()
    }
}

impl CanTransport for InMemoryEndpoint {
    fn send(&mut self, frame: &CanFrame) -> Result<(), CanError> {
        let cap = self.bus.inner.capacity;
        let mut qs = self.bus.lock();
        for (i, q) in qs.iter_mut().enumerate() {
            if i == self.index || !q.open {
                continue;
            }
            if q.frames.len() < cap {
                q.frames.push_back(*frame);
            } else {
                q.dropped += 1;
            }
        }
        Ok(())
    }

    fn send_all(&mut self, frames: &[CanFrame]) -> Result<(), CanError> {
        frames.iter().try_for_each(|f| self.send(f))
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, CanError> {
        let mut qs = self.bus.lock();
        let q = &mut qs[self.index];
        if q.dropped > 0 {
            let dropped = std::mem::take(&mut q.dropped);
            return Err(CanError::Overrun { dropped });
        }
        Ok(q.frames.pop_front())
    }

    fn describe(&self) -> String {
        format!("in-memory bus {:?} (endpoint {})", self.bus.name(), self.index)
    }
}

impl Drop for InMemoryEndpoint {
    fn drop(&mut self) {
        let mut qs = self.bus.lock();
        let q = &mut qs[self.index];
        q.open = false;
        q.frames = VecDeque::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can::CanId;

    #[test]
    fn every_other_endpoint_receives_in_send_order() {
        let bus = InMemoryBus::new();
        let (mut a, mut b, mut c) = (bus.endpoint(), bus.endpoint(), bus.endpoint());
        let f1 = CanFrame::new(CanId::Standard(1), &[1]).unwrap();
        let f2 = CanFrame::new(CanId::Extended(2), &[2, 2]).unwrap();
        a.send(&f1).unwrap();
        b.send(&f2).unwrap();
        assert_eq!(a.try_recv().unwrap(), Some(f2));
        assert_eq!(a.try_recv().unwrap(), None);
        assert_eq!(b.try_recv().unwrap(), Some(f1));
        assert_eq!(c.try_recv().unwrap(), Some(f1));
        assert_eq!(c.try_recv().unwrap(), Some(f2));
        assert_eq!(c.try_recv().unwrap(), None);
    }

    #[test]
    fn overflow_is_reported_once_then_frames_flow() {
        let bus = InMemoryBus::with_capacity("t", 2);
        let (mut a, mut b) = (bus.endpoint(), bus.endpoint());
        let f = CanFrame::new(CanId::Standard(1), &[]).unwrap();
        for _ in 0..5 {
            a.send(&f).unwrap();
        }
        assert!(matches!(b.try_recv(), Err(CanError::Overrun { dropped: 3 })));
        assert_eq!(b.try_recv().unwrap(), Some(f));
        assert_eq!(b.try_recv().unwrap(), Some(f));
        assert_eq!(b.try_recv().unwrap(), None);
    }
}
