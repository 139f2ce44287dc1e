//! The `.vbo` parser on arbitrary bytes (Latin-1 or UTF-8): no panic.
#![no_main]
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let v = roadlog_core::decode::vbo::parse(data);
    assert!(v.fixes.len() as u64 + v.malformed_rows == v.rows);
});
