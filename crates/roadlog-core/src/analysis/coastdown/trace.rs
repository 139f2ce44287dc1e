//! A run's samples kept for the report's plots: raw speed, the fitted model, and road-load
//! force against speed.

use super::{CoastDown, Kin};
use serde::Serialize;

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
pub(super) fn every<'a>(s: impl IntoIterator<Item = &'a Kin>, period: f64) -> Vec<&'a Kin> {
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

impl CoastDown {
    pub(super) fn trace(&self, s: &[Kin], index: usize, fit_curve: Vec<[f64; 2]>) -> RunTrace {
        let origin = self.origin_s.unwrap_or(0.0);
        let (m_eff, m_g) = (
            self.v.effective_mass_kg(),
            self.v.total_mass_kg() * self.v.g_mps2,
        );
        let raw = every(s, TRACE_PERIOD_S);
        let edge = crate::analysis::smooth::WINDOW_S;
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
}
