//! Online coast-down detection and road-load fit.
//!
//! **Candidates.** A candidate starts on the first smoothed sample that is decelerating
//! (a < −0.02 m/s²) above 2 m/s with the brake-trigger off and, when a drive-torque signal
//! is mapped, |torque| below `torque_max_nm` (the last value within 1 s). It ends on the
//! brake flag, drive torque, the speed falling below 2 m/s, the heading leaving
//! ±`heading_tol_deg` of its start, a gap in the fixes over 2 s, a rise (the least-squares
//! slope of the raw speeds over the last 2 s at or above +0.05 m/s²) or a level stretch
//! (over the last 4 s at or above −0.02 m/s²): never one noisy sample (`segment`, with the
//! noise figures). So the rule means the same at 10 and at 100 Hz, and one manoeuvre is one
//! candidate.
//!
//! **Runs.** A candidate is a *run* when it started at or above `gate_high_kmh` and got
//! down to `gate_low_kmh` (the speed gates); the rest are counted by reason
//! (`CoastSet::candidate_reasons`), not listed. A run is the whole deceleration, below the
//! low gate too (the slowest speeds carry most of f0). A run's edges are moved to the kinks of a
//! broken line fitted to its first and last seconds (where the deceleration began, where
//! the rise began). A run is valid, or not with the first failing rule: duration ≥
//! `min_duration_s` (4 s), v_start²/v_end² ≥ `min_v2_ratio` (2), peak deceleration ≤ 0.2 g,
//! mean deceleration between ⅓ and 3× what the configured road load (plus the measured
//! grade) predicts, a fit that converges to f0 > 0, f2 > 0, and fitted f0 and f2 each
//! within 0.2–5× the configured vehicle's (braking shows as a huge f0).
//!
//! **Fit (per run).** Levenberg–Marquardt of the integrated solution of
//! `m_eff·dv/dt = −(f0 + f1·v + f2·v²) − m·g·sin θ` to the raw GNSS speeds (v0, f0, f1, f2;
//! f1 fixed to 0 when `fit_f1 = false`) on one sample per 40 ms at most. θ is 0 with
//! `grade = "paired"` (the default: the pair fit takes a constant grade out) and the fix's
//! grade with `grade = "measured"`. Nothing differentiates raw speed. The regulatory
//! time-in-band method (5 km/h bands of ±2.5 km/h on the smoothed speed, F_j =
//! m_eff·2Δv/Δt_j − m·g·sin θ̄, least squares in v) is computed as a cross-check.
//!
//! **Pairs and the set** (`pair`, `set`). Consecutive valid runs whose headings differ by
//! 180 ± 25° form a pair, fitted jointly: shared f0, f1, f2, an along-road wind w (air speed
//! v + w one way, v − w the other) and, with a paired grade, a force ±δ. The set is the mean
//! over pairs with its precision `p = t95(n)/√n · s/x̄` (70/220/EEC form) for f0 and f2, the
//! larger reported; accepted when pairs ≥ `min_pairs` and p ≤ `max_precision_pct`. Without
//! any pair, single runs are averaged and `paired` is false. Crr = f0/(m·g),
//! Cd = 2·f2/(ρ·A).

pub mod guidance;
mod pair;
mod run;
mod segment;
mod set;
mod trace;

use super::fit;
use super::setup::{CoastdownConfig, GradeSource, Vehicle};
use super::smooth::Kin;
pub use crate::results::{CoastPair, CoastRun, CoastSet, Coefficients};
use std::collections::{BTreeMap, VecDeque};
pub use trace::RunTrace;

const START_DECEL: f64 = -0.02;
/// Below this speed (m/s) a candidate ends: GNSS speed and heading lose their meaning.
const MIN_SPEED: f64 = 2.0;
const REPORT_MIN_S: f64 = 2.0;
const TORQUE_FRESH_S: f64 = 1.0;
const FIT_PERIOD_S: f64 = 0.01;
/// A longer silence between fixes ends a candidate (shorter ones are coasted through: the
/// fit integrates across them).
const MAX_RUN_GAP_S: f64 = 2.0;
/// The lowest smoothed speed of `s`, km/h.
fn lowest_kmh(s: &[Kin]) -> f64 {
    s.iter().map(|k| k.v_mps).fold(f64::INFINITY, f64::min) * 3.6
}

/// Air speeds are kept this long (longer than any coast) and at most this many.
const AIR_KEEP_S: f64 = 900.0;
const AIR_KEEP_MAX: usize = 200_000;
/// Air speeds beyond this (m/s) are not readings of a coasting vehicle's air.
const MAX_AIR_MPS: f64 = 100.0;
/// A fit sample takes the anemometer's reading within this much time of it.
const AIR_MATCH_S: f64 = 0.5;

#[derive(Debug, Clone)]
struct Candidate {
    samples: Vec<Kin>,
    heading0: Option<f64>,
}

/// A valid run's fit samples, kept until it is paired or cannot be any more.
#[derive(Debug, Clone)]
struct Waiting {
    index: usize,
    heading_deg: Option<f64>,
    data: run::FitData,
    fit: Coefficients,
}

#[derive(Debug, Clone)]
pub struct CoastDown {
    v: Vehicle,
    cfg: CoastdownConfig,
    origin_s: Option<f64>,
    cur: Option<Candidate>,
    runs: Vec<CoastRun>,
    torque: Option<(f64, f64)>,
    /// The anemometer's air speeds (time, m/s) of the last [`AIR_KEEP_S`], for the fit.
    air: VecDeque<(f64, f64)>,
    /// Candidates that were not runs, by reason.
    not_runs: BTreeMap<String, usize>,
    waiting: Option<Waiting>,
    pairs: Vec<CoastPair>,
    /// Keep each reported run's samples in `traces` (offline only: it grows with every run).
    pub keep_traces: bool,
    traces: Vec<RunTrace>,
}

fn heading_diff(a: f64, b: f64) -> f64 {
    ((a - b + 540.0).rem_euclid(360.0) - 180.0).abs()
}

impl CoastDown {
    pub fn new(v: Vehicle, cfg: CoastdownConfig) -> Self {
        Self {
            v,
            cfg,
            origin_s: None,
            cur: None,
            runs: vec![],
            torque: None,
            air: VecDeque::new(),
            not_runs: BTreeMap::new(),
            waiting: None,
            pairs: vec![],
            keep_traces: false,
            traces: vec![],
        }
    }

    /// The candidate in progress once it has lasted the 2 s that make it reportable and
    /// started at or above the high gate: (start time since the first fix, start speed
    /// km/h).
    pub fn in_run(&self) -> Option<(f64, f64)> {
        let c = self.cur.as_ref()?;
        let (k, last) = (c.samples.first()?, c.samples.last()?);
        (last.raw.t_s - k.raw.t_s >= REPORT_MIN_S && k.v_mps * 3.6 >= self.cfg.gate_high_kmh)
            .then(|| (k.raw.t_s - self.origin_s.unwrap_or(0.0), k.v_mps * 3.6))
    }

    /// The runs so far (candidates that passed the speed gates), valid or not.
    pub fn runs(&self) -> &[CoastRun] {
        &self.runs
    }

    /// The samples of each reported run (empty unless `keep_traces`).
    pub fn traces(&self) -> &[RunTrace] {
        &self.traces
    }

    /// The latest drive torque (N·m) at time `t_s`.
    pub fn on_torque(&mut self, t_s: f64, torque_nm: f64) {
        self.torque = Some((t_s, torque_nm));
    }

    /// The anemometer's air speed along the vehicle (m/s) at time `t_s`.
    pub fn on_air_speed(&mut self, t_s: f64, air_mps: f64) {
        // A reading no vehicle meets (a broken probe, a wrong scale) is not used.
        let plausible = air_mps.is_finite() && air_mps.abs() <= MAX_AIR_MPS;
        if !(t_s.is_finite() && plausible) || self.air.back().is_some_and(|b| t_s <= b.0) {
            return;
        }
        self.air.push_back((t_s, air_mps));
        while self.air.len() > AIR_KEEP_MAX
            || self.air.front().is_some_and(|f| t_s - f.0 > AIR_KEEP_S)
        {
            self.air.pop_front();
        }
    }

    /// The anemometer's reading nearest `t_s`, within [`AIR_MATCH_S`].
    fn air_at(&self, t_s: f64) -> Option<f64> {
        let i = self.air.partition_point(|a| a.0 < t_s);
        [i.checked_sub(1), Some(i)]
            .into_iter()
            .flatten()
            .filter_map(|j| self.air.get(j))
            .filter(|a| (a.0 - t_s).abs() <= AIR_MATCH_S)
            .min_by(|x, y| (x.0 - t_s).abs().total_cmp(&(y.0 - t_s).abs()))
            .map(|a| a.1)
    }

    /// Sets the stream origin (first fix time) so run times are relative to it.
    pub fn set_origin(&mut self, t_s: f64) {
        self.origin_s.get_or_insert(t_s);
    }

    /// What ends (or forbids) a candidate at this sample regardless of its history.
    fn hard_stop(&self, k: &Kin) -> Option<&'static str> {
        let torque_ok = match self.torque {
            Some((t, q)) if k.raw.t_s - t <= TORQUE_FRESH_S => q.abs() <= self.cfg.torque_max_nm,
            _ => true,
        };
        if k.raw.brake == Some(true) {
            Some("brake")
        } else if !torque_ok {
            Some("drive torque")
        } else if k.v_mps < MIN_SPEED {
            Some("slow")
        } else {
            None
        }
    }

    /// Feed one smoothed sample; returns a finished run when one ends here.
    pub fn push(&mut self, k: &Kin) -> Option<CoastRun> {
        self.set_origin(k.raw.t_s);
        let stop = self.hard_stop(k);
        let mut finished = None;
        let mut closed = false;
        if let Some(c) = self.cur.as_mut() {
            let turning = match (c.heading0, k.raw.heading_deg) {
                (Some(h0), Some(h)) => heading_diff(h, h0) > self.cfg.heading_tol_deg,
                _ => false,
            };
            let gap = c
                .samples
                .last()
                .is_some_and(|l| k.raw.t_s - l.raw.t_s > MAX_RUN_GAP_S);
            let mut reason = stop
                .or(turning.then_some("turning"))
                .or(gap.then_some("gap"));
            if reason.is_none() {
                c.samples.push(*k);
                reason = segment::stopped_decelerating(&c.samples);
            }
            if let Some(r) = reason {
                let c = self.cur.take().expect("candidate present");
                finished = self.close(c, r);
                closed = true;
            }
        }
        if self.cur.is_none() && !closed && stop.is_none() && k.a_mps2 < START_DECEL {
            self.cur = Some(Candidate {
                samples: vec![*k],
                heading0: k.raw.heading_deg,
            });
        }
        finished
    }

    /// End of stream: close a run in progress.
    pub fn finish(&mut self) -> Option<CoastRun> {
        let c = self.cur.take()?;
        self.close(c, "end of data")
    }

    /// After [`Self::finish`], when another recording follows: its torque gate starts
    /// without this one's last torque, and no run of this recording pairs with one of the
    /// next. The runs and pairs so far are kept.
    pub fn forget_stream(&mut self) {
        self.torque = None;
        self.air.clear();
        self.waiting = None;
    }

    fn not_a_run(&mut self, why: String) -> Option<CoastRun> {
        *self.not_runs.entry(why).or_default() += 1;
        None
    }

    fn close(&mut self, c: Candidate, ended_by: &str) -> Option<CoastRun> {
        let (first, last) = (c.samples.first()?, c.samples.last()?);
        if last.raw.t_s - first.raw.t_s < REPORT_MIN_S {
            return self.not_a_run("shorter than 2 s".into());
        }
        let v_top = c
            .samples
            .iter()
            .take_while(|k| k.raw.t_s <= first.raw.t_s + segment::RISE_WINDOW_S)
            .map(|k| k.v_mps)
            .fold(0.0, f64::max);
        if v_top * 3.6 < self.cfg.gate_high_kmh {
            return self.not_a_run("started below the high gate".into());
        }
        if lowest_kmh(&c.samples) > self.cfg.gate_low_kmh {
            return self.not_a_run(format!("did not reach the low gate (ended by {ended_by})"));
        }
        let samples = segment::trim_start(&c.samples);
        let (samples, ended_by) = match ended_by {
            "rise" | "level" => (segment::trim_end(samples), ended_by),
            // The flags end a run where they rose; without a brake flag, braking is found
            // by its kink.
            "brake" | "torque" => (samples, ended_by),
            _ => match segment::trim_braking(samples) {
                (cut, true) => (cut, "braking"),
                (same, false) => (same, ended_by),
            },
        };
        // Again after the trims: a run cut at its braking may end above the gate.
        if lowest_kmh(samples) > self.cfg.gate_low_kmh {
            return self.not_a_run(format!("did not reach the low gate (ended by {ended_by})"));
        }
        let c = Candidate {
            samples: samples.to_vec(),
            heading0: samples
                .first()
                .and_then(|k| k.raw.heading_deg)
                .or(c.heading0),
        };
        let mut fit_curve = vec![];
        let (run, data) = self.evaluate(&c, ended_by, &mut fit_curve);
        if self.keep_traces {
            let trace = self.trace(&c.samples, run.index, fit_curve);
            self.traces.push(trace);
        }
        self.runs.push(run.clone());
        if run.valid
            && let (Some(data), Some(fit)) = (data, run.fit)
        {
            self.pair_with_waiting(&run, data, fit);
        }
        Some(run)
    }

    /// A valid run pairs with the one waiting when they are 180 ± 25° apart; otherwise it
    /// waits in its place (the order of valid runs decides, as the set's rule says).
    fn pair_with_waiting(&mut self, run: &CoastRun, data: run::FitData, fit: Coefficients) {
        let opposite = |w: &Waiting| match (w.heading_deg, run.heading_deg) {
            (Some(x), Some(y)) => (heading_diff(x, y) - 180.0).abs() <= 25.0,
            _ => false,
        };
        match self.waiting.take() {
            Some(w) if opposite(&w) => {
                let p = self.fit_pair([(w.index, &w.data, w.fit), (run.index, &data, fit)]);
                self.pairs.push(p);
            }
            _ => {
                self.waiting = Some(Waiting {
                    index: run.index,
                    heading_deg: run.heading_deg,
                    data,
                    fit,
                })
            }
        }
    }

    fn uses_measured_grade(&self) -> bool {
        self.cfg.grade == GradeSource::Measured
    }
}

#[cfg(test)]
mod tests;
