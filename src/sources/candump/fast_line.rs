//! The common candump line — a classic data frame, `(sec.usec) iface ID#DATA` — read
//! straight from its bytes, without allocating.
//!
//! Why by hand: `socketcan::dump::Reader` takes 0.33–0.45 µs a line on this 2-core machine
//! (`roadlog bench can`: 0.067–0.094 s for 200 000 lines; it validates each line as UTF-8
//! into a `String`, copies the interface name and the data into new allocations), which is
//! half of issue 18's budget of 0.67 µs a frame for parse + decode + record. This reads the
//! one form nearly every log is made of, and gives up (returns `None`) on anything else —
//! remote, CAN FD and error frames, a direction field, spaces, a sign, an ID out of range —
//! which the crate's parser then reads as before. A test checks that on every line this
//! accepts, it gives exactly what the crate gives.

use super::{Logged, Names};
use crate::core::event::CanFrame;

/// Seconds with more digits than this go to the crate (no overflow to check here).
const MAX_SECONDS_DIGITS: usize = 12;

fn hex(b: u8) -> Option<u8> {
    match b {
        b'0'..=b'9' => Some(b - b'0'),
        b'a'..=b'f' => Some(b - b'a' + 10),
        b'A'..=b'F' => Some(b - b'A' + 10),
        _ => None,
    }
}

fn decimal(digits: &[u8]) -> Option<u64> {
    digits.iter().try_fold(0u64, |acc, &b| {
        b.is_ascii_digit().then(|| acc * 10 + u64::from(b - b'0'))
    })
}

/// One line without its newline, when it is a classic data frame with nothing around it.
pub(super) fn data_frame(line: &[u8], names: &mut Names) -> Option<Logged> {
    let rest = line.strip_prefix(b"(")?;
    let close = rest.iter().position(|&b| b == b')')?;
    let (stamp, rest) = (&rest[..close], rest[close + 1..].strip_prefix(b" ")?);
    let dot = stamp.iter().position(|&b| b == b'.')?;
    let (secs, usecs) = (&stamp[..dot], &stamp[dot + 1..]);
    if secs.is_empty() || secs.len() > MAX_SECONDS_DIGITS || usecs.len() != 6 {
        return None;
    }
    let t_us = decimal(secs)? * 1_000_000 + decimal(usecs)?;
    let space = rest.iter().position(|&b| b == b' ')?;
    let (iface, frame) = (&rest[..space], &rest[space + 1..]);
    if iface.is_empty() || !iface.iter().all(|b| b.is_ascii_graphic()) {
        return None;
    }
    let hash = frame.iter().position(|&b| b == b'#')?;
    let (id_hex, data_hex) = (&frame[..hash], &frame[hash + 1..]);
    let extended = match id_hex.len() {
        3 => false,
        8 => true,
        _ => return None,
    };
    let id = id_hex
        .iter()
        .try_fold(0u32, |acc, &b| Some(acc << 4 | u32::from(hex(b)?)))?;
    // Standard IDs above 0x7FF, and any flag bit (error, RTR, EFF) in an extended one, are
    // the crate's to judge.
    if id > if extended { 0x1FFF_FFFF } else { 0x7FF } {
        return None;
    }
    if data_hex.len() % 2 != 0 || data_hex.len() > 16 {
        return None;
    }
    let mut data = [0u8; 8];
    for (i, pair) in data_hex.chunks_exact(2).enumerate() {
        data[i] = hex(pair[0])? << 4 | hex(pair[1])?;
    }
    // Printable ASCII, so valid UTF-8.
    let iface = std::str::from_utf8(iface).ok()?;
    Some(Logged {
        t_ns: t_us * 1000,
        frame: CanFrame::on(names.get(iface), id, extended, &data[..data_hex.len() / 2]),
    })
}
