//! `roadlog lake compact`: one day's parts of every vehicle in a few large files, and the
//! figures of `fleet summary`, `cycle build`, DuckDB and Spark the same before and after —
//! in a folder and in a real S3 server (SeaweedFS), stopped at every one of its steps and run
//! again (nothing lost, nothing twice), and as the Spark SQL job run by `spark-submit`.

use crate::common;
use crate::lake::{DAY1, index, parts_of, python, same_as_summary, summary};
use common::numbers::same_json;
use common::{bin, roadlog_ok};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The first day of the small lake (three recordings of two vehicles) and the second (one).
const DAY: &str = "2026-12-16";

/// A lake of two vehicles: rick-a twice and rick-b once on [`DAY`], rick-a the next day.
fn small_lake(dir: &Path) -> PathBuf {
    let lake = dir.join("lake");
    for (vehicle, seed, day) in [
        ("rick-a", 1, 0),
        ("rick-a", 2, 0),
        ("rick-b", 3, 0),
        ("rick-a", 4, 1),
    ] {
        let rec = dir.join(format!("rec-{seed}"));
        common::fleet_demo(&rec, seed, DAY1 + day * 86_400 + seed * 3600, "6m", "drive");
        index(&[&rec], &lake, vehicle);
    }
    lake
}

fn compact(lake: &str, env: Option<u64>) -> std::process::Output {
    let mut c = bin();
    c.args(["lake", "compact", lake, "--date", DAY, "--json"]);
    if let Some(n) = env {
        c.env("ROADLOG_COMPACT_ABORT_AFTER", n.to_string());
    }
    c.output().unwrap()
}

fn landing_of_day(lake: &Path) -> Vec<String> {
    parts_of(&lake.join("derived"))
        .into_iter()
        .filter(|p| p.contains(&format!("date={DAY}")))
        .collect()
}

fn generations(lake: &Path) -> Vec<String> {
    let mut g: Vec<String> = parts_of(&lake.join("compacted"))
        .into_iter()
        .filter(|p| p.ends_with(".parquet"))
        .filter_map(|p| {
            Some(
                p.split("generation=")
                    .nth(1)?
                    .split('/')
                    .next()?
                    .to_string(),
            )
        })
        .collect();
    g.sort();
    g.dedup();
    g
}

fn cycle(lake: &Path, out: &Path) -> String {
    roadlog_ok([
        Path::new("cycle"),
        Path::new("build"),
        lake,
        Path::new("--out"),
        out,
    ]);
    std::fs::read_to_string(out.join("cycle.csv")).unwrap()
}

/// Each SQL statement of README.md and docs/fleet-lake.md over the lake (DuckDB): its rows,
/// in an order of their own (ties of an ORDER BY may come either way).
fn docs_sql(lake: &str) -> Value {
    let mut out = vec![];
    for st in crate::recording_identity::docs_sql(lake, None) {
        let mut rows = st["rows"].as_array().unwrap().clone();
        rows.sort_by_key(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|v| match v.as_f64() {
                    Some(x) => format!("{x:.6e}"),
                    None => v.to_string(),
                })
                .collect::<Vec<_>>()
        });
        out.push(serde_json::json!({"sql": st["sql"], "rows": rows}));
    }
    Value::Array(out)
}

fn copy_dir(from: &Path, to: &Path) {
    let st = std::process::Command::new("cp")
        .arg("-a")
        .arg(from)
        .arg(to)
        .status()
        .unwrap();
    assert!(st.success());
}

#[test]
fn a_compacted_day_reads_the_same_in_roadlog_and_duckdb_and_its_parts_are_gone() {
    let tmp = tempfile::tempdir().unwrap();
    let lake = small_lake(tmp.path());
    let l = lake.to_str().unwrap();
    let before = summary(l, &[]);
    let cycle_before = cycle(&lake, &tmp.path().join("c0"));
    let sql_before = docs_sql(l);
    let o = compact(l, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let done: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(done[0]["recordings"], 3, "{done}");
    assert!(
        landing_of_day(&lake).is_empty(),
        "{:?}",
        landing_of_day(&lake)
    );
    assert_eq!(generations(&lake).len(), 1);
    let files = parts_of(&lake.join("compacted"));
    assert!(
        files.iter().any(|p| p.starts_with("recordings/")),
        "{files:?}"
    );
    // The other day is untouched.
    assert!(
        parts_of(&lake.join("derived"))
            .iter()
            .any(|p| p.contains("date=2026-12-17"))
    );
    let after = summary(l, &[]);
    same_json(&before, &after, "summary");
    assert_eq!(
        cycle(&lake, &tmp.path().join("c1")),
        cycle_before,
        "the cycle"
    );
    same_as_summary("duckdb, compacted", &python(&["duckdb", l]), &after);
    same_json(&sql_before, &docs_sql(l), "the docs' SQL");
    // Again: nothing to do.
    let o = compact(l, None);
    let again: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(again[0]["generation"].is_null(), "{again}");
    // A recording of the day indexed again after the compaction: its new parts count (the
    // landing zone wins), once; the next compaction takes them.
    index(&[&tmp.path().join("rec-2")], &lake, "rick-a");
    same_json(&before, &summary(l, &[]), "re-indexed");
    assert_eq!(python(&["counts", l]).as_array().unwrap().len(), 4);
    assert!(compact(l, None).status.success());
    same_json(&before, &summary(l, &[]), "compacted again");
    assert_eq!(generations(&lake).len(), 1, "the older generation is gone");
    assert!(landing_of_day(&lake).is_empty());
}

#[test]
fn a_compaction_stopped_at_any_step_then_run_again_loses_and_duplicates_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let clean = small_lake(tmp.path());
    let before = summary(clean.to_str().unwrap(), &[]);
    let counts = python(&["counts", clean.to_str().unwrap()]);
    let mut stopped = 0;
    for n in 1.. {
        let lake = tmp.path().join(format!("lake-{n}"));
        copy_dir(&clean, &lake);
        let l = lake.to_str().unwrap();
        let o = compact(l, Some(n));
        if o.status.success() {
            break;
        }
        stopped += 1;
        // Stopped at step n: the lake reads as before it, or as after it.
        same_json(&before, &summary(l, &[]), &format!("stopped after {n}"));
        assert_eq!(python(&["counts", l]), counts, "stopped after {n}");
        let o = compact(l, None);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        same_json(&before, &summary(l, &[]), &format!("run again after {n}"));
        assert_eq!(python(&["counts", l]), counts, "run again after {n}");
        assert!(landing_of_day(&lake).is_empty(), "after {n}");
        assert_eq!(generations(&lake).len(), 1, "after {n}");
        std::fs::remove_dir_all(&lake).unwrap();
    }
    // A file of each table with rows, then three recordings' eight parts.
    assert!(stopped > 3 * 8, "{stopped} steps");
}

#[test]
fn the_spark_job_compacts_as_roadlog_does_and_fleet_summary_reads_its_files() {
    let tmp = tempfile::tempdir().unwrap();
    let lake = small_lake(tmp.path());
    let l = lake.to_str().unwrap();
    let before = summary(l, &[]);
    let job = tmp.path().join("compact.py");
    std::fs::write(&job, roadlog_ok(["lake", "spark-job"]).stdout).unwrap();
    let o = std::process::Command::new("spark-submit")
        .args(["--master", "local[2]", "--conf", "spark.ui.enabled=false"])
        .args([
            "--conf",
            "spark.driver.bindAddress=127.0.0.1",
            "--conf",
            "spark.driver.host=127.0.0.1",
        ])
        .arg(&job)
        .args([l, DAY])
        .output()
        .expect("spark-submit (pip install pyspark)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        landing_of_day(&lake).is_empty(),
        "{:?}",
        landing_of_day(&lake)
    );
    assert_eq!(generations(&lake).len(), 1);
    let after = summary(l, &[]);
    same_json(&before, &after, "summary of Spark's files");
    same_as_summary("duckdb over Spark's files", &python(&["duckdb", l]), &after);
    // roadlog takes a day Spark compacted (a recording indexed again, a new generation).
    index(&[&tmp.path().join("rec-1")], &lake, "rick-a");
    let o = compact(l, None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_json(&before, &summary(l, &[]), "roadlog over Spark's generation");
    assert_eq!(generations(&lake).len(), 1);
    let left: Vec<String> = parts_of(&lake.join("compacted"))
        .into_iter()
        .filter(|p| p.ends_with(".crc") && !p.contains(&generations(&lake)[0]))
        .collect();
    assert!(
        left.is_empty(),
        "Spark's checksum files go with its files: {left:?}"
    );
}

#[test]
fn a_compaction_in_a_bucket_stopped_and_run_again_gives_the_same_figures() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::s3::SeaweedFs::start(&tmp.path().join("weed"));
    let cfg = common::s3::upload_config(tmp.path(), &s.endpoint(), "");
    let c = cfg.to_str().unwrap();
    let local = small_lake(tmp.path());
    let url = "s3://fleet/lake";
    for (i, rec) in [(1, "rick-a"), (2, "rick-a"), (3, "rick-b"), (4, "rick-a")] {
        let r = tmp.path().join(format!("rec-{i}"));
        roadlog_ok([
            "index",
            r.to_str().unwrap(),
            "--out",
            url,
            "--vehicle",
            rec,
            "--s3-config",
            c,
        ]);
    }
    let before = summary(local.to_str().unwrap(), &[]);
    same_json(&before, &summary(url, &["--s3-config", c]), "the bucket");
    let run = |abort: Option<u64>| {
        let mut cmd = bin();
        cmd.args(["lake", "compact", url, "--date", DAY, "--s3-config", c]);
        if let Some(n) = abort {
            cmd.env("ROADLOG_COMPACT_ABORT_AFTER", n.to_string());
        }
        cmd.output().unwrap()
    };
    // Stopped among its puts, then among its removals: the same figures each time.
    for n in [3, 7 + 5] {
        assert!(!run(Some(n)).status.success());
        same_json(
            &before,
            &summary(url, &["--s3-config", c]),
            &format!("stopped after {n}"),
        );
    }
    let o = run(None);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_json(
        &before,
        &summary(url, &["--s3-config", c]),
        "compacted in the bucket",
    );
    let (objects, open) = s.objects("lake/");
    assert_eq!(open, 0, "no multipart upload left open");
    let keys: Vec<&str> = objects.iter().filter_map(|o| o["key"].as_str()).collect();
    assert!(
        !keys
            .iter()
            .any(|k| k.contains("derived/") && k.contains(&format!("date={DAY}"))),
        "{keys:?}"
    );
    let gens: std::collections::BTreeSet<&str> = keys
        .iter()
        .filter_map(|k| k.split("generation=").nth(1)?.split('/').next())
        .collect();
    assert_eq!(gens.len(), 1, "{keys:?}");
}

#[test]
fn the_scale_benchmark_runs_short_and_its_figures_are_the_same_after_compaction() {
    use common::lake_scale::{measure, seed_lake, subset, synthesise};
    let tmp = tempfile::tempdir().unwrap();
    let seed = seed_lake(tmp.path(), 2, "4m");
    let base = tmp.path().join("base");
    let (parts, bytes) = synthesise(&seed, &base, 4, 3);
    assert_eq!(parts, 4 * 3 * 8, "{parts} parts");
    assert!(bytes > 0);
    let lake = tmp.path().join("lake-3");
    subset(&base, &lake, 3);
    let m = measure("folder", lake.to_str().unwrap(), 3, 3, None);
    assert_eq!(m.before.objects, 3 * 3 * 4, "{m:?}");
    assert_eq!(m.after.objects, 3 * 4, "one file per table and day: {m:?}");
    assert!(m.after.bytes > 0 && m.before.summary_kib > 0 && m.compact_kib > 0);
    same_json(&m.before.summary, &m.after.summary, "summary");
    assert_eq!(m.before.summary["vehicles"].as_array().unwrap().len(), 3);
    let (a, b) = (m.before.query_rows.unwrap(), m.after.query_rows.unwrap());
    same_json(&a, &b, "year query");
}
