//! End-to-end tests of the recording pipeline, through the real binary, the real file system
//! and Python's `mcap` reader as an independent check.

use crate::common;

use common::pipeline::{WALL0, recording_pipeline, vbox_stream};
use common::{bin, demo, mcaps, pty_pair, python_check, read_messages};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

#[test]
fn demo_recording_passes_the_python_mcap_reader() {
    let dir = tempfile::tempdir().unwrap();
    let out = demo(dir.path(), &["--speedup", "max"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let files = mcaps(dir.path());
    assert_eq!(files.len(), 1, "{stdout}");
    assert!(
        stdout.contains(&*files[0].to_string_lossy()),
        "summary names the file"
    );
    let v = python_check(
        &files[0],
        &[
            "--gnss-rate",
            "100",
            "--expect-topic",
            "/gnss/fields",
            "--expect-topic",
            "/can/raw",
            "--expect-topic",
            "/can/DynoTorque",
            "--expect-topic",
            "/can/DynoRoller",
            "--expect-topic",
            "/roadlog/clock",
            "--expect-topic",
            "/roadlog/status",
        ],
    );
    // Near Bengaluru, East longitudes positive.
    let ll = &v["lat_lon"][0];
    assert!((ll[0].as_f64().unwrap() - 12.97).abs() < 0.2);
    assert!((ll[1].as_f64().unwrap() - 77.59).abs() < 0.2);
    // The whole session: 8 micro-trips (4852 s), coast-downs and the dyno sweep at 100 Hz.
    let fixes = v["counts"]["/gnss/fix"].as_u64().unwrap();
    assert!(fixes > 500_000, "{fixes}");
    assert!(v["counts"]["/can/DynoTorque"].as_u64().unwrap() > 5_000);
    // The compact /can/raw protobuf reads the same in Python as in our codec.
    let messages = read_messages(&files[0]);
    let ours: Vec<serde_json::Value> = messages
        .iter()
        .filter(|m| m.topic == "/can/raw")
        .take(5)
        .map(|m| match roadlog::core::codec::decode(&m.topic, &m.data) {
            Some(roadlog::core::event::Payload::CanFrame(f)) => serde_json::json!({
                "id": f.id, "extended": f.extended, "data": roadlog::core::event::hex_encode(&f.data)
            }),
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(ours.len(), 5);
    assert_eq!(v["can_raw_first"], serde_json::Value::Array(ours));
    // The decoded signals are protobuf by a schema built from the DBC at run time: Python's
    // protobuf runtime reads them by that schema alone, to the values our codec reads.
    let python = v["can_signals_first"]["/can/DynoTorque"]
        .as_array()
        .unwrap();
    let ours = messages.iter().filter(|m| m.topic == "/can/DynoTorque");
    let mut compared = 0;
    for (p, m) in python.iter().zip(ours) {
        let Some(roadlog::core::event::Payload::CanSignals(s)) = m.payload() else {
            panic!("/can/DynoTorque does not decode");
        };
        assert_eq!(p["_id"], 288);
        assert_eq!(s.signals.len(), 4, "{:?}", s.signals);
        for (k, x) in &s.signals {
            assert_eq!(p[&**k].as_f64(), Some(*x), "{k}: {p}");
        }
        for (k, l) in &s.labels {
            assert_eq!(p[format!("{k}_label")], format!("{k}_{l}"), "{p}");
        }
        assert_eq!(s.labels.len(), 2, "Gear and Mode have value tables");
        compared += 1;
    }
    assert_eq!(compared, 3);

    // Determinism: what the daemon's analyses published live equals what `analyze` computes
    // from the recorded inputs, message for message.
    let out = common::roadlog_ok([
        std::ffi::OsStr::new("analyze"),
        std::ffi::OsStr::new("--json"),
        files[0].as_os_str(),
    ]);
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let check = &r["replay_check"];
    assert_eq!(check["differing"], 0, "{check}");
    assert!(check["recorded"].as_u64().unwrap() > 500_000, "{check}");
    assert_eq!(check["recorded"], check["recomputed"]);
    // The simulated session's truth: Table 1's eight micro-trips, the coast-downs' road load.
    let dc = &r["drive_cycle"];
    assert_eq!(
        dc["microtrips"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|m| m["coastdown"] == false)
            .count(),
        8
    );
    assert!(
        (dc["duration_s"].as_f64().unwrap() - 4852.0).abs() < 2.0,
        "{}",
        dc["duration_s"]
    );
    assert!(
        (dc["distance_km"].as_f64().unwrap() - 25.387).abs() < 0.1,
        "{}",
        dc["distance_km"]
    );
    assert!((dc["max_speed_kmh"].as_f64().unwrap() - 57.9).abs() < 0.5);
    let cd = &r["coastdown"];
    assert_eq!(cd["pairs"], 3, "{cd}");
    assert!((cd["cd"].as_f64().unwrap() / 0.4792 - 1.0).abs() < 0.05);
    assert!((cd["crr"].as_f64().unwrap() / 0.0109 - 1.0).abs() < 0.05);
    for key in [
        "rms_kw",
        "rms_positive_kw",
        "peak_kw",
        "mean_positive_kw",
        "energy_traction_wh",
        "peak_wheel_torque_nm",
    ] {
        assert!(r["power"][key].as_f64().unwrap() > 0.0, "{key}");
    }
    assert!(
        r["motor"]["verdict"]
            .as_str()
            .unwrap()
            .contains("VOL-BL400C48")
    );
}

#[test]
fn user_errors_are_one_clear_line() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nope.toml");
    let out = bin()
        .args(["run", "--config"])
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("nope.toml") && err.contains("cannot read"),
        "{err}"
    );

    let bad = dir.path().join("bad.toml");
    std::fs::write(&bad, "[recorder]\ndir = \"x\"\nflush_every = 2\n").unwrap();
    let out = bin().args(["run", "--config"]).arg(&bad).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        err.contains("bad.toml:3:1: unknown field `flush_every`"),
        "{err}"
    );
    assert!(!err.contains("panicked"));

    let out = bin()
        .args(["recover"])
        .arg(dir.path().join("x.mcap.active"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no such file"));

    let out = bin().args(["demo", "--speedup", "fast"]).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--speedup"));
}

/// The daemon on a pseudo-terminal: VBOX 3i frames written to the master arrive as fixes;
/// SIGTERM closes the file cleanly (footer written, `.active` renamed) within 2 s.
#[test]
fn daemon_records_a_serial_vbox_and_closes_cleanly_on_sigterm() {
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let (mut master, slave) = pty_pair();
    let slave_path = serialport::SerialPort::name(&slave).expect("pty name");
    let mut child = common::run_daemon_on_pty(dir.path(), &slave_path, "vbox3i");
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let n = 300u64;
    for i in 0..n {
        let frame = common::vbox::VboxFrame::at_utc_ns(now + i * 10_000_000)
            .position(12.97 + i as f64 * 1e-6, 77.59)
            .speed(10.0);
        let mut bytes = b"\xff\x00garbage$VB".to_vec();
        bytes.extend_from_slice(&frame.bytes());
        master.write_all(&bytes).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    }
    master.flush().unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let t0 = std::time::Instant::now();
    let (status, err) = common::sigterm(&mut child);
    let took = t0.elapsed();
    assert!(status.success(), "{err}");
    assert!(took < Duration::from_secs(2), "closed in {took:?}");
    let files = mcaps(&dir.path().join("rec"));
    assert_eq!(files.len(), 1, "{err}");
    let v = python_check(&files[0], &["--expect-topic", "/roadlog/status"]);
    assert_eq!(v["counts"]["/gnss/fields"], n, "{err}");
    let msgs = read_messages(&files[0]);
    let status_gnss = msgs
        .iter()
        .rfind(|m| {
            m.topic == "/roadlog/status" && String::from_utf8_lossy(&m.data).contains("\"gnss0\"")
        })
        .unwrap();
    let s: serde_json::Value = serde_json::from_slice(&status_gnss.data).unwrap();
    assert_eq!(s["counters"]["frames"], n as f64);
    assert!(s["counters"]["bytes_skipped"].as_f64().unwrap() >= (n * 11) as f64);
    drop(slave);
}

/// A live VBOX frame with an impossible value (heading 655.35°, the 0xFFFF of the field) is
/// counted on the source's status and never recorded.
#[test]
fn an_impossible_live_fix_is_counted_not_recorded() {
    use roadlog::core::event::Payload;

    use roadlog::runtime::pipeline::Input;

    let dir = tempfile::tempdir().unwrap();
    let mut p = recording_pipeline(dir.path(), WALL0, vbox_stream());
    let fix = common::vbox::VboxFrame::at_time_of_day(30_000.0)
        .satellites(9)
        .position(12.97, 77.59);
    let good = fix.bytes();
    let mut bad = good.clone();
    bad[31..33].copy_from_slice(&[0xFF, 0xFF]); // heading, after sats, time, lat, lon, speed
    let n = bad.len();
    let crc = crc::Crc::<u16>::new(&crc::CRC_16_XMODEM).checksum(&bad[..n - 2]);
    bad[n - 2..].copy_from_slice(&crc.to_be_bytes());
    for (k, data) in [good, bad].into_iter().enumerate() {
        p.handle(Input::Bytes {
            source: 0,
            t_mono_ns: 1_000 + k as u64 * 10_000_000,
            data,
        });
    }
    let files = p.finish().files;
    let mut fixes = 0;
    let mut malformed = None;
    let mut events = vec![];
    for r in roadlog::sources::replay::Replay::open(&files).unwrap() {
        match r.envelope().map(|e| e.payload) {
            Some(Payload::Gnss(f)) => {
                assert!(f.heading_deg.unwrap() < 360.0);
                fixes += 1;
            }
            Some(Payload::Status(s)) if s.component == "gnss0" => {
                malformed = s.counters.get("malformed_fixes").copied()
            }
            Some(Payload::Event(n)) => events.push(n.kind),
            _ => {}
        }
    }
    assert_eq!(fixes, 1);
    assert_eq!(malformed, Some(1.0));
    assert!(events.iter().any(|k| k == "malformed_fix"), "{events:?}");
}

/// A `[can.signals]` entry that the DBC does not have is one clear error line.
#[test]
fn signal_mapping_must_name_dbc_signals() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, format!(
        "[can]\ninterface = \"vcan9\"\ndbc = \"{}/config/dyno.dbc\"\n[can.signals]\ntorque = \"DynoTorque.Torq\"\n",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    let out = common::run_command(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("DynoTorque.Torq"), "{err}");
}
