//! Reading MCAP files that may be damaged: every command that reads recordings (replay,
//! inspect, analyze, report, export, cycle, recover, start-up recovery) goes through here.
//!
//! A vehicle's SD card flips bits, a power cut leaves a chunk half written, a copy is cut
//! short. This reader keeps everything that is intact and says what it skipped:
//! * Every length is checked against the bytes that exist before anything is allocated: a
//!   record can never claim more than the rest of the file, a chunk never more than
//!   [`chunk_limit`] of decompressed data (derived from the file's size), and decompression
//!   stops at the size the chunk declares. Memory is bounded by the largest intact chunk.
//! * A chunk whose data do not decompress, or whose CRC does not match, is skipped whole
//!   ("damaged from byte N (chunk K): …") and reading goes on with the next record.
//! * A record header that makes no sense (unknown opcode, a length past the end) is a damaged
//!   region: the reader jumps to the next chunk the summary's chunk index names, or, when the
//!   summary is gone, scans forward for the next byte sequence that parses as a chunk header.
//! * Channels and schemas defined in a lost chunk are taken from the summary when it is
//!   intact, so later chunks' messages are kept; otherwise such messages are counted.
//!
//! Why by hand: the `mcap` crate's readers (0.26) stop at the first error and trust length
//! fields (a chunk length of 2^62 aborted the process with a failed allocation of 3.6 EB;
//! `parse_record` reserves a string's claimed length, up to 4 GiB, before checking it), and no
//! crate resynchronises after damage. The framing (opcode, u64 length) and the five record
//! bodies read here are small and fully bounds-checked; decompression is the `zstd` and `lz4`
//! crates the `mcap` crate itself uses.

use roadlog_core::can_schema::CanLayout;
use roadlog_core::codec;
pub use source::{Opener, Source};
use std::collections::{BTreeMap, HashMap};
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod chunk;
mod conflict;
mod records;
mod report;
mod resync;
mod summary;
use conflict::Conflicted;
pub mod source;

use records::*;
pub use report::{Conflict, Damage, ReadReport};

/// The largest decompressed chunk accepted in a file of `file_len` bytes: 64 times the file
/// (zstd on recorded vehicle data compresses 4–10×), at least 16 MiB, at most 1 GiB.
pub fn chunk_limit(file_len: u64) -> u64 {
    file_len.saturating_mul(64).clamp(16 << 20, 1 << 30)
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    pub id: u16,
    pub name: String,
    pub encoding: String,
    pub data: Vec<u8>,
}

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Channel {
    pub id: u16,
    pub topic: String,
    pub message_encoding: String,
    pub metadata: BTreeMap<String, String>,
    pub schema: Option<Arc<Schema>>,
    /// The protobuf layout of a decoded-CAN channel (from its schema), for
    /// `codec::decode_in`.
    pub layout: Option<Arc<CanLayout>>,
}

impl Channel {
    /// The channel with its schema, and the CAN layout that schema gives.
    fn with_schema(mut self, schema: Option<Arc<Schema>>) -> Self {
        self.layout = schema.as_ref().and_then(|s| {
            codec::channel_layout(&self.topic, &self.message_encoding, &s.name, &s.data)
        });
        self.schema = schema;
        self
    }
}

#[derive(Debug, Clone)]
pub struct Message {
    pub channel: Arc<Channel>,
    pub sequence: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// What the reader yields, in file order.
#[derive(Debug, Clone)]
pub enum Item {
    Schema(Arc<Schema>),
    Channel(Arc<Channel>),
    Message(Message),
    Metadata {
        name: String,
        metadata: BTreeMap<String, String>,
    },
}

/// A bounded, damage-tolerant reader over one MCAP file (or any seekable bytes).
pub struct McapFile<R = Source> {
    path: PathBuf,
    file: BufReader<R>,
    /// Where `file` is positioned.
    file_pos: u64,
    len: u64,
    /// The next top-level record.
    pos: u64,
    /// End of the data section as far as it is known (the summary's start, else the file).
    data_limit: u64,
    schemas: HashMap<u16, Arc<Schema>>,
    channels: HashMap<u16, Arc<Channel>>,
    summary_schemas: HashMap<u16, Arc<Schema>>,
    summary_channels: HashMap<u16, Channel>,
    summary_schema_ids: HashMap<u16, u16>,
    /// Chunk start offsets from the summary's chunk index (sorted), when it is intact.
    chunk_starts: Option<Vec<u64>>,
    /// The record length of each chunk in `chunk_starts` (same order).
    chunk_lengths: Vec<u64>,
    /// Chunks met that the summary's index lists as they are.
    indexed_met: u64,
    /// The summary's Statistics message count, checked against the messages read.
    summary_messages: Option<u64>,
    /// The schema id each defined channel named (its schema may not have been found).
    channel_sids: HashMap<u16, u16>,
    /// Channel ids whose definition conflicted → their entry in `report.conflicts`.
    conflicted_channels: HashMap<u16, usize>,
    /// The end-of-read checks ran.
    finished: bool,
    /// Where the record being read starts in the file (its chunk's start, inside a chunk).
    record_at: u64,
    chunk: Vec<u8>,
    chunk_pos: usize,
    /// Where the current chunk's record starts in the file.
    chunk_at: u64,
    chunks_seen: u64,
    max_chunk: u64,
    done: bool,
    pub report: ReadReport,
}

fn not_mcap(path: &Path, why: &str) -> anyhow::Error {
    anyhow::anyhow!(
        "{}: not an MCAP file ({why}); give a recording made by roadlog or another MCAP writer",
        path.display()
    )
}

impl McapFile {
    /// Open the local file `path`; an error when it is not an MCAP file at all (no magic,
    /// no header), or when it names an object (`s3://`: see [`McapFile::open_with`]).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        Self::open_with(path, &Opener::local())
    }

    /// Open `path` as `opener` opens it: a local file, or an object through its remote
    /// opener.
    pub fn open_with(path: &Path, opener: &Opener) -> anyhow::Result<Self> {
        use anyhow::Context;
        if source::is_remote(path) {
            let (bytes, len) = opener.open_remote(path)?;
            return Self::from_reader(Source::Remote(bytes), len, path);
        }
        let f = crate::regular::open_regular(path).map_err(|e| match e.kind() {
            std::io::ErrorKind::InvalidInput => {
                anyhow::anyhow!("{e}; give a recording (.mcap) file")
            }
            _ => anyhow::anyhow!("{}: cannot open: {e}", path.display()),
        })?;
        let meta = f
            .metadata()
            .with_context(|| format!("{}: cannot read its size", path.display()))?;
        Self::from_reader(Source::File(f), meta.len(), path)
    }
}

impl McapFile {
    /// The SHA-256 of the whole input when its source hashes as it is read (an object read
    /// by ranges), reading what the messages did not need (the summary, a skipped region);
    /// `None` for a local file.
    pub fn sha256_of_all(&mut self) -> Option<std::io::Result<String>> {
        self.file.get_mut().sha256_of_all()
    }
}

impl<R: Read + Seek> McapFile<R> {
    /// Read `len` bytes of `inner` as an MCAP file called `path` in messages.
    pub fn from_reader(inner: R, len: u64, path: &Path) -> anyhow::Result<Self> {
        use anyhow::Context;
        let f = inner;
        let mut r = Self {
            path: path.to_path_buf(),
            file: BufReader::with_capacity(1 << 16, f),
            file_pos: 0,
            len,
            pos: 8,
            data_limit: len,
            schemas: HashMap::new(),
            channels: HashMap::new(),
            summary_schemas: HashMap::new(),
            summary_channels: HashMap::new(),
            summary_schema_ids: HashMap::new(),
            chunk_starts: None,
            chunk_lengths: vec![],
            indexed_met: 0,
            summary_messages: None,
            finished: false,
            channel_sids: HashMap::new(),
            conflicted_channels: HashMap::new(),
            record_at: 0,
            chunk: vec![],
            chunk_pos: 0,
            chunk_at: 0,
            chunks_seen: 0,
            max_chunk: chunk_limit(len),
            done: false,
            report: ReadReport::default(),
        };
        let head = r
            .read_at(0, 17.min(len) as usize)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        if head.len() < 8 || head[..8] != *mcap::MAGIC {
            return Err(not_mcap(path, "it does not start with the MCAP magic"));
        }
        if head.len() < 17 || head[8] != OP_HEADER {
            return Err(not_mcap(path, "no header record after the magic"));
        }
        r.read_summary();
        Ok(r)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Where the data section ends (the summary's start, else the file's end).
    pub fn data_limit(&self) -> u64 {
        self.data_limit
    }

    /// How far into the file reading has come (bytes).
    pub fn position(&self) -> u64 {
        self.pos
    }

    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Read `n` bytes at `at` (fewer at the end of the file).
    fn read_at(&mut self, at: u64, n: usize) -> std::io::Result<Vec<u8>> {
        if at != self.file_pos {
            let delta = at as i128 - self.file_pos as i128;
            if delta > 0 && delta < 1 << 16 {
                self.file.seek_relative(delta as i64)?;
            } else {
                self.file.seek(SeekFrom::Start(at))?;
            }
            self.file_pos = at;
        }
        let n = n.min(self.len.saturating_sub(at) as usize);
        let mut buf = vec![0u8; n];
        let mut got = 0;
        while got < n {
            match self.file.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(k) => got += k,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        buf.truncate(got);
        self.file_pos = at + got as u64;
        Ok(buf)
    }

    /// The next item, or `None` at the end of the data (damage is in `report`).
    pub fn next_item(&mut self) -> Option<Item> {
        loop {
            if self.done {
                if !self.finished {
                    self.finished = true;
                    self.check_summary_at_end();
                }
                return None;
            }
            if self.chunk_pos < self.chunk.len() {
                if let Some(item) = self.next_in_chunk() {
                    return Some(item);
                }
                continue;
            }
            if let Some(item) = self.next_top() {
                return Some(item);
            }
        }
    }

    /// Only the messages.
    pub fn next_message(&mut self) -> Option<Message> {
        loop {
            if let Item::Message(m) = self.next_item()? {
                return Some(m);
            }
        }
    }

    /// The record framed at `pos` in the current chunk, or `None` after skipping damage.
    fn next_in_chunk(&mut self) -> Option<Item> {
        let chunk = std::mem::take(&mut self.chunk);
        let Some((op, body, next)) = frame(&chunk, self.chunk_pos) else {
            let (at, n) = (self.chunk_pos, chunk.len() - self.chunk_pos);
            self.chunk_pos = 0;
            let reason = format!(
                "a record inside chunk {} at offset {at} runs past the chunk's end ({n} bytes left)",
                self.chunks_seen
            );
            self.report.damage.push(Damage {
                offset: self.chunk_at,
                end: self.pos,
                chunks: Some((self.chunks_seen, self.chunks_seen)),
                after_chunk: self.chunks_seen - 1,
                reason,
            });
            return None;
        };
        self.chunk_pos = next;
        self.record_at = self.chunk_at;
        let item = self.record(op, body);
        self.chunk = chunk;
        if self.chunk_pos >= self.chunk.len() {
            self.chunk.clear();
            self.chunk_pos = 0;
        }
        item
    }

    /// Schema, channel, message or metadata from one record body; anything else is skipped.
    fn record(&mut self, op: u8, body: &[u8]) -> Option<Item> {
        match op {
            OP_SCHEMA => {
                let s = parse_schema(body)?;
                if let Some(known) = self.schemas.get(&s.id) {
                    if **known != s {
                        let what = format!("schema {} (`{}` → `{}`)", s.id, known.name, s.name);
                        self.conflict(Conflicted::Schema(s.id), what);
                    }
                    return None;
                }
                let s = Arc::new(s);
                self.schemas.insert(s.id, s.clone());
                Some(Item::Schema(s))
            }
            OP_CHANNEL => {
                let (c, sid) = parse_channel(body)?;
                if let Some(why) = self.channel_conflict(&c, sid) {
                    self.conflict(Conflicted::Channel(c.id), why);
                    return None;
                }
                if self.channels.contains_key(&c.id) {
                    return None; // the same definition again (writers repeat it per chunk)
                }
                let schema = if sid == 0 {
                    None
                } else {
                    self.schemas
                        .get(&sid)
                        .or_else(|| self.summary_schemas.get(&sid))
                        .cloned()
                };
                let c = Arc::new(c.with_schema(schema));
                self.channels.insert(c.id, c.clone());
                self.channel_sids.insert(c.id, sid);
                Some(Item::Channel(c))
            }
            OP_MESSAGE => {
                if body.len() < 22 {
                    return None;
                }
                let cid = u16::from_le_bytes([body[0], body[1]]);
                if let Some(&i) = self.conflicted_channels.get(&cid) {
                    self.report.conflicts[i].skipped += 1;
                    return None;
                }
                let channel = match self.channels.get(&cid) {
                    Some(c) => c.clone(),
                    None => match self.summary_channels.get(&cid).cloned() {
                        Some(c) => {
                            let sid = self.summary_schema_ids.get(&cid).copied().unwrap_or(0);
                            let schema = self
                                .schemas
                                .get(&sid)
                                .or_else(|| self.summary_schemas.get(&sid))
                                .cloned();
                            let c = Arc::new(c.with_schema(schema));
                            self.channels.insert(cid, c.clone());
                            self.channel_sids.insert(cid, sid);
                            self.report.channels_from_summary += 1;
                            c
                        }
                        None => {
                            self.report.orphan_messages += 1;
                            if self.report.damage.is_empty() {
                                self.report.undefined_messages += 1;
                                self.report
                                    .first_undefined
                                    .get_or_insert((cid, self.record_at));
                            }
                            return None;
                        }
                    },
                };
                self.report.messages += 1;
                Some(Item::Message(Message {
                    channel,
                    sequence: le32(&body[2..6]),
                    log_time: le64(&body[6..14]),
                    publish_time: le64(&body[14..22]),
                    data: body[22..].to_vec(),
                }))
            }
            OP_METADATA => {
                let mut c = Cur(body);
                let name = c.string()?;
                let metadata = c.map()?;
                Some(Item::Metadata { name, metadata })
            }
            _ => None,
        }
    }

    /// The next top-level record; `None` after skipping one (or at the end: `done`).
    fn next_top(&mut self) -> Option<Item> {
        let at = self.pos;
        if self.report.has_footer && at >= self.data_limit {
            // The summary starts here: the data section is over (its Data End was damaged).
            self.done = true;
            return None;
        }
        let left = self.len.saturating_sub(at);
        if left < 9 {
            if left > 0 && !(left == 8 && self.read_at(at, 8).ok()? == *mcap::MAGIC) {
                self.damage(
                    at,
                    self.len,
                    false,
                    format!("the file ends inside a record ({left} bytes)"),
                );
            }
            self.done = true;
            return None;
        }
        let head = match self.read_at(at, 9) {
            Ok(h) if h.len() == 9 => h,
            Ok(_) | Err(_) => {
                self.damage(at, self.len, false, "read error".into());
                self.done = true;
                return None;
            }
        };
        let (op, rlen) = (head[0], le64(&head[1..9]));
        if !known_opcode(op) {
            self.resync(at, format!("no record starts here (opcode 0x{op:02x})"));
            return None;
        }
        if rlen > left - 9 {
            if op == OP_CHUNK && rlen == u64::MAX {
                self.report.unfinished_chunk_at = Some(at);
                self.resync(
                    at,
                    "the chunk being written when the file was cut (its length is still the writer's placeholder)".into(),
                );
                return None;
            }
            self.resync(
                at,
                format!(
                    "a record (opcode 0x{op:02x}) claims {rlen} bytes, the file has {} left",
                    left - 9
                ),
            );
            return None;
        }
        let next = at + 9 + rlen;
        match op {
            OP_CHUNK => {
                self.chunks_seen += 1;
                self.check_indexed(at, 9 + rlen);
                self.pos = next;
                let body = match self.read_at(at + 9, rlen as usize) {
                    Ok(b) if b.len() as u64 == rlen => b,
                    _ => {
                        self.damage(at, next, true, "read error".into());
                        return None;
                    }
                };
                match self.open_chunk(&body) {
                    Ok(data) => {
                        self.report.chunks_read += 1;
                        self.chunk = data;
                        self.chunk_pos = 0;
                        self.chunk_at = at;
                    }
                    Err(why) => self.damage(at, next, true, why),
                }
                None
            }
            OP_FOOTER => {
                self.done = true;
                None
            }
            OP_DATA_END => {
                self.report.data_end = true;
                self.done = true;
                None
            }
            OP_SCHEMA | OP_CHANNEL | OP_MESSAGE | OP_METADATA => {
                self.pos = next;
                let body = self.read_at(at + 9, rlen as usize).ok()?;
                self.record_at = at;
                self.record(op, &body)
            }
            _ => {
                // Headers, indexes, statistics, attachments, user records.
                self.pos = next;
                None
            }
        }
    }
}

impl<R: Read + Seek> Iterator for McapFile<R> {
    type Item = Message;
    fn next(&mut self) -> Option<Message> {
        self.next_message()
    }
}

/// Every metadata record before the first message (name and entries).
pub fn read_all_metadata(path: &Path) -> Vec<(String, BTreeMap<String, String>)> {
    let mut out = vec![];
    let Ok(mut r) = McapFile::open(path) else {
        return out;
    };
    while let Some(item) = r.next_item() {
        match item {
            Item::Metadata { name, metadata } => out.push((name, metadata)),
            Item::Message(_) => break,
            _ => {}
        }
    }
    out
}

/// The `roadlog` metadata record of a local file (written right after the header), if any.
pub fn read_metadata(path: &Path) -> Option<BTreeMap<String, String>> {
    read_metadata_with(path, &Opener::local())
}

/// [`read_metadata`] of a path `opener` opens (a local file or an object).
pub fn read_metadata_with(path: &Path, opener: &Opener) -> Option<BTreeMap<String, String>> {
    let mut r = McapFile::open_with(path, opener).ok()?;
    loop {
        match r.next_item()? {
            Item::Metadata { name, metadata } if name == crate::SESSION_RECORD => {
                return Some(metadata);
            }
            Item::Message(_) => return None,
            _ => {}
        }
    }
}
