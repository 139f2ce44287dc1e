//! The lake at fleet scale, for `cargo bench --bench lake_scale` and its short version in
//! tests/it/lake_compact.rs: a lake of V vehicles × D days synthesised from a seed lake
//! (`tests/py/lake_synth.py`: the seed recordings' real parts, each vehicle-day its own
//! recording), then `fleet summary` and a year-style DuckDB query before and after `lake
//! compact` of every day — objects and bytes read, time, peak memory — in a folder or in
//! SeaweedFS.

use super::s3::{BUCKET, SeaweedFs};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// The tables `fleet summary` reads.
pub const SUMMARY_TABLES: [&str; 4] = ["recordings", "microtrips", "power", "coastdown_sets"];
/// The first synthesised day.
pub const FIRST_DAY: &str = "2026-11-01";

/// A seed lake: `n` demo recordings of `duration` (seeds 11…), indexed.
pub fn seed_lake(dir: &Path, n: u64, duration: &str) -> PathBuf {
    let lake = dir.join("seed-lake");
    for seed in 11..11 + n {
        let rec = dir.join(format!("seed-rec-{seed}"));
        let start = 1_797_400_800 + seed * 3600;
        super::fleet_demo(&rec, seed, start, duration, "drive,coastdown");
        let o = super::bin()
            .args(["index", "--vehicle", "seed", "--out"])
            .arg(&lake)
            .arg(&rec)
            .output()
            .unwrap();
        super::assert_success(&o);
    }
    lake
}

/// `vehicles` × `days` vehicle-days from `seed` into `out`: (parts, bytes).
pub fn synthesise(seed: &Path, out: &Path, vehicles: usize, days: usize) -> (u64, u64) {
    let o = std::process::Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/lake_synth.py"
        ))
        .arg(seed)
        .arg(out)
        .args([
            vehicles.to_string(),
            days.to_string(),
            FIRST_DAY.to_string(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    (v["parts"].as_u64().unwrap(), v["bytes"].as_u64().unwrap())
}

/// The days of the synthesised lake, comma-separated.
pub fn days(n: usize) -> String {
    let first = chrono::NaiveDate::parse_from_str(FIRST_DAY, "%Y-%m-%d").unwrap();
    (0..n)
        .map(|d| {
            (first + chrono::Days::new(d as u64))
                .format("%Y-%m-%d")
                .to_string()
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// What one reading of the lake cost.
#[derive(Debug, Clone, Default)]
pub struct Reading {
    /// Parquet objects of the summary's tables, and their bytes (what it reads).
    pub objects: u64,
    pub bytes: u64,
    pub summary_s: f64,
    pub summary_kib: u64,
    pub summary: Value,
    /// The year-style DuckDB query (local lakes only).
    pub query_s: Option<f64>,
    pub query_kib: Option<u64>,
    pub query_rows: Option<Value>,
}

use super::lake_fleet::timed;

/// The objects and bytes of the summary's tables in a local lake (landing and compacted).
fn local_usage(lake: &Path) -> (u64, u64) {
    let (mut n, mut b) = (0, 0);
    for root in ["derived", "compacted"] {
        for t in SUMMARY_TABLES {
            let mut stack = vec![lake.join(root).join(t)];
            while let Some(d) = stack.pop() {
                let Ok(rd) = std::fs::read_dir(&d) else {
                    continue;
                };
                for e in rd.flatten() {
                    let p = e.path();
                    if p.is_dir() {
                        stack.push(p);
                    } else if p.extension().is_some_and(|x| x == "parquet") {
                        n += 1;
                        b += e.metadata().map_or(0, |m| m.len());
                    }
                }
            }
        }
    }
    (n, b)
}

/// `fleet summary` (and, for a folder, the year query) of `lake`.
pub fn read(lake: &str, s3: Option<(&SeaweedFs, &str)>) -> Reading {
    let mut args = vec!["fleet", "summary", lake, "--json"];
    if let Some((_, cfg)) = s3 {
        args.extend(["--s3-config", cfg]);
    }
    let (summary_s, summary_kib, out) = timed(&args);
    let mut r = Reading {
        summary_s,
        summary_kib,
        summary: serde_json::from_str(&out).unwrap(),
        ..Default::default()
    };
    match s3 {
        Some((s, _)) => {
            let prefix = lake
                .trim_start_matches(&format!("s3://{BUCKET}/"))
                .to_string();
            for root in ["derived", "compacted"] {
                for t in SUMMARY_TABLES {
                    let (o, b) =
                        super::lake_fleet::usage(&s.endpoint(), &format!("{prefix}/{root}/{t}/"));
                    r.objects += o as u64;
                    r.bytes += b;
                }
            }
        }
        None => {
            (r.objects, r.bytes) = local_usage(Path::new(lake));
            let o = std::process::Command::new("python3")
                .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/lake_sql.py"))
                .args(["year", lake])
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let q: Value = serde_json::from_slice(&o.stdout).unwrap();
            r.query_s = q["seconds"].as_f64();
            r.query_kib = q["peak_kib"].as_u64();
            r.query_rows = Some(q["rows"].clone());
        }
    }
    r
}

/// `lake compact` of the first `n` days: (seconds, peak KiB).
pub fn compact(lake: &str, n: usize, s3_config: Option<&str>) -> (f64, u64) {
    let d = days(n);
    let mut args = vec!["lake", "compact", lake, "--date", &d];
    if let Some(c) = s3_config {
        args.extend(["--s3-config", c]);
    }
    let (s, kib, _) = timed(&args);
    (s, kib)
}

/// One row of the benchmark's table.
#[derive(Debug, Clone)]
pub struct Measured {
    pub place: &'static str,
    pub vehicles: usize,
    pub days: usize,
    pub before: Reading,
    pub compact_s: f64,
    pub compact_kib: u64,
    pub after: Reading,
}

/// Print the table.
pub fn print(rows: &[Measured]) {
    println!(
        "{:>6} {:>8} {:>5} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>9} {:>9} {:>9} {:>9} {:>9}",
        "where",
        "vehicles",
        "days",
        "objects",
        "MB",
        "summ. s",
        "summ. MB",
        "query s",
        "query MB",
        "compact s",
        "compact MB",
        "objects",
        "MB",
        "summ. s",
        "summ. MB",
        "query s"
    );
    for m in rows {
        let mb = |k: u64| k as f64 / 1024.0;
        let q = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
        println!(
            "{:>6} {:>8} {:>5} {:>9} {:>9.1} {:>9.2} {:>9.1} {:>9} {:>9} {:>10.1} {:>10.1} {:>9} {:>9.1} {:>9.2} {:>9.1} {:>9}",
            m.place,
            m.vehicles,
            m.days,
            m.before.objects,
            m.before.bytes as f64 / 1e6,
            m.before.summary_s,
            mb(m.before.summary_kib),
            q(m.before.query_s),
            q(m.before.query_kib.map(mb)),
            m.compact_s,
            mb(m.compact_kib),
            m.after.objects,
            m.after.bytes as f64 / 1e6,
            m.after.summary_s,
            mb(m.after.summary_kib),
            q(m.after.query_s),
        );
    }
}

/// Hard-link the first `n` vehicles of `base` into `out` (a lake of its own to compact).
pub fn subset(base: &Path, out: &Path, n: usize) {
    let derived = base.join("derived");
    for t in std::fs::read_dir(&derived).unwrap().flatten() {
        let mut vs: Vec<PathBuf> = std::fs::read_dir(t.path())
            .unwrap()
            .flatten()
            .map(|e| e.path())
            .collect();
        vs.sort();
        let to = out.join("derived").join(t.file_name());
        std::fs::create_dir_all(&to).unwrap();
        for v in vs.into_iter().take(n) {
            let st = std::process::Command::new("cp")
                .arg("-al")
                .arg(&v)
                .arg(&to)
                .status()
                .unwrap();
            assert!(st.success());
        }
    }
}

/// Put every file of local lake `lake` under `prefix` of the bucket (boto3, 8 threads).
pub fn upload_lake(s: &SeaweedFs, lake: &Path, prefix: &str) {
    let py = format!(
        "import boto3, os, sys\n\
         from concurrent.futures import ThreadPoolExecutor\n\
         c = boto3.client('s3', endpoint_url='{}', aws_access_key_id='{}', aws_secret_access_key='{}', region_name='us-east-1')\n\
         root = sys.argv[1]\n\
         files = [os.path.join(d, f) for d, _, fs in os.walk(root) for f in fs if f.endswith('.parquet')]\n\
         def put(p): c.upload_file(p, '{BUCKET}', '{prefix}/' + os.path.relpath(p, root))\n\
         list(ThreadPoolExecutor(8).map(put, files))\n",
        s.endpoint(),
        super::s3::KEY_ID,
        super::s3::SECRET
    );
    let o = std::process::Command::new("python3")
        .args(["-c", &py])
        .arg(lake)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// Measure one lake: read, compact every day, read again.
pub fn measure(
    place: &'static str,
    lake: &str,
    vehicles: usize,
    days: usize,
    s3: Option<(&SeaweedFs, &str)>,
) -> Measured {
    let before = read(lake, s3);
    let (compact_s, compact_kib) = compact(lake, days, s3.map(|x| x.1));
    let after = read(lake, s3);
    Measured {
        place,
        vehicles,
        days,
        before,
        compact_s,
        compact_kib,
        after,
    }
}
