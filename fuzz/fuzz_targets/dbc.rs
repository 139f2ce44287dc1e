//! DBC decoding: arbitrary frames through the built-in dyno DBC, and arbitrary DBC text
//! through the loader: no panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
/// The DBC the daemon builds in (`roadlog::config::BUILTIN_DYNO_DBC`).
const BUILTIN_DYNO_DBC: &str = include_str!("../../config/dyno.dbc");
use roadlog_core::decode::dbc::DbcDecoder;

fuzz_target!(|data: &[u8]| {
    if let Ok(d) = DbcDecoder::from_text(BUILTIN_DYNO_DBC)
        && data.len() >= 4
    {
        let id = u32::from_le_bytes([data[0], data[1], data[2], data[3]]);
        let _ = d.decode(id & 0x7ff, false, &data[4..]);
        let _ = d.decode(0x120 + (id & 1), false, &data[4..]);
    }
    if let Ok(text) = std::str::from_utf8(data)
        && let Ok(d) = DbcDecoder::from_text(text)
    {
        let _ = d.decode(1, false, &[0xff; 8]);
    }
});
