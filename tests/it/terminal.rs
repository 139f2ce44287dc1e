//! The terminal views as a user sees them: `roadlog watch` against real daemons (missing
//! devices, a restart, an address that is not a live view) and the daemon's own live line
//! on a pseudo-terminal (what it says without devices; log lines never glued onto it).

use crate::common;

use common::free_port;
use serialport::SerialPort;
use std::io::{Read, Write};
use std::os::fd::{FromRawFd, IntoRawFd, OwnedFd};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A config for `roadlog run` whose GNSS device and CAN interface do not exist.
fn missing_devices_config(dir: &std::path::Path) -> std::path::PathBuf {
    let cfg = dir.join("roadlog.toml");
    std::fs::write(
        &cfg,
        format!(
            "[gnss]\ndevice = \"{}/ttyUSB-unplugged\"\nprotocol = \"vbox3i\"\n\
             [can]\ninterface = \"can9\"\ndbc = \"{}/config/dyno.dbc\"\n\
             [recorder]\ndir = \"rec\"\n",
            dir.display(),
            env!("CARGO_MANIFEST_DIR")
        ),
    )
    .unwrap();
    cfg
}

/// `roadlog run` on the missing devices with its live view on `bind`.
fn daemon_without_devices(dir: &std::path::Path, bind: &str) -> Child {
    common::bin()
        .args(["run", "--quiet", "--live", bind, "--config"])
        .arg(missing_devices_config(dir))
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

/// `roadlog watch URL --count N` to completion; its screens (stdout) and stderr.
fn watch(url: &str, count: u32, interval_s: f64) -> (Vec<String>, String) {
    let (count_s, interval) = (count.to_string(), interval_s.to_string());
    let out = output_within(
        &["watch", url, "--count", &count_s, "--interval-s", &interval],
        60,
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let screens = text
        .split("roadlog watch  ")
        .filter(|s| !s.trim().is_empty())
        .map(str::to_string)
        .collect();
    (screens, String::from_utf8_lossy(&out.stderr).to_string())
}

#[test]
fn watch_names_what_missing_devices_wait_for_and_who_answered() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let mut daemon = daemon_without_devices(dir.path(), &format!("127.0.0.1:{port}"));
    std::thread::sleep(Duration::from_millis(1500));
    let (screens, _) = watch(&format!("127.0.0.1:{port}"), 4, 1.0);
    let _ = daemon.kill();
    let _ = daemon.wait();
    let last = screens.last().expect("screens");
    assert!(last.contains("connected to roadlog"), "{last}");
    assert!(last.contains("run session 0001"), "{last}");
    let rec = std::fs::canonicalize(dir.path().join("rec")).unwrap();
    assert!(
        last.contains(&format!("recording to {}", rec.display())),
        "{last}"
    );
    assert!(
        last.contains(&format!(
            "gnss0      waiting for {}/ttyUSB-unplugged",
            dir.path().display()
        )),
        "{last}"
    );
    assert!(last.contains("can9 down (waiting)"), "{last}");
    assert!(
        !last.contains("frames/s"),
        "no rates for sources without data: {last}"
    );
    assert!(last.contains("speed             — km/h"), "{last}");
}

/// Values from a daemon that went away are marked stale; the daemon that comes up next on
/// the same port starts from an empty screen (nothing of the first session stays).
#[test]
fn watch_marks_values_stale_and_clears_them_on_reconnect() {
    let dir = tempfile::tempdir().unwrap();
    let port = free_port();
    let bind = format!("127.0.0.1:{port}");
    let mut demo = common::bin()
        .args(["demo", "--quiet", "--speedup", "10", "--duration", "3600s"])
        .args(["--parts", "dyno", "--live", &bind, "--out"])
        .arg(dir.path().join("demo"))
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    let url = format!("ws://{bind}");
    let watcher = std::thread::spawn(move || watch(&url, 30, 0.25));
    std::thread::sleep(Duration::from_secs(4));
    let _ = demo.kill();
    let _ = demo.wait();
    std::thread::sleep(Duration::from_millis(2500));
    let mut daemon = daemon_without_devices(dir.path(), &bind);
    let (screens, err) = watcher.join().unwrap();
    let _ = daemon.kill();
    let _ = daemon.wait();
    let first_demo = screens
        .iter()
        .position(|s| s.contains(", demo session"))
        .unwrap_or_else(|| panic!("a screen of the demo: {screens:#?} {err}"));
    let demo_screen = &screens[first_demo..]
        .iter()
        .rfind(|s| s.contains(", demo session") && s.contains("Gear "))
        .expect("the demo's dyno values");
    let labels = ["neutral", "first", "second", "third", "fourth"];
    assert!(
        labels
            .iter()
            .any(|l| demo_screen.contains(&format!("Gear {l}"))),
        "value-table labels, not numbers: {demo_screen}"
    );
    assert!(!demo_screen.contains("Gear 0.00"), "{demo_screen}");
    let lost = screens
        .iter()
        .position(|s| s.contains("disconnected, retrying"))
        .unwrap_or_else(|| panic!("a disconnected screen: {screens:#?}"));
    assert!(lost > first_demo);
    assert!(
        screens[lost].contains("[stale: disconnected"),
        "values of a lost connection are marked: {}",
        screens[lost]
    );
    let after: Vec<&String> = screens[lost..]
        .iter()
        .filter(|s| s.contains(", run session"))
        .collect();
    assert!(
        !after.is_empty(),
        "the second daemon answered: {screens:#?}"
    );
    for s in after {
        assert!(s.contains("speed             — km/h"), "cleared: {s}");
        assert!(s.contains("grade       — %"), "cleared: {s}");
        assert!(!s.contains("Gear "), "cleared: {s}");
        assert!(!s.contains("stale"), "{s}");
    }
}

/// `roadlog ARGS` to completion, failing the test (not hanging it) after `secs`.
fn output_within(args: &[&str], secs: u64) -> std::process::Output {
    let mut child = common::bin()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t.elapsed() > Duration::from_secs(secs) {
            let _ = child.kill();
            panic!("roadlog {args:?} still running after {secs} s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    child.wait_with_output().unwrap()
}

#[test]
fn watch_refuses_addresses_that_are_not_a_live_view() {
    // A web address: refused at once, with what to type.
    let out = output_within(&["watch", "http://127.0.0.1:8765"], 20);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("use ws://127.0.0.1:8765"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    // A port where a web server answers: not retried forever.
    let listener = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    std::thread::spawn(move || {
        for s in listener.incoming() {
            let Ok(mut s) = s else { continue };
            let mut buf = [0u8; 1024];
            let _ = s.read(&mut buf);
            let _ = s.write_all(b"HTTP/1.1 404 Not Found\r\nContent-Length: 0\r\n\r\n");
        }
    });
    let out = output_within(&["watch", &format!("127.0.0.1:{port}")], 20);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("HTTP 404"), "{err}");
    assert!(err.contains("not a roadlog live view"), "{err}");
    // Nothing listening: it keeps trying, and says so (no values before it ever connected).
    let (screens, _) = watch(&format!("ws://127.0.0.1:{}", free_port()), 2, 0.2);
    for s in &screens {
        assert!(s.contains("not connected yet, retrying"), "{s}");
        assert!(s.contains("connection refused"), "{s}");
        assert!(!s.contains("coast-down"), "{s}");
    }
}

/// Run `roadlog ARGS` with stderr on a pseudo-terminal for `secs`; everything it drew.
fn on_pty(args: &[&str], secs: u64) -> String {
    let (mut master, slave) = common::pty_pair();
    // SAFETY: the descriptor is ours (taken from the port) and owned by exactly one OwnedFd.
    let slave = unsafe { OwnedFd::from_raw_fd(slave.into_raw_fd()) };
    let mut child = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::from(slave))
        .spawn()
        .unwrap();
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s2 = seen.clone();
    master.set_timeout(Duration::from_millis(100)).unwrap();
    let reader = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        loop {
            match master.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => s2.lock().unwrap().extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(_) => break, // EIO: the child closed the terminal
            }
        }
    });
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(secs) && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(50));
    }
    // SAFETY: signalling the child we spawned.
    unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
    let _ = child.wait();
    let _ = reader.join();
    String::from_utf8_lossy(&seen.lock().unwrap()).to_string()
}

/// The live line's draws: each text after a carriage-return + erase-line up to the next
/// line end or carriage return.
fn drawn_segments(text: &str) -> Vec<&str> {
    text.split("\r\x1b[2K")
        .skip(1)
        .map(|s| s.split(['\r', '\n']).next().unwrap_or(""))
        .collect()
}

#[test]
fn log_lines_never_continue_the_live_line() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec");
    // File rotation every simulated minute logs a line every 1.2 s while the line redraws.
    let text = on_pty(
        &[
            "demo",
            "--speedup",
            "50",
            "--duration",
            "600s",
            "--max-file-minutes",
            "1",
            "--out",
            out.to_str().unwrap(),
        ],
        8,
    );
    let live: Vec<&str> = drawn_segments(&text)
        .into_iter()
        .filter(|s| s.starts_with("t+"))
        .collect();
    assert!(live.len() > 5, "the live line is drawn: {text:?}");
    let logged = text.matches("INFO").count();
    assert!(logged > 3, "log lines were written meanwhile: {text:?}");
    for s in live {
        assert!(
            !s.contains("INFO") && !s.contains("WARN"),
            "a log line glued onto the live line: {s:?}"
        );
    }
}

#[test]
fn the_live_line_says_what_the_sources_wait_for() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = missing_devices_config(dir.path());
    let text = on_pty(&["run", "--config", cfg.to_str().unwrap()], 4);
    let live: Vec<&str> = drawn_segments(&text)
        .into_iter()
        .filter(|s| s.starts_with("t+"))
        .collect();
    let last = live
        .last()
        .unwrap_or_else(|| panic!("a live line: {text:?}"));
    assert!(
        last.contains(&format!(
            "gnss0 waiting for {}/ttyUSB-unplugged",
            dir.path().display()
        )),
        "{last}"
    );
    assert!(last.contains("can9 down (waiting)"), "{last}");
    assert!(
        !last.contains("km/h"),
        "no speed without a receiver: {last}"
    );
}
