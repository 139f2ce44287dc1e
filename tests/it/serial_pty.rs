//! A VBOX 3i byte stream through a real pseudo-terminal into the daemon: 100 Hz frames, each
//! written at 115200-baud pace, random garbage bursts and bad-CRC frames between them, and the device
//! unplugged (pty closed) and plugged back (a new pty behind the same symlink, as udev does
//! for /dev/serial/by-id/) in the middle. Every good frame must be recorded exactly once, no
//! bad one, with East-positive positions near Bengaluru, and a gap event recorded.

use crate::common;

use common::vbox::VboxFrame;
use common::{mcaps, pty_pair};
use rand::{Rng, SeedableRng};
use std::collections::BTreeMap;
use std::io::Write;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

fn frame(i: u64, t0_ns: u64) -> Vec<u8> {
    VboxFrame::at_utc_ns(t0_ns + i * 10_000_000)
        .position(12.97 + i as f64 * 1e-5, 77.59)
        .speed(8.0)
        .heading(45.0)
        .height(920.0)
        .bytes()
}

/// Write at 115200 baud (11.52 bytes per ms).
fn paced_write(w: &mut impl Write, bytes: &[u8]) {
    for c in bytes.chunks(64) {
        w.write_all(c).unwrap();
        std::thread::sleep(Duration::from_micros((c.len() as u64 * 1_000_000) / 11_520));
    }
}

#[test]
fn every_good_frame_once_through_garbage_and_replug() {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("vbox");
    let (mut master, slave) = pty_pair();
    let name = serialport::SerialPort::name(&slave).unwrap();
    std::os::unix::fs::symlink(&name, &link).unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        format!(
            "[gnss]\ndevice = \"{}\"\n[recorder]\ndir = \"rec\"\n",
            link.display()
        ),
    )
    .unwrap();
    let mut child = common::spawn_run(&cfg);
    std::thread::sleep(Duration::from_millis(700));
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(42);
    let t0 = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    let mut good = vec![];
    let mut bad = 0;
    let mut send = |w: &mut serialport::TTYPort,
                    range: std::ops::Range<u64>,
                    rng: &mut rand_chacha::ChaCha8Rng| {
        let mut buf = vec![];
        let start = std::time::Instant::now();
        let first = range.start;
        for i in range {
            let f = frame(i, t0);
            match rng.random_range(0..10) {
                0 => {
                    // garbage burst, sometimes with a fake header inside
                    let n = rng.random_range(1..80);
                    for _ in 0..n {
                        buf.push(rng.random());
                    }
                    if rng.random_bool(0.5) {
                        buf.extend_from_slice(b"$VBOX3i,");
                    }
                    buf.extend_from_slice(&f);
                    good.push(i);
                }
                1 => {
                    // corrupted frame: bad CRC, must not be recorded
                    let mut c = f.clone();
                    let k = rng.random_range(17..c.len());
                    c[k] ^= 0x5a;
                    buf.extend_from_slice(&c);
                    bad += 1;
                }
                _ => {
                    buf.extend_from_slice(&f);
                    good.push(i);
                }
            }
            // Each frame's bytes at 115200 baud, one frame every 10 ms (100 Hz).
            paced_write(w, &buf);
            buf.clear();
            let due = start + Duration::from_millis(10 * (i - first + 1));
            if let Some(wait) = due.checked_duration_since(std::time::Instant::now()) {
                std::thread::sleep(wait);
            }
        }
    };
    send(&mut master, 0..300, &mut rng);
    std::thread::sleep(Duration::from_millis(400)); // let the daemon read everything
    // Unplug: the name goes (as udev removes it), then both ends close; plug back: a new pty
    // behind the same name. (Closing first would leave the name on a freed /dev/pts/N that
    // another test's pty may get.)
    std::fs::remove_file(&link).unwrap();
    drop(master);
    drop(slave);
    let (mut master2, slave2) = pty_pair();
    let name2 = serialport::SerialPort::name(&slave2).unwrap();
    std::os::unix::fs::symlink(&name2, &link).unwrap();
    std::thread::sleep(Duration::from_millis(1500)); // reopen backoff
    send(&mut master2, 300..600, &mut rng);
    std::thread::sleep(Duration::from_millis(600));
    let err = common::stop_cleanly(&mut child);

    let rec = dir.path().join("rec");
    // The fake GNSS clock of this test pauses while the device is unplugged, so the time base
    // may re-anchor and start a new file: read them all.
    let files = mcaps(&rec);
    assert!(!files.is_empty(), "no file; {err}");
    let mut seen: BTreeMap<u64, u32> = BTreeMap::new();
    let mut gaps = 0;
    for m in files.iter().flat_map(|p| {
        mcap::io::MessageReader::new(std::io::BufReader::new(std::fs::File::open(p).unwrap()))
    }) {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            "/gnss/fields" => {
                let v = common::payload_json(&m.channel.topic, &m.data);
                let lat = v["latitude_deg"].as_f64().unwrap();
                let lon = v["longitude_deg"].as_f64().unwrap();
                assert!((lon - 77.59).abs() < 1e-6, "East positive: {lon}");
                let i = ((lat - 12.97) / 1e-5).round() as u64;
                *seen.entry(i).or_insert(0) += 1;
            }
            "/roadlog/events" => {
                gaps += String::from_utf8_lossy(&m.data).contains("\"gap\"") as u32;
            }
            _ => {}
        }
    }
    let dup: Vec<_> = seen.iter().filter(|(_, n)| **n > 1).collect();
    assert!(dup.is_empty(), "duplicates: {dup:?}");
    let got: Vec<u64> = seen.keys().copied().collect();
    assert_eq!(
        got, good,
        "every good frame exactly once ({bad} bad ones sent); {err}"
    );
    assert!(gaps >= 1, "the unplug is recorded as a gap");
}

/// `protocol = "auto"` on a port that speaks NMEA: detected within the first sentences, every
/// epoch recorded, bad-checksum sentences counted, not recorded.
#[test]
fn auto_detects_nmea_on_a_pty() {
    let dir = tempfile::tempdir().unwrap();
    let (mut master, slave) = pty_pair();
    let name = serialport::SerialPort::name(&slave).unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        format!("[gnss]\ndevice = \"{name}\"\nprotocol = \"auto\"\n[recorder]\ndir = \"rec\"\n"),
    )
    .unwrap();
    let mut child = common::spawn_run(&cfg);
    std::thread::sleep(Duration::from_millis(700));
    let sentence = |body: String| {
        let sum = body.bytes().fold(0u8, |a, b| a ^ b);
        format!("${body}*{sum:02X}\r\n")
    };
    let mut text = String::from("\u{1}\u{2}noise before the first sentence\r\n");
    let n = 200;
    for i in 0..n {
        let t = format!("1200{:02}.{:02}", i / 10, (i % 10) * 10);
        text += &sentence(format!(
            "GPRMC,{t},A,1258.{:05},N,07735.67000,E,12.0,45.0,141226,,,A",
            10_000 + i
        ));
        text += &sentence(format!(
            "GPGGA,{t},1258.{:05},N,07735.67000,E,1,09,0.9,920.0,M,-86.0,M,,",
            10_000 + i
        ));
        if i % 17 == 0 {
            text += "$GPRMC,120000.00,A,1258.0,N,07735.0,E,0,0,141226,,,A*00\r\n"; // bad checksum
        }
    }
    paced_write(&mut master, text.as_bytes());
    std::thread::sleep(Duration::from_millis(600));
    common::stop_cleanly(&mut child);
    let files = mcaps(&dir.path().join("rec"));
    let mut epochs = 0;
    let mut state = String::new();
    let mut crc_failures = 0.0;
    for p in &files {
        let f = std::fs::File::open(p).unwrap();
        for m in mcap::io::MessageReader::new(std::io::BufReader::new(f)) {
            let m = m.unwrap();
            let v = common::payload_json(&m.channel.topic, &m.data);
            if m.channel.topic == "/gnss/fields" {
                assert_eq!(v["protocol"], "nmea");
                assert_eq!(v["satellites"], 9);
                assert!(v["longitude_deg"].as_f64().unwrap() > 77.0, "East positive");
                epochs += 1;
            } else if m.channel.topic == "/roadlog/status" && v["component"] == "gnss0" {
                state = v["state"].as_str().unwrap().to_string();
                crc_failures = v["counters"]["crc_failures"].as_f64().unwrap();
            }
        }
    }
    // The last epoch, still open when the daemon stops, is ended at shutdown.
    assert_eq!(epochs, n);
    assert_eq!(state, "nmea");
    assert_eq!(
        crc_failures,
        ((n + 16) / 17) as f64,
        "every bad checksum counted"
    );
    drop(slave);
}
