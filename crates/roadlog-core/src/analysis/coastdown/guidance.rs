//! Guidance for the driver after each coast-down run: the direction of the next run, and how
//! many more pairs the set needs.
//!
//! **Direction.** Pairs are consecutive valid runs 180 ± 25° apart; a valid run that is not
//! in a pair waits for a partner, so the next run must go the opposite way. Otherwise either
//! way starts a new pair.
//!
//! **Pairs needed.** The set's precision after N pairs is `p(N) = t95(N)/√N · s/x̄` for f0 and
//! f2 — the verdict's own rule, with `s` estimated from the pairs so far (see [`scatter`]),
//! never below what the pair fits' covariances alone imply (two pairs give one degree of
//! freedom: by chance their spread can be near 0). A set that is not accepted needs at least one more
//! pair: the estimate is the smallest N ≥ max(pairs + 1, min_pairs, 2) with
//! `p(N) ≤ max_precision_pct`, searched up to [`GUIDANCE_MAX_PAIRS`]; an accepted set
//! needs none.

use super::fit;
use crate::results::{CoastGuidance, CoastRun, GUIDANCE_MAX_PAIRS};

/// What the set's pairs show for one coefficient (f0 or f2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scatter {
    pub mean: f64,
    /// Standard deviation of a pair's value (the verdict's `s`).
    pub sd: f64,
    /// The standard deviation of a pair's value the fits' covariances imply (noise alone).
    pub noise_sd: Option<f64>,
}

impl Scatter {
    /// The relative scatter used for the estimate, in percent.
    fn cv_pct(&self) -> Option<f64> {
        let sd = self.sd.max(self.noise_sd.unwrap_or(0.0));
        (self.mean.abs() > 0.0 && sd.is_finite()).then(|| sd / self.mean.abs() * 100.0)
    }
}

/// The scatter of a pair's value over the pairs, from the pairs' `values`, the differences
/// `diffs` of their two runs' single fits (one per pair, when every pair has them) and the
/// noise floor from their standard errors `se`; `None` below two pairs.
///
/// Two estimates of the same variance are pooled: the pairs' values, and the differences
/// within each pair. A run's value is the truth, plus a bias of its direction (grade, the
/// mean wind; the same in every pair), plus the run's own error (the wind of the moment,
/// noise) of variance σ². A pair's value has variance σ²/2; the difference of its runs has
/// the bias as its mean and variance 2σ², so its sample variance / 4 estimates σ²/2 too,
/// with as many degrees of freedom again (after two pairs: 2 instead of 1).
pub fn scatter(values: &[f64], diffs: Option<Vec<f64>>, se: Option<Vec<f64>>) -> Option<Scatter> {
    let (mean, sd_values) = fit::mean_sd(values)?;
    let sd = match diffs.as_deref().and_then(fit::mean_sd) {
        Some((_, sd_diffs)) => ((sd_values.powi(2) + sd_diffs.powi(2) / 4.0) / 2.0).sqrt(),
        None => sd_values,
    };
    let noise_sd = se
        .filter(|v| !v.is_empty())
        .map(|v| (v.iter().map(|e| e * e).sum::<f64>() / v.len() as f64).sqrt());
    Some(Scatter { mean, sd, noise_sd })
}

/// The smallest number of pairs, at least `max(pairs_now + 1, min_pairs, 2)` (the set is
/// not accepted yet), whose precision at the relative scatter `cv_pct` is within
/// `max_precision_pct`; `None` beyond [`GUIDANCE_MAX_PAIRS`].
pub fn pairs_needed(
    cv_pct: f64,
    pairs_now: usize,
    min_pairs: usize,
    max_precision_pct: f64,
) -> Option<usize> {
    let from = (pairs_now + 1).max(min_pairs).max(2);
    (from..=GUIDANCE_MAX_PAIRS.max(from))
        .find(|&n| fit::student_t95(n) / (n as f64).sqrt() * cv_pct <= max_precision_pct)
}

/// The runs the set is built from, as the guidance needs them.
pub struct SetState<'a> {
    /// Valid runs so far.
    pub valid_runs: usize,
    /// The valid run waiting for its partner, if any.
    pub waiting: Option<&'a CoastRun>,
    pub pairs: usize,
    /// f0 and f2 over the pairs (`None` below two pairs).
    pub scatter: [Option<Scatter>; 2],
    pub accepted: bool,
    pub min_pairs: usize,
    pub max_precision_pct: f64,
}

/// The advice after the runs so far.
pub fn advise(s: &SetState) -> CoastGuidance {
    let waiting = s.waiting;
    let next_heading_deg = waiting
        .and_then(|r| r.heading_deg)
        .map(|h| (h + 180.0).rem_euclid(360.0));
    let n = s.pairs;
    let needed = if s.accepted {
        Some(n)
    } else {
        let each: Option<Vec<usize>> = s
            .scatter
            .iter()
            .map(|c| {
                let cv = c.as_ref()?.cv_pct()?;
                pairs_needed(cv, n, s.min_pairs, s.max_precision_pct)
            })
            .collect();
        each.and_then(|v| v.into_iter().max())
    };
    let next = match (waiting, next_heading_deg) {
        (Some(r), Some(h)) => format!("next: heading {h:.0}° to pair run {}", r.index),
        _ if s.accepted => "coast-downs done".to_string(),
        _ if s.valid_runs == 0 => "next: a first run, either way".to_string(),
        _ => "next: a new pair, either way".to_string(),
    };
    let estimate = match needed {
        _ if s.accepted => format!("accepted with {n} pairs"),
        Some(k) => format!(
            "about {} more {} to be accepted (at least {} pairs, precision within {} %)",
            k - n,
            if k - n == 1 { "pair" } else { "pairs" },
            s.min_pairs,
            s.max_precision_pct
        ),
        None if n >= 2 && s.scatter.iter().all(Option::is_some) => format!(
            "the pairs scatter too much for {} % within {GUIDANCE_MAX_PAIRS} pairs: check the wind, the traffic and the stretch",
            s.max_precision_pct
        ),
        None => format!(
            "at least {} more, an estimate after 2 pairs",
            s.min_pairs.max(2).saturating_sub(n)
        ),
    };
    CoastGuidance {
        next_heading_deg,
        pairs_with_run: waiting.map(|r| r.index),
        pairs_needed: needed,
        pairs_more: needed.map(|k| k - n),
        advice: format!("{next}; {estimate}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_estimate_is_the_first_pair_count_within_the_precision() {
        // p(N) = t95(N)/√N · cv: cv 1.5 % → N = 4: 3.182/2·1.5 = 2.39; N = 5: 2.776/√5·1.5 = 1.86.
        assert_eq!(pairs_needed(1.5, 2, 3, 2.0), Some(5));
        // A small scatter: min_pairs decides.
        assert_eq!(pairs_needed(0.1, 1, 3, 2.0), Some(3));
        // A set not accepted needs at least one pair more than it has.
        assert_eq!(pairs_needed(0.1, 7, 3, 2.0), Some(8));
        assert_eq!(pairs_needed(0.1, 3, 3, 2.0), Some(4));
        // Too much scatter: no estimate.
        assert_eq!(pairs_needed(50.0, 2, 3, 2.0), None);
    }

    #[test]
    fn the_fits_noise_is_a_floor_for_the_scatter() {
        let s = Scatter {
            mean: 100.0,
            sd: 0.01,
            noise_sd: Some(2.0),
        };
        assert_eq!(s.cv_pct(), Some(2.0));
    }
}
