//! The joint fit of an opposite-direction pair: both runs' raw speeds against one road load
//! in the air, with the wind along the road and a constant grade as parameters of their own.
//!
//! Run a meets the air at v + w, run b at v − w (w: the along-road head wind of run a). The
//! drag f2·(v ± w)² = f2·v² ± 2·f2·w·v + f2·w² splits into a term that changes sign with the
//! direction (the linear one: f1_a − f1_b = 4·f2·w, the ISO 10521-1 / SAE J2263 way without
//! an anemometer) and f2·w², which both runs share and which a mean of single-run fits leaves
//! in f0 (+3 % of Crr at 2 m/s on the study's vehicle). The pair fit has f2·w² on its own, so
//! its f0 is the rolling resistance. With `grade = "paired"` a force ±δ is fitted as well: a
//! constant grade climbs one way and descends the other.
//!
//! Parameters: v0 of each run, f0, f2, w (unless an anemometer measured it: then each
//! sample's own wind), δ (paired grade), f1 (`fit_f1`).

use super::fit::{self, RoadLoad};
use super::run::FitData;
use super::{CoastDown, CoastPair, Coefficients};

impl CoastDown {
    /// Fit a pair jointly from its runs' data and single-run fits (the start values).
    pub(super) fn fit_pair(&self, runs: [(usize, &FitData, Coefficients); 2]) -> CoastPair {
        let m_g = self.v.total_mass_kg() * self.v.g_mps2;
        let m_eff = self.v.effective_mass_kg();
        let [(ia, a, fa), (ib, b, fb)] = runs;
        // The anemometer's wind when both runs have it, else one fitted for the pair.
        let measured = match (&a.wind, &b.wind) {
            (Some(wa), Some(wb)) => Some((wa, wb)),
            _ => None,
        };
        let first = |d: &FitData| d.v.first().copied().unwrap_or(0.0);
        // Parameter slots: 0 v0a, 1 v0b, 2 f0, 3 f2, then w, δ and f1 when fitted.
        let mut start = vec![
            first(a),
            first(b),
            (fa.f0_n + fb.f0_n) / 2.0,
            (fa.f2_n_per_mps2 + fb.f2_n_per_mps2) / 2.0,
        ];
        let mut h = vec![1e-5, 1e-5, 1e-3, 1e-5];
        let mut slot = |x: f64, step: f64, on: bool| {
            on.then(|| {
                start.push(x);
                h.push(step);
                start.len() - 1
            })
        };
        let i_w = slot(0.0, 1e-4, measured.is_none());
        let i_offset = slot((fa.f0_n - fb.f0_n) / 2.0, 1e-3, !self.uses_measured_grade());
        let i_f1 = slot(
            (fa.f1_n_per_mps + fb.f1_n_per_mps) / 2.0,
            1e-4,
            self.cfg.fit_f1,
        );
        let road_load = |p: &[f64], sign: f64| RoadLoad {
            f0: p[2] + sign * i_offset.map_or(0.0, |i| p[i]),
            f1: i_f1.map_or(0.0, |i| p[i]),
            f2: p[3],
        };
        let residuals = |p: &[f64]| -> Vec<f64> {
            let mut r = Vec::with_capacity(a.t.len() + b.t.len());
            for (d, v0, sign) in [(a, p[0], 1.0), (b, p[1], -1.0)] {
                let rl = road_load(p, sign);
                let w = |i: usize| match (&d.wind, i_w) {
                    (Some(m), None) => m[i],
                    (_, Some(k)) => sign * p[k],
                    (None, None) => 0.0,
                };
                let model = fit::coast_speeds_in_wind(rl, w, v0, &d.t, &d.sin, m_eff, m_g);
                let each = model.iter().zip(&d.v).enumerate();
                r.extend(each.map(|(i, (m, v))| (m - v) * d.factor(i)));
            }
            r
        };
        let r = fit::levenberg_marquardt(residuals, &start, &h, 200);
        let p = &r.params;
        let se = fit::standard_errors(residuals, p, &h);
        // With an anemometer: the head wind of run a, the mean of what both runs met.
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len().max(1) as f64;
        let wind = match (i_w, measured) {
            (Some(k), _) => p[k],
            (None, Some((wa, wb))) => (mean(wa) - mean(wb)) / 2.0,
            (None, None) => 0.0,
        };
        CoastPair {
            runs: [ia, ib],
            f0_n: p[2],
            f1_n_per_mps: i_f1.map_or(0.0, |i| p[i]),
            f2_n_per_mps2: p[3],
            wind_mps: wind,
            offset_n: i_offset.map(|i| p[i]),
            rmse_mps: r.rmse,
            converged: r.converged,
            se: se.as_ref().map(|e| Coefficients {
                f0_n: e[2],
                f1_n_per_mps: i_f1.map_or(0.0, |i| e[i]),
                f2_n_per_mps2: e[3],
            }),
            wind_se_mps: i_w.and_then(|k| Some(se.as_ref()?[k])),
            wind_measured: measured.is_some(),
        }
    }
}
