//! MCAP recording: one channel `/block/port` per recorded output, JSON messages
//! `{"value": ...}` with a JSON Schema per signal type, logical timestamps, and the resolved
//! graph as metadata. Readable by Foxglove and the official `mcap` tools.

use crate::build::ChannelInfo;
use crate::exec::RunError;
use crate::port::message_schema;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// Nanoseconds of logical time at base tick `tick`.
#[inline]
pub fn tick_ns(tick: u64, base_rate_hz: u32) -> u64 {
    ((u128::from(tick) * 1_000_000_000u128) / u128::from(base_rate_hz)) as u64
}

/// Writes recorded channels to an MCAP file.
pub struct McapRecorder<W: Write + Seek> {
    writer: mcap::Writer<W>,
    ids: Vec<u16>,
    seq: Vec<u32>,
    base_rate_hz: u32,
    buf: Vec<u8>,
}

impl<W: Write + Seek> McapRecorder<W> {
    /// Registers the schemas and channels (in channel order) and the graph metadata.
    pub fn new(w: W, channels: &[ChannelInfo], base_rate_hz: u32, graph_ron: &str) -> Result<Self, RunError> {
        let e = |e: mcap::McapError| RunError::Record(e.to_string());
        let mut writer =
            mcap::WriteOptions::new().compression(Some(mcap::Compression::Zstd)).profile("").library("gaitflow").create(w).map_err(e)?;
        let mut schemas: BTreeMap<&str, u16> = BTreeMap::new();
        let mut ids = Vec::with_capacity(channels.len());
        for c in channels {
            let sid = match schemas.get(c.type_name.as_str()) {
                Some(&id) => id,
                None => {
                    let s = serde_json::to_vec(&message_schema(&c.schema)).map_err(|e| RunError::Record(e.to_string()))?;
                    let id = writer.add_schema(&c.type_name, "jsonschema", &s).map_err(e)?;
                    schemas.insert(&c.type_name, id);
                    id
                }
            };
            let mut meta = BTreeMap::new();
            meta.insert("block".to_string(), c.block.clone());
            meta.insert("port".to_string(), c.port.clone());
            meta.insert("type".to_string(), c.type_name.clone());
            ids.push(writer.add_channel(sid, &c.topic, "json", &meta).map_err(e)?);
        }
        let mut md = BTreeMap::new();
        md.insert("graph.ron".to_string(), graph_ron.to_string());
        md.insert("base_rate_hz".to_string(), base_rate_hz.to_string());
        writer.write_metadata(&mcap::records::Metadata { name: "gaitflow".into(), metadata: md }).map_err(e)?;
        Ok(McapRecorder { writer, ids, seq: vec![0; channels.len()], base_rate_hz, buf: Vec::with_capacity(256) })
    }

    /// Writes one message already encoded as JSON.
    pub fn write_encoded(&mut self, channel: usize, tick: u64, data: &[u8]) -> Result<(), RunError> {
        let t = tick_ns(tick, self.base_rate_hz);
        self.seq[channel] = self.seq[channel].wrapping_add(1);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader { channel_id: self.ids[channel], sequence: self.seq[channel], log_time: t, publish_time: t },
                data,
            )
            .map_err(|e| RunError::Record(e.to_string()))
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

    /// Writes the summary and index and returns the writer.
    pub fn finish(mut self) -> Result<W, RunError> {
        self.writer.finish().map_err(|e| RunError::Record(e.to_string()))?;
        Ok(self.writer.into_inner())
    }
}
