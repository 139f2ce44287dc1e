//! Dyno torque curves: torque against rpm per gear, binned (250 rpm) with the maximum torque
//! per bin, and the overall peak.
//!
//! Samples pair the mapped torque and speed signals (same message, or the latest of each).
//! The gear comes from the mapped gear signal (0 = neutral, ignored); without one it is
//! inferred from the ratio of engine rpm to roller rpm: ratios are sorted and split where
//! neighbours differ by more than 8 %, clusters with at least 2 % of the samples are gears,
//! numbered from the highest ratio (1st gear).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

pub const BIN_RPM: f64 = 250.0;
const MIN_TORQUE_NM: f64 = 0.5;
const MIN_RPM: f64 = 300.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GearCurve {
    pub gear: u32,
    pub peak_torque_nm: f64,
    pub peak_torque_rpm: f64,
    /// `[bin centre rpm, max torque N·m]`, by rpm.
    pub curve: Vec<[f64; 2]>,
    /// Mean rpm / roller rpm, when the roller speed is known.
    pub ratio: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DynoSummary {
    pub samples: u64,
    pub peak_torque_nm: f64,
    pub peak_torque_rpm: f64,
    pub gear_source: String,
    pub gears: Vec<GearCurve>,
}

#[derive(Debug, Clone, Copy)]
struct Sample {
    rpm: f64,
    torque: f64,
    gear: Option<u32>,
    roller: Option<f64>,
}

#[derive(Debug, Clone, Default)]
pub struct DynoCurves {
    samples: Vec<Sample>,
}

impl DynoCurves {
    /// One reading. `gear` is the mapped gear signal when there is one.
    pub fn push(&mut self, torque_nm: f64, rpm: f64, gear: Option<f64>, roller_rpm: Option<f64>) {
        if !(torque_nm.is_finite() && rpm.is_finite()) || torque_nm < MIN_TORQUE_NM || rpm < MIN_RPM
        {
            return;
        }
        self.samples.push(Sample {
            rpm,
            torque: torque_nm,
            gear: gear.filter(|g| *g >= 0.5).map(|g| g.round() as u32),
            roller: roller_rpm.filter(|r| *r > 1.0),
        });
    }

    pub fn summary(&self) -> Option<DynoSummary> {
        if self.samples.is_empty() {
            return None;
        }
        let have_gear = self.samples.iter().any(|s| s.gear.is_some());
        let gears: Vec<Option<u32>> = if have_gear {
            self.samples.iter().map(|s| s.gear).collect()
        } else {
            infer_gears(&self.samples)
        };
        let source = if have_gear {
            "signal"
        } else if gears.iter().any(Option::is_some) {
            "inferred from rpm/roller ratio"
        } else {
            "unknown (no gear signal, no roller speed)"
        };
        let mut by_gear: BTreeMap<u32, Vec<Sample>> = BTreeMap::new();
        for (s, g) in self.samples.iter().zip(&gears) {
            by_gear.entry(g.unwrap_or(0)).or_default().push(*s);
        }
        let mut curves = vec![];
        for (gear, ss) in by_gear {
            let mut bins: BTreeMap<i64, f64> = BTreeMap::new();
            for s in &ss {
                let b = (s.rpm / BIN_RPM).floor() as i64;
                let e = bins.entry(b).or_insert(f64::MIN);
                *e = e.max(s.torque);
            }
            let peak = ss
                .iter()
                .max_by(|a, b| a.torque.total_cmp(&b.torque))
                .copied()?;
            let ratios: Vec<f64> = ss
                .iter()
                .filter_map(|s| s.roller.map(|r| s.rpm / r))
                .collect();
            curves.push(GearCurve {
                gear,
                peak_torque_nm: peak.torque,
                peak_torque_rpm: peak.rpm,
                curve: bins
                    .into_iter()
                    .map(|(b, t)| [(b as f64 + 0.5) * BIN_RPM, t])
                    .collect(),
                ratio: (!ratios.is_empty())
                    .then(|| ratios.iter().sum::<f64>() / ratios.len() as f64),
            });
        }
        let top = self
            .samples
            .iter()
            .max_by(|a, b| a.torque.total_cmp(&b.torque))?;
        Some(DynoSummary {
            samples: self.samples.len() as u64,
            peak_torque_nm: top.torque,
            peak_torque_rpm: top.rpm,
            gear_source: source.into(),
            gears: curves,
        })
    }
}

fn infer_gears(samples: &[Sample]) -> Vec<Option<u32>> {
    let mut ratios: Vec<(f64, usize)> = samples
        .iter()
        .enumerate()
        .filter_map(|(i, s)| s.roller.map(|r| (s.rpm / r, i)))
        .collect();
    if ratios.is_empty() {
        return vec![None; samples.len()];
    }
    ratios.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut clusters: Vec<Vec<usize>> = vec![vec![]];
    for w in 0..ratios.len() {
        if w > 0 && ratios[w - 1].0 / ratios[w].0 > 1.08 {
            clusters.push(vec![]);
        }
        if let Some(c) = clusters.last_mut() {
            c.push(ratios[w].1);
        }
    }
    let min = (ratios.len() as f64 * 0.02).ceil() as usize;
    let mut out = vec![None; samples.len()];
    let mut gear = 0;
    for c in clusters.into_iter().filter(|c| c.len() >= min.max(1)) {
        gear += 1;
        for i in c {
            out[i] = Some(gear);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curves_per_gear_from_signal_and_from_ratio_agree() {
        let ratios = [24.0, 14.5, 9.8, 7.0];
        let mut with = DynoCurves::default();
        let mut without = DynoCurves::default();
        for (g, r) in ratios.iter().enumerate() {
            for i in 0..400 {
                let rpm = 1500.0 + i as f64 * 10.0;
                let tq = 12.0 + g as f64 * 0.2 - 8.6 * ((rpm - 4500.0) / 3000.0).powi(2);
                with.push(tq, rpm, Some(g as f64 + 1.0), Some(rpm / r));
                without.push(tq, rpm, None, Some(rpm / r));
            }
        }
        with.push(20.0, 100.0, Some(1.0), None); // below MIN_RPM: ignored
        let a = with.summary().unwrap();
        let b = without.summary().unwrap();
        assert_eq!(a.gears.len(), 4);
        assert_eq!(b.gears.len(), 4, "{:?}", b.gear_source);
        for (x, y) in a.gears.iter().zip(&b.gears) {
            assert_eq!(x.gear, y.gear);
            assert_eq!(x.curve, y.curve);
            assert!((x.ratio.unwrap() - ratios[x.gear as usize - 1]).abs() < 1e-9);
        }
        assert!((a.peak_torque_nm - 12.6).abs() < 1e-9);
        assert_eq!(a.peak_torque_rpm, 4500.0);
        assert_eq!(a.gears[3].peak_torque_nm, 12.6);
    }
}
