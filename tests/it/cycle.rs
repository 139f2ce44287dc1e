//! `roadlog cycle build|stats` on three simulated shifts of mixed driving (40 % of the time
//! congested, 30 % urban, 20 % arterial, 10 % free-flow, micro-trips of 150–700 s at random
//! mean speeds within each condition's band, in hour-long files): the cycle's statistics
//! match the data set's within 5 %, the data set's traffic classes have the proportions the
//! simulator was built with, the cycle's follow them as closely as whole micro-trips allow,
//! one seed gives one cycle, and the cycle replays through `analyze` with the same distance
//! and speeds.

use crate::common;

use common::{bin, mcaps, python_check, roadlog_ok};
use roadlog::sources::sim::cycle::TABLE_1;

const MIX: [f64; 4] = [0.4, 0.3, 0.2, 0.1];
/// The longest simulated micro-trip: 700 s, or up to 150 s more when it ends its class.
const LONGEST_S: f64 = 850.0;
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Three simulated shifts of mixed driving (3 × 4 852 s of micro-trips), hour-long files.
fn recordings() -> &'static Vec<PathBuf> {
    static R: OnceLock<Vec<PathBuf>> = OnceLock::new();
    R.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep().join("rec");
        // A shift lasts as long as the study's eight micro-trips.
        let session: f64 = TABLE_1.iter().map(|m| m.duration_s).sum();
        let duration = format!("{}s", (3.0 * session + 4.0).ceil());
        roadlog_ok([
            "demo",
            "--speedup",
            "max",
            "--repeat",
            "--parts",
            "drive",
            "--traffic-mix",
            "0.4,0.3,0.2,0.1",
            "--duration",
            &duration,
            "--no-live",
            "--quiet",
            "--no-analysis",
            "--max-file-minutes",
            "60",
            "--start-unix-s",
            "1765800000",
            "--out",
            &dir.display().to_string(),
        ]);
        let files = mcaps(&dir);
        assert!(files.len() >= 4, "{files:?}");
        files
    })
}

fn build(seed: u64, extra: &[&str]) -> (PathBuf, Value, String) {
    let out = tempfile::tempdir().unwrap().keep().join("cycle");
    let o = bin()
        .args(["cycle", "build"])
        .args(recordings())
        .args(["--seed", &seed.to_string(), "--out"])
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // The progress bar is for terminals: nothing of it on a pipe.
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!err.contains("reading") && !err.contains('\u{1b}'), "{err}");
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("cycle.json")).unwrap()).unwrap();
    (out, j, String::from_utf8_lossy(&o.stdout).into_owned())
}

/// The cycle of seed 1 with the default settings, built once.
fn first() -> &'static (PathBuf, Value, String) {
    static B: OnceLock<(PathBuf, Value, String)> = OnceLock::new();
    B.get_or_init(|| build(1, &[]))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn cycle_statistics_are_within_5_percent_of_the_data_set() {
    let (_, j, stdout) = first();
    let (c, d) = (&j["cycle"], &j["data_set"]);
    for k in [
        "mean_speed_kmh",
        "idle_share",
        "rpa_mps2",
        "pke_mps2",
        "running_speed_kmh",
    ] {
        let rel = (f(&c[k]) - f(&d[k])).abs() / f(&d[k]);
        eprintln!(
            "{k}: cycle {} data set {} ({:+.2} %)",
            c[k],
            d[k],
            100.0 * rel
        );
        assert!(rel < 0.05, "{k}: cycle {} data set {}", c[k], d[k]);
        // Printed side by side.
        assert!(stdout.lines().any(|l| l.starts_with(k)), "{k} not printed");
    }
    let target = f(&j["target_s"]);
    assert_eq!(target, 79.0 * 60.0);
    assert!((f(&c["duration_s"]) - target).abs() / target < 0.1);
    // The search improved on a random candidate.
    assert!(f(&j["score"]) <= f(&j["first_candidate_score"]));
    // Every chosen micro-trip is a real one, used once, and the table adds up.
    let trips = j["microtrips"].as_array().unwrap();
    let total: f64 = trips.iter().map(|m| f(&m["duration_s"])).sum();
    assert!((total - f(&c["duration_s"])).abs() < 1e-9);
    let mut keys: Vec<(String, i64)> = trips
        .iter()
        .map(|m| (m["source"].to_string(), f(&m["source_start_s"]) as i64))
        .collect();
    keys.sort();
    keys.dedup();
    assert_eq!(keys.len(), trips.len(), "a micro-trip chosen twice");
    // Every offered micro-trip is listed with its statistics (SAFD included); the chosen
    // ones carry their place in the cycle, and the durations of all add up to the data set.
    let offered = j["offered"].as_array().unwrap();
    let total: f64 = offered.iter().map(|m| f(&m["duration_s"])).sum();
    assert!((total - f(&d["duration_s"])).abs() < 1e-9);
    let placed = offered
        .iter()
        .filter(|m| m["cycle_order"].is_number())
        .count();
    assert_eq!(placed, trips.len());
    assert!(
        offered
            .iter()
            .all(|m| m["safd"].as_array().unwrap().len() == 42)
    );
}

#[test]
fn class_shares_follow_the_known_proportions() {
    let (_, j, _) = first();
    let data: Vec<f64> = j["class_share_data_set"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let cycle: Vec<f64> = j["class_share_cycle"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    let dur = f(&j["cycle"]["duration_s"]);
    for c in 0..4 {
        // The recordings hold the simulator's proportions (to the seconds of idle that
        // segmentation moves between neighbouring micro-trips).
        assert!(
            (data[c] - MIX[c]).abs() < 0.01,
            "class {c}: data set {:.4}, simulated {:.4}",
            data[c],
            MIX[c]
        );
        // Whole micro-trips: a class can miss its share by up to half its longest one
        // (0.5 × 850 s / 79 min ≈ 9 points) if the criterion ignored class shares; with its
        // class-share term the search lands within 3 points here.
        assert!(0.5 * LONGEST_S / dur > 0.03);
        let tol = 0.03;
        eprintln!(
            "class {c}: cycle {:.4} data {:.4} (tolerance {tol:.3})",
            cycle[c], data[c]
        );
        assert!(
            (cycle[c] - data[c]).abs() <= tol,
            "class {c}: cycle {:.4}, data {:.4}, tolerance {tol:.4}",
            cycle[c],
            data[c]
        );
    }
}

#[test]
fn one_seed_one_cycle() {
    let (a, _, _) = first();
    let (b, _, _) = build(1, &[]);
    let read = |p: &Path| std::fs::read(p).unwrap();
    assert_eq!(read(&a.join("cycle.csv")), read(&b.join("cycle.csv")));
    assert_eq!(
        read(&a.join("microtrips.csv")),
        read(&b.join("microtrips.csv"))
    );
    // Another seed is another search, held to the same criterion.
    let (_, j, _) = build(2, &["--candidates", "5000"]);
    let (c, d) = (&j["cycle"], &j["data_set"]);
    for k in ["mean_speed_kmh", "idle_share", "rpa_mps2", "pke_mps2"] {
        assert!((f(&c[k]) - f(&d[k])).abs() / f(&d[k]) < 0.05, "seed 2: {k}");
    }
}

#[test]
fn the_cycle_replays_through_analyze() {
    let (dir, j, _) = first();
    // The MCAP written beside the CSV, and the CSV imported: both valid for Python's reader
    // and analysed into the same drive cycle.
    let imported = dir.with_file_name("imported.mcap");
    roadlog_ok([
        "import".as_ref(),
        dir.join("cycle.csv").as_os_str(),
        "--out".as_ref(),
        imported.as_os_str(),
    ]);
    let mut cycles = vec![];
    for m in [dir.join("cycle.mcap"), imported] {
        python_check(&m, &["--expect-topic", "/gnss/fields", "--gnss-rate", "10"]);
        let a = roadlog_ok(["analyze".as_ref(), "--json".as_ref(), m.as_os_str()]);
        let r: Value = serde_json::from_slice(&a.stdout).unwrap();
        cycles.push(r["drive_cycle"].clone());
    }
    // Same speeds at another start time (the MCAP starts at the first chosen micro-trip's
    // UTC, the import at 2000-01-01): equal but for float rounding of the time base, which
    // can move a sample across a mode threshold.
    assert!(
        close(&cycles[0], &cycles[1]),
        "cycle.mcap and the imported CSV differ:\n{}\n{}",
        cycles[0],
        cycles[1]
    );
    let dc = &cycles[0];
    let c = &j["cycle"];
    let rel = |a: f64, b: f64| (a - b).abs() / b;
    assert!(
        rel(f(&dc["distance_km"]), f(&c["distance_km"])) < 0.005,
        "distance {} vs {}",
        dc["distance_km"],
        c["distance_km"]
    );
    assert!((f(&dc["max_speed_kmh"]) - f(&c["max_speed_kmh"])).abs() < 0.5);
    assert!(rel(f(&dc["mean_speed_kmh"]), f(&c["mean_speed_kmh"])) < 0.01);
    // The same micro-trips come out of the replay.
    assert_eq!(
        dc["microtrips"].as_array().unwrap().len(),
        j["microtrips"].as_array().unwrap().len()
    );
    for (got, want) in dc["microtrips"]
        .as_array()
        .unwrap()
        .iter()
        .zip(j["microtrips"].as_array().unwrap())
    {
        assert!(
            (f(&got["distance_m"]) - f(&want["distance_m"])).abs()
                < 0.01 * f(&want["distance_m"]) + 5.0
        );
    }
}

/// Equal structure, numbers within 1e-3 (relative or absolute).
fn close(a: &Value, b: &Value) -> bool {
    close_at(a, b, "")
}

/// Equal within float rounding; a mode share (`*_share`) within 0.25 %-points: a sample whose
/// acceleration sits at a ±0.1 m/s² threshold can fall either side (a smooth driver passes the
/// thresholds gently: up to a dozen of a micro-trip's thousands of samples).
fn close_at(a: &Value, b: &Value, key: &str) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            let tol = if key.ends_with("_share") {
                2.5e-3
            } else {
                1e-3
            };
            (x - y).abs() <= tol * x.abs().max(y.abs()).max(1.0)
        }
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(a, b)| close_at(a, b, key))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len()
                && x.iter()
                    .all(|(k, v)| y.get(k).is_some_and(|w| close_at(v, w, k)))
        }
        _ => a == b,
    }
}

#[test]
fn stats_of_the_csv_and_of_the_recording() {
    let (dir, j, _) = first();
    let o = roadlog_ok([
        "cycle".as_ref(),
        "stats".as_ref(),
        dir.join("cycle.csv").as_os_str(),
        "--json".as_ref(),
    ]);
    let s: Value = serde_json::from_slice(&o.stdout).unwrap();
    // The CSV holds speeds to 0.01 km/h.
    for k in [
        "duration_s",
        "distance_km",
        "mean_speed_kmh",
        "idle_share",
        "rpa_mps2",
        "pke_mps2",
    ] {
        let (a, b) = (f(&s[k]), f(&j["cycle"][k]));
        assert!((a - b).abs() <= 1e-3 * b.abs() + 1e-4, "{k}: {a} vs {b}");
    }
    let safd: f64 = s["safd"].as_array().unwrap().iter().map(f).sum();
    assert!((safd - 1.0).abs() < 1e-9);
    // A text table for people.
    let o = roadlog_ok([
        "cycle".as_ref(),
        "stats".as_ref(),
        dir.join("cycle.mcap").as_os_str(),
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("mean_speed_kmh") && text.contains("SAFD"),
        "{text}"
    );
}

#[test]
fn the_report_shows_the_built_cycle() {
    let (dir, j, _) = first();
    let out = dir.with_file_name("report");
    let o = bin()
        .arg("report")
        .args(recordings())
        .arg("--cycle")
        .arg(dir.join("cycle.csv"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("<figure id=\"fig1b-built-cycle\"><svg"));
    assert!(html.contains("<table id=\"built-cycle-stats\">"));
    assert!(html.contains("<table id=\"built-cycle-microtrips\">"));
    let csv = std::fs::read_to_string(out.join("built-cycle-stats.csv")).unwrap();
    let row = csv
        .lines()
        .find(|l| l.starts_with("mean_speed_kmh,"))
        .unwrap()
        .to_string();
    let cycle: f64 = row.split(',').nth(1).unwrap().parse().unwrap();
    assert!(
        (cycle - f(&j["cycle"]["mean_speed_kmh"])).abs() < 0.01,
        "{row}"
    );
}

#[test]
fn classes_from_the_config_and_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[cycle]\ncandidates = 2000\nclasses = [{ name = \"slow\", below_kmh = 15.0 }, { name = \"fast\" }]\n",
    )
    .unwrap();
    let (out, j, _) = build(1, &["--config", cfg.to_str().unwrap()]);
    assert_eq!(j["classes"].as_array().unwrap().len(), 2);
    let classes = std::fs::read_to_string(out.join("classes.csv")).unwrap();
    assert_eq!(classes.lines().count(), 3, "{classes}");
    // Thresholds out of order: one line naming the file, line and key.
    std::fs::write(
        &cfg,
        "[cycle]\nclasses = [{ name = \"a\", below_kmh = 30.0 }, { name = \"b\", below_kmh = 10.0 }, { name = \"c\" }]\n",
    )
    .unwrap();
    let o = bin()
        .args(["cycle", "build"])
        .arg(&recordings()[0])
        .arg("--out")
        .arg(dir.path().join("x"))
        .arg("--config")
        .arg(&cfg)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("c.toml:") && err.contains("cycle.classes"),
        "{err}"
    );
    // A recording without micro-trips.
    let coast = Path::new(env!("CARGO_MANIFEST_DIR")).join("fixtures/sim-coastdown-dyno.mcap");
    let o = bin()
        .args(["cycle", "build"])
        .arg(&coast)
        .arg("--out")
        .arg(dir.path().join("y"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no drive-cycle micro-trip"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // Not a cycle.
    let junk = dir.path().join("junk.csv");
    std::fs::write(&junk, "a,b\n1,2\n").unwrap();
    let o = bin().args(["cycle", "stats"]).arg(&junk).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("time_s,speed_kmh"));
}

/// The steepest rise and fall (m/s²) of a `time_s,speed_kmh` CSV, its last speed (km/h), and
/// the steepest fall of its last 10 s.
fn steps(csv: &str) -> (f64, f64, f64, f64) {
    let v: Vec<f64> = csv
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(1)?.parse::<f64>().ok())
        .map(|k| k / 3.6)
        .collect();
    let (up, down) = roadlog::core::analysis::cycle_schedule::steepest(&v);
    let tail = &v[v.len().saturating_sub(10)..];
    let (_, tail_down) = roadlog::core::analysis::cycle_schedule::steepest(tail);
    (
        up,
        down,
        v.last().copied().unwrap_or(f64::NAN) * 3.6,
        tail_down,
    )
}

/// A recording stopped on the move (as by SIGINT): its last micro-trip is ended on a ramp
/// within the braking envelope, not forced to rest in one second (−3.94 m/s² before), in
/// `export --format cycle-csv`, in `cycle build` from the files and from the lake; no step of
/// a schedule exceeds the `[cycle]` limits; the statistics are those of the written CSV.
#[test]
fn a_recording_cut_on_the_move_ends_within_the_braking_envelope() {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec");
    roadlog_ok([
        "demo",
        "--speedup",
        "max",
        "--parts",
        "drive",
        "--duration",
        "320s",
        "--no-live",
        "--quiet",
        "--start-unix-s",
        "1765800000",
        "--out",
        rec.to_str().unwrap(),
    ]);
    let files = mcaps(&rec);
    let last_speed = files
        .iter()
        .flat_map(|f| common::read_messages(f))
        .filter_map(|m| match m.payload() {
            Some(roadlog::core::event::Payload::Gnss(g)) => g.speed_mps,
            _ => None,
        })
        .last()
        .unwrap();
    assert!(
        last_speed > 1.8,
        "the recording ends on the move: {last_speed} m/s"
    );
    let csv = dir.path().join("c.csv");
    roadlog_ok([
        "export",
        rec.to_str().unwrap(),
        "--format",
        "cycle-csv",
        "--out",
        csv.to_str().unwrap(),
    ]);
    let (up, down, last, tail) = steps(&std::fs::read_to_string(&csv).unwrap());
    assert!(up <= 3.0 && down <= 3.0, "+{up} -{down}");
    assert_eq!(last, 0.0);
    let ramp = roadlog::core::analysis::cycle_schedule::TRUNCATED_RAMP_MPS2;
    assert!(tail <= ramp + 0.01, "the cut trip ends at {tail} m/s²");
    // `cycle build` from the recording, with the default limits and stricter ones.
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[cycle]\ncandidates = 50\nmax_accel_mps2 = 1.2\nmax_decel_mps2 = 1.0\n",
    )
    .unwrap();
    let lake = dir.path().join("lake");
    roadlog_ok([
        "index",
        rec.to_str().unwrap(),
        "--out",
        lake.to_str().unwrap(),
    ]);
    for (input, extra, limit_up, limit_down) in [
        (&rec, vec![], 3.0, 3.0),
        (&rec, vec!["--config", cfg.to_str().unwrap()], 1.2, 1.0),
        (&lake, vec![], 3.0, 3.0),
    ] {
        let out = dir
            .path()
            .join(format!("cyc{limit_down}{}", input.ends_with("lake")));
        let mut args = vec![
            "cycle",
            "build",
            input.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend(["--duration", "5m", "--candidates", "50"]);
        args.extend(extra.iter().copied());
        roadlog_ok(args);
        let text = std::fs::read_to_string(out.join("cycle.csv")).unwrap();
        let (up, down, last, _) = steps(&text);
        assert!(
            up <= limit_up && down <= limit_down,
            "{input:?}: +{up} -{down}"
        );
        assert_eq!(last, 0.0);
        let j: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("cycle.json")).unwrap())
                .unwrap();
        assert!(
            (f(&j["max_decel_mps2"]) - down).abs() < 1e-9,
            "{}",
            j["max_decel_mps2"]
        );
        assert!(j["ramped_microtrips"].as_u64().unwrap() >= 1, "{input:?}");
        // The statistics are the written CSV's.
        let o = roadlog_ok([
            "cycle",
            "stats",
            out.join("cycle.csv").to_str().unwrap(),
            "--json",
        ]);
        let s: Value = serde_json::from_slice(&o.stdout).unwrap();
        for k in [
            "duration_s",
            "distance_km",
            "mean_speed_kmh",
            "rpa_mps2",
            "pke_mps2",
        ] {
            assert!(
                (f(&s[k]) - f(&j["cycle"][k])).abs() < 1e-9,
                "{k}: {} vs {}",
                s[k],
                j["cycle"][k]
            );
        }
    }
}
