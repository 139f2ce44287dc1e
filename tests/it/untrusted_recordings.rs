//! A recording's summary and its records are believed only once checked: a footer whose
//! `summary_start` is one bit off, points into a chunk or at the header, a summary whose CRC
//! or chunk index or statistics disagree with the data, a channel id redefined differently,
//! a message on a channel nothing defines. Every reading command keeps every message, says
//! the summary was not used or the records conflict, and exits 3; `recover` never relabels.

use crate::common;

use common::damaged::*;
use common::python_check;

/// The summary's records: (opcode, offset, body length).
fn summary_records(l: &Layout) -> Vec<(u8, usize, usize)> {
    let mut out = vec![];
    let mut p = l.summary_start as usize;
    let footer_at = l.bytes.len() - 8 - 29;
    while p < footer_at {
        let op = l.bytes[p];
        let n = u64::from_le_bytes(l.bytes[p + 1..p + 9].try_into().unwrap()) as usize;
        out.push((op, p, n));
        p += 9 + n;
    }
    out
}

/// The footer's `summary_start` field's offset.
fn summary_start_field(l: &Layout) -> usize {
    l.bytes.len() - 8 - 29 + 9
}

fn with_summary_start(l: &Layout, start: u64) -> Vec<u8> {
    let mut b = l.bytes.clone();
    let at = summary_start_field(l);
    b[at..at + 8].copy_from_slice(&start.to_le_bytes());
    b
}

/// The footer's CRC set to 0 ("not available"), so that a summary edit is not caught by it.
fn without_summary_crc(b: &mut [u8]) {
    let n = b.len();
    b[n - 8 - 4..n - 8].fill(0);
}

/// Every message read, exit 3, and the summary named as not used.
fn read_linearly_and_said(name: &str, bytes: &[u8]) {
    let l = layout();
    let f = write_tmp(name, bytes);
    let (code, info) = inspected(&f);
    assert_eq!(code, 3, "{info}");
    assert_eq!(info["messages"].as_u64().unwrap(), l.messages, "{info}");
    assert_eq!(info["finished"], false, "{info}");
    let damaged = info["damaged"].to_string();
    assert!(damaged.contains("summary not used"), "{info}");
    every_command_reads_past(&f, "summary not used");
}

#[test]
fn one_flipped_bit_in_the_footers_summary_start_is_caught() {
    let l = layout();
    let flipped = l.summary_start ^ (1 << 20);
    assert!(flipped < l.summary_start, "the demo file is over 1 MiB");
    read_linearly_and_said("bit20.mcap", &with_summary_start(&l, flipped));
}

#[test]
fn a_summary_start_inside_a_chunk_or_at_the_header_is_caught() {
    let l = layout();
    let inside_chunk5 = l.chunks[4].0 + 100;
    read_linearly_and_said("chunk5.mcap", &with_summary_start(&l, inside_chunk5));
    // CRC off too: the Data End check alone must catch it.
    let mut b = with_summary_start(&l, 17);
    without_summary_crc(&mut b);
    read_linearly_and_said("at17.mcap", &b);
}

#[test]
fn a_summary_crc_that_does_not_match_is_caught() {
    let l = layout();
    let mut b = l.bytes.clone();
    let n = b.len();
    b[n - 8 - 1] ^= 0x01;
    read_linearly_and_said("crc.mcap", &b);
}

#[test]
fn a_chunk_index_or_statistics_that_disagree_with_the_data_are_caught() {
    let l = layout();
    let recs = summary_records(&l);
    // A chunk index naming chunk 5 at chunk 6's offset (CRC off: only the data can tell).
    let (_, at, _) = *recs
        .iter()
        .filter(|r| r.0 == 0x08)
        .nth(4)
        .expect("a fifth chunk index");
    let mut b = l.bytes.clone();
    let off = at + 9 + 16;
    b[off..off + 8].copy_from_slice(&l.chunks[5].0.to_le_bytes());
    without_summary_crc(&mut b);
    read_linearly_and_said("index.mcap", &b);
    // Statistics claiming 2^60 messages.
    let (_, at, _) = *recs.iter().find(|r| r.0 == 0x0B).expect("statistics");
    let mut b = l.bytes.clone();
    b[at + 9..at + 17].copy_from_slice(&(1u64 << 60).to_le_bytes());
    without_summary_crc(&mut b);
    read_linearly_and_said("stats.mcap", &b);
}

#[test]
fn an_intact_file_is_still_whole() {
    let (code, info) = inspected(demo_file());
    assert_eq!(code, 0, "{info}");
    assert_eq!(info["finished"], true, "{info}");
}

/// Three chunks of 5 messages on channel 1; the third chunk's channel record says `third`.
fn redefined(third: &str) -> (Vec<u8>, u64) {
    let mut data = vec![];
    let mut third_at = 0;
    for (k, topic) in ["/roadlog/a", "/roadlog/a", third].iter().enumerate() {
        let mut recs = schema_record(1, "x");
        recs.extend(channel_record(1, 1, topic, "json"));
        for i in 0..5u64 {
            let t = 1_700_000_000_000_000_000 + (k as u64 * 5 + i) * 1_000_000;
            recs.extend(message_record(1, (k * 5) as u32 + i as u32, t, b"{}"));
        }
        if k == 2 {
            third_at = (8 + 9 + 4 + 4 + 9 + data.len()) as u64;
        }
        data.extend(chunk_record(&recs, 0, 0));
    }
    (hand_made_mcap(&data), third_at)
}

#[test]
fn a_channel_redefined_differently_is_damage_and_never_relabelled() {
    // The same definition in every chunk (as writers repeat it) is no conflict.
    let (same, _) = redefined("/roadlog/a");
    let f = write_tmp("same.mcap", &same);
    let (code, info) = inspected(&f);
    assert_eq!(code, 0, "{info}");
    assert_eq!(info["messages"], 15, "{info}");

    let (evil, at) = redefined("/roadlog/evil");
    let f = write_tmp("evil.mcap", &evil);
    let (code, info) = inspected(&f);
    assert_eq!(code, 3, "{info}");
    assert_eq!(info["messages"], 10, "{info}");
    let topics: Vec<&str> = info["channels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["topic"].as_str().unwrap())
        .collect();
    assert_eq!(topics, ["/roadlog/a"], "{info}");
    let said = info["damaged"].to_string();
    assert!(
        said.contains(&format!("conflicting records at byte {at}")),
        "{said}"
    );
    assert!(said.contains("5 later message(s) skipped"), "{said}");

    let out = f.with_file_name("evil.recovered.mcap");
    let r = run(&["recover", "--output", out.to_str().unwrap()], &f);
    assert_eq!(r.code, 3, "{}{}", r.stdout, r.stderr);
    let py = python_check(&out, &["--gnss-optional"]);
    assert_eq!(py["counts"], serde_json::json!({"/roadlog/a": 10}), "{py}");
}

#[test]
fn a_message_on_a_channel_nothing_defines_is_not_blamed_on_a_lost_chunk() {
    let mut recs = schema_record(1, "x");
    recs.extend(channel_record(1, 1, "/roadlog/a", "json"));
    recs.extend(message_record(1, 0, 1_700_000_000_000_000_000, b"{}"));
    recs.extend(message_record(7, 1, 1_700_000_000_001_000_000, b"{}"));
    let f = write_tmp(
        "undefined.mcap",
        &hand_made_mcap(&chunk_record(&recs, 0, 0)),
    );
    let (code, info) = inspected(&f);
    assert_eq!(code, 3, "{info}");
    let said = info["damaged"].to_string();
    assert!(
        said.contains("defined nowhere in the file (channel 7"),
        "{said}"
    );
    assert!(!said.contains("lost chunk"), "{said}");
}

/// `chunks` zstd chunks of `mib` MiB each of identical 31-byte messages (one channel, no
/// payload) — each compresses to a few KB — and 1.2 MB of incompressible padding in a user
/// record, so that the reader's per-chunk limit (64 × the file) admits the chunks: a file of
/// about 1.3 MB that decompresses to hundreds of MB of tiny messages, as in the issue.
fn zstd_bomb(chunks: usize, mib: usize) -> Vec<u8> {
    let mut recs = schema_record(1, "x");
    recs.extend(channel_record(1, 1, "/roadlog/tiny", "json"));
    let one = message_record(1, 0, 1_700_000_000_000_000_000, b"");
    while recs.len() + one.len() <= mib << 20 {
        recs.extend_from_slice(&one);
    }
    let packed = zstd::bulk::compress(&recs, 3).unwrap();
    let mut body = vec![];
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&0u64.to_le_bytes());
    body.extend_from_slice(&(recs.len() as u64).to_le_bytes());
    body.extend_from_slice(&crc32fast::hash(&recs).to_le_bytes());
    body.extend_from_slice(&4u32.to_le_bytes());
    body.extend_from_slice(b"zstd");
    body.extend_from_slice(&(packed.len() as u64).to_le_bytes());
    body.extend_from_slice(&packed);
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let padding: Vec<u8> = (0..1_200_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    let mut data = record(0x80, &padding);
    data.extend(record(0x06, &body).repeat(chunks));
    hand_made_mcap(&data)
}

#[test]
fn inspects_memory_does_not_grow_with_the_decompressed_messages() {
    let bomb = zstd_bomb(12, 60);
    let f = write_tmp("bomb.mcap", &bomb);
    let per_chunk = (60u64 << 20) / 31;
    // Under a 2 GiB address-space limit (the old `inspect` needed ~16 bytes a message).
    let (code, rss, err) =
        common::run_peak_rss_within(&["inspect", f.to_str().unwrap()], Some(2048));
    println!(
        "inspect of a {} KB file of {} M messages: max RSS {} MB",
        bomb.len() / 1000,
        12 * per_chunk / 1_000_000,
        rss / 1024
    );
    assert_eq!(code, 0, "{err}");
    // One 60 MiB chunk decompressed, its compressed bytes and the statistics: not 24 M × 16 B.
    assert!(rss < 200 * 1024, "max RSS {rss} KiB");
    let out = common::bin_within(2048)
        .args(["inspect", "--json", f.to_str().unwrap()])
        .output()
        .unwrap();
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        info["messages"].as_u64().unwrap() >= 12 * (per_chunk - 10),
        "{info}"
    );
}

#[test]
fn a_fifo_named_like_a_recording_is_refused_at_once() {
    let dir = tempfile::tempdir().unwrap();
    let fifo = dir.path().join("x.mcap");
    let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
    // SAFETY: mkfifo(3) on a NUL-terminated path.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
    std::fs::copy(demo_file(), dir.path().join("good.mcap")).unwrap();
    let lake = dir.path().join("lake");
    for args in [
        vec!["inspect".to_string(), fifo.display().to_string()],
        vec!["recover".to_string(), fifo.display().to_string()],
        vec![
            "index".to_string(),
            dir.path().display().to_string(),
            "--out".to_string(),
            lake.display().to_string(),
        ],
    ] {
        let mut child = common::bin()
            .args(&args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let t0 = std::time::Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if t0.elapsed() > std::time::Duration::from_secs(120) {
                child.kill().unwrap();
                panic!("{args:?} hangs on a FIFO");
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        };
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("a FIFO (named pipe), not a regular file"),
            "{args:?}: {err}"
        );
        if args[0] == "index" {
            let so = String::from_utf8_lossy(&out.stdout);
            assert!(
                so.contains("1 recording(s)"),
                "the good file beside it: {so}{err}"
            );
        }
    }
}
