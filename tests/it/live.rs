//! The live view over a real WebSocket connection: a client (tokio-tungstenite, subprotocol
//! `foxglove.sdk.v1`) against a running `roadlog demo`, a Python `websockets` client, and a
//! stalled client that must cost the recording nothing.

use crate::common;

use common::live_url;
use roadlog::core::codec;
use roadlog::core::event::Payload;
use roadlog::runtime::ws_client::{self, Flow};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// Start a demo with the live server on an ephemeral port; returns the child and the URL.
fn demo_with_live(dir: &std::path::Path, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["demo", "--quiet", "--live", "127.0.0.1:0", "--out"])
        .arg(dir)
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let url = live_url(&mut child);
    (child, url)
}

fn rt() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap()
}

#[test]
fn websocket_client_receives_fixes_power_and_dyno_values() {
    let dir = tempfile::tempdir().unwrap();
    // 100 s of the drive at 10× real time: the rickshaw pulls away after its idle.
    let (mut child, url) = demo_with_live(dir.path(), &["--speedup", "10", "--duration", "100s"]);
    let mut fixes = vec![];
    let mut fields = vec![];
    let mut power = vec![];
    let started = Instant::now();
    let stopped = rt()
        .block_on(ws_client::run(
            &url,
            |t| ["/gnss/fix", "/gnss/fields", "/analysis/power"].contains(&t),
            |m| {
                match m.topic.as_str() {
                    "/gnss/fix" => {
                        use prost::Message;
                        let f = foxglove::messages::LocationFix::decode(&m.data[..]).unwrap();
                        fixes.push((f.latitude, f.longitude, m.log_time_ns));
                    }
                    t => match codec::decode(t, &m.data) {
                        Some(Payload::Gnss(f)) => fields.push(f),
                        Some(Payload::Analysis(roadlog::core::analysis::Output::Power(p))) => {
                            power.push(p)
                        }
                        other => panic!("{t}: {other:?}"),
                    },
                }
                let moving = power.iter().filter(|p| p.speed_mps > 1.0).count();
                if (moving > 200 && fixes.len() > 500)
                    || started.elapsed() > Duration::from_secs(25)
                {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            },
        ))
        .unwrap();
    assert!(stopped, "the stream ended before enough data came");
    let _ = child.kill();
    let _ = child.wait();
    // Positions near Bengaluru, East positive; log times increase.
    assert!(fixes.len() > 500, "{}", fixes.len());
    for (lat, lon, _) in &fixes {
        assert!(
            (lat - 12.97).abs() < 0.1 && (lon - 77.59).abs() < 0.1,
            "{lat} {lon}"
        );
    }
    assert!(fixes.windows(2).all(|w| w[1].2 >= w[0].2));
    assert!(!fields.is_empty());
    assert!(fields.iter().all(|f| f.protocol == "vbox3i"));
    // Power values are the physics of the moving vehicle: positive while accelerating.
    let moving: Vec<_> = power.iter().filter(|p| p.speed_mps > 1.0).collect();
    assert!(moving.len() > 200);
    assert!(
        moving
            .iter()
            .all(|p| p.power_kw.is_finite() && p.f_roll_n > 70.0)
    );
    assert!(
        moving.iter().any(|p| p.power_kw > 0.5),
        "pulling away takes power"
    );
}

/// `roadlog run` on a pty with the live server on an ephemeral port; returns the child, the
/// URL and the pty's writing end.
fn run_with_live_on_pty(dir: &std::path::Path) -> (Child, String, serialport::TTYPort) {
    use serialport::SerialPort;
    let (master, slave) = common::pty_pair();
    let device = slave.name().unwrap();
    let cfg = common::pty_daemon_config(dir, &device, "vbox3i", "[live]\nbind = \"127.0.0.1:0\"\n");
    let mut child = common::spawn_run(&cfg);
    let url = live_url(&mut child);
    drop(slave);
    (child, url, master)
}

/// A VBOX 3i frame whose UTC is `behind` the wall clock.
fn vbox_frame_behind(behind: Duration, i: u32) -> Vec<u8> {
    common::vbox::VboxFrame::behind(behind)
        .position(12.97 + i as f64 * 1e-5, 77.59)
        .speed(8.0)
        .heading(45.0)
        .height(920.0)
        .bytes()
}

#[test]
fn live_log_times_never_step_back_when_the_time_base_anchors_to_gnss() {
    // The receiver's UTC is 0.5 s behind this machine's clock: the first fixes are stamped
    // from the system clock, then the time base anchors to GNSS and moves log_time back by
    // about 0.5 s. A live client, like a reader of the file, must see each channel in order.
    use std::io::Write;
    let dir = tempfile::tempdir().unwrap();
    let (mut child, url, mut pty) = run_with_live_on_pty(dir.path());
    // Fixes go on until the client has what it needs (at most 30 s of them): on a loaded
    // machine the daemon and the client may take seconds to start, and a fixed 40 fixes
    // (4 s) could all pass before the client subscribes (a fresh-clone CI run saw 0).
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let writer_done = done.clone();
    let writer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(800)); // the client connects
        for i in 0..300 {
            if writer_done.load(std::sync::atomic::Ordering::Relaxed) {
                return;
            }
            if pty
                .write_all(&vbox_frame_behind(Duration::from_millis(500), i))
                .is_err()
            {
                return;
            }
            // After the first fix the client sees /gnss/fix advertised and subscribes.
            let pause = if i == 0 { 1000 } else { 100 };
            std::thread::sleep(Duration::from_millis(pause));
        }
    });
    let mut times = vec![];
    let started = Instant::now();
    let stopped = rt()
        .block_on(ws_client::run(
            &url,
            // The status (every second) too: the deadline is checked even if fixes stop.
            |t| t == "/gnss/fix" || t == "/roadlog/status",
            |m| {
                if m.topic == "/gnss/fix" {
                    times.push(m.log_time_ns);
                }
                if times.len() >= 20 || started.elapsed() > Duration::from_secs(20) {
                    Flow::Stop
                } else {
                    Flow::Continue
                }
            },
        ))
        .unwrap();
    done.store(true, std::sync::atomic::Ordering::Relaxed);
    let _ = child.kill();
    let _ = child.wait();
    let _ = writer.join();
    assert!(stopped && times.len() >= 20, "{} fixes", times.len());
    let back: Vec<_> = times
        .windows(2)
        .filter(|w| w[1] < w[0])
        .map(|w| (w[0] - w[1]) as f64 / 1e9)
        .collect();
    assert!(back.is_empty(), "log_time stepped back by {back:?} s");
    // The anchor did happen: the later fixes are 0.1 s apart on the receiver's time.
    let last = &times[times.len() - 5..];
    assert!(
        last.windows(2).all(|w| (w[1] - w[0]) > 50_000_000),
        "{times:?}"
    );
}

#[test]
fn a_stalled_client_costs_the_recording_nothing() {
    // 600 s of the session at 10× real time: a client that subscribes to everything and
    // stops reading for the whole minute (at ten times the vehicle's data rate); then the
    // same session without a client (as fast as it goes: what is recorded depends on the
    // simulated time only).
    let args = [
        "--duration",
        "600s",
        "--seed",
        "2",
        "--start-unix-s",
        "1765000000",
    ];
    let with = tempfile::tempdir().unwrap();
    let mut with_args = args.to_vec();
    with_args.extend(["--speedup", "10"]);
    let (mut child, url) = demo_with_live(with.path(), &with_args);
    let stall = std::thread::spawn(move || {
        let _ = rt().block_on(ws_client::run(
            &url,
            |_| true,
            |_| {
                // Stop reading: the socket fills, the server's backlog for this client
                // overflows; hold it until the demo has finished.
                std::thread::sleep(Duration::from_secs(90));
                Flow::Stop
            },
        ));
    });
    let status = child.wait().unwrap();
    assert!(status.success());
    let without = tempfile::tempdir().unwrap();
    // The same run with the live server on but no client.
    let mut without_args = args.to_vec();
    without_args.extend(["--speedup", "max"]);
    let (mut child, _) = demo_with_live(without.path(), &without_args);
    assert!(child.wait().unwrap().success());
    let a = common::topic_counts(with.path());
    let b = common::topic_counts(without.path());
    assert!(a["/gnss/fields"] >= 59_000, "{a:?}");
    assert_eq!(a, b, "the stalled client changed what was recorded");
    // The live server reported itself on the status channel, with the stalled client.
    let files = common::mcaps(with.path());
    let live: Vec<serde_json::Value> = common::read_messages(&files[0])
        .into_iter()
        .filter(|m| m.topic == "/roadlog/status")
        .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).unwrap())
        .filter(|v| v["component"] == "live")
        .collect();
    assert!(!live.is_empty());
    assert!(
        live.iter().any(|v| v["counters"]["clients"] == 1.0),
        "{:?}",
        live.last()
    );
    drop(stall);
}

/// The Python `websockets` client (PyPI) with subprotocol foxglove.sdk.v1 receives /gnss/fix
/// and power messages and decodes them (tests/py/ws_client.py).
#[test]
fn python_websockets_client_receives_fix_and_power() {
    let have = Command::new("python3")
        .args(["-c", "import websockets, google.protobuf"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        have,
        "install the test tools: pip install websockets==15.0.1 mcap-protobuf-support==0.6.0"
    );
    let dir = tempfile::tempdir().unwrap();
    let (mut child, url) = demo_with_live(dir.path(), &["--speedup", "10", "--duration", "100s"]);
    let out = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/ws_client.py"
        ))
        .arg(&url)
        .output()
        .unwrap();
    let _ = child.kill();
    let _ = child.wait();
    common::assert_success(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(v["fix"].as_u64().unwrap() >= 100, "{v}");
    assert!(v["power"].as_u64().unwrap() >= 100, "{v}");
    assert!((v["lat"].as_f64().unwrap() - 12.97).abs() < 0.1, "{v}");
    assert!(v["max_power_kw"].as_f64().unwrap() > 0.5, "{v}");
}

/// `roadlog watch` started before the daemon: it shows that it is not connected yet and retrying,
/// connects when the daemon comes up, and its screens show changing live values.
#[test]
fn watch_reconnects_and_shows_changing_values() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let url = format!("ws://127.0.0.1:{port}");
    let watch = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["watch", &url, "--count", "8", "--interval-s", "0.5"])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(2500));
    let dir = tempfile::tempdir().unwrap();
    let bind = format!("127.0.0.1:{port}");
    let mut demo = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args([
            "demo",
            "--quiet",
            "--speedup",
            "20",
            "--duration",
            "600s",
            "--live",
            &bind,
            "--out",
        ])
        .arg(dir.path())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let out = watch.wait_with_output().unwrap();
    let _ = demo.kill();
    let _ = demo.wait();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("not connected yet, retrying"), "{text}");
    let screens: Vec<&str> = text
        .split("roadlog watch")
        .filter(|s| s.contains(" connected "))
        .collect();
    assert!(screens.len() >= 3, "{text}");
    let speeds: Vec<&str> = screens
        .iter()
        .filter_map(|s| s.lines().find(|l| l.starts_with("so far")))
        .collect();
    assert!(speeds.len() >= 3, "{text}");
    assert!(
        speeds.windows(2).any(|w| w[0] != w[1]),
        "values change: {speeds:?}"
    );
    assert!(text.contains("recording  recording"), "{text}");
    assert!(text.contains("source     gnss0"), "{text}");
}

#[test]
fn watch_exits_cleanly_on_ctrl_c() {
    let mut watch = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["watch", "ws://127.0.0.1:9"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    // SAFETY: signalling the child we spawned.
    unsafe { libc::kill(watch.id() as i32, libc::SIGINT) };
    let t = Instant::now();
    loop {
        if let Some(s) = watch.try_wait().unwrap() {
            assert!(s.success(), "{s:?}");
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "watch did not exit on SIGINT"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// 200 sockets that send only `GET / HTTP/1.1\r\n` (no handshake) neither hold the server
/// open nor lock a real client out: they are closed after the handshake timeout, the cap
/// refuses the rest at once, and a real client then gets its data.
#[test]
fn sockets_without_a_handshake_cannot_lock_a_client_out() {
    use std::io::{Read, Write};
    let dir = tempfile::tempdir().unwrap();
    let (mut child, url) = demo_with_live(dir.path(), &["--realtime", "--duration", "60s"]);
    let addr = url.trim_start_matches("ws://").to_string();
    let mut idle = vec![];
    for _ in 0..200 {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        let _ = s.write_all(b"GET / HTTP/1.1\r\n");
        idle.push(s);
    }
    // Every idle socket is closed by the server within the timeout (+ margin).
    std::thread::sleep(roadlog::sinks::live_gate::HANDSHAKE_TIMEOUT + Duration::from_secs(2));
    let mut closed = 0;
    for s in &mut idle {
        s.set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut b = [0u8; 16];
        match s.read(&mut b) {
            Ok(0) => closed += 1,
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => closed += 1,
            _ => {}
        }
    }
    assert_eq!(closed, 200, "idle sockets still open");
    let mut got = 0;
    let ok = rt()
        .block_on(ws_client::run(
            &url,
            |t| t == "/roadlog/status",
            |m| {
                let v: serde_json::Value = serde_json::from_slice(&m.data).unwrap_or_default();
                if v["component"] == "live" {
                    got += 1;
                    let c = &v["counters"];
                    let timeouts = c["handshake_timeouts"].as_f64().unwrap();
                    let refused = c["refused_full"].as_f64().unwrap();
                    // 16 admitted and timed out, the other 184 refused at once.
                    assert_eq!(timeouts + refused, 200.0, "{v}");
                    assert!(timeouts >= 16.0, "{v}");
                    return Flow::Stop;
                }
                Flow::Continue
            },
        ))
        .unwrap();
    assert!(ok && got == 1, "the real client got the live status");
    let _ = child.kill();
    let _ = child.wait();
}

/// A client that speaks `foxglove.websocket.v1` — the real `@foxglove/ws-protocol`
/// `FoxgloveClient` from npm (tests/js, installed by `.ci/run`) — connects, gets its own
/// subprotocol back, is advertised the channels, and decodes `/gnss/fix` as
/// `foxglove.LocationFix` from the channel's schema. Before, the SDK refused it with HTTP 400
/// ("Missing expected sec-websocket-protocol header").
#[test]
fn a_foxglove_websocket_v1_client_from_npm_is_served() {
    let js = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/js");
    assert!(
        js.join("node_modules/@foxglove/ws-protocol").is_dir(),
        "install the test client: npm install --prefix tests/js (nodejs and npm from Debian)"
    );
    let dir = tempfile::tempdir().unwrap();
    let (mut child, url) = demo_with_live(dir.path(), &["--speedup", "10", "--duration", "100s"]);
    let out = Command::new("node")
        .arg(js.join("legacy_client.js"))
        .arg(&url)
        .output()
        .expect("node runs");
    let _ = child.kill();
    let _ = child.wait();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|_| {
        panic!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        )
    });
    assert!(out.status.success(), "{v}");
    assert_eq!(v["protocol"], "foxglove.websocket.v1", "{v}");
    assert!(v["channels"].as_u64().unwrap() >= 5, "{v}");
    assert_eq!(v["fixes"], 5, "{v}");
    assert!((v["latitude"].as_f64().unwrap() - 12.97).abs() < 0.1, "{v}");
}

/// Voluntary context switches of a process's main thread (the pipeline's) a second, over
/// `over`: counted by the kernel, not timed.
fn pipeline_wakeups_per_s(pid: u32, over: Duration) -> f64 {
    let read = || {
        let s = std::fs::read_to_string(format!("/proc/{pid}/task/{pid}/status")).unwrap();
        s.lines()
            .find_map(|l| l.strip_prefix("voluntary_ctxt_switches:"))
            .and_then(|v| v.trim().parse::<u64>().ok())
            .unwrap()
    };
    let (a, t0) = (read(), Instant::now());
    std::thread::sleep(over);
    (read() - a) as f64 / t0.elapsed().as_secs_f64()
}

/// While nobody watches live, the pipeline lets its inputs gather between wake-ups (every
/// 100 ms, issue 18) instead of waking for each GNSS fix and CAN hand-over: 103 a second
/// before. (That a client brings the per-input wake-ups back is `runtime::pipeline`'s unit
/// test: on a loaded machine a watched pipeline that falls behind stops blocking at all, so
/// its context switches say nothing; `bench live` measures its latency.)
#[test]
fn the_pipeline_wakes_seldom_while_nobody_watches() {
    let dir = tempfile::tempdir().unwrap();
    let (mut child, _url) = demo_with_live(
        dir.path(),
        &[
            "--realtime",
            "--repeat",
            "--can-hz",
            "2000",
            "--duration",
            "3600s",
        ],
    );
    std::thread::sleep(Duration::from_secs(2));
    let unwatched = pipeline_wakeups_per_s(child.id(), Duration::from_secs(3));
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        unwatched <= 25.0,
        "{unwatched:.1} wake-ups a second with nobody watching"
    );
}

/// A live port already in use gives one warning of ours, and the Foxglove SDK's internal
/// lines ("Started server on 127.0.0.1:45833", "Shutting down": the port behind the gate) are
/// not shown, whether the port is free or not.
#[test]
fn a_busy_live_port_is_one_warning_and_the_sdks_own_lines_are_not_shown() {
    let busy = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = busy.local_addr().unwrap().to_string();
    let dir = tempfile::tempdir().unwrap();
    for live in [addr.as_str(), "127.0.0.1:0"] {
        let o = Command::new(env!("CARGO_BIN_EXE_roadlog"))
            .args([
                "demo",
                "--speedup",
                "max",
                "--duration",
                "2s",
                "--live",
                live,
                "--out",
            ])
            .arg(dir.path().join(live.replace(':', "_")))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{err}");
        assert!(
            !err.contains("Started server") && !err.contains("Shutting down"),
            "{err}"
        );
        let warned = err.contains("no live view") && err.contains("is the port in use");
        assert_eq!(warned, live == addr, "{live}: {err}");
    }
    drop(busy);
}
