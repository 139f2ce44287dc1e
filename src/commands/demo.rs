//! `roadlog demo`: the built-in simulated auto rickshaw through the whole pipeline (the
//! runner is `runtime::demo`; this parses the arguments and prints the outcome).

use crate::config::load_vehicle;
use crate::core::analysis::setup::Vehicle;
use crate::runtime::demo::{self, DemoSession};
use crate::sources::sim::scenario::SimReceiver;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct DemoArgs {
    /// Folder for the recording.
    #[arg(long, default_value = "roadlog-demo")]
    pub out: PathBuf,
    /// Stop after this much simulated time (e.g. 90s, 10m, 1.5h). Default: the whole session.
    #[arg(long, value_parser = super::parse_duration_s)]
    pub duration: Option<f64>,
    /// Simulated seconds per real second, or `max` (as fast as it goes).
    #[arg(long, default_value = "100")]
    pub speedup: String,
    /// Real time (same as --speedup 1).
    #[arg(long)]
    pub realtime: bool,
    /// Vehicle parameters file (a `[vehicle]` table). Default: the built-in Table 2.
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// Random seed of the simulated session.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Finish the chunk and fsync at least this often (seconds).
    #[arg(long, default_value_t = 1.0)]
    pub flush_interval_s: f64,
    /// Start a new file after this many MB.
    #[arg(long)]
    pub max_file_mb: Option<f64>,
    /// Start a new file after this many minutes of data.
    #[arg(long)]
    pub max_file_minutes: Option<f64>,
    /// Do not print the live line.
    #[arg(long)]
    pub quiet: bool,
    /// Which parts of the session to simulate, comma-separated: drive, coastdown, dyno.
    #[arg(long, default_value = "drive,coastdown,dyno")]
    pub parts: String,
    /// Number of coast-down runs (alternating directions).
    #[arg(long, default_value_t = 6)]
    pub coast_runs: usize,
    /// The simulated receiver: `vbox3i` (a Racelogic VBOX 3i, `$VBOX3i` frames) or `ublox`
    /// (a u-blox, UBX NAV-PVT frames with its speed accuracy; detected as `auto`).
    #[arg(long, default_value = "vbox3i", value_parser = parse_receiver)]
    pub gnss: SimReceiver,
    /// The simulated receiver's output rate, Hz: 10, 20, 25, 50 or 100 for the VBOX
    /// (default 100), 10, 20 or 25 for the u-blox (default 10).
    #[arg(long, value_parser = parse_gnss_hz)]
    pub gnss_hz: Option<u32>,
    /// The simulated receiver's speed noise, m/s (1 σ; default 0.03).
    #[arg(long, value_parser = parse_speed_noise)]
    pub speed_noise: Option<f64>,
    /// The simulated wind, m/s, blowing from 60° (along the coast-down stretch; default: the
    /// vehicle's `wind_mps`).
    #[arg(long, value_parser = parse_wind)]
    pub wind: Option<f64>,
    /// Drive a traffic mix instead of the study's eight micro-trips: shares of time for
    /// congested, urban, arterial and free-flow traffic (e.g. 0.4,0.3,0.2,0.1), micro-trips
    /// of 150–700 s at mean speeds of 6–8.5, 12–17, 22–27 and 31–35 km/h.
    #[arg(long, value_parser = parse_mix)]
    pub traffic_mix: Option<[f64; 4]>,
    /// Do not run the analyses live (the recording then holds only the sources' channels).
    #[arg(long)]
    pub no_analysis: bool,
    /// Serve the live view (Foxglove WebSocket) on HOST:PORT; port 0 picks one.
    #[arg(long, value_name = "HOST:PORT", default_value = "127.0.0.1:8765")]
    pub live: String,
    /// No live server.
    #[arg(long)]
    pub no_live: bool,
    /// Every live-view client must present the token in this file (`?token=…` or
    /// `Authorization: Bearer …`), as `[live] token_file` asks of `run`'s clients.
    #[arg(long, value_name = "FILE")]
    pub live_token_file: Option<PathBuf>,
    /// Serve a non-loopback `--live` address without a token: anyone who can reach it
    /// watches.
    #[arg(long)]
    pub allow_anyone: bool,
    /// Start the simulated session at this UTC time (seconds since 1970) instead of now:
    /// two runs with the same seed and start are then identical, times included.
    #[arg(long)]
    pub start_unix_s: Option<u64>,
    /// Start the session again (with the next seed) when it ends, until --duration: hours
    /// of data for soak tests (`roadlog bench soak` uses it).
    #[arg(long)]
    pub repeat: bool,
    /// Dyno CAN at this many frames per second throughout the session (a multiple of 100),
    /// for load tests; default: the session's own (200 frames/s during the dyno sweep).
    #[arg(long)]
    pub can_hz: Option<u32>,
    /// Send the --can-hz frames on this many simulated buses each (sim0, sim1, …; 1 to 4),
    /// as a box reading up to four CAN interfaces.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=4))]
    pub can_buses: u32,
    /// Print `sim progress …` on stderr every this many simulated seconds.
    #[arg(long)]
    pub progress_every_s: Option<f64>,
    /// Keep the folder under this many GB (oldest finished files deleted first).
    #[arg(long)]
    pub max_total_gb: Option<f64>,
}

fn parse_mix(s: &str) -> Result<[f64; 4], String> {
    let xs: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("`{s}`: give four numbers, e.g. 0.4,0.3,0.2,0.1"))?;
    match xs[..] {
        [a, b, c, d] if xs.iter().all(|x| x.is_finite() && *x >= 0.0) && a + b + c + d > 0.0 => {
            Ok([a, b, c, d])
        }
        _ => Err(format!(
            "`{s}`: give four shares >= 0 (congested, urban, arterial, free-flow), e.g. 0.4,0.3,0.2,0.1"
        )),
    }
}

fn parse_receiver(s: &str) -> Result<SimReceiver, String> {
    match s.trim() {
        "vbox3i" | "vbox" => Ok(SimReceiver::Vbox3i),
        "ublox" | "u-blox" | "ubx" => Ok(SimReceiver::Ublox),
        _ => Err(format!("`{s}`: use vbox3i or ublox")),
    }
}

fn parse_gnss_hz(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(hz @ (10 | 20 | 25 | 50 | 100)) => Ok(hz),
        _ => Err(format!("`{s}`: use 10, 20, 25, 50 or 100 (Hz)")),
    }
}

/// A number in `lo..=hi` (the flag's unit in the message).
fn number_within(s: &str, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (lo..=hi).contains(&x) => Ok(x),
        _ => Err(format!("`{s}`: use a number from {lo} to {hi} ({unit})")),
    }
}

fn parse_speed_noise(s: &str) -> Result<f64, String> {
    number_within(s, 0.0, 1.0, "m/s")
}

fn parse_wind(s: &str) -> Result<f64, String> {
    number_within(s, -15.0, 15.0, "m/s")
}

pub fn run(a: DemoArgs) -> anyhow::Result<u8> {
    let speedup = if a.realtime {
        Some(1.0)
    } else if a.speedup == "max" {
        None
    } else {
        match a.speedup.parse::<f64>() {
            Ok(v) if v > 0.0 && v.is_finite() => Some(v),
            _ => anyhow::bail!("--speedup `{}`: use a positive number or `max`", a.speedup),
        }
    };
    if !(a.flush_interval_s > 0.0 && a.flush_interval_s <= 60.0) {
        anyhow::bail!(
            "--flush-interval-s {}: use 0 < value <= 60",
            a.flush_interval_s
        );
    }
    let parts: Vec<&str> = a.parts.split(',').map(str::trim).collect();
    if let Some(bad) = parts
        .iter()
        .find(|p| !["drive", "coastdown", "dyno"].contains(p))
    {
        anyhow::bail!("--parts: `{bad}` is not one of drive, coastdown, dyno");
    }
    let gnss_hz = a
        .gnss
        .rate_hz(a.gnss_hz)
        .map_err(|e| anyhow::anyhow!("--gnss-hz {e}"))?;
    let vehicle = match &a.vehicle {
        Some(p) => load_vehicle(p)?,
        None => Vehicle::default(),
    };
    let live = if a.no_live {
        None
    } else {
        Some(demo::live_settings(
            &a.live,
            a.live_token_file.as_deref(),
            a.allow_anyone,
        )?)
    };
    let session = DemoSession {
        out: a.out,
        vehicle,
        seed: a.seed,
        speedup,
        duration_s: a.duration,
        flush_interval_s: a.flush_interval_s,
        max_file_mb: a.max_file_mb,
        max_file_minutes: a.max_file_minutes,
        max_total_gb: a.max_total_gb,
        live_line: !a.quiet,
        drive: parts.contains(&"drive"),
        coastdown: parts.contains(&"coastdown"),
        dyno: parts.contains(&"dyno"),
        coast_runs: a.coast_runs,
        traffic_mix: a.traffic_mix,
        gnss_hz,
        receiver: a.gnss,
        speed_noise_mps: a.speed_noise,
        wind_mps: a.wind,
        analyses: !a.no_analysis,
        live,
        start_unix_s: a.start_unix_s,
        repeat: a.repeat,
        can_hz: a.can_hz,
        can_buses: a.can_buses,
        progress_every_s: a.progress_every_s,
    };
    let done = demo::run(&session)?;
    print!(
        "{}",
        done.describe(session.live.is_some(), session.receiver)
    );
    let summary = &done.summary;
    if summary.recorder_files_lost > 0 || summary.recorder_dropped > 0 {
        eprintln!(
            "roadlog: {} message(s) could not be recorded, {} file(s) were deleted while recording (see /roadlog/events)",
            summary.recorder_dropped, summary.recorder_files_lost
        );
        return Ok(super::EXIT_LOSSY);
    }
    Ok(0)
}
