//! The drive cycle second by second: the 1 Hz smoothed
//! speed sliced into micro-trips (coast-down runs left out), re-timed from 0, as `export`,
//! `cycle` and `report` use it; and the 1 Hz speed of a cycle file (CSV or recording).

use super::session::{Analysis, warn_skipped};
use crate::core::analysis::cycle_build::Trip;
use crate::core::decode::cycle_csv;
use anyhow::{Context, bail};
use std::path::{Path, PathBuf};

/// One second of the drive cycle: re-timed second, second since the first fix, smoothed
/// speed (m/s), micro-trip index.
pub struct CycleSecond {
    pub time_s: usize,
    pub source_s: i64,
    pub speed_mps: f64,
    pub microtrip: usize,
}

pub use crate::core::analysis::cycle_schedule::{ScheduleLimits, schedule, schedule_trip};

/// The drive cycle's micro-trips (coast-down runs left out) second by second, re-timed from
/// 0, as a dyno schedule drives them ([`schedule`]).
pub fn cycle_seconds(r: &Analysis) -> Option<Vec<CycleSecond>> {
    let dc = r.report.drive_cycle.as_ref()?;
    let mut out = vec![];
    for m in dc.microtrips.iter().filter(|m| !m.coastdown) {
        let secs = r.trip_seconds(m.index, m.start_s, m.duration_s);
        let Some(&(last_s, _)) = secs.last() else {
            continue;
        };
        let speeds = schedule(secs.iter().map(|&(_, v)| v), &ScheduleLimits::default());
        for (k, v) in speeds.into_iter().enumerate() {
            out.push(CycleSecond {
                time_s: out.len(),
                // The added second at rest is the one after the trip's last.
                source_s: secs.get(k).map_or(last_s + 1, |&(s, _)| s),
                speed_mps: v,
                microtrip: m.index,
            });
        }
    }
    Some(out)
}

/// The drive cycle's seconds of `files`; also whether something was skipped (damaged input).
fn cycle_of(files: &[PathBuf]) -> anyhow::Result<(Vec<CycleSecond>, bool)> {
    let r = super::progress::analyze_with_bar(files, None, Default::default())?;
    warn_skipped(&r.unfinished, "exported what could be read");
    let Some(secs) = cycle_seconds(&r) else {
        bail!("no drive-cycle micro-trip in the input (a GNSS speed is needed)");
    };
    Ok((secs, !r.unfinished.is_empty()))
}

/// `time_s,speed_kmh` lines of the drive cycle's micro-trips, re-timed from 0.
/// Also whether something was skipped (damaged input).
pub fn cycle_csv(files: &[PathBuf]) -> anyhow::Result<(String, usize, bool)> {
    let (secs, lossy) = cycle_of(files)?;
    let mut out = String::from("time_s,speed_kmh\n");
    for c in &secs {
        out.push_str(&format!("{},{:.2}\n", c.time_s, c.speed_mps * 3.6));
    }
    Ok((out, secs.len(), lossy))
}

/// The same cycle as NREL FASTSim 3 reads it (`Cycle.from_file`): `time_seconds,
/// speed_meters_per_second` (its `grade` column is optional and left out: 0).
pub fn fastsim_csv(files: &[PathBuf]) -> anyhow::Result<(String, usize, bool)> {
    let (secs, lossy) = cycle_of(files)?;
    let mut out = String::from("time_seconds,speed_meters_per_second\n");
    for c in &secs {
        out.push_str(&format!("{},{:.4}\n", c.time_s, c.speed_mps));
    }
    Ok((out, secs.len(), lossy))
}

/// The drive-cycle micro-trips of one analysed session, with their 1 Hz speed as a schedule
/// within `limits`.
pub fn trips_of(a: &Analysis, limits: &ScheduleLimits) -> Vec<Trip> {
    let Some(dc) = &a.report.drive_cycle else {
        return vec![];
    };
    dc.microtrips
        .iter()
        .filter(|m| !m.coastdown)
        .map(|m| {
            let source = a
                .trip_file(m.index, m.start_s)
                .and_then(|s| s.path.file_name())
                .map_or_else(|| "?".into(), |n| n.to_string_lossy().into_owned());
            let s = schedule_trip(
                a.trip_seconds(m.index, m.start_s, m.duration_s)
                    .iter()
                    .map(|&(_, v)| v),
                limits,
            );
            Trip {
                source,
                start_s: m.start_s,
                start_utc_s: a.origin_s.map(|o| o + m.start_s),
                ramped: s.ramped_start || s.ramped_end,
                speeds: s.speeds,
            }
        })
        .filter(|t| !t.speeds.is_empty())
        .collect()
}

/// The 1 Hz speed (m/s) of a cycle file: a `time_s,speed_kmh` CSV, or a recording's drive
/// cycle (its micro-trips without coast-downs, as `export --format cycle-csv`).
/// Also whether something was skipped (a damaged recording).
pub fn cycle_speeds(path: &Path) -> anyhow::Result<(Vec<f64>, bool)> {
    let head = read_prefix(path, 64 * 1024)?;
    if head.starts_with(b"\x89MCAP") {
        let a = super::progress::analyze_with_bar(&[path.to_path_buf()], None, Default::default())?;
        warn_skipped(&a.unfinished, "its micro-trips are used");
        let Some(secs) = cycle_seconds(&a) else {
            bail!(
                "{}: no drive-cycle micro-trip in the recording",
                path.display()
            );
        };
        return Ok((
            secs.iter().map(|s| s.speed_mps).collect(),
            !a.unfinished.is_empty(),
        ));
    }
    let first =
        String::from_utf8_lossy(head.split(|&b| b == b'\n').next().unwrap_or(&[])).into_owned();
    if cycle_csv::parse(&first).is_none() {
        bail!(
            "{}: not a cycle: expected an MCAP file or a CSV with a `time_s,speed_kmh` header",
            path.display()
        );
    }
    let bytes = read_prefix(path, MAX_CYCLE_CSV_BYTES + 1)?;
    if bytes.len() as u64 > MAX_CYCLE_CSV_BYTES {
        bail!(
            "{}: larger than {} MiB: not a cycle CSV (a week at 1 Hz is about 10 MiB)",
            path.display(),
            MAX_CYCLE_CSV_BYTES >> 20
        );
    }
    let text = String::from_utf8_lossy(&bytes);
    let Some((rows, bad)) = cycle_csv::parse(&text) else {
        bail!(
            "{}: not a cycle: expected an MCAP file or a CSV with a `time_s,speed_kmh` header",
            path.display()
        );
    };
    if bad > 0 {
        eprintln!(
            "roadlog: warning: {}: {bad} malformed rows skipped",
            path.display()
        );
    }
    anyhow::ensure!(!rows.is_empty(), "{}: no rows", path.display());
    Ok((cycle_csv::speeds_1hz(&rows), false))
}

/// The largest cycle CSV read.
pub use crate::core::decode::cycle_csv::MAX_BYTES as MAX_CYCLE_CSV_BYTES;

/// At most `limit` bytes from the start of `path` (read once: pipes and FIFOs work).
pub fn read_prefix(path: &Path, limit: u64) -> anyhow::Result<Vec<u8>> {
    use std::io::Read;
    let f =
        std::fs::File::open(path).with_context(|| format!("{}: cannot open", path.display()))?;
    let mut bytes = vec![];
    f.take(limit)
        .read_to_end(&mut bytes)
        .with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(bytes)
}
