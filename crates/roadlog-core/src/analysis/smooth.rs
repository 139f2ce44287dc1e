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
//! four fixes, whichever is longer), or when the stream ends or has a gap (longer than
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
    /// The receiver's speed accuracy estimate (UBX `sAcc`), m/s: the sample's weight in the
    /// fit is `1/sAcc²` (relative to [`REFERENCE_SPEED_ACC`]); none weighs 1.
    pub speed_acc_mps: Option<f64>,
}

/// The speed accuracy that weighs 1 in the local fit, m/s (weights are relative: a stream
/// with one `sAcc` throughout gives the unweighted fit exactly).
pub const REFERENCE_SPEED_ACC: f64 = 0.1;

/// A sample's weight in the local fit: `(REFERENCE_SPEED_ACC / sAcc)²`, `sAcc` held to
/// 0.01–10 m/s; 1 without one.
pub fn weight(r: &Raw) -> f64 {
    r.speed_acc_mps
        .filter(|s| s.is_finite())
        .map_or(1.0, |s| (REFERENCE_SPEED_ACC / s.clamp(0.01, 10.0)).powi(2))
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
    /// The last release's time window `[lo_t, hi_t)` (±half a window: both only move
    /// forward) and its fitted window `[lo, hi)` (widened to [`MIN_POINTS`]), whose running
    /// moments are `sums` (times relative to `t_ref`). Running, not rescanned: the smoother
    /// is on the hot path of `analyze` (a rescan of the 130 fixes of a 100 Hz window cost
    /// 3.3 µs per fix, twenty times the rest of the analyses).
    lo_t: usize,
    hi_t: usize,
    lo: usize,
    hi: usize,
    sums: Moments,
    t_ref: f64,
    since_rebuild: u32,
}

/// Running sums of a window: `Σx^k` (k = 0…6) and `Σx^k·v` (k = 0…3), x = t − t_ref.
#[derive(Debug, Default, Clone, Copy)]
struct Moments {
    x: [f64; 7],
    xv: [f64; 4],
}

impl Moments {
    fn add(&mut self, x: f64, v: f64, sign: f64) {
        let mut p = sign;
        for k in 0..7 {
            self.x[k] += p;
            if k < 4 {
                self.xv[k] += p * v;
            }
            p *= x;
        }
    }

    /// The moments about `c`, with x scaled by `w`: `Σu^m` (m = 0…6) and `Σu^m·v`
    /// (m = 0…3) for u = (x − c)/w, by the binomial expansion.
    fn about(&self, c: f64, w: f64) -> ([f64; 7], [f64; 4]) {
        const BINOM: [[f64; 7]; 7] = [
            [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0],
            [1.0, 3.0, 3.0, 1.0, 0.0, 0.0, 0.0],
            [1.0, 4.0, 6.0, 4.0, 1.0, 0.0, 0.0],
            [1.0, 5.0, 10.0, 10.0, 5.0, 1.0, 0.0],
            [1.0, 6.0, 15.0, 20.0, 15.0, 6.0, 1.0],
        ];
        let mut neg = [1.0f64; 7];
        for k in 1..7 {
            neg[k] = neg[k - 1] * -c;
        }
        let (mut m, mut mv) = ([0.0f64; 7], [0.0f64; 4]);
        let mut scale = 1.0;
        for d in 0..7 {
            let row = &BINOM[d];
            m[d] = (0..=d)
                .map(|j| row[j] * self.x[j] * neg[d - j])
                .sum::<f64>()
                / scale;
            if d < 4 {
                mv[d] = (0..=d)
                    .map(|j| row[j] * self.xv[j] * neg[d - j])
                    .sum::<f64>()
                    / scale;
            }
            scale *= w;
        }
        (m, mv)
    }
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
            // Enough after it for any widening (which may take all its points after it).
            let after = self.buf.len() - 1 - self.next;
            if r.t_s - t < half || after < MIN_POINTS - 1 {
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
            self.pop_front();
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
        (self.lo_t, self.hi_t, self.lo, self.hi) = (0, 0, 0, 0);
        self.sums = Moments::default();
    }

    /// Drop the oldest fix (no future window reaches it), keeping the indices and sums.
    fn pop_front(&mut self) {
        let Some(f) = self.buf.pop_front() else {
            return;
        };
        if self.lo == 0 && self.hi > 0 {
            self.sums.add(f.t_s - self.t_ref, f.v_mps, -weight(&f));
            self.hi -= 1;
        } else if self.lo > 0 {
            self.lo -= 1;
            self.hi -= 1;
        }
        self.lo_t = self.lo_t.saturating_sub(1);
        self.hi_t = self.hi_t.saturating_sub(1);
        self.next -= 1;
    }

    /// The window of the sample at `c`: the fixes within ±half a window (advanced from the
    /// last one's), widened to the nearest [`MIN_POINTS`] when there are fewer.
    fn window(&mut self, c: usize) -> (usize, usize) {
        let t = self.buf[c].t_s;
        let half = WINDOW_S / 2.0 + 1e-9;
        let (mut lo, mut hi) = (self.lo_t.min(c), self.hi_t.max(c + 1));
        while lo < c && t - self.buf[lo].t_s > half {
            lo += 1;
        }
        while hi < self.buf.len() && self.buf[hi].t_s - t <= half {
            hi += 1;
        }
        (self.lo_t, self.hi_t) = (lo, hi);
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

    /// Move the running sums to the window `[lo, hi)`; rebuilt exactly every
    /// [`REBUILD_EVERY`] releases, when the centre `t` is a window from `t_ref` (bounds
    /// rounding drift and keeps the powers of x small; deterministic) or when the windows do
    /// not overlap.
    fn move_sums(&mut self, lo: usize, hi: usize, t: f64) {
        self.since_rebuild += 1;
        let disjoint = lo >= self.hi || hi <= self.lo;
        if disjoint || self.since_rebuild >= REBUILD_EVERY || (t - self.t_ref).abs() > WINDOW_S {
            self.since_rebuild = 0;
            self.t_ref = t;
            self.sums = Moments::default();
            for s in self.buf.range(lo..hi) {
                self.sums.add(s.t_s - t, s.v_mps, weight(s));
            }
            (self.lo, self.hi) = (lo, hi);
            return;
        }
        let r = self.t_ref;
        let add = |m: &mut Moments, s: &Raw, sign: f64| m.add(s.t_s - r, s.v_mps, sign * weight(s));
        while self.lo > lo {
            self.lo -= 1;
            add(&mut self.sums, &self.buf[self.lo], 1.0);
        }
        while self.lo < lo {
            add(&mut self.sums, &self.buf[self.lo], -1.0);
            self.lo += 1;
        }
        while self.hi < hi {
            add(&mut self.sums, &self.buf[self.hi], 1.0);
            self.hi += 1;
        }
        while self.hi > hi {
            self.hi -= 1;
            add(&mut self.sums, &self.buf[self.hi], -1.0);
        }
    }

    fn release(&mut self, out: &mut Vec<Kin>) {
        let c = self.buf[self.next];
        let (lo, hi) = self.window(self.next);
        self.move_sums(lo, hi, c.t_s);
        let cubic = self.next - lo >= SIDE_POINTS && hi - self.next > SIDE_POINTS;
        let (m, mv) = self.sums.about(c.t_s - self.t_ref, WINDOW_S);
        let fitted = local_fit(&m, &mv, hi - lo, if cubic { 3 } else { 1 });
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

/// A raw sample for the unit tests: speed `v` at `t`, level, without heading, brake flag or
/// speed accuracy.
#[cfg(test)]
pub(crate) fn test_raw(t: f64, v: f64) -> Raw {
    Raw {
        t_s: t,
        v_mps: v,
        grade: 0.0,
        heading_deg: None,
        brake: None,
        speed_acc_mps: None,
    }
}

/// A smoothed sample for the analyses' unit tests: speed `v` at `t`, slope `a`, 0.1 s to the
/// next, level and without heading or brake flag.
#[cfg(test)]
pub(crate) fn test_kin(t: f64, v: f64, a: f64) -> Kin {
    Kin {
        raw: test_raw(t, v),
        v_mps: v,
        a_mps2: a,
        dt_s: 0.1,
    }
}

/// Least-squares polynomial of `order` (1 or 3) from the window's moments about the sample
/// (`Σu^m`, `Σu^m·v`, u = x/W: the value and slope at the sample are the first two
/// coefficients, the slope divided by W); `None` without enough points or spread.
fn local_fit(m: &[f64; 7], mv: &[f64; 4], n: usize, order: usize) -> Option<(f64, f64)> {
    let k = order + 1;
    if n < k.max(3) {
        return None;
    }
    let mut a = [[0.0f64; 4]; 4];
    let mut b = [0.0f64; 4];
    for i in 0..k {
        b[i] = mv[i];
        a[i][..k].copy_from_slice(&m[i..i + k]);
    }
    let c = solve_small(&mut a, &mut b, k)?;
    Some((c[0], c[1] / WINDOW_S))
}

/// Rebuild the running sums exactly this often.
const REBUILD_EVERY: u32 = 128;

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
        test_raw(t, v)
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

    /// The running moments give what a direct fit over each window gives, on uneven times
    /// with jitter, dropouts and gaps, at 100 and 1 Hz.
    #[test]
    fn running_sums_match_a_direct_fit() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for period in [0.01, 0.1, 1.0] {
            let (mut t, mut raws) = (0.0, vec![]);
            for i in 0..3000 {
                t += period * (0.7 + 0.6 * rng.random::<f64>());
                if i % 500 == 499 {
                    t += 2.0; // a gap
                }
                let v = 10.0 + 3.0 * (0.3 * t).sin() + 0.05 * (rng.random::<f64>() - 0.5);
                raws.push(raw(t, v));
            }
            let mut s = Smoother::default();
            let mut out = vec![];
            for r in &raws {
                s.push(*r, &mut out);
            }
            s.flush(&mut out);
            assert_eq!(out.len(), raws.len());
            // Direct: the same window rule over the segment between gaps.
            let segments: Vec<&[Raw]> = raws
                .chunk_by(|a, b| b.t_s - a.t_s <= MAX_GAP_S.max(2.5 * period * 0.7))
                .collect();
            let mut k = 0;
            for seg in segments {
                for (c, r) in seg.iter().enumerate() {
                    let half = WINDOW_S / 2.0 + 1e-9;
                    let (mut lo, mut hi) = (c, c + 1);
                    while lo > 0 && r.t_s - seg[lo - 1].t_s <= half {
                        lo -= 1;
                    }
                    while hi < seg.len() && seg[hi].t_s - r.t_s <= half {
                        hi += 1;
                    }
                    while hi - lo < MIN_POINTS && (lo > 0 || hi < seg.len()) {
                        let b = (lo > 0).then(|| r.t_s - seg[lo - 1].t_s);
                        let a = (hi < seg.len()).then(|| seg[hi].t_s - r.t_s);
                        match (b, a) {
                            (Some(b), Some(a)) if b <= a => lo -= 1,
                            (Some(_), None) => lo -= 1,
                            _ => hi += 1,
                        }
                    }
                    let cubic = c - lo >= SIDE_POINTS && hi - c > SIDE_POINTS;
                    let mut m = Moments::default();
                    for q in &seg[lo..hi] {
                        m.add(q.t_s - r.t_s, q.v_mps, 1.0);
                    }
                    let (mm, mv) = m.about(0.0, WINDOW_S);
                    let want = local_fit(&mm, &mv, hi - lo, if cubic { 3 } else { 1 })
                        .map_or(0.0, |f| f.1);
                    let got = out[k].a_mps2;
                    assert!((got - want).abs() < 1e-7, "{period}: #{k} {got} vs {want}");
                    k += 1;
                }
            }
            assert_eq!(k, out.len());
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

    #[test]
    fn the_receivers_speed_accuracy_weighs_each_fix() {
        // 10 Hz at 10 m/s; one fix 2 m/s off, which its receiver flags with sAcc 3 m/s.
        let run = |acc: &dyn Fn(usize) -> Option<f64>, off: f64| {
            let mut s = Smoother::default();
            let mut out = vec![];
            for i in 0..40 {
                let mut r = raw(i as f64 * 0.1, if i == 20 { 10.0 + off } else { 10.0 });
                r.speed_acc_mps = acc(i);
                s.push(r, &mut out);
            }
            s.flush(&mut out);
            out[20].v_mps
        };
        let flagged = run(&|i| Some(if i == 20 { 3.0 } else { 0.05 }), 2.0);
        let unweighted = run(&|_| None, 2.0);
        assert!((flagged - 10.0).abs() < 0.001, "{flagged}");
        assert!((unweighted - 10.0).abs() > 0.1, "{unweighted}");
        // One accuracy throughout: the unweighted fit.
        let same = run(&|_| Some(0.3), 2.0);
        assert!((same - unweighted).abs() < 1e-9, "{same} {unweighted}");
    }
}
