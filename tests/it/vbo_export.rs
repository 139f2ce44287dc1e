//! `.vbo` export without loss or invention: every real `.vbo` in `fixtures/` imported and
//! exported again has the same columns, titles, units and values (compared by an
//! independent reader of the text, tests/py/vbo_compare.py); the demo's export carries its
//! dyno CAN signals held onto the fixes, with the DBC's units and the log rate; a receiver
//! that sends no accelerations or distance gets no such columns; metadata that is not what
//! roadlog writes is not used.

use crate::common;
use common::roadlog_ok;
use serde_json::Value;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn import(input: &Path, out: &Path) {
    roadlog_ok([
        OsStr::new("import"),
        input.as_os_str(),
        OsStr::new("--out"),
        out.as_os_str(),
    ]);
}

/// `export --format vbo` of `files` to `out`; its stderr.
fn export_vbo(files: &[PathBuf], out: &Path) -> String {
    String::from_utf8_lossy(&common::export(files, "vbo", out).stderr).into_owned()
}

fn compare(a: &Path, b: &Path) -> Value {
    let out = std::process::Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/vbo_compare.py"
        ))
        .arg(a)
        .arg(b)
        .output()
        .unwrap();
    serde_json::from_slice(&out.stdout).unwrap_or_else(|_| panic!("{}", common::output_text(&out)))
}

/// The `[column names]` of a `.vbo` file.
fn column_names(text: &str) -> Vec<String> {
    let mut lines = text.lines().skip_while(|l| l.trim() != "[column names]");
    lines
        .nth(1)
        .unwrap_or("")
        .split_whitespace()
        .map(String::from)
        .collect()
}

#[test]
fn every_real_vbo_comes_back_with_its_channels_titles_units_and_values() {
    let tmp = tempfile::tempdir().unwrap();
    for name in [
        "road-america-run05-60s.vbo",
        "road-america-run01.vbo",
        "road-america-run05.vbo",
    ] {
        let mcap = tmp.path().join(format!("{name}.mcap"));
        let back = tmp.path().join(format!("{name}.back.vbo"));
        import(&fixture(name), &mcap);
        export_vbo(std::slice::from_ref(&mcap), &back);
        let v = compare(&fixture(name), &back);
        assert_eq!(v["columns"][0], v["columns"][1], "{name}: columns");
        assert_eq!(
            v["columns"][0].as_array().unwrap().len(),
            33,
            "{name}: the 8 GNSS and 25 extra channels"
        );
        assert_eq!(v["header"][0], v["header"][1], "{name}: titles");
        assert_eq!(v["units"][0], v["units"][1], "{name}: units");
        assert_eq!(v["rows"][0], v["rows"][1], "{name}: rows");
        assert!(v["rows"][0].as_u64().unwrap() >= 1500, "{name}: {v}");
        assert_eq!(v["differing_values"], 0, "{name}: {}", v["examples"]);
        let text = std::fs::read_to_string(&back).unwrap();
        assert!(text.contains("Log Rate (Hz) : 25.00"), "{name}");
    }
}

#[test]
fn the_demo_exports_its_dyno_signals_with_units_and_the_log_rate() {
    let tmp = tempfile::tempdir().unwrap();
    let files = common::seeded_demo_with(&tmp.path().join("d"), "dyno", &["--duration", "60s"]);
    let out = tmp.path().join("d.vbo");
    export_vbo(&files, &out);
    let text = std::fs::read_to_string(&out).unwrap();
    let cols = column_names(&text);
    // The VBOX's own columns, then the dyno's signals (config/dyno.dbc).
    assert_eq!(
        &cols[..11],
        [
            "sats", "time", "lat", "long", "velocity", "heading", "height", "vert-vel", "Longacc",
            "Latacc", "distance"
        ]
    );
    for s in ["EngineTorque", "EngineSpeed"] {
        assert!(cols.iter().any(|c| c == s), "{s} in {cols:?}");
    }
    assert!(text.contains("Log Rate (Hz) : 100.00\r\n"), "the log rate");
    // Units: one line per non-standard channel, the DBC's unit for the torque.
    let units: Vec<&str> = text
        .lines()
        .skip_while(|l| *l != "[channel units]")
        .skip(1)
        .take_while(|l| !l.is_empty())
        .collect();
    assert_eq!(units.len(), cols.len() - 11, "{units:?}");
    let torque_unit = units[cols.iter().position(|c| c == "EngineTorque").unwrap() - 11];
    let dbc =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("config/dyno.dbc"))
            .unwrap();
    assert!(
        dbc.contains(&format!("\"{torque_unit}\"")),
        "EngineTorque's unit {torque_unit} is the DBC's"
    );
    // Each row holds the latest torque recorded at or before its fix.
    let mut torque = vec![];
    let mut fix_times = vec![];
    for f in &files {
        for m in common::read_messages(f) {
            match m.payload() {
                Some(roadlog::core::event::Payload::CanSignals(s)) => {
                    if let Some(v) = s.signals.get("EngineTorque") {
                        torque.push((m.log_time, *v));
                    }
                }
                Some(roadlog::core::event::Payload::Gnss(_)) => fix_times.push(m.log_time),
                _ => {}
            }
        }
    }
    assert!(torque.len() > 100);
    let held = roadlog::core::decode::vbo::hold_at(&torque, &fix_times);
    let back = roadlog::core::decode::vbo::parse(text.as_bytes());
    assert_eq!(back.fixes.len(), fix_times.len());
    let mut compared = 0;
    for (f, h) in back.fixes.iter().zip(&held) {
        if let Some(h) = h {
            assert_eq!(f.extra["EngineTorque"], *h);
            compared += 1;
        }
    }
    assert!(compared > fix_times.len() / 2, "{compared}");
}

#[test]
fn a_receiver_without_accelerations_or_distance_gets_no_such_columns() {
    let tmp = tempfile::tempdir().unwrap();
    let files = common::seeded_demo_with(
        &tmp.path().join("u"),
        "drive",
        &["--gnss", "ublox", "--duration", "30s"],
    );
    let out = tmp.path().join("u.vbo");
    export_vbo(&files, &out);
    let text = std::fs::read_to_string(&out).unwrap();
    let cols = column_names(&text);
    for invented in ["Longacc", "Latacc", "distance"] {
        assert!(
            !cols.iter().any(|c| c == invented),
            "{invented} in {cols:?}"
        );
    }
    assert!(cols.iter().any(|c| c == "velocity"), "{cols:?}");
}

#[test]
fn metadata_that_is_not_roadlogs_is_not_used() {
    let tmp = tempfile::tempdir().unwrap();
    let mcap = tmp.path().join("a.mcap");
    import(&fixture("road-america-run05-60s.vbo"), &mcap);
    let bad = tmp.path().join("bad.mcap");
    common::damaged::rewrite_metadata(&mcap, &bad, |_, m| {
        if m.contains_key("vbo_channels") {
            m.insert(
                "vbo_channels".into(),
                r#"[{"column":"Gear\r\n[data]","title":"x","unit":"y"}]"#.into(),
            );
        }
    });
    let out = tmp.path().join("bad.vbo");
    let err = export_vbo(&[bad], &out);
    assert!(
        err.contains("vbo_channels") && err.contains("not one word"),
        "{err}"
    );
    // The channels are still written, titled by their names, and the file reads back.
    let text = std::fs::read_to_string(&out).unwrap();
    assert!(!text.contains("[data]\r\n[data]"));
    let v = roadlog::core::decode::vbo::parse(text.as_bytes());
    assert_eq!(v.malformed_rows, 0);
    assert!(v.fixes[0].extra.contains_key("Engine_Speed"));
}
