//! The real recordings in `../shared/data/real/` (beside the project on the development
//! machine; not in a user's clone, and most are GPL so they are never copied here) import
//! without error, their malformed lines are counted, not fatal. Skips, saying so, when the
//! folder is absent.

mod common;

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
