//! Road-load (tractive) force, wheel torque and power per smoothed GNSS sample, and the
//! running statistics a motor is sized from.
//!
//! Physics (correcting the paper's slips, see docs/analyses.md, "Physics"):
//! * `F_roll = m·g·Crr·cos θ`, `F_grade = m·g·sin θ` (the paper wrote cos for grade);
//! * `F_aero = ½·ρ·Cd·A·(v + v_w)·|v + v_w|` (the paper dropped v²), `v_w` the head wind;
//! * `F_inertia = (γ·m_vehicle + m_payload)·a`, `a` from the smoother's 1 s fit;
//! * wheel torque `T = F·r_wheel` with every force, grade included (the paper left grade out);
//! * `P = F·v` is a rate; energy is its integral (the paper wrote power as an integral).
//!
//! θ comes from the fix's grade (rise over run, from the GNSS vertical velocity).

use super::setup::Vehicle;
use super::smooth::Kin;
pub use crate::results::{PowerSample, PowerStats};
use serde::Serialize;

impl PowerSample {
    /// The sample as published: every value rounded to 4 decimals (0.1 mN, 0.1 W, 0.1 ms),
    /// which keeps the 100 Hz channel small; statistics use the unrounded values.
    pub fn rounded(&self) -> Self {
        let r = |x: f64| (x * 1e4).round() / 1e4;
        Self {
            t_s: self.t_s,
            speed_mps: r(self.speed_mps),
            accel_mps2: r(self.accel_mps2),
            grade: r(self.grade),
            f_roll_n: r(self.f_roll_n),
            f_aero_n: r(self.f_aero_n),
            f_grade_n: r(self.f_grade_n),
            f_inertia_n: r(self.f_inertia_n),
            f_total_n: r(self.f_total_n),
            wheel_torque_nm: r(self.wheel_torque_nm),
            power_kw: r(self.power_kw),
        }
    }
}

/// The power samples of one whole second (seconds since the first sample): plain means of
/// the samples whose time falls in it. For the report's figure and CSV; nothing sizes on it.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PowerSecond {
    pub second: i64,
    pub samples: u32,
    pub speed_kmh: f64,
    pub accel_mps2: f64,
    pub grade: f64,
    pub f_roll_n: f64,
    pub f_aero_n: f64,
    pub f_grade_n: f64,
    pub f_inertia_n: f64,
    pub f_total_n: f64,
    pub wheel_torque_nm: f64,
    pub power_kw: f64,
}

/// Collects [`PowerSecond`]s from samples fed in time order.
#[derive(Debug, Clone, Default)]
pub struct PerSecond {
    origin: Option<f64>,
    cur: Option<(i64, u32, [f64; 10])>,
    pub seconds: Vec<PowerSecond>,
}

impl PerSecond {
    pub fn push(&mut self, p: &PowerSample) {
        let origin = *self.origin.get_or_insert(p.t_s);
        let sec = (p.t_s - origin).floor() as i64;
        if self.cur.is_some_and(|c| c.0 != sec) {
            self.finish();
        }
        let c = self.cur.get_or_insert((sec, 0, [0.0; 10]));
        let x = [
            p.speed_mps * 3.6,
            p.accel_mps2,
            p.grade,
            p.f_roll_n,
            p.f_aero_n,
            p.f_grade_n,
            p.f_inertia_n,
            p.f_total_n,
            p.wheel_torque_nm,
            p.power_kw,
        ];
        c.1 += 1;
        for (s, v) in c.2.iter_mut().zip(x) {
            *s += v;
        }
    }

    /// Close the second in progress.
    pub fn finish(&mut self) {
        let Some((second, n, s)) = self.cur.take() else {
            return;
        };
        let m = |i: usize| s[i] / n as f64;
        self.seconds.push(PowerSecond {
            second,
            samples: n,
            speed_kmh: m(0),
            accel_mps2: m(1),
            grade: m(2),
            f_roll_n: m(3),
            f_aero_n: m(4),
            f_grade_n: m(5),
            f_inertia_n: m(6),
            f_total_n: m(7),
            wheel_torque_nm: m(8),
            power_kw: m(9),
        });
    }
}

/// Edges of the time-at-power histogram, kW: below the first and above the last are the
/// first and last bins.
pub const HIST_EDGES_KW: [f64; 13] = [
    -10.0, -6.0, -4.0, -2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 10.0,
];

#[derive(Debug, Clone)]
pub struct PowerEstimator {
    v: Vehicle,
    t: f64,
    sum_p2: f64,
    sum_pos2: f64,
    t_pos: f64,
    e_pos_j: f64,
    e_neg_j: f64,
    peak_kw: Option<f64>,
    peak_torque: Option<f64>,
    samples: u64,
    hist: Vec<f64>,
    standstill_s: f64,
    distance_m: f64,
    /// Takes each sample to the battery when set ([`Self::with_drivetrain`]).
    drivetrain: Option<super::battery::Drivetrain>,
    batt_out_j: f64,
    batt_in_j: f64,
    batt_sum2: f64,
    batt_peak_kw: Option<f64>,
}

impl PowerEstimator {
    pub fn new(v: Vehicle) -> Self {
        Self {
            v,
            t: 0.0,
            sum_p2: 0.0,
            sum_pos2: 0.0,
            t_pos: 0.0,
            e_pos_j: 0.0,
            e_neg_j: 0.0,
            peak_kw: None,
            peak_torque: None,
            samples: 0,
            hist: vec![0.0; HIST_EDGES_KW.len() + 1],
            standstill_s: 0.0,
            distance_m: 0.0,
            drivetrain: None,
            batt_out_j: 0.0,
            batt_in_j: 0.0,
            batt_sum2: 0.0,
            batt_peak_kw: None,
        }
    }

    /// Also take every sample to the battery (energy drawn and regenerated, peak, RMS).
    pub fn with_drivetrain(mut self, d: super::battery::Drivetrain) -> Self {
        self.drivetrain = Some(d);
        self
    }

    /// Forces for one sample (no state). Below the idle threshold (`cycle::IDLE_KMH`, the
    /// one the micro-trips use) the vehicle stands: rolling resistance acts only when it
    /// rolls, the brakes hold it on a slope and the wind pushes a parked vehicle without any
    /// tractive demand, so every force, the torque and the power are 0.
    pub fn forces(v: &Vehicle, k: &Kin) -> PowerSample {
        if Self::standing(k) {
            return PowerSample {
                t_s: k.raw.t_s,
                speed_mps: k.v_mps,
                accel_mps2: k.a_mps2,
                grade: k.raw.grade,
                f_roll_n: 0.0,
                f_aero_n: 0.0,
                f_grade_n: 0.0,
                f_inertia_n: 0.0,
                f_total_n: 0.0,
                wheel_torque_nm: 0.0,
                power_kw: 0.0,
            };
        }
        let m = v.total_mass_kg();
        let g = v.g_mps2;
        // θ = atan(grade): cos θ = 1/√(1+grade²), sin θ = grade/√(1+grade²).
        let sec = (1.0 + k.raw.grade * k.raw.grade).sqrt();
        let (cos_t, sin_t) = (1.0 / sec, k.raw.grade / sec);
        let speed = k.v_mps;
        let vr = speed + v.wind_mps;
        let f_roll = m * g * v.crr * cos_t;
        let f_aero = 0.5 * v.air_density_kgpm3 * v.cd * v.frontal_area_m2 * vr * vr.abs();
        let f_grade = m * g * sin_t;
        let f_inertia = v.effective_mass_kg() * k.a_mps2;
        let f = f_roll + f_aero + f_grade + f_inertia;
        PowerSample {
            t_s: k.raw.t_s,
            speed_mps: speed,
            accel_mps2: k.a_mps2,
            grade: k.raw.grade,
            f_roll_n: f_roll,
            f_aero_n: f_aero,
            f_grade_n: f_grade,
            f_inertia_n: f_inertia,
            f_total_n: f,
            wheel_torque_nm: f * v.wheel_radius_m,
            power_kw: f * speed / 1000.0,
        }
    }

    /// Below the idle threshold: standing still.
    fn standing(k: &Kin) -> bool {
        k.v_mps < super::cycle::IDLE_KMH / 3.6
    }

    pub fn push(&mut self, k: &Kin) -> PowerSample {
        let s = Self::forces(&self.v, k);
        let w = k.dt_s;
        let p = s.power_kw;
        self.samples += 1;
        self.t += w;
        self.sum_p2 += p * p * w;
        if p > 0.0 {
            self.sum_pos2 += p * p * w;
            self.t_pos += w;
            self.e_pos_j += p * 1000.0 * w;
        } else {
            self.e_neg_j -= p * 1000.0 * w;
        }
        self.peak_kw = Some(self.peak_kw.map_or(p, |x: f64| x.max(p)));
        self.peak_torque = Some(
            self.peak_torque
                .map_or(s.wheel_torque_nm, |x: f64| x.max(s.wheel_torque_nm)),
        );
        let bin = HIST_EDGES_KW.partition_point(|&e| e <= p);
        self.hist[bin] += w;
        if Self::standing(k) {
            self.standstill_s += w;
        }
        self.distance_m += s.speed_mps * w;
        if let Some(d) = &self.drivetrain {
            let pb = d.battery_kw(&s);
            if pb > 0.0 {
                self.batt_out_j += pb * 1000.0 * w;
            } else {
                self.batt_in_j -= pb * 1000.0 * w;
            }
            self.batt_sum2 += pb * pb * w;
            self.batt_peak_kw = Some(self.batt_peak_kw.map_or(pb, |x: f64| x.max(pb)));
        }
        s
    }

    /// Add another estimator's statistics (same vehicle) to this one.
    pub fn merge(&mut self, o: &PowerEstimator) {
        self.t += o.t;
        self.sum_p2 += o.sum_p2;
        self.sum_pos2 += o.sum_pos2;
        self.t_pos += o.t_pos;
        self.e_pos_j += o.e_pos_j;
        self.e_neg_j += o.e_neg_j;
        self.samples += o.samples;
        let max = |a: Option<f64>, b: Option<f64>| match (a, b) {
            (Some(x), Some(y)) => Some(x.max(y)),
            (x, None) => x,
            (None, y) => y,
        };
        self.peak_kw = max(self.peak_kw, o.peak_kw);
        self.peak_torque = max(self.peak_torque, o.peak_torque);
        self.distance_m += o.distance_m;
        self.standstill_s += o.standstill_s;
        self.batt_out_j += o.batt_out_j;
        self.batt_in_j += o.batt_in_j;
        self.batt_sum2 += o.batt_sum2;
        self.batt_peak_kw = max(self.batt_peak_kw, o.batt_peak_kw);
        for (a, b) in self.hist.iter_mut().zip(&o.hist) {
            *a += b;
        }
    }

    pub fn stats(&self) -> PowerStats {
        let some = |x: f64| (self.t > 0.0).then_some(x);
        let km = self.distance_m / 1000.0;
        // Per km only over at least 10 m: a standing start would divide by nearly 0.
        let per_km = |wh: f64| (self.distance_m >= 10.0).then(|| wh / km);
        let batt = self.drivetrain.is_some();
        PowerStats {
            duration_s: self.t,
            samples: self.samples,
            rms_kw: some((self.sum_p2 / self.t).sqrt()),
            rms_positive_kw: some((self.sum_pos2 / self.t).sqrt()),
            peak_kw: self.peak_kw,
            mean_positive_kw: (self.t_pos > 0.0).then(|| self.e_pos_j / 1000.0 / self.t_pos),
            energy_traction_wh: self.e_pos_j / 3600.0,
            energy_braking_wh: self.e_neg_j / 3600.0,
            peak_wheel_torque_nm: self.peak_torque,
            hist_edges_kw: HIST_EDGES_KW.to_vec(),
            hist_seconds: self.hist.clone(),
            standstill_s: Some(self.standstill_s),
            distance_km: Some(km),
            wheel_wh_per_km: per_km(self.e_pos_j / 3600.0),
            battery_out_wh: batt.then_some(self.batt_out_j / 3600.0),
            battery_in_wh: batt.then_some(self.batt_in_j / 3600.0),
            battery_wh_per_km: batt
                .then(|| per_km((self.batt_out_j - self.batt_in_j) / 3600.0))
                .flatten(),
            battery_peak_kw: self.batt_peak_kw,
            battery_rms_kw: batt
                .then(|| some((self.batt_sum2 / self.t).sqrt()))
                .flatten(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analysis::smooth::Raw;

    fn kin(v: f64, a: f64, grade: f64, dt: f64) -> Kin {
        Kin {
            raw: Raw {
                t_s: 0.0,
                v_mps: v,
                grade,
                heading_deg: None,
                brake: None,
                speed_acc_mps: None,
            },
            v_mps: v,
            a_mps2: a,
            dt_s: dt,
        }
    }

    #[test]
    fn forces_by_hand() {
        let v = Vehicle::default();
        let s = PowerEstimator::forces(&v, &kin(10.0, 0.5, 0.05, 0.01));
        let th = 0.05f64.atan();
        // (the estimator computes cos and sin of atan algebraically: equal to rounding)
        assert!((s.f_roll_n - 700.0 * 9.81 * 0.0109 * th.cos()).abs() < 1e-9);
        assert!((s.f_grade_n - 700.0 * 9.81 * th.sin()).abs() < 1e-9);
        assert!((s.f_grade_n - 700.0 * 9.81 * th.sin()).abs() < 1e-9);
        assert!((s.f_aero_n - 0.5 * 1.2 * 0.4792 * 2.09 * 144.0).abs() < 1e-9);
        assert!((s.f_inertia_n - (1.04 * 350.0 + 350.0) * 0.5).abs() < 1e-9);
        assert!((s.wheel_torque_nm - s.f_total_n * 0.2365).abs() < 1e-9);
        assert!((s.power_kw - s.f_total_n * 10.0 / 1000.0).abs() < 1e-12);
    }

    #[test]
    fn no_tractive_demand_at_rest() {
        // 0.05 km/h of smoothing noise on a 5 % slope in a 2 m/s head wind: the brakes hold
        // the vehicle, nothing rolls (the power table showed 74.85 N and 18.7 N·m here).
        let v = Vehicle::default();
        let s = PowerEstimator::forces(&v, &kin(0.05 / 3.6, 0.02, 0.05, 0.01));
        assert_eq!(
            (s.f_roll_n, s.f_aero_n, s.f_grade_n, s.f_inertia_n),
            (0.0, 0.0, 0.0, 0.0)
        );
        assert_eq!(
            (s.f_total_n, s.wheel_torque_nm, s.power_kw),
            (0.0, 0.0, 0.0)
        );
        // Rolling at the idle threshold, the road load is back.
        let s = PowerEstimator::forces(&v, &kin(1.0 / 3.6, 0.0, 0.0, 0.01));
        assert!((s.f_roll_n - 700.0 * 9.81 * 0.0109).abs() < 1e-9);
    }

    #[test]
    fn standing_time_is_counted_apart_from_traction() {
        // 3 s standing, 2 s rolling at 5 m/s on the flat: all 5 s land in the [0, 1) kW bin
        // or above, but only 3 s of them are standing still; merging adds them.
        let mut e = PowerEstimator::new(Vehicle::default());
        for _ in 0..300 {
            e.push(&kin(0.0, 0.0, 0.0, 0.01));
        }
        for _ in 0..200 {
            e.push(&kin(5.0, 0.0, 0.0, 0.01));
        }
        let s = e.stats();
        let zero_bin = HIST_EDGES_KW.partition_point(|&x| x <= 0.0);
        assert!((s.standstill_s.unwrap_or(0.0) - 3.0).abs() < 1e-9);
        assert!(s.hist_seconds[zero_bin] >= 3.0 - 1e-9);
        let mut m = e.clone();
        m.merge(&e);
        assert!((m.stats().standstill_s.unwrap_or(0.0) - 6.0).abs() < 1e-9);
    }

    #[test]
    fn per_second_means_by_whole_second() {
        let mut b = PerSecond::default();
        let v = Vehicle::default();
        for i in 0..250 {
            let mut k = kin(if i < 100 { 5.0 } else { 10.0 }, 0.0, 0.0, 0.01);
            k.raw.t_s = 1000.0 + i as f64 * 0.01;
            let mut p = PowerEstimator::forces(&v, &k);
            p.t_s = k.raw.t_s;
            b.push(&p);
        }
        b.finish();
        let secs: Vec<(i64, u32)> = b.seconds.iter().map(|s| (s.second, s.samples)).collect();
        assert_eq!(secs, [(0, 100), (1, 100), (2, 50)]);
        assert!((b.seconds[0].speed_kmh - 18.0).abs() < 1e-9);
        assert!((b.seconds[1].speed_kmh - 36.0).abs() < 1e-9);
    }

    #[test]
    fn rms_two_ways_and_energies() {
        let mut e = PowerEstimator::new(Vehicle {
            wind_mps: 0.0,
            ..Vehicle::default()
        });
        // 10 s pulling, 10 s braking hard at the same speed.
        for _ in 0..1000 {
            e.push(&kin(10.0, 0.5, 0.0, 0.01));
        }
        for _ in 0..1000 {
            e.push(&kin(10.0, -1.0, 0.0, 0.01));
        }
        let s = e.stats();
        let v = Vehicle {
            wind_mps: 0.0,
            ..Vehicle::default()
        };
        let p1 = PowerEstimator::forces(&v, &kin(10.0, 0.5, 0.0, 0.0)).power_kw;
        let p2 = PowerEstimator::forces(&v, &kin(10.0, -1.0, 0.0, 0.0)).power_kw;
        assert!(p1 > 0.0 && p2 < 0.0);
        assert!((s.rms_kw.unwrap() - ((p1 * p1 + p2 * p2) / 2.0).sqrt()).abs() < 1e-9);
        assert!((s.rms_positive_kw.unwrap() - (p1 * p1 / 2.0).sqrt()).abs() < 1e-9);
        assert!((s.mean_positive_kw.unwrap() - p1).abs() < 1e-9);
        assert!((s.energy_traction_wh - p1 * 10.0 / 3.6).abs() < 1e-6);
        assert!((s.energy_braking_wh + p2 * 10.0 / 3.6).abs() < 1e-6);
        assert!((s.hist_seconds.iter().sum::<f64>() - 20.0).abs() < 1e-9);
    }
}
