//! A raw u-blox capture in `roadlog import`: one fix per NAV-PVT, in file order. A fix the
//! receiver sent without a valid date and time is placed by its iTOW after the last fix that
//! had one (it keeps no `utc_ns`: the receiver did not vouch for it); before the first timed
//! fix it cannot be placed and is counted as untimed.

use crate::core::decode::ubx::UbxFramer;
use crate::core::decode::ubx_messages::UbxMessage;
use crate::core::event::GnssFix;

/// GPS milliseconds per week (iTOW wraps there).
const WEEK_MS: u64 = 604_800_000;
/// The longest iTOW step an untimed fix is placed across.
const MAX_PLACED_STEP_MS: u64 = 60_000;

#[derive(Debug, Default)]
pub struct UbxImport {
    pub framer: UbxFramer,
    /// The last timed fix: its UTC (ns) and iTOW (ms).
    last: Option<(u64, u64)>,
    pub untimed: u64,
}

impl UbxImport {
    /// The next fix and its log time, or `None` when the bytes pushed are used up.
    pub fn next_fix(&mut self) -> Option<(GnssFix, u64)> {
        loop {
            let UbxMessage::Fix(f) = self.framer.next_message()? else {
                continue;
            };
            let itow = f.extra.get("itow_ms").map(|&v| v as u64);
            if let Some(utc) = f.utc_ns {
                self.last = itow.map(|i| (utc, i));
                return Some((*f, utc));
            }
            let placed = match (self.last, itow) {
                (Some((utc, last)), Some(i)) => {
                    let step = (i + WEEK_MS - last) % WEEK_MS;
                    (step > 0 && step <= MAX_PLACED_STEP_MS).then(|| utc + step * 1_000_000)
                }
                _ => None,
            };
            match placed {
                Some(t) => return Some((*f, t)),
                None => self.untimed += 1,
            }
        }
    }

    /// The capture's counts, for the import summary.
    pub fn summary(&self) -> String {
        let c = &self.framer.counters;
        format!(
            "{} UBX frames ({} NAV-PVT, {} other messages skipped), {} NMEA sentences and {} RTCM3 frames skipped, {} bad checksums, {} untimed fixes, {} bytes skipped",
            c.ubx_frames,
            c.nav_pvt,
            c.ubx_frames - c.nav_pvt,
            c.nmea_sentences,
            c.rtcm3_frames,
            c.crc_failures,
            self.untimed,
            c.bytes_skipped
        )
    }

    /// Frames and fixes that could not be used.
    pub fn malformed(&self) -> u64 {
        let c = &self.framer.counters;
        c.crc_failures + c.nav_pvt_malformed + self.untimed
    }
}
