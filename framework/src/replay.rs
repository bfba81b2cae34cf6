//! McapReplay: plays recorded channels of an MCAP file back as outputs.
//!
//! Every output reproduces one recorded channel: at each step the block outputs the latest
//! message whose logical time is not after the current tick (zero-order hold). Give `block` to
//! replay all channels `/block/*` of a recorded block under their recorded port names, so the
//! replay source can stand in for that block in the same graph (`gaitflow replay` does this);
//! add `topics` to map further channels to port names. Port types come from the channels'
//! schema names, which must be signal types this build registers. Messages are decoded when
//! the block is built; `step()` only copies values.
//!
//! Params: `file` (path, relative to the graph file), `block` (optional recorded block name),
//! `topics` (list of `(topic, port)`, default empty).

use crate::block::tick_ns;
use crate::golden::Recording;
use crate::port::{AnyValue, ErasedOut};
use crate::prelude::*;

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct McapReplayParams {
    /// The recording.
    pub file: String,
    /// Replay every channel `/block/*` under its port name.
    pub block: Option<String>,
    /// Further `(topic, port)` pairs.
    pub topics: Vec<(String, String)>,
}

struct Track {
    out: ErasedOut,
    msgs: Vec<(u64, Box<dyn AnyValue>)>,
    next: usize,
}

pub struct McapReplay {
    tracks: Vec<Track>,
}

impl BlockKind for McapReplay {
    const KIND: &'static str = "McapReplay";
    const SOURCE: &'static str = include_str!("replay.rs");
    type Params = McapReplayParams;

    fn build(p: McapReplayParams, b: &mut Build<'_>) -> Result<Self, String> {
        if p.file.is_empty() {
            return Err("param `file` is required (the MCAP recording to replay)".into());
        }
        let path = b.path(&p.file);
        let bytes = std::fs::read(&path).map_err(|e| format!("cannot read recording {}: {e}", path.display()))?;
        let rec = Recording::from_mcap(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut wanted: Vec<(String, String)> = Vec::new();
        if let Some(blk) = &p.block {
            let prefix = format!("/{blk}/");
            for t in rec.channels.keys() {
                if let Some(port) = t.strip_prefix(&prefix) {
                    wanted.push((t.clone(), port.to_string()));
                }
            }
            if wanted.is_empty() {
                return Err(format!("recording {} has no channels of block {blk:?} (topics /{blk}/...)", path.display()));
            }
        }
        wanted.extend(p.topics.iter().cloned());
        let base = b.base_rate_hz;
        let mut tracks = Vec::new();
        for (topic, port) in wanted {
            let Some((type_name, msgs)) = rec.channels.get(&topic) else {
                let names: Vec<&str> = rec.channels.keys().map(String::as_str).collect();
                return Err(format!("recording {} has no channel {topic:?}{}", path.display(), crate::diag::suggest(&topic, names)));
            };
            let Some(proto) = b.registry.signal(type_name) else {
                return Err(format!(
                    "channel {topic} carries {type_name}, a signal type this build does not register; known: {}",
                    b.registry.signal_names().collect::<Vec<_>>().join(", ")
                ));
            };
            let proto = proto.clone();
            let event = type_name.starts_with("Event<");
            let out = b.output_erased(&port, &proto, event, &format!("replay of {topic}"));
            let mut decoded = Vec::with_capacity(msgs.len());
            for m in msgs {
                let bytes = serde_json::to_vec(&m.data["value"]).map_err(|e| e.to_string())?;
                let v = proto
                    .decode(&bytes)
                    .map_err(|e| format!("channel {topic} at {} ns: cannot decode as {type_name}: {e}", m.log_time_ns))?;
                // Tick of the message: the first tick whose time is not before it.
                let tick = (u128::from(m.log_time_ns) * u128::from(base)).div_ceil(1_000_000_000) as u64;
                debug_assert!(tick_ns(tick, base) >= m.log_time_ns);
                decoded.push((tick, v));
            }
            tracks.push(Track { out, msgs: decoded, next: 0 });
        }
        Ok(McapReplay { tracks })
    }
}

impl Block for McapReplay {
    fn step(&mut self, cx: &mut Cx<'_>) -> Result<(), Fault> {
        let now = cx.tick();
        for t in &mut self.tracks {
            let mut latest = None;
            while t.next < t.msgs.len() && t.msgs[t.next].0 <= now {
                latest = Some(t.next);
                t.next += 1;
            }
            if let Some(i) = latest {
                let v = &*t.msgs[i].1;
                if !cx.set_erased(&t.out, v) {
                    return Err(Fault::new("replayed value has another type than its port"));
                }
            }
        }
        Ok(())
    }

    fn reset(&mut self) {
        for t in &mut self.tracks {
            t.next = 0;
        }
    }
}
