//! The fleet lake: `roadlog index` writes the derived tables of a simulated fleet,
//! their rows equal `analyze --json` of the same recordings, and DuckDB and Apache Spark
//! (local mode), reading the same Parquet files with the SQL of docs/fleet-lake.md, give the
//! numbers `roadlog fleet summary` prints. Re-indexing replaces rows; an interrupted index
//! leaves no partial part. (In a real S3 server: `lake_s3.rs`.)

use crate::common;

use common::{bin, mcaps, orphan_copy, recording_id, roadlog_ok};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// 2026-12-16 06:00 UTC.
pub(crate) const DAY1: u64 = 1_797_400_800;

/// One simulated vehicle: its name and each day's demo arguments.
struct Vehicle {
    name: &'static str,
    days: Vec<Vec<String>>,
}

pub(crate) fn args(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Three vehicles, two days each, different traffic and parts.
fn fleet_plan() -> Vec<Vehicle> {
    let day = |d: u64, seed: u64, extra: &[&str]| {
        let mut a = args(&["--seed", &seed.to_string(), "--start-unix-s"]);
        a.push((DAY1 + d * 86_400).to_string());
        a.extend(args(extra));
        a
    };
    vec![
        Vehicle {
            name: "rick-a",
            days: vec![day(0, 11, &[]), day(1, 12, &["--parts", "drive,coastdown"])],
        },
        Vehicle {
            name: "rick-b",
            days: vec![
                day(
                    0,
                    21,
                    &[
                        "--traffic-mix",
                        "0.6,0.3,0.1,0",
                        "--parts",
                        "drive,coastdown",
                    ],
                ),
                day(
                    1,
                    22,
                    &["--traffic-mix", "0.6,0.3,0.1,0", "--parts", "drive"],
                ),
            ],
        },
        Vehicle {
            name: "rick-c",
            days: vec![
                day(
                    0,
                    31,
                    &[
                        "--traffic-mix",
                        "0.1,0.2,0.3,0.4",
                        "--parts",
                        "drive,coastdown",
                    ],
                ),
                day(
                    2,
                    32,
                    &[
                        "--traffic-mix",
                        "0.1,0.2,0.3,0.4",
                        "--duration",
                        "40m",
                        "--parts",
                        "drive",
                    ],
                ),
            ],
        },
    ]
}

/// Record the fleet under `root/<vehicle>/`; the folders by vehicle.
fn record_fleet(root: &Path) -> Vec<(&'static str, PathBuf)> {
    let mut out = vec![];
    for v in fleet_plan() {
        let dir = root.join(v.name);
        for d in &v.days {
            let o = bin()
                .args(["demo", "--speedup", "max", "--quiet", "--no-live", "--out"])
                .arg(&dir)
                .args(d)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        }
        out.push((v.name, dir));
    }
    out
}

pub(crate) fn index(inputs: &[&Path], lake: &Path, vehicle: &str) -> Value {
    let mut c = bin();
    c.arg("index").args(inputs).arg("--out").arg(lake);
    c.args(["--vehicle", vehicle, "--json"]);
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

pub(crate) fn python(args: &[&str]) -> Value {
    let o = Command::new("python3")
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/lake_sql.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "lake_sql.py {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Every row of `table` in the local lake `lake`, as pyarrow reads them, sorted, with the
/// hive partitions as columns (`tests/py/lake_rows.py`).
pub(crate) fn lake_rows(lake: &Path, table: &str) -> Vec<Value> {
    let o = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/lake_rows.py"
        ))
        .arg(lake)
        .arg(table)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice::<Vec<Value>>(&o.stdout).unwrap()
}

pub(crate) fn summary(lake: &str, extra: &[&str]) -> Value {
    let o = roadlog_ok(
        ["fleet", "summary", lake, "--json"]
            .iter()
            .chain(extra.iter()),
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

pub(crate) fn close(a: &Value, b: &Value, what: &str) {
    match (a.as_f64(), b.as_f64()) {
        (Some(x), Some(y)) => assert!(
            (x - y).abs() <= 1e-9 * x.abs().max(y.abs()).max(1e-12),
            "{what}: {x} vs {y}"
        ),
        _ => assert_eq!(a, b, "{what}"),
    }
}

/// An engine's query rows against `roadlog fleet summary --json`.
pub(crate) fn same_as_summary(engine: &str, q: &Value, s: &Value) {
    let vehicles = s["vehicles"].as_array().unwrap();
    assert_eq!(
        q["vehicles"].as_array().unwrap().len(),
        vehicles.len(),
        "{engine}"
    );
    for v in vehicles {
        let name = &v["vehicle"];
        let row = |t: &str| {
            q[t].as_array()
                .unwrap()
                .iter()
                .find(|r| &r["vehicle"] == name)
                .cloned()
                .unwrap_or(Value::Null)
        };
        let w = format!("{engine} {name}");
        let veh = row("vehicles");
        for k in ["recordings", "days", "distance_km", "hours"] {
            close(&veh[k], &v[k], &format!("{w} {k}"));
        }
        let pw = row("power");
        for k in [
            "rms_kw",
            "rms_positive_kw",
            "battery_kwh",
            "battery_wh_per_km",
        ] {
            close(&pw[k], &v[k], &format!("{w} {k}"));
        }
        let cd = row("coastdown");
        for k in ["crr", "crr_ci95", "cd", "cd_ci95"] {
            close(&cd[k], &v[k], &format!("{w} {k}"));
        }
        let classes: Vec<&Value> = q["class_shares"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|r| &r["vehicle"] == name)
            .collect();
        let trips: u64 = classes
            .iter()
            .map(|r| r["microtrips"].as_u64().unwrap())
            .sum();
        assert_eq!(trips, v["microtrips"].as_u64().unwrap(), "{w} micro-trips");
        let shares = v["class_shares"].as_object().unwrap();
        assert_eq!(classes.len(), shares.len(), "{w} classes");
        for r in classes {
            let c = r["class"].as_str().unwrap();
            close(&r["share"], &shares[c], &format!("{w} share {c}"));
        }
    }
    for r in q["fleet_class_shares"].as_array().unwrap() {
        let c = r["class"].as_str().unwrap();
        close(
            &r["share"],
            &s["class_shares"][c],
            &format!("{engine} fleet share {c}"),
        );
    }
    let d = &q["daily"][0];
    close(
        &d["vehicle_days"],
        &s["vehicle_days"],
        &format!("{engine} vehicle-days"),
    );
    for (col, key) in [
        ("km", "daily_distance_km"),
        ("kwh", "daily_battery_kwh"),
        ("wh_per_km", "daily_battery_wh_per_km"),
    ] {
        for p in ["p50", "p95", "max"] {
            close(
                &d[format!("{col}_{p}")],
                &s[key][p],
                &format!("{engine} {key} {p}"),
            );
        }
    }
}

#[test]
fn a_fleet_lake_equals_analyze_and_duckdb_and_spark_give_the_fleet_summary() {
    let tmp = tempfile::tempdir().unwrap();
    let fleet = record_fleet(tmp.path());
    let lake = tmp.path().join("lake");
    for (name, dir) in &fleet {
        let done = index(&[dir], &lake, name);
        assert_eq!(done.as_array().unwrap().len(), mcaps(dir).len(), "{name}");
    }
    // Row counts and totals in the lake (read by DuckDB) equal analyze --json of each file.
    let counts = python(&["counts", lake.to_str().unwrap()]);
    let counts = counts.as_array().unwrap();
    let files: Vec<(&str, PathBuf)> = fleet
        .iter()
        .flat_map(|(n, d)| mcaps(d).into_iter().map(move |f| (*n, f)))
        .collect();
    assert_eq!(counts.len(), files.len(), "one recordings row per file");
    for (vehicle, f) in &files {
        let stem = f.file_stem().unwrap().to_str().unwrap();
        let id = recording_id(f);
        let row = counts
            .iter()
            .find(|r| r["vehicle"] == *vehicle && r["recording_id"] == id)
            .unwrap_or_else(|| panic!("{vehicle}/{stem} not in the lake"));
        let r: Value = serde_json::from_slice(
            &roadlog_ok([Path::new("analyze"), f, Path::new("--json")]).stdout,
        )
        .unwrap();
        let trips = r["drive_cycle"]["microtrips"].as_array().unwrap();
        assert_eq!(
            row["microtrips_rows"].as_u64().unwrap(),
            trips.len() as u64,
            "{stem}"
        );
        let dist: f64 = trips
            .iter()
            .map(|t| t["distance_m"].as_f64().unwrap())
            .sum();
        close(
            &row["microtrips_distance_m"],
            &dist.into(),
            &format!("{stem} Σ distance"),
        );
        close(&row["distance_km"], &r["drive_cycle"]["distance_km"], stem);
        let runs = r["coastdown"]["runs"].as_array().unwrap().len() as u64;
        assert_eq!(row["coastdown_runs_rows"].as_u64().unwrap(), runs, "{stem}");
        assert_eq!(
            row["recorded_coastdown_runs"].as_u64().unwrap(),
            runs,
            "{stem}"
        );
        let drive = trips.iter().filter(|t| t["coastdown"] == false).count() as u64;
        assert_eq!(
            row["recorded_microtrips"].as_u64().unwrap(),
            drive,
            "{stem}"
        );
        // The SAFD as a SQL user reads it: each micro-trip's cells, shares summing to 1.
        assert_eq!(
            row["safd_microtrips"].as_u64().unwrap(),
            trips.len() as u64,
            "{stem}: every micro-trip has its SAFD cells"
        );
        assert_eq!(row["safd_bad_sums"].as_u64().unwrap(), 0, "{stem}");
        let bins: usize = r["dyno"]["gears"].as_array().map_or(0, |g| {
            g.iter().map(|g| g["curve"].as_array().unwrap().len()).sum()
        });
        assert_eq!(row["dyno_rows"].as_u64().unwrap(), bins as u64, "{stem}");
        close(
            &row["rms_kw"],
            &r["power"]["rms_kw"],
            &format!("{stem} rms"),
        );
        assert!(
            row["trace_rows"].as_u64().unwrap() > 600,
            "{stem}: a 1 Hz trace"
        );
    }
    let s = summary(lake.to_str().unwrap(), &[]);
    assert_eq!(s["vehicles"].as_array().unwrap().len(), 3);
    assert_eq!(s["vehicle_days"], 6);
    assert!(s["vehicles"][0]["crr"].as_f64().is_some(), "{s}");
    // The same numbers from DuckDB and from Spark.
    same_as_summary("duckdb", &python(&["duckdb", lake.to_str().unwrap()]), &s);
    same_as_summary("spark", &python(&["spark", lake.to_str().unwrap()]), &s);
    // Filters: one vehicle, the first day.
    let one = summary(
        lake.to_str().unwrap(),
        &[
            "--vehicles",
            "rick-b",
            "--from",
            "2026-12-16",
            "--to",
            "2026-12-16",
        ],
    );
    assert_eq!(one["vehicles"].as_array().unwrap().len(), 1);
    assert_eq!(one["vehicle_days"], 1);
    assert_eq!(one["vehicles"][0]["vehicle"], "rick-b");
    // The representative cycle from the lake's tables is the one the recordings give.
    let all: Vec<PathBuf> = {
        let mut v: Vec<(String, PathBuf)> = files
            .iter()
            .map(|(n, f)| (format!("{n}/{}", f.display()), f.clone()))
            .collect();
        v.sort();
        v.into_iter().map(|x| x.1).collect()
    };
    let (from_files, from_lake) = (tmp.path().join("c-files"), tmp.path().join("c-lake"));
    let mut c = bin();
    c.args(["cycle", "build"])
        .args(&all)
        .arg("--out")
        .arg(&from_files);
    c.args(["--duration", "30m", "--candidates", "500"]);
    let o = c.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    roadlog_ok([
        "cycle",
        "build",
        &format!("{}/derived", lake.display()),
        "--out",
        from_lake.to_str().unwrap(),
        "--duration",
        "30m",
        "--candidates",
        "500",
    ]);
    let read = |d: &Path| std::fs::read_to_string(d.join("cycle.csv")).unwrap();
    assert_eq!(read(&from_files), read(&from_lake), "the same cycle");
}

/// Every part of the lake, by relative path.
pub(crate) fn parts_of(lake: &Path) -> Vec<String> {
    let mut out = vec![];
    let mut stack = vec![lake.to_path_buf()];
    while let Some(d) = stack.pop() {
        let Ok(entries) = std::fs::read_dir(&d) else {
            continue;
        };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(lake).unwrap().display().to_string());
            }
        }
    }
    out.sort();
    out
}

#[test]
fn reindexing_replaces_rows_and_an_interrupted_index_leaves_no_partial_rows() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    for seed in 1..=4 {
        common::fleet_demo(&rec, seed, DAY1 + seed * 3600, "15m", "drive");
    }
    let clean = tmp.path().join("clean");
    index(&[&rec], &clean, "rick-k");
    let expected = python(&["counts", clean.to_str().unwrap()]);
    assert_eq!(expected.as_array().unwrap().len(), 4);
    // Indexed again: the same rows, none twice.
    index(&[&rec], &clean, "rick-k");
    assert_eq!(python(&["counts", clean.to_str().unwrap()]), expected);

    // Killed after the first recording is in: whatever is there is whole.
    let lake = tmp.path().join("lake");
    let mut child = bin()
        .args(["index", "--jobs", "1", "--vehicle", "rick-k", "--out"])
        .arg(&lake)
        .arg(&rec)
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    while !parts_of(&lake.join("derived"))
        .iter()
        .any(|p| p.starts_with("recordings/"))
    {
        assert!(t0.elapsed().as_secs() < 120, "no recording indexed");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let partial = python(&["counts", lake.to_str().unwrap()]);
    let partial = partial.as_array().unwrap();
    assert!(!partial.is_empty() && partial.len() < 4, "{partial:?}");
    for r in partial {
        assert!(
            expected.as_array().unwrap().contains(r),
            "a whole recording: {r}"
        );
    }
    // A part of a recording whose `recordings` row never came (killed between its puts),
    // and a staging file of a put cut short: neither counts, the staging file goes.
    let day = lake.join("derived/microtrips/vehicle=rick-k/date=2026-12-16");
    let first = std::fs::read_dir(&day)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .path();
    let orphan = day.join("demo-s0009-001.parquet");
    orphan_copy(&first, &orphan);
    std::fs::write(day.join("demo-s0009-001.parquet#4"), b"PAR1 cut short").unwrap();
    let s = summary(lake.to_str().unwrap(), &[]);
    let trips: u64 = partial
        .iter()
        .map(|r| r["recorded_microtrips"].as_u64().unwrap())
        .sum();
    assert_eq!(
        s["microtrips"].as_u64().unwrap(),
        trips,
        "the orphan part is not counted"
    );
    std::fs::remove_file(&orphan).unwrap();
    // Run again: the lake is the clean one, every part once, no staging file left.
    let o = roadlog_ok([
        "index",
        "--vehicle",
        "rick-k",
        "--out",
        lake.to_str().unwrap(),
        rec.to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("removed 1 staging file"));
    assert_eq!(python(&["counts", lake.to_str().unwrap()]), expected);
    assert_eq!(parts_of(&lake), parts_of(&clean));
}
