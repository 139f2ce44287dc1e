//! One GNSS byte stream, whatever the receiver speaks: `$VBOX3i` binary, u-blox UBX or NMEA
//! 0183, fixed by config or detected (`auto`).
//!
//! Detection feeds the same bytes to the three decoders and commits to the first CRC-checked
//! VBOX frame or checksum-checked UBX NAV-PVT. NMEA wins only after [`NMEA_EPOCHS_TO_COMMIT`]
//! whole epochs with no NAV-PVT among them, because a u-blox that sends both is read as UBX
//! (its NMEA counted): a receiver sends its NAV-PVT within every epoch. Other UBX messages
//! (an ACK to roadlog's set-up, INF text) decide nothing: a u-blox whose fixes come as NMEA
//! only is read as NMEA, as `import` reads such a capture. At 115200 baud VBOX and UBX are
//! decided within the first frame, NMEA within two epochs. Nothing is lost by
//! detecting: the winner has seen every byte.

use crate::decode::frame::GnssFrame;
use crate::decode::nmea::NmeaDecoder;
use crate::decode::ubx::UbxFramer;
use crate::decode::ubx_messages::UbxMessage;
use crate::decode::vbox3i::{VboxFramer, VboxOptions};
use std::collections::{BTreeMap, VecDeque};

/// NMEA epochs decoded, with no NAV-PVT or VBOX frame seen, before `auto` settles on NMEA.
pub const NMEA_EPOCHS_TO_COMMIT: u64 = 2;

/// What a GNSS byte stream speaks (`[gnss] protocol` in the config: auto, vbox3i, ubx, nmea).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Protocol {
    #[default]
    Auto,
    Vbox3i,
    Ubx,
    Nmea,
}

#[derive(Debug)]
pub struct GnssStream {
    mode: Protocol,
    vbox: VboxFramer,
    nmea: NmeaDecoder,
    ubx: UbxFramer,
    pending: VecDeque<GnssFrame>,
    bytes: u64,
    /// Bytes seen when the protocol was decided (auto only).
    pub detected_after_bytes: Option<u64>,
}

impl GnssStream {
    pub fn new(protocol: Protocol, opts: VboxOptions) -> Self {
        Self {
            mode: protocol,
            vbox: VboxFramer::new(opts),
            nmea: NmeaDecoder::default(),
            ubx: UbxFramer::default(),
            pending: VecDeque::new(),
            bytes: 0,
            detected_after_bytes: None,
        }
    }

    /// The protocol in use (`Auto` while still detecting).
    pub fn protocol(&self) -> Protocol {
        self.mode
    }

    pub fn push(&mut self, bytes: &[u8]) {
        self.bytes += bytes.len() as u64;
        match self.mode {
            Protocol::Vbox3i => self.vbox.push(bytes),
            Protocol::Nmea => self.nmea.push(bytes),
            Protocol::Ubx => self.ubx.push(bytes),
            Protocol::Auto => {
                self.vbox.push(bytes);
                self.nmea.push(bytes);
                self.ubx.push(bytes);
                self.detect(false);
            }
        }
    }

    /// Commit to a protocol if the bytes so far tell it (`at_end`: no more bytes will come,
    /// so one NMEA epoch is enough).
    fn detect(&mut self, at_end: bool) {
        while let Some(f) = self.vbox.next_frame() {
            self.pending.push_back(f);
        }
        let mut ubx_frames = VecDeque::new();
        while let Some(m) = self.ubx.next_message() {
            ubx_frames.push_back(m);
        }
        if !self.pending.is_empty() {
            self.mode = Protocol::Vbox3i;
            self.nmea = NmeaDecoder::default();
            self.ubx = UbxFramer::default();
        } else if self.ubx.counters.nav_pvt > 0 {
            self.mode = Protocol::Ubx;
            self.pending
                .extend(ubx_frames.into_iter().filter_map(ubx_frame));
            self.nmea = NmeaDecoder::default();
            self.vbox = VboxFramer::new(VboxOptions::default());
        } else {
            let needed = if at_end { 1 } else { NMEA_EPOCHS_TO_COMMIT };
            if self.nmea.counters.epochs >= needed || (at_end && self.nmea.counters.sentences > 0) {
                self.mode = Protocol::Nmea;
                self.vbox = VboxFramer::new(VboxOptions::default());
                self.ubx = UbxFramer::default();
            }
        }
        if self.mode != Protocol::Auto {
            self.detected_after_bytes = Some(self.bytes);
        }
    }

    /// The next decoded output.
    pub fn next_frame(&mut self) -> Option<GnssFrame> {
        if let Some(f) = self.pending.pop_front() {
            return Some(f);
        }
        match self.mode {
            Protocol::Vbox3i => self.vbox.next_frame(),
            Protocol::Nmea => self.nmea.next_fix().map(|f| GnssFrame::Fix(Box::new(f))),
            Protocol::Ubx => loop {
                let m = self.ubx.next_message()?;
                if let Some(f) = ubx_frame(m) {
                    return Some(f);
                }
            },
            Protocol::Auto => None,
        }
    }

    /// End of input (import): emit what is buffered.
    pub fn flush(&mut self) {
        self.nmea.flush();
        self.ubx.flush();
        if self.mode == Protocol::Auto {
            self.detect(true);
        }
    }

    /// A gap on the link: drop partial frames and sentences.
    pub fn reset(&mut self) {
        self.vbox.reset();
        self.nmea.reset();
        self.ubx.reset();
    }

    /// Bytes the decoder(s) could not use so far (garbage, frames failing their check).
    pub fn skipped_bytes(&self) -> u64 {
        let (v, n, u) = (
            self.vbox.counters.bytes_skipped,
            self.nmea.counters.bytes_skipped,
            self.ubx.counters.bytes_skipped,
        );
        match self.mode {
            Protocol::Vbox3i => v,
            Protocol::Nmea => n,
            Protocol::Ubx => u,
            // All saw the same bytes while detecting.
            Protocol::Auto => v.max(n).max(u),
        }
    }

    /// Counters for the status channel.
    pub fn counters(&self) -> BTreeMap<String, f64> {
        let v = &self.vbox.counters;
        let n = &self.nmea.counters;
        let mut m = BTreeMap::new();
        let mut put = |k: &str, x: u64| {
            m.insert(k.to_string(), x as f64);
        };
        put("bytes", self.bytes);
        match self.mode {
            Protocol::Vbox3i | Protocol::Auto => {
                put("frames", v.frames);
                put("newcan_frames", v.newcan_frames);
                put("crc_failures", v.crc_failures);
                put("reserved_rejected", v.reserved_rejected);
                put("bytes_skipped", v.bytes_skipped);
            }
            Protocol::Ubx => {
                let u = &self.ubx.counters;
                put("frames", u.nav_pvt);
                put("ubx_frames", u.ubx_frames);
                put("ubx_other", u.ubx_other);
                put("crc_failures", u.crc_failures);
                put("malformed", u.nav_pvt_malformed);
                put("bad_time", u.bad_time);
                put("acks", u.acks);
                put("naks", u.naks);
                put("nmea_sentences", u.nmea_sentences);
                put("nmea_checksum_errors", u.nmea_checksum_errors);
                put("rtcm3_frames", u.rtcm3_frames);
                put("bytes_skipped", u.bytes_skipped);
            }
            Protocol::Nmea => {
                put("frames", n.epochs);
                put("sentences", n.sentences);
                put("crc_failures", n.checksum_errors);
                put("parse_errors", n.parse_errors);
                put("unknown_skipped", n.unknown_skipped);
                put("truncated", n.truncated);
                put("leap_seconds", n.leap_seconds);
                put("parser_panics", n.parser_panics);
                put("bytes_skipped", n.bytes_skipped);
            }
        }
        m
    }
}

/// The frame a UBX message gives the stream: fixes; ACK/NAK and MON-VER are for the
/// receiver's set-up and only counted here.
fn ubx_frame(m: UbxMessage) -> Option<GnssFrame> {
    match m {
        UbxMessage::Fix(f) => Some(GnssFrame::Fix(f)),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::vbox3i::encode_frame;
    use crate::event::GnssFix;

    fn vbox_bytes() -> Vec<u8> {
        let fix = GnssFix {
            satellites: Some(9),
            time_of_day_s: Some(100.0),
            latitude_deg: Some(12.97),
            longitude_deg: Some(77.59),
            ..Default::default()
        };
        let mut b = b"\x00\x13noise".to_vec();
        for _ in 0..3 {
            b.extend_from_slice(&encode_frame(0xff, &fix));
        }
        b
    }

    #[test]
    fn detects_vbox_and_keeps_every_frame() {
        let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
        let mut n = 0;
        for c in vbox_bytes().chunks(5) {
            g.push(c);
            while g.next_frame().is_some() {
                n += 1;
            }
        }
        assert_eq!(g.protocol(), Protocol::Vbox3i);
        assert_eq!(n, 3);
        assert!(g.detected_after_bytes.unwrap() < 64);
    }

    #[test]
    fn detects_nmea() {
        let body = "GPRMC,120000.00,A,1258.29,N,07735.67,E,0.0,0.0,010126,,,A";
        let sum = body.bytes().fold(0u8, |a, b| a ^ b);
        let s = format!("garbage\r\n${body}*{sum:02X}\r\n").repeat(2);
        let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
        g.push(s.as_bytes());
        g.flush();
        assert_eq!(g.protocol(), Protocol::Nmea);
        let mut n = 0;
        while g.next_frame().is_some() {
            n += 1;
        }
        assert_eq!(n, 1, "two sentences of the same time are one epoch");
    }

    fn rmc(hms: &str) -> String {
        let body = format!("GPRMC,{hms}.00,A,1258.29,N,07735.67,E,0.0,0.0,010126,,,A");
        let sum = body.bytes().fold(0u8, |a, b| a ^ b);
        format!("${body}*{sum:02X}\r\n")
    }

    #[test]
    fn a_ublox_sending_nmea_before_its_ubx_is_read_as_ubx() {
        use crate::decode::ubx_messages::NavPvt;
        let mut s = Vec::new();
        for k in 0..3u32 {
            s.extend(rmc(&format!("1200{k:02}")).bytes());
            let f = GnssFix {
                utc_ns: Some(1_767_268_800_000_000_000 + k as u64 * 1_000_000_000),
                latitude_deg: Some(12.97),
                longitude_deg: Some(77.59),
                speed_mps: Some(3.0),
                ..Default::default()
            };
            s.extend(NavPvt::from_fix(&f, k * 1000).frame());
        }
        let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
        let mut n = 0;
        for c in s.chunks(16) {
            g.push(c);
            while let Some(GnssFrame::Fix(f)) = g.next_frame() {
                assert_eq!(f.protocol, "ubx");
                n += 1;
            }
        }
        assert_eq!(g.protocol(), Protocol::Ubx);
        assert_eq!(n, 3, "every NAV-PVT, the first included");
        assert_eq!(g.counters()["nmea_sentences"], 3.0);
    }

    #[test]
    fn plain_nmea_is_decided_after_two_epochs_and_loses_none() {
        let s: String = (0..5).map(|k| rmc(&format!("1200{k:02}"))).collect();
        let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
        let mut n = 0;
        for c in s.as_bytes().chunks(10) {
            g.push(c);
            while g.next_frame().is_some() {
                n += 1;
            }
        }
        assert_eq!(g.protocol(), Protocol::Nmea);
        g.flush();
        while g.next_frame().is_some() {
            n += 1;
        }
        assert_eq!(n, 5);
    }

    #[test]
    fn ubx_answers_without_nav_pvt_leave_nmea_fixes_read_as_nmea() {
        use crate::decode::ubx::frame;
        let mut s = frame(0x05, 0x01, &[0x06, 0x8A]); // ACK-ACK of a set-up
        for k in 0..4 {
            s.extend(rmc(&format!("1200{k:02}")).bytes());
        }
        let mut g = GnssStream::new(Protocol::Auto, VboxOptions::default());
        let mut n = 0;
        g.push(&s);
        g.flush();
        while g.next_frame().is_some() {
            n += 1;
        }
        assert_eq!(g.protocol(), Protocol::Nmea);
        assert_eq!(n, 4);
    }
}
