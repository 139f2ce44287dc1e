//! Turn an unfinished MCAP file (a crash leftover, `NAME.mcap.active`) into a valid, indexed
//! `NAME.mcap`, keeping every schema, channel, message and metadata record of every chunk
//! that was completed on disk. The chunk being written at the crash is lost (the `mcap`
//! writer streams it with a placeholder length, see the reference), which is why the recorder
//! finishes a chunk and fsyncs at least every second.

use super::file::sync_dir;
use mcap::records::{MessageHeader, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Read};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverReport {
    pub input: PathBuf,
    pub output: PathBuf,
    pub messages: u64,
    pub metadata: u64,
    /// The input was a complete file (footer found).
    pub was_complete: bool,
    /// Something could not be kept (a truncated or damaged record at the end).
    pub lossy: bool,
    /// Why reading stopped early, when it did.
    pub stop_reason: Option<String>,
}

/// Where `recover` writes: `X.mcap.active` → `X.mcap`, anything else → `X.recovered.mcap`.
pub fn output_path_for(input: &Path) -> PathBuf {
    let s = input.to_string_lossy();
    match s.strip_suffix(".active") {
        Some(base) if base.ends_with(".mcap") => PathBuf::from(base),
        _ => input.with_extension("recovered.mcap"),
    }
}

/// Recover `input` into `output` (written as `output.recovering`, fsync'd, then renamed).
pub fn recover_file(input: &Path, output: &Path) -> anyhow::Result<RecoverReport> {
    use anyhow::Context;
    let mut src = File::open(input).with_context(|| format!("{}: cannot open", input.display()))?;
    let tmp = output.with_extension("mcap.recovering");
    let out = File::create(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let opts = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .compression_threads(0)
        .chunk_size(Some(1024 * 1024))
        .library(concat!("roadlog-recover/", env!("CARGO_PKG_VERSION")));
    let mut w = mcap::Writer::with_options(BufWriter::new(out), opts)?;

    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(1 << 30),
    );
    let mut schemas: HashMap<u16, u16> = HashMap::new();
    let mut channels: HashMap<u16, u16> = HashMap::new();
    let mut report = RecoverReport {
        input: input.to_path_buf(),
        output: output.to_path_buf(),
        messages: 0,
        metadata: 0,
        was_complete: false,
        lossy: false,
        stop_reason: None,
    };
    let mut eof = false;
    loop {
        let Some(ev) = reader.next_event() else { break };
        match ev {
            Ok(LinearReadEvent::ReadRequest(n)) => {
                if eof {
                    break;
                }
                let buf = reader.insert(n.max(64 * 1024));
                let got = loop {
                    match src.read(buf) {
                        Ok(g) => break g,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => {
                            report.lossy = true;
                            report.stop_reason = Some(format!("read error: {e}"));
                            break 0;
                        }
                    }
                };
                if got == 0 {
                    eof = true;
                }
                reader.notify_read(got);
            }
            Ok(LinearReadEvent::Record { data, opcode }) => {
                let rec = match mcap::parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        report.lossy = true;
                        report.stop_reason = Some(format!("bad record: {e}"));
                        break;
                    }
                };
                match rec {
                    Record::Schema { header, data } => {
                        let id = w.add_schema(&header.name, &header.encoding, &data)?;
                        schemas.insert(header.id, id);
                    }
                    Record::Channel(c) => {
                        let sid = if c.schema_id == 0 {
                            0
                        } else {
                            match schemas.get(&c.schema_id) {
                                Some(&s) => s,
                                None => {
                                    report.lossy = true;
                                    report.stop_reason =
                                        Some(format!("channel {} names an unknown schema", c.id));
                                    break;
                                }
                            }
                        };
                        let id = w.add_channel(sid, &c.topic, &c.message_encoding, &c.metadata)?;
                        channels.insert(c.id, id);
                    }
                    Record::Message { header, data } => {
                        let Some(&cid) = channels.get(&header.channel_id) else {
                            report.lossy = true;
                            report.stop_reason = Some("message before its channel".into());
                            break;
                        };
                        w.write_to_known_channel(
                            &MessageHeader {
                                channel_id: cid,
                                ..header
                            },
                            &data,
                        )?;
                        report.messages += 1;
                    }
                    Record::Metadata(m) => {
                        w.write_metadata(&m)?;
                        report.metadata += 1;
                    }
                    Record::Footer(_) => report.was_complete = true,
                    _ => {}
                }
            }
            Err(e) => {
                report.lossy = true;
                report.stop_reason = Some(e.to_string());
                break;
            }
        }
    }
    w.finish()?;
    let out = w.into_inner();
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
        s.push_str(&format!(
            "; lost the unfinished tail ({})",
            r.stop_reason.as_deref().unwrap_or("truncated")
        ));
    }
    s
}
