//! The summary section, used only once it is checked. A footer is 29 bytes that nothing else
//! in the file confirms: one flipped bit in its `summary_start` made every command stop
//! reading at a byte inside chunk 5 and call the file whole. So before the reader believes a
//! summary:
//! * the footer's offsets lie inside the file and `summary_start` follows a Data End record
//!   (the specification puts one there);
//! * its CRC (when the writer stored one) matches, the section is at most [`SUMMARY_LIMIT`]
//!   and every record in it frames exactly to the footer;
//! * every chunk index lies inside the data section, with no two overlapping;
//! * while reading, every chunk met is one the index lists, and at the end the index and the
//!   Statistics record agree with what was read.
//!
//! A summary that fails any of these is dropped: the file is read linearly, and the report
//! names why ([`ReadReport::summary_problem`](super::ReadReport)), so commands exit 3.

use super::McapFile;
use super::records::*;
use std::collections::HashMap;
use std::io::{Read, Seek};
use std::sync::Arc;

/// The largest summary section read: a 1 GiB recording of 1 MiB chunks with 40 channels has
/// about 0.5 MB of summary; 64 MiB leaves room for any honest writer.
pub const SUMMARY_LIMIT: u64 = 64 << 20;

const OP_STATISTICS: u8 = 0x0B;

/// The footer's fields and where its record starts.
struct Footer {
    summary_start: u64,
    summary_offset_start: u64,
    crc: u32,
    at: u64,
    /// Opcode, length, summary start and summary offset start: the bytes the CRC covers
    /// after the summary section.
    prefix: Vec<u8>,
}

/// What a checked summary gives the reader.
#[derive(Default)]
pub(super) struct Checked {
    schemas: HashMap<u16, Arc<super::Schema>>,
    channels: HashMap<u16, (super::Channel, u16)>,
    /// Chunk record start → record length (opcode and length prefix included).
    chunks: Vec<(u64, u64)>,
    message_count: Option<u64>,
}

impl<R: Read + Seek> McapFile<R> {
    /// The footer, when the file ends with one and the closing magic.
    fn footer(&mut self) -> Option<Footer> {
        if self.len < 8 + 17 + FOOTER_LEN + 8 {
            return None;
        }
        let at = self.len - 8 - FOOTER_LEN;
        let b = self.read_at(at, (FOOTER_LEN + 8) as usize).ok()?;
        if b.len() != (FOOTER_LEN + 8) as usize
            || b[0] != OP_FOOTER
            || le64(&b[1..9]) != 20
            || b[FOOTER_LEN as usize..] != *mcap::MAGIC
        {
            return None;
        }
        Some(Footer {
            summary_start: le64(&b[9..17]),
            summary_offset_start: le64(&b[17..25]),
            crc: le32(&b[25..29]),
            at,
            prefix: b[..25].to_vec(),
        })
    }

    /// Read the footer and, when it checks, the summary's schemas, channels and chunk index.
    pub(super) fn read_summary(&mut self) {
        let Some(f) = self.footer() else {
            return;
        };
        self.report.has_footer = true;
        if f.summary_start == 0 {
            return; // the writer wrote no summary; the data section ends at Data End
        }
        match self.checked_summary(&f) {
            Ok(c) => {
                self.data_limit = f.summary_start;
                self.summary_schemas = c.schemas;
                for (id, (ch, sid)) in c.channels {
                    self.summary_schema_ids.insert(id, sid);
                    self.summary_channels.insert(id, ch);
                }
                if !c.chunks.is_empty() {
                    self.chunk_starts = Some(c.chunks.iter().map(|c| c.0).collect());
                    self.chunk_lengths = c.chunks.iter().map(|c| c.1).collect();
                }
                self.summary_messages = c.message_count;
            }
            Err(why) => self.distrust_summary(why),
        }
    }

    /// Drop what the summary said and read the file linearly; the report says why.
    pub(super) fn distrust_summary(&mut self, why: String) {
        tracing::debug!("{}: summary not used: {why}", self.path.display());
        if self.report.summary_problem.is_none() {
            self.report.summary_problem = Some(why);
        }
        self.data_limit = self.len;
        self.chunk_starts = None;
        self.chunk_lengths.clear();
        self.summary_schemas.clear();
        self.summary_channels.clear();
        self.summary_schema_ids.clear();
        self.summary_messages = None;
    }

    /// The summary section between `summary_start` and the footer, checked.
    fn checked_summary(&mut self, f: &Footer) -> Result<Checked, String> {
        let start = f.summary_start;
        if start < 8 + 9 + 13 || start > f.at {
            return Err(format!(
                "the footer's summary start ({start}) lies outside the data (the footer is damaged)"
            ));
        }
        if f.summary_offset_start != 0
            && (f.summary_offset_start < start || f.summary_offset_start > f.at)
        {
            return Err(format!(
                "the footer's summary offset start ({}) lies outside the summary (the footer is damaged)",
                f.summary_offset_start
            ));
        }
        let end = self.read_at(start - 13, 13).map_err(|e| e.to_string())?;
        if end.len() != 13 || end[0] != OP_DATA_END || le64(&end[1..9]) != 4 {
            return Err(format!(
                "the footer's summary start ({start}) does not follow a Data End record (the footer is damaged)"
            ));
        }
        let n = f.at - start;
        if n > SUMMARY_LIMIT {
            return Err(format!(
                "the summary claims {n} bytes, more than the {SUMMARY_LIMIT} accepted"
            ));
        }
        let buf = self.read_at(start, n as usize).map_err(|e| e.to_string())?;
        if buf.len() as u64 != n {
            return Err("the summary could not be read whole".into());
        }
        if f.crc != 0 {
            let mut h = crc32fast::Hasher::new();
            h.update(&buf);
            h.update(&f.prefix);
            let got = h.finalize();
            if got != f.crc {
                return Err(format!(
                    "summary CRC mismatch (stored {:08x}, computed {got:08x})",
                    f.crc
                ));
            }
        }
        self.parse_summary(&buf, start)
    }

    /// Every record of the summary section, framed exactly, with its chunk index checked
    /// against the data section's extent.
    fn parse_summary(&self, buf: &[u8], start: u64) -> Result<Checked, String> {
        let mut c = Checked::default();
        let mut p = 0usize;
        while p < buf.len() {
            let Some((op, body, next)) = frame(buf, p) else {
                return Err(format!(
                    "a summary record at byte {} runs past the footer",
                    start + p as u64
                ));
            };
            match op {
                OP_SCHEMA => {
                    let s = parse_schema(body).ok_or("a summary schema record is malformed")?;
                    c.schemas.insert(s.id, Arc::new(s));
                }
                OP_CHANNEL => {
                    let (ch, sid) =
                        parse_channel(body).ok_or("a summary channel record is malformed")?;
                    c.channels.insert(ch.id, (ch, sid));
                }
                OP_CHUNK_INDEX => c.chunks.push(self.chunk_index(body, start)?),
                OP_STATISTICS if body.len() >= 8 => c.message_count = Some(le64(&body[..8])),
                _ => {}
            }
            p = next;
        }
        c.chunks.sort_unstable();
        for w in c.chunks.windows(2) {
            if w[0].0 + w[0].1 > w[1].0 {
                return Err(format!(
                    "the summary's chunk index has overlapping chunks at bytes {} and {}",
                    w[0].0, w[1].0
                ));
            }
        }
        Ok(c)
    }

    /// One chunk index entry: (start, length), both inside the data section.
    fn chunk_index(&self, body: &[u8], start: u64) -> Result<(u64, u64), String> {
        let mut cur = Cur(body);
        let bad = || "a summary chunk index record is malformed".to_string();
        let (_t0, _t1) = (cur.u64().ok_or_else(bad)?, cur.u64().ok_or_else(bad)?);
        let (off, len) = (cur.u64().ok_or_else(bad)?, cur.u64().ok_or_else(bad)?);
        cur.bytes32().ok_or_else(bad)?; // message index offsets
        cur.u64().ok_or_else(bad)?; // message index length
        cur.string().ok_or_else(bad)?; // compression
        let (_compressed, uncompressed) = (cur.u64().ok_or_else(bad)?, cur.u64().ok_or_else(bad)?);
        if off < 8 + 9 || len < 9 || off.checked_add(len).is_none_or(|e| e > start) {
            return Err(format!(
                "the summary's chunk index names bytes {off}+{len}, outside the data section"
            ));
        }
        if uncompressed > self.max_chunk {
            return Err(format!(
                "the summary's chunk index claims {uncompressed} bytes decompressed for the chunk at byte {off}"
            ));
        }
        Ok((off, len))
    }

    /// A chunk record met at `at`, `len` bytes with its prefix: the summary must list it.
    pub(super) fn check_indexed(&mut self, at: u64, len: u64) {
        let Some(starts) = &self.chunk_starts else {
            return;
        };
        match starts.binary_search(&at) {
            Ok(i) if self.chunk_lengths.get(i) == Some(&len) => self.indexed_met += 1,
            _ => self.distrust_summary(format!(
                "the summary's chunk index does not list the chunk at byte {at} as it is"
            )),
        }
    }

    /// At the end of an undamaged read: the summary's chunk count and message count must be
    /// what the data section held.
    pub(super) fn check_summary_at_end(&mut self) {
        if !self.report.damage.is_empty() || self.report.summary_problem.is_some() {
            return;
        }
        if let Some(starts) = &self.chunk_starts
            && starts.len() as u64 != self.indexed_met
        {
            let why = format!(
                "the summary indexes {} chunks, the data section holds {}",
                starts.len(),
                self.indexed_met
            );
            self.distrust_summary(why);
            return;
        }
        if let Some(n) = self.summary_messages
            && n != self.report.messages + self.report.orphan_messages
        {
            let why = format!(
                "the summary's statistics count {n} messages, the data section holds {}",
                self.report.messages + self.report.orphan_messages
            );
            self.distrust_summary(why);
        }
    }
}
