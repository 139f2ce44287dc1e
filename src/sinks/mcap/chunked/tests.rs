//! The chunked writer read back by the `mcap` crate.

use super::*;

fn write_sample(chunk_size: usize) -> Vec<u8> {
    let mut w = ChunkedWriter::new(Vec::new(), chunk_size, "roadlog/test").unwrap();
    let meta = BTreeMap::from([("k".to_string(), "v".to_string())]);
    w.write_metadata("session", &meta).unwrap();
    let s = w.add_schema("roadlog.X", "jsonschema", b"{}").unwrap();
    let a = w.add_channel(s, "/a", "json", &BTreeMap::new()).unwrap();
    let b = w.add_channel(s, "/b", "json", &meta).unwrap();
    for i in 0..1000u64 {
        let ch = if i % 3 == 0 { b } else { a };
        let h = MessageHeader {
            channel_id: ch,
            sequence: i as u32,
            log_time: 1_000 + i,
            publish_time: 2_000 + i,
        };
        w.write_to_known_channel(&h, format!("{{\"i\":{i}}}").as_bytes())
            .unwrap();
        if i == 500 {
            w.flush().unwrap();
        }
    }
    w.finish().unwrap();
    w.into_inner()
}

#[test]
fn the_mcap_crate_reads_every_message_and_the_summary() {
    for chunk_size in [256, 1 << 20] {
        let bytes = write_sample(chunk_size);
        let msgs: Vec<_> = mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| m.unwrap())
            .collect();
        assert_eq!(msgs.len(), 1000);
        for (i, m) in msgs.iter().enumerate() {
            assert_eq!(m.sequence as usize, i);
            assert_eq!(m.log_time, 1_000 + i as u64);
            assert_eq!(m.publish_time, 2_000 + i as u64);
            assert_eq!(m.channel.topic, if i % 3 == 0 { "/b" } else { "/a" });
            assert_eq!(&*m.data, format!("{{\"i\":{i}}}").as_bytes());
        }
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let stats = summary.stats.clone().unwrap();
        assert_eq!(stats.message_count, 1000);
        assert_eq!(stats.channel_message_counts[&0], 666);
        assert_eq!(stats.channel_message_counts[&1], 334);
        assert_eq!(stats.metadata_count, 1);
        assert!(summary.chunk_indexes.len() >= 2, "flush ends a chunk");
        assert_eq!(stats.chunk_count as usize, summary.chunk_indexes.len());
        // Message indexes lead to the messages, chunk by chunk.
        let mut indexed = 0;
        for ci in &summary.chunk_indexes {
            let idx = summary.read_message_indexes(&bytes, ci).unwrap();
            for entries in idx.values() {
                for e in entries {
                    let m = summary.seek_message(&bytes, ci, e).unwrap();
                    assert_eq!(m.log_time, e.log_time);
                    indexed += 1;
                }
            }
        }
        assert_eq!(indexed, 1000);
    }
}
