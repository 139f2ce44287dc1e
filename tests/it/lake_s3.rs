//! The fleet lake in a real S3 server (SeaweedFS): the uploader's parts and `index` from the
//! bucket give roadlog and DuckDB the same figures as a local lake, and the fleet benchmark
//! runs end to end, short.

use crate::common;
use crate::lake::{DAY1, index, lake_rows, python, same_as_summary, summary};

use common::{bin, mcaps, roadlog_ok};
use serde_json::Value;
use std::path::Path;

#[test]
fn a_lake_in_a_real_s3_server_gives_the_same_figures_to_roadlog_and_duckdb() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::s3::SeaweedFs::start(&tmp.path().join("weed"));
    let cfg = common::s3::upload_config(tmp.path(), &s.endpoint(), "");
    let rec = tmp.path().join("rec");
    for seed in 1..=2 {
        common::fleet_demo(&rec, seed, DAY1 + seed * 86_400, "25m", "drive,coastdown");
    }
    // The uploader puts each verified file's derived tables beside it.
    let o = roadlog_ok([
        "upload",
        "--config",
        cfg.to_str().unwrap(),
        rec.to_str().unwrap(),
    ]);
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let per_file = format!(
        "{} derived table parts put",
        roadlog::lake::tables::TABLES.len()
    );
    assert_eq!(log.matches(&per_file).count(), 2, "{log}");
    let (objs, _) = s.objects("study/derived/recordings/");
    assert_eq!(objs.len(), 2, "{objs:?}");
    // Indexed again from the bucket's raw objects into another prefix, and locally.
    let c = cfg.to_str().unwrap();
    roadlog_ok([
        "index",
        "s3://fleet/study/raw",
        "--out",
        "s3://fleet/again",
        "--s3-config",
        c,
    ]);
    let local = tmp.path().join("local");
    index(&[&rec], &local, "rick-07");
    let from_upload = summary("s3://fleet/study/derived", &["--s3-config", c]);
    assert_eq!(from_upload["vehicles"][0]["vehicle"], "rick-07");
    assert_eq!(from_upload["vehicle_days"], 2);
    assert_eq!(
        summary("s3://fleet/again", &["--s3-config", c]),
        from_upload
    );
    assert_eq!(summary(local.to_str().unwrap(), &[]), from_upload);
    // DuckDB over the bucket (through pyarrow's S3 filesystem: DuckDB's httpfs extension
    // downloads from a host this machine cannot reach).
    let key = tmp.path().join("s3.key");
    let q = python(&[
        "duckdb-s3",
        "s3://fleet/study",
        &s.endpoint(),
        key.to_str().unwrap(),
    ]);
    same_as_summary("duckdb over S3", &q, &from_upload);
    // `analyze` reads a raw object by ranged requests and finds what it finds locally.
    let file = mcaps(&rec).remove(0);
    let url = format!(
        "s3://fleet/study/raw/vehicle=rick-07/date=2026-12-17/{}",
        file.file_name().unwrap().to_str().unwrap()
    );
    let o = bin()
        .args(["analyze", &url, "--json", "--s3-config", c])
        .env("RUST_LOG", "debug")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let remote: Value = serde_json::from_slice(&o.stdout).unwrap();
    let here: Value = serde_json::from_slice(
        &roadlog_ok([Path::new("analyze"), &file, Path::new("--json")]).stdout,
    )
    .unwrap();
    assert_eq!(remote, here);
    // By ranges (the footer and summary, then the data streamed front to back), each byte
    // fetched once: never the whole object in one response collected in memory.
    let err = String::from_utf8_lossy(&o.stderr);
    let (fetched, reads) = err
        .lines()
        .filter_map(|l| {
            let (fetched, rest) = l.rsplit_once(": ")?.1.split_once(" bytes of ")?;
            let reads = rest.split(" in ").nth(1)?.strip_suffix(" ranged reads")?;
            Some((fetched.parse::<u64>().ok()?, reads.parse::<u64>().ok()?))
        })
        .max()
        .unwrap_or_else(|| panic!("no ranged-read line: {err}"));
    let size = std::fs::metadata(&file).unwrap().len();
    assert!(
        reads >= 2 && fetched >= size / 2 && fetched <= size + roadlog::lake::ranged::BLOCK,
        "{fetched} bytes of {size} in {reads} ranged reads"
    );
    // The representative cycle over the bucket is the one the local lake gives.
    let (a, b) = (tmp.path().join("c-s3"), tmp.path().join("c-local"));
    for (lake, out) in [
        ("s3://fleet/study/derived", &a),
        (local.to_str().unwrap(), &b),
    ] {
        roadlog_ok([
            "cycle",
            "build",
            lake,
            "--out",
            out.to_str().unwrap(),
            "--duration",
            "20m",
            "--candidates",
            "300",
            "--s3-config",
            c,
        ]);
    }
    let read = |d: &Path| std::fs::read_to_string(d.join("cycle.csv")).unwrap();
    assert_eq!(read(&a), read(&b));
}

#[test]
fn the_fleet_benchmark_runs_short_recorded_uploaded_indexed_and_summarized_from_the_bucket() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::s3::SeaweedFs::start(&tmp.path().join("weed"));
    let stages = common::lake_fleet::run(
        tmp.path(),
        &s,
        &[1, 3],
        &["--duration", "12m", "--parts", "drive"],
    );
    common::lake_fleet::print(&stages);
    for (st, n) in stages.iter().zip([1, 3]) {
        assert_eq!(st.vehicles, n);
        assert_eq!(st.vehicle_days, n as u64);
        assert_eq!(st.raw_objects as u64, st.recordings);
        assert_eq!(
            st.derived_objects as u64,
            roadlog::lake::tables::TABLES.len() as u64 * st.recordings,
            "a part of every table each"
        );
        assert!(st.derived_bytes > 0 && st.derived_bytes < st.raw_bytes);
        assert!(st.recording_hours > 0.15 * n as f64, "{st:?}");
    }
    assert_eq!(stages[1].indexed, 2, "only the new vehicles are indexed");
    let mem = common::lake_fleet::index_memory(&s, tmp.path(), &[1, 3]);
    for ((n, objects, mb, _, peak), want) in mem.into_iter().zip([1, 3]) {
        assert_eq!((n, objects), (want, want), "one object a vehicle");
        assert!(mb > 0.0 && peak > 0, "{mb} MB, {peak} KiB");
    }
}

#[test]
fn index_of_objects_hashes_them_as_it_reads_them_once_with_no_temporary_copy() {
    let tmp = tempfile::tempdir().unwrap();
    let s = common::s3::SeaweedFs::start(&tmp.path().join("weed"));
    let cfg = common::s3::upload_config(tmp.path(), &s.endpoint(), "");
    let rec = tmp.path().join("rec");
    // A recording with an id, larger than twelve of the reader's 1 MiB blocks, and one that
    // records no id: its identity is its content, which the index reads through first.
    let start = DAY1.to_string();
    let args = ["--speedup", "max", "--no-live", "--duration", "2m"];
    let more = [
        "--can-hz",
        "8000",
        "--start-unix-s",
        &start,
        "--max-file-mb",
        "100",
    ];
    common::demo(&rec, &[&args[..], &more[..]].concat());
    let mut files = mcaps(&rec);
    files.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim-drive-60s.mcap"));
    for f in &files {
        let name = f.file_name().unwrap().to_str().unwrap();
        s.put_with_boto3(&format!("raw/vehicle=v1/date=2026-12-17/{name}"), f);
    }
    // No temporary folder to copy into: the index must not need one.
    let lake = tmp.path().join("lake");
    let o = bin()
        .args(["index", "s3://fleet/raw", "--out"])
        .arg(&lake)
        .args(["--s3-config", cfg.to_str().unwrap(), "--jobs", "1"])
        .env("TMPDIR", tmp.path().join("no-such-folder"))
        .env("RUST_LOG", "roadlog=debug")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    // The recording is read through once; the other opens read its summary and first chunk.
    for f in &files[..1] {
        let name = f.file_name().unwrap().to_str().unwrap();
        let size = std::fs::metadata(f).unwrap().len();
        assert!(size > 12 << 20, "{size}");
        let whole = err
            .lines()
            .filter(|l| l.contains(name) && l.contains(" ranged reads"))
            .filter_map(|l| l.split(": ").last()?.split(' ').next()?.parse::<u64>().ok())
            .filter(|&fetched| fetched >= size)
            .count();
        assert_eq!(whole, 1, "{name} ({size} bytes) read whole: {err}");
    }
    // The hashes the lake holds are the files' own, and the files the same as indexed from
    // local copies.
    let sha = |f: &Path| roadlog::upload::transfer::sha256_file(f).unwrap();
    let rows = lake_rows(&lake, "recordings");
    assert_eq!(rows.len(), 2, "{rows:?}");
    let fixture = rows
        .iter()
        .find(|r| r["file_name"] == "sim-drive-60s.mcap")
        .expect("the fixture's row");
    let want = sha(files.last().unwrap());
    assert_eq!(fixture["file_sha256s"], want.as_str());
    assert_eq!(fixture["recording_id"], format!("sha256-{}", &want[..32]));
    let mut hashes: Vec<String> = rows
        .iter()
        .flat_map(|r| r["file_sha256s"].as_str().unwrap().split(' '))
        .map(str::to_string)
        .collect();
    let mut want: Vec<String> = files.iter().map(|f| sha(f)).collect();
    hashes.sort();
    want.sort();
    assert_eq!(hashes, want);
    let local = tmp.path().join("local");
    let inputs: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    index(&inputs, &local, "v1");
    for table in roadlog::lake::tables::TABLES {
        let strip = |rows: Vec<Value>| -> Vec<String> {
            let mut v: Vec<String> = rows
                .into_iter()
                .map(|mut r| {
                    // The day of a local file is its first message's; of an object, its key's.
                    r.as_object_mut().unwrap().remove("date");
                    r.to_string()
                })
                .collect();
            v.sort();
            v
        };
        assert_eq!(
            strip(lake_rows(&lake, table)),
            strip(lake_rows(&local, table)),
            "{table}"
        );
    }
    // Reading by ranges costs a block and the stream's piece over reading the local file:
    // not the 2 × 4 MiB blocks and the GET collected in memory of the first version (+16 MB
    // over the local index then; +8 MB now).
    let peak = |inputs: &[&str], out: &Path| {
        let mut args = vec!["index"];
        args.extend(inputs);
        args.extend(["--out", out.to_str().unwrap(), "--jobs", "1"]);
        args.extend(["--s3-config", cfg.to_str().unwrap()]);
        let (code, kib, err) = common::run_peak_rss_within(&args, None);
        assert_eq!(code, 0, "{err}");
        kib
    };
    let local_inputs: Vec<&str> = files.iter().map(|f| f.to_str().unwrap()).collect();
    let here = peak(&local_inputs, &tmp.path().join("peak-local"));
    let remote = peak(&["s3://fleet/raw"], &tmp.path().join("peak-s3"));
    assert!(
        remote < here + 12 * 1024,
        "index s3:// peaked at {remote} KiB, of the local files {here} KiB"
    );
}
