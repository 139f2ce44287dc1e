//! The simulated vehicle (`roadlog demo`): raw `$VBOX3i` serial frames and dyno CAN frames
//! (encoded by `config/dyno.dbc`), fed through the same decoders as hardware.
//!
//! Time is virtual: sample `k` is received at `start.mono + k·10 ms + 20 ms` (a nominal
//! receiver latency), its GNSS time is `start.wall + k·10 ms`, and a clock sample is sent every
//! virtual second. `speedup` paces virtual time against the real clock (`None` = as fast as
//! the pipeline takes it); 1.0 is real time.
//!
//! For the soak benchmark the session can `repeat` (a new seed each lap, time running on) and
//! the dyno CAN can be sent at `can_hz` throughout (the two dyno messages alternating, 1 ms
//! apart within each 10 ms sample; zeros outside the dyno part).

pub mod cycle;
pub mod scenario;

use crate::core::decode::dbc::{DbcDecoder, MessageDef, encode};
use crate::core::decode::vbox3i::{bit, encode_frame};
use crate::core::event::{CanFrame, GnssFix};
use crate::core::stream::Input;
use crate::core::time::ClockSample;
use crate::os::clock;
use crossbeam_channel::Sender;
use scenario::{Sample, Scenario, SimParams, SimReceiver};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The channel mask the simulated VBOX sends.
pub const SIM_MASK: u32 = bit::SATS
    | bit::TIME
    | bit::LAT
    | bit::LON
    | bit::VELOCITY
    | bit::HEADING
    | bit::HEIGHT
    | bit::VERT_VEL
    | bit::ACCEL_A
    | bit::ACCEL_B
    | bit::DISTANCE;
const LATENCY_NS: u64 = 20_000_000;
const NS_PER_S: f64 = 1e9;

pub struct SimSource {
    pub params: SimParams,
    pub start: ClockSample,
    pub speedup: Option<f64>,
    pub duration_s: Option<f64>,
    pub dbc: DbcDecoder,
    /// Start the session again (next seed) when it ends, until `duration_s`.
    pub repeat: bool,
    /// Dyno CAN frames per second throughout (a multiple of 100); `None`: the session's own.
    pub can_hz: Option<u32>,
    /// The `can_hz` frames go out on this many buses each (`sim0`, `sim1`, …).
    pub can_buses: u32,
    /// Print `sim progress t_s=…` on stderr every this many simulated seconds.
    pub progress_every_s: Option<f64>,
    /// Whether the live view has a client: the simulated CAN readers hand over as often as
    /// `sources::can` does then (see [`crate::sources::Watched`]).
    pub watched: Option<crate::sources::Watched>,
}

/// What the simulator sent.
#[derive(Debug, Default, Clone)]
pub struct SimTotals {
    pub samples: u64,
    pub vbox_frames: u64,
    pub can_frames: u64,
    pub simulated_s: f64,
}

/// What the simulated VBOX reports for a sample, its UTC `start_wall_ns + t`.
pub fn fix_of(s: &Sample, g: f64, start_wall_ns: u64) -> GnssFix {
    let utc_ns = start_wall_ns + (s.t_s * NS_PER_S).round() as u64;
    let tod = (utc_ns % 86_400_000_000_000) as f64 / NS_PER_S;
    GnssFix {
        protocol: "vbox3i".into(),
        time_of_day_s: Some(tod),
        satellites: Some(s.satellites as u32),
        brake_trigger: Some(s.brake),
        dgps: Some(false),
        dual_antenna: Some(false),
        latitude_deg: Some(s.lat_deg),
        longitude_deg: Some(s.lon_deg),
        height_m: Some(s.height_m),
        speed_mps: Some(s.gnss_speed_mps),
        heading_deg: Some(s.heading_deg),
        vertical_velocity_mps: Some(s.vertical_velocity_mps),
        longitudinal_accel_g: Some(s.accel_mps2 / g),
        lateral_accel_g: Some(s.speed_mps * s.yaw_rate_dps.to_radians() / g),
        distance_m: Some(s.distance_m),
        ..Default::default()
    }
}

/// GPS time of week, ms, of a UTC time (18 leap seconds, as since 2017).
fn gps_time_of_week_ms(utc_ns: u64) -> u32 {
    const GPS_EPOCH_UNIX_MS: u64 = 315_964_800_000;
    let gps_ms = (utc_ns / 1_000_000 + 18_000).saturating_sub(GPS_EPOCH_UNIX_MS);
    (gps_ms % 604_800_000) as u32
}

/// A u-blox's NAV-PVT frame for a fix: UTC with date, the speed accuracy it reports being the
/// noise the simulator added (at least 0.02 m/s, as receivers never report less).
fn ublox_frame(mut fix: GnssFix, s: &Sample, start_wall_ns: u64, speed_noise_mps: f64) -> Vec<u8> {
    let utc_ns = start_wall_ns + (s.t_s * NS_PER_S).round() as u64;
    fix.utc_ns = Some(utc_ns);
    fix.speed_accuracy_mps = Some(speed_noise_mps.max(0.02));
    let itow = gps_time_of_week_ms(utc_ns);
    crate::core::decode::ubx_messages::NavPvt::from_fix(&fix, itow).frame()
}

/// The simulated dyno's signals (the built-in dyno DBC) as the analyses read them.
pub fn demo_signal_map() -> crate::core::analysis::setup::SignalMap {
    crate::core::analysis::setup::SignalMap {
        torque: Some("DynoTorque.EngineTorque".into()),
        speed: Some("DynoTorque.EngineSpeed".into()),
        gear: Some("DynoTorque.Gear".into()),
        roller_speed: Some("DynoRoller.RollerSpeed".into()),
        air_speed: None,
    }
}

impl SimSource {
    /// Run the simulation, sending inputs until done or the receiver hangs up.
    pub fn run(self, tx: Sender<Input>) -> SimTotals {
        let torque_msg = self.dbc.message(0x120, false).cloned();
        let roller_msg = self.dbc.message(0x121, false).cloned();
        let real_start = clock::mono_ns();
        let mut totals = SimTotals::default();
        let mut next_clock_s = 1.0;
        let mut next_progress_s = self.progress_every_s.unwrap_or(f64::INFINITY);
        let mut lap = 0u64;
        let mut offset_s = 0.0;
        let mut lap_starts_at: Option<f64> = None;
        let mut scenario = Scenario::new(self.params.clone());
        loop {
            let Some(mut s) = scenario.next() else {
                if !self.repeat {
                    break;
                }
                lap += 1;
                lap_starts_at = Some(totals.simulated_s + 0.01);
                let mut p = self.params.clone();
                p.seed = p.seed.wrapping_add(lap);
                scenario = Scenario::new(p);
                continue;
            };
            // A new lap's first sample comes 10 ms after the last one: no gap, no overlap.
            if let Some(t) = lap_starts_at.take() {
                offset_s = t - s.t_s;
            }
            s.t_s += offset_s;
            if self.duration_s.is_some_and(|d| s.t_s > d + 1e-6) {
                break;
            }
            if s.t_s >= next_progress_s {
                next_progress_s += self.progress_every_s.unwrap_or(f64::INFINITY);
                eprintln!(
                    "sim progress t_s={:.0} vbox_frames={} can_frames={}",
                    s.t_s, totals.vbox_frames, totals.can_frames
                );
            }
            let t_ns = (s.t_s * NS_PER_S).round() as u64;
            if let Some(speedup) = self.speedup {
                let due = real_start + (t_ns as f64 / speedup) as u64;
                let now = clock::mono_ns();
                if due > now + 2_000_000 {
                    clock::sleep_ns(due - now);
                }
            }
            let mono = self.start.mono_ns + t_ns;
            if s.t_s >= next_clock_s {
                next_clock_s += 1.0;
                let c = ClockSample {
                    mono_ns: mono,
                    wall_ns: self.start.wall_ns + t_ns,
                };
                if tx.send(Input::Clock(c)).is_err() {
                    break;
                }
            }
            match self.send_fix(&tx, &s, totals.samples, mono) {
                Err(()) => break,
                Ok(sent) => totals.vbox_frames += u64::from(sent),
            }
            let dyno = match (s.dyno, self.can_hz) {
                (Some(d), _) => Some(d),
                (None, Some(_)) => Some(scenario::DynoSample::default()),
                (None, None) => None,
            };
            if let (Some(d), Some(tm), Some(rm)) = (dyno, &torque_msg, &roller_msg) {
                let inputs = self.dyno_inputs(&d, [tm, rm], mono, t_ns);
                let n = inputs.len() as u64;
                for (due_ns, batch) in self.hand_overs(inputs, mono) {
                    if let Some(speedup) = self.speedup {
                        // Each hand-over when it is due, as a CAN source that reads its
                        // socket every linger hands its frames over.
                        let due = real_start + ((t_ns + due_ns) as f64 / speedup) as u64;
                        let now = clock::mono_ns();
                        if due > now + 200_000 {
                            clock::sleep_ns(due - now);
                        }
                    }
                    if tx.send(Input::Batch(batch)).is_err() {
                        return totals;
                    }
                }
                totals.can_frames += n;
            }
            totals.samples += 1;
            totals.simulated_s = s.t_s;
        }
        totals
    }

    /// The VBOX frame of sample number `k` when the receiver's rate sends one (every
    /// `100 / gnss_hz` samples): whether one went out; `Err` when the receiver hung up.
    fn send_fix(&self, tx: &Sender<Input>, s: &Sample, k: u64, mono: u64) -> Result<bool, ()> {
        let every = u64::from(100 / self.params.gnss_hz.clamp(1, 100));
        if !k.is_multiple_of(every) {
            return Ok(false);
        }
        let g = self.params.vehicle.g_mps2;
        let fix = fix_of(s, g, self.start.wall_ns);
        let frame = match self.params.receiver {
            SimReceiver::Vbox3i => encode_frame(SIM_MASK, &fix),
            SimReceiver::Ublox => {
                ublox_frame(fix, s, self.start.wall_ns, self.params.speed_noise_mps)
            }
        };
        let input = Input::Bytes {
            source: 0,
            t_mono_ns: mono + LATENCY_NS,
            data: frame,
        };
        tx.send(input).map(|_| true).map_err(|_| ())
    }

    /// One sample's CAN inputs as the buses' readers hand them over (see [`batches_per_ms`]).
    fn hand_overs(&self, inputs: Vec<Input>, mono: u64) -> Vec<(u64, Vec<Input>)> {
        let period = hand_over_period_ns(self.watched.as_ref());
        batches_per_ms(inputs, mono, self.can_buses.max(1) as u64, period)
    }

    /// The dyno's CAN frames for one 10 ms sample: 2 frames (1 ms apart after the VBOX
    /// frame), or `can_hz / 100` spread over the sample at a set rate.
    fn dyno_inputs(
        &self,
        d: &scenario::DynoSample,
        [tm, rm]: [&MessageDef; 2],
        mono: u64,
        t_ns: u64,
    ) -> Vec<Input> {
        let a: BTreeMap<&str, f64> = [
            ("EngineTorque", d.engine_torque_nm),
            ("EngineSpeed", d.engine_rpm),
            ("Gear", d.gear as f64),
            ("Mode", d.mode as f64),
        ]
        .into();
        let b: BTreeMap<&str, f64> = [
            ("RollerSpeed", d.roller_rpm),
            ("WheelTorque", d.wheel_torque_nm),
            ("RollerPower", d.roller_power_kw),
        ]
        .into();
        let frames = [(tm, encode(tm, &a)), (rm, encode(rm, &b))];
        let per_sample = self.can_hz.map_or(2, |hz| (hz / 100).max(1)) as u64;
        let buses = self.can_buses.max(1) as u64;
        let names: Vec<Arc<str>> = (0..buses).map(|b| format!("sim{b}").into()).collect();
        // The buses' frames interleaved in time order (bus b's k-th frame at the same instant
        // as the others': a kernel would stamp them a few µs apart).
        (0..per_sample * buses)
            .map(|j| {
                let (k, bus) = (j / buses, (j % buses) as usize);
                let (m, data) = &frames[(k % 2) as usize];
                let dt = match self.can_hz {
                    Some(_) => 10_000_000 * (k + 1) / (per_sample + 1),
                    None => 1_000_000 * (k + 1),
                };
                let t = mono + dt;
                Input::Can {
                    t_mono_ns: t,
                    kernel_ns: Some(self.start.wall_ns + t_ns + dt),
                    frame: CanFrame::on(names[bus].clone(), m.id, m.extended, data),
                }
            })
            .collect()
    }
}

/// CAN inputs of one sample grouped as each bus's reader hands them over: per bus and per
/// `period` ns (after the sample's monotonic time `mono`), each group with the end
/// of its period (ns after `mono`), in time order. The buses' readers are not in step: bus
/// `b` of `buses` hands over `b / buses` of a period later than bus 0, so the pipeline is
/// woken by each (a bus's last group of a sample ends with the sample).
fn batches_per_ms(
    inputs: Vec<Input>,
    mono: u64,
    buses: u64,
    period: u64,
) -> Vec<(u64, Vec<Input>)> {
    let mut groups: BTreeMap<(u64, Arc<str>), Vec<Input>> = BTreeMap::new();
    for i in inputs {
        let (t, bus) = match &i {
            Input::Can {
                t_mono_ns, frame, ..
            } => (t_mono_ns.saturating_sub(mono), frame.interface.clone()),
            _ => (0, Arc::from("")),
        };
        let b: u64 = bus.trim_start_matches("sim").parse().unwrap_or(0);
        let phase = period * b / buses.max(1);
        let end = ((t + phase) / period + 1) * period - phase;
        groups.entry((end.min(SAMPLE_NS), bus)).or_default().push(i);
    }
    groups.into_iter().map(|((end, _), b)| (end, b)).collect()
}

/// The simulator's sample period (100 Hz).
const SAMPLE_NS: u64 = 10_000_000;

/// How often the simulated CAN source hands its frames over: as `sources::can` does when busy
/// (its [`linger`](crate::sources::can::linger) plus the read): a third of the 10 ms sample
/// while the live view has a client (3 ms), the whole sample otherwise (10 ms), so that the
/// batches do not straddle two samples.
fn hand_over_period_ns(watched: Option<&crate::sources::Watched>) -> u64 {
    let ms = crate::sources::can::linger(watched).as_millis() as u64;
    if ms >= 10 { SAMPLE_NS } else { SAMPLE_NS / 3 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::analysis::setup::Vehicle;

    /// CAN hand-overs per simulated second at 8 000 frames/s on `buses` buses.
    fn hand_overs_per_s(watched: Option<crate::sources::Watched>, buses: u32) -> f64 {
        let mut params = SimParams::new(Vehicle::default());
        params.drive_cycle = false;
        let (tx, rx) = crossbeam_channel::unbounded();
        let sim = SimSource {
            params,
            start: ClockSample {
                mono_ns: 1_000_000_000,
                wall_ns: 1_700_000_000_000_000_000,
            },
            speedup: None,
            duration_s: Some(4.0),
            dbc: DbcDecoder::from_text(crate::config::BUILTIN_DYNO_DBC).unwrap(),
            repeat: true,
            can_hz: Some(8000),
            can_buses: buses,
            progress_every_s: None,
            watched,
        };
        let totals = sim.run(tx);
        let batches = rx
            .try_iter()
            .filter(|i| matches!(i, Input::Batch(_)))
            .count();
        batches as f64 / totals.simulated_s
    }

    #[test]
    fn the_simulated_can_readers_hand_over_every_3_ms_watched_and_every_10_ms_otherwise() {
        let unwatched = hand_overs_per_s(None, 1);
        assert!((95.0..=105.0).contains(&unwatched), "{unwatched}");
        let w: crate::sources::Watched = std::sync::Arc::new(|| true);
        let watched = hand_overs_per_s(Some(w), 1);
        assert!((285.0..=315.0).contains(&watched), "{watched}");
        // Four readers out of step: each at least once a sample (the three whose period
        // straddles the sample's end hand over twice, a harsher load than real readers).
        let four = hand_overs_per_s(None, 4);
        assert!((680.0..=720.0).contains(&four), "{four}");
    }
}
