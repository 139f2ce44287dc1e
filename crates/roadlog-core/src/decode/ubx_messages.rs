//! The UBX messages roadlog reads — NAV-PVT (the fix), ACK-ACK/ACK-NAK (answers to its set-up)
//! and MON-VER (the protocol version) — and the NAV-PVT encoder the simulator and tests use.
//!
//! NAV-PVT (class 0x01, id 0x07; 92 bytes from protocol 15, 84 before) maps to a [`GnssFix`]:
//! * time: `utc_ns` and `time_of_day_s` only when the receiver flags both date and time valid
//!   (`valid` bits 0 and 1), so a fix without them never anchors the time base; `nano` may be
//!   negative and is applied signed;
//! * position: latitude/longitude (1e-7°) and height above mean sea level (`hMSL`) unless
//!   `flags3.invalidLlh`; the ellipsoid height is `extra.height_ellipsoid_m`;
//! * speed: ground speed `gSpeed`, heading of motion, vertical velocity = −`velD`;
//! * `fix_valid` = `gnssFixOK` with a 2D, 3D or GNSS+DR fix; a fix with a large `hAcc` is
//!   recorded as it is (a standalone receiver's metres are normal);
//! * accuracies (`hAcc`, `vAcc`, `sAcc`, `headAcc`), `pDOP`, fix type and `numSV` in their own
//!   fields; iTOW, tAcc, nano, the flag bytes and the NED velocities in `extra`.

use crate::decode::ubx_wire::{UbxCounters, frame};
use crate::event::GnssFix;
use chrono::NaiveDate;

pub const CLASS_NAV: u8 = 0x01;
pub const ID_NAV_PVT: u8 = 0x07;
pub const CLASS_ACK: u8 = 0x05;
pub const CLASS_MON: u8 = 0x0A;
pub const ID_MON_VER: u8 = 0x04;
/// NAV-PVT payload length from protocol 15 (M8 and later); u-blox 7 sent 84 bytes.
pub const NAV_PVT_LEN: usize = 92;
const NAV_PVT_MIN_LEN: usize = 84;

/// A UBX message roadlog uses.
#[derive(Debug, Clone, PartialEq)]
pub enum UbxMessage {
    Fix(Box<GnssFix>),
    /// ACK-ACK for the message (class, id).
    Ack {
        class: u8,
        id: u8,
    },
    /// ACK-NAK for the message (class, id).
    Nak {
        class: u8,
        id: u8,
    },
    /// MON-VER: the protocol version ×100 (27.11 → 2711), when its extensions give one.
    Version {
        protocol_x100: Option<u32>,
    },
}

/// The message a good frame holds, or `None` for a message that is only counted.
pub fn decode(class: u8, id: u8, p: &[u8], c: &mut UbxCounters) -> Option<UbxMessage> {
    match (class, id) {
        (CLASS_NAV, ID_NAV_PVT) => {
            let Some(pvt) = NavPvt::parse(p) else {
                c.nav_pvt_malformed += 1;
                return None;
            };
            c.nav_pvt += 1;
            let fix = pvt.to_fix();
            if pvt.valid & 0x03 == 0x03 && fix.utc_ns.is_none() {
                c.bad_time += 1;
            }
            Some(UbxMessage::Fix(Box::new(fix)))
        }
        (CLASS_ACK, ack) if ack <= 0x01 && p.len() == 2 => {
            let (class, id) = (p[0], p[1]);
            Some(if ack == 0x01 {
                c.acks += 1;
                UbxMessage::Ack { class, id }
            } else {
                c.naks += 1;
                UbxMessage::Nak { class, id }
            })
        }
        (CLASS_MON, ID_MON_VER) if p.len() >= 40 => Some(UbxMessage::Version {
            protocol_x100: protocol_version(p),
        }),
        _ => {
            c.ubx_other += 1;
            None
        }
    }
}

/// `PROTVER=27.11` (or `PROTVER 18.00`) among MON-VER's 30-byte extension strings.
fn protocol_version(p: &[u8]) -> Option<u32> {
    p[40..].chunks(30).find_map(|ext| {
        let text = ext.split(|&b| b == 0).next()?;
        let text = std::str::from_utf8(text).ok()?;
        let v = text
            .strip_prefix("PROTVER=")
            .or_else(|| text.strip_prefix("PROTVER "))?;
        let (major, minor) = v.trim().split_once('.').unwrap_or((v.trim(), "0"));
        let major: u32 = major.parse().ok()?;
        let minor: u32 = minor.get(..2.min(minor.len()))?.parse().ok()?;
        major.checked_mul(100)?.checked_add(minor)
    })
}

/// NAV-PVT's fields as sent (units of the wire).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct NavPvt {
    pub itow_ms: u32,
    pub year: u16,
    pub month: u8,
    pub day: u8,
    pub hour: u8,
    pub min: u8,
    pub sec: u8,
    pub valid: u8,
    pub t_acc_ns: u32,
    pub nano_ns: i32,
    pub fix_type: u8,
    pub flags: u8,
    pub flags2: u8,
    pub num_sv: u8,
    pub lon_e7: i32,
    pub lat_e7: i32,
    pub height_mm: i32,
    pub h_msl_mm: i32,
    pub h_acc_mm: u32,
    pub v_acc_mm: u32,
    pub vel_n_mmps: i32,
    pub vel_e_mmps: i32,
    pub vel_d_mmps: i32,
    pub g_speed_mmps: i32,
    pub head_mot_e5: i32,
    pub s_acc_mmps: u32,
    pub head_acc_e5: u32,
    pub p_dop_e2: u16,
    pub flags3: u16,
    pub head_veh_e5: i32,
}

impl NavPvt {
    /// The fields of a NAV-PVT payload, or `None` if it is too short to be one.
    pub fn parse(p: &[u8]) -> Option<Self> {
        if p.len() < NAV_PVT_MIN_LEN {
            return None;
        }
        let u4 = |o: usize| u32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]);
        let i4 = |o: usize| u4(o) as i32;
        let u2 = |o: usize| u16::from_le_bytes([p[o], p[o + 1]]);
        Some(Self {
            itow_ms: u4(0),
            year: u2(4),
            month: p[6],
            day: p[7],
            hour: p[8],
            min: p[9],
            sec: p[10],
            valid: p[11],
            t_acc_ns: u4(12),
            nano_ns: i4(16),
            fix_type: p[20],
            flags: p[21],
            flags2: p[22],
            num_sv: p[23],
            lon_e7: i4(24),
            lat_e7: i4(28),
            height_mm: i4(32),
            h_msl_mm: i4(36),
            h_acc_mm: u4(40),
            v_acc_mm: u4(44),
            vel_n_mmps: i4(48),
            vel_e_mmps: i4(52),
            vel_d_mmps: i4(56),
            g_speed_mmps: i4(60),
            head_mot_e5: i4(64),
            s_acc_mmps: u4(68),
            head_acc_e5: u4(72),
            p_dop_e2: u2(76),
            flags3: u2(78),
            head_veh_e5: if p.len() >= 88 { i4(84) } else { 0 },
        })
    }

    /// The 92-byte payload.
    pub fn payload(&self) -> [u8; NAV_PVT_LEN] {
        let mut p = [0u8; NAV_PVT_LEN];
        let mut put = |o: usize, b: &[u8]| p[o..o + b.len()].copy_from_slice(b);
        put(0, &self.itow_ms.to_le_bytes());
        put(4, &self.year.to_le_bytes());
        put(
            6,
            &[
                self.month, self.day, self.hour, self.min, self.sec, self.valid,
            ],
        );
        put(12, &self.t_acc_ns.to_le_bytes());
        put(16, &self.nano_ns.to_le_bytes());
        put(20, &[self.fix_type, self.flags, self.flags2, self.num_sv]);
        for (o, v) in [
            (24, self.lon_e7),
            (28, self.lat_e7),
            (32, self.height_mm),
            (36, self.h_msl_mm),
            (48, self.vel_n_mmps),
            (52, self.vel_e_mmps),
            (56, self.vel_d_mmps),
            (60, self.g_speed_mmps),
            (64, self.head_mot_e5),
            (84, self.head_veh_e5),
        ] {
            put(o, &v.to_le_bytes());
        }
        for (o, v) in [
            (40, self.h_acc_mm),
            (44, self.v_acc_mm),
            (68, self.s_acc_mmps),
            (72, self.head_acc_e5),
        ] {
            put(o, &v.to_le_bytes());
        }
        put(76, &self.p_dop_e2.to_le_bytes());
        put(78, &self.flags3.to_le_bytes());
        p
    }

    /// The whole UBX frame.
    pub fn frame(&self) -> Vec<u8> {
        frame(CLASS_NAV, ID_NAV_PVT, &self.payload())
    }

    /// UTC in ns since the epoch, when date and time are flagged valid and form a calendar
    /// time of the GNSS era (years 1980–2200; `sec` 60 is a leap second; `nano` is signed).
    pub fn utc_ns(&self) -> Option<u64> {
        if self.valid & 0x03 != 0x03
            || !(1980..=2200).contains(&self.year)
            || self.hour > 23
            || self.min > 59
            || self.sec > 60
            || self.nano_ns.unsigned_abs() > 1_000_000_000
        {
            return None;
        }
        let date = NaiveDate::from_ymd_opt(self.year as i32, self.month as u32, self.day as u32)?;
        let days = date.signed_duration_since(NaiveDate::from_ymd_opt(1970, 1, 1)?);
        let secs = days.num_days() * 86_400
            + self.hour as i64 * 3600
            + self.min as i64 * 60
            + self.sec as i64;
        u64::try_from(secs * 1_000_000_000 + self.nano_ns as i64).ok()
    }

    /// The fix roadlog records (see the module doc for the mapping).
    pub fn to_fix(&self) -> GnssFix {
        let utc = self.utc_ns();
        let position = self.flags3 & 0x01 == 0;
        let mm = |v: i32| v as f64 / 1e3;
        let mut extra = std::collections::BTreeMap::new();
        for (k, v) in [
            ("itow_ms", self.itow_ms as f64),
            ("time_accuracy_ns", self.t_acc_ns as f64),
            ("nano_ns", self.nano_ns as f64),
            ("valid_flags", self.valid as f64),
            ("fix_flags", self.flags as f64),
            ("fix_flags2", self.flags2 as f64),
            ("fix_flags3", self.flags3 as f64),
            ("velocity_north_mps", mm(self.vel_n_mmps)),
            ("velocity_east_mps", mm(self.vel_e_mmps)),
        ] {
            extra.insert(k.to_string(), v);
        }
        if position {
            extra.insert("height_ellipsoid_m".into(), mm(self.height_mm));
        }
        GnssFix {
            protocol: "ubx".into(),
            time_of_day_s: utc.map(|u| (u % 86_400_000_000_000) as f64 / 1e9),
            utc_ns: utc,
            satellites: Some(self.num_sv as u32),
            dgps: Some(self.flags & 0x02 != 0),
            latitude_deg: position.then_some(self.lat_e7 as f64 / 1e7),
            longitude_deg: position.then_some(self.lon_e7 as f64 / 1e7),
            height_m: position.then_some(mm(self.h_msl_mm)),
            speed_mps: Some(mm(self.g_speed_mmps)),
            heading_deg: Some(self.head_mot_e5 as f64 / 1e5),
            vertical_velocity_mps: Some(-mm(self.vel_d_mmps)),
            fix_valid: Some(self.flags & 0x01 != 0 && matches!(self.fix_type, 2..=4)),
            fix_type: Some(self.fix_type as u32),
            horizontal_accuracy_m: Some(self.h_acc_mm as f64 / 1e3),
            vertical_accuracy_m: Some(self.v_acc_mm as f64 / 1e3),
            speed_accuracy_mps: Some(self.s_acc_mmps as f64 / 1e3),
            heading_accuracy_deg: Some(self.head_acc_e5 as f64 / 1e5),
            pdop: Some(self.p_dop_e2 as f64 / 100.0),
            extra,
            ..Default::default()
        }
    }

    /// A NAV-PVT for a fix (the simulator's receiver): a valid 3D fix with the fix's time,
    /// position, speed and accuracies (defaults where the fix has none).
    pub fn from_fix(f: &GnssFix, itow_ms: u32) -> Self {
        use chrono::{Datelike, Timelike};
        let utc = f.utc_ns.unwrap_or(0);
        let t = chrono::DateTime::from_timestamp_nanos(utc as i64).naive_utc();
        let heading = f.heading_deg.unwrap_or(0.0);
        let speed = f.speed_mps.unwrap_or(0.0);
        let round = |x: f64| x.round() as i32;
        let (north, east) = (
            speed * heading.to_radians().cos(),
            speed * heading.to_radians().sin(),
        );
        Self {
            itow_ms,
            year: t.year() as u16,
            month: t.month() as u8,
            day: t.day() as u8,
            hour: t.hour() as u8,
            min: t.minute() as u8,
            sec: t.second() as u8,
            valid: if f.utc_ns.is_some() { 0x07 } else { 0 },
            t_acc_ns: 20,
            nano_ns: t.nanosecond().min(999_999_999) as i32,
            fix_type: 3,
            flags: 0x01,
            flags2: 0xE0,
            num_sv: f.satellites.unwrap_or(12).min(255) as u8,
            lon_e7: round(f.longitude_deg.unwrap_or(0.0) * 1e7),
            lat_e7: round(f.latitude_deg.unwrap_or(0.0) * 1e7),
            height_mm: round(f.height_m.unwrap_or(0.0) * 1e3 + 47_000.0),
            h_msl_mm: round(f.height_m.unwrap_or(0.0) * 1e3),
            h_acc_mm: (f.horizontal_accuracy_m.unwrap_or(1.5) * 1e3).round() as u32,
            v_acc_mm: (f.vertical_accuracy_m.unwrap_or(2.5) * 1e3).round() as u32,
            vel_n_mmps: round(north * 1e3),
            vel_e_mmps: round(east * 1e3),
            vel_d_mmps: round(-f.vertical_velocity_mps.unwrap_or(0.0) * 1e3),
            g_speed_mmps: round(speed * 1e3),
            head_mot_e5: round(heading * 1e5),
            s_acc_mmps: (f.speed_accuracy_mps.unwrap_or(0.1) * 1e3).round() as u32,
            head_acc_e5: (f.heading_accuracy_deg.unwrap_or(0.5) * 1e5).round() as u32,
            p_dop_e2: (f.pdop.unwrap_or(1.2) * 100.0).round() as u16,
            flags3: 0,
            head_veh_e5: 0,
        }
    }
}
