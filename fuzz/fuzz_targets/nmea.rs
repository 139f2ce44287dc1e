//! The NMEA decoder and protocol autodetection on arbitrary bytes: no panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use roadlog_core::decode::gnss::{GnssStream, Protocol};
use roadlog_core::decode::nmea::NmeaDecoder;
use roadlog_core::decode::vbox3i::VboxOptions;

fuzz_target!(|data: &[u8]| {
    let mut d = NmeaDecoder::default();
    for c in data.chunks(7) {
        d.push(c);
        while d.next_fix().is_some() {}
    }
    d.flush();
    while d.next_fix().is_some() {}
    let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
    g.push(data);
    g.flush();
    while g.next_frame().is_some() {}
});
