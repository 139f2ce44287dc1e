//! What the analyses publish, as plain data: one [`Output`] per result on its own
//! `/analysis/*` topic, and the whole-session [`Report`] (`roadlog analyze --json`).
//!
//! This module depends on nothing else in the crate, so the event model can carry an
//! [`Output`] (`event::Payload::Analysis`) without the bottom layer importing the analyses.
//! The analyses (`crate::analysis`) produce these values; their modules re-export them.

use serde::{Deserialize, Serialize};

// ---- power (crate::analysis::power)

/// Forces and power at one sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PowerSample {
    pub t_s: f64,
    pub speed_mps: f64,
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

/// Running statistics, all time-weighted (each sample weighs the time to the next fix), idle
/// time included.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PowerStats {
    pub duration_s: f64,
    pub samples: u64,
    /// √(mean P²) over every sample: braking power squared too (a motor that regenerates
    /// everything).
    pub rms_kw: Option<f64>,
    /// √(mean max(P,0)²): braking clipped to zero (friction brakes only).
    pub rms_positive_kw: Option<f64>,
    pub peak_kw: Option<f64>,
    /// Mean of P over the time P > 0 (the mean traction power while pulling).
    pub mean_positive_kw: Option<f64>,
    pub energy_traction_wh: f64,
    /// Energy at the wheel while P < 0: what regeneration could recover at most.
    pub energy_braking_wh: f64,
    pub peak_wheel_torque_nm: Option<f64>,
    pub hist_edges_kw: Vec<f64>,
    /// Seconds in each bin: `(-inf, e0), [e0, e1), …, [e_last, inf)`.
    pub hist_seconds: Vec<f64>,
    /// Of those, the seconds standing still (below `analysis::cycle::IDLE_KMH`, where P is 0,
    /// so all in the `[0, 1)` kW bin): idle, not traction (`None` in files from before it).
    pub standstill_s: Option<f64>,
    /// Distance over the same samples (∫v·dt), km (`None` in files from before it).
    pub distance_km: Option<f64>,
    /// Energy at the wheel while pulling, per km (`energy_traction_wh / distance_km`).
    pub wheel_wh_per_km: Option<f64>,
    /// At the battery, through the configured efficiencies (`analysis::battery`): energy
    /// drawn, energy regenerated into the pack, net per km, and the power's peak and RMS.
    pub battery_out_wh: Option<f64>,
    pub battery_in_wh: Option<f64>,
    pub battery_wh_per_km: Option<f64>,
    pub battery_peak_kw: Option<f64>,
    pub battery_rms_kw: Option<f64>,
}

// ---- coast-down (crate::analysis::coastdown)

/// A fitted road load.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Coefficients {
    pub f0_n: f64,
    pub f1_n_per_mps: f64,
    pub f2_n_per_mps2: f64,
}

/// One candidate run and its verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastRun {
    pub index: usize,
    /// Seconds since the first fix of the stream.
    pub start_s: f64,
    pub end_s: f64,
    pub v_start_kmh: f64,
    pub v_end_kmh: f64,
    pub heading_deg: Option<f64>,
    pub mean_grade: f64,
    pub valid: bool,
    /// Why the run is invalid, or "ok".
    pub reason: String,
    /// What ended the candidate (brake, torque, slow, not decelerating, turning, gap, end).
    pub ended_by: String,
    /// Levenberg–Marquardt fit of v(t).
    pub fit: Option<Coefficients>,
    /// Standard errors of the fit's coefficients from its covariance (s²·(JᵀJ)⁻¹; they
    /// treat the 25 Hz samples as independent).
    pub fit_se: Option<Coefficients>,
    pub fit_rmse_mps: Option<f64>,
    /// Time-in-band cross-check.
    pub time_in_band: Option<Coefficients>,
}

/// The set of runs so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastSet {
    /// Manoeuvres seen so far: the runs (valid or not) and the candidates that were not runs.
    pub candidates: usize,
    /// Why each candidate that is not a run is not one (reason → count): it started below
    /// the high gate, ended above the low gate, or lasted under 2 s.
    #[serde(default)]
    pub candidate_reasons: std::collections::BTreeMap<String, usize>,
    /// Where the fit's grade came from: `paired` or `measured` (`[coastdown] grade`).
    #[serde(default)]
    pub grade: String,
    /// The mean along-road wind from the pairs (m/s, blowing against `wind_heading_deg`:
    /// a head wind for runs on that heading), its 95 % half-width over the pairs, and the
    /// heading it is counted against (the first pair's first run). `None` without a pair.
    #[serde(default)]
    pub wind_mps: Option<f64>,
    #[serde(default)]
    pub wind_ci95_mps: Option<f64>,
    #[serde(default)]
    pub wind_heading_deg: Option<f64>,
    /// Each pair's joint fit: the values the set averages.
    #[serde(default)]
    pub pair_fits: Vec<CoastPair>,
    pub valid_runs: usize,
    pub pairs: usize,
    pub paired: bool,
    pub f0_n: Option<f64>,
    pub f1_n_per_mps: Option<f64>,
    pub f2_n_per_mps2: Option<f64>,
    pub crr: Option<f64>,
    pub cd: Option<f64>,
    pub precision_pct: Option<f64>,
    /// 95 % confidence half-widths of Crr and Cd over the pairs (Student t: t95(n)/√n · s
    /// of the pairs' values; runs when unpaired): `crr ± crr_ci95`. `None` below two.
    pub crr_ci95: Option<f64>,
    pub cd_ci95: Option<f64>,
    /// When f1 is fitted: its 95 % half-width over the pairs, and whether the interval
    /// excludes 0 (`false`: f1 is not significantly different from 0; fix it, `fit_f1 =
    /// false`). `None` when f1 is not fitted.
    pub f1_ci95_n_per_mps: Option<f64>,
    pub f1_significant: Option<bool>,
    /// The same from the time-in-band method (mean over the same runs).
    pub time_in_band_crr: Option<f64>,
    pub time_in_band_cd: Option<f64>,
    pub accepted: bool,
    pub rule: String,
    /// What the driver should do next (`None` in files recorded before it existed).
    pub guidance: Option<CoastGuidance>,
}

/// One opposite-direction pair fitted jointly: both runs share f0, f1, f2; the air speed is
/// v + w on the first run and v − w on the second (so the wind's f2·w² is not left in f0);
/// with `grade = paired` a force ±`offset_n` (m·g·sin θ of a constant grade, and anything
/// else that changes sign with the direction) is fitted too.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastPair {
    /// The two runs' indices.
    pub runs: [usize; 2],
    pub f0_n: f64,
    pub f1_n_per_mps: f64,
    pub f2_n_per_mps2: f64,
    /// Head wind on the first run (m/s; the second run has it from behind).
    pub wind_mps: f64,
    /// The first run's extra force (N; the second run's is minus it): m·g·sin θ of the grade
    /// climbing in the first run's direction. `None` with `grade = measured`.
    pub offset_n: Option<f64>,
    pub rmse_mps: f64,
    pub converged: bool,
    /// Standard errors of f0, f1, f2 and w from the fit's covariance, widened for the
    /// residuals' autocorrelation (see `analysis::fit::standard_errors`).
    pub se: Option<Coefficients>,
    pub wind_se_mps: Option<f64>,
    /// The wind came from an anemometer (`[can.signals] air_speed`), not the fit.
    #[serde(default)]
    pub wind_measured: bool,
}

/// Advice after each run: the direction of the next one, and how many more pairs the set
/// needs at the scatter seen so far.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastGuidance {
    /// The heading (degrees from north) the next run must be driven on: the opposite of a
    /// valid run still waiting for its partner. `None` when either way starts a new pair.
    pub next_heading_deg: Option<f64>,
    /// The candidate index of the run waiting for its partner.
    pub pairs_with_run: Option<usize>,
    /// Pairs the set is expected to need in all to reach `max_precision_pct` (and
    /// `min_pairs`) at the scatter seen so far; `None` before two pairs, or when even
    /// [`GUIDANCE_MAX_PAIRS`] would not do.
    pub pairs_needed: Option<usize>,
    /// `pairs_needed` minus the pairs so far (0 once accepted).
    pub pairs_more: Option<usize>,
    /// One line for the driver, e.g. "next: heading 240° (pairs run 5); about 2 more pairs
    /// to reach 2 %".
    pub advice: String,
}

/// The most pairs the guidance estimates before saying the scatter is too large.
pub const GUIDANCE_MAX_PAIRS: usize = 30;

// ---- drive cycle (crate::analysis::cycle)

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MicroTrip {
    pub index: usize,
    /// Seconds since the first fix.
    pub start_s: f64,
    pub duration_s: f64,
    pub distance_m: f64,
    pub max_speed_kmh: f64,
    pub mean_speed_kmh: f64,
    pub running_speed_kmh: Option<f64>,
    pub idle_share: f64,
    pub accel_share: f64,
    pub decel_share: f64,
    pub cruise_share: f64,
    pub creep_share: f64,
    pub rpa_mps2: Option<f64>,
    pub pke_mps2: Option<f64>,
    pub coastdown: bool,
}

// ---- dyno (crate::analysis::dyno)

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

// ---- motor check (crate::analysis::motor)

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotorCheck {
    pub name: String,
    pub required_power_kw: Option<f64>,
    pub required_power_at_motor_kw: Option<f64>,
    pub required_torque_nm: Option<f64>,
    pub rated_power_kw: f64,
    pub max_torque_nm: f64,
    pub torque_at_shaft_nm: f64,
    pub power_ok: Option<bool>,
    pub torque_ok: Option<bool>,
    pub two_speed_low_ratio: Option<f64>,
    pub verdict: String,
}

// ---- what is published

/// One analysis result, published on its own channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Output {
    Power(PowerSample),
    // The large results are boxed: an envelope is moved several times on its way to the
    // sinks, and at 32 000 CAN frames/s the copies of a 384-byte envelope were ~4 % of the
    // daemon thread (perf, issue 18).
    PowerStats(Box<PowerStats>),
    CoastRun(Box<CoastRun>),
    CoastSet(Box<CoastSet>),
    MicroTrip(Box<MicroTrip>),
    Dyno(Box<DynoSummary>),
    CoastState(CoastState),
    Report(Box<Report>),
}

/// Whether a coast-down candidate is in progress (published when it changes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastState {
    /// "idle" or "in run".
    pub state: String,
    /// Start of the candidate (seconds since the first fix) and its speed then.
    pub since_s: Option<f64>,
    pub v_start_kmh: Option<f64>,
}

impl Output {
    pub fn topic(&self) -> &'static str {
        match self {
            Output::Power(_) => "/analysis/power",
            Output::PowerStats(_) => "/analysis/power_stats",
            Output::CoastRun(_) => "/analysis/coastdown/run",
            Output::CoastSet(_) => "/analysis/coastdown",
            Output::MicroTrip(_) => "/analysis/microtrip",
            Output::Dyno(_) => "/analysis/dyno",
            Output::CoastState(_) => "/analysis/coastdown/state",
            Output::Report(_) => "/analysis/report",
        }
    }
}

/// Every topic an [`Output`] can have.
pub const TOPICS: [&str; 8] = [
    "/analysis/coastdown/state",
    "/analysis/power",
    "/analysis/power_stats",
    "/analysis/coastdown/run",
    "/analysis/coastdown",
    "/analysis/microtrip",
    "/analysis/dyno",
    "/analysis/report",
];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DriveCycleReport {
    pub duration_s: f64,
    pub distance_km: f64,
    pub max_speed_kmh: f64,
    pub mean_speed_kmh: f64,
    pub trailing_idle_s: f64,
    pub excluded_coastdown_microtrips: usize,
    pub microtrips: Vec<MicroTrip>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoastdownReport {
    pub runs: Vec<CoastRun>,
    #[serde(flatten)]
    pub set: CoastSet,
}

/// The whole result (`roadlog analyze --json`); absent data is `null`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub drive_cycle: Option<DriveCycleReport>,
    pub power: Option<PowerStats>,
    /// Which samples `power` covers.
    pub power_scope: String,
    pub coastdown: CoastdownReport,
    pub dyno: Option<DynoSummary>,
    pub motor: MotorCheck,
    /// Battery and range sizing from the drive cycle (`None` without one).
    pub battery: Option<BatterySizing>,
    /// RMS power and energy per km with Crr, Cd, mass and wind each ±10 % (empty without a
    /// drive cycle).
    #[serde(default)]
    pub sensitivity: Vec<SensitivityRow>,
}

/// The drive cycle's numbers with one input changed (`analysis::sensitivity`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensitivityRow {
    /// `crr`, `cd`, `mass` (vehicle and payload) or `wind`.
    pub parameter: String,
    pub change_pct: f64,
    /// The input's changed value (mass in kg, wind in m/s).
    pub value: f64,
    pub rms_kw: Option<f64>,
    pub rms_change_pct: Option<f64>,
    pub battery_wh_per_km: Option<f64>,
    pub battery_wh_per_km_change_pct: Option<f64>,
}

/// The pack a day of the drive cycle needs, and a pack's range (`analysis::battery`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BatterySizing {
    /// The drive cycle's distance the energies are divided by.
    pub distance_km: f64,
    /// At the wheel: while pulling, and while braking (what regeneration could take at most).
    pub wheel_traction_wh_per_km: f64,
    pub wheel_braking_wh_per_km: f64,
    /// At the battery: net (drawn − regenerated), and regenerated.
    pub battery_wh_per_km: f64,
    pub regenerated_wh_per_km: f64,
    pub daily_km: f64,
    pub daily_energy_kwh: f64,
    pub usable_dod: f64,
    pub end_of_life_capacity: f64,
    /// Nominal capacity so that a day fits in the usable share at the end of life.
    pub capacity_kwh: f64,
    pub voltage_v: f64,
    pub capacity_ah: f64,
    pub battery_peak_kw: Option<f64>,
    pub battery_rms_kw: Option<f64>,
    /// Battery power / nominal capacity (1/h) at the peak and the RMS.
    pub c_rate_peak: Option<f64>,
    pub c_rate_rms: Option<f64>,
    /// The pack the range is for (`[battery] pack_kwh`, else the sized one), its range new
    /// and at the end of its life.
    pub pack_kwh: f64,
    pub range_km: Option<f64>,
    pub range_end_of_life_km: Option<f64>,
    /// The efficiencies used, in words.
    pub efficiency: String,
}
