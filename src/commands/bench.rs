//! `roadlog bench gnss|can|analyze|live|soak|daemon-cpu`: speed and memory figures, each beside its peer
//! on the same input in the same run (pynmea2, cantools, the `mcap` writer alone, …). Prints
//! figures; asserts nothing (timings are not tests). The workloads are the `bench` room.

use crate::bench::{analyze, can, daemon_cpu, gnss, live, soak};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// What to measure.
    #[arg(value_enum)]
    pub what: BenchWhat,
    /// An NMEA log to decode (default: RMC+GGA sentences generated from the simulator).
    #[arg(long)]
    pub nmea: Option<PathBuf>,
    /// Simulated fixes (gnss) or frames (can) to generate.
    #[arg(long, default_value_t = 200_000)]
    pub fixes: usize,
    /// soak: hours of simulated data.
    #[arg(long, default_value_t = 24.0)]
    pub hours: f64,
    /// soak: hours of data run first as a warm-up, printed but not judged.
    #[arg(long, default_value_t = 2.0)]
    pub warmup_hours: f64,
    /// soak: minutes of data per line of the memory curve.
    #[arg(long, default_value_t = 60.0)]
    pub segment_min: f64,
    /// soak: keep the recording folder under this many GB (the quota deletes the oldest).
    #[arg(long, default_value_t = 2.0)]
    pub max_total_gb: f64,
    /// soak: then run at real time for this many seconds to measure the real-time CPU (0: skip).
    #[arg(long, default_value_t = 60.0)]
    pub realtime_s: f64,
    /// soak: print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// daemon-cpu: CAN frames per second of the simulated bus, one run each.
    #[arg(long, value_delimiter = ',', default_value = "1000,8000")]
    pub can_hz: Vec<u32>,
    /// daemon-cpu: simulated CAN buses (each at --can-hz), one run each.
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub can_buses: Vec<u32>,
    /// daemon-cpu: seconds measured (after a 5 s warm-up).
    #[arg(long, default_value_t = 30.0)]
    pub seconds: f64,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum BenchWhat {
    /// VBOX 3i and NMEA decoding, beside pynmea2.
    Gnss,
    /// candump decode + record to MCAP, beside `cantools decode`.
    Can,
    /// `roadlog analyze` of the whole simulated session, and the live analyses' cost per fix.
    Analyze,
    /// Live-view latency from source read to a WebSocket client, 1 and 10 clients.
    Live,
    /// The whole daemon for --hours of data (100 Hz VBOX + 1 kHz CAN) at full speed: memory
    /// curve, CPU per data hour, nothing lost.
    Soak,
    /// The daemon's own threads at real time (100 Hz VBOX + --can-hz), per thread, the
    /// simulator's thread left out; resident memory.
    DaemonCpu,
}

/// Checks the arguments of the chosen workload and runs it (the `bench` room).
pub fn run(a: BenchArgs) -> anyhow::Result<u8> {
    if let BenchWhat::Live = a.what {
        return live::run();
    }
    if let BenchWhat::Can = a.what {
        return can::run(a.fixes);
    }
    if let BenchWhat::Analyze = a.what {
        return analyze::run();
    }
    if let BenchWhat::DaemonCpu = a.what {
        if !(a.seconds.is_finite() && a.seconds > 0.0)
            || a.can_hz.is_empty()
            || a.can_buses.iter().any(|b| !(1..=4).contains(b))
        {
            anyhow::bail!(
                "bench daemon-cpu: --seconds must be positive, --can-hz name a rate and --can-buses be 1 to 4"
            );
        }
        return daemon_cpu::run(&a.can_hz, &a.can_buses, a.seconds);
    }
    if let BenchWhat::Soak = a.what {
        if !(a.hours > 0.0 && a.segment_min > 0.0 && a.max_total_gb > 0.0 && a.warmup_hours >= 0.0)
        {
            anyhow::bail!(
                "bench soak: --hours, --segment-min and --max-total-gb must be positive, --warmup-hours not negative"
            );
        }
        let r = soak::soak(
            a.hours,
            a.warmup_hours,
            a.segment_min * 60.0,
            a.max_total_gb,
            a.realtime_s.max(0.0),
        )?;
        return soak::print(&r, a.json);
    }
    gnss::run(a.fixes, a.nmea.as_deref())
}
