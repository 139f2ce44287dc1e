//! Round trips through other tools' formats keep the results: what `export` writes, `import`
//! reads back, and the analyses of the re-imported file equal the original's within the
//! rounding of the format.

use crate::common;

use common::roadlog_ok;
use serde_json::Value;
use std::ffi::OsStr;
use std::path::Path;

fn demo(dir: &Path) -> Vec<std::path::PathBuf> {
    common::seeded_demo(dir, "drive,coastdown,dyno")
}

fn analyze(files: &[&Path]) -> Value {
    let mut args = vec![OsStr::new("analyze"), OsStr::new("--json")];
    args.extend(files.iter().map(|f| f.as_os_str()));
    serde_json::from_slice(&roadlog_ok(args).stdout).unwrap()
}

fn num(v: &Value, path: &[&str]) -> f64 {
    let mut x = v;
    for k in path {
        x = &x[*k];
    }
    x.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number: {x}"))
}

/// `a` and `b` agree within `rel` of `a`.
fn close(what: &str, a: f64, b: f64, rel: f64) {
    assert!(
        (a - b).abs() <= rel * a.abs().max(1e-9),
        "{what}: {a} before, {b} after the round trip (tolerance {rel})"
    );
}

/// `.vbo` keeps every recorded field it has a column for: the brake-trigger and DGPS bits of
/// `sats` (+64, +128, as Racelogic writes them), the accelerations (`Longacc`, `Latacc`, g)
/// and the receiver's distance. Before, the flags were dropped on export and masked off on
/// import: the re-imported demo had 0 valid coast-down runs of 6 ("deceleration 1.99 m/s²
/// above 0.2 g: braking?") and its 6 coast-down manoeuvres counted as drive micro-trips.
#[test]
fn vbo_export_then_import_gives_the_same_analyses() {
    let dir = tempfile::tempdir().unwrap();
    let files = demo(&dir.path().join("demo"));
    let vbo = dir.path().join("x.vbo");
    let back = dir.path().join("back.mcap");
    let mut args = vec![OsStr::new("export")];
    args.extend(files.iter().map(|f| f.as_os_str()));
    args.extend([
        OsStr::new("--format"),
        OsStr::new("vbo"),
        OsStr::new("--out"),
        vbo.as_os_str(),
    ]);
    roadlog_ok(args);
    let text = std::fs::read_to_string(&vbo).unwrap();
    assert!(
        text.contains("Longacc Latacc distance"),
        "the .vbo has the acceleration and distance columns"
    );
    roadlog_ok([
        OsStr::new("import"),
        vbo.as_os_str(),
        OsStr::new("--out"),
        back.as_os_str(),
    ]);
    let refs: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    let a = analyze(&refs);
    let b = analyze(&[&back]);

    // Counts and verdicts exactly.
    for path in [
        &["coastdown", "valid_runs"][..],
        &["coastdown", "pairs"],
        &["coastdown", "accepted"],
        &["drive_cycle", "excluded_coastdown_microtrips"],
    ] {
        let (x, y) = (&a[path[0]][path[1]], &b[path[0]][path[1]]);
        assert_eq!(x, y, "{path:?}");
    }
    assert_eq!(
        a["coastdown"]["valid_runs"], 6,
        "the demo's 6 runs are valid"
    );
    assert_eq!(
        a["drive_cycle"]["microtrips"].as_array().map(Vec::len),
        b["drive_cycle"]["microtrips"].as_array().map(Vec::len)
    );
    // Numbers within the format's rounding (speed 0.001 km/h, time 1 ms, height and vertical
    // velocity 1 mm (/s), accelerations 0.0001 g).
    for (path, rel) in [
        (&["coastdown", "crr"][..], 1e-3),
        (&["coastdown", "cd"], 1e-3),
        (&["coastdown", "f0_n"], 1e-3),
        (&["coastdown", "f2_n_per_mps2"], 1e-3),
        (&["coastdown", "precision_pct"], 0.05),
        (&["drive_cycle", "distance_km"], 1e-5),
        (&["drive_cycle", "duration_s"], 1e-6),
        (&["power", "rms_kw"], 1e-5),
        (&["power", "rms_positive_kw"], 1e-5),
        (&["power", "peak_kw"], 1e-3),
        (&["power", "energy_traction_wh"], 1e-5),
    ] {
        close(&format!("{path:?}"), num(&a, path), num(&b, path), rel);
    }
}

fn export(files: &[std::path::PathBuf], format: &str, out: &Path) -> String {
    common::export(files, format, out);
    std::fs::read_to_string(out).unwrap()
}

/// A dyno drives the cycle CSV as a schedule: standing is exactly 0 (before, no row was 0:
/// the smoothed speed's minimum was 0.02 km/h) and the cycle ends at rest (it ended at
/// 4.63 km/h).
#[test]
fn cycle_csv_stands_at_exactly_zero_and_ends_at_rest() {
    let dir = tempfile::tempdir().unwrap();
    let files = demo(&dir.path().join("demo"));
    let text = export(&files, "cycle-csv", &dir.path().join("cycle.csv"));
    let speeds: Vec<f64> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(1).unwrap().parse().unwrap())
        .collect();
    assert!(speeds.len() > 4000, "{}", speeds.len());
    let standing = speeds.iter().filter(|&&v| v == 0.0).count();
    assert!(standing > 300, "{standing} seconds at exactly 0");
    assert!(
        speeds.iter().all(|&v| v == 0.0 || v >= 1.0),
        "no speed between 0 and the 1 km/h idle threshold"
    );
    assert_eq!(speeds.last(), Some(&0.0), "the cycle ends at rest");
}

/// `--format fastsim-csv` loads in NREL FASTSim 3.1 (`fastsim.Cycle.from_file`) as it is,
/// and FASTSim finds the same micro-trips and distance. FASTSim's micro-trips are "moving,
/// then the idle after it", with the idle before the first start as one of its own; the study's
/// are "idle, then moving": the count compared is of FASTSim's micro-trips that move.
#[test]
fn fastsim_loads_the_fastsim_csv_with_the_same_microtrips_and_distance() {
    let dir = tempfile::tempdir().unwrap();
    let files = demo(&dir.path().join("demo"));
    let csv = dir.path().join("cycle-fastsim.csv");
    export(&files, "fastsim-csv", &csv);
    let refs: Vec<&Path> = files.iter().map(|f| f.as_path()).collect();
    let a = analyze(&refs);
    let ours = a["drive_cycle"]["microtrips"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["coastdown"] == false)
        .count();
    let script = r#"
import json, sys, warnings
warnings.simplefilter("ignore")
import fastsim
c = fastsim.Cycle.from_file(sys.argv[1])
trips = c.to_microtrips()
moving = [m for m in trips if any(v > 0 for v in m.to_dict()["speed_meters_per_second"])]
d = c.to_dict()
t, v = d["time_seconds"], d["speed_meters_per_second"]
dist = sum(v[i] * (t[i] - t[i - 1]) for i in range(1, len(t)))
print(json.dumps({"microtrips": len(trips), "moving": len(moving), "distance_m": dist}))
"#;
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&csv)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "FASTSim 3.1 could not load the file (pip install fastsim==3.1.0): {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let f: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(f["moving"].as_u64(), Some(ours as u64), "{f}");
    assert_eq!(ours, 8, "the demo drives Table 1's eight micro-trips");
    close(
        "distance, FASTSim against roadlog's drive cycle",
        num(&a, &["drive_cycle", "distance_km"]) * 1000.0,
        num(&f, &["distance_m"]),
        0.005,
    );
}

/// Every message of every JSON channel of a demo recording validates against its own
/// channel schema (Python `jsonschema`, Draft 2020-12). Before, half of
/// `/analysis/coastdown/state` failed: its schema, inferred from the first message, typed
/// `since_s` and `v_start_kmh` as numbers, and idle states carry null. (The coast-down and
/// dyno parts hold every kind of channel; the 80-minute drive would only add 100 Hz power
/// messages, and 60 s of validation.) The decoded CAN channels are protobuf since issue 18;
/// Python's protobuf runtime reads them by their own schema in `tests/it/end_to_end.rs`.
#[test]
fn every_json_message_validates_against_its_channel_schema() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("demo"), "coastdown,dyno");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/validate_json_channels.py");
    let out = std::process::Command::new("python3")
        .arg(&script)
        .arg(&files[0])
        .output()
        .expect("python3 runs");
    common::assert_success(&out);
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    let checked = r["checked"].as_object().unwrap();
    for topic in [
        "/analysis/coastdown/state",
        "/analysis/power",
        "/analysis/report",
        "/roadlog/status",
        "/roadlog/events",
    ] {
        assert!(
            checked.get(topic).and_then(Value::as_u64).unwrap_or(0) > 0,
            "{topic} checked: {r}"
        );
    }
    assert_eq!(r["failures"], serde_json::json!([]), "{r}");
}

/// `inspect --json` gives every nanosecond time also as UTC text (JavaScript reads numbers
/// above 2^53 inexactly: 1765800000010000001 comes back as …010000000), and gaps only for
/// channels that come at a steady rate. Before, the coast-down verdicts had "gaps" (longest
/// 556 s) and `/analysis/power`'s nominal period was 0.020 s (its samples come in pairs).
#[test]
fn inspect_json_times_survive_javascript_and_gaps_are_for_periodic_channels() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("demo"), "coastdown,dyno");
    let out = roadlog_ok([
        OsStr::new("inspect"),
        OsStr::new("--json"),
        files[0].as_os_str(),
    ]);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    // The UTC text carries every nanosecond: rebuild the number from it.
    let ns_of = |utc: &str| -> u64 {
        let (date_time, frac) = utc.trim_end_matches('Z').split_once('.').unwrap();
        let (date, time) = date_time.split_once('T').unwrap();
        let d: Vec<i64> = date.split('-').map(|x| x.parse().unwrap()).collect();
        let h: Vec<i64> = time.split(':').map(|x| x.parse().unwrap()).collect();
        let secs = roadlog::core::time::days_from_civil(d[0], d[1], d[2]) * 86_400
            + h[0] * 3600
            + h[1] * 60
            + h[2];
        secs as u64 * 1_000_000_000 + frac.parse::<u64>().unwrap()
    };
    assert_eq!(
        ns_of(v["start_utc"].as_str().unwrap()),
        v["start_ns"].as_u64().unwrap()
    );
    let channels = v["channels"].as_array().unwrap();
    let ch = |topic: &str| {
        channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic}"))
    };
    for c in channels {
        for k in ["first", "last"] {
            let utc = c[format!("{k}_utc")].as_str().unwrap();
            assert_eq!(ns_of(utc), c[format!("{k}_ns")].as_u64().unwrap(), "{c}");
        }
    }
    for events in [
        "/analysis/coastdown",
        "/analysis/coastdown/run",
        "/roadlog/events",
    ] {
        let c = ch(events);
        assert_eq!(c["periodic"], false, "{c}");
        assert_eq!(c["gaps"], 0, "{c}");
    }
    let power = ch("/analysis/power");
    assert_eq!(power["periodic"], true);
    assert!(
        (power["nominal_period_s"].as_f64().unwrap() - 0.01).abs() < 1e-9,
        "{power}"
    );
    assert!(
        (power["rate_hz"].as_f64().unwrap() - 100.0).abs() < 0.5,
        "{power}"
    );
    assert_eq!(power["gaps"], 0, "{power}");
    let fix = ch("/gnss/fields");
    assert!(
        (fix["nominal_period_s"].as_f64().unwrap() - 0.01).abs() < 1e-9,
        "{fix}"
    );
}

/// Without a drive cycle there is no power requirement: `--parts coastdown,dyno` used to say
/// the motor "meets both power and torque" with power from the coast-down manoeuvres.
#[test]
fn the_motor_check_judges_power_only_on_a_drive_cycle() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("demo"), "coastdown,dyno");
    let a = analyze(&[files[0].as_path()]);
    let m = &a["motor"];
    assert!(a["drive_cycle"].is_null(), "{}", a["drive_cycle"]);
    assert!(
        a["power"]["rms_kw"].as_f64().is_some(),
        "the power table still shows the runs"
    );
    assert_eq!(m["power_ok"], Value::Null, "{m}");
    assert_eq!(m["required_power_kw"], Value::Null, "{m}");
    assert_eq!(m["torque_ok"], true, "{m}");
    assert!(
        m["verdict"].as_str().unwrap().contains("no drive cycle"),
        "{m}"
    );
}

/// The text of `analyze` reads as text: no space before a comma or semicolon where a unit is
/// empty (it printed `Crr 0.01127 , Cd 0.4798 ;`), and counts agree with their noun.
#[test]
fn analyze_text_has_no_stray_spaces() {
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("demo"), "coastdown,dyno");
    let out = roadlog_ok([OsStr::new("analyze"), files[0].as_os_str()]);
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text
        .lines()
        .find(|l| l.starts_with("coast-down:"))
        .expect("a coast-down line");
    assert!(!line.contains(" ,") && !line.contains(" ;"), "{line}");
    assert!(!line.contains(" 1 pairs"), "{line}");
    assert!(line.contains("Crr 0.0"), "{line}");
}

/// `import X --out name.mcap` with a bare file name writes `./name.mcap` (it failed with
/// "recording folder : cannot open a new file" and left `name.mcap.active`), and a second
/// import to the same name is refused naming the file, with nothing left behind.
#[test]
fn import_to_a_bare_file_name_in_the_current_folder() {
    let dir = tempfile::tempdir().unwrap();
    let vbo = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/road-america-run05-60s.vbo");
    let run = || {
        common::bin()
            .current_dir(dir.path())
            .arg("import")
            .arg(&vbo)
            .args(["--out", "name.mcap"])
            .output()
            .unwrap()
    };
    let first = run();
    common::assert_success(&first);
    assert!(dir.path().join("name.mcap").is_file());
    let second = run();
    assert!(!second.status.success());
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(err.contains("name.mcap") && err.contains("exists"), "{err}");
    let left: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(left, ["name.mcap"], "nothing else is left behind");
}

/// Foxglove's TypeScript reader (`@mcap/core` from npm, tests/js, installed by `.ci/run`)
/// reads a recording of the recorder's own chunked writer both ways: indexed (summary,
/// chunk indexes, message indexes) and streamed with every CRC checked, to the same messages
/// per topic as the Rust `mcap` crate reads.
#[test]
fn the_typescript_mcap_reader_reads_every_message_indexed_and_streamed() {
    let js = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/js");
    assert!(
        js.join("node_modules/@mcap/core").is_dir(),
        "install the test readers: npm ci --prefix tests/js (nodejs and npm from Debian)"
    );
    let dir = tempfile::tempdir().unwrap();
    let files = common::seeded_demo(&dir.path().join("demo"), "coastdown,dyno");
    let out = std::process::Command::new("node")
        .arg(js.join("check_mcap.mjs"))
        .arg(&files[0])
        .output()
        .expect("node runs");
    common::assert_success(&out);
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut ours = std::collections::BTreeMap::<String, u64>::new();
    for m in common::read_messages(&files[0]) {
        *ours.entry(m.topic).or_default() += 1;
    }
    let total: u64 = ours.values().sum();
    assert!(total > 10_000, "{total}");
    assert_eq!(v["indexed"], total, "{v}");
    assert_eq!(v["streamed"], total, "{v}");
    assert_eq!(v["statistics_messages"], total, "{v}");
    assert_eq!(v["footer"], true);
    assert!(v["chunks"].as_u64().unwrap() >= 2, "{v}");
    for (topic, n) in &ours {
        assert_eq!(v["topics"][topic], *n, "{topic}: {v}");
    }
}
