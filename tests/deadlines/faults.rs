//! Faults a vehicle throws at the daemon, through the real binary on a pseudo-terminal: the
//! GNSS fix lost and regained, and a source that sends garbage for minutes.

use crate::common;

use common::{Msg, mcaps, payload_json, pty_pair, python_check, read_messages, run_daemon_on_pty};
use rand::{Rng, SeedableRng};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// One fault scenario at a time: each runs a daemon against wall-clock deadlines (flush
/// intervals, real-time simulation), and five of them at once on two cores measured the
/// scheduler (the 1.5 s SIGKILL loss bound failed once so in a local run).
pub(crate) fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// `roadlog run` reading a VBOX on a pseudo-terminal, recording to `DIR/rec`.
pub(crate) struct PtyDaemon {
    child: Child,
    master: serialport::TTYPort,
    _slave: serialport::TTYPort,
    rec: PathBuf,
}

impl PtyDaemon {
    pub(crate) fn start(dir: &Path) -> Self {
        let (master, slave) = pty_pair();
        let slave_path = serialport::SerialPort::name(&slave).expect("pty name");
        let child = run_daemon_on_pty(dir, &slave_path, "auto");
        PtyDaemon {
            child,
            master,
            _slave: slave,
            rec: dir.join("rec"),
        }
    }

    pub(crate) fn send(&mut self, bytes: &[u8]) {
        self.master.write_all(bytes).unwrap();
    }

    pub(crate) fn rss_kib(&self) -> u64 {
        roadlog::os::memory::process_rss_kib(self.child.id()).expect("the daemon is running")
    }

    /// SIGTERM; the recording's messages and the daemon's stderr.
    pub(crate) fn stop(mut self) -> (Vec<Msg>, String) {
        self.master.flush().unwrap();
        std::thread::sleep(Duration::from_millis(800));
        unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        let status = self.child.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(self.child.stderr.as_mut().unwrap(), &mut err).unwrap();
        assert!(status.success(), "{err}");
        let files = mcaps(&self.rec);
        assert_eq!(files.len(), 1, "{files:?} {err}");
        python_check(&files[0], &[]);
        (read_messages(&files[0]), err)
    }
}

pub(crate) fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64
}

/// Frame `k` of a vehicle driving north at 10 m/s, 100 Hz; `None` satellites: no solution
/// (what a VBOX sends under a bridge: zeros).
pub(crate) fn frame(t0_ns: u64, k: u64, fix: bool) -> Vec<u8> {
    let f = common::vbox::VboxFrame::at_utc_ns(t0_ns + k * 10_000_000);
    if fix {
        f.satellites(11)
            .position(12.97 + k as f64 * 0.1 / 111_195.0, 77.59)
            .speed(10.0)
            .heading(0.0)
            .bytes()
    } else {
        f.satellites(0).bytes()
    }
}

pub(crate) fn gnss_events(msgs: &[Msg]) -> Vec<(String, String)> {
    msgs.iter()
        .filter(|m| m.topic == "/roadlog/events")
        .map(|m| payload_json(&m.topic, &m.data))
        .filter(|e| e["component"] == "gnss0")
        .map(|e| {
            (
                e["kind"].as_str().unwrap().to_string(),
                e["detail"].as_str().unwrap().to_string(),
            )
        })
        .collect()
}

pub(crate) fn last_status(msgs: &[Msg], component: &str) -> serde_json::Value {
    msgs.iter()
        .filter(|m| m.topic == "/roadlog/status")
        .map(|m| payload_json(&m.topic, &m.data))
        .rfind(|s| s["component"] == component)
        .unwrap_or_else(|| panic!("no status of {component}"))
}

pub(crate) fn fixes(msgs: &[Msg]) -> Vec<serde_json::Value> {
    msgs.iter()
        .filter(|m| m.topic == "/gnss/fields")
        .map(|m| payload_json(&m.topic, &m.data))
        .collect()
}

/// A bridge (frames without a solution) and a silent receiver: each loss and each return is
/// one recorded event; the outage adds no false distance and no fix is dropped.
#[test]
fn gnss_fix_lost_and_regained_are_recorded_events() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let mut d = PtyDaemon::start(dir.path());
    let t0 = now_ns();
    let mut k = 0u64;
    let mut sent = 0u64;
    let mut phase = |d: &mut PtyDaemon, k: &mut u64, n: u64, fix: bool| {
        for _ in 0..n {
            d.send(&frame(t0, *k, fix));
            *k += 1;
            sent += 1;
            std::thread::sleep(Duration::from_millis(10)); // 100 Hz
        }
    };
    phase(&mut d, &mut k, 200, true);
    phase(&mut d, &mut k, 200, false); // under a bridge for 2 s
    phase(&mut d, &mut k, 200, true);
    // The receiver goes silent for 3.5 s (fix time moves on too).
    std::thread::sleep(Duration::from_millis(3500));
    k += 350;
    let last_k = k + 199;
    phase(&mut d, &mut k, 200, true);
    let (msgs, err) = d.stop();

    let ev = gnss_events(&msgs);
    let kinds: Vec<&str> = ev
        .iter()
        .map(|e| e.0.as_str())
        .filter(|k| k.starts_with("fix_"))
        .collect();
    assert_eq!(
        kinds,
        [
            "fix_acquired",
            "fix_lost",
            "fix_regained",
            "fix_lost",
            "fix_regained"
        ],
        "{err}"
    );
    let lost: Vec<&String> = ev
        .iter()
        .filter(|e| e.0 == "fix_lost")
        .map(|e| &e.1)
        .collect();
    assert!(lost[0].contains("without a position"), "{}", lost[0]);
    assert!(lost[1].contains("no data for"), "{}", lost[1]);
    let regained: Vec<&String> = ev
        .iter()
        .filter(|e| e.0 == "fix_regained")
        .map(|e| &e.1)
        .collect();
    // Outages are measured on the receive time base: 2 s under the bridge, 3.5 s silent.
    let after: Vec<f64> = regained
        .iter()
        .map(|d| {
            d.trim_start_matches("position again after ")
                .trim_end_matches(" s")
                .parse()
                .unwrap()
        })
        .collect();
    assert!((1.9..2.6).contains(&after[0]), "{after:?}");
    assert!((3.4..4.2).contains(&after[1]), "{after:?}");

    let f = fixes(&msgs);
    assert_eq!(
        f.len() as u64,
        sent,
        "every frame recorded, with or without a fix"
    );
    let s = last_status(&msgs, "gnss0");
    assert_eq!(s["counters"]["fix_losses"], 2.0);
    // Distance: the true path is 0.1 m per frame slot, straight north. The outages are bridged
    // by positions, not integrated as zeros or as jumps to (0, 0).
    let truth = last_k as f64 * 0.1;
    let dist = f.last().unwrap()["cumulative_distance_m"].as_f64().unwrap();
    assert!(
        (dist - truth).abs() < 0.02 * truth,
        "distance {dist:.2} m, truth {truth:.2} m"
    );
}

/// Bytes that look like protocol but are not: random noise with `$VBOX3i` frames whose CRC is
/// wrong and NMEA sentences whose checksum is wrong.
fn garbage(rng: &mut impl Rng, n: usize) -> (Vec<u8>, u64) {
    let mut out = Vec::with_capacity(n + 200);
    let mut bad_frames = 0;
    while out.len() < n {
        let mut noise = vec![0u8; rng.random_range(50..1500)];
        rng.fill(&mut noise[..]);
        out.extend_from_slice(&noise);
        match rng.random_range(0..3) {
            0 => {
                let mut f = frame(0, rng.random_range(0..1_000_000), true);
                let last = f.len() - 1;
                f[last] ^= 0x5a; // break the CRC
                out.extend_from_slice(&f);
                bad_frames += 1;
            }
            1 => out.extend_from_slice(
                b"$GPRMC,120000.00,A,1258.29,N,07735.67,E,0.0,0.0,010126,,,A*00\r\n",
            ),
            _ => {}
        }
    }
    (out, bad_frames)
}

/// About 2.4 MB of garbage (3.5 minutes at 115 200 baud), sent at ten times the line rate before the
/// receiver was ever detected and again after: nothing decodes from it, the daemon stays up
/// with bounded memory, one `fix_lost` names the garbage, and capture resumes at once.
#[test]
fn a_source_sending_garbage_for_minutes_is_counted_and_survived() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let mut d = PtyDaemon::start(dir.path());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let mut garbage_bytes = 0u64;
    let mut bad_frames = 0u64;
    let mut max_rss = 0u64;
    let mut spew = |d: &mut PtyDaemon, secs: u64| {
        // 115 KB/s in 100 ms slices.
        for _ in 0..secs * 10 {
            let (g, b) = garbage(&mut rng, 11_520);
            d.send(&g);
            garbage_bytes += g.len() as u64;
            bad_frames += b;
            std::thread::sleep(Duration::from_millis(100));
            max_rss = max_rss.max(d.rss_kib());
        }
    };
    spew(&mut d, 10); // before any valid frame: auto-detection sees only garbage
    let t0 = now_ns();
    for k in 0..100 {
        d.send(&frame(t0, k, true));
    }
    std::thread::sleep(Duration::from_millis(300));
    spew(&mut d, 10);
    let t1 = now_ns();
    for k in 0..100 {
        d.send(&frame(t1, k, true));
    }
    let (msgs, err) = d.stop();
    eprintln!("{garbage_bytes} bytes of garbage, {bad_frames} bad frames, max RSS {max_rss} KiB");

    assert_eq!(
        fixes(&msgs).len(),
        200,
        "only the valid frames decode: {err}"
    );
    let ev = gnss_events(&msgs);
    let kinds: Vec<&str> = ev.iter().map(|e| e.0.as_str()).collect();
    assert_eq!(
        kinds.iter().filter(|k| k.starts_with("fix_")).count(),
        3,
        "{ev:?}"
    );
    let lost = ev.iter().find(|e| e.0 == "fix_lost").unwrap();
    assert!(lost.1.contains("did not decode"), "{}", lost.1);
    assert!(ev.iter().any(|e| e.0 == "fix_regained"), "{ev:?}");

    let g = last_status(&msgs, "gnss0");
    assert_eq!(
        g["state"], "vbox3i",
        "detected despite a megabyte of garbage"
    );
    let c = &g["counters"];
    assert!(
        c["crc_failures"].as_f64().unwrap() >= 0.9 * bad_frames as f64 / 2.0,
        "{c}: the garbage after detection has half the bad frames"
    );
    assert!(c["bytes_skipped"].as_f64().unwrap() >= 0.99 * garbage_bytes as f64 / 2.0);
    let serial = last_status(&msgs, "serial0");
    assert_eq!(serial["counters"]["dropped_bytes"], 0.0);
    assert_eq!(serial["counters"]["gaps"], 0.0, "garbage is not an unplug");
    assert_eq!(last_status(&msgs, "recorder")["counters"]["dropped"], 0.0);
    // The daemon reported status all along (one per second per component).
    let statuses = msgs
        .iter()
        .filter(|m| m.topic == "/roadlog/status")
        .map(|m| payload_json(&m.topic, &m.data))
        .filter(|s| s["component"] == "gnss0")
        .count();
    assert!(statuses >= 18, "{statuses} gnss0 statuses in 20 s");
    assert!(max_rss < 40 * 1024, "RSS {max_rss} KiB while fed garbage");
}

/// SIGHUP starts a new file without losing or repeating a fix; SIGINT then closes every file
/// cleanly (footer written, `.active` renamed) within 2 s, like SIGTERM.
#[test]
fn sighup_starts_a_new_file_and_sigint_closes_all_within_2_s() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let mut d = PtyDaemon::start(dir.path());
    let t0 = now_ns();
    for k in 0..200 {
        d.send(&frame(t0, k, true));
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(500));
    unsafe { libc::kill(d.child.id() as i32, libc::SIGHUP) };
    std::thread::sleep(Duration::from_millis(500));
    for k in 200..400 {
        d.send(&frame(t0, k, true));
        std::thread::sleep(Duration::from_millis(2));
    }
    d.master.flush().unwrap();
    std::thread::sleep(Duration::from_millis(800));
    let t = std::time::Instant::now();
    unsafe { libc::kill(d.child.id() as i32, libc::SIGINT) };
    let status = d.child.wait().unwrap();
    let took = t.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(d.child.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");
    assert!(took < Duration::from_secs(2), "closed in {took:?}");
    let names: Vec<String> = std::fs::read_dir(&d.rec)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| n.ends_with(".mcap")), "{names:?}");
    let files = mcaps(&d.rec);
    assert_eq!(files.len(), 2, "SIGHUP gave a second file: {names:?}");
    let mut seqs = vec![];
    for (i, f) in files.iter().enumerate() {
        python_check(f, &[]);
        let m = read_messages(f);
        let mine: Vec<u32> = m
            .iter()
            .filter(|m| m.topic == "/gnss/fields")
            .map(|m| m.sequence)
            .collect();
        assert!(!mine.is_empty(), "file {i} has fixes");
        seqs.extend(mine);
    }
    assert_eq!(
        seqs,
        (1..=400).collect::<Vec<u32>>(),
        "no fix lost or repeated"
    );
}
