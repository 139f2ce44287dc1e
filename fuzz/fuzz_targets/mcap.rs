//! The MCAP reading path (the damage-tolerant reader under replay, inspect and analyze, and
//! `recover`) on arbitrary bytes: no panic, memory bounded by the input, and whatever is
//! recovered is a valid MCAP file that the `mcap` crate reads back with the same messages.
#![no_main]
use libfuzzer_sys::fuzz_target;
use roadlog_mcap::read::McapFile;
use roadlog_mcap::recover::{RecoverReport, recover_into};
use std::io::Cursor;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let name = Path::new("fuzz.mcap");
    let Ok(mut r) = McapFile::from_reader(Cursor::new(data), data.len() as u64, name) else {
        return;
    };
    let mut n = 0u64;
    while r.next_item().is_some() {
        n += 1;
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
});
