//! The fleet summary from the lake's tables (never the raw recordings): per vehicle its
//! days, distance, driving hours, micro-trips and their traffic-class shares, RMS power,
//! energy, and Crr/Cd with 95 % intervals; over the fleet, percentiles of the daily distance
//! and energy (what a battery must cover for 95 % of shifts; a shift is a vehicle-day).
//!
//! Every number has a one-line definition that the SQL in docs/fleet-lake.md repeats, so
//! DuckDB and Spark give the same figures:
//! - distance, hours: Σ `recordings.distance_km`, Σ `recordings.duration_s` / 3600;
//! - class share: Σ `microtrips.duration_s` of the class / Σ over all classes (coast-down
//!   micro-trips left out);
//! - RMS power: √(Σ rms²·duration / Σ duration) over `power` rows (the RMS of the union of
//!   time-weighted samples);
//! - energy: Σ (`battery_out_wh` − `battery_in_wh`), per km over Σ `power.distance_km`;
//! - Crr, Cd: inverse-variance mean of the accepted `coastdown_sets` (σ = ci95 / 1.96), its
//!   interval 1.96/√Σw;
//! - percentiles: linear between order statistics (DuckDB `quantile_cont`, Spark
//!   `percentile`, NumPy's default).
//!
//! Only rows of recordings that have their `recordings` row count (an interrupted `index`
//! writes that row last).

use super::read::Part;
use serde::Serialize;
use std::collections::{BTreeMap, BTreeSet, HashSet};

/// One vehicle's figures.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Vehicle {
    pub vehicle: String,
    pub recordings: usize,
    pub days: usize,
    pub distance_km: f64,
    pub hours: f64,
    pub microtrips: usize,
    pub class_shares: BTreeMap<String, f64>,
    pub rms_kw: Option<f64>,
    pub rms_positive_kw: Option<f64>,
    pub battery_kwh: f64,
    pub battery_wh_per_km: Option<f64>,
    pub coastdown_sets: usize,
    pub crr: Option<f64>,
    pub crr_ci95: Option<f64>,
    pub cd: Option<f64>,
    pub cd_ci95: Option<f64>,
}

/// Percentiles of a quantity over vehicle-days.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Spread {
    pub p50: Option<f64>,
    pub p95: Option<f64>,
    pub max: Option<f64>,
}

#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct Fleet {
    pub vehicles: Vec<Vehicle>,
    pub vehicle_days: usize,
    pub recordings: usize,
    pub distance_km: f64,
    pub hours: f64,
    pub microtrips: usize,
    pub class_shares: BTreeMap<String, f64>,
    pub daily_distance_km: Spread,
    pub daily_battery_kwh: Spread,
    pub daily_battery_wh_per_km: Spread,
    /// Lake parts that failed their check and were left out, one line each.
    pub skipped_parts: Vec<String>,
}

/// Linear interpolation between order statistics (type 7).
pub fn percentile(sorted: &[f64], p: f64) -> Option<f64> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    let h = (n - 1) as f64 * p;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]))
}

fn spread(mut v: Vec<f64>) -> Spread {
    v.sort_by(f64::total_cmp);
    Spread {
        p50: percentile(&v, 0.5),
        p95: percentile(&v, 0.95),
        max: v.last().copied(),
    }
}

#[derive(Default)]
struct Acc {
    recordings: usize,
    days: BTreeSet<String>,
    km: f64,
    secs: f64,
    trips: usize,
    class_s: BTreeMap<String, f64>,
    rms2_s: f64,
    rms_s: f64,
    rmsp2_s: f64,
    rmsp_s: f64,
    wh: f64,
    power_km: f64,
    sets: usize,
    crr_w: (f64, f64),
    cd_w: (f64, f64),
}

fn shares(m: &BTreeMap<String, f64>) -> BTreeMap<String, f64> {
    let total: f64 = m.values().sum();
    m.iter()
        .map(|(k, v)| (k.clone(), if total > 0.0 { v / total } else { 0.0 }))
        .collect()
}

/// Add an estimate with a 95 % half-width to an inverse-variance sum.
fn weigh(w: &mut (f64, f64), x: Option<f64>, ci: Option<f64>) {
    if let (Some(x), Some(ci)) = (x, ci)
        && ci > 0.0
    {
        let wt = (1.96 / ci).powi(2);
        w.0 += wt;
        w.1 += wt * x;
    }
}

fn pooled(w: (f64, f64)) -> (Option<f64>, Option<f64>) {
    if w.0 > 0.0 {
        (Some(w.1 / w.0), Some(1.96 / w.0.sqrt()))
    } else {
        (None, None)
    }
}

/// What the tables add up to, per vehicle and per vehicle-day: each part is folded in as
/// it is read (the `recordings` parts first: they say which recordings count), so memory
/// grows with the vehicles and vehicle-days, not with the rows.
#[derive(Default)]
pub struct Totals {
    by: BTreeMap<String, Acc>,
    /// The recordings with a `recordings` row (others' parts are orphans: not counted).
    known: HashSet<(String, String)>,
    /// Per vehicle-day: km, battery Wh, power km.
    days: BTreeMap<(String, String), (f64, f64, f64)>,
}

impl Totals {
    /// How many recordings count (have their `recordings` row).
    pub fn recordings_known(&self) -> usize {
        self.known.len()
    }

    /// The fleet summary of what was folded in.
    pub fn finish(self) -> Fleet {
        summarize(self)
    }

    fn counted(&self, p: &Part, rec: &Option<String>) -> bool {
        rec.as_ref()
            .is_some_and(|r| self.known.contains(&(p.vehicle.clone(), r.clone())))
    }

    pub fn recordings(&mut self, p: &Part) {
        for r in p.reads() {
            let (rec, km, dur) = (
                r.str("recording_id"),
                r.f64("distance_km"),
                r.f64("duration_s"),
            );
            for i in 0..r.len() {
                let Some(rec) = rec[i].clone() else { continue };
                if !self.known.insert((p.vehicle.clone(), rec)) {
                    continue;
                }
                let a = self.by.entry(p.vehicle.clone()).or_default();
                a.recordings += 1;
                a.days.insert(p.date.clone());
                a.km += km[i].unwrap_or(0.0);
                a.secs += dur[i].unwrap_or(0.0);
                self.days
                    .entry((p.vehicle.clone(), p.date.clone()))
                    .or_default()
                    .0 += km[i].unwrap_or(0.0);
            }
        }
    }

    pub fn microtrips(&mut self, p: &Part) {
        for r in p.reads() {
            let (rec, cd, class, dur) = (
                r.str("recording_id"),
                r.bool("coastdown"),
                r.str("class"),
                r.f64("duration_s"),
            );
            for i in 0..r.len() {
                if !self.counted(p, &rec[i]) || cd[i] != Some(false) {
                    continue;
                }
                let a = self.by.entry(p.vehicle.clone()).or_default();
                a.trips += 1;
                *a.class_s
                    .entry(class[i].clone().unwrap_or_default())
                    .or_default() += dur[i].unwrap_or(0.0);
            }
        }
    }

    pub fn power(&mut self, p: &Part) {
        for r in p.reads() {
            let rec = r.str("recording_id");
            let (dur, rms, rmsp) = (
                r.f64("duration_s"),
                r.f64("rms_kw"),
                r.f64("rms_positive_kw"),
            );
            let (out, inn, km) = (
                r.f64("battery_out_wh"),
                r.f64("battery_in_wh"),
                r.f64("distance_km"),
            );
            for i in 0..r.len() {
                if !self.counted(p, &rec[i]) {
                    continue;
                }
                let a = self.by.entry(p.vehicle.clone()).or_default();
                let d = dur[i].unwrap_or(0.0);
                if let Some(x) = rms[i] {
                    a.rms2_s += x * x * d;
                    a.rms_s += d;
                }
                if let Some(x) = rmsp[i] {
                    a.rmsp2_s += x * x * d;
                    a.rmsp_s += d;
                }
                if let (Some(o), Some(n)) = (out[i], inn[i]) {
                    a.wh += o - n;
                    a.power_km += km[i].unwrap_or(0.0);
                    let day = self
                        .days
                        .entry((p.vehicle.clone(), p.date.clone()))
                        .or_default();
                    day.1 += o - n;
                    day.2 += km[i].unwrap_or(0.0);
                }
            }
        }
    }

    pub fn coastdown_sets(&mut self, p: &Part) {
        for r in p.reads() {
            let rec = r.str("recording_id");
            let acc = r.bool("accepted");
            let (crr, crr_ci, cd, cd_ci) = (
                r.f64("crr"),
                r.f64("crr_ci95"),
                r.f64("cd"),
                r.f64("cd_ci95"),
            );
            for i in 0..r.len() {
                if !self.counted(p, &rec[i]) || acc[i] != Some(true) {
                    continue;
                }
                let a = self.by.entry(p.vehicle.clone()).or_default();
                a.sets += 1;
                weigh(&mut a.crr_w, crr[i], crr_ci[i]);
                weigh(&mut a.cd_w, cd[i], cd_ci[i]);
            }
        }
    }
}

fn vehicle_of(vehicle: String, a: &Acc) -> Vehicle {
    let (crr, crr_ci95) = pooled(a.crr_w);
    let (cd, cd_ci95) = pooled(a.cd_w);
    Vehicle {
        vehicle,
        recordings: a.recordings,
        days: a.days.len(),
        distance_km: a.km,
        hours: a.secs / 3600.0,
        microtrips: a.trips,
        class_shares: shares(&a.class_s),
        rms_kw: (a.rms_s > 0.0).then(|| (a.rms2_s / a.rms_s).sqrt()),
        rms_positive_kw: (a.rmsp_s > 0.0).then(|| (a.rmsp2_s / a.rmsp_s).sqrt()),
        battery_kwh: a.wh / 1000.0,
        battery_wh_per_km: (a.power_km > 0.0).then(|| a.wh / a.power_km),
        coastdown_sets: a.sets,
        crr,
        crr_ci95,
        cd,
        cd_ci95,
    }
}

fn summarize(w: Totals) -> Fleet {
    let mut fleet_class: BTreeMap<String, f64> = BTreeMap::new();
    let vehicles: Vec<Vehicle> =
        w.by.into_iter()
            .map(|(vehicle, a)| {
                for (k, v) in &a.class_s {
                    *fleet_class.entry(k.clone()).or_default() += v;
                }
                vehicle_of(vehicle, &a)
            })
            .collect();
    let days = &w.days;
    let day_km: Vec<f64> = days.values().map(|d| d.0).collect();
    let day_kwh: Vec<f64> = days.values().map(|d| d.1 / 1000.0).collect();
    let day_whkm: Vec<f64> = days
        .values()
        .filter(|d| d.2 > 0.0)
        .map(|d| d.1 / d.2)
        .collect();
    Fleet {
        vehicle_days: days.len(),
        recordings: vehicles.iter().map(|v| v.recordings).sum(),
        distance_km: vehicles.iter().map(|v| v.distance_km).sum(),
        hours: vehicles.iter().map(|v| v.hours).sum(),
        microtrips: vehicles.iter().map(|v| v.microtrips).sum(),
        class_shares: shares(&fleet_class),
        daily_distance_km: spread(day_km),
        daily_battery_kwh: spread(day_kwh),
        daily_battery_wh_per_km: spread(day_whkm),
        vehicles,
        skipped_parts: vec![],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_interpolate_between_order_statistics() {
        let v = [1.0, 2.0, 3.0, 4.0, 10.0];
        assert_eq!(percentile(&v, 0.5), Some(3.0));
        // h = 4·0.95 = 3.8: 4 + 0.8·6.
        assert!((percentile(&v, 0.95).unwrap() - 8.8).abs() < 1e-12);
        assert_eq!(percentile(&[], 0.5), None);
        assert_eq!(percentile(&[7.0], 0.95), Some(7.0));
    }

    #[test]
    fn pooling_weights_by_inverse_variance() {
        let mut w = (0.0, 0.0);
        weigh(&mut w, Some(0.010), Some(0.002));
        weigh(&mut w, Some(0.014), Some(0.004));
        weigh(&mut w, Some(0.5), None);
        let (x, ci) = pooled(w);
        // Weights 4:1 → 0.0108; half-width 1.96/√(Σw).
        assert!((x.unwrap() - 0.0108).abs() < 1e-12);
        let sw = (1.96f64 / 0.002).powi(2) + (1.96f64 / 0.004).powi(2);
        assert!((ci.unwrap() - 1.96 / sw.sqrt()).abs() < 1e-15);
    }
}
