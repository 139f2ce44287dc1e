//! The MCAP reading path (the damage-tolerant reader under replay, inspect and analyze, and
//! `recover`) on arbitrary bytes: no panic, memory bounded by the input, and whatever is
//! recovered is a valid MCAP file that the `mcap` crate reads back with the same messages.
//!
//! Two inputs per run: the fuzzer's bytes as a file, and the same bytes as edits (offset,
//! xor) of a valid indexed file with several chunks, two channels and a summary — so that
//! footers, summaries, chunk indexes, statistics and redefined records are reached, not only
//! the magic check. On both, a message's channel id always keeps the topic it was first read
//! with: nothing is relabelled.
#![no_main]
use libfuzzer_sys::fuzz_target;
use roadlog_mcap::read::McapFile;
use roadlog_mcap::recover::{RecoverReport, recover_into};
use std::collections::{BTreeMap, HashMap};
use std::io::Cursor;
use std::path::Path;
use std::sync::OnceLock;

/// A valid file: 4 chunks of 2 channels (uncompressed, so edits land in records).
fn seed() -> &'static [u8] {
    static SEED: OnceLock<Vec<u8>> = OnceLock::new();
    SEED.get_or_init(|| {
        let opts = mcap::WriteOptions::new()
            .compression(None)
            .chunk_size(Some(400));
        let mut w = mcap::Writer::with_options(Cursor::new(Vec::new()), opts).expect("writer");
        let s = w.add_schema("x", "jsonschema", b"{}").expect("schema");
        let a = w.add_channel(s, "/a", "json", &BTreeMap::new()).expect("channel");
        let b = w.add_channel(s, "/b", "json", &BTreeMap::new()).expect("channel");
        for i in 0..40u64 {
            let header = mcap::records::MessageHeader {
                channel_id: if i % 3 == 0 { b } else { a },
                sequence: i as u32,
                log_time: 1_000 + i,
                publish_time: 1_000 + i,
            };
            w.write_to_known_channel(&header, b"{}").expect("message");
        }
        w.finish().expect("finish");
        w.into_inner().into_inner()
    })
}

fn check(data: &[u8]) {
    let name = Path::new("fuzz.mcap");
    let Ok(mut r) = McapFile::from_reader(Cursor::new(data), data.len() as u64, name) else {
        return;
    };
    let mut n = 0u64;
    let mut topics: HashMap<u16, String> = HashMap::new();
    while let Some(item) = r.next_item() {
        n += 1;
        if let roadlog_mcap::read::Item::Message(m) = item {
            let t = topics
                .entry(m.channel.id)
                .or_insert_with(|| m.channel.topic.clone());
            assert_eq!(*t, m.channel.topic, "a message was relabelled");
        }
    }
    assert!(n <= data.len() as u64);
    let Ok(mut src) = McapFile::from_reader(Cursor::new(data), data.len() as u64, name) else {
        unreachable!("opened once already");
    };
    let mut report = RecoverReport::new(name, Path::new("out.mcap"));
    let out = recover_into(&mut src, Cursor::new(Vec::new()), &mut report)
        .expect("writing to memory does not fail")
        .into_inner();
    let back = mcap::MessageStream::new(&out)
        .expect("the recovered file opens")
        .map(|m| m.expect("the recovered file reads"))
        .count() as u64;
    assert_eq!(back, report.messages);
}

fuzz_target!(|data: &[u8]| {
    check(data);
    let mut edited = seed().to_vec();
    for e in data.chunks_exact(5) {
        let at = u32::from_le_bytes([e[0], e[1], e[2], e[3]]) as usize % edited.len();
        edited[at] ^= e[4];
    }
    check(&edited);
});
