//! MCAP recording: one channel `/block/port` per recorded output, JSON messages
//! `{"value": ...}` with a JSON Schema per signal type, logical timestamps, and the resolved
//! graph as metadata. Readable by Foxglove and the official `mcap` tools (the tests read every
//! file back with the `mcap` crate).
//!
//! The writer is our own, following the MCAP specification (format version 0): messages go
//! into an in-memory chunk that is compressed in one zstd call when it reaches
//! [`CHUNK_BYTES`]; message indexes follow each chunk, and the summary section (schemas,
//! channels, statistics, chunk and metadata indexes, summary offsets) and the footer close the
//! file. The `mcap` crate's writer feeds every message through a streaming compressor, which
//! costs about ten times more per small message than the control loop we record; one-shot
//! chunk compression brings that down to a few tens of nanoseconds. Compression runs on a
//! worker thread ([`Compressor`]) while the caller keeps encoding messages into the next
//! chunk (it was ~40 % of a recorded closed-loop run's wall time on the calling thread);
//! chunks are written in order, so the output is still deterministic: the same calls give the
//! same bytes.

use crate::build::ChannelInfo;
use crate::exec::RunError;
use crate::port::message_schema;
use std::collections::BTreeMap;
use std::io::Write;

/// Uncompressed chunk size at which a chunk is compressed and written.
pub const CHUNK_BYTES: usize = 1 << 20;
/// zstd level of the chunks.
pub const ZSTD_LEVEL: i32 = 3;

const MAGIC: &[u8] = b"\x89MCAP0\r\n";
const OP_HEADER: u8 = 0x01;
const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_MESSAGE_INDEX: u8 = 0x07;
const OP_CHUNK_INDEX: u8 = 0x08;
const OP_STATISTICS: u8 = 0x0B;
const OP_METADATA: u8 = 0x0C;
const OP_METADATA_INDEX: u8 = 0x0D;
const OP_SUMMARY_OFFSET: u8 = 0x0E;
const OP_DATA_END: u8 = 0x0F;

pub use crate::block::tick_ns;

// ---- little-endian record encoding -----------------------------------------------------------

fn put_u16(b: &mut Vec<u8>, v: u16) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_u64(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_le_bytes());
}
fn put_str(b: &mut Vec<u8>, s: &str) {
    put_u32(b, s.len() as u32);
    b.extend_from_slice(s.as_bytes());
}
fn put_bytes32(b: &mut Vec<u8>, d: &[u8]) {
    put_u32(b, d.len() as u32);
    b.extend_from_slice(d);
}
fn put_str_map(b: &mut Vec<u8>, m: &BTreeMap<String, String>) {
    let mut inner = Vec::new();
    for (k, v) in m {
        put_str(&mut inner, k);
        put_str(&mut inner, v);
    }
    put_bytes32(b, &inner);
}
/// Appends a record `opcode, u64 length, content`.
fn put_record(b: &mut Vec<u8>, op: u8, content: &[u8]) {
    b.push(op);
    put_u64(b, content.len() as u64);
    b.extend_from_slice(content);
}

/// Writes `bytes` to `w`, keeping the running offset and the data-section CRC.
struct Out<W: Write> {
    w: W,
    offset: u64,
    crc: crc32fast::Hasher,
}

impl<W: Write> Out<W> {
    fn write(&mut self, bytes: &[u8]) -> Result<(), RunError> {
        self.w.write_all(bytes).map_err(|e| RunError::Record(e.to_string()))?;
        self.crc.update(bytes);
        self.offset += bytes.len() as u64;
        Ok(())
    }
}

struct ChunkIndex {
    start: u64,
    end: u64,
    offset: u64,
    length: u64,
    index_offsets: BTreeMap<u16, u64>,
    index_length: u64,
    compressed: u64,
    uncompressed: u64,
}

/// A chunk handed to the compression worker, and what is needed to write it when it returns.
struct PendingChunk {
    start: u64,
    end: u64,
    uncompressed: u64,
    crc: u32,
    /// `(channel id, message index record)` in channel order.
    indexes: Vec<(u16, Vec<u8>)>,
}

/// A zstd worker thread: chunks go in, `(chunk buffer back, compressed bytes)` come out, in
/// order. At most [`MAX_IN_FLIGHT`] chunks are outstanding (bounded memory).
struct Compressor {
    tx: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    rx: std::sync::mpsc::Receiver<Compressed>,
    handle: Option<std::thread::JoinHandle<()>>,
}

/// Chunks compressed ahead of being written.
const MAX_IN_FLIGHT: usize = 2;

/// What the worker returns: the chunk buffer (for reuse) and its compressed bytes.
type Compressed = Result<(Vec<u8>, Vec<u8>), String>;

impl Compressor {
    fn new() -> Result<Self, RunError> {
        let mut z = zstd::bulk::Compressor::new(ZSTD_LEVEL).map_err(|e| RunError::Record(e.to_string()))?;
        let (tx, jobs) = std::sync::mpsc::sync_channel::<Vec<u8>>(MAX_IN_FLIGHT);
        let (done, rx) = std::sync::mpsc::sync_channel(MAX_IN_FLIGHT + 1);
        let handle = std::thread::Builder::new()
            .name("mcap-zstd".into())
            .spawn(move || {
                for chunk in jobs {
                    let r = z.compress(&chunk).map(|c| (chunk, c)).map_err(|e| format!("zstd: {e}"));
                    if done.send(r).is_err() {
                        break;
                    }
                }
            })
            .map_err(|e| RunError::Record(format!("cannot start the compression thread: {e}")))?;
        Ok(Compressor { tx: Some(tx), rx, handle: Some(handle) })
    }
}

impl Drop for Compressor {
    fn drop(&mut self) {
        self.tx.take();
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
    }
}

/// Sees every message the recorder writes, as it writes it (see [`McapRecorder::set_tap`]): a
/// live view forwards them. It runs on the recorder's thread (the lockstep runner's own
/// thread, or the real-time runner's recorder thread) and must not block.
pub trait RecordTap: Send {
    /// One message: recorder channel index, logical time in ns, the message's JSON bytes.
    fn message(&mut self, channel: usize, log_time_ns: u64, data: &[u8]);
}

/// Writes recorded channels to an MCAP file.
pub struct McapRecorder<W: Write> {
    out: Out<W>,
    base_rate_hz: u32,
    ids: Vec<u16>,
    seq: Vec<u32>,
    schema_records: Vec<Vec<u8>>,
    channel_records: Vec<Vec<u8>>,
    metadata_index: Vec<(u64, u64, String)>,
    // the open chunk
    chunk: Vec<u8>,
    chunk_start: u64,
    chunk_end: u64,
    /// Per channel: `(log_time, offset in chunk)` of this chunk's messages.
    chunk_index: Vec<Vec<(u64, u64)>>,
    chunks: Vec<ChunkIndex>,
    counts: Vec<u64>,
    first_time: Option<u64>,
    last_time: u64,
    buf: Vec<u8>,
    compressor: Compressor,
    /// Chunks at the worker, oldest first.
    pending: std::collections::VecDeque<PendingChunk>,
    /// Returned chunk buffers for reuse.
    spare: Vec<Vec<u8>>,
    tap: Option<Box<dyn RecordTap>>,
}

impl<W: Write> McapRecorder<W> {
    /// Writes the header, the schemas and channels (in channel order) and the graph metadata.
    pub fn new(w: W, channels: &[ChannelInfo], base_rate_hz: u32, graph_ron: &str) -> Result<Self, RunError> {
        let compressor = Compressor::new()?;
        let mut r = McapRecorder {
            out: Out { w, offset: 0, crc: crc32fast::Hasher::new() },
            base_rate_hz,
            ids: Vec::with_capacity(channels.len()),
            seq: vec![0; channels.len()],
            schema_records: Vec::new(),
            channel_records: Vec::new(),
            metadata_index: Vec::new(),
            chunk: Vec::with_capacity(CHUNK_BYTES + 4096),
            chunk_start: u64::MAX,
            chunk_end: 0,
            chunk_index: vec![Vec::new(); channels.len()],
            chunks: Vec::new(),
            counts: vec![0; channels.len()],
            first_time: None,
            last_time: 0,
            buf: Vec::with_capacity(256),
            compressor,
            pending: std::collections::VecDeque::new(),
            spare: Vec::new(),
            tap: None,
        };
        let mut head = MAGIC.to_vec();
        let mut c = Vec::new();
        put_str(&mut c, "");
        put_str(&mut c, "gaitflow");
        put_record(&mut head, OP_HEADER, &c);

        let mut schema_ids: BTreeMap<&str, u16> = BTreeMap::new();
        for (i, ch) in channels.iter().enumerate() {
            let sid = match schema_ids.get(ch.type_name.as_str()) {
                Some(&id) => id,
                None => {
                    let id = schema_ids.len() as u16 + 1;
                    let data = serde_json::to_vec(&message_schema(&ch.schema, ch.bare)).map_err(|e| RunError::Record(e.to_string()))?;
                    let mut c = Vec::new();
                    put_u16(&mut c, id);
                    put_str(&mut c, &ch.type_name);
                    put_str(&mut c, "jsonschema");
                    put_bytes32(&mut c, &data);
                    let mut rec = Vec::new();
                    put_record(&mut rec, OP_SCHEMA, &c);
                    head.extend_from_slice(&rec);
                    r.schema_records.push(rec);
                    schema_ids.insert(&ch.type_name, id);
                    id
                }
            };
            let id = u16::try_from(i + 1)
                .map_err(|_| RunError::Record(format!("too many recorded channels ({}); MCAP allows 65535", channels.len())))?;
            let mut meta = BTreeMap::new();
            meta.insert("block".to_string(), ch.block.clone());
            meta.insert("port".to_string(), ch.port.clone());
            meta.insert("type".to_string(), ch.type_name.clone());
            if ch.bare {
                meta.insert("message".to_string(), "bare".to_string());
            }
            let mut c = Vec::new();
            put_u16(&mut c, id);
            put_u16(&mut c, sid);
            put_str(&mut c, &ch.topic);
            put_str(&mut c, "json");
            put_str_map(&mut c, &meta);
            let mut rec = Vec::new();
            put_record(&mut rec, OP_CHANNEL, &c);
            head.extend_from_slice(&rec);
            r.channel_records.push(rec);
            r.ids.push(id);
        }
        r.out.write(&head)?;

        let mut md = BTreeMap::new();
        md.insert("graph.ron".to_string(), graph_ron.to_string());
        md.insert("base_rate_hz".to_string(), base_rate_hz.to_string());
        let mut c = Vec::new();
        put_str(&mut c, "gaitflow");
        put_str_map(&mut c, &md);
        let mut rec = Vec::new();
        put_record(&mut rec, OP_METADATA, &c);
        let at = r.out.offset;
        r.out.write(&rec)?;
        r.metadata_index.push((at, rec.len() as u64, "gaitflow".into()));
        Ok(r)
    }

    /// Writes a metadata record `name` (string map) into the data section; readers find it
    /// through the summary's metadata index like the graph's.
    pub fn add_metadata(&mut self, name: &str, map: &BTreeMap<String, String>) -> Result<(), RunError> {
        let mut c = Vec::new();
        put_str(&mut c, name);
        put_str_map(&mut c, map);
        let mut rec = Vec::new();
        put_record(&mut rec, OP_METADATA, &c);
        let at = self.out.offset;
        self.out.write(&rec)?;
        self.metadata_index.push((at, rec.len() as u64, name.to_string()));
        Ok(())
    }

    /// Shows every message written from now on to `tap` as well. What is written to the file
    /// does not change.
    pub fn set_tap(&mut self, tap: Box<dyn RecordTap>) {
        self.tap = Some(tap);
    }

    /// Writes one message already encoded as JSON.
    pub fn write_encoded(&mut self, channel: usize, tick: u64, data: &[u8]) -> Result<(), RunError> {
        let t = tick_ns(tick, self.base_rate_hz);
        if let Some(tap) = self.tap.as_mut() {
            tap.message(channel, t, data);
        }
        self.seq[channel] = self.seq[channel].wrapping_add(1);
        self.counts[channel] += 1;
        self.first_time.get_or_insert(t);
        self.last_time = self.last_time.max(t);
        self.chunk_start = self.chunk_start.min(t);
        self.chunk_end = self.chunk_end.max(t);
        self.chunk_index[channel].push((t, self.chunk.len() as u64));
        let c = &mut self.chunk;
        c.push(OP_MESSAGE);
        put_u64(c, (2 + 4 + 8 + 8 + data.len()) as u64);
        put_u16(c, self.ids[channel]);
        put_u32(c, self.seq[channel]);
        put_u64(c, t);
        put_u64(c, t);
        c.extend_from_slice(data);
        if self.chunk.len() >= CHUNK_BYTES {
            self.flush_chunk()?;
        }
        Ok(())
    }

    /// Encodes with `f` into the reusable buffer and writes.
    pub fn write_with(
        &mut self,
        channel: usize,
        tick: u64,
        f: impl FnOnce(&mut Vec<u8>) -> Result<(), serde_json::Error>,
    ) -> Result<(), RunError> {
        let mut buf = std::mem::take(&mut self.buf);
        buf.clear();
        f(&mut buf).map_err(|e| RunError::Record(e.to_string()))?;
        let r = self.write_encoded(channel, tick, &buf);
        self.buf = buf;
        r
    }

    /// Hands the open chunk to the compression worker (writing the oldest finished chunk first
    /// if [`MAX_IN_FLIGHT`] are outstanding) and starts a new one.
    fn flush_chunk(&mut self) -> Result<(), RunError> {
        if self.chunk.is_empty() {
            return Ok(());
        }
        if self.pending.len() >= MAX_IN_FLIGHT {
            self.write_oldest()?;
        }
        let mut indexes = Vec::new();
        for (ch, entries) in self.chunk_index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let mut c = Vec::with_capacity(6 + entries.len() * 16);
            put_u16(&mut c, self.ids[ch]);
            put_u32(&mut c, (entries.len() * 16) as u32);
            for &(t, off) in entries.iter() {
                put_u64(&mut c, t);
                put_u64(&mut c, off);
            }
            let mut rec = Vec::with_capacity(c.len() + 9);
            put_record(&mut rec, OP_MESSAGE_INDEX, &c);
            indexes.push((self.ids[ch], rec));
            entries.clear();
        }
        self.pending.push_back(PendingChunk {
            start: self.chunk_start,
            end: self.chunk_end,
            uncompressed: self.chunk.len() as u64,
            crc: crc32fast::hash(&self.chunk),
            indexes,
        });
        let next = self.spare.pop().unwrap_or_else(|| Vec::with_capacity(CHUNK_BYTES + 4096));
        let chunk = std::mem::replace(&mut self.chunk, next);
        let tx = self.compressor.tx.as_ref().ok_or_else(|| RunError::Record("compression thread stopped".into()))?;
        tx.send(chunk).map_err(|_| RunError::Record("compression thread stopped".into()))?;
        self.chunk_start = u64::MAX;
        self.chunk_end = 0;
        Ok(())
    }

    /// Waits for the oldest chunk at the worker and writes it with its message indexes.
    fn write_oldest(&mut self) -> Result<(), RunError> {
        let Some(p) = self.pending.pop_front() else { return Ok(()) };
        let (mut chunk, compressed) =
            self.compressor.rx.recv().map_err(|_| RunError::Record("compression thread stopped".into()))?.map_err(RunError::Record)?;
        let mut c = Vec::with_capacity(compressed.len() + 64);
        put_u64(&mut c, p.start);
        put_u64(&mut c, p.end);
        put_u64(&mut c, p.uncompressed);
        put_u32(&mut c, p.crc);
        put_str(&mut c, "zstd");
        put_u64(&mut c, compressed.len() as u64);
        c.extend_from_slice(&compressed);
        let mut rec = Vec::with_capacity(c.len() + 9);
        put_record(&mut rec, OP_CHUNK, &c);
        let chunk_offset = self.out.offset;
        self.out.write(&rec)?;
        let mut index_offsets = BTreeMap::new();
        let index_start = self.out.offset;
        for (id, r) in &p.indexes {
            index_offsets.insert(*id, self.out.offset);
            self.out.write(r)?;
        }
        self.chunks.push(ChunkIndex {
            start: p.start,
            end: p.end,
            offset: chunk_offset,
            length: rec.len() as u64,
            index_offsets,
            index_length: self.out.offset - index_start,
            compressed: compressed.len() as u64,
            uncompressed: p.uncompressed,
        });
        chunk.clear();
        self.spare.push(chunk);
        Ok(())
    }

    /// Writes the last chunk, the summary section and the footer; returns the writer.
    pub fn finish(mut self) -> Result<W, RunError> {
        self.flush_chunk()?;
        while !self.pending.is_empty() {
            self.write_oldest()?;
        }
        // Data End with the CRC of everything before it.
        let data_crc = std::mem::replace(&mut self.out.crc, crc32fast::Hasher::new()).finalize();
        let mut c = Vec::new();
        put_u32(&mut c, data_crc);
        let mut rec = Vec::new();
        put_record(&mut rec, OP_DATA_END, &c);
        self.out.write(&rec)?;

        // Summary section, one group per record kind, and its offsets.
        let summary_start = self.out.offset;
        self.out.crc = crc32fast::Hasher::new();
        let mut groups: Vec<(u8, u64, u64)> = Vec::new();
        let mut group = |out: &mut Out<W>, op: u8, recs: &[Vec<u8>]| -> Result<(), RunError> {
            if recs.is_empty() {
                return Ok(());
            }
            let start = out.offset;
            for r in recs {
                out.write(r)?;
            }
            groups.push((op, start, out.offset - start));
            Ok(())
        };
        let schemas = std::mem::take(&mut self.schema_records);
        let channels = std::mem::take(&mut self.channel_records);
        group(&mut self.out, OP_SCHEMA, &schemas)?;
        group(&mut self.out, OP_CHANNEL, &channels)?;

        let mut st = Vec::new();
        put_u64(&mut st, self.counts.iter().sum());
        put_u16(&mut st, schemas.len() as u16);
        put_u32(&mut st, channels.len() as u32);
        put_u32(&mut st, 0);
        put_u32(&mut st, self.metadata_index.len() as u32);
        put_u32(&mut st, self.chunks.len() as u32);
        put_u64(&mut st, self.first_time.unwrap_or(0));
        put_u64(&mut st, self.last_time);
        let mut counts = Vec::new();
        for (i, &n) in self.counts.iter().enumerate() {
            if n > 0 {
                put_u16(&mut counts, self.ids[i]);
                put_u64(&mut counts, n);
            }
        }
        put_bytes32(&mut st, &counts);
        let mut rec = Vec::new();
        put_record(&mut rec, OP_STATISTICS, &st);
        group(&mut self.out, OP_STATISTICS, &[rec])?;

        let chunk_recs: Vec<Vec<u8>> = self
            .chunks
            .iter()
            .map(|ci| {
                let mut c = Vec::new();
                put_u64(&mut c, ci.start);
                put_u64(&mut c, ci.end);
                put_u64(&mut c, ci.offset);
                put_u64(&mut c, ci.length);
                let mut m = Vec::new();
                for (&ch, &off) in &ci.index_offsets {
                    put_u16(&mut m, ch);
                    put_u64(&mut m, off);
                }
                put_bytes32(&mut c, &m);
                put_u64(&mut c, ci.index_length);
                put_str(&mut c, "zstd");
                put_u64(&mut c, ci.compressed);
                put_u64(&mut c, ci.uncompressed);
                let mut rec = Vec::new();
                put_record(&mut rec, OP_CHUNK_INDEX, &c);
                rec
            })
            .collect();
        group(&mut self.out, OP_CHUNK_INDEX, &chunk_recs)?;
        let md_recs: Vec<Vec<u8>> = self
            .metadata_index
            .iter()
            .map(|(off, len, name)| {
                let mut c = Vec::new();
                put_u64(&mut c, *off);
                put_u64(&mut c, *len);
                put_str(&mut c, name);
                let mut rec = Vec::new();
                put_record(&mut rec, OP_METADATA_INDEX, &c);
                rec
            })
            .collect();
        group(&mut self.out, OP_METADATA_INDEX, &md_recs)?;

        let summary_offset_start = self.out.offset;
        let mut so = Vec::new();
        for (op, start, len) in &groups {
            let mut c = Vec::new();
            c.push(*op);
            put_u64(&mut c, *start);
            put_u64(&mut c, *len);
            put_record(&mut so, OP_SUMMARY_OFFSET, &c);
        }
        self.out.write(&so)?;

        // Footer: the summary CRC covers the summary and offsets sections and the footer up to
        // its CRC field.
        let mut f = vec![OP_FOOTER];
        put_u64(&mut f, 8 + 8 + 4);
        put_u64(&mut f, summary_start);
        put_u64(&mut f, summary_offset_start);
        self.out.crc.update(&f);
        let crc = std::mem::replace(&mut self.out.crc, crc32fast::Hasher::new()).finalize();
        put_u32(&mut f, crc);
        f.extend_from_slice(MAGIC);
        self.out.w.write_all(&f).map_err(|e| RunError::Record(e.to_string()))?;
        self.out.w.flush().map_err(|e| RunError::Record(e.to_string()))?;
        Ok(self.out.w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channels() -> Vec<ChannelInfo> {
        ["a", "b"]
            .iter()
            .map(|p| ChannelInfo {
                topic: format!("/blk/{p}"),
                block: "blk".into(),
                port: p.to_string(),
                type_name: "f64".into(),
                schema: serde_json::json!({"type": "number"}),
                bare: false,
                event: false,
            })
            .collect()
    }

    #[test]
    fn the_mcap_crate_reads_what_we_write_across_several_chunks() {
        let mut r = McapRecorder::new(Vec::new(), &channels(), 1000, "(graph)").unwrap();
        let n = 60_000u64; // > 1 MiB of messages: several chunks
        for t in 0..n {
            r.write_encoded(0, t, format!("{{\"value\":{t}}}").as_bytes()).unwrap();
            if t % 3 == 0 {
                r.write_encoded(1, t, b"{\"value\":-1.5}").unwrap();
            }
        }
        let bytes = r.finish().unwrap();
        // Linear read.
        let mut count = [0u64; 2];
        let mut last_t = 0;
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let i = if m.channel.topic == "/blk/a" { 0 } else { 1 };
            if i == 0 {
                assert_eq!(m.data.as_ref(), format!("{{\"value\":{}}}", count[0]).as_bytes());
                assert_eq!(m.log_time, count[0] * 1_000_000);
                assert!(m.log_time >= last_t);
                last_t = m.log_time;
            }
            assert_eq!(m.sequence as u64, count[i] + 1);
            assert_eq!(m.channel.schema.as_ref().unwrap().name, "f64");
            count[i] += 1;
        }
        assert_eq!(count, [n, n / 3]);
        // Indexed read through the summary.
        let s = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert!(s.chunk_indexes.len() >= 2, "{} chunks", s.chunk_indexes.len());
        let st = s.stats.clone().unwrap();
        assert_eq!(st.message_count, n + n / 3);
        assert_eq!(st.message_end_time, (n - 1) * 1_000_000);
        let mut total = 0;
        for ci in &s.chunk_indexes {
            let idx = s.read_message_indexes(&bytes, ci).unwrap();
            for (ch, entries) in idx {
                // (seeking decompresses the chunk each time: check a sample)
                for e in entries.iter().step_by(997) {
                    let m = s.seek_message(&bytes, ci, e).unwrap();
                    assert_eq!(m.channel.id, ch.id);
                    assert_eq!(m.log_time, e.log_time);
                }
                total += entries.len();
            }
        }
        assert_eq!(total as u64, n + n / 3);
        let md = mcap::read::metadata(&bytes, &s.metadata_indexes[0]).unwrap();
        assert_eq!(md.metadata["graph.ron"], "(graph)");
    }

    #[test]
    fn identical_calls_give_identical_bytes() {
        let mk = || {
            let mut r = McapRecorder::new(Vec::new(), &channels(), 500, "g").unwrap();
            for t in 0..1000 {
                r.write_encoded((t % 2) as usize, t, b"{\"value\":1}").unwrap();
            }
            r.finish().unwrap()
        };
        assert_eq!(mk(), mk());
    }
}
