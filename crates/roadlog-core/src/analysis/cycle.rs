//! Drive-cycle statistics by micro-trips.
//!
//! A micro-trip runs from one stop to the next: the idle time at its start plus the drive
//! that ends in the next stop (idle = smoothed speed below 1 km/h). Idle after the last stop
//! closes no micro-trip and is reported separately. Per micro-trip: start, duration, distance
//! (integrated smoothed speed), max, mean (over the whole duration) and running speed (over
//! the moving time), the mode shares (idle; acceleration a > 0.1 m/s²; deceleration
//! a < −0.1; cruise |a| ≤ 0.1 above 20 km/h; creep |a| ≤ 0.1 below), RPA = ∫v·a⁺dt / x and
//! PKE = Σ max(0, v²ᵢ₊₁ − v²ᵢ) / x on the 1 Hz speed. A micro-trip during which a valid
//! coast-down run was detected is a test manoeuvre: it is listed with `coastdown: true` and
//! left out of the cycle totals.
//!
//! The 1 Hz trace (smoothed speed at each whole second) is kept for `export --format
//! cycle-csv`.

use super::smooth::Kin;
pub use crate::results::MicroTrip;
use serde::{Deserialize, Serialize};

pub const IDLE_KMH: f64 = 1.0;
const A_MODE: f64 = 0.1;
const CRUISE_KMH: f64 = 20.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CycleSummary {
    pub duration_s: f64,
    pub distance_km: f64,
    pub max_speed_kmh: f64,
    pub mean_speed_kmh: f64,
    pub microtrips: usize,
    pub excluded_coastdown_microtrips: usize,
    pub trailing_idle_s: f64,
}

#[derive(Debug, Clone, Default)]
struct Acc {
    start_s: f64,
    duration: f64,
    distance: f64,
    vmax: f64,
    moving: f64,
    idle: f64,
    accel: f64,
    decel: f64,
    cruise: f64,
    creep: f64,
    rpa: f64,
    pke: f64,
    moved: bool,
    coast: bool,
    last_1hz: Option<(i64, f64)>,
}

#[derive(Debug, Clone, Default)]
pub struct DriveCycle {
    origin: Option<f64>,
    cur: Acc,
    trips: Vec<MicroTrip>,
    /// Smoothed speed at each whole second since the origin: (s, m/s). Empty when
    /// `drop_trace` (the live daemon: it grows by 16 bytes per second and nothing live reads it).
    pub trace_1hz: Vec<(i64, f64)>,
    /// The last whole second sampled.
    last_sec: Option<i64>,
    pub drop_trace: bool,
}

impl DriveCycle {
    /// The time of the first sample (seconds): micro-trip times count from it.
    pub fn origin(&self) -> Option<f64> {
        self.origin
    }

    pub fn trips(&self) -> &[MicroTrip] {
        &self.trips
    }

    /// Mark the micro-trip in progress as containing a coast-down run.
    pub fn mark_coastdown(&mut self) {
        self.cur.coast = true;
    }

    /// Feed a smoothed sample; returns a micro-trip when one ends at this sample.
    pub fn push(&mut self, k: &Kin) -> Option<MicroTrip> {
        let origin = *self.origin.get_or_insert(k.raw.t_s);
        let t = k.raw.t_s - origin;
        let kmh = k.v_mps * 3.6;
        let idle = kmh < IDLE_KMH;
        let mut done = None;
        if idle && self.cur.moved {
            done = Some(self.close());
            self.cur = Acc {
                start_s: t,
                ..Acc::default()
            };
        }
        if self.cur.duration == 0.0 && !self.cur.moved && self.cur.idle == 0.0 {
            self.cur.start_s = t;
        }
        let c = &mut self.cur;
        let w = k.dt_s;
        c.duration += w;
        c.distance += k.v_mps * w;
        c.vmax = c.vmax.max(kmh);
        if idle {
            c.idle += w;
        } else {
            c.moved = true;
            c.moving += w;
            if k.a_mps2 > A_MODE {
                c.accel += w;
                c.rpa += k.v_mps * k.a_mps2 * w;
            } else if k.a_mps2 < -A_MODE {
                c.decel += w;
            } else if kmh > CRUISE_KMH {
                c.cruise += w;
            } else {
                c.creep += w;
            }
        }
        let sec = t.floor() as i64;
        if self.last_sec.is_none_or(|l| l < sec) {
            self.last_sec = Some(sec);
            if !self.drop_trace {
                self.trace_1hz.push((sec, k.v_mps));
            }
            if let Some((_, v_prev)) = c.last_1hz {
                c.pke += (k.v_mps * k.v_mps - v_prev * v_prev).max(0.0);
            }
            c.last_1hz = Some((sec, k.v_mps));
        }
        done
    }

    fn close(&mut self) -> MicroTrip {
        let c = &self.cur;
        let d = c.duration.max(1e-9);
        let per_x = |x: f64| (c.distance > 1.0).then(|| x / c.distance);
        let m = MicroTrip {
            index: self.trips.len(),
            start_s: c.start_s,
            duration_s: c.duration,
            distance_m: c.distance,
            max_speed_kmh: c.vmax,
            mean_speed_kmh: c.distance / d * 3.6,
            running_speed_kmh: (c.moving > 0.0).then(|| c.distance / c.moving * 3.6),
            idle_share: c.idle / d,
            accel_share: c.accel / d,
            decel_share: c.decel / d,
            cruise_share: c.cruise / d,
            creep_share: c.creep / d,
            rpa_mps2: per_x(c.rpa),
            pke_mps2: per_x(c.pke),
            coastdown: c.coast,
        };
        self.trips.push(m.clone());
        m
    }

    /// End of stream: a drive in progress (no final stop) still counts as a micro-trip.
    pub fn finish(&mut self) -> Option<MicroTrip> {
        if self.cur.moved {
            let m = self.close();
            self.cur = Acc::default();
            Some(m)
        } else {
            None
        }
    }

    /// After [`Self::finish`], when another recording follows: it starts with no trip in
    /// progress and no last second (its seconds may overlap this one's). The closed trips,
    /// the origin and the 1 Hz trace so far are kept.
    pub fn forget_stream(&mut self) {
        self.cur = Acc::default();
        self.last_sec = None;
    }

    pub fn summary(&self) -> Option<CycleSummary> {
        let kept: Vec<&MicroTrip> = self.trips.iter().filter(|m| !m.coastdown).collect();
        if kept.is_empty() {
            return None;
        }
        let duration: f64 = kept.iter().map(|m| m.duration_s).sum();
        let distance: f64 = kept.iter().map(|m| m.distance_m).sum();
        Some(CycleSummary {
            duration_s: duration,
            distance_km: distance / 1000.0,
            max_speed_kmh: kept.iter().map(|m| m.max_speed_kmh).fold(0.0, f64::max),
            mean_speed_kmh: distance / duration.max(1e-9) * 3.6,
            microtrips: kept.len(),
            excluded_coastdown_microtrips: self.trips.len() - kept.len(),
            trailing_idle_s: if self.cur.moved { 0.0 } else { self.cur.idle },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn k(t: f64, v: f64, a: f64) -> Kin {
        crate::analysis::smooth::test_kin(t, v, a)
    }

    #[test]
    fn two_trips_split_at_the_stop_with_modes() {
        let mut c = DriveCycle::default();
        let mut trips = vec![];
        // 10 s idle, 10 s accelerating 0→10, 10 s cruise at 10 m/s (36 km/h), 10 s braking,
        // 5 s idle, 10 s creep at 3 m/s, stop, 5 s idle at the end.
        let mut t = 0.0;
        let mut push = |v: f64, a: f64, n: usize, t: &mut f64, c: &mut DriveCycle| {
            for _ in 0..n {
                trips.extend(c.push(&k(*t, v, a)));
                *t += 0.1;
            }
        };
        push(0.0, 0.0, 100, &mut t, &mut c);
        for i in 0..100 {
            push(i as f64 * 0.1, 1.0, 1, &mut t, &mut c);
        }
        push(10.0, 0.0, 100, &mut t, &mut c);
        for i in 0..100 {
            push(10.0 - i as f64 * 0.1, -1.0, 1, &mut t, &mut c);
        }
        push(0.0, 0.0, 50, &mut t, &mut c);
        push(3.0, 0.0, 100, &mut t, &mut c);
        push(0.0, 0.0, 50, &mut t, &mut c);
        assert!(c.finish().is_none(), "ends idle: no open trip");
        assert_eq!(trips.len(), 2);
        let a = &trips[0];
        // The stop is the first sample below 1 km/h (0.2 m/s here), 0.2 s before zero.
        assert!((a.duration_s - 39.8).abs() < 0.01, "{}", a.duration_s);
        assert!((a.idle_share - 0.25).abs() < 0.01);
        assert!((a.cruise_share - 0.25).abs() < 0.01);
        assert!((a.accel_share - 0.25).abs() < 0.01);
        assert!((a.decel_share - 0.25).abs() < 0.01);
        assert!((a.max_speed_kmh - 36.0).abs() < 0.01);
        assert!((a.distance_m - 199.0).abs() < 1.5, "{}", a.distance_m);
        assert!(a.rpa_mps2.unwrap() > 0.0 && a.pke_mps2.unwrap() > 0.0);
        let b = &trips[1];
        assert!((b.creep_share - 10.0 / 15.0).abs() < 0.01);
        let s = c.summary().unwrap();
        assert_eq!(s.microtrips, 2);
        assert!((s.trailing_idle_s - 5.0).abs() < 0.11);
        assert_eq!(c.trace_1hz.len(), 60, "one speed per second of 60 s");
    }
}
