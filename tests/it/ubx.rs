//! u-blox UBX captures: the real receivers' files in `fixtures/ubx/` (BSD-3-Clause, from
//! pyubx2) decode value for value as pyubx2 decodes them, what is interleaved is counted, a
//! damaged frame is rejected alone and damaged bytes never invent a fix.

use crate::common;
use crate::common::ubx_reference;

use common::roadlog_ok;
use std::ffi::OsStr;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/ubx")
        .join(name)
}

fn reference(args: &[&OsStr]) -> serde_json::Value {
    ubx_reference::json(args)
}

/// `roadlog import` of one file: the summary line it printed.
fn import(input: &Path, out: &Path) -> String {
    let o = roadlog_ok([
        OsStr::new("import"),
        input.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .next()
        .unwrap_or_default()
        .to_string()
}

/// The number before `what` in an import summary ("39 fixes, …").
fn count(summary: &str, what: &str) -> u64 {
    // After the file's name, which may hold the same words.
    let summary = summary.split_once(": ").map_or(summary, |(_, s)| s);
    let at = summary
        .find(what)
        .unwrap_or_else(|| panic!("{what:?} in {summary}"));
    summary[..at]
        .trim_end()
        .rsplit([' ', '('])
        .next()
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("a count before {what:?} in {summary}"))
}

const CAPTURES: [&str; 5] = [
    "pygpsdata-ALL.log",
    "pygpsdata-BADCK2.log",
    "pygpsdata-MIXED-RTCM3.log",
    "pygpsdata-MIXED.log",
    "pygpsdata-NAV-ZED-X20P.log",
];

#[test]
fn real_captures_decode_value_for_value_as_pyubx2_and_count_the_rest() {
    let tmp = tempfile::tempdir().unwrap();
    let mut pvts = 0;
    for name in CAPTURES {
        let raw = fixture(name);
        let mcap = tmp.path().join(format!("{name}.mcap"));
        let summary = import(&raw, &mcap);
        let same = reference(&["compare".as_ref(), raw.as_os_str(), mcap.as_os_str()]);
        let n = same["nav_pvt"].as_u64().unwrap();
        assert!(n >= 1, "{name}: {same}");
        assert_eq!(same["fields"], 26, "{name}");
        pvts += n;
        // What pyubx2 finds beside the NAV-PVTs is what roadlog counted and skipped.
        let theirs = reference(&["counts".as_ref(), raw.as_os_str()]);
        let ubx: u64 = theirs["ubx"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert_eq!(count(&summary, "fixes"), n, "{summary}");
        assert_eq!(count(&summary, "UBX frames"), ubx, "{name}: {summary}");
        assert_eq!(count(&summary, "NAV-PVT"), n, "{summary}");
        assert_eq!(count(&summary, "other messages"), ubx - n, "{summary}");
        assert_eq!(
            count(&summary, "NMEA sentences"),
            theirs["nmea"],
            "{name}: {summary}"
        );
        assert_eq!(
            count(&summary, "RTCM3 frames"),
            theirs["rtcm3"],
            "{name}: {summary}"
        );
        let bad = if name.contains("BADCK") { 1 } else { 0 };
        assert_eq!(count(&summary, "bad checksums"), bad, "{name}: {summary}");
    }
    assert_eq!(pvts, 44);
}

#[test]
fn a_ublox_configuration_capture_with_nmea_fixes_imports_its_nmea() {
    // CFG-VALGET and ACK traffic, no NAV-PVT: the receiver's NMEA is what holds the fixes.
    let tmp = tempfile::tempdir().unwrap();
    let summary = import(
        &fixture("2023-4-17_82912_serial-COM3.ubx"),
        &tmp.path().join("c.mcap"),
    );
    assert!(count(&summary, "fixes") >= 80, "{summary}");
}

/// The recorded fixes without what roadlog derives from the fixes before them.
fn fixes_of(mcap: &Path) -> Vec<serde_json::Value> {
    common::read_messages(mcap)
        .into_iter()
        .filter(|m| m.topic == "/gnss/fields")
        .map(|m| {
            let mut v = common::payload_json(&m.topic, &m.data);
            let o = v.as_object_mut().unwrap();
            o.remove("grade");
            o.remove("cumulative_distance_m");
            v
        })
        .collect()
}

/// Damage of several kinds (flipped bytes, cut frames, inserted garbage) at seeded places:
/// the import never fails on it, and every fix it gives is one of the capture's own.
#[test]
fn damaged_captures_never_invent_a_fix() {
    use rand::{Rng, SeedableRng};
    let tmp = tempfile::tempdir().unwrap();
    let clean = std::fs::read(fixture("pygpsdata-MIXED.log")).unwrap();
    let good_mcap = tmp.path().join("good.mcap");
    import(&fixture("pygpsdata-MIXED.log"), &good_mcap);
    let good: Vec<serde_json::Value> = fixes_of(&good_mcap);
    assert_eq!(good.len(), 39);
    for seed in 0..12u64 {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let mut bytes = clean.clone();
        for _ in 0..rng.random_range(1..40) {
            let at = rng.random_range(0..bytes.len());
            match rng.random_range(0..3) {
                0 => bytes[at] ^= 1 << rng.random_range(0..8),
                1 => {
                    let n = rng.random_range(1..60).min(bytes.len() - at);
                    bytes.drain(at..at + n);
                }
                _ => {
                    let junk: Vec<u8> =
                        (0..rng.random_range(1..30)).map(|_| rng.random()).collect();
                    bytes.splice(at..at, junk);
                }
            }
        }
        let raw = tmp.path().join(format!("d{seed}.ubx"));
        std::fs::write(&raw, &bytes).unwrap();
        let mcap = tmp.path().join(format!("d{seed}.mcap"));
        let o = common::bin_within(1024)
            .args([
                OsStr::new("import"),
                raw.as_os_str(),
                "--out".as_ref(),
                mcap.as_os_str(),
            ])
            .output()
            .unwrap();
        let text = common::output_text(&o);
        assert!(!text.contains("panicked"), "seed {seed}: {text}");
        if !o.status.success() {
            assert!(text.contains("nothing usable"), "seed {seed}: {text}");
            continue;
        }
        for f in fixes_of(&mcap) {
            assert!(
                good.contains(&f),
                "seed {seed}: a fix not in the capture: {f}"
            );
        }
    }
}

/// The same simulated 25 Hz coast-down session as VBOX frames and as u-blox frames (every fix
/// re-encoded as a NAV-PVT by pyubx2, imported from the raw capture): the coast-down and the
/// power agree within the coast-down work's tolerances (docs/analyses.md: 1 % on Crr and
/// Cd), though the u-blox session has no brake flag.
#[test]
fn a_pyubx2_encoded_25_hz_session_gives_the_vbox_sessions_coast_down_and_power() {
    let tmp = tempfile::tempdir().unwrap();
    let vbox = common::seeded_demo_with(&tmp.path().join("v"), "coastdown", &["--gnss-hz", "25"]);
    let raw = tmp.path().join("session.ubx");
    let mut args: Vec<&OsStr> = vec!["from-mcap".as_ref()];
    args.extend(vbox.iter().map(|p| p.as_os_str()));
    args.push(raw.as_os_str());
    ubx_reference::run(&args);
    let ubx = tmp.path().join("u.mcap");
    let summary = import(&raw, &ubx);
    assert_eq!(count(&summary, "bad checksums"), 0, "{summary}");
    let analyze = |files: &[PathBuf]| -> serde_json::Value {
        let mut a = vec![OsStr::new("analyze"), OsStr::new("--json")];
        a.extend(files.iter().map(|p| p.as_os_str()));
        serde_json::from_slice(&roadlog_ok(a).stdout).unwrap()
    };
    let (v, u) = (analyze(&vbox), analyze(&[ubx]));
    let (cv, cu) = (&v["coastdown"], &u["coastdown"]);
    assert_eq!(cv["accepted"], true, "{cv}");
    assert_eq!(cu["accepted"], true, "{cu}");
    assert_eq!(cu["valid_runs"], cv["valid_runs"]);
    let off = |k: &str, a: &serde_json::Value, b: &serde_json::Value| {
        let (x, y) = (a[k].as_f64().unwrap(), b[k].as_f64().unwrap());
        ((x - y) / y).abs() * 100.0
    };
    for k in ["crr", "cd"] {
        let pct = off(k, cu, cv);
        eprintln!("{k}: u-blox {} VBOX {} ({pct:.4} % apart)", cu[k], cv[k]);
        assert!(pct < 1.0, "{k} {pct} %");
    }
    let wind = (cu["wind_mps"].as_f64().unwrap() - cv["wind_mps"].as_f64().unwrap()).abs();
    assert!(wind < 0.05, "wind {wind} m/s apart");
    for k in ["rms_kw", "rms_positive_kw"] {
        let pct = off(k, &u["power"], &v["power"]);
        assert!(pct < 0.5, "power {k} {pct} %");
    }
}

/// A u-blox session exports to `.vbo` (positions West-positive minutes, only the columns the
/// receiver sends) and imports back to the same fixes within the format's resolution.
#[test]
fn a_ublox_session_exports_to_vbo_and_back() {
    let tmp = tempfile::tempdir().unwrap();
    let mcap = tmp.path().join("u.mcap");
    import(&fixture("pygpsdata-MIXED.log"), &mcap);
    let vbo = tmp.path().join("u.vbo");
    roadlog_ok([
        OsStr::new("export"),
        "--format".as_ref(),
        "vbo".as_ref(),
        "--out".as_ref(),
        vbo.as_os_str(),
        mcap.as_os_str(),
    ]);
    let back = tmp.path().join("back.mcap");
    import(&vbo, &back);
    let (a, b) = (fixes_of(&mcap), fixes_of(&back));
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        for (k, tol) in [
            ("latitude_deg", 1e-7),
            ("longitude_deg", 1e-7),
            ("speed_mps", 0.001),
            ("height_m", 0.001),
        ] {
            let (p, q) = (x[k].as_f64().unwrap(), y[k].as_f64().unwrap());
            assert!((p - q).abs() <= tol, "{k}: {p} vs {q}");
        }
    }
    // Near 53.45 N 2.24 W (West is negative in roadlog, positive minutes in the file).
    assert!((a[0]["longitude_deg"].as_f64().unwrap() + 2.24).abs() < 0.01);
    // A u-blox sends no accelerations and no distance: no such columns (zeros were
    // written before, then an integrated distance the receiver never sent).
    let text = std::fs::read_to_string(&vbo).unwrap();
    let names = text
        .lines()
        .skip_while(|l| *l != "[column names]")
        .nth(1)
        .unwrap();
    assert!(
        names.starts_with("sats time lat long velocity heading height"),
        "{names}"
    );
    for invented in ["Longacc", "Latacc", "distance"] {
        assert!(!names.contains(invented), "{names}");
    }
}
