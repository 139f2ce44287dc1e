//! `roadlog report` of each recording in `fixtures/`: the figures with data hold it, the
//! others say there is none, and `report.json` is that file's `analyze --json`.

use crate::common;
use crate::report::{csv, read, report_ok};

use common::REPORT_FIGURES as FIGURES;
use common::roadlog_ok;
use serde_json::Value;
use std::path::Path;

#[test]
fn report_of_each_fixture_recording() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    // (fixture, figures that must hold data, figures that must say there is none)
    let cases: [(&str, &[&str], &[&str]); 2] = [
        (
            "sim-coastdown-dyno.mcap",
            &[
                "fig3a-coastdown-runs",
                "fig3b-road-load",
                "fig4a-power",
                "fig5-dyno-torque",
            ],
            &[],
        ),
        (
            "sim-drive-60s.mcap",
            &["fig1-drive-cycle", "fig4a-power", "fig4b-power-histogram"],
            &["fig3a-coastdown-runs", "fig5-dyno-torque"],
        ),
    ];
    for (name, full, empty) in cases {
        let file = root.join(name);
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("r");
        report_ok(std::slice::from_ref(&file), &out);
        let a = roadlog_ok(["analyze".as_ref(), "--json".as_ref(), file.as_os_str()]);
        let want: Value = serde_json::from_slice(&a.stdout).unwrap();
        let got: Value = serde_json::from_str(&read(&out.join("report.json"))).unwrap();
        assert_eq!(got, want, "{name}");
        let html = read(&out.join("index.html"));
        for f in FIGURES {
            assert!(
                html.contains(&format!("<figure id=\"{f}\"><svg")),
                "{name}: {f}"
            );
            assert!(out.join(format!("{f}.png")).is_file(), "{name}: {f}.png");
        }
        for f in full {
            assert!(
                !read(&out.join(format!("{f}.svg"))).contains("in the input"),
                "{name}: {f}"
            );
        }
        for f in empty {
            assert!(
                read(&out.join(format!("{f}.svg"))).contains("in the input"),
                "{name}: {f}"
            );
        }
        // Tables with no rows still name their columns.
        let (h, _) = csv(&out.join("microtrips.csv"));
        assert!(h.contains(&"mean_speed_kmh".to_string()), "{name}: {h:?}");
    }
}
