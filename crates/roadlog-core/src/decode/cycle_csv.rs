//! Drive cycles as `time_s,speed_kmh` CSV (what `export --format cycle-csv` and `cycle build`
//! write, and the form standard cycles are published in), and the GNSS fixes that drive
//! such a cycle through the analyses.
//!
//! Fixes are made at 10 Hz by linear interpolation of the speed (the analyses' 1 s smoothing
//! needs more than one sample per second), along a straight line due east from a fixed
//! point, with a full solution (12 satellites): positions are for the map, not for analysis.

use crate::event::GnssFix;

/// Where the synthetic track starts (Bengaluru, the study's city).
/// The largest cycle CSV read (a week at 1 Hz is 10 MiB).
pub const MAX_BYTES: u64 = 64 << 20;

pub const ORIGIN_LAT_DEG: f64 = 12.9716;
pub const ORIGIN_LON_DEG: f64 = 77.5946;
const RATE_HZ: u32 = 10;
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// The `(time_s, speed_kmh)` rows of a cycle CSV and the number of malformed rows skipped.
/// `None` when the text does not start with a `time_s,speed_kmh` header.
pub fn parse(text: &str) -> Option<(Vec<(f64, f64)>, u64)> {
    let mut lines = text.lines();
    let header = lines.next()?.trim().trim_start_matches('\u{feff}');
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.len() < 2 || cols[0] != "time_s" || cols[1] != "speed_kmh" {
        return None;
    }
    let mut rows: Vec<(f64, f64)> = vec![];
    let mut bad = 0;
    for l in lines.filter(|l| !l.trim().is_empty()) {
        let mut f = l.split(',').map(str::trim);
        let t = f.next().and_then(|x| x.parse::<f64>().ok());
        let v = f.next().and_then(|x| x.parse::<f64>().ok());
        let ok = |t: f64, v: f64| {
            t.is_finite()
                && (0.0..MAX_SPEED_KMH).contains(&v)
                && match (rows.first(), rows.last()) {
                    (Some(&(t0, _)), Some(&(p, _))) => {
                        t > p && t - p <= MAX_STEP_S && t - t0 <= MAX_SPAN_S
                    }
                    _ => true,
                }
        };
        match (t, v) {
            (Some(t), Some(v)) if ok(t, v) => rows.push((t, v)),
            _ => bad += 1,
        }
    }
    Some((rows, bad))
}

/// Rows further apart than this (s) are malformed: a cycle is a continuous trace, and a
/// time like `1e10` would otherwise ask for billions of interpolated seconds.
pub const MAX_STEP_S: f64 = 3600.0;
/// A cycle spans at most a week (s); later rows are malformed.
pub const MAX_SPAN_S: f64 = 7.0 * 86_400.0;
/// Speeds at or above this (km/h) are malformed.
pub const MAX_SPEED_KMH: f64 = 500.0;

/// The speed (m/s) at each whole second from the first row's time to the last's, by linear
/// interpolation (a 1 Hz cycle comes back unchanged).
pub fn speeds_1hz(rows: &[(f64, f64)]) -> Vec<f64> {
    let (Some(&(t0, _)), Some(&(t1, _))) = (rows.first(), rows.last()) else {
        return vec![];
    };
    let n = (t1 - t0).floor() as usize + 1;
    let mut j = 0;
    (0..n)
        .map(|i| {
            let t = t0 + i as f64;
            while j + 1 < rows.len() && rows[j + 1].0 <= t {
                j += 1;
            }
            let (a, b) = (rows[j], rows.get(j + 1).copied().unwrap_or(rows[j]));
            let f = if b.0 > a.0 {
                (t - a.0) / (b.0 - a.0)
            } else {
                0.0
            };
            (a.1 + f.clamp(0.0, 1.0) * (b.1 - a.1)) / 3.6
        })
        .collect()
}

/// Fixes that drive a 1 Hz speed trace (m/s), from `start_ns` (UTC), at 10 Hz.
pub fn fixes(speeds_1hz: &[f64], start_ns: u64) -> Vec<GnssFix> {
    CycleFixes::new(speeds_1hz.to_vec(), start_ns).collect()
}

/// [`fixes`] one at a time (an import streams them).
pub struct CycleFixes {
    speeds: Vec<f64>,
    start_ns: u64,
    k: usize,
    x: f64,
    prev_v: f64,
}

impl CycleFixes {
    pub fn new(speeds_1hz: Vec<f64>, start_ns: u64) -> Self {
        let prev_v = speeds_1hz.first().copied().unwrap_or(0.0);
        Self {
            speeds: speeds_1hz,
            start_ns,
            k: 0,
            x: 0.0,
            prev_v,
        }
    }
}

impl Iterator for CycleFixes {
    type Item = GnssFix;
    fn next(&mut self) -> Option<GnssFix> {
        let speeds_1hz = &self.speeds;
        let n = speeds_1hz.len();
        if n == 0 || self.k > (n - 1) * RATE_HZ as usize {
            return None;
        }
        let (k, start_ns) = (self.k, self.start_ns);
        self.k += 1;
        let dt = 1.0 / f64::from(RATE_HZ);
        let i = k / RATE_HZ as usize;
        let f = (k % RATE_HZ as usize) as f64 * dt;
        let v = match speeds_1hz.get(i + 1) {
            Some(&b) => speeds_1hz[i] + f * (b - speeds_1hz[i]),
            None => speeds_1hz[i],
        };
        if k > 0 {
            self.x += 0.5 * (self.prev_v + v) * dt;
        }
        self.prev_v = v;
        let lon = ORIGIN_LON_DEG
            + (self.x / (EARTH_RADIUS_M * ORIGIN_LAT_DEG.to_radians().cos())).to_degrees();
        Some(GnssFix {
            protocol: "cycle-csv".into(),
            utc_ns: Some(start_ns + (k as u64) * 1_000_000_000 / u64::from(RATE_HZ)),
            satellites: Some(12),
            fix_valid: Some(true),
            latitude_deg: Some(ORIGIN_LAT_DEG),
            longitude_deg: Some(lon),
            height_m: Some(900.0),
            speed_mps: Some(v),
            heading_deg: Some(90.0),
            vertical_velocity_mps: Some(0.0),
            ..Default::default()
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_skips_bad_rows_and_needs_the_header() {
        let (rows, bad) = parse("time_s,speed_kmh\n0,0\n1,3.6\nx,1\n1,5\n2,-1\n3,7.2\n").unwrap();
        assert_eq!(rows, [(0.0, 0.0), (1.0, 3.6), (3.0, 7.2)]);
        assert_eq!(bad, 3);
        assert!(parse("a,b\n1,2\n").is_none());
        assert_eq!(speeds_1hz(&rows), [0.0, 1.0, 1.5, 2.0]);
        // A time far beyond the previous row is malformed, not billions of seconds.
        let (rows, bad) = parse("time_s,speed_kmh\n0,0\n1,3\n1e10,5\n2,4\n").unwrap();
        assert_eq!((rows.len(), bad), (3, 1));
    }

    #[test]
    fn fixes_cover_the_distance_at_10_hz() {
        let v = [0.0, 2.0, 4.0, 4.0, 0.0];
        let f = fixes(&v, 1_000_000_000);
        assert_eq!(f.len(), 41);
        assert_eq!(f[10].speed_mps, Some(2.0));
        assert_eq!(f[40].utc_ns, Some(5_000_000_000));
        // Trapezoids of a linear interpolation: the 1 Hz trapezoid distance.
        let lon = f[40].longitude_deg.unwrap() - ORIGIN_LON_DEG;
        let x = lon.to_radians() * EARTH_RADIUS_M * ORIGIN_LAT_DEG.to_radians().cos();
        assert!((x - 10.0).abs() < 1e-6, "{x}");
    }
}
