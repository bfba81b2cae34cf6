//! Live view: the recorded channels served over the Foxglove WebSocket protocol while the
//! graph runs (`gaitflow run … --live [ADDR:PORT]`), with Foxglove's own SDK (the `foxglove`
//! crate's `WebSocketServer`).
//!
//! Same topics, schemas (`jsonschema`), message encoding (`json`), channel metadata and
//! logical timestamps as the MCAP recording ([`gaitflow_framework::record`]): a Foxglove
//! layout made for a recording works on the live view, `foxglove.FrameTransforms` included.
//!
//! Threads. The recorder hands every message it writes to a [`LiveTap`]
//! ([`gaitflow_framework::RecordTap`]): on the lockstep runner's thread, or on the real-time
//! runner's recorder thread (never on a rate-group thread). The tap copies the message into a
//! buffer taken from a pool of preallocated ones and pushes it into a bounded lock-free queue
//! (`crossbeam::queue::ArrayQueue`); when the pool is empty — the server side is behind — the
//! message is dropped and counted, so the run never waits for the live view. A channel no
//! client subscribes to costs one atomic load per message. One thread of its own
//! (`gf-live`, nice 10) runs a single-threaded tokio runtime with the server and drains the queue into
//! the SDK's channels; the SDK queues per client and drops the oldest messages of a slow
//! client.
//!
//! Read-only: the server advertises no capability, so clients cannot publish, set
//! parameters or call services — nothing a remote client sends reaches the robot.

use anyhow::{Context as _, Result, anyhow};
use crossbeam::queue::ArrayQueue;
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer};
use gaitflow_framework::record::RecordTap;
use gaitflow_framework::{ChannelInfo, port::message_schema};
use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The default address of `--live`: loopback only, Foxglove's default port.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Options of the live view.
#[derive(Clone, Debug)]
pub struct LiveOptions {
    /// Where to listen (port 0: any free port, see [`LiveServer::addr`]).
    pub addr: SocketAddr,
    /// Messages in flight between the recorder and the server (the preallocated buffers).
    pub queue: usize,
    /// Bytes preallocated per buffer (a larger message grows its buffer once).
    pub buffer_bytes: usize,
    /// Messages the server queues per client before it drops that client's oldest.
    pub client_backlog: usize,
    /// Forward at most this many messages per second and channel (in logical time); `None`:
    /// every message.
    pub max_rate_hz: Option<f64>,
}

impl Default for LiveOptions {
    fn default() -> Self {
        LiveOptions {
            addr: DEFAULT_ADDR.parse().expect("valid default address"),
            queue: 8192,
            buffer_bytes: 1024,
            client_backlog: 16384,
            max_rate_hz: None,
        }
    }
}

/// Counters of the hand-over from the recorder to the server.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct LiveStats {
    /// Messages the recorder wrote on channels some client subscribed to (after `max_rate_hz`).
    pub offered: u64,
    /// Of those, handed to the server.
    pub forwarded: u64,
    /// Of those, dropped because the queue to the server was full.
    pub dropped: u64,
}

struct Msg {
    channel: u32,
    log_time: u64,
    data: Vec<u8>,
}

struct Shared {
    /// Kept alive here: the channels and the server hold it only weakly.
    _context: Arc<Context>,
    channels: Vec<Arc<RawChannel>>,
    full: ArrayQueue<Msg>,
    free: ArrayQueue<Vec<u8>>,
    offered: AtomicU64,
    forwarded: AtomicU64,
    dropped: AtomicU64,
    stop: AtomicBool,
    /// The server thread takes nothing from the queue while set ([`LiveServer::hold`]).
    held: AtomicBool,
}

/// A running live-view server. Dropping it (or [`LiveServer::finish`]) forwards what is
/// still queued, closes the connections and stops its thread.
pub struct LiveServer {
    shared: Arc<Shared>,
    addr: SocketAddr,
    thread: Option<std::thread::JoinHandle<()>>,
    max_rate_hz: Option<f64>,
}

impl LiveServer {
    /// Starts the server on its own thread and advertises `channels` (the recorder's, in the
    /// recorder's order). Fails with the address in the message if it cannot listen there.
    pub fn start(channels: &[ChannelInfo], opts: &LiveOptions) -> Result<LiveServer> {
        if opts.queue == 0 {
            return Err(anyhow!("the live view's queue must hold at least one message"));
        }
        if let Some(hz) = opts.max_rate_hz
            && !(hz.is_finite() && hz > 0.0)
        {
            return Err(anyhow!("the live view's rate limit must be a positive number of messages per second, found {hz}"));
        }
        // A context of its own: the process-wide default would mix in anything else that logs
        // through the SDK (and tests start several servers in one process).
        let ctx = Context::new();
        let mut raw = Vec::with_capacity(channels.len());
        for ch in channels {
            let schema = serde_json::to_vec(&message_schema(&ch.schema, ch.bare))?;
            let mut meta = BTreeMap::new();
            meta.insert("block".to_string(), ch.block.clone());
            meta.insert("port".to_string(), ch.port.clone());
            meta.insert("type".to_string(), ch.type_name.clone());
            if ch.bare {
                meta.insert("message".to_string(), "bare".to_string());
            }
            let c = ChannelBuilder::new(ch.topic.clone())
                .context(&ctx)
                .message_encoding("json")
                .schema(Schema::new(ch.type_name.clone(), "jsonschema", schema))
                .metadata(meta)
                .build_raw()
                .map_err(|e| anyhow!("live view: cannot create the channel {}: {e}", ch.topic))?;
            raw.push(c);
        }
        let free = ArrayQueue::new(opts.queue);
        for _ in 0..opts.queue {
            let _ = free.push(Vec::with_capacity(opts.buffer_bytes));
        }
        let shared = Arc::new(Shared {
            _context: ctx.clone(),
            channels: raw,
            full: ArrayQueue::new(opts.queue),
            free,
            offered: AtomicU64::new(0),
            forwarded: AtomicU64::new(0),
            dropped: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            held: AtomicBool::new(false),
        });
        let host = match opts.addr {
            SocketAddr::V4(a) => a.ip().to_string(),
            SocketAddr::V6(a) => format!("[{}]", a.ip()),
        };
        // No `.capabilities(..)`, services, parameter handler or listener: a read-only server.
        let server = WebSocketServer::new()
            .name("gaitflow")
            .context(&ctx)
            .bind(host, opts.addr.port())
            .message_backlog_size(opts.client_backlog.max(1));
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<Result<SocketAddr, String>>();
        let sh = shared.clone();
        let want = opts.addr;
        let thread = std::thread::Builder::new()
            .name("gf-live".into())
            .spawn(move || serve(server, sh, want, ready_tx))
            .context("cannot start the live view's thread")?;
        let addr = match ready_rx.recv() {
            Ok(Ok(a)) => a,
            Ok(Err(e)) => {
                let _ = thread.join();
                return Err(anyhow!("cannot serve the live view on {}: {e}", opts.addr));
            }
            Err(_) => {
                let _ = thread.join();
                return Err(anyhow!("the live view's thread stopped before it served on {}", opts.addr));
            }
        };
        Ok(LiveServer { shared, addr, thread: Some(thread), max_rate_hz: opts.max_rate_hz })
    }

    /// The address the server listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The `ws://` URL a Foxglove client opens.
    pub fn url(&self) -> String {
        format!("ws://{}", self.addr)
    }

    /// True if some client subscribes to channel `channel` (recorder order).
    pub fn subscribed(&self, channel: usize) -> bool {
        self.shared.channels.get(channel).is_some_and(|c| c.has_sinks())
    }

    /// A tap for the recorder ([`gaitflow_framework::McapRecorder::set_tap`]).
    pub fn tap(&self) -> LiveTap {
        let n = self.shared.channels.len();
        let min_gap_ns = self.max_rate_hz.map(|hz| (1e9 / hz) as u64).unwrap_or(0);
        LiveTap { shared: self.shared.clone(), min_gap_ns, next: vec![0; n] }
    }

    /// While `on`, the server thread takes no message from the queue, as if it had fallen
    /// behind: the queue fills and the tap drops (for measuring that path,
    /// `benches/live_handover.rs`). Stopping the server forwards what is queued regardless.
    pub fn hold(&self, on: bool) {
        self.shared.held.store(on, Ordering::Release);
    }

    /// The counters so far.
    pub fn stats(&self) -> LiveStats {
        LiveStats {
            offered: self.shared.offered.load(Ordering::Relaxed),
            forwarded: self.shared.forwarded.load(Ordering::Relaxed),
            dropped: self.shared.dropped.load(Ordering::Relaxed),
        }
    }

    /// Forwards what is still queued, stops the server and returns the final counters.
    pub fn finish(mut self) -> LiveStats {
        self.stop();
        self.stats()
    }

    fn stop(&mut self) {
        self.shared.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for LiveServer {
    fn drop(&mut self) {
        self.stop();
    }
}

/// The server thread: a single-threaded tokio runtime running the SDK's server and the loop
/// that moves queued messages into the SDK's channels.
fn serve(server: WebSocketServer, sh: Arc<Shared>, want: SocketAddr, ready: std::sync::mpsc::Sender<Result<SocketAddr, String>>) {
    // Below the control threads even when they run without real-time priority: nice 10 for
    // this thread (best effort; a failure leaves it at the default).
    #[cfg(target_os = "linux")]
    // SAFETY: plain libc calls on the calling thread's id.
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
    let rt = match tokio::runtime::Builder::new_current_thread().enable_all().build() {
        Ok(rt) => rt,
        Err(e) => {
            let _ = ready.send(Err(format!("cannot start a tokio runtime: {e}")));
            return;
        }
    };
    rt.block_on(async move {
        let handle = match server.start().await {
            Ok(h) => h,
            Err(e) => {
                let _ = ready.send(Err(e.to_string()));
                return;
            }
        };
        let _ = ready.send(Ok(SocketAddr::new(want.ip(), handle.port())));
        loop {
            // Read `stop` before draining: what was queued before it was set goes out.
            let stopping = sh.stop.load(Ordering::Acquire);
            let mut n = 0;
            while !stopping && sh.held.load(Ordering::Acquire) {
                tokio::time::sleep(std::time::Duration::from_millis(1)).await;
                if sh.stop.load(Ordering::Acquire) {
                    break;
                }
            }
            while let Some(m) = sh.full.pop() {
                sh.channels[m.channel as usize].log_with_meta(&m.data, PartialMetadata { log_time: Some(m.log_time) });
                sh.forwarded.fetch_add(1, Ordering::Relaxed);
                let _ = sh.free.push(m.data);
                n += 1;
                if n % 1024 == 0 {
                    // Let the connections' tasks write.
                    tokio::task::yield_now().await;
                }
            }
            if stopping {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(1)).await;
        }
        // Give the connections a moment to write what they queued, then close them; a client
        // that stopped reading cannot hold up the end of the run for more than a second
        // (dropping the shutdown handle aborts its task).
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        let _ = tokio::time::timeout(std::time::Duration::from_secs(1), handle.stop().wait()).await;
    });
}

/// The recorder's side of the live view: copies a message into a free buffer and queues it,
/// or drops and counts it when no buffer is free. Never blocks; allocates only when a message
/// is larger than any it copied into that buffer before.
pub struct LiveTap {
    shared: Arc<Shared>,
    min_gap_ns: u64,
    /// Per channel: the earliest logical time of the next forwarded message.
    next: Vec<u64>,
}

impl RecordTap for LiveTap {
    fn message(&mut self, channel: usize, log_time_ns: u64, data: &[u8]) {
        let s = &*self.shared;
        let Some(c) = s.channels.get(channel) else { return };
        if !c.has_sinks() {
            return;
        }
        if self.min_gap_ns > 0 {
            if log_time_ns < self.next[channel] {
                return;
            }
            self.next[channel] = log_time_ns + self.min_gap_ns;
        }
        s.offered.fetch_add(1, Ordering::Relaxed);
        match s.free.pop() {
            Some(mut buf) => {
                buf.clear();
                buf.extend_from_slice(data);
                // Cannot fail: there are as many buffers as queue places.
                let _ = s.full.push(Msg { channel: channel as u32, log_time: log_time_ns, data: buf });
            }
            None => {
                s.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}
