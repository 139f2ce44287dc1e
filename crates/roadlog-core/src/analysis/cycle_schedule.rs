//! A micro-trip's 1 Hz speeds as a dyno driver can follow them (every drive-cycle output:
//! `export --format cycle-csv|fastsim-csv`, `cycle build`, the lake's tables).
//!
//! Below the idle threshold the vehicle stands: exactly 0. A micro-trip cut by the start or
//! the end of its recording (a SIGINT, a full disk, a file that begins on the move) does not
//! start or end at rest; it was forced to rest in one second before (14.18 → 0 km/h,
//! −3.94 m/s²). Now it is begun from rest and ended to rest on a ramp of
//! [`TRUNCATED_RAMP_MPS2`] (a moderate service brake, well inside a three-wheeler's braking
//! envelope), and counted. Then no step exceeds the acceleration or deceleration limit
//! (`[cycle] max_accel_mps2`, `max_decel_mps2`, 3.0 m/s² by default): speeds are lowered,
//! never raised, by a forward pass for acceleration and a backward one for deceleration, with
//! a margin of the CSV's 0.01 km/h rounding so the written file keeps the limit too.

use serde::{Deserialize, Serialize};

/// The default acceleration and deceleration limit of a schedule (m/s²).
pub const DEFAULT_LIMIT_MPS2: f64 = 3.0;
/// The ramp that begins or ends a truncated micro-trip (m/s²; at most the limit).
pub const TRUNCATED_RAMP_MPS2: f64 = 1.5;
/// The cycle CSV's resolution (0.01 km/h) in m/s: the limits keep this margin.
const CSV_STEP_MPS: f64 = 0.01 / 3.6;

/// How steep a schedule may be.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScheduleLimits {
    pub max_accel_mps2: f64,
    pub max_decel_mps2: f64,
}

impl Default for ScheduleLimits {
    fn default() -> Self {
        Self {
            max_accel_mps2: DEFAULT_LIMIT_MPS2,
            max_decel_mps2: DEFAULT_LIMIT_MPS2,
        }
    }
}

/// A schedule and what was done to make it followable.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Scheduled {
    pub speeds: Vec<f64>,
    /// The trip began on the move (faster than one ramp step): a ramp from rest was put
    /// before it.
    pub ramped_start: bool,
    /// The trip ended on the move (faster than one ramp step): a ramp to rest was put
    /// after it. A trip whose last whole second moves slower gets one second at rest.
    pub ramped_end: bool,
    /// Seconds lowered to keep the limits.
    pub limited_s: usize,
}

/// `speeds` (m/s at 1 Hz) as a followable schedule.
pub fn schedule_trip(speeds: impl IntoIterator<Item = f64>, limits: &ScheduleLimits) -> Scheduled {
    let idle = super::cycle::IDLE_KMH / 3.6;
    let at_rest = |x: f64| if x < idle || !x.is_finite() { 0.0 } else { x };
    let mut v: Vec<f64> = speeds.into_iter().map(at_rest).collect();
    let mut out = Scheduled::default();
    if v.is_empty() {
        return out;
    }
    let up = TRUNCATED_RAMP_MPS2.min(limits.max_accel_mps2).max(0.1);
    let down = TRUNCATED_RAMP_MPS2.min(limits.max_decel_mps2).max(0.1);
    // Ramps of equal steps no steeper than `up`/`down`, not zeroed below idle: they are
    // made, not measured.
    if v[0] > 0.0 {
        let first = v[0];
        let n = (first / up).ceil().max(1.0) as usize;
        let ramp: Vec<f64> = (0..n).map(|k| first * k as f64 / n as f64).collect();
        v.splice(0..0, ramp);
        // Within one step of rest it is an ordinary start (the second before it stood).
        out.ramped_start = first > up;
    }
    if let Some(&last) = v.last()
        && last > 0.0
    {
        let n = (last / down).ceil().max(1.0) as usize;
        v.extend((1..=n).map(|k| last * (n - k) as f64 / n as f64));
        // Within one step of rest it is an ordinary stop that falls just after the trip's
        // last whole second; only a trip cut on the move needs a ramp.
        out.ramped_end = last > down;
    }
    let a = (limits.max_accel_mps2 - CSV_STEP_MPS).max(0.01);
    let d = (limits.max_decel_mps2 - CSV_STEP_MPS).max(0.01);
    let mut changed = vec![false; v.len()];
    for i in 1..v.len() {
        if v[i] > v[i - 1] + a {
            v[i] = v[i - 1] + a;
            changed[i] = true;
        }
    }
    for i in (0..v.len().saturating_sub(1)).rev() {
        if v[i] > v[i + 1] + d {
            v[i] = v[i + 1] + d;
            changed[i] = true;
        }
    }
    out.limited_s = changed.iter().filter(|c| **c).count();
    out.speeds = v;
    out
}

/// [`schedule_trip`]'s speeds alone.
pub fn schedule(speeds: impl IntoIterator<Item = f64>, limits: &ScheduleLimits) -> Vec<f64> {
    schedule_trip(speeds, limits).speeds
}

/// The steepest step of a 1 Hz trace (m/s²): (largest rise, largest fall).
pub fn steepest(v: &[f64]) -> (f64, f64) {
    v.windows(2).fold((0.0f64, 0.0f64), |(up, down), w| {
        (up.max(w[1] - w[0]), down.max(w[0] - w[1]))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_trip_cut_by_the_end_of_its_recording_is_braked_not_dropped_to_rest() {
        let kmh = [0.0, 0.0, 5.0, 10.0, 14.0, 16.24, 14.18];
        let s = schedule_trip(kmh.map(|k| k / 3.6), &ScheduleLimits::default());
        assert!(s.ramped_end && !s.ramped_start);
        assert_eq!(*s.speeds.last().unwrap(), 0.0);
        let (up, down) = steepest(&s.speeds);
        assert!(
            up <= 3.0 && down <= TRUNCATED_RAMP_MPS2 + 1e-9,
            "{up} {down}"
        );
        // The recorded seconds are kept as they were.
        assert!((s.speeds[6] - 14.18 / 3.6).abs() < 1e-12);
    }

    #[test]
    fn a_trip_that_begins_on_the_move_starts_from_rest() {
        let s = schedule_trip([8.0, 8.0, 6.0, 2.0, 0.0], &ScheduleLimits::default());
        assert!(s.ramped_start && !s.ramped_end);
        assert_eq!(s.speeds[0], 0.0);
        let (up, down) = steepest(&s.speeds);
        assert!(
            up <= 1.5 + 1e-9 && down <= 3.0,
            "{up} {down} {:?}",
            s.speeds
        );
    }

    #[test]
    fn no_step_exceeds_the_limits_and_speeds_are_only_lowered() {
        let raw = [0.0, 0.0, 6.0, 6.0, 12.0, 3.0, 3.0, 0.0];
        let lim = ScheduleLimits {
            max_accel_mps2: 2.0,
            max_decel_mps2: 2.5,
        };
        let s = schedule_trip(raw, &lim);
        let (up, down) = steepest(&s.speeds);
        assert!(up <= 2.0 - CSV_STEP_MPS + 1e-9 && down <= 2.5 - CSV_STEP_MPS + 1e-9);
        for (a, b) in s.speeds.iter().zip(raw) {
            assert!(*a <= b + 1e-12);
        }
        assert!(s.limited_s > 0);
        // Already followable: unchanged.
        let calm = [0.0, 1.0, 2.0, 2.0, 1.0, 0.0];
        assert_eq!(schedule(calm, &ScheduleLimits::default()), calm);
        // An ordinary stop just after the last whole second: one second at rest, no ramp.
        let s = schedule_trip([0.0, 1.0, 2.0, 0.8], &ScheduleLimits::default());
        assert_eq!(s.speeds, [0.0, 1.0, 2.0, 0.8, 0.0]);
        assert!(!s.ramped_end);
    }
}
