//! The UBX framer and NAV-PVT decoding on arbitrary bytes: no panic, and the same messages
//! and counters whether the bytes come whole or in chunks of any size (the first byte picks
//! the chunk size), with every byte either used or counted as skipped.
#![no_main]
use libfuzzer_sys::fuzz_target;
use roadlog_core::decode::gnss::{GnssStream, Protocol};
use roadlog_core::decode::ubx::UbxFramer;
use roadlog_core::decode::vbox3i::VboxOptions;

fn decode(data: &[u8], chunk: usize) -> (Vec<String>, UbxFramer) {
    let mut f = UbxFramer::default();
    let mut out = vec![];
    for c in data.chunks(chunk.max(1)) {
        f.push(c);
        while let Some(m) = f.next_message() {
            out.push(format!("{m:?}"));
        }
    }
    f.flush();
    while let Some(m) = f.next_message() {
        out.push(format!("{m:?}"));
    }
    (out, f)
}

fuzz_target!(|data: &[u8]| {
    let Some((&first, rest)) = data.split_first() else {
        return;
    };
    let (whole, a) = decode(rest, rest.len());
    let (chunked, b) = decode(rest, first as usize % 17 + 1);
    assert_eq!(whole, chunked);
    assert_eq!(a.counters, b.counters);
    assert_eq!(a.pending(), 0);
    let mut g = GnssStream::new(Protocol::Ubx, VboxOptions::default());
    g.push(rest);
    g.flush();
    while g.next_frame().is_some() {}
});
