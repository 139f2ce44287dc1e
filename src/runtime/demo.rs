//! The demo session: the built-in simulated vehicle (VBOX at 100 Hz, dyno CAN) through the
//! daemon's own pipeline, recorder and live server — what `roadlog demo` runs, and what the
//! benchmarks use to make a recording.

use crate::config::BUILTIN_DYNO_DBC;
use crate::core::analysis::AnalysisSetup;
use crate::core::analysis::setup::Vehicle;
use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::gnss::Protocol;
use crate::core::stream::StreamOptions;
use crate::os::clock;
use crate::os::shutdown::Signals;
use crate::runtime::pipeline::{Pipeline, PipelineOptions, RunSummary};
use crate::sinks::live::{LiveSink, session_info};
use crate::sinks::mcap::{Recorder, RecorderConfig};
use crate::sources::sim::scenario::{SimParams, SimReceiver};
use crate::sources::sim::{SimSource, SimTotals, demo_signal_map};
use crate::storage::identity::derived_id;
use crate::storage::metadata::session_metadata;
use anyhow::Context;
use std::path::PathBuf;

/// One simulated session and how it is recorded.
#[derive(Debug, Clone)]
pub struct DemoSession {
    pub out: PathBuf,
    pub vehicle: Vehicle,
    pub seed: u64,
    /// Simulated seconds per real second; `None`: as fast as it goes.
    pub speedup: Option<f64>,
    /// Stop after this much simulated time; `None`: the whole session.
    pub duration_s: Option<f64>,
    pub flush_interval_s: f64,
    pub max_file_mb: Option<f64>,
    pub max_file_minutes: Option<f64>,
    pub max_total_gb: Option<f64>,
    /// Print the live line on the terminal.
    pub live_line: bool,
    /// The session's parts.
    pub drive: bool,
    pub coastdown: bool,
    pub dyno: bool,
    pub coast_runs: usize,
    pub traffic_mix: Option<[f64; 4]>,
    /// The simulated receiver and weather: the VBOX's rate (Hz), its speed noise (m/s) and
    /// the wind (m/s); `None`: the simulator's own (0.03 m/s, the vehicle's wind).
    pub gnss_hz: u32,
    /// The simulated receiver: a VBOX 3i (`$VBOX3i`) or a u-blox (UBX NAV-PVT).
    pub receiver: SimReceiver,
    pub speed_noise_mps: Option<f64>,
    pub wind_mps: Option<f64>,
    /// Run the analyses live.
    pub analyses: bool,
    /// Serve the live view (`None`: no live view).
    pub live: Option<crate::sinks::live::LiveSettings>,
    /// Start at this UTC time instead of now (then two runs are identical).
    pub start_unix_s: Option<u64>,
    pub repeat: bool,
    pub can_hz: Option<u32>,
    /// Buses the `can_hz` frames go out on, each.
    pub can_buses: u32,
    pub progress_every_s: Option<f64>,
}

/// What a demo session did.
#[derive(Debug)]
pub struct DemoOutcome {
    pub summary: RunSummary,
    pub totals: SimTotals,
    /// Real time it took, s.
    pub wall_s: f64,
}

impl DemoOutcome {
    /// What the demo did, as it prints it: the simulated time, the recording, the
    /// simulator's and the recorder's counts (the live queue's with `live`), the files.
    pub fn describe(&self, live: bool, receiver: SimReceiver) -> String {
        use std::fmt::Write;
        let mut out = String::new();
        let (summary, totals, done) = (&self.summary, &self.totals, self);
        let bytes: u64 = summary
            .files
            .iter()
            .filter_map(|f| std::fs::metadata(f).ok())
            .map(|m| m.len())
            .sum();
        let _ = writeln!(
            out,
            "simulated {:.1} min in {:.1} s: {} GNSS fixes, {} CAN frames, max {:.1} km/h, {:.2} km",
            totals.simulated_s / 60.0,
            done.wall_s,
            summary.gnss_fixes,
            summary.can_frames,
            summary.max_speed_mps * 3.6,
            summary.last_distance_m / 1000.0
        );
        let _ = writeln!(
            out,
            "recorded {} events into {} file(s), {:.1} MB (an event is one or more messages: a fix is /gnss/fix and /gnss/fields, a CAN frame /can/raw and its signals):",
            summary.envelopes,
            summary.files.len(),
            bytes as f64 / 1e6
        );
        let _ = writeln!(
            out,
            "simulator: sent {} {} frames, {} CAN frames",
            totals.vbox_frames,
            match receiver {
                SimReceiver::Vbox3i => "VBOX",
                SimReceiver::Ublox => "UBX NAV-PVT",
            },
            totals.can_frames
        );
        let _ = writeln!(
            out,
            "recorder: {} messages written, {} dropped, {} old file(s) deleted for the quota",
            summary.recorder_written, summary.recorder_dropped, summary.recorder_deleted
        );
        if live {
            let _ = writeln!(
                out,
                "live: {} envelopes queued for the live view, {} dropped (queue full)",
                summary.live_queued, summary.live_dropped
            );
        }
        for f in &summary.files {
            let _ = writeln!(out, "  {}", f.display());
        }
        out
    }
}

/// The demo's live view: `--live`, with the token of `--live-token-file`; refused on a
/// non-loopback address without a token unless `--allow-anyone`.
pub fn live_settings(
    bind: &str,
    token_file: Option<&std::path::Path>,
    allow_anyone: bool,
) -> anyhow::Result<crate::sinks::live::LiveSettings> {
    let mut s = crate::sinks::live::LiveSettings::plain(bind);
    if let Some(p) = token_file {
        let t = crate::config::live_access::read_server_token(p)
            .map_err(|e| anyhow::anyhow!("--live-token-file: {e}"))?;
        s.token = Some(t);
    }
    s.allow_anyone = allow_anyone;
    let addr = bind
        .parse()
        .map_err(|_| anyhow::anyhow!("--live `{}` is not HOST:PORT (e.g. 127.0.0.1:8765)", bind))?;
    if let Some(why) =
        crate::config::live_access::open_to_anyone(addr, s.token.is_some(), false, s.allow_anyone)
    {
        anyhow::bail!("--live: {why} (demo: --live-token-file FILE or --allow-anyone)");
    }
    Ok(s)
}

fn recorder_config(s: &DemoSession) -> RecorderConfig {
    let mut rc = RecorderConfig::new(&s.out);
    rc.prefix = "demo".into();
    rc.flush_interval_ns = (s.flush_interval_s * 1e9) as u64;
    rc.max_file_bytes = s.max_file_mb.map(|m| (m * 1e6) as u64);
    rc.max_file_duration_ns = s.max_file_minutes.map(|m| (m * 60e9) as u64);
    rc.max_total_bytes = s.max_total_gb.map(|g| (g * 1e9) as u64);
    rc
}

/// The demo's recording id: the same seed and start (and settings) give the same recording,
/// byte for byte, so its id too. What the simulation and the files depend on is hashed, not
/// where they go.
fn demo_recording_id(s: &DemoSession, demo_cfg: &str, start_wall_ns: u64) -> String {
    let what = format!(
        "{demo_cfg}{:?}{:?}{:?}{:?}{:?}{:?}{:?}",
        s.vehicle,
        (s.drive, s.coastdown, s.dyno, s.coast_runs),
        s.traffic_mix,
        s.analyses,
        s.repeat,
        (s.can_hz, s.can_buses),
        s.max_total_gb
    );
    // The receiver's settings only when they are not the default's (the default demo's id
    // stays what it was).
    let receiver = match (s.gnss_hz, s.speed_noise_mps, s.wind_mps) {
        (100, None, None) => String::new(),
        r => format!("{r:?}"),
    } + match s.receiver {
        SimReceiver::Vbox3i => "",
        SimReceiver::Ublox => "ublox",
    };
    let what = what + &receiver;
    derived_id(&[
        b"roadlog demo",
        &s.seed.to_le_bytes(),
        &start_wall_ns.to_le_bytes(),
        what.as_bytes(),
    ])
}

/// Run the session to its end (or SIGINT/SIGTERM).
pub fn run(s: &DemoSession) -> anyhow::Result<DemoOutcome> {
    let dbc = DbcDecoder::from_text(BUILTIN_DYNO_DBC).context("built-in dyno DBC")?;
    let signals = Signals::install().context("cannot install signal handlers")?;
    let demo_cfg = format!(
        "# roadlog demo\nseed = {}\nspeedup = {:?}\nduration_s = {:?}\nflush_interval_s = {}\nmax_file_mb = {:?}\nmax_file_minutes = {:?}\n",
        s.seed, s.speedup, s.duration_s, s.flush_interval_s, s.max_file_mb, s.max_file_minutes
    );
    let setup = AnalysisSetup {
        vehicle: s.vehicle.clone(),
        signals: demo_signal_map(),
        ..Default::default()
    };
    let mut start = clock::sample();
    if let Some(t) = s.start_unix_s {
        start.wall_ns = t.saturating_mul(1_000_000_000);
    }
    let id = demo_recording_id(s, &demo_cfg, start.wall_ns);
    let mut meta = session_metadata(&demo_cfg, &setup, s.analyses, "demo", id);
    meta.extend(crate::storage::metadata::can_units_entry([&dbc]));
    let (recorder, _) = Recorder::start(recorder_config(s), meta)?;
    let pipeline = Pipeline::new(
        start,
        PipelineOptions {
            stream: StreamOptions {
                // A u-blox is detected as a user's default config would (`auto`).
                gnss_protocol: match s.receiver {
                    SimReceiver::Vbox3i => Protocol::Vbox3i,
                    SimReceiver::Ublox => Protocol::Auto,
                },
                dbc: Some(dbc.clone()),
                analyses: s.analyses.then_some(setup),
                ..Default::default()
            },
            live_print: s.live_line,
            live: LiveSink::start_or_warn(
                s.live.clone(),
                session_info("demo", Some(recorder.session()), Some(&s.out)),
            ),
            forward: None,
            systemd_notify: false,
            // A paced simulator waits between hand-overs anyway; at full speed it would
            // block on the full queue through every pause.
            gather_unwatched: s
                .speedup
                .map(|_| crate::runtime::pipeline::GATHER_UNWATCHED),
        },
        Some(recorder),
    );
    let mut params = SimParams::new(s.vehicle.clone());
    params.seed = s.seed;
    params.coast_runs = s.coast_runs;
    params.drive_cycle = s.drive;
    params.traffic_mix = s.traffic_mix;
    params.coastdown = s.coastdown;
    params.dyno = s.dyno;
    params.gnss_hz = s.gnss_hz;
    params.receiver = s.receiver;
    if let Some(n) = s.speed_noise_mps {
        params.speed_noise_mps = n;
    }
    if let Some(w) = s.wind_mps {
        params.wind_mps = w;
    }
    let sim = SimSource {
        params,
        start,
        speedup: s.speedup,
        duration_s: s.duration_s,
        dbc,
        repeat: s.repeat,
        can_hz: s.can_hz,
        can_buses: s.can_buses,
        progress_every_s: s.progress_every_s,
        watched: pipeline.watched(),
    };
    // Inputs, not frames: a CAN input is a whole hand-over (80 frames at 8 000 frames/s when
    // nobody watches). At full speed the simulator runs ahead until this is full; 8 192 of
    // them held 77 MB (`demo --speedup max --can-hz 8000`, max RSS), 1 024 hold a few MB and
    // still cover 5 s at real time.
    let (tx, rx) = crossbeam_channel::bounded(1024);
    let wall0 = std::time::Instant::now();
    let handle = std::thread::Builder::new()
        .name("sim".into())
        .spawn(move || sim.run(tx))?;
    let summary = pipeline.run(rx, &signals);
    let totals = handle
        .join()
        .map_err(|_| anyhow::anyhow!("the simulator thread failed"))?;
    Ok(DemoOutcome {
        summary,
        totals,
        wall_s: wall0.elapsed().as_secs_f64(),
    })
}
