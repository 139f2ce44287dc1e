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
//! Parameters: v0 of each run, f0, f2, w, δ (paired grade), f1 (`fit_f1`).

use super::fit::{self, RoadLoad};
use super::run::FitData;
use super::{CoastDown, CoastPair, Coefficients};

impl CoastDown {
    /// Fit a pair jointly from its runs' data and single-run fits (the start values).
    pub(super) fn fit_pair(&self, runs: [(usize, &FitData, Coefficients); 2]) -> CoastPair {
        let m_g = self.v.total_mass_kg() * self.v.g_mps2;
        let m_eff = self.v.effective_mass_kg();
        let with_offset = !self.uses_measured_grade();
        let fit_f1 = self.cfg.fit_f1;
        let [(ia, a, fa), (ib, b, fb)] = runs;
        // Parameter slots: 0 v0a, 1 v0b, 2 f0, 3 f2, 4 w, then δ and f1 when fitted.
        let i_offset = with_offset.then_some(5);
        let i_f1 = fit_f1.then_some(5 + usize::from(with_offset));
        let road_load = |p: &[f64], sign: f64| RoadLoad {
            f0: p[2] + sign * i_offset.map_or(0.0, |i| p[i]),
            f1: i_f1.map_or(0.0, |i| p[i]),
            f2: p[3],
        };
        let residuals = |p: &[f64]| -> Vec<f64> {
            let mut r = Vec::with_capacity(a.t.len() + b.t.len());
            for (d, v0, sign) in [(a, p[0], 1.0), (b, p[1], -1.0)] {
                let (rl, w) = (road_load(p, sign), sign * p[4]);
                let model = fit::coast_speeds_in_wind(rl, w, v0, &d.t, &d.sin, m_eff, m_g);
                r.extend(model.iter().zip(&d.v).map(|(m, v)| m - v));
            }
            r
        };
        let first = |d: &FitData| d.v.first().copied().unwrap_or(0.0);
        let mut start = vec![
            first(a),
            first(b),
            (fa.f0_n + fb.f0_n) / 2.0,
            (fa.f2_n_per_mps2 + fb.f2_n_per_mps2) / 2.0,
            0.0,
        ];
        let mut h = vec![1e-5, 1e-5, 1e-3, 1e-5, 1e-4];
        if with_offset {
            start.push((fa.f0_n - fb.f0_n) / 2.0);
            h.push(1e-3);
        }
        if fit_f1 {
            start.push((fa.f1_n_per_mps + fb.f1_n_per_mps) / 2.0);
            h.push(1e-4);
        }
        let r = fit::levenberg_marquardt(residuals, &start, &h, 200);
        let p = &r.params;
        let se = fit::standard_errors(residuals, p, &h);
        CoastPair {
            runs: [ia, ib],
            f0_n: p[2],
            f1_n_per_mps: i_f1.map_or(0.0, |i| p[i]),
            f2_n_per_mps2: p[3],
            wind_mps: p[4],
            offset_n: i_offset.map(|i| p[i]),
            rmse_mps: r.rmse,
            converged: r.converged,
            se: se.as_ref().map(|e| Coefficients {
                f0_n: e[2],
                f1_n_per_mps: i_f1.map_or(0.0, |i| e[i]),
                f2_n_per_mps2: e[3],
            }),
            wind_se_mps: se.as_ref().map(|e| e[4]),
        }
    }
}
