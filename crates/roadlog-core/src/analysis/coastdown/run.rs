//! One run: screening, the Levenberg–Marquardt fit of its speeds, the judgement of the fitted
//! road load, and the time-in-band cross-check.

use super::fit::RoadLoad;
use super::trace::every;
use super::{Candidate, CoastDown, CoastRun, Coefficients, FIT_PERIOD_S, Kin, fit};

/// What the fit of a run used: times (s, from the run's first fit sample), raw speeds and
/// sin θ per sample. The pair fit refits both runs' data together.
#[derive(Debug, Clone, Default)]
pub(super) struct FitData {
    pub t: Vec<f64>,
    pub v: Vec<f64>,
    pub sin: Vec<f64>,
    /// Absolute time of `t = 0`.
    pub t0: f64,
    /// The head wind per sample from an anemometer (air speed − GNSS speed), when every
    /// sample has a reading.
    pub wind: Option<Vec<f64>>,
    /// Each sample's residual factor `median(sAcc)/sAcc` when every sample carries the
    /// receiver's speed accuracy (UBX): the fit then weighs each speed by `1/sAcc²`. One
    /// accuracy throughout gives factors of exactly 1.
    pub scale: Option<Vec<f64>>,
}

impl FitData {
    /// Sample `i`'s residual factor (1 without accuracies).
    pub fn factor(&self, i: usize) -> f64 {
        self.scale.as_ref().map_or(1.0, |s| s[i])
    }
}

/// The residual factors of [`FitData::scale`].
fn accuracy_scale(core: &[&Kin]) -> Option<Vec<f64>> {
    let acc: Vec<f64> = core
        .iter()
        .map(|k| k.raw.speed_acc_mps.filter(|a| a.is_finite() && *a > 0.0))
        .collect::<Option<Vec<f64>>>()?
        .into_iter()
        .map(|a| a.clamp(0.01, 10.0))
        .collect();
    let mut sorted = acc.clone();
    sorted.sort_by(f64::total_cmp);
    let median = *sorted.get(sorted.len() / 2)?;
    Some(acc.iter().map(|a| median / a).collect())
}

/// The fit leaves this much out at each end of a run: the kinks that place its ends are
/// estimates.
const EDGE_S: f64 = 0.2;

impl CoastDown {
    /// The run's verdict and fit; `fit_curve` receives the fitted model's speed at the fit's
    /// sample times (absolute seconds, m/s) when a fit was made.
    /// The verdict on a candidate: screening (duration, speed range, deceleration), the
    /// fit, then the judgement of the fitted road load.
    pub(super) fn evaluate(
        &self,
        c: &Candidate,
        ended_by: &str,
        fit_curve: &mut Vec<[f64; 2]>,
    ) -> (CoastRun, Option<FitData>) {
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
            return (run, None);
        }
        let data = self.fit_data(s);
        let (rl, rmse, converged, se) = self.fit(&data, fit_curve);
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
        // With the grade left to the pair, a single run's f0 holds m·g·sin θ: it is judged
        // on the run's mean measured grade taken out (noisy, but enough to tell a descent
        // from braking).
        let grade_force = if self.uses_measured_grade() {
            0.0
        } else {
            self.v.total_mass_kg() * self.v.g_mps2 * run.mean_grade.atan().sin()
        };
        let judged = RoadLoad {
            f0: rl.f0 - grade_force,
            ..rl
        };
        match self.judge(judged, converged) {
            Ok(()) => {
                run.valid = true;
                run.reason = "ok".into();
            }
            Err(why) => run.reason = why,
        }
        (run, Some(data))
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

    /// The samples the fit uses: the run without [`EDGE_S`] at each end, one per
    /// [`FIT_PERIOD_S`] at most (successive GNSS speeds are correlated: the receiver
    /// smooths them; 25 Hz is the top of the 10–25 Hz the literature advises), with the
    /// grade the configuration asks for.
    fn fit_data(&self, s: &[Kin]) -> FitData {
        let (first, last) = (s[0], s[s.len() - 1]);
        let core = every(
            s.iter().filter(|k| {
                k.raw.t_s >= first.raw.t_s + EDGE_S && k.raw.t_s <= last.raw.t_s - EDGE_S
            }),
            FIT_PERIOD_S,
        );
        let t0 = core.first().map_or(first.raw.t_s, |k| k.raw.t_s);
        let measured = self.uses_measured_grade();
        FitData {
            t: core.iter().map(|k| k.raw.t_s - t0).collect(),
            v: core.iter().map(|k| k.raw.v_mps).collect(),
            sin: core
                .iter()
                .map(|k| {
                    if measured {
                        k.raw.grade.atan().sin()
                    } else {
                        0.0
                    }
                })
                .collect(),
            t0,
            wind: core
                .iter()
                .map(|k| Some(self.air_at(k.raw.t_s)? - k.raw.v_mps))
                .collect(),
            scale: accuracy_scale(&core),
        }
    }

    /// Levenberg–Marquardt of the integrated road-load model on the raw speeds: the road
    /// load, the fit's RMS residual (m/s), whether it converged and the standard errors of
    /// f0, f1, f2 from the fit's covariance (widened for autocorrelated residuals). With
    /// `keep_traces`, the model's speeds go to `fit_curve`.
    fn fit(
        &self,
        d: &FitData,
        fit_curve: &mut Vec<[f64; 2]>,
    ) -> (RoadLoad, f64, bool, Option<Coefficients>) {
        let m = self.v.total_mass_kg();
        let m_eff = self.v.effective_mass_kg();
        let g = self.v.g_mps2;
        let (prior_f0, prior_f2) = self.prior();
        let fit_f1 = self.cfg.fit_f1;
        let to_rl = |p: &[f64]| RoadLoad {
            f0: p[1],
            f1: if fit_f1 { p[3] } else { 0.0 },
            f2: p[2],
        };
        let wind = |i: usize| d.wind.as_ref().map_or(0.0, |w| w[i]);
        let residuals = |p: &[f64]| -> Vec<f64> {
            fit::coast_speeds_in_wind(to_rl(p), wind, p[0], &d.t, &d.sin, m_eff, m * g)
                .iter()
                .zip(&d.v)
                .enumerate()
                .map(|(i, (a, b))| (a - b) * d.factor(i))
                .collect()
        };
        let mut start = vec![d.v.first().copied().unwrap_or(0.0), prior_f0, prior_f2];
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
            let model =
                fit::coast_speeds_in_wind(rl, wind, r.params[0], &d.t, &d.sin, m_eff, m * g);
            *fit_curve = d.t.iter().zip(model).map(|(t, v)| [t + d.t0, v]).collect();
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
