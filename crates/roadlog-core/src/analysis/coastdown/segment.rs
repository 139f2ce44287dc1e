//! Where a coast-down manoeuvre begins and ends, independent of the sample rate and the
//! speed noise: the slope of a least-squares line over a time window of the raw speeds
//! (not over a number of samples, not one sample's smoothed value), and the kink of a
//! broken line fitted to the first and last seconds, which puts the run's ends where the
//! deceleration began and where the rise began.
//!
//! A run ends on a **rise** (the 2 s slope at or above +0.05 m/s²: throttle) or a **level
//! stretch** (the 4 s and the 2 s slopes at or above −0.02 m/s²). At 10 Hz with 0.05 m/s of white speed
//! noise the slope of a line over T seconds has σ = `σ_v·√(12/(rate·T³))`: 0.019 m/s² over
//! 2 s, 0.007 m/s² over 4 s. A heavy vehicle coasting at 10 km/h decelerates at ≈ 0.07 m/s²:
//! 6σ from the rise and 7σ from the level rule, where one 2 s rule at −0.02 m/s² was 2.6σ
//! and split such runs in the simulation study. At 100 Hz σ is three times smaller.

use super::Kin;

/// The time span of the slope that detects a rise, seconds, and the rise (m/s²).
pub const RISE_WINDOW_S: f64 = 2.0;
pub const RISE_MPS2: f64 = 0.05;
/// The time span of the slope that detects a level stretch, seconds, and the slope at or
/// above which the speed counts as level (m/s²).
pub const LEVEL_WINDOW_S: f64 = 4.0;
pub const LEVEL_MPS2: f64 = -0.02;
/// How far into a run (from either end) its kink is looked for, seconds: past the level
/// window, so the kink is inside.
const KINK_SPAN_S: f64 = 6.0;
/// The slope change at a kink that counts as the start or end of the coast (m/s²), and how
/// much better than one straight line the broken line must fit (the F statistic of its one
/// extra parameter; 12 is beyond the 99.9 % point): else the run's edge is kept as the
/// detector found it, however noisy the speeds or fast the rate.
const KINK_MIN_CHANGE: f64 = 0.03;
const KINK_MIN_F: f64 = 12.0;
/// The steepening of the slope at a kink in a run's last seconds that counts as braking
/// (m/s²), for receivers that send no brake flag (UBX, NMEA): a coast's own deceleration
/// only eases as the speed falls, so a steepening this large is the brakes (or a climb of
/// 1.5 %). The demo's braking at the end of a run steepens it by 1.8 m/s².
pub const BRAKE_MIN_CHANGE: f64 = 0.15;
/// Kinks cut at most this many times from each end.
const KINK_PASSES: usize = 3;

/// Least-squares slope (m/s per s) of the raw speeds of `s` against time; `None` below three
/// samples or without spread in time.
pub fn slope(s: &[Kin]) -> Option<f64> {
    if s.len() < 3 {
        return None;
    }
    // At most [`SLOPE_SAMPLES`] evenly taken: the slope of a 100 Hz window hardly changes,
    // and the detector asks every sample of a candidate (a 4 s window at 100 Hz is 400).
    let stride = s.len().div_ceil(SLOPE_SAMPLES).max(1);
    let n = s.iter().step_by(stride).count() as f64;
    let t0 = s[0].raw.t_s;
    let (mut sx, mut sv, mut sxx, mut sxv) = (0.0, 0.0, 0.0, 0.0);
    for k in s.iter().step_by(stride) {
        let x = k.raw.t_s - t0;
        sx += x;
        sv += k.raw.v_mps;
        sxx += x * x;
        sxv += x * k.raw.v_mps;
    }
    let den = n * sxx - sx * sx;
    (den > 1e-12 * n * n).then(|| (n * sxv - sx * sv) / den)
}

/// What ends a candidate that has gone on long enough to judge: "rise" or "level" (see the
/// module's figures), or `None` while it still decelerates.
pub fn stopped_decelerating(s: &[Kin]) -> Option<&'static str> {
    let (first, last) = (s.first()?, s.last()?);
    let age = last.raw.t_s - first.raw.t_s;
    let over = |span: f64| slope(last_seconds(s, span));
    if age >= RISE_WINDOW_S && over(RISE_WINDOW_S).is_some_and(|a| a >= RISE_MPS2) {
        return Some("rise");
    }
    // Level over 4 s and over the last 2 s: a candidate that began on a level stretch and
    // has just started to coast is not ended (the start kink then cuts the level part).
    let level = |span: f64| over(span).is_some_and(|a| a >= LEVEL_MPS2);
    if age >= LEVEL_WINDOW_S && level(LEVEL_WINDOW_S) && level(RISE_WINDOW_S) {
        return Some("level");
    }
    None
}

/// The samples of the last `span_s` seconds of `s`.
pub fn last_seconds(s: &[Kin], span_s: f64) -> &[Kin] {
    let Some(end) = s.last().map(|k| k.raw.t_s) else {
        return s;
    };
    let from = s.partition_point(|k| k.raw.t_s < end - span_s - 1e-9);
    &s[from..]
}

/// At most this many samples take part in a slope.
const SLOPE_SAMPLES: usize = 50;
/// At most this many samples take part in a kink search (every n-th of a faster stream).
const KINK_SAMPLES: usize = 100;

/// A broken line `v = c + b1·min(t − τ, 0) + b2·max(t − τ, 0)` fitted to `s` for each
/// sample time τ strictly inside: the best τ (an index into `s`) and its slopes (b1, b2),
/// when it fits significantly better than one straight line.
fn kink(s: &[Kin]) -> Option<(usize, f64, f64)> {
    let stride = s.len().div_ceil(KINK_SAMPLES).max(1);
    let pts: Vec<&Kin> = s.iter().step_by(stride).collect();
    let mut best: Option<(f64, usize, f64, f64)> = None;
    for (i, k) in pts
        .iter()
        .enumerate()
        .take(pts.len().saturating_sub(2))
        .skip(2)
    {
        let tau = k.raw.t_s;
        let rows: Vec<Vec<f64>> = pts
            .iter()
            .map(|q| {
                let d = q.raw.t_s - tau;
                vec![1.0, d.min(0.0), d.max(0.0)]
            })
            .collect();
        let y: Vec<f64> = pts.iter().map(|q| q.raw.v_mps).collect();
        let Some(b) = super::fit::least_squares(&rows, &y) else {
            continue;
        };
        let sse: f64 = rows
            .iter()
            .zip(&y)
            .map(|(r, y)| (b[0] + b[1] * r[1] + b[2] * r[2] - y).powi(2))
            .sum();
        if best.is_none_or(|(e, ..)| sse < e) {
            best = Some((sse, i * stride, b[1], b[2]));
        }
    }
    let (sse, i, b1, b2) = best?;
    let t0 = pts[0].raw.t_s;
    let line_rows: Vec<Vec<f64>> = pts.iter().map(|q| vec![1.0, q.raw.t_s - t0]).collect();
    let y: Vec<f64> = pts.iter().map(|q| q.raw.v_mps).collect();
    let line = super::fit::least_squares(&line_rows, &y)?;
    let sse_line: f64 = line_rows
        .iter()
        .zip(&y)
        .map(|(r, y)| (line[0] + line[1] * r[1] - y).powi(2))
        .sum();
    let dof = pts.len().saturating_sub(3).max(1) as f64;
    let f = (sse_line - sse) / (sse / dof).max(1e-300);
    (f >= KINK_MIN_F).then_some((i, b1, b2))
}

/// The run without what lies before the coast began: the first [`KINK_SPAN_S`] are searched
/// for the kink where the slope drops (cruise or acceleration, then the coast).
pub fn trim_start(mut s: &[Kin]) -> &[Kin] {
    // Again after a cut: acceleration, then a level hold, then the coast has two kinks.
    for _ in 0..KINK_PASSES {
        let Some(first) = s.first().map(|k| k.raw.t_s) else {
            return s;
        };
        let head = s.partition_point(|k| k.raw.t_s <= first + KINK_SPAN_S);
        match kink(&s[..head]) {
            Some((i, before, after)) if i > 0 && before - after >= KINK_MIN_CHANGE => s = &s[i..],
            _ => break,
        }
    }
    s
}

/// The run without the rise that ended it: the last [`KINK_SPAN_S`] are searched for the
/// kink where the slope climbs (the coast, then throttle or a level stretch).
pub fn trim_end(mut s: &[Kin]) -> &[Kin] {
    for _ in 0..KINK_PASSES {
        let Some(last) = s.last().map(|k| k.raw.t_s) else {
            return s;
        };
        let tail = s.partition_point(|k| k.raw.t_s < last - KINK_SPAN_S);
        match kink(&s[tail..]) {
            Some((i, before, after))
                if tail + i + 1 < s.len() && after - before >= KINK_MIN_CHANGE =>
            {
                s = &s[..=tail + i]
            }
            _ => break,
        }
    }
    s
}

/// The run without the braking that ended it, and whether braking was found: the last
/// [`KINK_SPAN_S`] are searched for the kink where the slope drops by [`BRAKE_MIN_CHANGE`].
pub fn trim_braking(mut s: &[Kin]) -> (&[Kin], bool) {
    let mut found = false;
    for _ in 0..KINK_PASSES {
        let Some(last) = s.last().map(|k| k.raw.t_s) else {
            break;
        };
        let tail = s.partition_point(|k| k.raw.t_s < last - KINK_SPAN_S);
        match kink(&s[tail..]) {
            Some((i, before, after))
                if tail + i + 1 < s.len() && before - after >= BRAKE_MIN_CHANGE =>
            {
                s = &s[..=tail + i];
                found = true;
            }
            _ => break,
        }
    }
    (s, found)
}

#[cfg(test)]
mod tests {
    use super::*;
    fn kin(t: f64, v: f64) -> Kin {
        crate::analysis::smooth::test_kin(t, v, 0.0)
    }

    /// 2 s level, then −0.3 m/s² for 6 s, then +0.5 m/s² for 2 s, at 10 Hz.
    fn cruise_coast_rise() -> Vec<Kin> {
        (0..100)
            .map(|i| {
                let t = i as f64 * 0.1;
                let v = if t < 2.0 {
                    15.0
                } else if t < 8.0 {
                    15.0 - 0.3 * (t - 2.0)
                } else {
                    13.2 + 0.5 * (t - 8.0)
                };
                kin(t, v)
            })
            .collect()
    }

    #[test]
    fn the_kinks_put_the_run_where_the_coast_is() {
        let s = cruise_coast_rise();
        let start = trim_start(&s);
        assert!(
            (start[0].raw.t_s - 2.0).abs() < 0.11,
            "{}",
            start[0].raw.t_s
        );
        let both = trim_end(start);
        let end = both[both.len() - 1].raw.t_s;
        assert!((end - 8.0).abs() < 0.11, "{end}");
    }

    #[test]
    fn a_clean_coast_is_not_trimmed_and_the_slope_is_its_deceleration() {
        let s: Vec<Kin> = (0..60)
            .map(|i| kin(i as f64 * 0.1, 15.0 - 0.03 * i as f64))
            .collect();
        assert_eq!(trim_start(&s).len(), s.len());
        assert_eq!(trim_end(&s).len(), s.len());
        let a = slope(last_seconds(&s, RISE_WINDOW_S)).unwrap();
        assert!((a + 0.3).abs() < 1e-9, "{a}");
        assert_eq!(last_seconds(&s, RISE_WINDOW_S).len(), 21);
        assert_eq!(stopped_decelerating(&s), None);
    }

    #[test]
    fn a_rise_ends_at_once_and_a_level_stretch_after_its_window() {
        let s = cruise_coast_rise();
        // The coast and 1 s of the rise: the 2 s slope is not yet +0.05.
        let upto = |t: f64| {
            s.iter()
                .filter(|k| k.raw.t_s <= t + 1e-9)
                .copied()
                .collect::<Vec<_>>()
        };
        assert_eq!(stopped_decelerating(&upto(8.3)[20..]), None);
        assert_eq!(stopped_decelerating(&upto(9.9)[20..]), Some("rise"));
        let level: Vec<Kin> = (0..60).map(|i| kin(i as f64 * 0.1, 10.0)).collect();
        assert_eq!(stopped_decelerating(&level[..35]), None);
        assert_eq!(stopped_decelerating(&level[..45]), Some("level"));
    }

    #[test]
    fn braking_without_a_brake_flag_is_cut_where_it_began() {
        // −0.3 m/s² coasting for 8 s, then −2 m/s² braking for 1.5 s, at 25 Hz.
        let s: Vec<Kin> = (0..238)
            .map(|i| {
                let t = i as f64 * 0.04;
                let v = if t < 8.0 {
                    6.0 - 0.3 * t
                } else {
                    3.6 - 2.0 * (t - 8.0)
                };
                kin(t, v)
            })
            .collect();
        let (cut, found) = trim_braking(&s);
        assert!(found);
        let end = cut.last().unwrap().raw.t_s;
        assert!((end - 8.0).abs() < 0.1, "{end}");
        // A clean coast has no braking.
        let (same, found) = trim_braking(&s[..190]);
        assert!(!found);
        assert_eq!(same.len(), 190);
    }
}
