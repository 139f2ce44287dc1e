//! Sans-IO framer for a u-blox receiver's port: UBX frames, with the NMEA sentences and RTCM3
//! frames a receiver interleaves on the same port counted and skipped.
//!
//! UBX frame: `B5 62`, class, id, length (u16 LE), payload, Fletcher-8 checksum (`CK_A`,
//! `CK_B`) over class..payload. RTCM3: `D3`, 6 zero bits and a 10-bit length, payload,
//! CRC-24Q. NMEA: `$` … `*HH` CR LF.
//!
//! Resynchronisation: bytes before a start byte (`B5`, `$`, `D3`) are skipped and counted. A
//! UBX header with an unknown class or a length over [`MAX_PAYLOAD`] is no frame; a frame
//! whose checksum fails is counted once (a false start inside a failed frame is not counted
//! again) and scanning restarts one byte after its start, so a damaged length never hides the
//! good frame that follows. Nothing is allocated per frame: the buffer is reused.
//!
//! Why not the `ublox` crate (0.10.0): on `pygpsdata-BADCK2.log` (one NAV-SAT with a bad
//! checksum) it returned 24 of the 25 good frames that pyubx2 returns, and one RTCM3 frame in
//! a file that has none (a `D3` byte inside the bad frame, taken without a CRC-24Q check); it
//! also drops garbage without counting it. See ARCHITECTURE.md, "Designs tried and dropped".

use crate::decode::ubx_messages::{self, UbxMessage};
use crate::decode::ubx_wire::{CRC24Q, RTCM3_PREAMBLE};
pub use crate::decode::ubx_wire::{SYNC, UbxCounters, checksum, frame, rtcm3_frame};

/// Longest UBX payload taken as a frame (RXM-RAWX with 255 measurements is 8 176 bytes).
pub const MAX_PAYLOAD: usize = 8192;
/// Longest NMEA sentence looked for (NMEA says 82; u-blox `PUBX` lines run longer).
const MAX_NMEA: usize = 160;

/// The UBX classes a u-blox receiver sends (NAV, RXM, INF, ACK, CFG, UPD, MON, AID, TIM, ESF,
/// MGA, LOG, SEC, HNR, NAV2). A header of another class is no frame.
pub fn known_class(class: u8) -> bool {
    matches!(
        class,
        0x01 | 0x02
            | 0x04
            | 0x05
            | 0x06
            | 0x09
            | 0x0A
            | 0x0B
            | 0x0D
            | 0x10
            | 0x13
            | 0x21
            | 0x27
            | 0x28
            | 0x29
    )
}

/// Push bytes in, take messages out.
#[derive(Debug, Default)]
pub struct UbxFramer {
    buf: Vec<u8>,
    pos: usize,
    /// Stream offset of `buf[0]`.
    base: u64,
    /// Stream offset where the last frame that failed its checksum ends.
    failed_until: u64,
    /// No more bytes will come: an incomplete candidate is no frame.
    at_end: bool,
    pub counters: UbxCounters,
}

/// What the bytes at the scan position are.
enum Found {
    /// Wait for more bytes.
    Wait,
    /// Not a frame: skip one byte.
    Skip,
    /// A whole, checked unit of this many bytes.
    Take(usize, Unit),
}

enum Unit {
    Ubx,
    Nmea,
    Rtcm3,
}

impl UbxFramer {
    /// Append received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        if self.pos > 0 && self.pos >= self.buf.len() / 2 {
            self.buf.drain(..self.pos);
            self.base += self.pos as u64;
            self.pos = 0;
        }
        self.buf.extend_from_slice(bytes);
        self.at_end = false;
    }

    /// End of input: what is still incomplete is not a frame.
    pub fn flush(&mut self) {
        self.at_end = true;
    }

    /// Bytes held that do not yet form a frame.
    pub fn pending(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Drop buffered bytes (after a gap on the link), counting them as skipped.
    pub fn reset(&mut self) {
        self.counters.bytes_skipped += self.pending() as u64;
        self.base += self.buf.len() as u64;
        self.buf.clear();
        self.pos = 0;
    }

    fn skip(&mut self, n: usize) {
        self.counters.bytes_skipped += n as u64;
        self.pos += n;
    }

    /// The next decoded message, or `None` when more bytes are needed. Skipped units (NMEA,
    /// RTCM3, other UBX messages) are counted on the way.
    pub fn next_message(&mut self) -> Option<UbxMessage> {
        loop {
            let avail = &self.buf[self.pos..];
            let Some(start) = avail
                .iter()
                .position(|&b| b == SYNC[0] || b == b'$' || b == RTCM3_PREAMBLE)
            else {
                self.skip(avail.len());
                return None;
            };
            self.skip(start);
            match self.examine() {
                Found::Wait if !self.at_end => return None,
                Found::Wait | Found::Skip => self.skip(1),
                Found::Take(n, unit) => {
                    let at = self.pos;
                    self.pos += n;
                    match unit {
                        Unit::Nmea => self.counters.nmea_sentences += 1,
                        Unit::Rtcm3 => self.counters.rtcm3_frames += 1,
                        Unit::Ubx => {
                            let (class, id) = (self.buf[at + 2], self.buf[at + 3]);
                            let payload = &self.buf[at + 6..at + n - 2];
                            let c = &mut self.counters;
                            c.ubx_frames += 1;
                            if let Some(m) = ubx_messages::decode(class, id, payload, c) {
                                return Some(m);
                            }
                        }
                    }
                }
            }
        }
    }

    /// The unit starting at the scan position (which holds a start byte).
    fn examine(&mut self) -> Found {
        let a = &self.buf[self.pos..];
        match a[0] {
            b'$' => nmea_at(a, &mut self.counters),
            RTCM3_PREAMBLE => rtcm3_at(a),
            _ => match ubx_at(a) {
                Ubx::Found(f) => f,
                Ubx::BadChecksum(total) => {
                    // Counted once, unless it is a false start inside a frame that already
                    // failed.
                    let here = self.base + self.pos as u64;
                    if here >= self.failed_until {
                        self.counters.crc_failures += 1;
                    }
                    self.failed_until = self.failed_until.max(here + total as u64);
                    Found::Skip
                }
            },
        }
    }
}

enum Ubx {
    Found(Found),
    /// A whole frame of this many bytes whose checksum fails.
    BadChecksum(usize),
}

fn ubx_at(a: &[u8]) -> Ubx {
    if a.len() < 2 {
        return Ubx::Found(Found::Wait);
    }
    if a[1] != SYNC[1] {
        return Ubx::Found(Found::Skip);
    }
    if a.len() < 6 {
        return Ubx::Found(Found::Wait);
    }
    let len = u16::from_le_bytes([a[4], a[5]]) as usize;
    if !known_class(a[2]) || len > MAX_PAYLOAD {
        return Ubx::Found(Found::Skip);
    }
    let total = 8 + len;
    if a.len() < total {
        return Ubx::Found(Found::Wait);
    }
    if checksum(&a[2..6 + len]) == [a[6 + len], a[7 + len]] {
        Ubx::Found(Found::Take(total, Unit::Ubx))
    } else {
        Ubx::BadChecksum(total)
    }
}

fn nmea_at(a: &[u8], c: &mut UbxCounters) -> Found {
    let window = &a[..a.len().min(MAX_NMEA)];
    let Some(nl) = window.iter().position(|&b| b == b'\n') else {
        return if a.len() >= MAX_NMEA {
            Found::Skip
        } else {
            Found::Wait
        };
    };
    let line = &a[..nl];
    let line = line.strip_suffix(b"\r").unwrap_or(line);
    let n = line.len();
    if n < 4 || line[n - 3] != b'*' {
        return Found::Skip;
    }
    let body = &line[1..n - 3];
    if body
        .iter()
        .any(|&b| b == b'$' || !(0x20..0x7f).contains(&b))
    {
        return Found::Skip;
    }
    let sum = body.iter().fold(0u8, |s, &b| s ^ b);
    let hex = |b: u8| (b as char).to_digit(16);
    match (hex(line[n - 2]), hex(line[n - 1])) {
        (Some(h), Some(l)) if (h * 16 + l) as u8 == sum => Found::Take(nl + 1, Unit::Nmea),
        (Some(_), Some(_)) => {
            c.nmea_checksum_errors += 1;
            Found::Skip
        }
        _ => Found::Skip,
    }
}

fn rtcm3_at(a: &[u8]) -> Found {
    if a.len() < 3 {
        return Found::Wait;
    }
    if a[1] & 0xFC != 0 {
        return Found::Skip;
    }
    let len = (((a[1] & 0x03) as usize) << 8) | a[2] as usize;
    let total = 3 + len + 3;
    if a.len() < total {
        return Found::Wait;
    }
    let crc = CRC24Q.checksum(&a[..3 + len]);
    let sent = u32::from_be_bytes([0, a[3 + len], a[4 + len], a[5 + len]]);
    if crc == sent {
        Found::Take(total, Unit::Rtcm3)
    } else {
        Found::Skip
    }
}

#[cfg(test)]
#[path = "ubx_tests.rs"]
mod tests;
