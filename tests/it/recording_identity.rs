//! One recording, one identity (issue 30): recordings are told apart by the `recording_id`
//! every file of a session carries, never by a file's name or session number. In each case
//! `analyze`, `fleet summary --json` (over a real SeaweedFS bucket and a local lake) and
//! every SQL statement of README.md and docs/fleet-lake.md (run by DuckDB from the docs
//! themselves) give the same recordings, days, km, class shares and micro-trip counts.

use crate::common;
use common::s3::{self, SeaweedFs};
use common::{bin, mcaps, orphan_copy, output_text, recording_id, roadlog_ok};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A demo of `minutes` (drive only) into `dir` with this seed and start: its one file.
fn demo(dir: &Path, seed: u64, start: u64, minutes: u32, extra: &[&str]) -> Vec<PathBuf> {
    let o = bin()
        .args([
            "demo",
            "--speedup",
            "max",
            "--quiet",
            "--no-live",
            "--parts",
            "drive",
        ])
        .args(["--duration", &format!("{minutes}m")])
        .args(["--seed", &seed.to_string()])
        .args(["--start-unix-s", &start.to_string()])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    mcaps(dir)
}

/// `analyze FILES --json`, and what it warned.
fn analyze(files: &[&Path]) -> (Value, String) {
    let o = bin()
        .arg("analyze")
        .args(files)
        .arg("--json")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", output_text(&o));
    (
        serde_json::from_slice(&o.stdout).unwrap(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn trips(r: &Value) -> Vec<Value> {
    r["drive_cycle"]["microtrips"]
        .as_array()
        .cloned()
        .unwrap_or_default()
}

fn km(r: &Value) -> f64 {
    r["drive_cycle"]["distance_km"].as_f64().unwrap()
}

fn near(a: f64, b: f64, rel: f64, what: &str) {
    assert!(
        (a - b).abs() <= rel * a.abs().max(b.abs()).max(1e-9),
        "{what}: {a} vs {b}"
    );
}

/// `fleet summary LAKE --json` (`extra`: the S3 options).
fn summary(lake: &str, extra: &[&str]) -> Value {
    let mut c = bin();
    c.args(["fleet", "summary", lake, "--json"]).args(extra);
    let o = c.output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", output_text(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Every SQL statement of README.md and docs/fleet-lake.md, run by DuckDB over the lake
/// (`s3`: endpoint and key file of a bucket).
pub(crate) fn docs_sql(lake: &str, s3: Option<(&str, &Path)>) -> Vec<Value> {
    let root = env!("CARGO_MANIFEST_DIR");
    let mut c = Command::new("python3");
    c.arg(format!("{root}/tests/py/docs_sql.py")).arg(lake);
    if let Some((endpoint, keys)) = s3 {
        c.arg("--s3").arg(endpoint).arg(keys);
    }
    c.arg(format!("{root}/README.md"))
        .arg(format!("{root}/docs/fleet-lake.md"));
    let o = c.output().unwrap();
    assert!(o.status.success(), "docs_sql.py: {}", output_text(&o));
    serde_json::from_slice::<Value>(&o.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

/// Each docs statement's rows against the fleet summary: class shares, daily distance
/// percentiles, and the accepted coast-down sets; every statement is one of these.
fn docs_sql_agrees(rows: &[Value], s: &Value, what: &str) {
    let mut checked = 0;
    for q in rows {
        let cols: Vec<&str> = q["columns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap())
            .collect();
        let data = q["rows"].as_array().unwrap();
        let w = format!("{what}: {} `{}`", q["file"], q["sql"]);
        if cols == ["class", "share"] {
            let shares = s["class_shares"].as_object().unwrap();
            assert_eq!(data.len(), shares.len(), "{w}");
            for r in data {
                let c = r[0].as_str().unwrap();
                near(
                    r[1].as_f64().unwrap(),
                    shares[c].as_f64().unwrap(),
                    1e-9,
                    &w,
                );
            }
        } else if cols.iter().all(|c| c.ends_with("_daily_km")) {
            for (k, c) in cols.iter().enumerate() {
                let p = c.split('_').next().unwrap();
                let want = s["daily_distance_km"][p].as_f64().unwrap();
                near(data[0][k].as_f64().unwrap(), want, 1e-9, &w);
            }
        } else if cols == ["speed_from_kmh", "accel_from_mps2", "share"] {
            // The fleet's SAFD: shares of the driving time, summing to 1 (none when nothing
            // drove).
            let total: f64 = data.iter().map(|r| r[2].as_f64().unwrap()).sum();
            let drove = s["distance_km"].as_f64().unwrap_or(0.0) > 0.0;
            assert!(
                !drove || (total - 1.0).abs() < 1e-9,
                "{w}: shares sum to {total}"
            );
            assert!(
                data.iter().all(|r| r[0].as_f64().is_some_and(|v| v >= 0.0)),
                "{w}: every cell has its lower speed"
            );
        } else if cols.contains(&"crr") {
            let accepted: u64 = s["vehicles"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v["coastdown_sets"].as_u64().unwrap())
                .sum();
            assert_eq!(data.len() as u64, accepted, "{w}");
        } else {
            panic!("{w}: a statement the test does not know how to check");
        }
        checked += 1;
    }
    // The README's class shares, fleet-lake.md's three queries and its fleet SAFD.
    assert!(checked >= 5, "{what}: {checked} statements");
}

fn fleet_totals(s: &Value) -> (u64, u64, f64, u64) {
    let v = &s["vehicles"][0];
    (
        v["recordings"].as_u64().unwrap(),
        v["days"].as_u64().unwrap(),
        v["distance_km"].as_f64().unwrap(),
        v["microtrips"].as_u64().unwrap(),
    )
}

/// A micro-trip part copied under another recording id that has no `recordings` row: what a
/// killed `index` can leave. No number may change.
fn add_orphan(lake: &Path) {
    let part = std::fs::read_dir(lake.join("derived/microtrips"))
        .unwrap()
        .flatten()
        .flat_map(|v| std::fs::read_dir(v.path()).unwrap().flatten())
        .flat_map(|d| std::fs::read_dir(d.path()).unwrap().flatten())
        .map(|e| e.path())
        .next()
        .unwrap();
    orphan_copy(&part, &part.with_file_name("0000-orphan.parquet"));
}

#[test]
fn recordings_that_share_a_file_name_are_never_conflated_in_analyze_the_lake_or_the_sql() {
    let tmp = tempfile::tempdir().unwrap();
    let t = tmp.path();
    // Day A, day B (a day later), and the same day as A after the box's folder was wiped:
    // three different recordings, all called demo-s0001-001.mcap.
    let a = demo(&t.join("dayA"), 5, 1_795_000_000, 10, &[]);
    let b = demo(&t.join("dayB"), 6, 1_795_100_000, 10, &[]);
    let w = demo(&t.join("wiped"), 7, 1_795_003_600, 10, &[]);
    for f in [&a, &b, &w] {
        assert_eq!(f.len(), 1);
        assert!(f[0].ends_with("demo-s0001-001.mcap"), "{f:?}");
    }
    let (a, b, w) = (&a[0], &b[0], &w[0]);
    assert_ne!(recording_id(a), recording_id(w));
    let alone: Vec<Value> = [a, b, w].iter().map(|f| analyze(&[f]).0).collect();
    let (all, warned) = analyze(&[a, b, w]);
    assert!(!warned.contains("given twice"), "{warned}");
    let n: usize = alone.iter().map(|r| trips(r).len()).sum();
    let total_km: f64 = alone.iter().map(km).sum();
    assert_eq!(trips(&all).len(), n);
    near(km(&all), total_km, 1e-9, "analyze of the three");
    // The same file twice, and a copy of its bytes under another name: read once.
    let copy = t.join("copy-of-dayA.mcap");
    std::fs::copy(a, &copy).unwrap();
    let (once, warned) = analyze(&[a, a, &copy]);
    assert_eq!(warned.matches("given twice").count(), 2, "{warned}");
    near(km(&once), km(&alone[0]), 1e-12, "a file given three times");

    // Uploaded by one vehicle into a real bucket: the uploader's parts, and `index` of the
    // raw objects into a local lake.
    let mut weed = SeaweedFs::start(&t.join("weed"));
    let cfg = s3::upload_config(t, &weed.endpoint(), "");
    for d in ["dayA", "dayB", "wiped"] {
        let o = s3::upload(&cfg, &[&t.join(d)]);
        assert!(o.status.success(), "{}", output_text(&o));
    }
    let raw = weed.objects("study/raw/").0;
    assert_eq!(raw.len(), 3, "three raw objects, none overwritten: {raw:?}");
    let keys = t.join("s3.key");
    let s3_args = [
        "--endpoint",
        &weed.endpoint(),
        "--credentials",
        keys.to_str().unwrap(),
    ];
    let from_box = summary("s3://fleet/study", &s3_args);
    let lake = t.join("lake");
    let o = bin()
        .args(["index", "s3://fleet/study/raw", "--out"])
        .arg(&lake)
        .args(s3_args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    let local = summary(lake.to_str().unwrap(), &[]);
    for (s, what) in [(&from_box, "the uploader's parts"), (&local, "index")] {
        let (recs, days, dist, mt) = fleet_totals(s);
        assert_eq!((recs, days), (3, 2), "{what}: {s}");
        near(dist, total_km, 1e-9, what);
        assert_eq!(mt as usize, n, "{what}");
    }
    let endpoint = weed.endpoint();
    docs_sql_agrees(
        &docs_sql("s3://fleet/study", Some((&endpoint, &keys))),
        &from_box,
        "bucket",
    );
    docs_sql_agrees(&docs_sql(lake.to_str().unwrap(), None), &local, "lake");
    // An orphan part changes nothing, in the tool or in the docs' SQL.
    add_orphan(&lake);
    let again = summary(lake.to_str().unwrap(), &[]);
    assert_eq!(fleet_totals(&again), fleet_totals(&local));
    assert_eq!(again["class_shares"], local["class_shares"]);
    docs_sql_agrees(&docs_sql(lake.to_str().unwrap(), None), &local, "orphan");
    weed.kill();
}

#[test]
fn recordings_that_overlap_in_time_are_analysed_apart_and_reported() {
    let tmp = tempfile::tempdir().unwrap();
    let files: Vec<PathBuf> = (1..=3)
        .flat_map(|seed| {
            demo(
                &tmp.path().join(format!("rec{seed}")),
                seed,
                1_795_000_000 + 60 * seed,
                6,
                &[],
            )
        })
        .collect();
    let alone: Vec<Value> = files.iter().map(|f| analyze(&[f]).0).collect();
    let refs: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    let (all, warned) = analyze(&refs);
    let n: usize = alone.iter().map(|r| trips(r).len()).sum();
    assert_eq!(trips(&all).len(), n, "{warned}");
    near(
        km(&all),
        alone.iter().map(km).sum(),
        1e-9,
        "overlapping demos",
    );
    assert_eq!(
        warned.matches("overlap in time").count(),
        3,
        "each pair named: {warned}"
    );
    // In the lake of one vehicle: three recordings, nothing merged or dropped.
    let lake = tmp.path().join("lake");
    let mut c = bin();
    c.args(["index", "--vehicle", "rick-09", "--out"])
        .arg(&lake);
    let o = c.args(&files).output().unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    let s = summary(lake.to_str().unwrap(), &[]);
    let (recs, days, dist, mt) = fleet_totals(&s);
    assert_eq!((recs, days, mt as usize), (3, 1, n), "{s}");
    near(dist, km(&all), 1e-9, "the lake of overlapping recordings");
    docs_sql_agrees(&docs_sql(lake.to_str().unwrap(), None), &s, "overlaps");
    // The drive cycle exported from them is the three recordings' micro-trips.
    let csv = tmp.path().join("cycle.csv");
    let o = bin()
        .arg("export")
        .args(&files)
        .args(["--format", "cycle-csv", "--out"])
        .arg(&csv)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    let each: usize = files
        .iter()
        .map(|f| {
            let c = tmp.path().join("one.csv");
            roadlog_ok([
                "export".as_ref(),
                f.as_os_str(),
                "--format".as_ref(),
                "cycle-csv".as_ref(),
                "--out".as_ref(),
                c.as_os_str(),
            ]);
            std::fs::read_to_string(&c).unwrap().lines().count() - 1
        })
        .sum();
    assert_eq!(rows, each);
}

/// (count, Σ duration, Σ distance, trace rows) of the lake's micro-trips, by DuckDB.
fn lake_trips(lake: &Path) -> (u64, f64, f64, u64) {
    let q = format!(
        "import duckdb, json; d='{}/derived'; r=lambda t: f\"read_parquet('{{d}}/{{t}}/*/*/*.parquet', hive_partitioning=true)\"; \
         m=duckdb.sql(f'SELECT count(*), sum(duration_s), sum(distance_m) FROM {{r(\"microtrips\")}}').fetchone(); \
         t=duckdb.sql(f'SELECT count(*) FROM {{r(\"trace_1hz\")}}').fetchone(); print(json.dumps(list(m)+list(t)))",
        lake.display()
    );
    let o = Command::new("python3").args(["-c", &q]).output().unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    let v: Vec<f64> = serde_json::from_slice(&o.stdout).unwrap();
    (v[0] as u64, v[1], v[2], v[3] as u64)
}

#[test]
fn a_session_rotated_every_5_minutes_is_one_session_in_analyze_and_the_lake() {
    let tmp = tempfile::tempdir().unwrap();
    let one = demo(&tmp.path().join("one"), 5, 1_795_000_000, 20, &[]);
    let rotated = demo(
        &tmp.path().join("rotated"),
        5,
        1_795_000_000,
        20,
        &["--max-file-minutes", "5"],
    );
    assert!(rotated.len() >= 4, "{rotated:?}");
    let (whole, _) = analyze(&[&one[0]]);
    let refs: Vec<&Path> = rotated.iter().map(|f| f.as_path()).collect();
    let (split, warned) = analyze(&refs);
    assert!(!warned.contains("overlap"), "{warned}");
    // A folder stands for its files, in `analyze` and in `cycle build`.
    let folder = tmp.path().join("rotated");
    assert_eq!(analyze(&[&folder]).0, split);
    let out = tmp.path().join("cycle");
    let o = bin()
        .args(["cycle", "build"])
        .arg(&folder)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", output_text(&o));
    let cycle: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cycle.json")).unwrap()).unwrap();
    assert_eq!(cycle["sessions"], 1, "one recording");
    assert_eq!(cycle["offered_microtrips"].as_u64().unwrap() as usize, {
        trips(&split)
            .iter()
            .filter(|t| t["coastdown"] == false)
            .count()
    });
    let (wt, st) = (trips(&whole), trips(&split));
    assert_eq!(wt.len(), st.len());
    for (a, b) in wt.iter().zip(&st) {
        for k in ["duration_s", "distance_m"] {
            near(a[k].as_f64().unwrap(), b[k].as_f64().unwrap(), 1e-3, k);
        }
    }
    // In the lake: the rotated session is one recording with every micro-trip whole.
    let dur: f64 = wt.iter().map(|t| t["duration_s"].as_f64().unwrap()).sum();
    let dist: f64 = wt.iter().map(|t| t["distance_m"].as_f64().unwrap()).sum();
    let mut traces = vec![];
    for (name, dir) in [("one", "one"), ("rotated", "rotated")] {
        let lake = tmp.path().join(format!("lake-{name}"));
        let o = bin()
            .args(["index", "--vehicle", "rick-05", "--out"])
            .arg(&lake)
            .arg(tmp.path().join(dir))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", output_text(&o));
        let (n, d, x, trace) = lake_trips(&lake);
        assert_eq!(n as usize, wt.len(), "{name}");
        near(d, dur, 1e-3, &format!("{name} Σ duration"));
        near(x, dist, 1e-3, &format!("{name} Σ distance"));
        let s = summary(lake.to_str().unwrap(), &[]);
        assert_eq!(fleet_totals(&s).0, 1, "{name}: one recording");
        docs_sql_agrees(&docs_sql(lake.to_str().unwrap(), None), &s, name);
        traces.push(trace);
    }
    assert_eq!(
        traces[0], traces[1],
        "no seam in the 1 Hz trace at rotations"
    );
}
