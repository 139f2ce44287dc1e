//! The daemon under systemd's notify protocol, with a real notify socket (a Unix datagram
//! socket, as systemd gives the service in NOTIFY_SOCKET): READY, STATUS and watchdog pings
//! from the running pipeline, STOPPING and a clean close on SIGTERM within 2 s.

use crate::common;

use std::os::unix::net::UnixDatagram;
use std::process::Stdio;
use std::time::{Duration, Instant};

#[test]
fn notify_ready_watchdog_and_clean_stop() {
    let dir = tempfile::tempdir().unwrap();
    let sock_path = dir.path().join("notify.sock");
    let sock = UnixDatagram::bind(&sock_path).unwrap();
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .unwrap();
    let rec = dir.path().join("rec");
    let cfg = dir.path().join("roadlog.toml");
    // A GNSS device that is not there: the source keeps retrying, the daemon keeps running.
    std::fs::write(
        &cfg,
        format!(
            "[gnss]\ndevice = \"{}\"\n\n[recorder]\ndir = \"{}\"\n",
            dir.path().join("ttyNONE").display(),
            rec.display()
        ),
    )
    .unwrap();
    let mut child = common::run_command(&cfg)
        .env("NOTIFY_SOCKET", &sock_path)
        .env("WATCHDOG_USEC", "400000")
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut got: Vec<String> = vec![];
    let t0 = Instant::now();
    let mut buf = [0u8; 4096];
    while t0.elapsed() < Duration::from_secs(7) {
        if let Ok(n) = sock.recv(&mut buf) {
            got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
        }
    }
    // SAFETY: signalling our child.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let stop = Instant::now();
    let status = child.wait().unwrap();
    let took = stop.elapsed();
    while let Ok(n) = sock.recv(&mut buf) {
        got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
    }
    assert!(status.success(), "{status:?}");
    assert!(took < Duration::from_secs(2), "stopped in {took:?}");
    assert!(
        got.first().is_some_and(|m| m.contains("READY=1")),
        "{got:?}"
    );
    let pings = got.iter().filter(|m| m.contains("WATCHDOG=1")).count();
    // Every 0.2 s for about 7 s.
    assert!((20..=45).contains(&pings), "{pings} pings: {got:?}");
    assert!(
        got.iter()
            .any(|m| m.starts_with("STATUS=") && m.contains("fixes")),
        "{got:?}"
    );
    assert!(
        got.last().is_some_and(|m| m.contains("STOPPING=1")),
        "{got:?}"
    );
    // The file was closed cleanly: renamed from .active, readable to the end.
    let files: Vec<_> = std::fs::read_dir(&rec)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    assert_eq!(files[0].extension().unwrap(), "mcap");
    let bytes = std::fs::read(&files[0]).unwrap();
    assert!(bytes.ends_with(b"\x89MCAP0\r\n"), "footer magic written");
}
