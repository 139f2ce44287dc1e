//! The recorder's MCAP writer: each chunk's records are built in memory and compressed in
//! one zstd call when the chunk is full or flushed (on a thread of its own: [`compressor`]).
//!
//! Written here, not taken from the `mcap` crate's `Writer`, for one measured reason: the
//! crate streams every record into its zstd encoder field by field (5–7 small writes per
//! message, each a `ZSTD_compressStream2` call and a CRC update), which was 12 % of the
//! daemon thread at 8 000 CAN frames/s on top of the compression itself (perf, issue 18;
//! `roadlog bench can` prints both writers side by side on the same messages). The file is
//! the one the crate writes: magic, header, chunks (zstd, with CRC of the uncompressed
//! records) each followed by its message indexes, metadata records between chunks, data end
//! (with the data section CRC), and a summary (schemas, channels, statistics, chunk and
//! metadata indexes, summary offsets) with its CRC in the footer. Schemas and channels are
//! also written in the chunk where they are first used, so a file whose summary is lost
//! (a crash) is still readable chunk by chunk. The `mcap` crate, Python's `mcap` and
//! `@mcap/core` read it (tests).

mod compressor;

use compressor::{Compressor, Sealed};
use std::collections::BTreeMap;
use std::io::{self, Write};

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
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

/// A message's place and times (the `mcap` crate's `MessageHeader`, kept for its callers).
pub use mcap::records::MessageHeader;

/// Little-endian record fields appended to a buffer.
trait Put {
    fn u8(&mut self, v: u8);
    fn u16(&mut self, v: u16);
    fn u32(&mut self, v: u32);
    fn u64(&mut self, v: u64);
    fn str(&mut self, s: &str);
    fn bytes32(&mut self, b: &[u8]);
    fn map(&mut self, m: &BTreeMap<String, String>);
    /// A record: opcode, length, then what `body` appends.
    fn record(&mut self, op: u8, body: impl FnOnce(&mut Vec<u8>));
}

impl Put for Vec<u8> {
    fn u8(&mut self, v: u8) {
        self.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.extend_from_slice(&v.to_le_bytes());
    }
    fn str(&mut self, s: &str) {
        self.bytes32(s.as_bytes());
    }
    fn bytes32(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.extend_from_slice(b);
    }
    fn map(&mut self, m: &BTreeMap<String, String>) {
        let mut body = Vec::new();
        for (k, v) in m {
            body.str(k);
            body.str(v);
        }
        self.bytes32(&body);
    }
    fn record(&mut self, op: u8, body: impl FnOnce(&mut Vec<u8>)) {
        self.push(op);
        let at = self.len();
        self.u64(0);
        body(self);
        let len = (self.len() - at - 8) as u64;
        self[at..at + 8].copy_from_slice(&len.to_le_bytes());
    }
}

struct Schema {
    name: String,
    encoding: String,
    data: Vec<u8>,
}

struct Channel {
    schema_id: u16,
    topic: String,
    message_encoding: String,
    metadata: BTreeMap<String, String>,
}

/// Where a finished chunk is in the file, for its chunk index.
struct ChunkIndex {
    start_time: u64,
    end_time: u64,
    offset: u64,
    length: u64,
    message_index_offsets: Vec<(u16, u64)>,
    message_index_length: u64,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// The chunk being filled.
#[derive(Default)]
struct OpenChunk {
    records: Vec<u8>,
    bounds: Option<(u64, u64)>,
    /// By channel id: (log_time, offset in `records`) of each message. The vectors come back
    /// from the chunk written before (cleared, their capacity kept): growing fresh ones
    /// for every chunk was 0.6 % of the daemon's CPU at 8 000 CAN frames/s (perf, issue 18).
    index: Vec<Vec<(u64, u64)>>,
}

pub struct ChunkedWriter<W: Write> {
    out: W,
    /// Bytes written so far (the next record's offset) and their CRC (the data section's).
    pos: u64,
    crc: crc32fast::Hasher,
    chunk_size: usize,
    compressor: Compressor,
    chunk: OpenChunk,
    /// Buffers back from the last chunk written, for the next one sealed.
    spare_records: Vec<u8>,
    spare_compressed: Vec<u8>,
    spare_index: Vec<Vec<(u64, u64)>>,
    /// Whether each schema/channel (by id − 1) is already in the current chunk.
    schema_in_chunk: Vec<bool>,
    channel_in_chunk: Vec<bool>,
    schemas: Vec<Schema>,
    channels: Vec<Channel>,
    chunk_indexes: Vec<ChunkIndex>,
    metadata_indexes: Vec<(u64, u64, String)>,
    message_count: u64,
    /// Messages per channel id.
    channel_counts: Vec<u64>,
    bounds: Option<(u64, u64)>,
    /// The message indexes of the chunk being written.
    tail: Vec<u8>,
}

/// zstd level 1, not the `mcap` crate's 3: on 20 MB of a demo's chunks at 8 000 CAN
/// frames/s (`zstd -b1 -e3` on this 2-core machine) level 1 compresses at 914 MB/s to 6.74:1,
/// level 3 at 447 MB/s to 7.06:1 — half the CPU for files 4.7 % larger (LZ4: 1 298 MB/s but
/// 3.64:1, files twice as large).
pub const ZSTD_LEVEL: i32 = 1;

impl<W: Write> ChunkedWriter<W> {
    /// Start a file: magic and header. `chunk_size` is the uncompressed size at which a chunk
    /// is closed (it is also closed by every [`flush`](Self::flush)).
    pub fn new(mut out: W, chunk_size: usize, library: &str) -> io::Result<Self> {
        let mut head = MAGIC.to_vec();
        head.record(OP_HEADER, |b| {
            b.str("");
            b.str(library);
        });
        out.write_all(&head)?;
        let mut crc = crc32fast::Hasher::new();
        crc.update(&head);
        Ok(Self {
            out,
            pos: head.len() as u64,
            crc,
            chunk_size,
            compressor: Compressor::new(ZSTD_LEVEL)?,
            spare_records: vec![],
            spare_compressed: vec![],
            spare_index: vec![],
            chunk: OpenChunk {
                // Room for the chunk and the message that ends it, so it never doubles.
                records: Vec::with_capacity(chunk_size + 64 * 1024),
                ..Default::default()
            },
            schema_in_chunk: vec![],
            channel_in_chunk: vec![],
            schemas: vec![],
            channels: vec![],
            chunk_indexes: vec![],
            metadata_indexes: vec![],
            message_count: 0,
            channel_counts: vec![],
            bounds: None,
            tail: vec![],
        })
    }

    fn emit(&mut self, bytes: &[u8]) -> io::Result<()> {
        self.out.write_all(bytes)?;
        self.crc.update(bytes);
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// A schema; its id (from 1).
    pub fn add_schema(&mut self, name: &str, encoding: &str, data: &[u8]) -> io::Result<u16> {
        let id = u16::try_from(self.schemas.len() + 1)
            .map_err(|_| io::Error::other("more than 65 535 schemas in one file"))?;
        self.schemas.push(Schema {
            name: name.into(),
            encoding: encoding.into(),
            data: data.to_vec(),
        });
        self.schema_in_chunk.push(false);
        Ok(id)
    }

    /// A channel of schema `schema_id`; its id (from 0).
    pub fn add_channel(
        &mut self,
        schema_id: u16,
        topic: &str,
        message_encoding: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<u16> {
        let id = u16::try_from(self.channels.len())
            .map_err(|_| io::Error::other("more than 65 536 channels in one file"))?;
        self.channels.push(Channel {
            schema_id,
            topic: topic.into(),
            message_encoding: message_encoding.into(),
            metadata: metadata.clone(),
        });
        self.channel_in_chunk.push(false);
        self.channel_counts.push(0);
        self.chunk.index.push(Vec::new());
        Ok(id)
    }

    fn schema_record(b: &mut Vec<u8>, id: u16, s: &Schema) {
        b.record(OP_SCHEMA, |b| {
            b.u16(id);
            b.str(&s.name);
            b.str(&s.encoding);
            b.bytes32(&s.data);
        });
    }

    fn channel_record(b: &mut Vec<u8>, id: u16, c: &Channel) {
        b.record(OP_CHANNEL, |b| {
            b.u16(id);
            b.u16(c.schema_id);
            b.str(&c.topic);
            b.str(&c.message_encoding);
            b.map(&c.metadata);
        });
    }

    /// One message on a channel from [`add_channel`](Self::add_channel).
    pub fn write_to_known_channel(&mut self, h: &MessageHeader, data: &[u8]) -> io::Result<()> {
        self.write_with(h, |b| b.extend_from_slice(data))
    }

    /// One message whose bytes `data` appends to the chunk (no copy of them made first).
    pub fn write_with(
        &mut self,
        h: &MessageHeader,
        data: impl FnOnce(&mut Vec<u8>),
    ) -> io::Result<()> {
        let cid = h.channel_id as usize;
        let Some(channel) = self.channels.get(cid) else {
            return Err(io::Error::other(format!("unknown channel {cid}")));
        };
        if !self.channel_in_chunk[cid] {
            let sid = channel.schema_id;
            if let Some(s) = sid.checked_sub(1).map(usize::from)
                && !self.schema_in_chunk.get(s).copied().unwrap_or(true)
            {
                Self::schema_record(&mut self.chunk.records, sid, &self.schemas[s]);
                self.schema_in_chunk[s] = true;
            }
            Self::channel_record(&mut self.chunk.records, h.channel_id, channel);
            self.channel_in_chunk[cid] = true;
        }
        let c = &mut self.chunk;
        let offset = c.records.len() as u64;
        c.records.record(OP_MESSAGE, |b| {
            b.u16(h.channel_id);
            b.u32(h.sequence);
            b.u64(h.log_time);
            b.u64(h.publish_time);
            data(b);
        });
        c.index[cid].push((h.log_time, offset));
        c.bounds = Some(c.bounds.map_or((h.log_time, h.log_time), |(a, b)| {
            (a.min(h.log_time), b.max(h.log_time))
        }));
        self.message_count += 1;
        self.channel_counts[cid] += 1;
        self.bounds = Some(self.bounds.map_or((h.log_time, h.log_time), |(a, b)| {
            (a.min(h.log_time), b.max(h.log_time))
        }));
        if c.records.len() >= self.chunk_size {
            self.seal_chunk(false)?;
        }
        Ok(())
    }

    /// Hand the open chunk to the compression thread (nothing when it is empty), after
    /// writing the one before it; with `wait`, also write this one before returning.
    fn seal_chunk(&mut self, wait: bool) -> io::Result<()> {
        self.write_compressed()?;
        if !self.chunk.records.is_empty() {
            self.schema_in_chunk.fill(false);
            self.channel_in_chunk.fill(false);
            let mut next = std::mem::take(&mut self.spare_records);
            // Room for the chunk and the message that ends it, so it never doubles.
            next.reserve(self.chunk_size + 64 * 1024);
            let mut next_index = std::mem::take(&mut self.spare_index);
            next_index.resize_with(self.channels.len(), Vec::new);
            self.compressor.start(Sealed {
                records: std::mem::replace(&mut self.chunk.records, next),
                bounds: self.chunk.bounds.take().unwrap_or((0, 0)),
                index: std::mem::replace(&mut self.chunk.index, next_index),
                compressed: std::mem::take(&mut self.spare_compressed),
                uncompressed_crc: 0,
            })?;
        }
        if wait {
            self.write_compressed()?;
        }
        Ok(())
    }

    /// Write the chunk in flight, once compressed, and its message indexes.
    fn write_compressed(&mut self) -> io::Result<()> {
        let Some(done) = self.compressor.take() else {
            return Ok(());
        };
        let mut c = done?;
        let (start_time, end_time) = c.bounds;
        // The chunk record's head, then the compressed bytes straight from their buffer, then
        // the message indexes: no third copy of the chunk (the buffers go back for the next
        // chunk, so the writer's memory stays at about three times the chunk size).
        let mut head = Vec::with_capacity(64);
        head.u8(OP_CHUNK);
        let body_len = 8 + 8 + 8 + 4 + (4 + 4) + 8 + c.compressed.len();
        head.u64(body_len as u64);
        head.u64(start_time);
        head.u64(end_time);
        head.u64(c.records.len() as u64);
        head.u32(c.uncompressed_crc);
        head.str("zstd");
        head.u64(c.compressed.len() as u64);
        let offset = self.pos;
        let length = (head.len() + c.compressed.len()) as u64;
        let mut tail = std::mem::take(&mut self.tail);
        tail.clear();
        let mut message_index_offsets = vec![];
        for (cid, entries) in c.index.iter().enumerate().filter(|(_, e)| !e.is_empty()) {
            let cid = cid as u16;
            message_index_offsets.push((cid, offset + length + tail.len() as u64));
            tail.record(OP_MESSAGE_INDEX, |b| {
                b.u16(cid);
                b.u32((entries.len() * 16) as u32);
                for (t, o) in entries.iter() {
                    b.u64(*t);
                    b.u64(*o);
                }
            });
        }
        let written = self
            .emit(&head)
            .and_then(|_| self.emit(&c.compressed))
            .and_then(|_| self.emit(&tail));
        self.chunk_indexes.push(ChunkIndex {
            start_time,
            end_time,
            offset,
            length,
            message_index_offsets,
            message_index_length: tail.len() as u64,
            compressed_size: c.compressed.len() as u64,
            uncompressed_size: c.records.len() as u64,
        });
        self.tail = tail;
        c.records.clear();
        for entries in &mut c.index {
            entries.clear();
        }
        self.spare_records = c.records;
        self.spare_index = c.index;
        self.spare_compressed = c.compressed;
        written
    }

    /// A metadata record (between chunks: the open one is written first).
    pub fn write_metadata(
        &mut self,
        name: &str,
        metadata: &BTreeMap<String, String>,
    ) -> io::Result<()> {
        self.seal_chunk(true)?;
        let mut b = vec![];
        b.record(OP_METADATA, |b| {
            b.str(name);
            b.map(metadata);
        });
        self.metadata_indexes
            .push((self.pos, b.len() as u64, name.to_string()));
        self.emit(&b)
    }

    /// Write the open chunk and flush the stream (the recorder's stream fsyncs on flush).
    pub fn flush(&mut self) -> io::Result<()> {
        self.seal_chunk(true)?;
        self.out.flush()
    }

    /// Data end, summary and footer; the file is complete.
    pub fn finish(&mut self) -> io::Result<()> {
        self.seal_chunk(true)?;
        // The data section's CRC covers everything before the data end record.
        let data_crc = self.crc.clone().finalize();
        let mut end = vec![];
        end.record(OP_DATA_END, |b| b.u32(data_crc));
        self.emit(&end)?;
        let summary_start = self.pos;
        let mut s = vec![];
        let mut groups: Vec<(u8, u64, u64)> = vec![];
        let mut group = |s: &mut Vec<u8>, op: u8, fill: &mut dyn FnMut(&mut Vec<u8>)| {
            let at = s.len();
            fill(s);
            if s.len() > at {
                groups.push((op, summary_start + at as u64, (s.len() - at) as u64));
            }
        };
        group(&mut s, OP_SCHEMA, &mut |s| {
            for (i, x) in self.schemas.iter().enumerate() {
                Self::schema_record(s, i as u16 + 1, x);
            }
        });
        group(&mut s, OP_CHANNEL, &mut |s| {
            for (i, c) in self.channels.iter().enumerate() {
                Self::channel_record(s, i as u16, c);
            }
        });
        group(&mut s, OP_STATISTICS, &mut |s| {
            s.record(OP_STATISTICS, |b| {
                b.u64(self.message_count);
                b.u16(self.schemas.len() as u16);
                b.u32(self.channels.len() as u32);
                b.u32(0);
                b.u32(self.metadata_indexes.len() as u32);
                b.u32(self.chunk_indexes.len() as u32);
                let (t0, t1) = self.bounds.unwrap_or((0, 0));
                b.u64(t0);
                b.u64(t1);
                let counted = self
                    .channel_counts
                    .iter()
                    .enumerate()
                    .filter(|(_, n)| **n > 0);
                b.u32((counted.clone().count() * 10) as u32);
                for (cid, n) in counted {
                    b.u16(cid as u16);
                    b.u64(*n);
                }
            });
        });
        group(&mut s, OP_CHUNK_INDEX, &mut |s| {
            for c in &self.chunk_indexes {
                s.record(OP_CHUNK_INDEX, |b| {
                    b.u64(c.start_time);
                    b.u64(c.end_time);
                    b.u64(c.offset);
                    b.u64(c.length);
                    b.u32((c.message_index_offsets.len() * 10) as u32);
                    for (cid, o) in &c.message_index_offsets {
                        b.u16(*cid);
                        b.u64(*o);
                    }
                    b.u64(c.message_index_length);
                    b.str("zstd");
                    b.u64(c.compressed_size);
                    b.u64(c.uncompressed_size);
                });
            }
        });
        group(&mut s, OP_METADATA_INDEX, &mut |s| {
            for (offset, length, name) in &self.metadata_indexes {
                s.record(OP_METADATA_INDEX, |b| {
                    b.u64(*offset);
                    b.u64(*length);
                    b.str(name);
                });
            }
        });
        let summary_offset_start = summary_start + s.len() as u64;
        for (op, start, len) in groups {
            s.record(OP_SUMMARY_OFFSET, |b| {
                b.u8(op);
                b.u64(start);
                b.u64(len);
            });
        }
        // The footer's CRC covers the summary and the footer up to its own CRC field.
        s.u8(OP_FOOTER);
        s.u64(8 + 8 + 4);
        s.u64(summary_start);
        s.u64(summary_offset_start);
        let summary_crc = crc32fast::hash(&s);
        s.u32(summary_crc);
        s.extend_from_slice(MAGIC);
        self.emit(&s)?;
        self.out.flush()
    }

    pub fn into_inner(self) -> W {
        self.out
    }
}

#[cfg(test)]
mod tests;
