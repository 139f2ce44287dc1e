//! Turn an unfinished MCAP file (a crash leftover, `NAME.mcap.active`) into a valid, indexed
//! `NAME.mcap`, keeping every schema, channel, message and metadata record of every chunk
//! that was completed on disk. The chunk being written at the crash is lost (the `mcap`
//! writer streams it with a placeholder length, see the reference), which is why the recorder
//! finishes a chunk and fsyncs at least every second.

use crate::read::{Item, McapFile};
use crate::sync_dir;
use mcap::records::{MessageHeader, Metadata};
use std::collections::HashMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub messages: u64,
    pub metadata: u64,
    /// The input was a complete file (footer found).
    pub was_complete: bool,
    /// Intact chunks kept.
    pub chunks: u64,
    /// Something could not be kept (damaged or unfinished regions, listed in `lost`).
    pub lossy: bool,
    /// What could not be kept, one line per region.
    pub lost: Vec<String>,
    /// All that was lost is the chunk being written when the input was cut (see
    /// [`crate::read::ReadReport::only_the_unfinished_chunk`]).
    pub only_unfinished_chunk: bool,
}

impl RecoverReport {
    /// Nothing read yet.
    pub fn new(input: &Path, output: &Path) -> Self {
        Self {
            input: input.to_path_buf(),
            output: output.to_path_buf(),
            messages: 0,
            metadata: 0,
            was_complete: false,
            chunks: 0,
            lossy: false,
            lost: vec![],
            only_unfinished_chunk: false,
        }
    }
}

/// The metadata record a lossy recovery adds: `lost` (what) and `only_the_tail`.
pub const RECOVERY_METADATA: &str = "roadlog-recovery";
/// Its keys: what was lost (one line per region), and whether only the file's tail was.
pub const RECOVERY_LOST: &str = "lost";
pub const RECOVERY_ONLY_THE_TAIL: &str = "only_the_tail";

/// Where `recover` writes: `X.mcap.active` → `X.mcap`, anything else → `X.recovered.mcap`.
pub fn output_path_for(input: &Path) -> PathBuf {
    let s = input.to_string_lossy();
    match s.strip_suffix(".active") {
        Some(base) if base.ends_with(".mcap") => PathBuf::from(base),
        _ => input.with_extension("recovered.mcap"),
    }
}

/// Recover `input` into `output` (written as `output.recovering`, fsync'd, then renamed).
/// Every intact chunk is kept, damaged ones are skipped and named in the report; memory is
/// bounded by one chunk (see [`crate::read`]). `output` must not exist: a
/// recovery never replaces a file.
pub fn recover_file(input: &Path, output: &Path) -> anyhow::Result<RecoverReport> {
    use anyhow::Context;
    if output.exists() {
        anyhow::bail!(
            "{}: already exists; a recovery never replaces a file (choose another output)",
            output.display()
        );
    }
    let mut src = McapFile::open(input)?;
    let tmp = output.with_extension("mcap.recovering");
    let out = File::create(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let mut report = RecoverReport::new(input, output);
    let out = recover_into(&mut src, BufWriter::new(out), &mut report)?;
    let file = out.into_inner().map_err(|e| e.into_error())?;
    file.sync_all()?;
    drop(file);
    std::fs::rename(&tmp, output)?;
    if let Some(dir) = output.parent() {
        let dir = if dir.as_os_str().is_empty() {
            Path::new(".")
        } else {
            dir
        };
        sync_dir(dir)?;
    }
    Ok(report)
}

/// Copy what is intact of `src` into a new MCAP written to `out`; counts into `report`.
pub fn recover_into<R: std::io::Read + std::io::Seek, W: std::io::Write + std::io::Seek>(
    src: &mut McapFile<R>,
    out: W,
    report: &mut RecoverReport,
) -> anyhow::Result<W> {
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(1024 * 1024))
        .library(concat!("roadlog-recover/", env!("CARGO_PKG_VERSION")));
    let mut w = mcap::Writer::with_options(out, opts)?;
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let schema_id = |w: &mut mcap::Writer<_>,
                     schemas: &mut HashMap<u16, u16>,
                     s: &crate::read::Schema|
     -> anyhow::Result<u16> {
        if let Some(&id) = schemas.get(&s.id) {
            return Ok(id);
        }
        let id = w.add_schema(&s.name, &s.encoding, &s.data)?;
        schemas.insert(s.id, id);
        Ok(id)
    };
    while let Some(item) = src.next_item() {
        match item {
            Item::Schema(s) => {
                schema_id(&mut w, &mut schemas, &s)?;
            }
            Item::Channel(_) => {} // added with its first message
            Item::Message(m) => {
                let cid = match channels.get(&m.channel.id) {
                    Some(&c) => c,
                    None => {
                        let sid = match &m.channel.schema {
                            Some(s) => schema_id(&mut w, &mut schemas, s)?,
                            None => 0,
                        };
                        let c = w.add_channel(
                            sid,
                            &m.channel.topic,
                            &m.channel.message_encoding,
                            &m.channel.metadata,
                        )?;
                        channels.insert(m.channel.id, c);
                        c
                    }
                };
                w.write_to_known_channel(
                    &MessageHeader {
                        channel_id: cid,
                        sequence: m.sequence,
                        log_time: m.log_time,
                        publish_time: m.publish_time,
                    },
                    &m.data,
                )?;
                report.messages += 1;
            }
            Item::Metadata { name, metadata } => {
                w.write_metadata(&Metadata { name, metadata })?;
                report.metadata += 1;
            }
        }
    }
    // Say in the output what it lost (a replay check can then compare only what it can).
    if src.report.lossy() {
        let tail = src.report.damage_only_at_tail(src.data_limit());
        w.write_metadata(&Metadata {
            name: RECOVERY_METADATA.into(),
            metadata: std::collections::BTreeMap::from([
                (RECOVERY_LOST.to_string(), src.report.problems().join("; ")),
                (RECOVERY_ONLY_THE_TAIL.to_string(), tail.to_string()),
            ]),
        })?;
    }
    report.was_complete = src.report.has_footer;
    report.chunks = src.report.chunks_read;
    report.lost = src.report.problems();
    report.lossy = src.report.lossy();
    report.only_unfinished_chunk = src.report.only_the_unfinished_chunk();
    w.finish()?;
    Ok(w.into_inner())
}

/// A summary for logs: "kept N messages (lossy: reason)".
pub fn describe(r: &RecoverReport) -> String {
    let mut s = format!(
        "{} -> {}: kept {} messages, {} metadata",
        r.input.display(),
        r.output.display(),
        r.messages,
        r.metadata
    );
    if r.lossy {
        s.push_str(&format!("; lost: {}", r.lost.join("; ")));
    }
    s
}
