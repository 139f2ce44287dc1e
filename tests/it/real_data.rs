//! The real recordings in `../shared/data/real/` (beside the project on the development
//! machine; not in a user's clone, and most are GPL so they are never copied here) import
//! without error, their malformed lines are counted, not fatal. Skips, saying so, when the
//! folder is absent.

use crate::common;

use common::power_trace::{off_pct, power_over, stated_vehicle};
use common::{read_messages, roadlog_ok};
use std::ffi::OsStr;
use std::path::Path;

#[test]
fn every_real_recording_imports() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/real");
    let Ok(rd) = std::fs::read_dir(&dir) else {
        eprintln!(
            "SKIP: {} not present (only on the development machine)",
            dir.display()
        );
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let mut n = 0;
    for e in rd {
        let p = e.unwrap().path();
        let ext = p.extension().map(|x| x.to_string_lossy().to_lowercase());
        if !matches!(ext.as_deref(), Some("vbo") | Some("nmea")) {
            continue;
        }
        let out = tmp.path().join(format!("{n}.mcap"));
        let o = roadlog_ok([
            OsStr::new("import"),
            p.as_os_str(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        let text = String::from_utf8_lossy(&o.stdout);
        eprintln!("{}", text.lines().next().unwrap_or(""));
        assert!(text.contains("malformed"), "{text}");
        let fixes: Vec<serde_json::Value> = read_messages(&out)
            .into_iter()
            .filter(|m| m.topic == "/gnss/fields")
            .map(|m| common::payload_json(&m.topic, &m.data))
            .collect();
        assert!(fixes.len() > 1000, "{}: {}", p.display(), fixes.len());
        if ext.as_deref() == Some("nmea") {
            // Orlando area, West longitudes negative, 0–93 km/h (the data's README).
            let f = &fixes[0];
            assert!((f["latitude_deg"].as_f64().unwrap() - 28.41).abs() < 0.05);
            assert!((f["longitude_deg"].as_f64().unwrap() + 81.38).abs() < 0.05);
            let max = fixes
                .iter()
                .filter_map(|f| f["speed_mps"].as_f64())
                .fold(0.0, f64::max)
                * 3.6;
            assert!((90.0..95.0).contains(&max), "{max}");
        }
        n += 1;
    }
    assert!(n >= 5, "found {n} recordings");
}

/// Tractive power on the real 25 Hz NMEA trace (GPL: read from `../shared`, never copied):
/// RMS and traction energy within 1 % of the zero-phase reference that
/// `tests/py/real_trace_reference.py --nmea` computes for it (scipy's Butterworth). Skips,
/// saying so, without the trace or without scipy.
#[test]
fn power_on_the_real_nmea_trace_is_within_one_percent_of_the_zero_phase_reference() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let nmea = root.join("../shared/data/real/okc-tillotson-plain.nmea");
    let Ok(bytes) = std::fs::read(&nmea) else {
        eprintln!(
            "SKIP: {} not present (only on the development machine)",
            nmea.display()
        );
        return;
    };
    let py = std::process::Command::new("python3")
        .arg(root.join("tests/py/real_trace_reference.py"))
        .arg("--nmea")
        .arg(&nmea)
        .output()
        .expect("python3 runs");
    if !py.status.success() {
        eprintln!(
            "SKIP: the reference needs scipy: {}",
            String::from_utf8_lossy(&py.stderr)
        );
        return;
    }
    let z: serde_json::Value = serde_json::from_slice(&py.stdout).unwrap();
    let refs: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root.join("fixtures/real-trace/reference.json")).unwrap(),
    )
    .unwrap();
    let mut dec = roadlog::core::decode::nmea::NmeaDecoder::default();
    dec.push(&bytes);
    dec.flush();
    let fixes: Vec<_> = std::iter::from_fn(|| dec.next_fix())
        .filter(|f| f.utc_ns.is_some() && f.speed_mps.is_some())
        .collect();
    let (_, rms, energy) = power_over(fixes, stated_vehicle(&refs));
    let want = |k: &str| z[k].as_f64().unwrap();
    let (d_rms, d_e) = (
        off_pct(rms, want("rms_kw")),
        off_pct(energy, want("energy_traction_wh")),
    );
    eprintln!(
        "25 Hz NMEA: RMS {rms:.2} kW ({d_rms:+.2} % off the zero-phase {:.2} kW), traction {energy:.1} Wh ({d_e:+.2} % off {:.1} Wh)",
        want("rms_kw"),
        want("energy_traction_wh")
    );
    assert!(d_rms.abs() <= 1.0, "RMS {d_rms:+.2} %");
    assert!(d_e.abs() <= 1.0, "traction energy {d_e:+.2} %");
}
