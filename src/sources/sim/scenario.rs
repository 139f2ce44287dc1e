//! The simulated session, sample by sample at 100 Hz: the urban drive cycle, a block of
//! coast-down runs in alternating directions, and a dyno torque sweep through the gears.
//!
//! Longitudinal dynamics of the study's vehicle (Table 2 parameters):
//! `m_eff·dv/dt = F_drive − m·g·Crr·cos θ − ½·ρ·Cd·A·v_rel·|v_rel| − m·g·sin θ`, with
//! `m_eff = γ·m_vehicle + m_payload` and `v_rel` the air speed (vehicle speed plus head wind).
//! During the drive cycle the driver follows the cycle's speed exactly (the force needed is
//! whatever the equation gives); during a coast-down `F_drive = 0` and the equation is
//! integrated (RK4) — that is the truth the coast-down analysis must recover.

use super::cycle::{self, MicroTripProfile};
use crate::core::analysis::setup::Vehicle;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub const RATE_HZ: f64 = 100.0;
pub const DT: f64 = 1.0 / RATE_HZ;
const EARTH_R: f64 = 6_371_000.0;

/// Parameters of the simulated session.
#[derive(Debug, Clone)]
pub struct SimParams {
    pub vehicle: Vehicle,
    pub seed: u64,
    /// Start position (near Bengaluru: East longitude positive).
    pub start_lat_deg: f64,
    pub start_lon_deg: f64,
    /// Wind speed and the direction it blows from (degrees from north).
    pub wind_mps: f64,
    pub wind_from_deg: f64,
    /// Run-to-run variation of the wind speed (1 sigma, m/s): each coast-down run meets
    /// `wind_mps + N(0, wind_gust_mps)`, as the wind changes over a morning's runs. 0 keeps
    /// the wind constant.
    pub wind_gust_mps: f64,
    /// Road grade on the coast-down stretch (rise/run), and its heading.
    pub coast_grade: f64,
    pub coast_heading_deg: f64,
    pub coast_runs: usize,
    pub coast_start_kmh: f64,
    pub coast_end_kmh: f64,
    /// 1-sigma GNSS speed noise, m/s.
    pub speed_noise_mps: f64,
    pub drive_cycle: bool,
    /// Drive micro-trips with this share of time per traffic condition
    /// (`cycle::MIX_CLASSES`) instead of Table 1's eight.
    pub traffic_mix: Option<[f64; 4]>,
    pub coastdown: bool,
    pub dyno: bool,
    /// The receiver's output rate: a frame every `100 / gnss_hz` samples (a divisor of 100:
    /// 10, 20, 25, 50 or 100 Hz); the physics runs at 100 Hz regardless.
    pub gnss_hz: u32,
    /// Which receiver the simulator is: a VBOX 3i or a u-blox.
    pub receiver: SimReceiver,
}

/// The simulated receiver's protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SimReceiver {
    /// `$VBOX3i` frames, with the brake trigger and the VBOX's accelerations.
    #[default]
    Vbox3i,
    /// UBX NAV-PVT frames (at most 25 Hz), `sAcc` the speed noise it adds.
    Ublox,
}

impl SimReceiver {
    /// The rate it sends at: `asked` (Hz) or its default, 100 Hz for a VBOX 3i and 10 Hz
    /// for a u-blox, which sends at most 25 Hz (the error names the rates it takes).
    pub fn rate_hz(self, asked: Option<u32>) -> Result<u32, String> {
        match (self, asked) {
            (SimReceiver::Vbox3i, hz) => Ok(hz.unwrap_or(100)),
            (SimReceiver::Ublox, None) => Ok(10),
            (SimReceiver::Ublox, Some(hz @ (10 | 20 | 25))) => Ok(hz),
            (SimReceiver::Ublox, Some(hz)) => Err(format!(
                "{hz}: a u-blox sends at most 25 Hz; use 10, 20 or 25 with --gnss ublox"
            )),
        }
    }
}

impl SimParams {
    pub fn new(vehicle: Vehicle) -> Self {
        Self {
            wind_mps: vehicle.wind_mps,
            vehicle,
            seed: 1,
            start_lat_deg: 12.9716,
            start_lon_deg: 77.5946,
            wind_from_deg: 60.0,
            wind_gust_mps: 0.0,
            coast_grade: 0.0,
            coast_heading_deg: 60.0,
            coast_runs: 6,
            coast_start_kmh: 55.0,
            coast_end_kmh: 12.0,
            speed_noise_mps: 0.03,
            drive_cycle: true,
            traffic_mix: None,
            coastdown: true,
            dyno: true,
            gnss_hz: 100,
            receiver: SimReceiver::Vbox3i,
        }
    }
}

/// The dyno's readings at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DynoSample {
    pub engine_torque_nm: f64,
    pub engine_rpm: f64,
    pub gear: u8,
    /// 0 idle, 1 sweep, 2 hold.
    pub mode: u8,
    pub roller_rpm: f64,
    pub wheel_torque_nm: f64,
    pub roller_power_kw: f64,
}

/// The true state at one instant, plus what the GNSS reports (noise added).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t_s: f64,
    pub phase: Phase,
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub heading_deg: f64,
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub height_m: f64,
    pub vertical_velocity_mps: f64,
    pub yaw_rate_dps: f64,
    pub distance_m: f64,
    pub brake: bool,
    /// What the receiver reports for speed (true speed + noise, never negative).
    pub gnss_speed_mps: f64,
    pub satellites: u8,
    pub dyno: Option<DynoSample>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Phase {
    Drive,
    CoastDown,
    Dyno,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum CoastStep {
    /// Standing before the first run (a stop between the drive cycle and the coast-downs).
    Wait(f64),
    Accelerate,
    Hold(f64),
    Coast,
    Brake,
    Stop(f64),
}

/// Engine torque at full load, per gear (peaks 12–13 N·m, as the study measured).
pub fn engine_torque_nm(rpm: f64, gear: u8) -> f64 {
    let peak = [12.2, 12.6, 12.9, 12.4][(gear.clamp(1, 4) - 1) as usize];
    (peak - 8.6 * ((rpm - 4500.0) / 3000.0).powi(2)).max(0.5)
}

pub struct Scenario {
    p: SimParams,
    rng: ChaCha8Rng,
    noise: Normal<f64>,
    trips: Vec<MicroTripProfile>,
    trip_starts: Vec<f64>,
    drive_end_s: f64,
    t: f64,
    i: u64,
    // kinematic state
    v: f64,
    heading: f64,
    heading_target: f64,
    next_turn_at_m: f64,
    lat: f64,
    lon: f64,
    dist: f64,
    height: f64,
    // coast-down state
    coast_step: CoastStep,
    coast_run: usize,
    coast_origin_m: f64,
    /// The wind this coast-down run meets, and the generator of its changes (apart from
    /// `rng`, so a constant wind leaves every other draw as it was).
    run_wind_mps: f64,
    gust_rng: ChaCha8Rng,
    // dyno state
    dyno_t: f64,
    phase: Phase,
    done: bool,
    sats: u8,
}

fn road_height(s: f64) -> f64 {
    920.0
        + 8.0 * (2.0 * std::f64::consts::PI * s / 1500.0).sin()
        + 3.0 * (2.0 * std::f64::consts::PI * s / 430.0).sin()
}

impl Scenario {
    pub fn new(p: SimParams) -> Self {
        let table_1: f64 = cycle::TABLE_1.iter().map(|m| m.duration_s).sum();
        let trips = match (p.drive_cycle, p.traffic_mix) {
            (false, _) => vec![],
            (true, Some(mix)) => cycle::build_mix(p.seed, &mix, table_1),
            (true, None) => cycle::build(p.seed),
        };
        let mut trip_starts = vec![];
        let mut t = 0.0;
        for tr in &trips {
            trip_starts.push(t);
            t += (tr.speeds.len() - 1) as f64 * cycle::DT;
        }
        let phase = if p.drive_cycle {
            Phase::Drive
        } else if p.coastdown {
            Phase::CoastDown
        } else {
            Phase::Dyno
        };
        let heading = if phase == Phase::CoastDown {
            p.coast_heading_deg
        } else {
            0.0
        };
        let mut s = Self {
            rng: ChaCha8Rng::seed_from_u64(p.seed ^ 0x5eed),
            noise: Normal::new(0.0, p.speed_noise_mps.max(0.0))
                .unwrap_or(Normal::new(0.0, 0.0).expect("zero sigma")),
            lat: p.start_lat_deg,
            lon: p.start_lon_deg,
            height: road_height(0.0),
            trips,
            trip_starts,
            drive_end_s: t,
            t: 0.0,
            i: 0,
            v: 0.0,
            heading,
            heading_target: heading,
            next_turn_at_m: 400.0,
            dist: 0.0,
            coast_step: CoastStep::Wait(10.0),
            coast_run: 0,
            coast_origin_m: 0.0,
            run_wind_mps: p.wind_mps,
            gust_rng: ChaCha8Rng::seed_from_u64(p.seed ^ 0x9057),
            dyno_t: 0.0,
            phase,
            done: false,
            sats: 11,
            p,
        };
        s.change_wind();
        s
    }

    fn cycle_speed(&self, t: f64) -> f64 {
        let idx = self
            .trip_starts
            .partition_point(|&s| s <= t)
            .saturating_sub(1);
        let Some(tr) = self.trips.get(idx) else {
            return 0.0;
        };
        let x = (t - self.trip_starts[idx]) / cycle::DT;
        let i = x.floor() as usize;
        let f = x - i as f64;
        match (tr.speeds.get(i), tr.speeds.get(i + 1)) {
            (Some(a), Some(b)) => a + (b - a) * f,
            (Some(a), None) => *a,
            _ => 0.0,
        }
    }

    fn head_wind(&self, heading: f64) -> f64 {
        self.run_wind_mps * (heading - self.p.wind_from_deg).to_radians().cos()
    }

    /// A new run's wind (`wind_gust_mps` > 0 only).
    fn change_wind(&mut self) {
        if self.p.wind_gust_mps > 0.0
            && let Ok(n) = Normal::new(self.p.wind_mps, self.p.wind_gust_mps)
        {
            self.run_wind_mps = n.sample(&mut self.gust_rng);
        }
    }

    /// Road-load deceleration of a coasting vehicle at speed v.
    fn coast_decel(&self, v: f64, heading: f64, grade: f64) -> f64 {
        let veh = &self.p.vehicle;
        let m = veh.total_mass_kg();
        let theta = grade.atan();
        let vr = v + self.head_wind(heading);
        let f = m * veh.g_mps2 * veh.crr * theta.cos()
            + 0.5 * veh.air_density_kgpm3 * veh.cd * veh.frontal_area_m2 * vr * vr.abs()
            + m * veh.g_mps2 * theta.sin();
        f / veh.effective_mass_kg()
    }

    fn step_drive(&mut self) -> (f64, f64, f64, bool) {
        let v_new = self.cycle_speed(self.t + DT);
        let a = (v_new - self.v) / DT;
        // Turns: every few hundred metres while moving, a turn of ±90°.
        if self.dist >= self.next_turn_at_m {
            let sign = if self.rng.random_bool(0.5) { 1.0 } else { -1.0 };
            self.heading_target += sign * 90.0;
            self.next_turn_at_m = self.dist + self.rng.random_range(250.0..1200.0);
        }
        let grade = (road_height(self.dist + 1.0) - road_height(self.dist - 1.0)) / 2.0;
        // Slowing down faster than the road load would (with 0.05 m/s² to spare) takes the
        // brakes, and the VBOX's brake trigger says so.
        let brake = self.v > 0.0 && a < -self.coast_decel(self.v, self.heading, grade) - 0.05;
        (v_new, a, grade, brake)
    }

    fn step_coast(&mut self) -> (f64, f64, f64, bool) {
        let grade_sign = if self.coast_run.is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        let grade = self.p.coast_grade * grade_sign;
        let v_start = self.p.coast_start_kmh / 3.6;
        let v_end = self.p.coast_end_kmh / 3.6;
        let heading = self.heading;
        let (v_new, brake) = match self.coast_step {
            CoastStep::Wait(left) => {
                self.coast_step = if left <= DT {
                    CoastStep::Accelerate
                } else {
                    CoastStep::Wait(left - DT)
                };
                (0.0, false)
            }
            CoastStep::Accelerate => {
                let v = (self.v + 1.2 * DT).min(v_start);
                if v >= v_start {
                    self.coast_step = CoastStep::Hold(3.0);
                }
                (v, false)
            }
            CoastStep::Hold(left) => {
                self.coast_step = if left <= DT {
                    CoastStep::Coast
                } else {
                    CoastStep::Hold(left - DT)
                };
                (self.v, false)
            }
            CoastStep::Coast => {
                let f = |v: f64| -self.coast_decel(v, heading, grade);
                let v0 = self.v;
                let k1 = f(v0);
                let k2 = f(v0 + 0.5 * DT * k1);
                let k3 = f(v0 + 0.5 * DT * k2);
                let k4 = f(v0 + DT * k3);
                let v = v0 + DT / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
                if v <= v_end {
                    self.coast_step = CoastStep::Brake;
                }
                (v.max(0.0), false)
            }
            CoastStep::Brake => {
                let v = (self.v - 2.0 * DT).max(0.0);
                if v == 0.0 {
                    self.coast_step = CoastStep::Stop(8.0);
                }
                (v, true)
            }
            CoastStep::Stop(left) => {
                if left <= DT {
                    self.coast_run += 1;
                    self.coast_step = CoastStep::Accelerate;
                    // U-turn while stopped: next run the other way.
                    self.heading = (self.heading + 180.0).rem_euclid(360.0);
                    self.heading_target = self.heading;
                    self.change_wind();
                } else {
                    self.coast_step = CoastStep::Stop(left - DT);
                }
                (0.0, false)
            }
        };
        let a = (v_new - self.v) / DT;
        (v_new, a, grade, brake)
    }

    fn dyno_sample(&mut self) -> Option<DynoSample> {
        // 5 s idle, then per gear: 3 s hold at 1500 rpm, 20 s sweep to 5800 rpm, 4 s idle.
        let t = self.dyno_t;
        let veh = &self.p.vehicle;
        let ratios = if veh.gear_ratios.is_empty() {
            vec![24.0, 14.5, 9.8, 7.0]
        } else {
            veh.gear_ratios.clone()
        };
        let per_gear = 27.0;
        if t >= 5.0 + per_gear * ratios.len() as f64 {
            return None;
        }
        let (gear, mode, rpm, torque) = if t < 5.0 {
            (0u8, 0u8, 1000.0, 0.4)
        } else {
            let k = ((t - 5.0) / per_gear).floor() as usize;
            let g = (k + 1) as u8;
            let tg = t - 5.0 - k as f64 * per_gear;
            if tg < 3.0 {
                (g, 2, 1500.0, engine_torque_nm(1500.0, g))
            } else if tg < 23.0 {
                let rpm = 1500.0 + (tg - 3.0) / 20.0 * 4300.0;
                (g, 1, rpm, engine_torque_nm(rpm, g))
            } else {
                (0, 0, 1000.0, 0.4)
            }
        };
        let torque = torque + self.rng.random_range(-0.08..0.08);
        let ratio = if gear == 0 {
            f64::INFINITY
        } else {
            ratios[(gear - 1) as usize]
        };
        let wheel_rpm = if gear == 0 { 0.0 } else { rpm / ratio };
        let wheel_torque = if gear == 0 {
            0.0
        } else {
            torque * ratio * veh.driveline_efficiency
        };
        Some(DynoSample {
            engine_torque_nm: torque,
            engine_rpm: rpm,
            gear,
            mode,
            roller_rpm: wheel_rpm,
            wheel_torque_nm: wheel_torque,
            roller_power_kw: wheel_torque * wheel_rpm * std::f64::consts::PI / 30.0 / 1000.0,
        })
    }
}

impl Iterator for Scenario {
    type Item = Sample;

    fn next(&mut self) -> Option<Sample> {
        if self.done {
            return None;
        }
        // Phase transitions.
        if self.phase == Phase::Drive && self.t >= self.drive_end_s {
            self.phase = if self.p.coastdown {
                Phase::CoastDown
            } else {
                Phase::Dyno
            };
            if self.p.coastdown {
                self.heading = self.p.coast_heading_deg;
                self.heading_target = self.heading;
                self.coast_origin_m = self.dist;
            }
        }
        if self.phase == Phase::CoastDown && self.coast_run >= self.p.coast_runs {
            self.phase = Phase::Dyno;
        }
        if !self.p.dyno && self.phase == Phase::Dyno {
            self.done = true;
            return None;
        }
        let (v_new, a, grade, brake, dyno) = match self.phase {
            Phase::Drive => {
                let (v, a, g, b) = self.step_drive();
                (v, a, g, b, None)
            }
            Phase::CoastDown => {
                let (v, a, g, b) = self.step_coast();
                (v, a, g, b, None)
            }
            Phase::Dyno => {
                let d = self.dyno_sample();
                if d.is_none() {
                    self.done = true;
                    return None;
                }
                self.dyno_t += DT;
                (0.0, 0.0, 0.0, false, d)
            }
        };
        // Heading follows its target at up to 18°/s while moving.
        let old_heading = self.heading;
        if self.v > 0.5 {
            let diff = self.heading_target - self.heading;
            self.heading += diff.clamp(-18.0 * DT, 18.0 * DT);
        }
        let yaw_rate = (self.heading - old_heading) / DT;
        let v_mean = 0.5 * (self.v + v_new);
        let ds = v_mean * DT;
        let h = self.heading.to_radians();
        self.lat += (ds * h.cos() / EARTH_R).to_degrees();
        self.lon += (ds * h.sin() / (EARTH_R * self.lat.to_radians().cos())).to_degrees();
        self.dist += ds;
        let vz = match self.phase {
            Phase::Drive => {
                let nh = road_height(self.dist);
                let vz = (nh - self.height) / DT;
                self.height = nh;
                vz
            }
            Phase::CoastDown => {
                let vz = v_mean * grade / (1.0 + grade * grade).sqrt();
                self.height += vz * DT;
                vz
            }
            Phase::Dyno => 0.0,
        };
        self.v = v_new;
        self.t += DT;
        self.i += 1;
        if self.i.is_multiple_of(1000) {
            self.sats = self.rng.random_range(9..=13);
        }
        let noise = self.noise.sample(&mut self.rng);
        Some(Sample {
            t_s: self.t,
            phase: self.phase,
            speed_mps: self.v,
            accel_mps2: a,
            heading_deg: self.heading.rem_euclid(360.0),
            lat_deg: self.lat,
            lon_deg: self.lon,
            height_m: self.height,
            vertical_velocity_mps: vz,
            yaw_rate_dps: yaw_rate,
            distance_m: self.dist,
            brake,
            gnss_speed_mps: (self.v + noise).max(0.0),
            satellites: self.sats,
            dyno,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_has_all_phases_and_table_1_distance() {
        let s = Scenario::new(SimParams::new(Vehicle::default()));
        let mut drive_end = None;
        let mut coast_max: f64 = 0.0;
        let mut dyno_peak: f64 = 0.0;
        let mut brake = 0;
        for x in s {
            match x.phase {
                Phase::Drive => drive_end = Some(x.distance_m),
                Phase::CoastDown => {
                    coast_max = coast_max.max(x.speed_mps);
                    brake += x.brake as u32;
                }
                Phase::Dyno => {
                    dyno_peak = dyno_peak.max(x.dyno.unwrap().engine_torque_nm);
                    assert_eq!(x.speed_mps, 0.0);
                }
            }
        }
        let total: f64 = cycle::TABLE_1.iter().map(|m| m.distance_m).sum();
        assert!((drive_end.unwrap() - total).abs() / total < 0.003);
        assert!((coast_max * 3.6 - 55.0).abs() < 0.1);
        assert!(brake > 0);
        assert!((12.0..13.1).contains(&dyno_peak), "{dyno_peak}");
    }

    #[test]
    fn coasting_follows_road_load() {
        let mut p = SimParams::new(Vehicle::default());
        p.drive_cycle = false;
        p.dyno = false;
        p.wind_mps = 0.0;
        let s = Scenario::new(p);
        let veh = Vehicle::default();
        for x in s.filter(|x| x.phase == Phase::CoastDown) {
            if x.accel_mps2 < -0.05 && !x.brake && x.speed_mps > 5.0 {
                let v = x.speed_mps;
                let f = veh.total_mass_kg() * veh.g_mps2 * veh.crr
                    + 0.5 * veh.air_density_kgpm3 * veh.cd * veh.frontal_area_m2 * v * v;
                let expect = -f / veh.effective_mass_kg();
                assert!(
                    (x.accel_mps2 - expect).abs() < 0.01,
                    "{} vs {expect}",
                    x.accel_mps2
                );
            }
        }
    }
}
