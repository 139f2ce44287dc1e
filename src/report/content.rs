//! The report's content: what the study's tables and series hold, as JSON, tables and CSV
//! text, computed from one analysis (and a built cycle given with `--cycle`). Every number
//! on the page comes from this JSON.

use crate::offline::format::{file_at, file_name, stem, utc};
use crate::offline::session::Analysis;
use crate::offline::tables::Table;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// A cycle given with `--cycle`.
pub struct BuiltCycle {
    pub path: PathBuf,
    /// 1 Hz speed, m/s.
    pub speeds: Vec<f64>,
    /// The chosen micro-trips from cycle.json beside the CSV (empty without it).
    pub microtrips: Vec<Value>,
    pub stats: crate::core::analysis::cycle_build::CycleStats,
}

impl BuiltCycle {
    pub fn load(path: &Path) -> anyhow::Result<Self> {
        let (speeds, _) = crate::offline::trace::cycle_speeds(path)?;
        let json = path.with_file_name("cycle.json");
        // Read bounded, like the CSV: a cycle.json past the limit is not `cycle build`'s.
        let limit = crate::offline::trace::MAX_CYCLE_CSV_BYTES;
        let mut microtrips = crate::offline::trace::read_prefix(&json, limit + 1)
            .ok()
            .filter(|b| b.len() as u64 <= limit)
            .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
            .and_then(|v| v.get("microtrips").and_then(|m| m.as_array()).cloned())
            .unwrap_or_default();
        // Only the cycle.json of this cycle: its micro-trips last as long as the CSV.
        let listed: f64 = microtrips
            .iter()
            .map(|m| m["duration_s"].as_f64().unwrap_or(0.0))
            .sum();
        if (listed - speeds.len() as f64).abs() > 0.5 {
            microtrips.clear();
        }
        let stats = crate::core::analysis::cycle_build::Sums::of(&speeds).stats();
        Ok(Self {
            path: path.to_path_buf(),
            speeds,
            microtrips,
            stats,
        })
    }
}

/// The report's content before it is written.
pub struct Content {
    pub json: Value,
    pub tables: Vec<Table>,
    /// (CSV file name, text) of the series that are not tables.
    pub series: Vec<(&'static str, String)>,
}

fn with(mut v: Value, key: &str, x: Value) -> Value {
    if let Value::Object(m) = &mut v {
        m.insert(key.into(), x);
    }
    v
}

/// Build the tables, the series and the JSON from an analysis (and a built cycle): one
/// builder per section, in the page's order.
pub fn content(a: &Analysis, built: Option<&BuiltCycle>) -> anyhow::Result<Content> {
    let mut json = serde_json::to_value(&a.report)?;
    if let Value::Object(m) = &mut json {
        m.insert("replay_check".into(), serde_json::to_value(&a.check)?);
        m.insert("vehicle".into(), serde_json::to_value(&a.setup.vehicle)?);
    }
    let mut out = Content {
        json,
        tables: vec![],
        series: vec![],
    };
    drive_cycle(a, &mut out)?;
    coastdown(a, &mut out)?;
    power(a, &mut out)?;
    dyno(a, &mut out)?;
    battery(a, &mut out)?;
    vehicle_motor_files(a, &mut out)?;
    if let Some(b) = built {
        built_cycle(a, b, &mut out);
    }
    Ok(out)
}

/// The recording (file stem) a time (seconds since the first fix) falls in.
fn route(a: &Analysis, t: f64) -> Value {
    file_at(&a.files, a.origin_s, t).map_or(Value::Null, |s| Value::String(stem(&s.path)))
}

/// Table 1 (the micro-trips), the drive cycle and its 1 Hz series.
fn drive_cycle(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    let rep = &a.report;
    let trips: Vec<Value> = match &rep.drive_cycle {
        Some(dc) => dc
            .microtrips
            .iter()
            .map(|m| Ok(with(serde_json::to_value(m)?, "route", route(a, m.start_s))))
            .collect::<anyhow::Result<_>>()?,
        None => vec![],
    };
    out.tables.push(Table::from_records(
        "microtrips",
        "Table 1  Micro-trips (times in s since the first fix; coast-down trips are test manoeuvres, left out of the cycle)",
        &trips,
        &[
            "index",
            "route",
            "start_s",
            "duration_s",
            "distance_m",
            "max_speed_kmh",
            "mean_speed_kmh",
            "running_speed_kmh",
            "idle_share",
            "accel_share",
            "cruise_share",
            "creep_share",
            "decel_share",
            "rpa_mps2",
            "pke_mps2",
            "coastdown",
        ],
        &[],
    ));
    if let Some(dc) = &rep.drive_cycle {
        out.tables.push(Table::key_value(
            "drive-cycle",
            "Drive cycle (the micro-trips that are not coast-downs)",
            &serde_json::to_value(dc)?,
            &[],
        ));
    }
    if let Some(secs) = crate::offline::trace::cycle_seconds(a) {
        let mut s = String::from("time_s,speed_kmh,source_time_s,microtrip\n");
        for c in &secs {
            s.push_str(&format!(
                "{},{:.2},{},{}\n",
                c.time_s,
                c.speed_mps * 3.6,
                c.source_s,
                c.microtrip
            ));
        }
        out.series.push(("drive-cycle-1hz.csv", s));
    }
    Ok(())
}

/// The coast-down runs, the fitted set and the run samples.
fn coastdown(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    let rep = &a.report;
    let runs: Vec<Value> = rep
        .coastdown
        .runs
        .iter()
        .map(|r| Ok(with(serde_json::to_value(r)?, "file", route(a, r.start_s))))
        .collect::<anyhow::Result<_>>()?;
    out.tables.push(Table::from_records(
        "coastdown-runs",
        "Coast-down candidate runs and their verdicts (fit: Levenberg–Marquardt of v(t); time_in_band: the regulatory cross-check)",
        &runs,
        &[
            "index", "file", "start_s", "end_s", "v_start_kmh", "v_end_kmh", "heading_deg",
            "mean_grade", "valid", "reason", "ended_by",
        ],
        &[],
    ));
    out.tables.push(Table::key_value(
        "coastdown-fit",
        "Coast-down set: road load F = f0 + f1·v + f2·v², Crr = f0/(m·g), Cd = 2·f2/(ρ·A)",
        &serde_json::to_value(&rep.coastdown.set)?,
        &[],
    ));
    let mut s = String::from("run,kind,time_s,speed_kmh\n");
    let mut f = String::from("run,speed_kmh,force_n\n");
    for t in &a.coast_traces {
        for (x, v) in t.t_s.iter().zip(&t.v_kmh) {
            s.push_str(&format!("{},gnss,{x},{v}\n", t.index));
        }
        for (x, v) in t.fit_t_s.iter().zip(&t.fit_v_kmh) {
            s.push_str(&format!("{},fit,{x},{v}\n", t.index));
        }
        for p in &t.force {
            f.push_str(&format!("{},{},{}\n", t.index, p[0], p[1]));
        }
    }
    out.series.push(("coastdown-samples.csv", s));
    out.series.push(("coastdown-force-points.csv", f));
    Ok(())
}

/// The battery sizing (with a drive cycle).
fn battery(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    if let Some(b) = &a.report.battery {
        out.tables.push(Table::key_value(
            "battery",
            "Battery and range: energy per km of the drive cycle at the wheel and at the battery, the pack for the daily distance, its C-rates and range",
            &serde_json::to_value(b)?,
            &[],
        ));
    }
    let rows: Vec<Value> = a
        .report
        .sensitivity
        .iter()
        .map(serde_json::to_value)
        .collect::<Result<_, _>>()?;
    if !rows.is_empty() {
        out.tables.push(Table::from_records(
            "sensitivity",
            "Sensitivity: the drive cycle's RMS power and energy per km at the battery with one input changed by ±10 % (mass: vehicle and payload)",
            &rows,
            &[
                "parameter",
                "change_pct",
                "value",
                "rms_kw",
                "rms_change_pct",
                "battery_wh_per_km",
                "battery_wh_per_km_change_pct",
            ],
            &[],
        ));
    }
    Ok(())
}

/// The tractive power, its histogram and the 1 Hz power series.
fn power(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    let rep = &a.report;
    let mut power = serde_json::to_value(&rep.power)?;
    power = with(power, "scope", Value::String(rep.power_scope.clone()));
    out.tables.push(Table::key_value(
        "power",
        format!(
            "Tractive power at the wheels, P = F·v ({})",
            rep.power_scope
        ),
        &power,
        // The histogram is its own table (Time at power), not two long lists in this one.
        &["hist_edges_kw", "hist_seconds"],
    ));
    if let Some(p) = &rep.power {
        let rows: Vec<Value> = p
            .hist_seconds
            .iter()
            .enumerate()
            .map(|(i, sec)| {
                json!({
                    "bin": crate::offline::format::bin_label(&p.hist_edges_kw, i),
                    "from_kw": (i > 0).then(|| p.hist_edges_kw[i - 1]),
                    "to_kw": p.hist_edges_kw.get(i),
                    "time_s": sec,
                })
            })
            .collect();
        out.tables.push(Table::from_records(
            "power-histogram",
            "Time at power (the drive cycle; bins include their lower edge)",
            &rows,
            &["bin", "from_kw", "to_kw", "time_s"],
            &[],
        ));
    }
    let mut p = String::from(
        "time_s,samples,speed_kmh,accel_mps2,grade,f_roll_n,f_aero_n,f_grade_n,f_inertia_n,f_total_n,wheel_torque_nm,power_kw\n",
    );
    for x in &a.power_1hz {
        p.push_str(&format!(
            "{},{},{},{},{},{},{},{},{},{},{},{}\n",
            x.second,
            x.samples,
            x.speed_kmh,
            x.accel_mps2,
            x.grade,
            x.f_roll_n,
            x.f_aero_n,
            x.f_grade_n,
            x.f_inertia_n,
            x.f_total_n,
            x.wheel_torque_nm,
            x.power_kw
        ));
    }
    out.series.push(("power-1hz.csv", p));
    Ok(())
}

/// The dyno peak, the per-gear peaks and the torque curves.
fn dyno(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    let rep = &a.report;
    if let Some(d) = &rep.dyno {
        out.tables.push(Table::key_value(
            "dyno",
            "Dyno: peak torque over all gears",
            &serde_json::to_value(d)?,
            &[],
        ));
        let gears: Vec<Value> = d
            .gears
            .iter()
            .map(serde_json::to_value)
            .collect::<Result<_, _>>()?;
        out.tables.push(Table::from_records(
            "dyno-gears",
            "Dyno: peak torque per gear",
            &gears,
            &["gear", "peak_torque_nm", "peak_torque_rpm", "ratio"],
            &[],
        ));
        let mut c = String::from("gear,rpm,torque_nm\n");
        for g in &d.gears {
            for q in &g.curve {
                c.push_str(&format!("{},{},{}\n", g.gear, q[0], q[1]));
            }
        }
        out.series.push(("dyno-curves.csv", c));
    }
    Ok(())
}

/// Table 2 (the vehicle), the motor check and the files read.
fn vehicle_motor_files(a: &Analysis, out: &mut Content) -> anyhow::Result<()> {
    let rep = &a.report;
    out.tables.push(Table::key_value(
        "vehicle",
        "Table 2  Vehicle parameters used",
        &serde_json::to_value(&a.setup.vehicle)?,
        &[],
    ));
    out.tables.push(Table::key_value(
        "motor",
        "Motor check (power against the drive cycle's RMS, torque against the dyno peak)",
        &serde_json::to_value(&rep.motor)?,
        &[],
    ));
    let files: Vec<Value> = a
        .files
        .iter()
        .map(|s| {
            let unfinished = a
                .unfinished
                .iter()
                .find(|(p, _)| p == &s.path)
                .map(|(_, why)| why.clone());
            json!({
                "file": file_name(&s.path),
                "bytes": s.bytes,
                "messages": s.messages,
                "first_message": s.first_log_ns.map(|t| utc(t as f64 / 1e9)),
                "last_message": s.last_log_ns.map(|t| utc(t as f64 / 1e9)),
                "gnss_fixes": s.fixes,
                "fixes_from_s": a.origin_s.zip(s.first_fix_s).map(|(o, f)| f - o),
                "fixes_to_s": a.origin_s.zip(s.last_fix_s).map(|(o, l)| l - o),
                "can_signal_messages": s.can_signal_messages,
                "ends_early": unfinished,
            })
        })
        .collect();
    out.tables.push(Table::from_records(
        "files",
        "Recordings read (fix times in s since the first fix)",
        &files,
        &[
            "file",
            "bytes",
            "messages",
            "first_message",
            "last_message",
            "gnss_fixes",
            "fixes_from_s",
            "fixes_to_s",
            "can_signal_messages",
            "ends_early",
        ],
        &[],
    ));
    Ok(())
}

/// A built cycle against these recordings' drive cycle, and its micro-trips.
fn built_cycle(a: &Analysis, b: &BuiltCycle, out: &mut Content) {
    let recorded: Vec<f64> = crate::offline::trace::cycle_seconds(a)
        .unwrap_or_default()
        .iter()
        .map(|c| c.speed_mps)
        .collect();
    let data = crate::core::analysis::cycle_build::Sums::of(&recorded).stats();
    out.tables.push(Table::from_records(
        "built-cycle-stats",
        format!(
            "Built cycle ({}) against these recordings' drive cycle (1 Hz statistics; data_set = the recordings)",
            b.path.display()
        ),
        &crate::offline::cycle_stats::comparison(&b.stats, &data),
        &["quantity", "cycle", "data_set", "relative_difference"],
        &[],
    ));
    if !b.microtrips.is_empty() {
        out.tables.push(Table::from_records(
            "built-cycle-microtrips",
            "The built cycle's micro-trips (from cycle.json beside the CSV)",
            &b.microtrips,
            &crate::offline::cycle_stats::MICROTRIP_COLUMNS,
            &[],
        ));
    }
}

/// The CSV file each table is written to.
pub fn table_file(id: &str) -> String {
    format!("{id}.csv")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_formats_epoch_seconds() {
        assert_eq!(utc(0.0), "1970-01-01 00:00:00.000 UTC");
        assert_eq!(utc(1_700_000_000.25), "2023-11-14 22:13:20.250 UTC");
    }
}
