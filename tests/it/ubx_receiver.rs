//! A u-blox receiver on a real pseudo-terminal through `roadlog run`: a fake receiver built on
//! pyubx2 (tests/py/ublox_receiver.py) sends a moving session of pyubx2-encoded NAV-PVT
//! frames at 10 and 25 Hz with NMEA interleaved, garbage between epochs and a replug; every
//! epoch must be recorded with its exact values (checked by pyubx2 against what was sent).
//! With `[gnss.ublox]`, roadlog sets the receiver up (pyubx2 parses what it sent) and reports
//! the receiver's ACK or NAK.

use crate::common;
use crate::common::ubx_reference;

use common::mcaps;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn py(script: &str) -> Command {
    let mut c = Command::new("python3");
    c.arg(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/py")
            .join(script),
    );
    c
}

/// The fake receiver, started; returns when its pty link exists.
fn receiver(link: &Path, args: &[&str]) -> Child {
    let child = py("ublox_receiver.py")
        .arg("--link")
        .arg(link)
        .args(args)
        .stdin(Stdio::piped())
        .spawn()
        .expect("python3 with pyubx2 (pip install pyubx2==1.4.0)");
    for _ in 0..100 {
        if link.exists() {
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(link.exists(), "the fake receiver made no pty");
    child
}

/// `roadlog run` on the receiver's link with `extra` config lines after `[gnss]`.
fn daemon(dir: &Path, link: &Path, extra: &str) -> Child {
    let cfg = dir.join("roadlog.toml");
    std::fs::write(
        &cfg,
        format!(
            "[gnss]\ndevice = \"{}\"\nprotocol = \"auto\"\n{extra}\n\
             [recorder]\ndir = \"rec\"\nflush_interval_s = 0.5\n",
            link.display()
        ),
    )
    .unwrap();
    common::spawn_run(&cfg)
}

/// Wait for the receiver to finish its session, then stop the daemon; its stderr.
fn finish(mut rx: Child, mut daemon: Child) -> String {
    assert!(rx.wait().unwrap().success(), "the fake receiver failed");
    std::thread::sleep(Duration::from_millis(800));
    common::stop_cleanly(&mut daemon)
}

/// pyubx2's value-for-value comparison of the frames sent with the recording.
fn compare(sent: &Path, rec: &Path) -> serde_json::Value {
    let files = mcaps(rec);
    assert!(!files.is_empty(), "nothing recorded");
    let mut args = vec![std::ffi::OsString::from("compare"), sent.into()];
    args.extend(files.into_iter().map(Into::into));
    ubx_reference::json(&args)
}

/// The recorded events (kind, detail) and the last GNSS status's counters.
fn events_and_status(rec: &Path) -> (Vec<(String, String)>, serde_json::Value) {
    let mut events = vec![];
    let mut status = serde_json::Value::Null;
    for f in mcaps(rec) {
        for m in common::read_messages(&f) {
            let v = common::payload_json(&m.topic, &m.data);
            match m.topic.as_str() {
                "/roadlog/events" => events.push((
                    v["kind"].as_str().unwrap_or_default().to_string(),
                    v["detail"].as_str().unwrap_or_default().to_string(),
                )),
                "/roadlog/status" if v["component"] == "gnss0" => status = v,
                _ => {}
            }
        }
    }
    (events, status)
}

#[test]
fn a_moving_session_at_10_and_25_hz_is_recorded_epoch_for_epoch() {
    for hz in ["10", "25"] {
        let dir = tempfile::tempdir().unwrap();
        let link = dir.path().join("ublox");
        let sent = dir.path().join("sent.ubx");
        let args = [
            "--hz",
            hz,
            "--seconds",
            "10",
            "--nmea",
            "--garbage",
            "7",
            "--replug-at",
            "5",
            "--go-on-stdin",
            "--sent",
        ];
        let mut rx = receiver(&link, &[&args[..], &[sent.to_str().unwrap()]].concat());
        let d = daemon(dir.path(), &link, "");
        std::thread::sleep(Duration::from_millis(700)); // the daemon opens the port
        rx.stdin.as_mut().unwrap().write_all(b"go\n").unwrap();
        let err = finish(rx, d);
        let rec = dir.path().join("rec");
        let same = compare(&sent, &rec);
        let n = same["nav_pvt"].as_u64().unwrap();
        let want = 10 * hz.parse::<u64>().unwrap();
        assert!(n + 1 >= want, "{hz} Hz: {n} epochs; {err}");
        let (events, status) = events_and_status(&rec);
        assert!(
            events.iter().any(|(k, _)| k == "gap"),
            "the replug is a gap: {events:?}"
        );
        assert_eq!(status["state"], "ubx", "auto-detected: {status}");
        assert!(status["counters"]["nmea_sentences"].as_f64().unwrap() > 0.0);
        assert!(status["counters"]["bytes_skipped"].as_f64().unwrap() > 0.0);
    }
}

fn setup_run(answer: &str, protver: &str) -> (serde_json::Value, PathBuf, tempfile::TempDir) {
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("ublox");
    let sent = dir.path().join("sent.ubx");
    let log = dir.path().join("log.json");
    let rx = receiver(
        &link,
        &[
            "--hz",
            "2",
            "--seconds",
            "8",
            "--nmea",
            "--replug-at",
            "4",
            "--answer",
            answer,
            "--protver",
            protver,
            "--sent",
            sent.to_str().unwrap(),
            "--log",
            log.to_str().unwrap(),
        ],
    );
    let setup = "[gnss.ublox]\nrate_hz = 25\ndynamic_model = \"automotive\"\nnav_pvt = true\nnmea = false\n";
    let d = daemon(dir.path(), &link, setup);
    let err = finish(rx, d);
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&log).unwrap()).unwrap();
    let same = compare(&sent, &dir.path().join("rec"));
    assert!(same["nav_pvt"].as_u64().unwrap() > 10, "{same}; {err}");
    (log, dir.path().join("rec"), dir)
}

/// What the receiver parsed, by identity.
fn received<'a>(log: &'a serde_json::Value, identity: &str) -> Vec<&'a serde_json::Value> {
    log["received"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|m| m["identity"] == identity)
        .collect()
}

#[test]
fn a_protocol_27_receiver_is_set_up_by_cfg_valset_at_start_and_after_a_replug() {
    let (log, rec, _dir) = setup_run("ack", "27.11");
    let valsets = received(&log, "CFG-VALSET");
    assert_eq!(valsets.len(), 2, "at start and after the replug: {log}");
    for v in &valsets {
        let a = &v["attrs"];
        assert_eq!(a["ram"], 1, "RAM only: {a}");
        assert_eq!(a["CFG_RATE_MEAS"], 40, "{a}");
        assert_eq!(a["CFG_NAVSPG_DYNMODEL"], 4, "automotive: {a}");
        assert_eq!(a["CFG_MSGOUT_UBX_NAV_PVT_UART1"], 1, "{a}");
        assert_eq!(a["CFG_UART1OUTPROT_NMEA"], 0, "{a}");
    }
    assert_eq!(received(&log, "MON-VER").len(), 2);
    // The set-up took effect: 25 Hz, NMEA off.
    assert!(log["rates"].as_array().unwrap().iter().all(|r| r == 25.0));
    let epochs = log["epochs"].as_u64().unwrap();
    assert!(epochs > 100, "{epochs} epochs: the rate was raised");
    let (events, status) = events_and_status(&rec);
    let setups: Vec<_> = events
        .iter()
        .filter(|(k, _)| k == "receiver_setup")
        .collect();
    assert_eq!(setups.len(), 2, "{events:?}");
    for (_, d) in &setups {
        assert!(
            d.contains("protocol 27.11") && d.contains("acknowledged"),
            "{d}"
        );
    }
    assert_eq!(status["state"], "ubx");
}

#[test]
fn an_m8_that_refuses_is_reported_and_read_as_it_is() {
    let (log, rec, _dir) = setup_run("nak", "18.00");
    // Protocol 18: the M8 messages, no CFG-VALSET.
    assert!(received(&log, "CFG-VALSET").is_empty(), "{log}");
    let rate = received(&log, "CFG-RATE");
    assert_eq!(rate.len(), 2, "{log}");
    assert_eq!(rate[0]["attrs"]["measRate"], 40);
    assert_eq!(received(&log, "CFG-NAV5")[0]["attrs"]["dynModel"], 4);
    assert_eq!(
        received(&log, "CFG-MSG").len(),
        2 * 7,
        "NAV-PVT and six NMEA"
    );
    let (events, _) = events_and_status(&rec);
    let refused = events
        .iter()
        .filter(|(k, d)| k == "receiver_setup" && d.contains("refused (ACK-NAK)"))
        .count();
    assert_eq!(refused, 2, "{events:?}");
    // Refused: the receiver kept 2 Hz and its NMEA, and every epoch is recorded all the same.
    assert!(log["rates"].as_array().unwrap().is_empty());
}

#[test]
fn a_receiver_set_up_beforehand_needs_no_set_up() {
    // No [gnss.ublox]: roadlog writes nothing to the receiver.
    let dir = tempfile::tempdir().unwrap();
    let link = dir.path().join("ublox");
    let log = dir.path().join("log.json");
    let mut rx = receiver(
        &link,
        &[
            "--hz",
            "10",
            "--seconds",
            "3",
            "--go-on-stdin",
            "--log",
            log.to_str().unwrap(),
        ],
    );
    let d = daemon(dir.path(), &link, "");
    std::thread::sleep(Duration::from_millis(700));
    rx.stdin.as_mut().unwrap().write_all(b"go\n").unwrap();
    finish(rx, d);
    let log: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&log).unwrap()).unwrap();
    assert!(log["received"].as_array().unwrap().is_empty(), "{log}");
    // The session's GNSS time is not the host's: the time base re-anchors into a new file.
    let n: usize = mcaps(&dir.path().join("rec"))
        .iter()
        .map(|f| {
            common::read_messages(f)
                .iter()
                .filter(|m| m.topic == "/gnss/fields")
                .count()
        })
        .sum();
    assert!(n >= 25, "{n}");
}
