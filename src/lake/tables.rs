//! The derived tables of one recording, from its analysis: `recordings` (one row),
//! `microtrips`, `microtrip_safd` (each micro-trip's speed–acceleration cells),
//! `trace_1hz`, `coastdown_runs`, `coastdown_sets` (one row), `power` (one row) and `dyno`
//! (curve bins). A recording is all the files of one session, analysed as
//! one stream (`storage::identity`). Every row carries `schema_version` and `recording_id`; the
//! vehicle and the day are the hive partition of the object's key, not columns (Athena and
//! Spark refuse a column that is also a partition).

use super::columns::Columns;
use crate::core::analysis::cycle_build::{SAFD_ACCEL_EDGES_MPS2, SAFD_SPEED_EDGES_KMH, Sums};
use crate::offline::session::Analysis;
use crate::offline::trace::schedule;
use arrow_array::RecordBatch;

/// Version of the tables' columns. 2: parts are per recording (all its files) and keyed by
/// `recording_id`; parts of version 1 (per file, keyed by the file's stem) are refused by
/// `part_check` with a line that says to index again. 3: names a SQL user reads — the SAFD
/// as the long table `microtrip_safd` (a row per cell with its bounds) instead of 42
/// columns `safd_<i>_<j>`, `recordings.microtrip_count` and `coastdown_run_count` (they were
/// `microtrips` and `coastdown_runs`, the names of two tables), `coastdown_runs.
/// f1_se_n_per_mps`. roadlog reads parts of 2 and 3 alike (it reads none of the renamed
/// columns); a part of a newer version is skipped with a line that says to upgrade.
pub const SCHEMA_VERSION: i32 = 3;

/// The oldest version roadlog's readers take.
pub const OLDEST_READ_SCHEMA: i32 = 2;

/// The tables, in the order they are written: `recordings` last, so a recording whose
/// `recordings` row is in the lake has every other table there too.
pub const TABLES: [&str; 8] = [
    "microtrips",
    "microtrip_safd",
    "trace_1hz",
    "coastdown_runs",
    "coastdown_sets",
    "power",
    "dyno",
    "recordings",
];

/// What identifies a recording in the lake and what its files say about themselves.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Recording {
    pub vehicle: String,
    /// UTC day of the first file's first message, `YYYY-MM-DD` (as its raw object's key).
    pub date: String,
    /// The recording's identity: the object name of every table's part.
    pub recording_id: String,
    /// Its files in recording order.
    pub files: Vec<RecordingFile>,
    pub session: Option<i64>,
    pub host: Option<String>,
    pub software: Option<String>,
}

/// One file of a recording.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordingFile {
    pub file_name: String,
    pub split: Option<i64>,
    pub sha256: String,
    pub bytes: u64,
}

/// The SAFD cells' bounds: speed from–to (km/h) and acceleration from–to (m/s²), in the
/// order of `Sums::safd`; an open end is `None` (below the first or from the last edge).
pub fn safd_cells() -> Vec<[Option<f64>; 4]> {
    let bounds = |edges: &[f64], i: usize, lowest: Option<f64>| {
        let from = if i == 0 { lowest } else { Some(edges[i - 1]) };
        (from, edges.get(i).copied())
    };
    let mut v = vec![];
    for s in 0..=SAFD_SPEED_EDGES_KMH.len() {
        for a in 0..=SAFD_ACCEL_EDGES_MPS2.len() {
            let (v0, v1) = bounds(&SAFD_SPEED_EDGES_KMH, s, Some(0.0));
            let (a0, a1) = bounds(&SAFD_ACCEL_EDGES_MPS2, a, None);
            v.push([v0, v1, a0, a1]);
        }
    }
    v
}

fn head(c: &mut Columns, rows: usize, rec: &Recording) {
    c.i32("schema_version", std::iter::repeat_n(SCHEMA_VERSION, rows));
    c.str(
        "recording_id",
        std::iter::repeat_n(Some(rec.recording_id.clone()), rows),
    );
}

/// ns since the epoch of `t` seconds after the analysis' origin.
fn utc_ns(a: &Analysis, t: f64) -> Option<i64> {
    a.origin_s.map(|o| ((o + t) * 1e9).round() as i64)
}

/// The traffic class of a mean speed (the `[cycle]` classes of the default set-up).
fn class_name(cfg: &crate::core::analysis::cycle_build::CycleConfig, mean_kmh: f64) -> String {
    cfg.classes[cfg.class_of(mean_kmh)].name.clone()
}

/// Every table of one analysed recording, by name (each may have no rows).
pub fn tables(
    a: &Analysis,
    rec: &Recording,
    cycle: &crate::core::analysis::cycle_build::CycleConfig,
) -> anyhow::Result<Vec<(&'static str, RecordBatch)>> {
    Ok(vec![
        ("microtrips", microtrips(a, rec, cycle)?),
        ("microtrip_safd", microtrip_safd(a, rec)?),
        ("trace_1hz", trace(a, rec)?),
        ("coastdown_runs", coast_runs(a, rec)?),
        ("coastdown_sets", coast_set(a, rec)?),
        ("power", power(a, rec)?),
        ("dyno", dyno(a, rec)?),
        ("recordings", recording(a, rec)?),
    ])
}

/// Each table's columns and types, from the tables of an analysis of no recording: what a
/// part read back is checked against (`part_check`).
pub fn empty_tables() -> anyhow::Result<Vec<(&'static str, arrow_schema::SchemaRef)>> {
    let a = crate::offline::session::analyze_files(&[], None)?;
    let cycle = crate::core::analysis::cycle_build::CycleConfig::default();
    Ok(tables(&a, &Recording::default(), &cycle)?
        .into_iter()
        .map(|(n, b)| (n, b.schema()))
        .collect())
}

/// The 1 Hz speeds of a micro-trip as the cycle search takes them.
fn trip_speeds(a: &Analysis, t: &crate::core::analysis::cycle::MicroTrip) -> Vec<f64> {
    schedule(
        a.trip_seconds(t.index, t.start_s, t.duration_s)
            .iter()
            .map(|&(_, v)| v),
        &crate::offline::trace::ScheduleLimits::default(),
    )
}

fn microtrips(
    a: &Analysis,
    rec: &Recording,
    cycle: &crate::core::analysis::cycle_build::CycleConfig,
) -> anyhow::Result<RecordBatch> {
    let m: &[_] = a
        .report
        .drive_cycle
        .as_ref()
        .map_or(&[], |d| &d.microtrips[..]);
    let mut c = Columns::default();
    head(&mut c, m.len(), rec);
    c.i64("microtrip", m.iter().map(|t| Some(t.index as i64)))
        .utc("start_utc", m.iter().map(|t| utc_ns(a, t.start_s)))
        .f64("start_s", m.iter().map(|t| Some(t.start_s)))
        .f64("duration_s", m.iter().map(|t| Some(t.duration_s)))
        .f64("distance_m", m.iter().map(|t| Some(t.distance_m)))
        .f64("max_speed_kmh", m.iter().map(|t| Some(t.max_speed_kmh)))
        .f64("mean_speed_kmh", m.iter().map(|t| Some(t.mean_speed_kmh)))
        .f64("running_speed_kmh", m.iter().map(|t| t.running_speed_kmh))
        .f64("idle_share", m.iter().map(|t| Some(t.idle_share)))
        .f64("accel_share", m.iter().map(|t| Some(t.accel_share)))
        .f64("decel_share", m.iter().map(|t| Some(t.decel_share)))
        .f64("cruise_share", m.iter().map(|t| Some(t.cruise_share)))
        .f64("creep_share", m.iter().map(|t| Some(t.creep_share)))
        .f64("rpa_mps2", m.iter().map(|t| t.rpa_mps2))
        .f64("pke_mps2", m.iter().map(|t| t.pke_mps2))
        .bool("coastdown", m.iter().map(|t| Some(t.coastdown)))
        .str(
            "class",
            m.iter().map(|t| Some(class_name(cycle, t.mean_speed_kmh))),
        );
    c.batch()
}

/// Each micro-trip's share of time in each speed–acceleration cell it visited (cells with
/// no time are left out: the shares of a micro-trip sum to 1), with the cell's bounds.
fn microtrip_safd(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let m: &[_] = a
        .report
        .drive_cycle
        .as_ref()
        .map_or(&[], |d| &d.microtrips[..]);
    let cells = safd_cells();
    let rows: Vec<(i64, [Option<f64>; 4], f64)> = m
        .iter()
        .flat_map(|t| {
            // Shares (`stats`), not the seconds `Sums` counts: schema 2's columns said
            // "shares of time" and held seconds.
            let safd = Sums::of(&trip_speeds(a, t)).stats().safd;
            let cells = &cells;
            safd.into_iter()
                .enumerate()
                .filter(|(_, share)| *share > 0.0)
                .filter_map(move |(k, share)| Some((t.index as i64, *cells.get(k)?, share)))
        })
        .collect();
    let mut c = Columns::default();
    head(&mut c, rows.len(), rec);
    c.i64("microtrip", rows.iter().map(|r| Some(r.0)))
        .f64("speed_from_kmh", rows.iter().map(|r| r.1[0]))
        .f64("speed_to_kmh", rows.iter().map(|r| r.1[1]))
        .f64("accel_from_mps2", rows.iter().map(|r| r.1[2]))
        .f64("accel_to_mps2", rows.iter().map(|r| r.1[3]))
        .f64("share", rows.iter().map(|r| Some(r.2)));
    c.batch()
}

/// The micro-trip a second belongs to (by start and duration; one recording's seconds do
/// not overlap).
fn trip_at(a: &Analysis, s: i64) -> Option<i64> {
    let dc = a.report.drive_cycle.as_ref()?;
    dc.microtrips
        .iter()
        .find(|m| (s as f64) >= m.start_s && (s as f64) < m.start_s + m.duration_s)
        .map(|m| m.index as i64)
}

fn trace(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let t = &a.trace_1hz;
    let power: std::collections::HashMap<i64, &crate::core::analysis::power::PowerSecond> =
        a.power_1hz.iter().map(|p| (p.second, p)).collect();
    let pos: std::collections::HashMap<i64, (f64, f64)> = a
        .position_1hz
        .iter()
        .map(|&(s, la, lo)| (s, (la, lo)))
        .collect();
    let mut c = Columns::default();
    head(&mut c, t.len(), rec);
    c.i64("t_s", t.iter().map(|&(s, _)| Some(s)))
        .utc("utc", t.iter().map(|&(s, _)| utc_ns(a, s as f64)))
        .f64("speed_mps", t.iter().map(|&(_, v)| Some(v)))
        .f64(
            "accel_mps2",
            t.iter().map(|(s, _)| power.get(s).map(|p| p.accel_mps2)),
        )
        .f64(
            "grade",
            t.iter().map(|(s, _)| power.get(s).map(|p| p.grade)),
        )
        .f64(
            "power_kw",
            t.iter().map(|(s, _)| power.get(s).map(|p| p.power_kw)),
        )
        .f64(
            "latitude_deg",
            t.iter().map(|(s, _)| pos.get(s).map(|p| p.0)),
        )
        .f64(
            "longitude_deg",
            t.iter().map(|(s, _)| pos.get(s).map(|p| p.1)),
        )
        .i64("microtrip", t.iter().map(|&(s, _)| trip_at(a, s)));
    c.batch()
}

fn coast_runs(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let r = &a.report.coastdown.runs;
    let fit_f1 = a.setup.coastdown.fit_f1;
    let mut c = Columns::default();
    head(&mut c, r.len(), rec);
    c.i64("run", r.iter().map(|x| Some(x.index as i64)))
        .utc("start_utc", r.iter().map(|x| utc_ns(a, x.start_s)))
        .f64("start_s", r.iter().map(|x| Some(x.start_s)))
        .f64("end_s", r.iter().map(|x| Some(x.end_s)))
        .f64("v_start_kmh", r.iter().map(|x| Some(x.v_start_kmh)))
        .f64("v_end_kmh", r.iter().map(|x| Some(x.v_end_kmh)))
        .f64("heading_deg", r.iter().map(|x| x.heading_deg))
        .f64("mean_grade", r.iter().map(|x| Some(x.mean_grade)))
        .bool("valid", r.iter().map(|x| Some(x.valid)))
        .str("reason", r.iter().map(|x| Some(x.reason.clone())))
        .str("ended_by", r.iter().map(|x| Some(x.ended_by.clone())))
        .f64("f0_n", r.iter().map(|x| x.fit.map(|f| f.f0_n)))
        .f64(
            "f1_n_per_mps",
            r.iter().map(|x| x.fit.map(|f| f.f1_n_per_mps)),
        )
        .f64(
            "f2_n_per_mps2",
            r.iter().map(|x| x.fit.map(|f| f.f2_n_per_mps2)),
        )
        .f64("f0_se_n", r.iter().map(|x| x.fit_se.map(|f| f.f0_n)))
        .f64(
            "f1_se_n_per_mps",
            // Null when f1 is fixed at 0 (`[coastdown] fit_f1 = false`): not fitted.
            r.iter()
                .map(|x| x.fit_se.filter(|_| fit_f1).map(|f| f.f1_n_per_mps)),
        )
        .f64(
            "f2_se_n_per_mps2",
            r.iter().map(|x| x.fit_se.map(|f| f.f2_n_per_mps2)),
        )
        .f64("fit_rmse_mps", r.iter().map(|x| x.fit_rmse_mps));
    c.batch()
}

fn coast_set(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let s = &a.report.coastdown.set;
    let mut c = Columns::default();
    head(&mut c, 1, rec);
    c.utc("start_utc", [utc_ns(a, 0.0)])
        .i64("candidates", [Some(s.candidates as i64)])
        .i64("valid_runs", [Some(s.valid_runs as i64)])
        .i64("pairs", [Some(s.pairs as i64)])
        .bool("paired", [Some(s.paired)])
        .f64("f0_n", [s.f0_n])
        .f64("f1_n_per_mps", [s.f1_n_per_mps])
        .f64("f2_n_per_mps2", [s.f2_n_per_mps2])
        .f64("crr", [s.crr])
        .f64("cd", [s.cd])
        .f64("crr_ci95", [s.crr_ci95])
        .f64("cd_ci95", [s.cd_ci95])
        .f64("precision_pct", [s.precision_pct])
        .bool("accepted", [Some(s.accepted)])
        .str("rule", [Some(s.rule.clone())]);
    c.batch()
}

fn power(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let p = a.report.power.as_ref();
    let mut c = Columns::default();
    head(&mut c, 1, rec);
    let g = |f: fn(&crate::core::analysis::power::PowerStats) -> Option<f64>| [p.and_then(f)];
    c.str("scope", [Some(a.report.power_scope.clone())])
        .f64("duration_s", g(|p| Some(p.duration_s)))
        .f64("distance_km", g(|p| p.distance_km))
        .f64("rms_kw", g(|p| p.rms_kw))
        .f64("rms_positive_kw", g(|p| p.rms_positive_kw))
        .f64("peak_kw", g(|p| p.peak_kw))
        .f64("mean_positive_kw", g(|p| p.mean_positive_kw))
        .f64("energy_traction_wh", g(|p| Some(p.energy_traction_wh)))
        .f64("energy_braking_wh", g(|p| Some(p.energy_braking_wh)))
        .f64("wheel_wh_per_km", g(|p| p.wheel_wh_per_km))
        .f64("battery_out_wh", g(|p| p.battery_out_wh))
        .f64("battery_in_wh", g(|p| p.battery_in_wh))
        .f64("battery_wh_per_km", g(|p| p.battery_wh_per_km))
        .f64("battery_peak_kw", g(|p| p.battery_peak_kw))
        .f64("battery_rms_kw", g(|p| p.battery_rms_kw));
    c.batch()
}

fn dyno(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let bins: Vec<(u32, f64, f64)> = a.report.dyno.as_ref().map_or(vec![], |d| {
        d.gears
            .iter()
            .flat_map(|g| g.curve.iter().map(move |b| (g.gear, b[0], b[1])))
            .collect()
    });
    let mut c = Columns::default();
    head(&mut c, bins.len(), rec);
    c.i64("gear", bins.iter().map(|b| Some(b.0 as i64)))
        .f64("rpm", bins.iter().map(|b| Some(b.1)))
        .f64("torque_nm", bins.iter().map(|b| Some(b.2)));
    c.batch()
}

fn recording(a: &Analysis, rec: &Recording) -> anyhow::Result<RecordBatch> {
    let dc = a.report.drive_cycle.as_ref();
    let first = a.files.iter().filter_map(|f| f.first_log_ns).min();
    let last = a.files.iter().filter_map(|f| f.last_log_ns).max();
    let sum = |f: fn(&crate::offline::session::FileSpan) -> u64| -> i64 {
        a.files.iter().map(f).sum::<u64>() as i64
    };
    let trips = dc.map_or(0, |d| d.microtrips.iter().filter(|m| !m.coastdown).count());
    let mut c = Columns::default();
    head(&mut c, 1, rec);
    let first_file = rec.files.first();
    let joined = |f: fn(&super::tables::RecordingFile) -> String| {
        rec.files.iter().map(f).collect::<Vec<_>>().join(" ")
    };
    c.str("file_name", [first_file.map(|f| f.file_name.clone())])
        .i64("files", [Some(rec.files.len() as i64)])
        .str("file_names", [Some(joined(|f| f.file_name.clone()))])
        .i64("session", [rec.session])
        .i64("split", [first_file.and_then(|f| f.split)])
        .i64("last_split", [rec.files.last().and_then(|f| f.split)])
        .str("host", [rec.host.clone()])
        .str("software", [rec.software.clone()])
        .str("indexed_by", [Some(format!("roadlog {}", crate::VERSION))])
        .str("sha256", [first_file.map(|f| f.sha256.clone())])
        .str("file_sha256s", [Some(joined(|f| f.sha256.clone()))])
        .i64(
            "bytes",
            [Some(rec.files.iter().map(|f| f.bytes).sum::<u64>() as i64)],
        )
        .utc("first_log_utc", [first.map(|n| n as i64)])
        .utc("last_log_utc", [last.map(|n| n as i64)])
        .utc("first_fix_utc", [utc_ns(a, 0.0)])
        .f64("duration_s", [dc.map(|d| d.duration_s)])
        .f64("distance_km", [dc.map(|d| d.distance_km)])
        .i64("messages", [Some(sum(|f| f.messages))])
        .i64("fixes", [Some(sum(|f| f.fixes))])
        .i64(
            "can_signal_messages",
            [Some(sum(|f| f.can_signal_messages))],
        )
        .i64("microtrip_count", [Some(trips as i64)])
        .i64(
            "coastdown_run_count",
            [Some(a.report.coastdown.runs.len() as i64)],
        )
        .i64("problems", [Some(a.unfinished.len() as i64)]);
    c.batch()
}
