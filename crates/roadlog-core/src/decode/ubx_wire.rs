//! The u-blox port's wire pieces that the framer and the message decoder share: the UBX
//! frame (sync, Fletcher-8 checksum, an encoder), the RTCM3 frame (CRC-24Q, an encoder) and
//! the port's counters.

use crc::{CRC_24_LTE_A, Crc};

/// CRC-24Q of RTCM3 (poly 0x864CFB, init 0, not reflected): the catalogue's CRC-24/LTE-A.
pub(crate) const CRC24Q: Crc<u32> = Crc::<u32>::new(&CRC_24_LTE_A);
pub const SYNC: [u8; 2] = [0xB5, 0x62];
pub(crate) const RTCM3_PREAMBLE: u8 = 0xD3;

/// Counters, published on the status channel.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct UbxCounters {
    /// UBX frames with a good checksum, of any class.
    pub ubx_frames: u64,
    pub nav_pvt: u64,
    /// Good UBX frames of other messages (skipped).
    pub ubx_other: u64,
    /// NAV-PVT frames too short to be one (counted, not used).
    pub nav_pvt_malformed: u64,
    /// NAV-PVT claiming a valid date and time that is not a calendar time.
    pub bad_time: u64,
    pub acks: u64,
    pub naks: u64,
    pub crc_failures: u64,
    pub nmea_sentences: u64,
    pub nmea_checksum_errors: u64,
    pub rtcm3_frames: u64,
    pub bytes_skipped: u64,
}

/// Fletcher-8 over `bytes` (class through payload).
pub fn checksum(bytes: &[u8]) -> [u8; 2] {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    [a, b]
}

/// One UBX frame: sync, class, id, length, payload, checksum.
pub fn frame(class: u8, id: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(8 + payload.len());
    f.extend_from_slice(&SYNC);
    f.extend_from_slice(&[class, id]);
    f.extend_from_slice(&(payload.len() as u16).to_le_bytes());
    f.extend_from_slice(payload);
    let ck = checksum(&f[2..]);
    f.extend_from_slice(&ck);
    f
}

/// One RTCM3 frame around `payload` (at most 1023 bytes), for tests and the simulator.
pub fn rtcm3_frame(payload: &[u8]) -> Vec<u8> {
    let len = payload.len().min(1023);
    let mut f = vec![RTCM3_PREAMBLE, (len >> 8) as u8, len as u8];
    f.extend_from_slice(&payload[..len]);
    let crc = CRC24Q.checksum(&f);
    f.extend_from_slice(&crc.to_be_bytes()[1..]);
    f
}
