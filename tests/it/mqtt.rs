//! Live summaries over MQTT against a real broker (mosquitto on 127.0.0.1 with TLS, a
//! password file, client certificates and a per-vehicle ACL), read by an independent client
//! (`mosquitto_sub`): birth and last will, summaries at the documented cadence and form,
//! events, a broker restart, a box that tries another vehicle's topics, and no password in
//! any recording, live channel or message.

use crate::common;

use common::Daemon;
use common::mosquitto::{self, Message, Mosquitto};
use std::io::Write;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::time::{Duration, Instant};

/// A VBOX 3i frame now, at `speed` m/s, `i` steps along.
fn vbox_frame(i: u32, speed: f64) -> Vec<u8> {
    common::vbox::VboxFrame::now()
        .position(18.52 + i as f64 * 1e-5, 73.85)
        .speed(speed)
        .heading(0.0)
        .height(560.0)
        .bytes()
}

/// The receiver on a pty: 10 Hz fixes at the speed in `speed_cmps` (cm/s) while `sending`.
struct Receiver {
    stop: Arc<AtomicBool>,
    pub sending: Arc<AtomicBool>,
    pub speed_cmps: Arc<AtomicU32>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Receiver {
    fn start(mut pty: serialport::TTYPort) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let sending = Arc::new(AtomicBool::new(true));
        let speed_cmps = Arc::new(AtomicU32::new(800));
        let (s, on, v) = (stop.clone(), sending.clone(), speed_cmps.clone());
        let thread = std::thread::spawn(move || {
            let mut i = 0;
            while !s.load(Ordering::Relaxed) {
                if on.load(Ordering::Relaxed) {
                    let speed = v.load(Ordering::Relaxed) as f64 / 100.0;
                    // Before the daemon opens its end a write can fail: keep sending.
                    let _ = pty.write_all(&vbox_frame(i, speed));
                    i += 1;
                }
                std::thread::sleep(Duration::from_millis(100));
            }
        });
        Self {
            stop,
            sending,
            speed_cmps,
            thread: Some(thread),
        }
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// `roadlog run` on a pty receiver, recording to `DIR/rec`, with `mqtt` as its `[mqtt]`.
fn daemon(dir: &Path, mqtt: &str) -> (Daemon, Receiver) {
    let (d, rx, _, _) = daemon_with(dir, "", mqtt, &[]);
    (d, rx)
}

use common::Log;

/// [`daemon`] with more `[live]` keys and environment; also returns the live URL.
fn daemon_with(
    dir: &Path,
    live: &str,
    mqtt: &str,
    env: &[(&str, &str)],
) -> (Daemon, Receiver, String, Log) {
    use serialport::SerialPort;
    let (master, slave) = common::pty_pair();
    let device = slave.name().unwrap();
    let more = format!("[live]\nbind = \"127.0.0.1:0\"\n{live}{mqtt}");
    let cfg = common::pty_daemon_config(dir, &device, "vbox3i", &more);
    let mut child = common::run_command(&cfg)
        .envs(env.iter().copied())
        .spawn()
        .unwrap();
    let (url, log) = common::live_url_keeping_log(&mut child);
    drop(slave);
    (Daemon(child), Receiver::start(master), url, log)
}

fn status_is(m: &Message, vehicle: &str, state: &str) -> bool {
    m.topic == format!("roadlog/v1/{vehicle}/status") && m.json()["state"] == state
}

fn stop(d: &mut Daemon) -> String {
    common::stop_cleanly(&mut d.0)
}

#[test]
fn birth_summaries_events_and_a_clean_stop_over_tls_with_a_password() {
    let t = tempfile::tempdir().unwrap();
    let broker = Mosquitto::start(&t.path().join("broker"));
    let sub = broker.subscribe("roadlog/v1/#");
    let section = broker.password_section(t.path(), "rick-01", "rick-01", 5);
    let (mut child, rx) = daemon(t.path(), &section);
    let online = sub
        .wait_for(Duration::from_secs(20), |m| {
            status_is(m, "rick-01", "online")
        })
        .unwrap_or_else(|| panic!("no online status: {}", broker.log()));
    let birth = online.json();
    assert_eq!(birth["schema"], "roadlog.status/1");
    assert_eq!(birth["vehicle"], "rick-01");
    assert_eq!(birth["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(birth["session"], "0001");
    assert!(
        birth["boot_time"].is_string() && birth["started"].is_string(),
        "{birth}"
    );
    // Moving at 8 m/s: a summary a second with the fix in it.
    let moving =
        |m: &Message| m.topic == "roadlog/v1/rick-01/summary" && m.json()["moving"] == true;
    sub.wait_for(Duration::from_secs(20), moving)
        .expect("a summary while moving");
    std::thread::sleep(Duration::from_secs(4));
    let last = sub
        .messages()
        .into_iter()
        .rev()
        .find(|m| moving(m))
        .unwrap();
    let s = last.json();
    assert_eq!(s["schema"], "roadlog.summary/1");
    assert!((s["speed_kmh"].as_f64().unwrap() - 28.8).abs() < 0.1, "{s}");
    assert!(
        (s["latitude_deg"].as_f64().unwrap() - 18.52).abs() < 0.01,
        "{s}"
    );
    assert!(s["gnss_time"].as_str().unwrap().ends_with('Z'), "{s}");
    assert_eq!(s["recording"]["state"], "recording", "{s}");
    assert!(s["power_kw"].as_f64().is_some_and(|p| p > 0.0), "{s}");
    assert!(s["disk_free_bytes"].as_f64().unwrap() > 0.0, "{s}");
    let n_moving = sub.messages().iter().filter(|m| moving(m)).count();
    assert!(
        (3..=8).contains(&n_moving),
        "{n_moving} summaries in about 4 s while moving (1 Hz)"
    );
    // The receiver goes quiet: `fix_lost` is an event (QoS 1); then it is back.
    rx.sending.store(false, Ordering::Relaxed);
    let lost = sub
        .wait_for(Duration::from_secs(15), |m| {
            m.topic == "roadlog/v1/rick-01/event" && m.json()["kind"] == "fix_lost"
        })
        .expect("a fix_lost event");
    assert_eq!(lost.json()["schema"], "roadlog.event/1");
    rx.speed_cmps.store(0, Ordering::Relaxed);
    rx.sending.store(true, Ordering::Relaxed);
    sub.wait_for(Duration::from_secs(15), |m| {
        m.topic == "roadlog/v1/rick-01/event" && m.json()["kind"] == "fix_regained"
    })
    .expect("a fix_regained event");
    // At rest: every 10 s, so at most one more in 5 s.
    sub.wait_for(Duration::from_secs(15), |m| {
        m.topic == "roadlog/v1/rick-01/summary" && m.json()["moving"] == false
    })
    .expect("a summary at rest");
    let at_rest_from = Instant::now();
    std::thread::sleep(Duration::from_secs(5));
    let n_rest = sub
        .messages()
        .iter()
        .filter(|m| m.at > at_rest_from && m.topic.ends_with("/summary"))
        .count();
    assert!(n_rest <= 1, "{n_rest} summaries in 5 s at rest");
    drop(rx);
    let err = stop(&mut child);
    let bye = sub
        .wait_for(Duration::from_secs(10), |m| {
            status_is(m, "rick-01", "offline")
        })
        .expect("an offline status at the stop");
    assert_eq!(bye.json()["reason"], "stopped");
    // Retained: a reader that comes later is told too.
    let late = broker.subscribe("roadlog/v1/rick-01/status");
    let kept = late
        .wait_for(Duration::from_secs(5), |_| true)
        .expect("a retained status");
    assert!(
        kept.retained && kept.json()["state"] == "offline",
        "{kept:?}"
    );
    // The password is in no recording, no message and no log line.
    let secret = mosquitto::password("rick-01");
    for f in common::mcaps(&t.path().join("rec")) {
        let bytes = std::fs::read(&f).unwrap();
        assert!(
            !bytes.windows(secret.len()).any(|w| w == secret.as_bytes()),
            "{} holds the MQTT password",
            f.display()
        );
    }
    assert!(sub.messages().iter().all(|m| !m.payload.contains(secret)));
    assert!(!err.contains(secret));
}

#[test]
fn sigkill_leaves_a_retained_offline_and_a_restarted_broker_is_joined_again() {
    let t = tempfile::tempdir().unwrap();
    let mut broker = Mosquitto::start(&t.path().join("broker"));
    let keepalive = 2;
    // Logged in by its client certificate (CN rick-02) this time.
    let (mut child, _rx) = daemon(t.path(), &broker.cert_section("rick-02", keepalive));
    {
        let sub = broker.subscribe("roadlog/v1/rick-02/#");
        sub.wait_for(Duration::from_secs(20), |m| {
            status_is(m, "rick-02", "online")
        })
        .unwrap_or_else(|| panic!("no online status: {}", broker.log()));
    }
    // The broker dies and comes back (its retained messages gone): the box logs in again
    // and says it is online.
    broker.restart();
    let sub = broker.subscribe("roadlog/v1/rick-02/#");
    sub.wait_for(Duration::from_secs(45), |m| {
        status_is(m, "rick-02", "online")
    })
    .unwrap_or_else(|| panic!("not online again after the restart: {}", broker.log()));
    sub.wait_for(Duration::from_secs(10), |m| m.topic.ends_with("/summary"))
        .expect("summaries after the restart");
    // SIGKILL: no goodbye; the broker publishes the last will.
    let killed = Instant::now();
    child.0.kill().unwrap();
    let _ = child.0.wait();
    let will = sub
        .wait_for(Duration::from_secs_f64(keepalive as f64 * 1.5 + 2.0), |m| {
            status_is(m, "rick-02", "offline")
        })
        .unwrap_or_else(|| panic!("no last will: {}", broker.log()));
    eprintln!(
        "last will {:.2} s after SIGKILL (keep-alive {keepalive} s)",
        will.at.duration_since(killed).as_secs_f64()
    );
    assert_eq!(will.json()["reason"], "connection lost");
    let late = broker.subscribe("roadlog/v1/rick-02/status");
    let kept = late
        .wait_for(Duration::from_secs(5), |_| true)
        .expect("a retained status");
    assert!(
        kept.retained && kept.json()["state"] == "offline",
        "{kept:?}"
    );
}

#[test]
fn a_box_logged_in_as_one_vehicle_cannot_publish_as_another() {
    let t = tempfile::tempdir().unwrap();
    let broker = Mosquitto::start(&t.path().join("broker"));
    let sub = broker.subscribe("roadlog/v1/#");
    // rick-01's password, rick-02's topics.
    let section = broker.password_section(t.path(), "rick-02", "rick-01", 5);
    let (mut child, _rx) = daemon(t.path(), &section);
    std::thread::sleep(Duration::from_secs(6));
    let got: Vec<Message> = sub.messages();
    assert!(got.is_empty(), "the broker let these through: {got:?}");
    let log = broker.log();
    assert!(
        log.contains("Denied PUBLISH") || log.contains("not authorised"),
        "the broker refused nothing: {log}"
    );
    // Recording went on regardless.
    let err = stop(&mut child);
    let files = common::mcaps(&t.path().join("rec"));
    assert!(!files.is_empty(), "{err}");
    let fixes = common::read_messages(&files[0])
        .iter()
        .filter(|m| m.topic == "/gnss/fix")
        .count();
    assert!(fixes > 20, "{fixes} fixes recorded; {err}");
}

/// The live view's token is a secret: with clients presenting it (a Bearer header, the URL's
/// query) and a wrong one refused, it is in no recording, no stderr line (at debug level),
/// no live status message and no MQTT message.
#[test]
fn the_live_token_is_in_no_recording_log_status_or_mqtt_message() {
    use roadlog::runtime::ws_client::{self, ClientOptions, ClientToken, Event, Flow};
    let t = tempfile::tempdir().unwrap();
    let token = common::random_token();
    std::fs::write(t.path().join("live.token"), format!("{token}\n")).unwrap();
    let broker = Mosquitto::start(&t.path().join("broker"));
    let sub = broker.subscribe("roadlog/v1/#");
    let section = broker.password_section(t.path(), "rick-01", "rick-01", 5);
    let (mut child, rx, url, log) = daemon_with(
        t.path(),
        "token_file = \"live.token\"\n",
        &section,
        &[("RUST_LOG", "debug")],
    );
    sub.wait_for(Duration::from_secs(20), |m| {
        status_is(m, "rick-01", "online")
    })
    .unwrap_or_else(|| panic!("no online status: {}", broker.log()));
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    // Status messages over the live view, the token in a header, then in the query.
    let mut statuses: Vec<Vec<u8>> = vec![];
    for (u, header) in [
        (url.clone(), Some(ClientToken(token.clone()))),
        (format!("{url}/?token={token}"), None),
    ] {
        let opts = ClientOptions {
            tls: None,
            token: header,
        };
        let mut n = 0;
        let ok = rt.block_on(ws_client::session_opts(
            &u,
            opts,
            |t| t == "/roadlog/status",
            |e| {
                if let Event::Message(m) = e {
                    statuses.push(m.data);
                    n += 1;
                }
                if n >= 6 { Flow::Stop } else { Flow::Continue }
            },
        ));
        assert_eq!(ok, Ok(true), "{}", ws_client::shown_url(&u));
    }
    let wrong = rt.block_on(ws_client::session(
        &format!("{url}/?token=x{token}"),
        |_| true,
        |_| Flow::Stop,
    ));
    let e = wrong.unwrap_err();
    assert!(
        e.message.contains("token refused") && !e.message.contains(&token),
        "{e}"
    );
    drop(rx);
    stop(&mut child);
    std::thread::sleep(Duration::from_millis(300)); // the last lines reach the log
    let err = log.lock().unwrap().clone();
    assert!(err.contains("live view: ws://127.0.0.1:"), "{err}");
    assert!(err.contains("DEBUG"), "debug logging was on: {err}");
    let mut files = 0;
    for f in common::mcaps(&t.path().join("rec")) {
        let bytes = std::fs::read(&f).unwrap();
        files += 1;
        assert!(
            !bytes.windows(token.len()).any(|w| w == token.as_bytes()),
            "{} holds the live token",
            f.display()
        );
    }
    assert!(files >= 1);
    assert!(sub.messages().len() >= 3);
    assert!(sub.messages().iter().all(|m| !m.payload.contains(&token)));
    assert!(!err.contains(&token), "the token is in the daemon's log");
    assert!(statuses.len() >= 12);
    for s in &statuses {
        assert!(!String::from_utf8_lossy(s).contains(&token));
    }
    // The live status shows who may watch, never the token itself.
    let live = statuses
        .iter()
        .map(|s| common::payload_json("/roadlog/status", s))
        .find(|v| v["component"] == "live")
        .expect("a live status");
    assert!(
        live["detail"]
            .as_str()
            .unwrap()
            .ends_with("who may watch: token"),
        "{live}"
    );
}
