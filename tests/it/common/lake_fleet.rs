//! A simulated fleet through the real path, for `cargo bench --bench lake` and its short
//! version in tests/it/lake.rs: vehicles recorded by the demo (a seed and traffic mix each),
//! uploaded into SeaweedFS by `roadlog upload` (the daemon's uploader), indexed from the
//! bucket, then `fleet summary` and `cycle build` over the bucket — each step timed, with
//! the peak memory of the command.

use super::s3::{BUCKET, KEY_ID, SECRET, SeaweedFs};
use std::path::Path;
use std::time::Instant;

/// 2026-12-16 06:00 UTC.
const DAY1: u64 = 1_797_400_800;
const MIXES: [&str; 4] = [
    "0.6,0.3,0.1,0",
    "0.25,0.25,0.25,0.25",
    "0.1,0.2,0.3,0.4",
    "0.2,0.5,0.2,0.1",
];

/// What one fleet size cost.
#[derive(Debug, Clone, Default)]
pub struct Stage {
    pub vehicles: usize,
    pub vehicle_days: u64,
    pub recordings: u64,
    pub recording_hours: f64,
    pub raw_objects: usize,
    pub raw_bytes: u64,
    pub derived_objects: usize,
    pub derived_bytes: u64,
    /// `index` of the vehicles added in this stage: seconds, recordings, peak KiB.
    pub index_s: f64,
    pub indexed: u64,
    pub indexed_hours: f64,
    pub index_peak_kib: u64,
    pub summary_s: f64,
    pub summary_peak_kib: u64,
    pub cycle_s: f64,
    pub cycle_peak_kib: u64,
}

/// (objects, bytes) under `prefix` in the bucket (boto3 listing).
pub fn usage(endpoint: &str, prefix: &str) -> (usize, u64) {
    let py = format!(
        "import boto3\n\
         c = boto3.client('s3', endpoint_url='{endpoint}', aws_access_key_id='{KEY_ID}', \
         aws_secret_access_key='{SECRET}', region_name='us-east-1')\n\
         n = b = 0\n\
         for page in c.get_paginator('list_objects_v2').paginate(Bucket='{BUCKET}', Prefix='{prefix}'):\n\
         \x20   for o in page.get('Contents', []):\n\
         \x20       n += 1; b += o['Size']\n\
         print(n, b)\n"
    );
    let o = std::process::Command::new("python3")
        .args(["-c", &py])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let t = String::from_utf8_lossy(&o.stdout);
    let mut it = t.split_whitespace();
    (
        it.next().unwrap().parse().unwrap(),
        it.next().unwrap().parse().unwrap(),
    )
}

/// Run `roadlog ARGS` for its peak memory and wall time; stdout returned.
pub fn timed<S: AsRef<std::ffi::OsStr> + std::fmt::Debug>(args: &[S]) -> (f64, u64, String) {
    let t0 = Instant::now();
    let out = super::bin()
        .args(args)
        .env("ROADLOG_PRINT_PEAK_RSS", "1")
        .output()
        .unwrap();
    let s = t0.elapsed().as_secs_f64();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "roadlog {args:?}: {err}");
    let rss = err
        .lines()
        .find_map(|l| l.strip_prefix("peak_rss_kib "))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    (s, rss, String::from_utf8_lossy(&out.stdout).into_owned())
}

fn vehicle_name(i: usize) -> String {
    format!("v{i:03}")
}

/// Record and upload vehicles `from..to` (one vehicle-day each, `demo` arguments `extra`).
fn add_vehicles(dir: &Path, endpoint: &str, from: usize, to: usize, extra: &[&str]) {
    let key = dir.join("s3.key");
    std::fs::write(
        &key,
        format!("access_key_id = {KEY_ID}\nsecret_access_key = {SECRET}\n"),
    )
    .unwrap();
    for i in from..to {
        let v = dir.join(vehicle_name(i));
        let rec = v.join("rec");
        let day = DAY1 + (i as u64 % 7) * 86_400;
        let st = super::bin()
            .args(["demo", "--speedup", "max", "--quiet", "--no-live", "--out"])
            .arg(&rec)
            .args(["--seed", &(1000 + i).to_string()])
            .args(["--start-unix-s", &day.to_string()])
            .args(["--traffic-mix", MIXES[i % MIXES.len()]])
            .args(extra)
            .output()
            .unwrap();
        super::assert_success(&st);
        let cfg = v.join("roadlog.toml");
        std::fs::write(
            &cfg,
            format!(
                "[recorder]\ndir = \"rec\"\n\n[upload]\nendpoint = \"{endpoint}\"\n\
                 bucket = \"{BUCKET}\"\nprefix = \"bench\"\nvehicle_id = \"{}\"\n\
                 credentials_file = \"{}\"\ndelete_after_upload = true\nderived_tables = false\n",
                vehicle_name(i),
                key.display()
            ),
        )
        .unwrap();
        let out = super::bin()
            .args(["upload", "--config"])
            .arg(&cfg)
            .arg(&rec)
            .output()
            .unwrap();
        super::assert_success(&out);
    }
}

/// Grow the fleet through `sizes` (vehicles, ascending) and measure each stage.
pub fn run(dir: &Path, s: &SeaweedFs, sizes: &[usize], demo_args: &[&str]) -> Vec<Stage> {
    let endpoint = s.endpoint();
    let cfg = dir.join("lake.toml");
    let key = dir.join("s3.key");
    let mut out = vec![];
    let mut have = 0;
    for &n in sizes {
        add_vehicles(dir, &endpoint, have, n, demo_args);
        let s3 = |v: &mut Vec<String>| {
            v.extend(["--endpoint".into(), endpoint.clone()]);
            v.extend(["--credentials".into(), key.display().to_string()]);
        };
        let _ = &cfg;
        // Index the new vehicles' raw objects from the bucket.
        let mut idx = vec!["index".to_string()];
        for i in have..n {
            idx.push(format!(
                "s3://{BUCKET}/bench/raw/vehicle={}/",
                vehicle_name(i)
            ));
        }
        idx.extend([
            "--out".into(),
            format!("s3://{BUCKET}/bench"),
            "--json".into(),
        ]);
        s3(&mut idx);
        let (index_s, index_peak_kib, idx_out) = timed(&idx);
        let indexed: serde_json::Value = serde_json::from_str(&idx_out).unwrap();
        let mut sum = vec![
            "fleet".into(),
            "summary".into(),
            format!("s3://{BUCKET}/bench/derived"),
            "--json".into(),
        ];
        s3(&mut sum);
        let (summary_s, summary_peak_kib, sum_out) = timed(&sum);
        let f: serde_json::Value = serde_json::from_str(&sum_out).unwrap();
        let mut cyc = vec![
            "cycle".into(),
            "build".into(),
            format!("s3://{BUCKET}/bench/derived"),
            "--out".into(),
            dir.join(format!("cycle-{n}")).display().to_string(),
            "--duration".into(),
            "79m".into(),
        ];
        s3(&mut cyc);
        let (cycle_s, cycle_peak_kib, _) = timed(&cyc);
        let (raw_objects, raw_bytes) = usage(&endpoint, "bench/raw/");
        let (derived_objects, derived_bytes) = usage(&endpoint, "bench/derived/");
        let new_hours: f64 = f["vehicles"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|v| {
                let name = v["vehicle"].as_str().unwrap();
                (have..n).any(|i| vehicle_name(i) == name)
            })
            .map(|v| v["hours"].as_f64().unwrap())
            .sum();
        out.push(Stage {
            vehicles: f["vehicles"].as_array().unwrap().len(),
            vehicle_days: f["vehicle_days"].as_u64().unwrap(),
            recordings: f["recordings"].as_u64().unwrap(),
            recording_hours: f["hours"].as_f64().unwrap(),
            raw_objects,
            raw_bytes,
            derived_objects,
            derived_bytes,
            index_s,
            indexed: indexed.as_array().unwrap().len() as u64,
            indexed_hours: new_hours,
            index_peak_kib,
            summary_s,
            summary_peak_kib,
            cycle_s,
            cycle_peak_kib,
        });
        have = n;
    }
    out
}

/// The stages as a table.
pub fn print(stages: &[Stage]) {
    println!(
        "{:>8} {:>6} {:>6} {:>8} {:>9} {:>9} {:>9} {:>7} {:>11} {:>9} {:>10} {:>9} {:>10} {:>9} {:>10}",
        "vehicles",
        "v-days",
        "files",
        "objects",
        "raw GB",
        "derivedMB",
        "ratio",
        "hours",
        "index s/h",
        "index MB",
        "summary s",
        "summ. MB",
        "cycle s",
        "cycle MB",
        "objects/s"
    );
    for s in stages {
        let mb = |k: u64| k as f64 / 1024.0;
        println!(
            "{:>8} {:>6} {:>6} {:>8} {:>9.2} {:>9.1} {:>9.4} {:>7.1} {:>11.2} {:>9.1} {:>10.2} {:>9.1} {:>10.2} {:>9.1} {:>10.0}",
            s.vehicles,
            s.vehicle_days,
            s.recordings,
            s.raw_objects + s.derived_objects,
            s.raw_bytes as f64 / 1e9,
            s.derived_bytes as f64 / 1e6,
            s.derived_bytes as f64 / s.raw_bytes.max(1) as f64,
            s.recording_hours,
            s.index_s / s.indexed_hours.max(1e-9),
            mb(s.index_peak_kib),
            s.summary_s,
            mb(s.summary_peak_kib),
            s.cycle_s,
            mb(s.cycle_peak_kib),
            (4 * s.recordings) as f64 / s.summary_s.max(1e-9)
        );
    }
}

/// `index` of the raw objects of the first `n` vehicles, all in one run, into a prefix of
/// its own, for each `n` in `sizes` (after [`run`] uploaded them): (n, objects, raw MB,
/// seconds, peak KiB). The peak is what streaming the objects costs: it should not grow with
/// their number or size.
pub fn index_memory(
    s: &SeaweedFs,
    dir: &Path,
    sizes: &[usize],
) -> Vec<(usize, usize, f64, f64, u64)> {
    let endpoint = s.endpoint();
    let key = dir.join("s3.key");
    sizes
        .iter()
        .map(|&n| {
            let mut idx = vec!["index".to_string()];
            let (mut objects, mut bytes) = (0, 0);
            for i in 0..n {
                let prefix = format!("bench/raw/vehicle={}/", vehicle_name(i));
                let (o, b) = usage(&endpoint, &prefix);
                (objects, bytes) = (objects + o, bytes + b);
                idx.push(format!("s3://{BUCKET}/{prefix}"));
            }
            idx.extend([
                "--out".into(),
                format!("s3://{BUCKET}/again-{n}"),
                "--endpoint".into(),
                endpoint.clone(),
                "--credentials".into(),
                key.display().to_string(),
            ]);
            let (secs, peak, _) = timed(&idx);
            (n, objects, bytes as f64 / 1e6, secs, peak)
        })
        .collect()
}
