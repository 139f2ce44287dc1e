//! Lake parts are checked against their key and their table before a fleet number uses
//! them: parts written by pyarrow beside a real index's — NaN, infinite and −1e308 numbers,
//! every column as text, partitions `vehicle=`, `date=notadate`, `date=2026-13-45` and
//! `date=…/vehicle=…`, rows naming another recording — are each skipped with one line, the
//! summary and the cycle build give exactly the figures of the clean lake and exit 3; a
//! 4.2 M-row part is read in bounded memory; a part of a newer schema says to upgrade, and
//! parts of the previous schema read as before.

use crate::common;

use serde_json::Value;
use std::path::Path;
use std::process::Command;

fn fleet_summary(lake: &Path) -> (i32, Value, String) {
    let o = common::bin_within(4096)
        .args(["fleet", "summary", "--json"])
        .arg(lake)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    let v = serde_json::from_slice(&o.stdout).unwrap_or(Value::Null);
    (o.status.code().unwrap_or(-1), v, err)
}

/// A lake of one 15-minute drive of `rick-03`, indexed by this roadlog.
fn indexed_demo(t: &Path) -> std::path::PathBuf {
    let rec = t.join("rec");
    common::roadlog_ok([
        "demo",
        "--speedup",
        "max",
        "--quiet",
        "--no-live",
        "--duration",
        "15m",
        "--parts",
        "drive",
        "--start-unix-s",
        "1765800000",
        "--out",
        rec.to_str().unwrap(),
    ]);
    let lake = t.join("lake");
    common::roadlog_ok([
        "index",
        rec.to_str().unwrap(),
        "--vehicle",
        "rick-03",
        "--out",
        lake.to_str().unwrap(),
    ]);
    lake
}

/// `cycle build` over `lake` into `t/out`.
fn cycle_build(t: &Path, lake: &Path, out: &str) -> std::process::Output {
    common::bin_within(4096)
        .args(["cycle", "build", "--out"])
        .arg(t.join(out))
        .arg(lake)
        .output()
        .unwrap()
}

#[test]
fn bad_lake_parts_are_skipped_named_and_change_no_figure() {
    let t = tempfile::tempdir().unwrap();
    let lake = indexed_demo(t.path());
    let (code, clean, err) = fleet_summary(&lake);
    assert_eq!(code, 0, "{err}");
    assert_eq!(clean["recordings"], 1, "{clean}");
    let cycle = |out: &str| cycle_build(t.path(), &lake, out);
    let clean_cycle = cycle("clean-cycle");
    common::assert_success(&clean_cycle);

    let o = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/bad_lake_parts.py"
        ))
        .arg(&lake)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let written = String::from_utf8_lossy(&o.stdout).into_owned();

    // Under a 4 GiB address-space limit (the 4.2 M-row part took 2.0 GB).
    let (code, rss, err) = common::run_peak_rss_within(
        &["fleet".as_ref(), "summary".as_ref(), lake.as_os_str()],
        Some(4096),
    );
    println!(
        "fleet summary beside a 4.2 M-row part: max RSS {} MB",
        rss / 1024
    );
    assert_eq!(code, 3, "{err}");
    assert!(rss < 400 * 1024, "max RSS {rss} KiB");
    let (code, dirty, err) = fleet_summary(&lake);
    assert_eq!(code, 3, "{err}");
    let skipped: Vec<&str> = dirty["skipped_parts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    // Every bad part is named (the 4.2 M-row one is sound: it has no recording row, so it
    // counts for nothing).
    for key in written.lines().filter(|k| !k.contains("bad-many")) {
        assert!(
            skipped.iter().any(|s| s.contains(key)),
            "{key} not named among the skipped: {skipped:#?}"
        );
    }
    assert!(err.contains("failed their check"), "{err}");
    assert!(
        skipped.iter().any(|s| s.contains("bad-future")
            && s.contains("schema 4")
            && s.contains("upgrade roadlog")),
        "a part of a newer schema says to upgrade: {skipped:#?}"
    );
    let mut same = dirty.clone();
    same["skipped_parts"] = clean["skipped_parts"].clone();
    assert_eq!(same, clean, "the figures of the clean lake");
    for bad in ["NaN", "inf"] {
        assert!(!same.to_string().contains(bad), "{same}");
    }
    // The cycle build over the lake: the same cycle, the bad parts named.
    let dirty_cycle = cycle("dirty-cycle");
    assert_eq!(
        dirty_cycle.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&dirty_cycle.stderr)
    );
    assert_eq!(
        std::fs::read(t.path().join("dirty-cycle/cycle.csv")).ok(),
        std::fs::read(t.path().join("clean-cycle/cycle.csv")).ok()
    );
}

/// Parts of schema 2 (before the SAFD became `microtrip_safd` and the count columns of
/// `recordings` were renamed), rewritten by pyarrow from this roadlog's, are read as before:
/// the same fleet summary and the same cycle.
#[test]
fn a_lake_of_the_previous_schema_gives_the_same_figures() {
    let t = tempfile::tempdir().unwrap();
    let lake = indexed_demo(t.path());
    let (code, now, err) = fleet_summary(&lake);
    assert_eq!(code, 0, "{err}");
    let made = cycle_build(t.path(), &lake, "cycle-3");
    common::assert_success(&made);
    let o = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/lake_schema2.py"
        ))
        .arg(&lake)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!lake.join("derived/microtrip_safd").exists());
    let (code, before, err) = fleet_summary(&lake);
    assert_eq!(code, 0, "schema 2 parts are read without a warning: {err}");
    assert_eq!(before, now, "the same summary from schema 2 parts");
    let made = cycle_build(t.path(), &lake, "cycle-2");
    common::assert_success(&made);
    let read = |d: &str| std::fs::read(t.path().join(d).join("cycle.csv")).unwrap();
    assert_eq!(read("cycle-2"), read("cycle-3"), "the same cycle");
}
