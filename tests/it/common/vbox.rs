//! One `$VBOX3i` frame builder for every test that feeds a VBOX: a fix at a UTC time (its
//! time of day, as the logger sends it), then what it carries, then its bytes.
//!
//! `VboxFrame::now().position(12.97, 77.59).speed(8.0).bytes()`

#![allow(dead_code)]

use roadlog::core::decode::vbox3i::encode_frame;
use roadlog::core::event::GnssFix;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A nanosecond day.
const DAY_NS: u64 = 86_400_000_000_000;

/// The fix a frame carries; every field `None` until set, but the time and 10 satellites.
#[derive(Debug, Clone)]
pub struct VboxFrame(pub GnssFix);

impl VboxFrame {
    /// A fix at `utc_ns` (ns since the epoch) with 10 satellites.
    pub fn at_utc_ns(utc_ns: u64) -> Self {
        VboxFrame(GnssFix {
            satellites: Some(10),
            time_of_day_s: Some((utc_ns % DAY_NS) as f64 / 1e9),
            ..Default::default()
        })
    }

    /// A fix at `seconds` into the UTC day, with 10 satellites.
    pub fn at_time_of_day(seconds: f64) -> Self {
        VboxFrame(GnssFix {
            satellites: Some(10),
            time_of_day_s: Some(seconds),
            ..Default::default()
        })
    }

    /// A fix at the wall clock's time.
    pub fn now() -> Self {
        Self::at_utc_ns(wall_ns())
    }

    /// A fix `behind` the wall clock.
    pub fn behind(behind: Duration) -> Self {
        Self::at_utc_ns(wall_ns().saturating_sub(behind.as_nanos() as u64))
    }

    /// Satellites in use (0: no solution, what a VBOX sends under a bridge).
    pub fn satellites(mut self, n: u32) -> Self {
        self.0.satellites = Some(n);
        self
    }

    pub fn position(mut self, latitude_deg: f64, longitude_deg: f64) -> Self {
        self.0.latitude_deg = Some(latitude_deg);
        self.0.longitude_deg = Some(longitude_deg);
        self
    }

    pub fn speed(mut self, mps: f64) -> Self {
        self.0.speed_mps = Some(mps);
        self
    }

    pub fn heading(mut self, deg: f64) -> Self {
        self.0.heading_deg = Some(deg);
        self
    }

    pub fn height(mut self, m: f64) -> Self {
        self.0.height_m = Some(m);
        self
    }

    /// The frame's bytes (every standard channel of the mask `0xff`).
    pub fn bytes(&self) -> Vec<u8> {
        encode_frame(0xff, &self.0)
    }
}

/// ns since the epoch, now.
pub fn wall_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}
