//! A channel's timing from running statistics: `inspect` kept every log time (8 bytes a
//! message, then a copy to sort), and a 1.45 MB file of zstd chunks holding 40 M tiny
//! messages took it to 974 MB. These accumulators take a bounded amount of memory whatever
//! the message count: a histogram of messages per second (distinct counts only) and a
//! histogram of the intervals between messages — exact while it has at most
//! [`EXACT_INTERVALS`] distinct values, then in logarithmic bins 1/64 of an octave wide
//! (1.1 %), at most 64 × 64 of them.
//!
//! The intervals are taken in file order: a message earlier than the channel's latest counts
//! as an interval of 0 (writers keep a channel's log times in order; roadlog's recorder does).

use std::collections::BTreeMap;

/// Distinct interval values kept exactly before switching to logarithmic bins.
const EXACT_INTERVALS: usize = 4096;
/// Seconds kept open for late messages before their count is final.
const OPEN_SECONDS: usize = 4;

#[derive(Debug, Default)]
pub struct TimeStats {
    first: Option<u64>,
    latest: u64,
    /// Second (since `first`) → messages in it, for the seconds still open.
    open: BTreeMap<u64, u64>,
    /// Messages in a second → how many seconds had that many.
    per_second: BTreeMap<u64, u64>,
    intervals: Intervals,
    count: u64,
    min: u64,
    max_interval: u64,
}

/// Interval (ns) → how many, exact or binned.
#[derive(Debug)]
enum Intervals {
    Exact(BTreeMap<u64, u64>),
    Binned(BTreeMap<u32, u64>),
}

impl Default for Intervals {
    fn default() -> Self {
        Intervals::Exact(BTreeMap::new())
    }
}

/// The logarithmic bin of `v` (1/64 octave); 0 for 0.
fn bin(v: u64) -> u32 {
    if v == 0 {
        return 0;
    }
    let e = 63 - v.leading_zeros();
    let m = if e >= 6 {
        (v >> (e - 6)) & 63
    } else {
        (v << (6 - e)) & 63
    };
    1 + e * 64 + m as u32
}

/// The smallest value in bin `b`.
fn bin_floor(b: u32) -> u64 {
    if b == 0 {
        return 0;
    }
    let (e, m) = ((b - 1) / 64, u64::from((b - 1) % 64));
    if e >= 6 {
        (64 + m) << (e - 6)
    } else {
        (64 + m) >> (6 - e)
    }
}

impl Intervals {
    fn add(&mut self, v: u64) {
        match self {
            Intervals::Exact(m) => {
                *m.entry(v).or_default() += 1;
                if m.len() > EXACT_INTERVALS {
                    let mut b = BTreeMap::new();
                    for (&v, &n) in m.iter() {
                        *b.entry(bin(v)).or_default() += n;
                    }
                    *self = Intervals::Binned(b);
                }
            }
            Intervals::Binned(b) => *b.entry(bin(v)).or_default() += 1,
        }
    }

    /// (value, count) pairs in rising order (a bin by its floor).
    fn pairs(&self) -> Vec<(u64, u64)> {
        match self {
            Intervals::Exact(m) => m.iter().map(|(&v, &n)| (v, n)).collect(),
            Intervals::Binned(b) => b.iter().map(|(&k, &n)| (bin_floor(k), n)).collect(),
        }
    }
}

/// What [`TimeStats::finish`] gives.
#[derive(Debug, Default, PartialEq)]
pub struct Timing {
    pub periodic: bool,
    pub nominal_period_s: Option<f64>,
    pub rate_hz: Option<f64>,
    pub gaps: u64,
    pub longest_gap_s: f64,
}

impl TimeStats {
    pub fn add(&mut self, t: u64) {
        self.count += 1;
        let first = *self.first.get_or_insert(t);
        if self.count > 1 {
            let d = t.saturating_sub(self.latest);
            self.intervals.add(d);
            self.max_interval = self.max_interval.max(d);
            self.min = self.min.min(t);
        } else {
            self.min = t;
        }
        self.latest = self.latest.max(t);
        *self
            .open
            .entry(t.saturating_sub(first) / 1_000_000_000)
            .or_default() += 1;
        while self.open.len() > OPEN_SECONDS {
            if let Some((_, n)) = self.open.pop_first() {
                *self.per_second.entry(n).or_default() += 1;
            }
        }
    }

    /// Periodicity, nominal period, rate and gaps. A channel is periodic when, over the
    /// seconds in which it has messages, the count per second is steady (80 % of those
    /// seconds within half the median count, ±1), and either it sends at least two a second
    /// or it is present in at least half of its span's seconds: a 100 Hz fix stream with a
    /// long fix loss is periodic (the loss is a gap), a coast-down verdict now and then is
    /// not. Gaps are intervals longer than twice the 90th-percentile interval (bursts of
    /// several messages at one instant, as CAN pairs or the smoother's released samples, do
    /// not count as gaps).
    pub fn finish(mut self) -> Timing {
        let span_ns = self.latest - self.min;
        let mut out = Timing::default();
        if self.count < 4 {
            return out;
        }
        while let Some((_, n)) = self.open.pop_first() {
            *self.per_second.entry(n).or_default() += 1;
        }
        let seconds: u64 = self.per_second.values().sum();
        let m = nth(self.per_second.iter().map(|(&c, &n)| (c, n)), seconds / 2) as f64;
        let steady: u64 = self
            .per_second
            .iter()
            .filter(|(c, _)| (**c as f64 - m).abs() <= 0.5 * m + 1.0)
            .map(|(_, n)| n)
            .sum();
        let span_seconds = span_ns / 1_000_000_000 + 1;
        let dense = m >= 2.0 || 2 * seconds >= span_seconds;
        out.periodic = dense && steady * 10 >= seconds * 8;
        if !out.periodic {
            return out;
        }
        out.nominal_period_s = Some(1.0 / m);
        if span_ns > 0 {
            out.rate_hz = Some((self.count - 1) as f64 / (span_ns as f64 / 1e9));
        }
        let pairs = self.intervals.pairs();
        let total: u64 = pairs.iter().map(|p| p.1).sum();
        let p90 = nth(pairs.iter().copied(), (total * 9) / 10);
        let gaps: Vec<(u64, u64)> = pairs
            .into_iter()
            .filter(|&(v, _)| v > 2 * p90 && v > 0)
            .collect();
        out.gaps = gaps.iter().map(|g| g.1).sum();
        if out.gaps > 0 {
            // The longest interval is a gap whenever there is one.
            out.longest_gap_s = self.max_interval as f64 / 1e9;
        }
        out
    }
}

/// The value at 0-based rank `k` of a histogram given as rising (value, count) pairs.
fn nth(pairs: impl Iterator<Item = (u64, u64)>, k: u64) -> u64 {
    let mut seen = 0;
    let mut last = 0;
    for (v, n) in pairs {
        last = v;
        seen += n;
        if seen > k {
            return v;
        }
    }
    last
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bins_hold_their_values() {
        for v in [
            1u64,
            2,
            3,
            63,
            64,
            65,
            1000,
            10_000_000,
            1 << 40,
            u64::MAX / 3,
        ] {
            let b = bin(v);
            assert!(bin_floor(b) <= v && v < bin_floor(b + 1).max(v + 1), "{v}");
        }
    }

    #[test]
    fn a_steady_stream_with_one_loss() {
        let mut s = TimeStats::default();
        let mut t = 0u64;
        for i in 0..10_000u64 {
            t += if i == 5000 { 2_000_000_000 } else { 10_000_000 };
            s.add(t);
        }
        let r = s.finish();
        assert!(r.periodic);
        assert_eq!(r.nominal_period_s, Some(0.01));
        assert_eq!(r.gaps, 1);
        assert_eq!(r.longest_gap_s, 2.0);
    }

    #[test]
    fn many_distinct_intervals_stay_bounded_and_close() {
        let mut s = TimeStats::default();
        let mut t = 0u64;
        for i in 0..200_000u64 {
            t += 10_000_000 + (i * 7919) % 100_000; // 10 ms with 1 % jitter, all distinct
            if i == 100_000 {
                t += 3_000_000_000;
            }
            s.add(t);
        }
        assert!(matches!(s.intervals, Intervals::Binned(ref b) if b.len() <= 64 * 64));
        let r = s.finish();
        assert!(r.periodic);
        assert_eq!(r.gaps, 1);
        assert!((r.longest_gap_s - 3.01).abs() < 0.05, "{}", r.longest_gap_s);
    }
}
