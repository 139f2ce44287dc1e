//! A recording's `analysis_setup` metadata is checked exactly as a config is before any
//! analysis uses it: an empty or ragged motor-efficiency table, a zero depth of discharge and
//! voltage, an absurd mass. Every command that analyses recordings reports it (exit 3), uses
//! the defaults instead, and never panics or prints `inf`/`NaN` figures.

use crate::common;

use common::damaged::*;
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

/// A change to a recorded setup.
type Edit = Box<dyn Fn(&mut Value)>;

/// The 4-minute demo with its recorded setup edited by `edit`.
fn tampered(name: &str, edit: impl Fn(&mut Value)) -> PathBuf {
    let dir = tempfile::tempdir().unwrap().keep();
    let dst = dir.join(name);
    rewrite_metadata(demo_file(), &dst, |_, m| {
        if let Some(text) = m.get_mut("analysis_setup") {
            let mut v: Value = serde_json::from_str(text).unwrap();
            edit(&mut v);
            *text = v.to_string();
        }
    });
    dst
}

fn analyze_json(f: &Path) -> (i32, Value, String) {
    let out = common::bin()
        .args(["analyze", "--json"])
        .arg(f)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    let v = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), v, err)
}

/// The report without what depends on how the file was written.
fn figures(mut v: Value) -> Value {
    if let Value::Object(m) = &mut v {
        m.remove("replay_check");
        m.remove("files");
    }
    v
}

#[test]
fn an_invalid_recorded_setup_is_reported_and_replaced_by_the_defaults() {
    // The untampered file's figures, with its valid recorded setup (= the defaults).
    let (_, clean, _) = analyze_json(demo_file());
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "empty-table.mcap",
            Box::new(|v| {
                v["battery"]["motor_efficiency"] =
                    json!({"speed_rpm": [], "torque_nm": [], "efficiency": []})
            }),
            "battery.motor_efficiency",
        ),
        (
            "ragged-table.mcap",
            Box::new(|v| {
                v["battery"]["motor_efficiency"] = json!({"speed_rpm": [0.0, 4000.0],
                    "torque_nm": [0.0, 20.0], "efficiency": [[0.6], [0.7, 0.9]]})
            }),
            "battery.motor_efficiency",
        ),
        (
            "zero-dod.mcap",
            Box::new(|v| {
                v["battery"]["usable_dod"] = json!(0.0);
                v["battery"]["voltage_v"] = json!(0.0);
            }),
            "battery.usable_dod",
        ),
        (
            "huge-mass.mcap",
            Box::new(|v| v["vehicle"]["mass_vehicle_kg"] = json!(1e300)),
            "vehicle.mass_vehicle_kg",
        ),
        (
            "not-json.mcap",
            Box::new(|v| *v = json!("{ vehicle")),
            "does not parse",
        ),
    ];
    for (name, edit, said) in cases {
        let f = tampered(name, edit);
        let (code, v, err) = analyze_json(&f);
        assert_eq!(code, 3, "{name}: {err}");
        assert!(
            err.contains("recorded analysis setup is invalid") && err.contains(said),
            "{name}: {err}"
        );
        assert_eq!(
            figures(v),
            figures(clean.clone()),
            "{name}: the defaults' figures"
        );
        let dir = f.parent().unwrap();
        let out = |n: &str| dir.join(n).display().to_string();
        let (csv, fsim, rep, cyc, lake) = (
            out("c.csv"),
            out("f.csv"),
            out("report"),
            out("cycle"),
            out("lake"),
        );
        for args in [
            vec!["analyze"],
            vec!["export", "--format", "cycle-csv", "--out", &csv],
            vec!["export", "--format", "fastsim-csv", "--out", &fsim],
            vec!["report", "--out", &rep],
            vec!["cycle", "build", "--out", &cyc],
            vec!["index", "--out", &lake],
        ] {
            let r = run(&args, &f);
            let said_all = format!("{}{}", r.stdout, r.stderr);
            if r.code == 1 && said_all.contains("no drive-cycle micro-trip") {
                continue;
            }
            assert_eq!(r.code, 3, "{name} {args:?}: {said_all}");
            assert!(
                said_all.contains("recorded analysis setup is invalid"),
                "{name} {args:?}: {said_all}"
            );
            for bad in ["inf ", "NaN", "panicked"] {
                assert!(!r.stdout.contains(bad), "{name} {args:?}: {}", r.stdout);
            }
        }
    }
}
