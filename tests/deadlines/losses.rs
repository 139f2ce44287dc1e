//! What a SIGKILL or a full disk may cost a recording, and no more: a kill loses at most
//! the last flush interval (50 kills at random moments: at most flush + 0.5 s, every damaged
//! file kept as it was), a full disk on a real filesystem keeps the live view and the
//! analyses and resumes.

use crate::common;
use crate::faults::{now_ns, one_at_a_time};

use common::{Msg, bin, demo, mcaps, payload_json, python_check, read_messages};
use rand::{Rng, SeedableRng};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// A small seeded generator for kill moments (seed printed; `ROADLOG_KILL_SEED` reruns one).
fn kill_seed() -> u64 {
    std::env::var("ROADLOG_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| now_ns() % 1_000_000)
}

/// Power cut 50 times: the daemon (here the demo's full pipeline at real time) is SIGKILLed at
/// a random moment, restarted as systemd would, and every file must then be readable by the
/// independent reader, with at most the flush interval (1 s) + 0.5 s lost at each kill.
#[test]
fn sigkill_at_50_random_moments_loses_at_most_flush_plus_half_a_second() {
    let _serial = one_at_a_time();
    let dir = tempfile::tempdir().unwrap();
    let seed = kill_seed();
    eprintln!("ROADLOG_KILL_SEED={seed}");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut kills = vec![]; // (session, spawned, killed) in ns since the epoch
    for session in 1..=50u32 {
        let wait = Duration::from_millis(rng.random_range(200..3000));
        let spawned = now_ns();
        let mut child = bin()
            .args(["demo", "--quiet", "--realtime", "--no-live", "--out"])
            .arg(dir.path())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(wait);
        let killed = now_ns();
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        kills.push((session, spawned, killed));
    }
    // The restart after the last kill recovers its leftover too.
    let out = common::one_second_demo(dir.path());
    common::assert_success(&out);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| !n.ends_with(".mcap") && n != "damaged")
        .collect();
    assert!(leftovers.is_empty(), "not recovered: {leftovers:?}");
    // Originals whose recovery lost their unfinished tail are kept, never deleted.
    assert_damaged_are_originals(dir.path());

    let files = mcaps(dir.path());
    let mut worst = (0.0f64, 0u32);
    for (session, spawned, killed) in kills {
        let tag = format!("-s{session:04}-");
        let mine: Vec<&PathBuf> = files
            .iter()
            .filter(|p| p.to_string_lossy().contains(&tag))
            .collect();
        let mut last_kept = None;
        for f in &mine {
            python_check(f, &["--may-be-empty"]);
            let msgs = read_messages(f);
            let m = msgs.iter().filter(|m| m.topic == "/gnss/fix");
            for (i, x) in m.clone().enumerate() {
                assert_eq!(x.sequence as usize, i + 1, "{}: hole", f.display());
            }
            last_kept = last_kept.max(m.map(|m| m.log_time).max());
        }
        // Nothing kept (killed while starting): everything since the spawn counts as lost.
        // Signed: the last fix's log_time is on the recording's time base, which may be a
        // little ahead of this test's clock (a fix stamped after the kill instant is no loss).
        let from = last_kept.unwrap_or(spawned).max(spawned);
        let lost_s = ((killed as i128 - from as i128).max(0)) as f64 / 1e9;
        let life_s = (killed - spawned) as f64 / 1e9;
        eprintln!(
            "kill {session:2}: after {life_s:.2} s, {} file(s), lost {lost_s:.3} s",
            mine.len()
        );
        if lost_s > worst.0 {
            worst = (lost_s, session);
        }
    }
    eprintln!("worst loss {:.3} s (kill {})", worst.0, worst.1);
    assert!(worst.0 <= 1.5, "lost {:.3} s at kill {}", worst.0, worst.1);
}

/// Whatever is in `DIR/damaged/` is an original `.active` file kept by a lossy recovery.
fn assert_damaged_are_originals(dir: &Path) {
    if let Ok(rd) = std::fs::read_dir(dir.join("damaged")) {
        for e in rd {
            let n = e.unwrap().file_name().to_string_lossy().into_owned();
            assert!(n.contains(".mcap.active"), "{n}");
        }
    }
}

/// The recording folder fills up: the recorder says so on its status channel and in the log,
/// the live view and the analyses carry on, recording resumes by itself when space returns,
/// and every file written before, during and after is intact (Python reader; sequences only
/// miss what the recorder counted as dropped).
#[test]
fn disk_full_on_a_real_filesystem_keeps_live_and_analyses_and_resumes() {
    let _serial = one_at_a_time();
    // A live client that saw no fix at all, not even before the disk filled, never got the
    // fix channel (a suspected race between its connecting and the channel's lazy creation,
    // docs/status.md): that run says nothing about a full disk, and is run again, at most
    // twice. A client that saw fixes before and none during the full disk fails the test.
    for attempt in 1..=3 {
        match disk_full_once() {
            Ok(()) => return,
            Err(why) if attempt < 3 => eprintln!("attempt {attempt}: {why}; again"),
            Err(why) => panic!("{why} in 3 attempts"),
        }
    }
}

fn disk_full_once() -> Result<(), String> {
    use roadlog::core::codec;
    use roadlog::core::event::Payload;
    use roadlog::runtime::ws_client::{self, Flow};
    use std::io::{BufRead, BufReader};
    use std::sync::{Arc, Mutex};
    use std::time::Instant;

    let fs = SmallFs::mount(2048);
    let rec = fs.path().join("rec");
    std::fs::create_dir(&rec).unwrap();
    // Leave ~300 KiB: a few seconds of the demo at 4× real time.
    let filler = fs.path().join("filler");
    let keep = 300 * 1024;
    std::fs::write(&filler, vec![0u8; (fs.free_bytes() - keep) as usize]).unwrap();

    let mut child = bin()
        .args(["demo", "--speedup", "4", "--live", "127.0.0.1:0", "--out"])
        .arg(&rec)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let log = Arc::new(Mutex::new(Vec::<String>::new()));
    let (url_tx, url_rx) = std::sync::mpsc::channel();
    {
        let log = log.clone();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(rest) = line.strip_prefix("live view: ") {
                    let _ = url_tx.send(rest.split_whitespace().next().unwrap_or("").to_string());
                }
                log.lock().unwrap().push(line);
            }
        });
    }
    let url = url_rx
        .recv_timeout(Duration::from_secs(30))
        .expect("the demo prints its live URL");

    // What the live client sees, with its arrival time.
    #[derive(Default)]
    struct Seen {
        failed_at: Option<Instant>,
        failed_detail: String,
        resumed_at: Option<Instant>,
        fixes: Vec<Instant>,
        power: Vec<Instant>,
    }
    let seen = Arc::new(Mutex::new(Seen::default()));
    let client = {
        let seen = seen.clone();
        std::thread::spawn(move || {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .unwrap();
            let _ = rt.block_on(ws_client::run(
                &url,
                |t| {
                    [
                        "/gnss/fields",
                        "/analysis/power",
                        "/roadlog/status",
                        "/roadlog/events",
                    ]
                    .contains(&t)
                },
                |m| {
                    let now = Instant::now();
                    let mut s = seen.lock().unwrap();
                    match codec::decode(&m.topic, &m.data) {
                        Some(Payload::Gnss(_)) => s.fixes.push(now),
                        Some(Payload::Analysis(_)) => s.power.push(now),
                        Some(Payload::Status(st))
                            if st.component == "recorder"
                                && st.state == "failed"
                                && s.failed_at.is_none() =>
                        {
                            s.failed_at = Some(now);
                            s.failed_detail = st.detail.clone();
                        }
                        Some(Payload::Event(n))
                            if n.component == "recorder" && n.kind == "resumed" =>
                        {
                            s.resumed_at.get_or_insert(now);
                        }
                        // Or its status, recording again: the periodic status cannot be
                        // missed the way the first message of a new channel can be (the live
                        // sink creates a channel with its first message, before a client
                        // has subscribed to it; docs/status.md).
                        Some(Payload::Status(st))
                            if st.component == "recorder"
                                && st.state == "recording"
                                && s.failed_at.is_some() =>
                        {
                            s.resumed_at.get_or_insert(now);
                        }
                        _ => {}
                    }
                    if s.resumed_at
                        .is_some_and(|r| now - r > Duration::from_secs(3))
                    {
                        Flow::Stop
                    } else {
                        Flow::Continue
                    }
                },
            ));
        })
    };

    let wait_for = |what: &str, f: &dyn Fn(&Seen) -> bool, secs: u64| {
        let t0 = Instant::now();
        while !f(&seen.lock().unwrap()) {
            assert!(
                t0.elapsed() < Duration::from_secs(secs),
                "timed out waiting for {what}"
            );
            std::thread::sleep(Duration::from_millis(50));
        }
    };
    let t0 = Instant::now();
    while seen.lock().unwrap().failed_at.is_none() && t0.elapsed() < Duration::from_secs(90) {
        std::thread::sleep(Duration::from_millis(50));
    }
    if seen.lock().unwrap().failed_at.is_none() {
        let (fixes, power) = {
            let s = seen.lock().unwrap();
            (s.fixes.len(), s.power.len())
        };
        let _ = child.kill();
        let _ = child.wait();
        if fixes == 0 && power == 0 {
            return Err("the live client saw no fix and no analysis message in 90 s".into());
        }
        panic!("no full-disk status in 90 s although the client saw {fixes} fixes");
    }
    std::thread::sleep(Duration::from_secs(3)); // full for a while
    std::fs::remove_file(&filler).unwrap(); // space returns
    let freed = Instant::now();
    wait_for("recording to resume", &|s| s.resumed_at.is_some(), 30);
    client.join().unwrap();
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    // Exit 3: finished, but messages were dropped while the disk was full.
    assert_eq!(child.wait().unwrap().code(), Some(3));
    std::thread::sleep(Duration::from_millis(200)); // the stderr reader drains
    let log = log.lock().unwrap().join("\n");

    let s = seen.lock().unwrap();
    let failed = s.failed_at.unwrap();
    let resumed = s.resumed_at.unwrap();
    assert!(
        s.failed_detail.contains("No space left on device"),
        "status detail: {}",
        s.failed_detail
    );
    assert!(
        log.lines()
            .any(|l| l.contains("recorder") && l.contains("No space left on device")),
        "the log says so:\n{log}"
    );
    assert!(
        resumed >= freed,
        "the recorder said it recorded again before space returned"
    );
    assert!(
        resumed - freed < Duration::from_secs(7),
        "resumed {:?} after space returned",
        resumed - freed
    );
    // Live view and analyses carried on while the disk was full.
    let during = |v: &Vec<Instant>| v.iter().filter(|t| **t > failed && **t < freed).count();
    let secs = (freed - failed).as_secs_f64();
    eprintln!(
        "full for {secs:.1} s: {} fixes and {} analysis messages live meanwhile",
        during(&s.fixes),
        during(&s.power)
    );
    let before = s.fixes.iter().filter(|t| **t < failed).count();
    if before == 0 {
        return Err("the live client saw no fix, not even before the disk filled".into());
    }
    assert!(
        during(&s.fixes) as f64 > 100.0 * 4.0 * secs * 0.8,
        "fixes stalled ({before} fixes before the disk filled)"
    );
    assert!(during(&s.power) > 0, "analyses stalled");

    // Everything on disk is a valid file; nothing is left as `.active` (originals of lossy
    // recoveries are kept in damaged/).
    let names: Vec<String> = std::fs::read_dir(&rec)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "damaged")
        .collect();
    assert_damaged_are_originals(&rec);
    assert!(names.iter().all(|n| n.ends_with(".mcap")), "{names:?}");
    let files = mcaps(&rec);
    assert!(files.len() >= 2, "{names:?}");
    let mut seqs = vec![];
    let mut dropped = 0.0;
    for f in &files {
        python_check(f, &["--may-be-empty"]);
        for m in read_messages(f) {
            if m.topic == "/gnss/fields" {
                seqs.push(m.sequence);
            }
            if m.topic == "/roadlog/status" {
                let v = payload_json(&m.topic, &m.data);
                if v["component"] == "recorder" {
                    dropped = v["counters"]["dropped"].as_f64().unwrap();
                }
            }
        }
    }
    // The fixes recorded are in order with one hole: the full-disk time.
    let holes: Vec<(u32, u32)> = seqs
        .windows(2)
        .filter(|w| w[1] != w[0] + 1)
        .map(|w| (w[0], w[1]))
        .collect();
    assert_eq!(
        seqs[0], 1,
        "the first fix, written before the disk filled, is intact"
    );
    assert!(
        !holes.is_empty() && holes.iter().all(|(a, b)| b > a),
        "{holes:?}"
    );
    assert!(
        dropped > 0.0,
        "the recorder counted what it could not write"
    );
    eprintln!(
        "{} files; fix sequence holes {holes:?}; {dropped} messages dropped",
        files.len()
    );
    Ok(())
}

#[test]
fn sigkill_loses_at_most_the_last_flush_interval() {
    let dir = tempfile::tempdir().unwrap();
    // A random moment between 2.5 and 6 s (seeded from the clock; printed for reruns).
    let nanos = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as u64;
    let wait_ms = 2500 + nanos % 3500;
    eprintln!("killing after {wait_ms} ms");
    let mut child = bin()
        .args(["demo", "--quiet", "--realtime", "--out"])
        .arg(dir.path())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(wait_ms));
    let kill_ns = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_nanos() as u64;
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let active: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".mcap.active"))
        .collect();
    assert_eq!(
        active.len(),
        1,
        "the killed recording left its .active file"
    );
    // Restart: the recorder recovers the leftover at start.
    demo(dir.path(), &["--speedup", "max", "--duration", "2s"]);
    assert!(!active[0].exists(), "leftover was turned into a .mcap");
    let recovered = active[0].with_extension("");
    python_check(&recovered, &[]);
    let msgs = read_messages(&recovered);
    for topic in ["/gnss/fix", "/gnss/fields", "/roadlog/clock"] {
        let m: Vec<&Msg> = msgs.iter().filter(|m| m.topic == topic).collect();
        assert!(!m.is_empty(), "{topic}");
        // Every message from the first to the last kept: sequences have no hole.
        for (i, x) in m.iter().enumerate() {
            assert_eq!(x.sequence as usize, i + 1, "{topic}: hole in sequence");
        }
        let last = m.last().unwrap().log_time;
        let missing_s = (kill_ns as f64 - last as f64) / 1e9;
        eprintln!("{topic}: last kept message {missing_s:.3} s before the kill");
        if topic != "/roadlog/clock" {
            assert!(
                missing_s < 1.5,
                "{topic}: lost {missing_s:.3} s before the kill"
            );
        }
    }
}

/// A small real filesystem (tmpfs, mounted for the test; needs root, as CI has) unmounted
/// when the test ends.
struct SmallFs {
    dir: tempfile::TempDir,
}

impl SmallFs {
    fn mount(kib: u64) -> Self {
        let dir = tempfile::tempdir().unwrap();
        let out = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={kib}k"), "tmpfs"])
            .arg(dir.path())
            .output()
            .expect("mount(8) runs");
        assert!(
            out.status.success(),
            "mounting a {kib} KiB tmpfs for the disk-full test needs root (CI runs as root): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        SmallFs { dir }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn free_bytes(&self) -> u64 {
        let c = std::ffi::CString::new(self.path().as_os_str().as_encoded_bytes()).unwrap();
        let mut s: libc::statvfs = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::statvfs(c.as_ptr(), &mut s) }, 0);
        s.f_bavail as u64 * s.f_frsize as u64
    }
}

impl Drop for SmallFs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount")
            .arg(self.dir.path())
            .status();
    }
}
