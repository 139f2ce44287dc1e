//! Smoothed speed and acceleration from GNSS fixes: a local **cubic** least-squares fit over
//! a centred window of [`WINDOW_S`] (the third-order Savitzky–Golay filter, written for
//! uneven sample times), widened to at least [`MIN_POINTS`] fixes at low rates; never a raw
//! difference of successive speeds.
//!
//! **Why this window.** The reference for acceleration and tractive power is a zero-phase
//! 4th-order Butterworth low-pass at 1 Hz (filtfilt) of the speed (docs/analyses.md). A local
//! fit's derivative is a low-pass too: a local *linear* fit over 1 s passes 77 % of a 0.5 Hz
//! acceleration, which cost RMS power −2.1 % on the real Road America Run05 trace, −2.6 % on
//! Run01 and −4.6 % on a real 25 Hz NMEA trace. The cubic fit's pass band is flat to higher
//! frequencies for the same window; over 1.3 s it was within 0.5 % of the reference on all
//! three (RMS power and traction energy; `tests/py/real_trace_reference.py`). It needs 4
//! points at least and 5 to smooth, hence the widening: at 10 Hz the 1.3 s hold 13 fixes,
//! at 1 Hz the window grows to the 5 nearest (4 s). The receiver's speed noise passes as
//! it passes the reference (the same band): at 10 Hz, 0.05 m/s of white noise gives about
//! 0.08 m/s² in both.
//!
//! A sample is released when the window after it is complete (half a window of latency, or
//! two fixes, whichever is longer), or when the stream ends or has a gap (longer than
//! [`MAX_GAP_S`] and 2.5 intervals of its rate); near such edges the window is one-sided and the fit linear (a one-sided
//! cubic's slope at its end is mostly noise). Grade (rise over run, already smoothed by
//! `core::derive`), heading and the brake flag ride along unchanged.

use std::collections::VecDeque;

/// Full window width, seconds (see the module's figures).
pub const WINDOW_S: f64 = 1.3;
/// The fewest fixes a window holds (it widens at low rates).
pub const MIN_POINTS: usize = 5;
/// A silence between fixes longer than this, and than [`GAP_FACTOR`] times the shortest
/// of the last [`RECENT`] intervals, ends the window (the smoother restarts after it): a
/// 25 Hz receiver's 1.5 s dropout is a gap, a 1 Hz receiver's next fix is not.
pub const MAX_GAP_S: f64 = 0.5;
const GAP_FACTOR: f64 = 2.5;
const RECENT: usize = 8;

/// One input sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Raw {
    pub t_s: f64,
    pub v_mps: f64,
    pub grade: f64,
    pub heading_deg: Option<f64>,
    pub brake: Option<bool>,
}

/// One output sample: the raw sample plus the fitted speed and its slope at the sample time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kin {
    pub raw: Raw,
    pub v_mps: f64,
    pub a_mps2: f64,
    /// Time from this sample to the next one (0 for the last before a gap or the end):
    /// the weight of the sample in time averages.
    pub dt_s: f64,
}

#[derive(Debug, Default, Clone)]
pub struct Smoother {
    buf: VecDeque<Raw>,
    /// Index in `buf` of the next sample to release.
    next: usize,
    /// The last intervals between fixes (a ring), for what counts as a gap.
    recent: [f64; RECENT],
    recent_n: usize,
}

/// Fixes needed on each side of a sample for the cubic fit (else it is linear).
const SIDE_POINTS: usize = (MIN_POINTS - 1) / 2;

impl Smoother {
    /// Add a sample; released samples are appended to `out` in time order. A sample that does
    /// not move time forward is ignored (duplicate fix).
    pub fn push(&mut self, r: Raw, out: &mut Vec<Kin>) {
        if !r.t_s.is_finite() || !r.v_mps.is_finite() {
            return;
        }
        if let Some(last) = self.buf.back() {
            if r.t_s <= last.t_s {
                return;
            }
            let dt = r.t_s - last.t_s;
            if self.is_gap(dt) {
                self.flush(out);
            }
            self.recent[self.recent_n % RECENT] = dt;
            self.recent_n += 1;
        }
        self.buf.push_back(r);
        let half = WINDOW_S / 2.0;
        while self.next < self.buf.len() {
            let t = self.buf[self.next].t_s;
            let after = self.buf.len() - 1 - self.next;
            if r.t_s - t < half || after < SIDE_POINTS {
                break;
            }
            self.release(out);
        }
        // Keep only what future windows can reach: a window's time span before the next
        // sample to release, and at least its side's fixes.
        while self.next > MIN_POINTS - 1
            && self
                .buf
                .get(1)
                .is_some_and(|f| self.buf[self.next].t_s - f.t_s > half)
        {
            self.buf.pop_front();
            self.next -= 1;
        }
    }

    /// Whether `dt` between two fixes is a gap at this receiver's rate.
    fn is_gap(&self, dt: f64) -> bool {
        let recent = &self.recent[..self.recent_n.min(RECENT)];
        // Before any interval is known, up to 1.5 s is not a gap (a 1 Hz receiver's first).
        let shortest = if recent.is_empty() {
            0.6
        } else {
            recent.iter().copied().fold(f64::INFINITY, f64::min)
        };
        dt > MAX_GAP_S.max(GAP_FACTOR * shortest)
    }

    /// Release everything held (end of stream or a gap).
    pub fn flush(&mut self, out: &mut Vec<Kin>) {
        while self.next < self.buf.len() {
            self.release(out);
        }
        self.buf.clear();
        self.next = 0;
    }

    /// The window of the sample at `c`: the fixes within ±half a window, widened to the
    /// nearest [`MIN_POINTS`] when there are fewer.
    fn window(&self, c: usize) -> (usize, usize) {
        let t = self.buf[c].t_s;
        let half = WINDOW_S / 2.0 + 1e-9;
        let (mut lo, mut hi) = (c, c + 1);
        while lo > 0 && t - self.buf[lo - 1].t_s <= half {
            lo -= 1;
        }
        while hi < self.buf.len() && self.buf[hi].t_s - t <= half {
            hi += 1;
        }
        while hi - lo < MIN_POINTS && (lo > 0 || hi < self.buf.len()) {
            let before = (lo > 0).then(|| t - self.buf[lo - 1].t_s);
            let after = (hi < self.buf.len()).then(|| self.buf[hi].t_s - t);
            match (before, after) {
                (Some(b), Some(a)) if b <= a => lo -= 1,
                (Some(_), None) => lo -= 1,
                _ => hi += 1,
            }
        }
        (lo, hi)
    }

    fn release(&mut self, out: &mut Vec<Kin>) {
        let c = self.buf[self.next];
        let (lo, hi) = self.window(self.next);
        let cubic = self.next - lo >= SIDE_POINTS && hi - self.next > SIDE_POINTS;
        let fitted = local_fit(
            self.buf.range(lo..hi).map(|s| (s.t_s - c.t_s, s.v_mps)),
            if cubic { 3 } else { 1 },
        );
        let (v, a) = fitted.unwrap_or((c.v_mps, 0.0));
        let dt = self.buf.get(self.next + 1).map_or(0.0, |nx| nx.t_s - c.t_s);
        // Rounding leaves residue where the data are exactly constant (a vehicle standing
        // still): snap it away so a stop is exactly 0 m/s and 0 m/s².
        let snap = |x: f64| if x.abs() < 1e-9 { 0.0 } else { x };
        out.push(Kin {
            raw: c,
            v_mps: snap(v).max(0.0),
            a_mps2: snap(a),
            dt_s: dt,
        });
        self.next += 1;
    }
}

/// Least-squares polynomial of `order` (1 or 3) through `(x, v)` with x relative to the
/// sample (so the value and slope at x = 0 are the first two coefficients), x scaled by the
/// window for conditioning; `None` without enough spread.
fn local_fit(points: impl Iterator<Item = (f64, f64)>, order: usize) -> Option<(f64, f64)> {
    const N: usize = 4;
    let k = order + 1;
    let scale = WINDOW_S;
    let mut a = [[0.0f64; N]; N];
    let mut b = [0.0f64; N];
    let mut n = 0usize;
    for (x, v) in points {
        let u = x / scale;
        let mut pw = [1.0f64; N];
        for i in 1..k {
            pw[i] = pw[i - 1] * u;
        }
        for i in 0..k {
            b[i] += pw[i] * v;
            for j in 0..k {
                a[i][j] += pw[i] * pw[j];
            }
        }
        n += 1;
    }
    if n < k.max(3) {
        return None;
    }
    let c = solve_small(&mut a, &mut b, k)?;
    Some((c[0], c[1] / scale))
}

/// Gaussian elimination with partial pivoting on the leading `k`×`k` block.
fn solve_small(a: &mut [[f64; 4]; 4], b: &mut [f64; 4], k: usize) -> Option<[f64; 4]> {
    let norm = (0..k).map(|i| a[i][i].abs()).fold(0.0, f64::max);
    for col in 0..k {
        let p = (col..k).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[p][col].abs() <= 1e-10 * norm {
            return None;
        }
        a.swap(col, p);
        b.swap(col, p);
        let pivot = a[col];
        for row in col + 1..k {
            let f = a[row][col] / pivot[col];
            for (x, p) in a[row][col..k].iter_mut().zip(&pivot[col..k]) {
                *x -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0f64; 4];
    for col in (0..k).rev() {
        let s: f64 = (col + 1..k).map(|j| a[col][j] * x[j]).sum();
        x[col] = (b[col] - s) / a[col][col];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn raw(t: f64, v: f64) -> Raw {
        Raw {
            t_s: t,
            v_mps: v,
            grade: 0.0,
            heading_deg: None,
            brake: None,
        }
    }

    #[test]
    fn recovers_a_ramp_exactly_and_releases_every_sample() {
        let mut s = Smoother::default();
        let mut out = vec![];
        for i in 0..500 {
            let t = i as f64 * 0.01;
            s.push(raw(t, 3.0 + 0.7 * t), &mut out);
        }
        s.flush(&mut out);
        assert_eq!(out.len(), 500);
        for k in &out {
            assert!((k.a_mps2 - 0.7).abs() < 1e-9, "{}", k.a_mps2);
            assert!((k.v_mps - (3.0 + 0.7 * k.raw.t_s)).abs() < 1e-9);
        }
        assert!(out.windows(2).all(|w| w[1].raw.t_s > w[0].raw.t_s));
    }

    #[test]
    fn recovers_a_cubic_inside_and_widens_at_one_hertz() {
        let v = |t: f64| 3.0 + 0.7 * t - 0.05 * t * t + 0.01 * t * t * t;
        let a = |t: f64| 0.7 - 0.1 * t + 0.03 * t * t;
        for (period, n) in [(0.1, 200), (1.0, 20)] {
            let mut s = Smoother::default();
            let mut out = vec![];
            for i in 0..n {
                let t = i as f64 * period;
                s.push(raw(t, v(t)), &mut out);
            }
            s.flush(&mut out);
            assert_eq!(out.len(), n);
            // Away from the ends (where the fit is one-sided and linear).
            for k in &out[2..n - 2] {
                let t = k.raw.t_s;
                assert!((k.a_mps2 - a(t)).abs() < 1e-7, "{period}: {t} {}", k.a_mps2);
                assert!((k.v_mps - v(t)).abs() < 1e-7, "{period}: {t}");
            }
        }
    }

    #[test]
    fn noise_is_averaged_not_amplified() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 0.03).unwrap();
        let mut s = Smoother::default();
        let mut out = vec![];
        for i in 0..3000 {
            s.push(raw(i as f64 * 0.01, 10.0 + n.sample(&mut rng)), &mut out);
        }
        s.flush(&mut out);
        let rms = (out.iter().map(|k| k.a_mps2 * k.a_mps2).sum::<f64>() / out.len() as f64).sqrt();
        // A raw difference would give about 4 m/s²; the 1.3 s cubic fit about 0.03.
        assert!(rms < 0.06, "{rms}");
    }

    #[test]
    fn a_gap_restarts_the_window() {
        let mut s = Smoother::default();
        let mut out = vec![];
        for i in 0..100 {
            s.push(raw(i as f64 * 0.01, 5.0), &mut out);
        }
        for i in 0..100 {
            s.push(raw(10.0 + i as f64 * 0.01, 1.0), &mut out);
        }
        s.flush(&mut out);
        assert_eq!(out.len(), 200);
        assert!(out.iter().all(|k| k.a_mps2.abs() < 1e-9));
        assert_eq!(out[99].dt_s, 0.0, "no weight across the gap");
    }
}
