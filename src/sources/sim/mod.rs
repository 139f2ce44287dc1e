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
use scenario::{Sample, Scenario, SimParams};
use std::collections::BTreeMap;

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

/// The simulated dyno's signals (the built-in dyno DBC) as the analyses read them.
pub fn demo_signal_map() -> crate::core::analysis::setup::SignalMap {
    crate::core::analysis::setup::SignalMap {
        torque: Some("DynoTorque.EngineTorque".into()),
        speed: Some("DynoTorque.EngineSpeed".into()),
        gear: Some("DynoTorque.Gear".into()),
        roller_speed: Some("DynoRoller.RollerSpeed".into()),
    }
}

impl SimSource {
    /// Run the simulation, sending inputs until done or the receiver hangs up.
    pub fn run(self, tx: Sender<Input>) -> SimTotals {
        let g = self.params.vehicle.g_mps2;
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
            let frame = encode_frame(SIM_MASK, &fix_of(&s, g, self.start.wall_ns));
            if tx
                .send(Input::Bytes {
                    source: 0,
                    t_mono_ns: mono + LATENCY_NS,
                    data: frame,
                })
                .is_err()
            {
                break;
            }
            totals.vbox_frames += 1;
            let dyno = match (s.dyno, self.can_hz) {
                (Some(d), _) => Some(d),
                (None, Some(_)) => Some(scenario::DynoSample::default()),
                (None, None) => None,
            };
            if let (Some(d), Some(tm), Some(rm)) = (dyno, &torque_msg, &roller_msg) {
                let inputs = self.dyno_inputs(&d, [tm, rm], mono, t_ns);
                let n = inputs.len() as u64;
                for (due_ns, batch) in batches_per_ms(inputs, mono, self.can_buses.max(1) as u64) {
                    if let Some(speedup) = self.speedup {
                        // Each millisecond's frames when they are due, as a CAN source that
                        // reads its socket once a millisecond hands them over.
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
        let names: Vec<String> = (0..buses).map(|b| format!("sim{b}")).collect();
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
                    frame: CanFrame::new(&names[bus], m.id, m.extended, data),
                }
            })
            .collect()
    }
}

/// CAN inputs of one sample grouped as each bus's reader hands them over: per bus and per
/// [`SIM_CAN_BATCH_NS`] (after the sample's monotonic time `mono`), each group with the end
/// of its period (ns after `mono`), in time order. The buses' readers are not in step: bus
/// `b` of `buses` hands over `b / buses` of a period later than bus 0, so the pipeline is
/// woken by each (a bus's last group of a sample ends with the sample).
fn batches_per_ms(inputs: Vec<Input>, mono: u64, buses: u64) -> Vec<(u64, Vec<Input>)> {
    let mut groups: BTreeMap<(u64, String), Vec<Input>> = BTreeMap::new();
    for i in inputs {
        let (t, bus) = match &i {
            Input::Can {
                t_mono_ns, frame, ..
            } => (t_mono_ns.saturating_sub(mono), frame.interface.clone()),
            _ => (0, String::new()),
        };
        let b: u64 = bus.trim_start_matches("sim").parse().unwrap_or(0);
        let phase = SIM_CAN_BATCH_NS * b / buses.max(1);
        let end = ((t + phase) / SIM_CAN_BATCH_NS + 1) * SIM_CAN_BATCH_NS - phase;
        groups.entry((end.min(SAMPLE_NS), bus)).or_default().push(i);
    }
    groups.into_iter().map(|((end, _), b)| (end, b)).collect()
}

/// The simulator's sample period (100 Hz).
const SAMPLE_NS: u64 = 10_000_000;

/// How often the simulated CAN source hands its frames over: as `sources::can` does when busy
/// (its [`LINGER`](crate::sources::can::LINGER) of 3 ms plus the read), rounded to a third of
/// the 10 ms sample so that the batches do not straddle two samples.
const SIM_CAN_BATCH_NS: u64 = 10_000_000 / 3;
