//! `roadlog bench can`: candump decode + record to MCAP beside `cantools decode`, the
//! recorder's writer alone (the ceiling) and the `mcap` crate's writer, on the same frames
//! in the same run.

use std::time::Instant;

/// Decode and record `frames` generated dyno frames.
pub fn run(frames: usize) -> anyhow::Result<u8> {
    use crate::config::BUILTIN_DYNO_DBC;
    use crate::core::decode::dbc::{DbcDecoder, encode};
    use crate::core::event::{CanFrame, Envelope, Payload};
    use crate::sinks::mcap::{Recorder, RecorderConfig};
    use crate::sources::candump;
    use rand::{Rng, SeedableRng};
    let dbc = DbcDecoder::from_text(BUILTIN_DYNO_DBC)?;
    let ids = dbc.message_ids();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut log = String::new();
    let t0 = 1_765_000_000_000_000u64;
    for i in 0..frames {
        let (id, _) = ids[i % ids.len()];
        let m = dbc.message(id, false).expect("id from the DBC");
        let vals: std::collections::BTreeMap<&str, f64> = m
            .signals
            .iter()
            .map(|s| (&*s.name, rng.random_range(0.0..100.0)))
            .collect();
        let f = CanFrame::new("can0", id, false, &encode(m, &vals));
        log.push_str(&candump::format_line((t0 + i as u64 * 125) * 1000, &f).unwrap_or_default());
        log.push('\n');
    }
    let dir = std::env::temp_dir().join(format!("roadlog-bench-can-{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let log_path = dir.join("bench.log");
    let dbc_path = dir.join("dyno.dbc");
    std::fs::write(&log_path, &log)?;
    std::fs::write(&dbc_path, BUILTIN_DYNO_DBC)?;
    println!(
        "CAN decode + record benchmark: {frames} frames, {:.1} MB candump log",
        log.len() as f64 / 1e6
    );
    let t = Instant::now();
    let bytes = std::fs::read(&log_path)?;
    let (recs, _) = candump::parse(&bytes);
    let parse_s = t.elapsed().as_secs_f64();
    let mut rc = RecorderConfig::new(&dir);
    rc.single_file = Some(dir.join("bench.mcap"));
    let (mut rec, _) = Recorder::start(rc, Default::default())?;
    let mut decoded = 0u64;
    let mut ceiling_input: Vec<(u64, bool, Vec<u8>)> = Vec::with_capacity(2 * recs.len());
    for r in recs {
        let env = |p| Envelope::at(r.t_ns, p).with_source_time(Some(r.t_ns));
        let signals = dbc.decode(r.frame.id, r.frame.extended, &r.frame.data);
        rec.write(&env(Payload::CanFrame(r.frame)));
        if let Some(s) = signals {
            rec.write(&env(Payload::CanSignals(s)));
            decoded += 1;
        }
    }
    let tc = Instant::now();
    rec.close();
    let close_s = tc.elapsed().as_secs_f64();
    let ours = t.elapsed().as_secs_f64();
    println!(
        "{:<34} {:>10.0} frames/s  ({decoded} decoded, {:.3} s)",
        "roadlog (parse+decode+MCAP write)",
        frames as f64 / ours,
        ours
    );
    println!(
        "  of which: read + candump parse {:.3} s, DBC decode + record {:.3} s, close with fsync {:.3} s",
        parse_s,
        ours - parse_s - close_s,
        close_s
    );
    // The ceiling the `mcap` crate sets: the same messages, already encoded, written straight
    // through `mcap::Writer` with the recorder's options (zstd, 1 MiB chunks).
    for r in candump::parse(&bytes).0 {
        let env = |p| Envelope::at(r.t_ns, p).with_source_time(Some(r.t_ns));
        let signals = dbc.decode(r.frame.id, r.frame.extended, &r.frame.data);
        for e in crate::core::codec::encode(&env(Payload::CanFrame(r.frame))) {
            ceiling_input.push((r.t_ns, false, e.data));
        }
        if let Some(s) = signals {
            for e in crate::core::codec::encode(&env(Payload::CanSignals(s))) {
                ceiling_input.push((r.t_ns, true, e.data));
            }
        }
    }
    let t = Instant::now();
    let mut n_signals = 0usize;
    for r in candump::parse(&bytes).0 {
        if let Some(s) = dbc.decode(r.frame.id, r.frame.extended, &r.frame.data) {
            n_signals += s.signals.len();
        }
    }
    let decode_only = t.elapsed().as_secs_f64();
    println!(
        "{:<34} {:>10.0} frames/s  ({n_signals} signal values, {:.3} s, nothing written)",
        "roadlog parse+decode only",
        frames as f64 / decode_only,
        decode_only
    );
    let ceiling = chunked_writer_alone(&dir.join("chunked.mcap"), &ceiling_input)?;
    println!(
        "{:<34} {:>10.0} frames/s  ({} messages, {:.3} s: the recorder's writer, zstd {}, 1 MiB)",
        "roadlog ChunkedWriter alone",
        frames as f64 / ceiling,
        ceiling_input.len(),
        ceiling,
        crate::sinks::mcap::chunked::ZSTD_LEVEL,
    );
    let crate_writer = mcap_writer_alone(&dir.join("ceiling.mcap"), &ceiling_input, RECORDER)?;
    println!(
        "{:<34} {:>10.0} frames/s  ({} messages, {:.3} s: the mcap crate, same options)",
        "mcap::Writer alone, same messages",
        frames as f64 / crate_writer,
        ceiling_input.len(),
        crate_writer
    );
    println!(
        "recorded file: {:.1} bytes per frame (both channels, compressed)",
        std::fs::metadata(dir.join("bench.mcap"))?.len() as f64 / frames as f64
    );
    // The writer's options (issue 18): CPU per frame and file size per frame, same messages.
    for (name, opts) in WRITER_OPTIONS {
        let path = dir.join("options.mcap");
        let secs = mcap_writer_alone(&path, &ceiling_input, *opts)?;
        println!(
            "  writer {name:<24} {:>10.0} frames/s  {:>6.2} bytes/frame",
            frames as f64 / secs,
            std::fs::metadata(&path)?.len() as f64 / frames as f64
        );
    }
    let t = Instant::now();
    let out = std::process::Command::new("python3")
        .args(["-m", "cantools", "decode", "--single-line"])
        .arg(&dbc_path)
        .stdin(std::fs::File::open(&log_path)?)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .status();
    let theirs = t.elapsed().as_secs_f64();
    match out {
        Ok(s) if s.success() => {
            println!(
                "{:<34} {:>10.0} frames/s  ({:.3} s, decode to text only)",
                "cantools decode",
                frames as f64 / theirs,
                theirs
            );
            println!(
                "roadlog is {:.1}x faster (decode only: {:.1}x); the writer alone would be {:.1}x",
                theirs / ours,
                theirs / decode_only,
                theirs / ceiling
            );
        }
        _ => println!("cantools: not measured; install it with `pip install cantools`"),
    }
    let _ = std::fs::remove_dir_all(&dir);
    Ok(0)
}

/// Writer options: compression, its level (0: the library's default), chunk size.
#[derive(Debug, Clone, Copy)]
struct WriterOptions(Option<mcap::Compression>, u32, u64);

/// The recorder's options (`sinks::mcap::recorder`: zstd at the chunked writer's level, 1 MiB
/// chunks).
const RECORDER: WriterOptions = WriterOptions(
    Some(mcap::Compression::Zstd),
    crate::sinks::mcap::chunked::ZSTD_LEVEL as u32,
    1024 * 1024,
);

const WRITER_OPTIONS: &[(&str, WriterOptions)] = &[
    (
        "zstd default (3), 1 MiB",
        WriterOptions(Some(mcap::Compression::Zstd), 0, 1024 * 1024),
    ),
    ("zstd 1, 1 MiB (recorder)", RECORDER),
    (
        "zstd 1, 4 MiB",
        WriterOptions(Some(mcap::Compression::Zstd), 1, 4 * 1024 * 1024),
    ),
    (
        "lz4 default, 1 MiB",
        WriterOptions(Some(mcap::Compression::Lz4), 0, 1024 * 1024),
    ),
    ("none, 1 MiB", WriterOptions(None, 0, 1024 * 1024)),
];

/// Seconds for the recorder's own writer to write the same messages.
fn chunked_writer_alone(
    path: &std::path::Path,
    msgs: &[(u64, bool, Vec<u8>)],
) -> anyhow::Result<f64> {
    use crate::sinks::mcap::chunked::{ChunkedWriter, MessageHeader};
    let t = Instant::now();
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut w = ChunkedWriter::new(file, 1024 * 1024, "roadlog/bench")?;
    let none = Default::default();
    let raw_schema = w.add_schema("roadlog.CanFrame", "protobuf", b"-")?;
    let raw = w.add_channel(raw_schema, "/can/raw", "protobuf", &none)?;
    let sig_schema = w.add_schema("roadlog.can", "jsonschema", b"{}")?;
    let sig = w.add_channel(sig_schema, "/can/signals", "json", &none)?;
    for (i, (t_ns, is_sig, data)) in msgs.iter().enumerate() {
        let header = MessageHeader {
            channel_id: if *is_sig { sig } else { raw },
            sequence: i as u32,
            log_time: *t_ns,
            publish_time: *t_ns,
        };
        w.write_to_known_channel(&header, data)?;
    }
    w.finish()?;
    Ok(t.elapsed().as_secs_f64())
}

/// Seconds to write pre-encoded messages (`(log_time, is_signals, bytes)`) to a new MCAP file.
fn mcap_writer_alone(
    path: &std::path::Path,
    msgs: &[(u64, bool, Vec<u8>)],
    o: WriterOptions,
) -> anyhow::Result<f64> {
    let t = Instant::now();
    let mut w = mcap::WriteOptions::new()
        .compression(o.0)
        .compression_level(o.1)
        .compression_threads(0)
        .chunk_size(Some(o.2))
        .create(std::io::BufWriter::new(std::fs::File::create(path)?))?;
    let none = Default::default();
    let raw_schema = w.add_schema("roadlog.CanFrame", "protobuf", b"-")?;
    let raw = w.add_channel(raw_schema, "/can/raw", "protobuf", &none)?;
    let sig_schema = w.add_schema("roadlog.can", "jsonschema", b"{}")?;
    let sig = w.add_channel(sig_schema, "/can/signals", "json", &none)?;
    for (i, (t_ns, is_sig, data)) in msgs.iter().enumerate() {
        let header = mcap::records::MessageHeader {
            channel_id: if *is_sig { sig } else { raw },
            sequence: i as u32,
            log_time: *t_ns,
            publish_time: *t_ns,
        };
        w.write_to_known_channel(&header, data)?;
    }
    w.finish()?;
    Ok(t.elapsed().as_secs_f64())
}
