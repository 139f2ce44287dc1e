//! Smoothed speed and acceleration from GNSS fixes: a local linear least-squares fit over a
//! centred window of about 1 s (the first-order Savitzky–Golay filter, written for uneven
//! sample times), never a raw difference of successive speeds.
//!
//! A sample is released when the window after it is complete (half a window of latency), or
//! when the stream ends or has a gap longer than [`MAX_GAP_S`]; near such edges the window is
//! one-sided. Grade (rise over run, already smoothed by `core::derive`), heading and the brake
//! flag ride along unchanged.

use std::collections::VecDeque;

/// Full window width, seconds.
pub const WINDOW_S: f64 = 1.0;
/// A longer silence between fixes ends the window (the smoother restarts after it).
pub const MAX_GAP_S: f64 = 0.5;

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
}

impl Smoother {
    /// Add a sample; released samples are appended to `out` in time order. A sample that does
    /// not move time forward is ignored (duplicate fix).
    pub fn push(&mut self, r: Raw, out: &mut Vec<Kin>) {
        if let Some(last) = self.buf.back() {
            if r.t_s <= last.t_s || !r.t_s.is_finite() || !r.v_mps.is_finite() {
                return;
            }
            if r.t_s - last.t_s > MAX_GAP_S {
                self.flush(out);
            }
        }
        self.buf.push_back(r);
        let half = WINDOW_S / 2.0;
        while self.next < self.buf.len() {
            let t = self.buf[self.next].t_s;
            if r.t_s - t < half {
                break;
            }
            self.release(out, true);
        }
        // Keep only what future windows can reach.
        while self.next > 0 && self.buf.front().is_some_and(|f| r.t_s - f.t_s > WINDOW_S) {
            self.buf.pop_front();
            self.next -= 1;
        }
    }

    /// Release everything held (end of stream or a gap).
    pub fn flush(&mut self, out: &mut Vec<Kin>) {
        while self.next < self.buf.len() {
            self.release(out, false);
        }
        self.buf.clear();
        self.next = 0;
    }

    fn release(&mut self, out: &mut Vec<Kin>, more_follow: bool) {
        let c = self.buf[self.next];
        let half = WINDOW_S / 2.0;
        let (mut n, mut st, mut sv, mut stt, mut stv) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for s in self
            .buf
            .iter()
            .filter(|s| (s.t_s - c.t_s).abs() <= half + 1e-9)
        {
            let x = s.t_s - c.t_s;
            n += 1.0;
            st += x;
            sv += s.v_mps;
            stt += x * x;
            stv += x * s.v_mps;
        }
        let den = n * stt - st * st;
        let (v, a) = if n >= 3.0 && den > 1e-12 {
            let slope = (n * stv - st * sv) / den;
            let intercept = (sv - slope * st) / n;
            (intercept, slope)
        } else {
            (c.v_mps, 0.0)
        };
        let dt = match self.buf.get(self.next + 1) {
            Some(nx) => nx.t_s - c.t_s,
            None if more_follow => 0.0,
            None => 0.0,
        };
        out.push(Kin {
            raw: c,
            v_mps: v.max(0.0),
            a_mps2: a,
            dt_s: dt,
        });
        self.next += 1;
    }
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
        // A raw difference would give about 4 m/s²; the 1 s fit about 0.01.
        assert!(rms < 0.05, "{rms}");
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
