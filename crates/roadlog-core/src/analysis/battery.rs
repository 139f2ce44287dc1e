//! Battery and range sizing from the drive cycle's power at the wheel.
//!
//! **At the battery.** Each sample's wheel power P (the power estimator's) is taken to the
//! battery through the driveline, the motor and its controller:
//! `P_batt = P / (η_driveline·η_motor·η_controller)` while pulling, and
//! `P_batt = P·regen_share·η_driveline·η_motor·η_controller` while braking (negative: the
//! pack is charged; `regen_share` is the part of the braking energy the motor, not the
//! friction brakes, takes). η_motor is a constant or a table over the motor's torque and
//! speed (bilinear, clamped to the table's edges), at the operating point
//! `n = v/r · 60/2π · motor_ratio`, `τ = |T_wheel| / motor_ratio`. Standing samples (P = 0)
//! draw nothing.
//!
//! **Sizing.** Energy per km = the energy over the drive cycle / its distance. The pack for
//! `daily_km`: `E = Wh/km · daily_km / (usable_dod · end_of_life_capacity)` (what is left
//! usable at the end of the pack's life must still cover a day), in kWh and in Ah at the
//! pack's voltage; the C-rate = battery power / capacity at the cycle's peak and RMS; the
//! range of a given pack (new and at end of life) = usable energy / Wh per km.

pub use crate::results::BatterySizing;
use crate::results::{PowerSample, PowerStats};
use serde::{Deserialize, Serialize};

/// `[battery]`: the pack, its use and the drive's efficiencies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Battery {
    /// Distance the pack must cover between charges.
    pub daily_km: f64,
    /// Share of the nominal capacity used (depth of discharge).
    pub usable_dod: f64,
    /// Capacity left at the end of the pack's life, as a share of new.
    pub end_of_life_capacity: f64,
    /// Pack voltage; `None`: the motor's.
    pub voltage_v: Option<f64>,
    /// A given pack's nominal capacity, for its range; `None`: the range of the sized pack.
    pub pack_kwh: Option<f64>,
    /// Share of the braking energy at the wheel the motor takes back (0: friction only).
    pub regen_share: f64,
    pub controller_efficiency: f64,
    /// The motor's efficiency: a constant, or a table over torque and speed.
    pub motor_efficiency: Efficiency,
    /// Motor revolutions per wheel revolution (the retrofit's fixed reduction), for the
    /// efficiency table's operating point.
    pub motor_ratio: f64,
}

impl Default for Battery {
    /// Planning values (docs/analyses.md says where each comes from).
    fn default() -> Self {
        Self {
            daily_km: 100.0,
            usable_dod: 0.8,
            end_of_life_capacity: 0.8,
            voltage_v: None,
            pack_kwh: None,
            regen_share: 0.0,
            controller_efficiency: 0.95,
            motor_efficiency: Efficiency::Constant(0.85),
            motor_ratio: 14.5,
        }
    }
}

/// A motor's efficiency: `motor_efficiency = 0.85`, or a table
/// `motor_efficiency = { speed_rpm = [...], torque_nm = [...], efficiency = [[...], ...] }`
/// with one row per torque and one column per speed.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Efficiency {
    Constant(f64),
    Table(EfficiencyTable),
}

/// A number or a table, with an error that says which two forms are meant.
impl<'de> Deserialize<'de> for Efficiency {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Form;
        impl<'de> serde::de::Visitor<'de> for Form {
            type Value = Efficiency;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "a fraction (e.g. 0.85) or a table { speed_rpm = [...], torque_nm = [...], efficiency = [[...], ...] }",
                )
            }
            fn visit_f64<E: serde::de::Error>(self, x: f64) -> Result<Efficiency, E> {
                Ok(Efficiency::Constant(x))
            }
            fn visit_i64<E: serde::de::Error>(self, x: i64) -> Result<Efficiency, E> {
                Ok(Efficiency::Constant(x as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, x: u64) -> Result<Efficiency, E> {
                Ok(Efficiency::Constant(x as f64))
            }
            fn visit_map<A: serde::de::MapAccess<'de>>(self, m: A) -> Result<Efficiency, A::Error> {
                let t =
                    EfficiencyTable::deserialize(serde::de::value::MapAccessDeserializer::new(m))?;
                Ok(Efficiency::Table(t))
            }
        }
        d.deserialize_any(Form)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EfficiencyTable {
    pub speed_rpm: Vec<f64>,
    pub torque_nm: Vec<f64>,
    pub efficiency: Vec<Vec<f64>>,
}

impl EfficiencyTable {
    /// What is wrong with the table, if anything (for the config's error message).
    pub fn problem(&self) -> Option<String> {
        let rising = |x: &[f64]| !x.is_empty() && x.windows(2).all(|w| w[1] > w[0]);
        if !rising(&self.speed_rpm) || !rising(&self.torque_nm) {
            return Some("speed_rpm and torque_nm must each rise, with at least one value".into());
        }
        if self.efficiency.len() != self.torque_nm.len()
            || self
                .efficiency
                .iter()
                .any(|r| r.len() != self.speed_rpm.len())
        {
            return Some(format!(
                "efficiency needs {} rows (one per torque) of {} values (one per speed)",
                self.torque_nm.len(),
                self.speed_rpm.len()
            ));
        }
        let bad = self
            .efficiency
            .iter()
            .flatten()
            .any(|e| !(*e > 0.0 && *e <= 1.0));
        bad.then(|| "every efficiency must be a fraction: 0 < value <= 1".into())
    }

    /// Bilinear interpolation, clamped to the table's edges.
    fn at(&self, rpm: f64, torque: f64) -> f64 {
        let (i, fx) = locate(&self.speed_rpm, rpm);
        let (j, fy) = locate(&self.torque_nm, torque);
        // A table that fails `problem()` is refused by every reader of setups; should one
        // get here anyway, it gives NaN (counted as no answer), never an index panic.
        let e = |j: usize, i: usize| {
            self.efficiency
                .get(j)
                .and_then(|r| r.get(i))
                .copied()
                .unwrap_or(f64::NAN)
        };
        let (i1, j1) = (
            (i + 1).min(self.speed_rpm.len().saturating_sub(1)),
            (j + 1).min(self.torque_nm.len().saturating_sub(1)),
        );
        let low = e(j, i) + (e(j, i1) - e(j, i)) * fx;
        let high = e(j1, i) + (e(j1, i1) - e(j1, i)) * fx;
        low + (high - low) * fy
    }
}

/// The cell of a rising axis holding `x` and the fraction across it (clamped to the ends).
fn locate(axis: &[f64], x: f64) -> (usize, f64) {
    let Some(last) = axis.len().checked_sub(1) else {
        return (0, 0.0);
    };
    if last == 0 || x <= axis[0] {
        return (0, 0.0);
    }
    if x >= axis[last] {
        return (last, 0.0);
    }
    let i = axis.partition_point(|&a| a <= x) - 1;
    (i, (x - axis[i]) / (axis[i + 1] - axis[i]))
}

/// Takes wheel power to the battery.
#[derive(Debug, Clone, PartialEq)]
pub struct Drivetrain {
    pub driveline_efficiency: f64,
    pub wheel_radius_m: f64,
    pub battery: Battery,
}

impl Drivetrain {
    /// The motor's efficiency at this sample's operating point.
    pub fn motor_efficiency(&self, s: &PowerSample) -> f64 {
        match &self.battery.motor_efficiency {
            Efficiency::Constant(e) => *e,
            Efficiency::Table(t) => {
                let ratio = self.battery.motor_ratio;
                let rpm = s.speed_mps / self.wheel_radius_m * 60.0 / std::f64::consts::TAU * ratio;
                t.at(rpm, s.wheel_torque_nm.abs() / ratio)
            }
        }
    }

    /// Battery power (kW; negative while charging) for one sample.
    pub fn battery_kw(&self, s: &PowerSample) -> f64 {
        let p = s.power_kw;
        if p == 0.0 {
            return 0.0;
        }
        let eta = self.driveline_efficiency
            * self.motor_efficiency(s)
            * self.battery.controller_efficiency;
        if p > 0.0 {
            p / eta.max(1e-3)
        } else {
            p * self.battery.regen_share * eta
        }
    }
}

/// The battery sizing from the drive cycle's power statistics (`None` without the
/// per-km energies: under 10 m driven, or no drivetrain).
pub fn size(b: &Battery, p: &PowerStats, motor_voltage_v: f64) -> Option<BatterySizing> {
    let km = p.distance_km?;
    let wh_per_km = p.battery_wh_per_km?;
    let back = p.battery_in_wh.unwrap_or(0.0);
    let voltage = b.voltage_v.unwrap_or(motor_voltage_v);
    let daily_kwh = wh_per_km * b.daily_km / 1000.0;
    let capacity_kwh = daily_kwh / (b.usable_dod * b.end_of_life_capacity);
    let pack = b.pack_kwh.unwrap_or(capacity_kwh);
    let range = |kwh: f64| (wh_per_km > 0.0).then(|| kwh * b.usable_dod * 1000.0 / wh_per_km);
    let c_rate = |kw: Option<f64>| kw.map(|k| k / capacity_kwh).filter(|c| c.is_finite());
    Some(BatterySizing {
        distance_km: km,
        wheel_traction_wh_per_km: p.wheel_wh_per_km?,
        wheel_braking_wh_per_km: p.energy_braking_wh / km,
        battery_wh_per_km: wh_per_km,
        regenerated_wh_per_km: back / km,
        daily_km: b.daily_km,
        daily_energy_kwh: daily_kwh,
        usable_dod: b.usable_dod,
        end_of_life_capacity: b.end_of_life_capacity,
        capacity_kwh,
        voltage_v: voltage,
        capacity_ah: capacity_kwh * 1000.0 / voltage,
        battery_peak_kw: p.battery_peak_kw,
        battery_rms_kw: p.battery_rms_kw,
        c_rate_peak: c_rate(p.battery_peak_kw),
        c_rate_rms: c_rate(p.battery_rms_kw),
        pack_kwh: pack,
        range_km: range(pack),
        range_end_of_life_km: range(pack * b.end_of_life_capacity),
        efficiency: match &b.motor_efficiency {
            Efficiency::Constant(e) => format!(
                "motor {e} × controller {} × driveline (vehicle); regeneration share {}",
                b.controller_efficiency, b.regen_share
            ),
            Efficiency::Table(_) => format!(
                "motor table over torque and speed (ratio {}) × controller {} × driveline (vehicle); regeneration share {}",
                b.motor_ratio, b.controller_efficiency, b.regen_share
            ),
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(v: f64, torque: f64, p_kw: f64) -> PowerSample {
        PowerSample {
            t_s: 0.0,
            speed_mps: v,
            accel_mps2: 0.0,
            grade: 0.0,
            f_roll_n: 0.0,
            f_aero_n: 0.0,
            f_grade_n: 0.0,
            f_inertia_n: 0.0,
            f_total_n: 0.0,
            wheel_torque_nm: torque,
            power_kw: p_kw,
        }
    }

    fn drivetrain(b: Battery) -> Drivetrain {
        Drivetrain {
            driveline_efficiency: 0.9,
            wheel_radius_m: 0.25,
            battery: b,
        }
    }

    #[test]
    fn traction_divides_and_regeneration_multiplies_by_the_efficiencies() {
        let d = drivetrain(Battery {
            regen_share: 0.5,
            ..Battery::default()
        });
        let eta = 0.9 * 0.85 * 0.95;
        assert!((d.battery_kw(&sample(10.0, 100.0, 4.0)) - 4.0 / eta).abs() < 1e-12);
        assert!((d.battery_kw(&sample(10.0, -100.0, -4.0)) + 4.0 * 0.5 * eta).abs() < 1e-12);
        assert_eq!(d.battery_kw(&sample(0.0, 0.0, 0.0)), 0.0);
    }

    #[test]
    fn the_table_is_interpolated_at_the_motor_operating_point() {
        let t = EfficiencyTable {
            speed_rpm: vec![0.0, 4000.0],
            torque_nm: vec![0.0, 20.0],
            efficiency: vec![vec![0.6, 0.8], vec![0.7, 0.9]],
        };
        assert_eq!(t.problem(), None);
        assert!((t.at(2000.0, 10.0) - 0.75).abs() < 1e-12);
        assert!(
            (t.at(9000.0, 50.0) - 0.9).abs() < 1e-12,
            "clamped to the edges"
        );
        let d = drivetrain(Battery {
            motor_efficiency: Efficiency::Table(t),
            motor_ratio: 10.0,
            ..Battery::default()
        });
        // v = 10.472 m/s on r = 0.25 m: 400 rpm at the wheel, 4000 at the motor; 100 N·m at
        // the wheel is 10 N·m at the motor: the table's 0.85.
        let v = 400.0 / 60.0 * std::f64::consts::TAU * 0.25;
        assert!((d.motor_efficiency(&sample(v, 100.0, 1.0)) - 0.85).abs() < 1e-9);
        let bad = EfficiencyTable {
            speed_rpm: vec![0.0, 1.0],
            torque_nm: vec![0.0],
            efficiency: vec![vec![0.9]],
        };
        assert!(bad.problem().unwrap().contains("1 rows"));
    }
}
