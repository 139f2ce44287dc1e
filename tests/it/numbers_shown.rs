//! Every number a user reads — the report's page (tables, text, figures), `analyze`, `cycle
//! build`, `cycle stats`, `inspect` and `fleet summary` — is scanned: no 190-digit tiny
//! value, no `± 0.0000`, no negative zero, no `NaN` (`common::numbers`).

use crate::common;

use common::numbers::{html_text, unreadable_numbers};
use std::path::PathBuf;
use std::sync::OnceLock;

/// A demo day in 30-minute files (its coast-down runs' mean grades are of order 1e-191:
/// the flat test road).
fn demo() -> &'static (PathBuf, Vec<PathBuf>) {
    static D: OnceLock<(PathBuf, Vec<PathBuf>)> = OnceLock::new();
    D.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let rec = dir.join("rec");
        let demo = [
            "demo",
            "--speedup",
            "max",
            "--no-live",
            "--quiet",
            "--start-unix-s",
        ];
        let mut c = common::bin();
        c.args(demo)
            .args(["1765800000", "--max-file-minutes", "30", "--out"])
            .arg(&rec);
        let out = c.output().unwrap();
        assert!(out.status.success(), "{}", common::output_text(&out));
        (dir, common::mcaps(&rec))
    })
}

fn printed(args: &[&str], files: &[PathBuf]) -> String {
    let out = common::bin().args(args).args(files).output().unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        common::output_text(&out)
    );
    common::output_text(&out)
}

fn assert_readable(what: &str, text: &str) {
    let bad = unreadable_numbers(text);
    assert!(bad.is_empty(), "{what}:\n{}", bad.join("\n"));
}

#[test]
fn the_scan_finds_what_it_should() {
    let bad = "grade 0.00000000000000000039269999999999985, Crr 0.0112 ± 0.0000, v -0.00 m/s, x NaN, 3.141592653";
    let found = unreadable_numbers(bad);
    assert_eq!(found.len(), 5, "{found:?}");
    let good = "Crr 0.011265 ± 0.000013, demo-s0001-003, 2025-12-15 12:00:00.250 UTC, 3.93e-191, 1765800000 s, 0.0 %";
    assert_eq!(unreadable_numbers(good), Vec::<String>::new());
    assert_eq!(
        html_text("<style>a{x:1.23456789}</style><td>1&lt;2</td>"),
        "  1<2 "
    );
}

#[test]
fn every_number_on_the_report_page_reads_right() {
    let (dir, files) = demo();
    let out = dir.join("report");
    printed(&["report", "--out", &out.display().to_string()], files);
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    // The case: a mean grade of 3.93e-191 was 190 digits in the runs table.
    let runs: Vec<f64> = std::fs::read_to_string(out.join("coastdown-runs.csv"))
        .unwrap()
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(7)?.parse().ok())
        .collect();
    assert!(
        runs.iter().any(|g| *g != 0.0 && g.abs() < 1e-30),
        "{runs:?}"
    );
    assert_readable("index.html", &html_text(&html));
    for f in std::fs::read_dir(&out).unwrap() {
        let p = f.unwrap().path();
        if p.extension().is_some_and(|e| e == "svg") {
            assert_readable(
                &p.display().to_string(),
                &html_text(&std::fs::read_to_string(&p).unwrap()),
            );
        }
    }
}

#[test]
fn every_number_the_commands_print_reads_right() {
    let (dir, files) = demo();
    assert_readable("analyze", &printed(&["analyze"], files));
    assert_readable("inspect", &printed(&["inspect"], &files[..1]));
    let cyc = dir.join("cycle");
    let built = printed(
        &[
            "cycle",
            "build",
            "--duration",
            "10m",
            "--out",
            &cyc.display().to_string(),
        ],
        files,
    );
    assert_readable("cycle build", &built);
    assert_readable(
        "cycle stats",
        &printed(&["cycle", "stats"], &[cyc.join("cycle.csv")]),
    );
}

#[test]
fn every_number_of_the_fleet_summary_reads_right() {
    let (dir, files) = demo();
    let lake = dir.join("lake");
    for v in ["v1", "v2"] {
        printed(
            &[
                "index",
                "--vehicle",
                v,
                "--out",
                &lake.display().to_string(),
            ],
            files,
        );
    }
    let text = printed(&["fleet", "summary"], std::slice::from_ref(&lake));
    // The case: "Crr 0.0112 ± 0.0000".
    assert!(text.contains("Crr ± 95 %"), "{text}");
    assert_readable("fleet summary", &text);
}
