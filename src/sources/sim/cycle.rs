//! The built-in urban drive cycle: eight micro-trips with the durations and distances of the
//! study's Table 1 (Bengaluru, auto rickshaw), speed capped at the study's 57.9 km/h maximum.
//!
//! Each micro-trip is an idle period followed by one stop-to-stop drive: a random sequence of
//! target speeds followed with limited acceleration, ending in a stop, scaled (bisection) so
//! that its distance equals Table 1's. Speeds stay above 1.5 m/s while driving, so an analysis
//! that splits at stops (< 1 km/h) finds exactly these eight micro-trips.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub struct MicroTripSpec {
    pub route: &'static str,
    pub duration_s: f64,
    pub distance_m: f64,
}

/// The study's Table 1.
pub const TABLE_1: [MicroTripSpec; 8] = [
    MicroTripSpec {
        route: "PESU-Nayandahalli Flyover",
        duration_s: 205.0,
        distance_m: 731.64,
    },
    MicroTripSpec {
        route: "Nagarbhavi-Summanahalli",
        duration_s: 332.0,
        distance_m: 745.3,
    },
    MicroTripSpec {
        route: "Summanahalli-Goraguntepalya",
        duration_s: 576.0,
        distance_m: 5133.2,
    },
    MicroTripSpec {
        route: "Goraguntepalya-Yeshwanthpur",
        duration_s: 568.0,
        distance_m: 1968.9,
    },
    MicroTripSpec {
        route: "Yeshwantpur-Malleshwaram",
        duration_s: 821.0,
        distance_m: 5678.3,
    },
    MicroTripSpec {
        route: "Malleshwaram-Majestic",
        duration_s: 602.0,
        distance_m: 3074.1,
    },
    MicroTripSpec {
        route: "Majestic-Chamrajpet",
        duration_s: 671.0,
        distance_m: 2331.4,
    },
    MicroTripSpec {
        route: "Chamrajpet-PESU",
        duration_s: 1077.0,
        distance_m: 5724.6,
    },
];

/// The study's maximum speed, 57.9 km/h.
pub const MAX_SPEED_MPS: f64 = 57.9 / 3.6;
/// Profile sample period.
pub const DT: f64 = 0.1;
const ACCEL: f64 = 1.0;
const DECEL: f64 = 1.3;
const MIN_DRIVE_MPS: f64 = 1.5;

/// One micro-trip's speed trace at 10 Hz (first sample at its start, last is a stop).
pub struct MicroTripProfile {
    pub route: &'static str,
    pub speeds: Vec<f64>,
}

fn profile(idle_s: f64, duration_s: f64, targets: &[(f64, f64)], k: f64) -> Vec<f64> {
    let n = (duration_s / DT).round() as usize;
    let idle = (idle_s / DT).round() as usize;
    let mut v = vec![0.0; n + 1];
    let mut cur = 0.0f64;
    let mut ti = 0;
    let mut seg_end = idle as f64 * DT + targets.first().map_or(0.0, |t| t.0);
    for (i, slot) in v.iter_mut().enumerate().take(n + 1).skip(idle) {
        let t = i as f64 * DT;
        while t >= seg_end && ti + 1 < targets.len() {
            ti += 1;
            seg_end += targets[ti].0;
        }
        let target = (k * targets[ti].1).clamp(MIN_DRIVE_MPS, MAX_SPEED_MPS);
        cur += (target - cur).clamp(-DECEL * DT, ACCEL * DT);
        // Must be able to stop at the end.
        let remaining = (n - i) as f64 * DT;
        *slot = cur.min(DECEL * remaining);
        cur = *slot;
    }
    v[n] = 0.0;
    v
}

fn distance(v: &[f64]) -> f64 {
    v.windows(2).map(|w| 0.5 * (w[0] + w[1]) * DT).sum()
}

/// Build the eight micro-trips (deterministic for a seed).
pub fn build(seed: u64) -> Vec<MicroTripProfile> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    TABLE_1
        .iter()
        .enumerate()
        .map(|(index, spec)| {
            let idle_s = (0.08 * spec.duration_s).clamp(8.0, 45.0).round();
            let drive_s = spec.duration_s - idle_s;
            let mut targets = vec![];
            let mut t = 0.0;
            while t < drive_s {
                let d = rng.random_range(12.0..40.0);
                let level = rng.random_range(0.35..1.0);
                targets.push((d, level));
                t += d;
            }
            if index == 2 {
                // The open stretch of Table 1's fastest micro-trip reaches the study's maximum.
                let mid = targets.len() / 2;
                targets[mid] = (30.0, 10.0);
            }
            let mut lo = 0.1;
            let mut hi = 60.0;
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if distance(&profile(idle_s, spec.duration_s, &targets, mid)) < spec.distance_m {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            MicroTripProfile {
                route: spec.route,
                speeds: profile(idle_s, spec.duration_s, &targets, 0.5 * (lo + hi)),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn micro_trips_match_table_1() {
        let trips = build(7);
        assert_eq!(trips.len(), 8);
        for (t, spec) in trips.iter().zip(TABLE_1.iter()) {
            let dur = (t.speeds.len() - 1) as f64 * DT;
            assert!((dur - spec.duration_s).abs() < 1e-6);
            let d = distance(&t.speeds);
            assert!(
                (d - spec.distance_m).abs() / spec.distance_m < 0.002,
                "{} {d}",
                spec.route
            );
            assert!(t.speeds.iter().all(|&v| v <= MAX_SPEED_MPS + 1e-9));
            // no stop while driving: after the first move, speed stays up until the final stop
            let first = t.speeds.iter().position(|&v| v > 0.5).unwrap();
            let last = t.speeds.iter().rposition(|&v| v > 0.5).unwrap();
            assert!(t.speeds[first..=last].iter().all(|&v| v > 0.28));
        }
        let max = trips
            .iter()
            .flat_map(|t| t.speeds.iter())
            .fold(0.0f64, |a, &b| a.max(b));
        assert!((max - MAX_SPEED_MPS).abs() < 1e-9, "max {max}");
    }
}
