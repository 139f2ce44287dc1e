//! What the analyses are configured with: plain structs with their defaults as Rust values.
//!
//! `roadlog::config` reads them from TOML (`[vehicle]`, `[coastdown]`, `[can.signals]`,
//! `[motor]`, `[battery]`) and reports errors with file:line:column; nothing here reads a file. The
//! defaults are the study's Table 2 and its motor, tested against
//! `config/vehicle-bajaj-re.toml` in the root package.

use super::motor::Motor;
use serde::{Deserialize, Serialize};

/// Everything the analyses are configured with. Recorded in each file's metadata; a key
/// that files from an older version lack (e.g. `battery`) takes its default, so the rest of
/// the recorded setup is still used.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AnalysisSetup {
    pub vehicle: Vehicle,
    pub signals: SignalMap,
    pub coastdown: CoastdownConfig,
    pub motor: Motor,
    pub battery: super::battery::Battery,
}

/// Vehicle parameters (the study's Table 2 by default; a partial `[vehicle]` table takes the
/// keys it does not give from Table 2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Vehicle {
    pub name: String,
    pub mass_vehicle_kg: f64,
    pub mass_payload_kg: f64,
    pub wheel_radius_m: f64,
    pub g_mps2: f64,
    pub crr: f64,
    pub air_density_kgpm3: f64,
    pub cd: f64,
    pub frontal_area_m2: f64,
    pub wind_mps: f64,
    pub rotational_inertia_factor: f64,
    #[serde(default)]
    pub gear_ratios: Vec<f64>,
    #[serde(default = "default_eff")]
    pub driveline_efficiency: f64,
}

fn default_eff() -> f64 {
    0.9
}

impl Default for Vehicle {
    /// The study's Table 2 (= config/vehicle-bajaj-re.toml, tested).
    fn default() -> Self {
        Self {
            name: "Bajaj RE 4S CNG".into(),
            mass_vehicle_kg: 350.0,
            mass_payload_kg: 350.0,
            wheel_radius_m: 0.2365,
            g_mps2: 9.81,
            crr: 0.0109,
            air_density_kgpm3: 1.2,
            cd: 0.4792,
            frontal_area_m2: 2.09,
            wind_mps: 2.0,
            rotational_inertia_factor: 1.04,
            gear_ratios: vec![24.0, 14.5, 9.8, 7.0],
            driveline_efficiency: 0.9,
        }
    }
}

impl Vehicle {
    pub fn total_mass_kg(&self) -> f64 {
        self.mass_vehicle_kg + self.mass_payload_kg
    }
    /// Effective (inertial) mass: rotating parts counted through the vehicle mass factor.
    pub fn effective_mass_kg(&self) -> f64 {
        self.rotational_inertia_factor * self.mass_vehicle_kg + self.mass_payload_kg
    }
}

/// Coast-down detection and acceptance (see `super::coastdown`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CoastdownConfig {
    /// |drive torque| at or below this counts as no drive, N·m.
    pub torque_max_nm: f64,
    /// The heading may wander this far from the run's start heading, degrees.
    pub heading_tol_deg: f64,
    pub min_duration_s: f64,
    /// v_start² / v_end² at least this.
    pub min_v2_ratio: f64,
    /// Fit f1 (N per m/s); false (the default) fixes it to 0: F = f0 + f2·v², the study's
    /// Eq. 3–4 and the TAP-115/116 three-wheeler and EPA motorcycle form. With noisy speeds a
    /// fitted f1 trades off against f0 and f2 and widens their scatter.
    pub fit_f1: bool,
    pub min_pairs: usize,
    pub max_precision_pct: f64,
    /// A manoeuvre is a *run* only when it starts at or above this speed (km/h) and gets
    /// down to `gate_low_kmh`; the rest are candidates, counted by reason.
    pub gate_high_kmh: f64,
    /// The low speed gate (km/h) a run must reach; it goes on below it to the end of the
    /// deceleration (never under 2 m/s).
    pub gate_low_kmh: f64,
    /// Where the grade comes from: `paired` (the default: each run is fitted on a level
    /// road and the pair cancels a constant grade with a term of its own) or `measured`
    /// (the fix's grade, from vertical velocity, in every sample: only worth it where the
    /// grade varies along the stretch, since it adds the receiver's vertical noise).
    pub grade: GradeSource,
}

/// The grade the coast-down fit uses (`[coastdown] grade`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GradeSource {
    #[default]
    Paired,
    Measured,
}

impl GradeSource {
    pub fn name(self) -> &'static str {
        match self {
            GradeSource::Paired => "paired",
            GradeSource::Measured => "measured",
        }
    }
}

impl Default for CoastdownConfig {
    fn default() -> Self {
        Self {
            torque_max_nm: 1.0,
            heading_tol_deg: 10.0,
            min_duration_s: 4.0,
            min_v2_ratio: 2.0,
            fit_f1: false,
            min_pairs: 3,
            max_precision_pct: 2.0,
            gate_high_kmh: 30.0,
            gate_low_kmh: 15.0,
            grade: GradeSource::Paired,
        }
    }
}

/// Which DBC signals the analyses use, as `Message.Signal`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalMap {
    /// Drive torque (roller, wheel or engine torque), N·m.
    pub torque: Option<String>,
    /// Engine or motor speed, rpm.
    pub speed: Option<String>,
    /// Gear number (0 = neutral), when the dyno sends it.
    pub gear: Option<String>,
    /// Roller speed, rpm: lets the gear be inferred from the speed ratio.
    pub roller_speed: Option<String>,
    /// Air speed along the vehicle's axis from an anemometer on it, m/s (what the vehicle
    /// meets: its speed plus the head wind). The coast-down fit then uses the measured wind
    /// instead of estimating one per pair.
    #[serde(default)]
    pub air_speed: Option<String>,
}

impl SignalMap {
    /// (config key, `Message.Signal`) of every signal named.
    pub fn named(&self) -> Vec<(&'static str, &str)> {
        [
            ("torque", &self.torque),
            ("speed", &self.speed),
            ("gear", &self.gear),
            ("roller_speed", &self.roller_speed),
            ("air_speed", &self.air_speed),
        ]
        .into_iter()
        .filter_map(|(k, v)| Some((k, v.as_deref()?)))
        .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_recorded_setup_without_the_newer_keys_keeps_its_vehicle() {
        // Files recorded before `[battery]` existed: their setup must still be read.
        let mut v = serde_json::to_value(AnalysisSetup {
            vehicle: Vehicle {
                mass_vehicle_kg: 410.0,
                ..Vehicle::default()
            },
            ..AnalysisSetup::default()
        })
        .unwrap();
        v.as_object_mut().unwrap().remove("battery");
        let s: AnalysisSetup = serde_json::from_value(v).unwrap();
        assert_eq!(s.vehicle.mass_vehicle_kg, 410.0);
        assert_eq!(s.battery, super::super::battery::Battery::default());
    }
}
