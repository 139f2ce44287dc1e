//! Golden replay fixtures: recorded MCAP files in `fixtures/` with their expected outputs.

use crate::common;

use common::roadlog_ok;
use roadlog::core::derive::haversine_m;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

/// `roadlog inspect --json` of a fixture, without the path, must equal the committed expected
/// file (set ROADLOG_BLESS=1 to rewrite it).
#[test]
fn fixture_inspection_matches_expected() {
    let f = fixture("sim-drive-60s.mcap");
    let out = roadlog_ok([OsStr::new("inspect"), OsStr::new("--json"), f.as_os_str()]);
    let mut v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v.as_object_mut().unwrap().remove("file");
    let got = serde_json::to_string_pretty(&v).unwrap() + "\n";
    let expected_path = fixture("sim-drive-60s.inspect.json");
    if std::env::var_os("ROADLOG_BLESS").is_some() {
        std::fs::write(&expected_path, &got).unwrap();
    }
    let expected = std::fs::read_to_string(&expected_path)
        .unwrap_or_else(|_| panic!("missing expected file {}", expected_path.display()));
    assert_eq!(
        got, expected,
        "inspect output changed; bless it if intended"
    );
}

/// Every recorded payload decodes and re-encodes to the same bytes: the codec the recorder
/// and replay share has not drifted from what is on disk.
#[test]
fn fixture_payloads_round_trip_through_the_codec() {
    use roadlog::core::codec;
    use roadlog::sources::replay::Replay;
    let mut replay = Replay::open(&[fixture("sim-drive-60s.mcap")]).unwrap();
    let mut checked = 0;
    for r in replay.by_ref() {
        if r.topic == codec::TOPIC_FIX {
            continue;
        }
        let env = r
            .envelope()
            .unwrap_or_else(|| panic!("{} does not decode", r.topic));
        let enc = codec::encode(&env);
        let same = enc.iter().find(|e| e.topic == r.topic).expect("same topic");
        assert_eq!(same.data, r.data, "{}", r.topic);
        checked += 1;
    }
    assert!(replay.report.unfinished.is_empty());
    assert!(checked > 6000, "{checked}");
}

fn imported_fixes(mcap: &Path) -> Vec<roadlog::core::event::GnssFix> {
    use roadlog::core::event::Payload;
    roadlog::sources::replay::Replay::open(&[mcap])
        .unwrap()
        .filter_map(|r| match r.envelope()?.payload {
            Payload::Gnss(f) => Some(*f),
            _ => None,
        })
        .collect()
}

/// A real Video VBOX HD2 file (MIT, Road America) imports to its known place, with distance
/// and max speed equal to an independent computation (tests/py/vbo_reference.py, committed in
/// fixtures/road-america-run05-60s.expected.json); export → import gives the fixes back within
/// the format's resolution.
#[test]
fn real_vbo_imports_to_road_america_and_round_trips_through_export() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("ra.mcap");
    let vbo_in = fixture("road-america-run05-60s.vbo");
    roadlog_ok([
        OsStr::new("import"),
        vbo_in.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let exp: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(fixture("road-america-run05-60s.expected.json")).unwrap(),
    )
    .unwrap();
    let fixes = imported_fixes(&out);
    assert_eq!(fixes.len() as u64, exp["rows"].as_u64().unwrap());
    let f0 = &fixes[0];
    assert!((f0.latitude_deg.unwrap() - 43.797).abs() < 0.001);
    assert!(
        (f0.longitude_deg.unwrap() + 87.990).abs() < 0.001,
        "West is negative"
    );
    let dist: f64 = fixes
        .windows(2)
        .map(|w| {
            haversine_m(
                (w[0].latitude_deg.unwrap(), w[0].longitude_deg.unwrap()),
                (w[1].latitude_deg.unwrap(), w[1].longitude_deg.unwrap()),
            )
        })
        .sum();
    let max_kmh = fixes
        .iter()
        .map(|f| f.speed_mps.unwrap() * 3.6)
        .fold(0.0, f64::max);
    let ed = exp["distance_m"].as_f64().unwrap();
    assert!((dist - ed).abs() / ed < 1e-6, "{dist} vs {ed}");
    assert!((max_kmh - exp["max_speed_kmh"].as_f64().unwrap()).abs() < 1e-6);
    // utc from the creation date (local time in the file) and the rows' UTC time of day
    let t0 = f0.utc_ns.unwrap() / 1_000_000_000;
    assert_eq!(t0, 1_754_077_940, "2025-08-01T19:52:20Z");

    let vbo = dir.path().join("back.vbo");
    roadlog_ok([
        OsStr::new("export"),
        out.as_os_str(),
        "--format".as_ref(),
        "vbo".as_ref(),
        "--out".as_ref(),
        vbo.as_os_str(),
    ]);
    let again = dir.path().join("again.mcap");
    roadlog_ok([
        OsStr::new("import"),
        vbo.as_os_str(),
        "--out".as_ref(),
        again.as_os_str(),
    ]);
    let back = imported_fixes(&again);
    assert_eq!(back.len(), fixes.len());
    for (a, b) in fixes.iter().zip(&back) {
        // resolution: 1e-8 minute, 0.001 km/h, 0.001 deg, 0.01 m, 10 ms
        assert!((a.latitude_deg.unwrap() - b.latitude_deg.unwrap()).abs() < 1e-9);
        assert!((a.longitude_deg.unwrap() - b.longitude_deg.unwrap()).abs() < 1e-9);
        assert!((a.speed_mps.unwrap() - b.speed_mps.unwrap()).abs() < 0.0006 / 3.6);
        assert!((a.heading_deg.unwrap() - b.heading_deg.unwrap()).abs() < 0.0006);
        assert!((a.height_m.unwrap() - b.height_m.unwrap()).abs() < 0.006);
        assert!(a.utc_ns.unwrap().abs_diff(b.utc_ns.unwrap()) <= 5_000_000);
    }
}

/// Equal JSON, numbers within `rel` relative (or 1e-9 absolute near zero); the path of the
/// first difference otherwise.
fn json_close(
    a: &serde_json::Value,
    b: &serde_json::Value,
    rel: f64,
    path: &str,
) -> Result<(), String> {
    use serde_json::Value as V;
    match (a, b) {
        (V::Number(x), V::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            if (x - y).abs() <= rel * x.abs().max(y.abs()) || (x - y).abs() < 1e-9 {
                Ok(())
            } else {
                Err(format!("{path}: {x} != {y}"))
            }
        }
        (V::Array(x), V::Array(y)) => {
            if x.len() != y.len() {
                return Err(format!("{path}: {} items != {}", x.len(), y.len()));
            }
            x.iter()
                .zip(y)
                .enumerate()
                .try_for_each(|(i, (p, q))| json_close(p, q, rel, &format!("{path}[{i}]")))
        }
        (V::Object(x), V::Object(y)) => {
            let kx: Vec<_> = x.keys().collect();
            let ky: Vec<_> = y.keys().collect();
            if kx != ky {
                return Err(format!("{path}: keys {kx:?} != {ky:?}"));
            }
            x.iter()
                .try_for_each(|(k, v)| json_close(v, &y[k], rel, &format!("{path}.{k}")))
        }
        _ if a == b => Ok(()),
        _ => Err(format!("{path}: {a} != {b}")),
    }
}

/// `roadlog analyze --json` of each golden fixture equals its committed expected output:
/// numbers within 1e-9 relative (the analyses are deterministic; the tolerance only absorbs
/// the last digit of float formatting), everything else exactly.
#[test]
fn analyze_json_of_golden_fixtures_matches_expected() {
    for name in ["sim-coastdown-dyno", "sim-drive-60s"] {
        let f = fixture(&format!("{name}.mcap"));
        let out = roadlog_ok([OsStr::new("analyze"), OsStr::new("--json"), f.as_os_str()]);
        let got: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let expected_path = fixture(&format!("{name}.analyze.json"));
        if std::env::var_os("ROADLOG_BLESS").is_some() {
            std::fs::write(
                &expected_path,
                serde_json::to_string_pretty(&got).unwrap() + "\n",
            )
            .unwrap();
        }
        let text = std::fs::read_to_string(&expected_path)
            .unwrap_or_else(|_| panic!("missing expected file {}", expected_path.display()));
        let expected: serde_json::Value = serde_json::from_str(&text).unwrap();
        if let Err(e) = json_close(&got, &expected, 1e-9, name) {
            panic!("analyze output of {name} changed ({e}); bless it if intended");
        }
    }
    // The coast-down fixture's numbers are the simulator's truth within the stated limits.
    let text = std::fs::read_to_string(fixture("sim-coastdown-dyno.analyze.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let crr = v["coastdown"]["crr"].as_f64().unwrap();
    let cd = v["coastdown"]["cd"].as_f64().unwrap();
    assert!((crr / 0.0109 - 1.0).abs() < 0.05, "{crr}");
    assert!((cd / 0.4792 - 1.0).abs() < 0.05, "{cd}");
    assert_eq!(v["coastdown"]["pairs"], 1);
    assert!((v["dyno"]["peak_torque_nm"].as_f64().unwrap() - 12.9).abs() < 0.2);
    assert_eq!(v["dyno"]["gears"].as_array().unwrap().len(), 4);
    assert!(
        v["drive_cycle"].is_null(),
        "no drive in this fixture: null, not zero"
    );
}

/// The whole demo session (seed 1, a fixed start) analysed offline gives exactly the committed
/// `analyze --json`, byte for byte: refactors of the pipeline, the codec or the analyses may
/// not change a digit (set ROADLOG_BLESS=1 to rewrite it after an intended change).
#[test]
fn analyze_json_of_the_seeded_demo_is_byte_identical() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("demo");
    let files = common::seeded_demo(&out, "drive,coastdown,dyno");
    assert_eq!(files.len(), 1, "{files:?}");
    let got = roadlog_ok([
        OsStr::new("analyze"),
        OsStr::new("--json"),
        files[0].as_os_str(),
    ])
    .stdout;
    let expected_path = fixture("demo-seed1.analyze.json");
    if std::env::var_os("ROADLOG_BLESS").is_some() {
        std::fs::write(&expected_path, &got).unwrap();
    }
    let expected = std::fs::read(&expected_path).unwrap();
    assert!(
        got == expected,
        "analyze --json of the seeded demo changed ({} vs {} bytes); bless it if intended",
        got.len(),
        expected.len()
    );
}
