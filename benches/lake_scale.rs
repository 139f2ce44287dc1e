//! `cargo bench --bench lake_scale`: the lake at fleet scale. A lake of 1 000 vehicles × 30
//! days in a folder (and its first 100 and 300 vehicles, hard-linked), and of 100 × 30 in
//! SeaweedFS on 127.0.0.1, synthesised from the parts of a few one-hour demo recordings
//! (`tests/py/lake_synth.py`: real rows of realistic size, each vehicle-day its own
//! recording); for each: `fleet summary` and a year-style DuckDB query before and after
//! `lake compact` of every day — objects and bytes read, time, peak memory — and whether
//! the figures are the same after.
//!
//! Needs what the tests need (pyarrow, DuckDB, `weed`, boto3) and about 25 GB of disk.
//! Sizes: `ROADLOG_SCALE_VEHICLES=100,300,1000`, `ROADLOG_SCALE_DAYS=30`,
//! `ROADLOG_SCALE_S3_VEHICLES=100` (0: no SeaweedFS run).

#[path = "../tests/it/common/mod.rs"]
mod common;

use common::lake_scale::{Measured, measure, print, seed_lake, subset, synthesise, upload_lake};

fn env_list(name: &str, default: &str) -> Vec<usize> {
    std::env::var(name)
        .unwrap_or_else(|_| default.into())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

fn main() {
    let sizes = env_list("ROADLOG_SCALE_VEHICLES", "100,300,1000");
    let days = env_list("ROADLOG_SCALE_DAYS", "30")[0];
    let s3_vehicles = env_list("ROADLOG_SCALE_S3_VEHICLES", "100")[0];
    let tmp = tempfile::tempdir().unwrap();
    let t0 = std::time::Instant::now();
    let seed = seed_lake(tmp.path(), 3, "1h");
    let most = sizes.iter().copied().max().unwrap_or(0).max(s3_vehicles);
    let base = tmp.path().join("base");
    let (parts, bytes) = synthesise(&seed, &base, most, days);
    println!(
        "synthesised {most} vehicles × {days} days: {parts} parts, {:.2} GB ({:.0} s)",
        bytes as f64 / 1e9,
        t0.elapsed().as_secs_f64()
    );
    let mut rows: Vec<Measured> = vec![];
    // The figures after compaction are the ones before (numbers to 1e-9; panics if not).
    let same = |m: &Measured| {
        common::numbers::same_json(&m.before.summary, &m.after.summary, "summary");
        if let (Some(a), Some(b)) = (&m.before.query_rows, &m.after.query_rows) {
            common::numbers::same_json(a, b, "year query");
        }
        "yes"
    };
    for &n in &sizes {
        let lake = tmp.path().join(format!("lake-{n}"));
        subset(&base, &lake, n);
        let m = measure("folder", lake.to_str().unwrap(), n, days, None);
        println!(
            "{n} vehicles in a folder: figures the same after: {}",
            same(&m)
        );
        rows.push(m);
        std::fs::remove_dir_all(&lake).unwrap();
    }
    if s3_vehicles > 0 {
        let s = common::s3::SeaweedFs::start(&tmp.path().join("weed"));
        let cfg = common::s3::upload_config(tmp.path(), &s.endpoint(), "");
        let lake = tmp.path().join("s3-lake");
        subset(&base, &lake, s3_vehicles);
        let t1 = std::time::Instant::now();
        upload_lake(&s, &lake, "scale");
        println!(
            "uploaded {s3_vehicles} vehicles × {days} days in {:.0} s",
            t1.elapsed().as_secs_f64()
        );
        let m = measure(
            "s3",
            "s3://fleet/scale",
            s3_vehicles,
            days,
            Some((&s, cfg.to_str().unwrap())),
        );
        println!(
            "{s3_vehicles} vehicles in SeaweedFS: figures the same after: {}",
            same(&m)
        );
        rows.push(m);
    }
    println!(
        "lake at scale, {} cores ({:.0} s in all); before compaction | compact | after:",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        t0.elapsed().as_secs_f64()
    );
    print(&rows);
}
