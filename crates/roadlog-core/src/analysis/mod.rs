//! The study's analyses as one pure stage: envelopes in, analysis outputs out.
//!
//! The daemon feeds every envelope it records (`Analyses::on_envelope`) and publishes what
//! comes out on `/analysis/*` channels; `roadlog analyze` feeds the envelopes of recorded
//! files to the same code. No I/O, clock or thread here: time is the fix's GNSS time
//! (`utc_ns`, else the envelope's log time) and, for CAN signals, the envelope's log time.
//!
//! Stages: [`smooth`] (1 s local fit of speed) → [`power`] (forces, torque, power, RMS),
//! [`coastdown`] (detector, Levenberg–Marquardt fit, pairs), [`cycle`] (micro-trips);
//! CAN signals → [`dyno`] curves and the coast-down's torque gate; at the end [`motor`].

pub mod battery;
pub mod coastdown;
pub mod cycle;
pub mod cycle_build;
pub mod cycle_schedule;
pub mod dyno;
pub mod fit;
pub mod mapped;
pub mod motor;
pub mod power;
pub mod sensitivity;
pub mod setup;
pub mod smooth;

pub use crate::results::{CoastState, CoastdownReport, DriveCycleReport, Output, Report, TOPICS};
pub use setup::{AnalysisSetup, CoastdownConfig, SignalMap, Vehicle};

use crate::event::{CanSignals, Envelope, GnssFix, Payload};
use serde::Deserialize;

/// All analyses, fed in stream order.
#[derive(Debug, Clone)]
pub struct Analyses {
    setup: AnalysisSetup,
    /// The mapped signals as (message, signal), split once: speed, gear, roller speed, torque,
    /// air speed.
    mapped: [Option<mapped::MappedSignal>; 5],
    smoother: smooth::Smoother,
    power: power::PowerEstimator,
    /// The micro-trip in progress, and the drive cycle's closed trips (coast-downs left out).
    trip_power: power::PowerEstimator,
    cycle_power: power::PowerEstimator,
    /// The same two with Crr, Cd, mass and wind each ±10 %.
    trip_variants: sensitivity::Variants,
    cycle_variants: sensitivity::Variants,
    coast: coastdown::CoastDown,
    cycle: cycle::DriveCycle,
    dyno: dyno::DynoCurves,
    kin: Vec<smooth::Kin>,
    last_stats_s: Option<f64>,
    last_dyno_s: Option<f64>,
    dyno_dirty: bool,
    speed: Option<f64>,
    gear: Option<f64>,
    roller: Option<f64>,
}

fn signal(s: &CanSignals, q: &mut Option<mapped::MappedSignal>) -> Option<f64> {
    q.as_mut()?.value(s)
}

/// The fields of a JSON `/gnss/fields` record (files from before the protobuf channel) the
/// analyses read, decoded without building the rest (skipping JSON values is much cheaper
/// than parsing them). The analyses give the same results on this as on the full fix.
pub fn decode_fix_for_analysis(data: &[u8]) -> Option<GnssFix> {
    #[derive(Deserialize)]
    struct Light {
        #[serde(default)]
        utc_ns: Option<u64>,
        #[serde(default)]
        speed_mps: Option<f64>,
        #[serde(default)]
        heading_deg: Option<f64>,
        #[serde(default)]
        brake_trigger: Option<bool>,
        #[serde(default)]
        fix_valid: Option<bool>,
        #[serde(default)]
        grade: Option<f64>,
    }
    let l: Light = serde_json::from_slice(data).ok()?;
    Some(GnssFix {
        utc_ns: l.utc_ns,
        speed_mps: l.speed_mps,
        heading_deg: l.heading_deg,
        brake_trigger: l.brake_trigger,
        fix_valid: l.fix_valid,
        grade: l.grade,
        ..Default::default()
    })
}

/// A power estimator that also takes each sample to the battery (`[battery]`).
fn estimator(setup: &AnalysisSetup) -> power::PowerEstimator {
    estimator_for(setup, setup.vehicle.clone())
}

fn estimator_for(setup: &AnalysisSetup, v: Vehicle) -> power::PowerEstimator {
    let drivetrain = battery::Drivetrain {
        driveline_efficiency: v.driveline_efficiency,
        wheel_radius_m: v.wheel_radius_m,
        battery: setup.battery.clone(),
    };
    power::PowerEstimator::new(v).with_drivetrain(drivetrain)
}

fn variants(setup: &AnalysisSetup) -> sensitivity::Variants {
    sensitivity::Variants::new(&setup.vehicle, |v| estimator_for(setup, v))
}

/// A heading accuracy (UBX `headAcc`) beyond this, degrees, makes the heading unusable (a
/// u-blox moving at coast-down speeds reports 0.3–2°; at a standstill tens of degrees).
pub const MAX_HEADING_ACC_DEG: f64 = 15.0;

/// The time of a fix, seconds: GNSS UTC when known, else the envelope's log time.
pub fn fix_time_s(env: &Envelope, f: &GnssFix) -> f64 {
    f.utc_ns.unwrap_or(env.log_time_ns) as f64 / 1e9
}

impl Analyses {
    pub fn new(setup: AnalysisSetup) -> Self {
        let m = &setup.signals;
        Self {
            mapped: [&m.speed, &m.gear, &m.roller_speed, &m.torque, &m.air_speed]
                .map(mapped::MappedSignal::parse),
            smoother: smooth::Smoother::default(),
            power: estimator(&setup),
            trip_power: estimator(&setup),
            cycle_power: estimator(&setup),
            trip_variants: variants(&setup),
            cycle_variants: variants(&setup),
            coast: coastdown::CoastDown::new(setup.vehicle.clone(), setup.coastdown.clone()),
            cycle: cycle::DriveCycle::default(),
            dyno: dyno::DynoCurves::default(),
            kin: vec![],
            last_stats_s: None,
            last_dyno_s: None,
            dyno_dirty: false,
            speed: None,
            gear: None,
            roller: None,
            setup,
        }
    }

    /// For a long-running daemon: do not keep the 1 Hz speed trace (offline `analyze` and
    /// `export` use it; nothing live does). Every published result is unchanged.
    pub fn without_trace(mut self) -> Self {
        self.cycle.drop_trace = true;
        self
    }

    /// For the offline report: keep each coast-down run's samples ([`Self::coast_traces`]).
    /// Every result is unchanged.
    pub fn with_traces(mut self) -> Self {
        self.coast.keep_traces = true;
        self
    }

    /// The samples of each reported coast-down run (empty unless [`Self::with_traces`]).
    pub fn coast_traces(&self) -> &[coastdown::RunTrace] {
        self.coast.traces()
    }

    /// The time of the first fix the analyses used (seconds, GNSS UTC when known): every
    /// `*_s` time in the results counts from it.
    pub fn origin_s(&self) -> Option<f64> {
        self.cycle.origin()
    }

    pub fn setup(&self) -> &AnalysisSetup {
        &self.setup
    }

    /// Feed one envelope; results are appended to `out`.
    ///
    /// A fix's own accuracies are used as the receiver states them: `sAcc` weighs its speed
    /// in the smoothing and the coast-down fit, a heading less sure than
    /// [`MAX_HEADING_ACC_DEG`] is not used; a large `hAcc` (a standalone receiver's metres)
    /// costs nothing (the analyses use speed, not position).
    pub fn on_envelope(&mut self, env: &Envelope, out: &mut Vec<Output>) {
        match &env.payload {
            Payload::Gnss(f) => {
                let Some(v) = f.speed_mps else { return };
                if !f.has_solution() {
                    return;
                }
                let raw = smooth::Raw {
                    t_s: fix_time_s(env, f),
                    v_mps: v.max(0.0),
                    grade: f.grade.unwrap_or(0.0),
                    // A heading the receiver itself doubts (UBX headAcc) is no heading: the
                    // coast-down's turning check would end runs on its noise.
                    heading_deg: f.heading_deg.filter(|_| {
                        f.heading_accuracy_deg
                            .is_none_or(|a| a <= MAX_HEADING_ACC_DEG)
                    }),
                    brake: f.brake_trigger,
                    speed_acc_mps: f.speed_accuracy_mps,
                };
                self.smoother.push(raw, &mut self.kin);
                self.drain(out, false);
            }
            Payload::CanSignals(s) => self.on_signals(env.log_time_ns as f64 / 1e9, s, out),
            _ => {}
        }
    }

    fn on_signals(&mut self, t_s: f64, s: &CanSignals, out: &mut Vec<Output>) {
        let [speed, gear, roller, torque, air] = &mut self.mapped;
        if let Some(x) = signal(s, air) {
            self.coast.on_air_speed(t_s, x);
        }
        if let Some(x) = signal(s, speed) {
            self.speed = Some(x);
        }
        if let Some(x) = signal(s, gear) {
            self.gear = Some(x);
        }
        if let Some(x) = signal(s, roller) {
            self.roller = Some(x);
        }
        if let Some(q) = signal(s, torque) {
            self.coast.on_torque(t_s, q);
            if let Some(rpm) = self.speed {
                self.dyno.push(q, rpm, self.gear, self.roller);
                self.dyno_dirty = true;
            }
        }
        if self.dyno_dirty && self.last_dyno_s.is_none_or(|l| t_s - l >= 1.0) {
            self.last_dyno_s = Some(t_s);
            self.dyno_dirty = false;
            out.extend(self.dyno.summary().map(|d| Output::Dyno(Box::new(d))));
        }
    }

    fn drain(&mut self, out: &mut Vec<Output>, end: bool) {
        let ks = std::mem::take(&mut self.kin);
        for k in &ks {
            out.push(Output::Power(self.power.push(k).rounded()));
            let was = self.coast.in_run().is_some();
            let finished = self.coast.push(k);
            let now = self.coast.in_run();
            if was != now.is_some() {
                out.push(Output::CoastState(CoastState {
                    state: if now.is_some() { "in run" } else { "idle" }.into(),
                    since_s: now.map(|n| n.0),
                    v_start_kmh: now.map(|n| n.1),
                }));
            }
            if let Some(run) = finished {
                if run.valid {
                    self.cycle.mark_coastdown();
                }
                out.push(Output::CoastRun(Box::new(run)));
                out.push(Output::CoastSet(Box::new(self.coast.set())));
            }
            if let Some(m) = self.cycle.push(k) {
                self.close_trip_power(&m);
                out.push(Output::MicroTrip(Box::new(m)));
            }
            self.trip_power.push(k);
            self.trip_variants.push(k);
            if self.last_stats_s.is_none_or(|l| k.raw.t_s - l >= 1.0) {
                self.last_stats_s = Some(k.raw.t_s);
                out.push(Output::PowerStats(Box::new(self.power.stats())));
            }
        }
        if end {
            if let Some(run) = self.coast.finish() {
                if run.valid {
                    self.cycle.mark_coastdown();
                }
                out.push(Output::CoastRun(Box::new(run)));
                out.push(Output::CoastSet(Box::new(self.coast.set())));
            }
            if let Some(m) = self.cycle.finish() {
                self.close_trip_power(&m);
                out.push(Output::MicroTrip(Box::new(m)));
            }
        }
    }

    fn close_trip_power(&mut self, m: &cycle::MicroTrip) {
        let fresh = estimator(&self.setup);
        let trip = std::mem::replace(&mut self.trip_power, fresh);
        let trip_variants = std::mem::replace(&mut self.trip_variants, variants(&self.setup));
        if !m.coastdown {
            self.cycle_power.merge(&trip);
            self.cycle_variants.merge(&trip_variants);
        }
    }

    /// End of stream: release held samples, close runs and trips, publish the report.
    pub fn finish(&mut self, out: &mut Vec<Output>) {
        self.smoother.flush(&mut self.kin);
        self.drain(out, true);
        out.push(Output::PowerStats(Box::new(self.power.stats())));
        out.extend(self.dyno.summary().map(|d| Output::Dyno(Box::new(d))));
        out.push(Output::Report(Box::new(self.report())));
    }

    /// End of one recording's stream when another recording follows: what is open closes
    /// (the coast-down run, the micro-trip), the stream's continuity is forgotten (the
    /// smoother's window, the last second, the CAN signals' last values) and every result so
    /// far is kept. So each recording is analysed as a stream of its own, however the
    /// recordings lie in time, and the results combine: micro-trips and coast-down runs are
    /// listed together, the power statistics and dyno curves add up, the coast-down set is
    /// fitted on the runs of all of them. Times keep counting from the first recording's
    /// first fix.
    pub fn end_recording(&mut self, out: &mut Vec<Output>) {
        self.smoother.flush(&mut self.kin);
        self.drain(out, true);
        self.smoother = smooth::Smoother::default();
        self.cycle.forget_stream();
        self.coast.forget_stream();
        self.last_stats_s = None;
        self.last_dyno_s = None;
        self.dyno_dirty = false;
        self.speed = None;
        self.gear = None;
        self.roller = None;
    }

    /// How many micro-trips have closed (coast-downs included): the next one's index.
    pub fn microtrips_closed(&self) -> usize {
        self.cycle.trips().len()
    }

    /// The 1 Hz smoothed speed trace (seconds since the first fix, m/s).
    pub fn trace_1hz(&self) -> &[(i64, f64)] {
        &self.cycle.trace_1hz
    }

    pub fn report(&self) -> Report {
        // The motor is sized on the drive cycle; without closed micro-trips, on everything.
        let (stats, scope) = if self.cycle.summary().is_some() {
            (
                self.cycle_power.stats(),
                "drive-cycle micro-trips (coast-downs, trailing idle and dyno time left out)",
            )
        } else {
            (self.power.stats(), "all samples")
        };
        let cycle = self.cycle.summary().map(|s| DriveCycleReport {
            duration_s: s.duration_s,
            distance_km: s.distance_km,
            max_speed_kmh: s.max_speed_kmh,
            mean_speed_kmh: s.mean_speed_kmh,
            trailing_idle_s: s.trailing_idle_s,
            excluded_coastdown_microtrips: s.excluded_coastdown_microtrips,
            microtrips: self.cycle.trips().to_vec(),
        });
        let dyno = self.dyno.summary();
        let power = (stats.samples > 0).then_some(stats);
        // Only a drive cycle sizes the motor: coast-down and dyno runs are test manoeuvres,
        // so without one there is no power requirement (the power table still shows them).
        let cycle_rms = cycle.as_ref().and(power.as_ref()).and_then(|p| p.rms_kw);
        let motor = motor::check(
            &self.setup.motor,
            cycle_rms,
            dyno.as_ref().map(|d| d.peak_torque_nm),
            self.setup.vehicle.driveline_efficiency,
        );
        let battery = cycle
            .as_ref()
            .and(power.as_ref())
            .and_then(|p| battery::size(&self.setup.battery, p, self.setup.motor.voltage_v));
        let sensitivity = match (&cycle, &power) {
            (Some(_), Some(p)) => self.cycle_variants.rows(p),
            _ => vec![],
        };
        Report {
            drive_cycle: cycle,
            power_scope: scope.into(),
            power,
            coastdown: CoastdownReport {
                runs: self.coast.runs().to_vec(),
                set: self.coast.set(),
            },
            dyno,
            motor,
            battery,
            sensitivity,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_output_round_trips_through_json() {
        let a = Analyses::new(AnalysisSetup::default());
        let r = Output::Report(Box::new(a.report()));
        let j = serde_json::to_vec(&r).unwrap();
        let back: Result<Output, _> = serde_json::from_slice(&j);
        assert_eq!(back.map_err(|e| e.to_string()), Ok(r));
    }

    /// Drives of 20 s at 10 m/s between stops, at 10 Hz, from `t0` (s) for `secs` seconds.
    fn drive(a: &mut Analyses, t0: f64, secs: usize, out: &mut Vec<Output>) {
        for i in 0..secs * 10 {
            let t = t0 + i as f64 / 10.0;
            let phase = (i / 10) % 30;
            let v = if phase < 20 { 10.0 } else { 0.0 };
            let fix = GnssFix {
                speed_mps: Some(v),
                utc_ns: Some((t * 1e9) as u64),
                ..Default::default()
            };
            a.on_envelope(
                &Envelope::at((t * 1e9) as u64, Payload::Gnss(Box::new(fix))),
                out,
            );
        }
    }

    fn trips(a: &Analyses) -> Vec<(f64, f64)> {
        a.cycle
            .trips()
            .iter()
            .map(|m| (m.duration_s, m.distance_m))
            .collect()
    }

    #[test]
    fn recordings_that_overlap_in_time_are_each_their_own_stream() {
        let mut out = vec![];
        let (mut one, mut two) = (
            Analyses::new(AnalysisSetup::default()),
            Analyses::new(AnalysisSetup::default()),
        );
        drive(&mut one, 1000.0, 120, &mut out);
        one.finish(&mut out);
        drive(&mut two, 1050.0, 90, &mut out);
        two.finish(&mut out);
        // The second recording starts before the first one ends.
        let mut both = Analyses::new(AnalysisSetup::default());
        drive(&mut both, 1000.0, 120, &mut out);
        both.end_recording(&mut out);
        drive(&mut both, 1050.0, 90, &mut out);
        both.finish(&mut out);
        let mut want = trips(&one);
        want.extend(trips(&two));
        assert!(want.len() >= 6, "{want:?}");
        assert_eq!(trips(&both), want);
        let d = |a: &Analyses| a.power.stats().distance_km.unwrap_or(0.0);
        assert!((d(&both) - d(&one) - d(&two)).abs() < 1e-9);
    }
}
