//! Online coast-down detection and road-load fit.
//!
//! **Detection.** A candidate run starts on the first smoothed sample that is decelerating
//! (a < −0.02 m/s²) above 2 m/s with the brake-trigger off and, when a drive-torque signal
//! is mapped, |torque| below `torque_max_nm` (the last value within 1 s); it lasts while those
//! hold and the heading stays within ±`heading_tol_deg` of its start. Candidates of 2 s or
//! more are reported, valid or not with the first failing rule:
//! duration ≥ `min_duration_s` (4 s), v_start²/v_end² ≥ `min_v2_ratio` (2),
//! peak deceleration ≤ 0.2 g, mean deceleration between ⅓ and 3× what the configured road
//! load (plus the measured grade) predicts, a fit that converges to f0 > 0, f2 > 0, and
//! fitted f0 and f2 each within 0.2–5× the configured vehicle's (braking shows as a huge f0).
//!
//! **Fit (per run).** Levenberg–Marquardt of the integrated solution of
//! `m_eff·dv/dt = −(f0 + f1·v + f2·v²) − m·g·sin θ` to the raw GNSS speeds (v0, f0, f1, f2;
//! f1 fixed to 0 when `fit_f1 = false`), θ from the fix grade, on one sample per 40 ms.
//! Nothing differentiates raw speed. The regulatory time-in-band method (5 km/h bands of ±2.5 km/h on the smoothed
//! speed, F_j = m_eff·2Δv/Δt_j − m·g·sin θ̄, least squares in v) is computed as a cross-check.
//!
//! **Set.** Consecutive valid runs whose headings differ by 180 ± 25° form a pair; a pair's
//! coefficients are the mean of its two runs (grade and the wind term linear in v cancel;
//! a w²·f2 share of the wind stays in f0). The set is the mean over pairs, its precision
//! `p = t95(n)/√n · s/x̄` (70/220/EEC form) for f0 and f2, the larger reported. Accepted
//! when pairs ≥ `min_pairs` and p ≤ `max_precision_pct`. Without any pair, single runs are
//! averaged and `paired` is false. Crr = f0/(m·g), Cd = 2·f2/(ρ·A).

pub mod guidance;
mod set;

use super::fit::{self, RoadLoad};
use super::setup::{CoastdownConfig, Vehicle};
use super::smooth::Kin;
pub use crate::results::{CoastRun, CoastSet, Coefficients};
use serde::Serialize;

const START_DECEL: f64 = -0.02;
const MIN_SPEED: f64 = 2.0;
const REPORT_MIN_S: f64 = 2.0;
const TORQUE_FRESH_S: f64 = 1.0;
const FIT_PERIOD_S: f64 = 0.04;

/// A reported run's samples, for plotting (kept only when asked: `keep_traces`, the offline
/// report). Times are seconds since the first fix, like the run's.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RunTrace {
    pub index: usize,
    /// Raw GNSS speed, one sample per 0.1 s.
    pub t_s: Vec<f64>,
    pub v_kmh: Vec<f64>,
    /// The fitted model's speed over the fit window (at the fit's 25 Hz samples).
    pub fit_t_s: Vec<f64>,
    pub fit_v_kmh: Vec<f64>,
    /// Road-load force from the smoothed speed, two points per second:
    /// (km/h, N) with F = −m_eff·a − m·g·sin θ.
    pub force: Vec<[f64; 2]>,
}

const TRACE_PERIOD_S: f64 = 0.1;
const FORCE_PERIOD_S: f64 = 0.5;

/// One sample per `period` (the first, then each at least `period` after the last kept).
fn every<'a>(s: impl IntoIterator<Item = &'a Kin>, period: f64) -> Vec<&'a Kin> {
    let mut out: Vec<&'a Kin> = vec![];
    for k in s {
        if out
            .last()
            .is_none_or(|p| k.raw.t_s - p.raw.t_s >= period - 1e-6)
        {
            out.push(k);
        }
    }
    out
}

#[derive(Debug, Clone)]
struct Candidate {
    samples: Vec<Kin>,
    heading0: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct CoastDown {
    v: Vehicle,
    cfg: CoastdownConfig,
    origin_s: Option<f64>,
    cur: Option<Candidate>,
    runs: Vec<CoastRun>,
    torque: Option<(f64, f64)>,
    pub short_candidates: u64,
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
            short_candidates: 0,
            keep_traces: false,
            traces: vec![],
        }
    }

    /// The candidate in progress once it has lasted the 2 s that make it reportable:
    /// (start time since the first fix, start speed km/h).
    pub fn in_run(&self) -> Option<(f64, f64)> {
        let c = self.cur.as_ref()?;
        let (k, last) = (c.samples.first()?, c.samples.last()?);
        (last.raw.t_s - k.raw.t_s >= REPORT_MIN_S)
            .then(|| (k.raw.t_s - self.origin_s.unwrap_or(0.0), k.v_mps * 3.6))
    }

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

    /// Sets the stream origin (first fix time) so run times are relative to it.
    pub fn set_origin(&mut self, t_s: f64) {
        self.origin_s.get_or_insert(t_s);
    }

    /// Feed one smoothed sample; returns a finished run when one ends here.
    pub fn push(&mut self, k: &Kin) -> Option<CoastRun> {
        self.set_origin(k.raw.t_s);
        let torque_ok = match self.torque {
            Some((t, q)) if k.raw.t_s - t <= TORQUE_FRESH_S => q.abs() <= self.cfg.torque_max_nm,
            _ => true,
        };
        let stop_reason = if k.raw.brake == Some(true) {
            Some("brake")
        } else if !torque_ok {
            Some("drive torque")
        } else if k.v_mps < MIN_SPEED {
            Some("slow")
        } else if k.a_mps2 >= START_DECEL {
            Some("not decelerating")
        } else {
            None
        };
        let mut finished = None;
        if let Some(c) = self.cur.as_mut() {
            let turning = match (c.heading0, k.raw.heading_deg) {
                (Some(h0), Some(h)) => heading_diff(h, h0) > self.cfg.heading_tol_deg,
                _ => false,
            };
            let gap = c
                .samples
                .last()
                .is_some_and(|l| k.raw.t_s - l.raw.t_s > super::smooth::MAX_GAP_S);
            let reason = stop_reason
                .or(turning.then_some("turning"))
                .or(gap.then_some("gap"));
            match reason {
                Some(r) => {
                    let c = self.cur.take().expect("candidate present");
                    finished = self.close(c, r);
                }
                None => c.samples.push(*k),
            }
        }
        if self.cur.is_none() && stop_reason.is_none() && finished.is_none() {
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
    /// without this one's last torque. The runs so far are kept.
    pub fn forget_stream(&mut self) {
        self.torque = None;
    }

    fn close(&mut self, c: Candidate, ended_by: &str) -> Option<CoastRun> {
        let (first, last) = (c.samples.first()?, c.samples.last()?);
        let duration = last.raw.t_s - first.raw.t_s;
        if duration < REPORT_MIN_S {
            self.short_candidates += 1;
            return None;
        }
        let mut fit_curve = vec![];
        let run = self.evaluate(&c, ended_by, &mut fit_curve);
        if self.keep_traces {
            let trace = self.trace(&c.samples, run.index, fit_curve);
            self.traces.push(trace);
        }
        self.runs.push(run.clone());
        Some(run)
    }

    fn trace(&self, s: &[Kin], index: usize, fit_curve: Vec<[f64; 2]>) -> RunTrace {
        let origin = self.origin_s.unwrap_or(0.0);
        let (m_eff, m_g) = (
            self.v.effective_mass_kg(),
            self.v.total_mass_kg() * self.v.g_mps2,
        );
        let raw = every(s, TRACE_PERIOD_S);
        let edge = super::smooth::WINDOW_S;
        RunTrace {
            index,
            t_s: raw.iter().map(|k| k.raw.t_s - origin).collect(),
            v_kmh: raw.iter().map(|k| k.raw.v_mps * 3.6).collect(),
            fit_t_s: fit_curve.iter().map(|p| p[0] - origin).collect(),
            fit_v_kmh: fit_curve.iter().map(|p| p[1] * 3.6).collect(),
            // Near its ends the smoothing window mixes in the time before and after the
            // coast (the detector starts the run once the window is partly in it): a whole
            // window is left out at each end.
            force: every(
                s.iter().filter(|k| {
                    k.raw.t_s >= s[0].raw.t_s + edge && k.raw.t_s <= s[s.len() - 1].raw.t_s - edge
                }),
                FORCE_PERIOD_S,
            )
            .iter()
            .map(|k| {
                let f = -m_eff * k.a_mps2 - m_g * k.raw.grade.atan().sin();
                [k.v_mps * 3.6, f]
            })
            .collect(),
        }
    }

    /// The run's verdict and fit; `fit_curve` receives the fitted model's speed at the fit's
    /// sample times (absolute seconds, m/s) when a fit was made.
    /// The verdict on a candidate: screening (duration, speed range, deceleration), the
    /// fit, then the judgement of the fitted road load.
    fn evaluate(&self, c: &Candidate, ended_by: &str, fit_curve: &mut Vec<[f64; 2]>) -> CoastRun {
        let s = &c.samples;
        let origin = self.origin_s.unwrap_or(0.0);
        let (first, last) = (s[0], s[s.len() - 1]);
        let mut run = CoastRun {
            index: self.runs.len(),
            start_s: first.raw.t_s - origin,
            end_s: last.raw.t_s - origin,
            v_start_kmh: first.v_mps * 3.6,
            v_end_kmh: last.v_mps * 3.6,
            heading_deg: c.heading0,
            mean_grade: s.iter().map(|k| k.raw.grade).sum::<f64>() / s.len() as f64,
            valid: false,
            reason: String::new(),
            ended_by: ended_by.into(),
            fit: None,
            fit_se: None,
            fit_rmse_mps: None,
            time_in_band: None,
        };
        if let Err(why) = self.screen(s) {
            run.reason = why;
            return run;
        }
        let (rl, rmse, converged, se) = self.fit(s, fit_curve);
        run.fit = Some(Coefficients {
            f0_n: rl.f0,
            f1_n_per_mps: rl.f1,
            f2_n_per_mps2: rl.f2,
        });
        run.fit_se = se;
        run.fit_rmse_mps = Some(rmse);
        run.time_in_band = self.time_in_band(
            s,
            self.v.effective_mass_kg(),
            self.v.total_mass_kg() * self.v.g_mps2,
        );
        match self.judge(rl, converged) {
            Ok(()) => {
                run.valid = true;
                run.reason = "ok".into();
            }
            Err(why) => run.reason = why,
        }
        run
    }

    /// The configured vehicle's road load (f0 = m·g·Crr, f2 = ½·ρ·Cd·A): the fit's start
    /// and the yardstick of what is plausible.
    fn prior(&self) -> (f64, f64) {
        let f0 = self.v.total_mass_kg() * self.v.g_mps2 * self.v.crr;
        let f2 = 0.5 * self.v.air_density_kgpm3 * self.v.cd * self.v.frontal_area_m2;
        (f0, f2)
    }

    /// Screening before the fit: long enough, a wide enough speed range, no braking-like
    /// deceleration, a mean deceleration that road load could give.
    fn screen(&self, s: &[Kin]) -> Result<(), String> {
        let (first, last) = (s[0], s[s.len() - 1]);
        let (v_start, v_end) = (first.v_mps, last.v_mps);
        let duration = last.raw.t_s - first.raw.t_s;
        let m = self.v.total_mass_kg();
        let m_eff = self.v.effective_mass_kg();
        let g = self.v.g_mps2;
        let (prior_f0, prior_f2) = self.prior();
        if duration < self.cfg.min_duration_s {
            return Err(format!(
                "too short: {duration:.1} s < {} s",
                self.cfg.min_duration_s
            ));
        }
        let ratio = (v_start / v_end.max(1e-3)).powi(2);
        if ratio < self.cfg.min_v2_ratio {
            return Err(format!(
                "speed range too narrow: v² ratio {ratio:.2} < {}",
                self.cfg.min_v2_ratio
            ));
        }
        let peak = s.iter().map(|k| -k.a_mps2).fold(0.0, f64::max);
        if peak > 0.2 * g {
            return Err(format!("deceleration {peak:.2} m/s² above 0.2 g: braking?"));
        }
        let mean_a = s.iter().map(|k| -k.a_mps2).sum::<f64>() / s.len() as f64;
        let expected = s
            .iter()
            .map(|k| {
                let vr = k.v_mps + self.v.wind_mps;
                (prior_f0 + prior_f2 * vr * vr + m * g * k.raw.grade.atan().sin()) / m_eff
            })
            .sum::<f64>()
            / s.len() as f64;
        if expected > 0.0 && !(expected / 3.0..=expected * 3.0).contains(&mean_a) {
            return Err(format!(
                "mean deceleration {mean_a:.3} m/s² is not road load (expected about {expected:.3}): braking, drive or wrong vehicle mass?"
            ));
        }
        Ok(())
    }

    /// Levenberg–Marquardt of the integrated road-load model on the raw speeds: the road
    /// load, the fit's RMS residual (m/s), whether it converged and the standard errors of
    /// f0, f1, f2 from the fit's covariance. With `keep_traces`, the model's speeds go to
    /// `fit_curve`.
    fn fit(
        &self,
        s: &[Kin],
        fit_curve: &mut Vec<[f64; 2]>,
    ) -> (RoadLoad, f64, bool, Option<Coefficients>) {
        let (first, last) = (s[0], s[s.len() - 1]);
        let m = self.v.total_mass_kg();
        let m_eff = self.v.effective_mass_kg();
        let g = self.v.g_mps2;
        let (prior_f0, prior_f2) = self.prior();
        // The detector decides on smoothed values, so the candidate's first and last half
        // window may hold samples from before the coast began or after it ended: they are
        // left out of the fit. Successive GNSS speeds are correlated (the receiver smooths
        // them), so the fit uses one sample per 40 ms (25 Hz), the top of the 10–25 Hz the
        // literature advises.
        let half = super::smooth::WINDOW_S / 2.0;
        let core = every(
            s.iter()
                .filter(|k| k.raw.t_s >= first.raw.t_s + half && k.raw.t_s <= last.raw.t_s - half),
            FIT_PERIOD_S,
        );
        let t0 = core.first().map_or(first.raw.t_s, |k| k.raw.t_s);
        let t: Vec<f64> = core.iter().map(|k| k.raw.t_s - t0).collect();
        let vr: Vec<f64> = core.iter().map(|k| k.raw.v_mps).collect();
        let sin: Vec<f64> = core.iter().map(|k| k.raw.grade.atan().sin()).collect();
        let fit_f1 = self.cfg.fit_f1;
        let to_rl = |p: &[f64]| RoadLoad {
            f0: p[1],
            f1: if fit_f1 { p[3] } else { 0.0 },
            f2: p[2],
        };
        let residuals = |p: &[f64]| -> Vec<f64> {
            fit::coast_speeds(to_rl(p), p[0], &t, &sin, m_eff, m * g)
                .iter()
                .zip(&vr)
                .map(|(a, b)| a - b)
                .collect()
        };
        let mut start = vec![
            vr.first().copied().unwrap_or(first.v_mps),
            prior_f0,
            prior_f2,
        ];
        let mut h = vec![1e-5, 1e-3, 1e-5];
        if fit_f1 {
            start.push(0.0);
            h.push(1e-4);
        }
        let r = fit::levenberg_marquardt(residuals, &start, &h, 200);
        let rl = to_rl(&r.params);
        let se = fit::standard_errors(residuals, &r.params, &h).map(|e| Coefficients {
            f0_n: e[1],
            f1_n_per_mps: if fit_f1 { e[3] } else { 0.0 },
            f2_n_per_mps2: e[2],
        });
        if self.keep_traces {
            let model = fit::coast_speeds(rl, r.params[0], &t, &sin, m_eff, m * g);
            *fit_curve = t.iter().zip(model).map(|(t, v)| [t + t0, v]).collect();
        }
        (rl, r.rmse, r.converged, se)
    }

    /// Judgement of a fitted road load: physical (converged, f0 and f2 positive) and
    /// plausible (within 0.2–5× the configured vehicle's; braking or drive shows up as a
    /// road load far from any plausible one).
    fn judge(&self, rl: RoadLoad, converged: bool) -> Result<(), String> {
        if !(converged && rl.f0 > 0.0 && rl.f2 > 0.0) {
            return Err(format!(
                "fit did not give a physical road load (f0 {:.1} N, f2 {:.4} N/(m/s)²)",
                rl.f0, rl.f2
            ));
        }
        let (prior_f0, prior_f2) = self.prior();
        let (k0, k2) = (rl.f0 / prior_f0, rl.f2 / prior_f2);
        if !(0.2..=5.0).contains(&k0) || !(0.2..=5.0).contains(&k2) {
            return Err(format!(
                "fitted road load implausible ({k0:.1}× the configured rolling resistance, {k2:.1}× the aerodynamic drag): braking or drive?"
            ));
        }
        Ok(())
    }

    fn time_in_band(&self, s: &[Kin], m_eff: f64, m_g: f64) -> Option<Coefficients> {
        let half = 2.5 / 3.6;
        let crossing = |u: f64| -> Option<(usize, f64)> {
            let i = s.iter().position(|k| k.v_mps <= u)?;
            if i == 0 {
                return None;
            }
            let (a, b) = (s[i - 1], s[i]);
            let f = (a.v_mps - u) / (a.v_mps - b.v_mps).max(1e-12);
            Some((i, a.raw.t_s + f * (b.raw.t_s - a.raw.t_s)))
        };
        let (v_hi, v_lo) = (s[0].v_mps * 3.6, s[s.len() - 1].v_mps * 3.6);
        let mut rows = vec![];
        let mut y = vec![];
        let mut c = ((v_lo + 2.5) / 5.0).ceil() * 5.0;
        while c + 2.5 <= v_hi {
            let (u_hi, u_lo) = (c / 3.6 + half, c / 3.6 - half);
            if let (Some((i0, t0)), Some((i1, t1))) = (crossing(u_hi), crossing(u_lo))
                && t1 > t0
            {
                let sin = s[i0..i1.max(i0 + 1)]
                    .iter()
                    .map(|k| k.raw.grade.atan().sin())
                    .sum::<f64>()
                    / (i1.max(i0 + 1) - i0) as f64;
                let f = m_eff * 2.0 * half / (t1 - t0) - m_g * sin;
                let v = c / 3.6;
                rows.push(if self.cfg.fit_f1 {
                    vec![1.0, v * v, v]
                } else {
                    vec![1.0, v * v]
                });
                y.push(f);
            }
            c += 5.0;
        }
        if rows.len() < 3 {
            return None;
        }
        let b = fit::least_squares(&rows, &y)?;
        Some(Coefficients {
            f0_n: b[0],
            f1_n_per_mps: b.get(2).copied().unwrap_or(0.0),
            f2_n_per_mps2: b[1],
        })
    }
}

#[cfg(test)]
mod tests;
