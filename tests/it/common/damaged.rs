//! Damaged recordings for the tests of every reading command: a 4-minute demo made once per
//! test binary, where its chunks are, byte-level damage, and a runner that fails on a panic.

use super::{bin, mcaps};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A 4-minute demo recording (16 chunks), made once for the whole test binary.
pub fn demo_file() -> &'static Path {
    static FILE: OnceLock<PathBuf> = OnceLock::new();
    FILE.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        demo_4min(&dir, &[]).remove(0)
    })
}

/// A 4-minute demo recorded into `dir` (fixed start time); its files.
pub fn demo_4min(dir: &Path, extra: &[&str]) -> Vec<PathBuf> {
    let out = bin()
        .args([
            "demo",
            "--duration",
            "4m",
            "--speedup",
            "max",
            "--no-live",
            "--quiet",
        ])
        .args(["--start-unix-s", "1700000000"])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    super::assert_success(&out);
    mcaps(dir)
}

pub struct Layout {
    pub bytes: Vec<u8>,
    /// (chunk start offset, record length, compressed data offset, compressed size, messages)
    pub chunks: Vec<(u64, u64, u64, u64, u64)>,
    pub messages: u64,
    pub summary_start: u64,
}

/// Where the chunks are and how many messages each holds (read with the `mcap` crate).
pub fn layout() -> Layout {
    let bytes = std::fs::read(demo_file()).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut chunks = vec![];
    for ci in &summary.chunk_indexes {
        let n = summary.stream_chunk(&bytes, ci).unwrap().count() as u64;
        // record: opcode, length, 3 × u64, u32 crc, compression string, u64 data length
        let data_at = ci.chunk_start_offset + 9 + 8 * 3 + 4 + 4 + ci.compression.len() as u64 + 8;
        chunks.push((
            ci.chunk_start_offset,
            ci.chunk_length,
            data_at,
            ci.compressed_size,
            n,
        ));
    }
    let messages = summary.stats.as_ref().unwrap().message_count;
    let footer = mcap::read::footer(&bytes).unwrap();
    Layout {
        bytes,
        chunks,
        messages,
        summary_start: footer.summary_start,
    }
}

pub fn write_tmp(name: &str, bytes: &[u8]) -> PathBuf {
    let dir = tempfile::tempdir().unwrap().keep();
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Chunk 4 of 16 with 10 bytes flipped in the middle of its compressed data.
pub fn flipped_chunk4(l: &Layout) -> Vec<u8> {
    let mut b = l.bytes.clone();
    let (_, _, data_at, size, _) = l.chunks[3];
    let mid = (data_at + size / 2) as usize;
    for x in &mut b[mid..mid + 10] {
        *x ^= 0xA5;
    }
    b
}

/// Chunk 4's record length set to 2^62.
pub fn huge_length_chunk4(l: &Layout) -> Vec<u8> {
    let mut b = l.bytes.clone();
    let at = l.chunks[3].0 as usize + 1;
    b[at..at + 8].copy_from_slice(&(1u64 << 62).to_le_bytes());
    b
}

/// 64 KiB zeroed in the middle of the file.
pub fn zeroed_middle(l: &Layout) -> Vec<u8> {
    let mut b = l.bytes.clone();
    let mid = b.len() / 2;
    b[mid..mid + 65536].fill(0);
    b
}

/// The summary section and footer zeroed.
pub fn zeroed_summary(l: &Layout) -> Vec<u8> {
    let mut b = l.bytes.clone();
    let n = b.len();
    b[l.summary_start as usize..n - 8].fill(0);
    b
}

pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

pub fn run(args: &[&str], file: &Path) -> Run {
    let out = bin().args(args).arg(file).output().unwrap();
    let r = Run {
        code: out.status.code().unwrap_or(-1),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    };
    assert!(
        !r.stderr.contains("panicked") && !r.stderr.contains("memory allocation"),
        "roadlog {args:?} {}: {}",
        file.display(),
        r.stderr
    );
    r
}

/// Messages `inspect --json` reads from a file.
pub fn inspected(file: &Path) -> (i32, serde_json::Value) {
    let r = run(&["inspect", "--json"], file);
    (r.code, serde_json::from_str(&r.stdout).unwrap())
}

/// Every reading command on `file`: exit 3 with a "damaged from byte" warning.
pub fn every_command_reads_past_damage(file: &Path) {
    every_command_reads_past(file, "damaged from byte");
}

/// Every reading command on `file`: exit 3 and `said` in what it prints.
pub fn every_command_reads_past(file: &Path, said_needle: &str) {
    let dir = file.parent().unwrap();
    let out = |name: &str| dir.join(name).display().to_string();
    let (o_report, o_vbo, o_can, o_csv, o_cycle) = (
        out("report"),
        out("x.vbo"),
        out("x.log"),
        out("x.csv"),
        out("cycle"),
    );
    let cases: Vec<Vec<&str>> = vec![
        vec!["inspect"],
        vec!["inspect", "--json"],
        vec!["analyze"],
        vec!["analyze", "--json"],
        vec!["report", "--out", &o_report],
        vec!["export", "--format", "vbo", "--out", &o_vbo],
        vec!["export", "--format", "candump", "--out", &o_can],
        vec!["export", "--format", "cycle-csv", "--out", &o_csv],
        vec!["cycle", "build", "--out", &o_cycle],
        vec!["cycle", "stats"],
    ];
    for args in cases {
        let r = run(&args, file);
        let said = format!("{}{}", r.stdout, r.stderr);
        // export candump: the demo's drive part has no CAN frames ("no CAN frames", exit 1);
        // cycle commands need a micro-trip. What matters: read past the damage, no crash.
        if r.code == 1 {
            assert!(
                said.contains("no CAN frames") || said.contains("no drive-cycle micro-trip"),
                "{args:?}: {said}"
            );
            continue;
        }
        assert_eq!(r.code, 3, "{args:?}: exit {}: {said}", r.code);
        assert!(said.contains(said_needle), "{args:?}: {said}");
    }
}

/// One MCAP record: opcode, u64 length, body.
pub fn record(op: u8, body: &[u8]) -> Vec<u8> {
    let mut r = vec![op];
    r.extend_from_slice(&(body.len() as u64).to_le_bytes());
    r.extend_from_slice(body);
    r
}

fn str_field(b: &mut Vec<u8>, s: &str) {
    b.extend_from_slice(&(s.len() as u32).to_le_bytes());
    b.extend_from_slice(s.as_bytes());
}

/// A JSON-schema schema record.
pub fn schema_record(id: u16, name: &str) -> Vec<u8> {
    let mut b = id.to_le_bytes().to_vec();
    str_field(&mut b, name);
    str_field(&mut b, "jsonschema");
    str_field(&mut b, "{\"type\":\"object\"}");
    record(0x03, &b)
}

/// A channel record (empty metadata).
pub fn channel_record(id: u16, schema: u16, topic: &str, encoding: &str) -> Vec<u8> {
    let mut b = id.to_le_bytes().to_vec();
    b.extend_from_slice(&schema.to_le_bytes());
    str_field(&mut b, topic);
    str_field(&mut b, encoding);
    b.extend_from_slice(&0u32.to_le_bytes());
    record(0x04, &b)
}

/// A message record.
pub fn message_record(channel: u16, seq: u32, log_time: u64, data: &[u8]) -> Vec<u8> {
    let mut b = channel.to_le_bytes().to_vec();
    b.extend_from_slice(&seq.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b.extend_from_slice(&log_time.to_le_bytes());
    b.extend_from_slice(data);
    record(0x05, &b)
}

/// An uncompressed chunk record holding `records`.
pub fn chunk_record(records: &[u8], t0: u64, t1: u64) -> Vec<u8> {
    let mut b = vec![];
    b.extend_from_slice(&t0.to_le_bytes());
    b.extend_from_slice(&t1.to_le_bytes());
    b.extend_from_slice(&(records.len() as u64).to_le_bytes());
    b.extend_from_slice(&crc32fast::hash(records).to_le_bytes());
    str_field(&mut b, "");
    b.extend_from_slice(&(records.len() as u64).to_le_bytes());
    b.extend_from_slice(records);
    record(0x06, &b)
}

/// A file of hand-made data records: magic, header, `data`, Data End, an empty summary.
pub fn hand_made_mcap(data: &[u8]) -> Vec<u8> {
    let mut f = b"\x89MCAP0\r\n".to_vec();
    let mut h = vec![];
    str_field(&mut h, "");
    str_field(&mut h, "hand-made");
    f.extend(record(0x01, &h));
    f.extend_from_slice(data);
    f.extend(record(0x0F, &0u32.to_le_bytes()));
    let mut footer = vec![0u8; 20];
    footer[..8].copy_from_slice(&0u64.to_le_bytes());
    f.extend(record(0x02, &footer));
    f.extend_from_slice(b"\x89MCAP0\r\n");
    f
}

/// A copy of the recording `src` at `dst` with its metadata records changed by `edit`
/// (record name, entries): what a damaged or hand-edited recording's metadata can say.
pub fn rewrite_metadata(
    src: &Path,
    dst: &Path,
    edit: impl Fn(&str, &mut std::collections::BTreeMap<String, String>),
) {
    use roadlog::storage::read::{Item, McapFile};
    let mut r = McapFile::open(src).unwrap();
    let out = std::io::BufWriter::new(std::fs::File::create(dst).unwrap());
    let mut w = mcap::Writer::new(out).unwrap();
    let mut channels = std::collections::HashMap::new();
    while let Some(item) = r.next_item() {
        match item {
            Item::Metadata { name, mut metadata } => {
                edit(&name, &mut metadata);
                w.write_metadata(&mcap::records::Metadata { name, metadata })
                    .unwrap();
            }
            Item::Message(m) => {
                let id = *channels.entry(m.channel.id).or_insert_with(|| {
                    let sid = m
                        .channel
                        .schema
                        .as_ref()
                        .map_or(0, |s| w.add_schema(&s.name, &s.encoding, &s.data).unwrap());
                    w.add_channel(
                        sid,
                        &m.channel.topic,
                        &m.channel.message_encoding,
                        &m.channel.metadata,
                    )
                    .unwrap()
                });
                let header = mcap::records::MessageHeader {
                    channel_id: id,
                    sequence: m.sequence,
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                };
                w.write_to_known_channel(&header, &m.data).unwrap();
            }
            _ => {}
        }
    }
    w.finish().unwrap();
}
