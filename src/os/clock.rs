//! The one place that reads clocks.
//!
//! Monotonic time is `CLOCK_BOOTTIME` (like `CLOCK_MONOTONIC`, but it keeps counting through
//! suspend, so a box that sleeps with the ignition does not fold two drives together).

use crate::core::time::ClockSample;

/// Monotonic time in ns (CLOCK_BOOTTIME).
pub fn mono_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec we pass; CLOCK_BOOTTIME exists on every
    // Linux since 2.6.39.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_BOOTTIME, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Wall-clock (system) time in ns since the Unix epoch.
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Sample both clocks together (monotonic read on both sides of the wall read, averaged).
/// Wall-clock seconds since the Unix epoch (for dates shown to a user: certificate expiry).
pub fn unix_s() -> i64 {
    (wall_ns() / 1_000_000_000) as i64
}

pub fn sample() -> ClockSample {
    let a = mono_ns();
    let w = wall_ns();
    let b = mono_ns();
    ClockSample {
        mono_ns: a + (b - a) / 2,
        wall_ns: w,
    }
}

/// Sleep (the runtime's pacing; not used by the core).
pub fn sleep_ns(ns: u64) {
    std::thread::sleep(std::time::Duration::from_nanos(ns));
}

/// Sleep for `d`, waking early (within 50 ms) once `stop` is set: a source backing off before
/// a reopen must not hold up a shutdown.
pub fn sleep_unless(d: std::time::Duration, stop: &std::sync::atomic::AtomicBool) {
    let end = std::time::Instant::now() + d;
    while !stop.load(std::sync::atomic::Ordering::Relaxed) {
        let left = end.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            return;
        }
        std::thread::sleep(left.min(std::time::Duration::from_millis(50)));
    }
}
