//! One config check: `check-config` refuses exactly what `run` (or `upload`, with
//! `--for upload`) refuses, with the same `FILE:LINE:COLUMN` lines, and every problem of a
//! file comes in one run — types, ranges, named files, devices and the recording folder.

use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const DBC: &str = include_str!("../../config/dyno.dbc");
const KEY: &str = "access_key_id = AKIATEST\nsecret_access_key = s3cretvalue\n";
const UPLOAD: &str = "[upload]\nendpoint = \"http://127.0.0.1:9\"\nbucket = \"fleet\"\nvehicle_id = \"a\"\ncredentials_file = \"s3.key\"\n";

/// Files beside a config: (name, text).
type Files<'a> = &'a [(&'a str, &'a str)];

/// A config and its files in a fresh folder; `TTY` in the text stands for a held pty.
fn folder(text: &str, files: Files) -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    for (name, body) in files {
        std::fs::write(dir.path().join(name), body).unwrap();
    }
    let cfg = dir.path().join("bad.toml");
    std::fs::write(&cfg, text.replace("TTY", common::held_tty())).unwrap();
    (dir, cfg)
}

/// The `FILE:LINE:COLUMN: …` problem lines of a command's stderr (warnings and log lines
/// left out), in order.
fn problem_lines(stderr: &str, cfg: &Path) -> Vec<String> {
    let at = format!("{}:", cfg.display());
    stderr
        .lines()
        .map(|l| l.trim_start_matches("roadlog: error: "))
        .filter(|l| l.starts_with(&at) && !l.contains(": warning: "))
        .map(str::to_string)
        .collect()
}

/// `check-config --for PURPOSE`: its exit code and problem lines.
fn check_config(cfg: &Path, purpose: &str) -> (i32, Vec<String>, String) {
    let out = common::bin()
        .args(["check-config", "--for", purpose])
        .arg(cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (
        out.status.code().unwrap_or(-1),
        problem_lines(&err, cfg),
        err,
    )
}

/// The command itself, which must refuse at once (killed and failed after 30 s).
fn refused_by(mut c: Command, cfg: &Path) -> (i32, Vec<String>, String) {
    let mut child = c
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("{} was not refused: the command started", cfg.display());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (
        out.status.code().unwrap_or(-1),
        problem_lines(&err, cfg),
        err,
    )
}

fn upload_command(cfg: &Path, recordings: &Path) -> Command {
    let mut c = common::bin();
    c.arg("upload").arg(recordings).arg("--config").arg(cfg);
    c
}

/// Bad daemon configs, each with a part of the problem every line must name.
const BAD_FOR_RUN: &[(&str, &str)] = &[
    (
        "[recorder]\ndir = \"/proc/nope\"\n",
        "/proc/nope: cannot create it",
    ),
    ("[recorder]\ndir = \"/sys/nope/rec\"\n", "cannot create it"),
    ("[recorder]\ndir = \"afile/rec\"\n", "afile is not a folder"),
    (
        "[gnss]\ndevice = \"/tmp\"\n",
        "is a folder, not a serial device",
    ),
    ("[gnss]\ndevice = \"/dev/null\"\n", "not a terminal"),
    ("[can]\ninterface = \"lo\"\n", "`lo` is not a CAN interface"),
    (
        "[can]\ninterface = \"vcan9\"\ndbc = \"dyno.dbc\"\n[can.signals]\ntorque = \"DynoTorque.Nope\"\n",
        "`DynoTorque.Nope` is not a signal of the DBC",
    ),
    (
        "[can]\ninterface = \"vcan9\"\n[can.signals]\ntorque = \"DynoTorque.EngineTorque\"\n",
        "no dbc to find them in",
    ),
    (
        "[can]\ninterface = \"vcan9\"\ndbc = \"afile\"\n",
        "[can] dbc",
    ),
    ("[live]\nbind = \"0.0.0.0:8765\"\n", "live.bind"),
    (
        "[live]\ntls_cert = \"/dev/zero\"\ntls_key = \"/dev/zero\"\n",
        "tls_",
    ),
    ("[live]\ntoken_file = \"short.token\"\n", "token"),
    (
        "[gnss]\ndevice = \"TTY\"\n[recorder]\ndir = \"rec\"\n[upload]\nendpoint = \"http://127.0.0.1:9\"\nbucket = \"fleet\"\nvehicle_id = \"a\"\ncredentials_file = \"none.key\"\n",
        "upload credentials",
    ),
    (
        "[mqtt]\nurl = \"mqtts://127.0.0.1\"\nvehicle_id = \"r1\"\nca_file = \"afile\"\n",
        "[mqtt] ca_file",
    ),
];

#[test]
fn check_config_refuses_exactly_what_run_refuses_with_the_same_lines() {
    for (text, what) in BAD_FOR_RUN {
        let (_dir, cfg) = folder(
            text,
            &[
                ("dyno.dbc", DBC),
                ("afile", "not a folder, not a DBC, not a certificate"),
                ("short.token", "abc\n"),
            ],
        );
        let (code, checked, err) = check_config(&cfg, "run");
        assert_eq!(code, 1, "check-config took {text:?}: {err}");
        assert!(!checked.is_empty(), "{text:?}: {err}");
        assert!(
            checked.iter().any(|l| l.contains(what)),
            "{text:?}: no line names {what:?}: {err}"
        );
        let (code, refused, err) = refused_by(common::run_command(&cfg), &cfg);
        assert_ne!(code, 0, "run took {text:?}: {err}");
        assert_eq!(refused, checked, "run and check-config differ on {text:?}");
    }
}

#[test]
fn every_problem_of_a_file_comes_in_one_run_types_ranges_files_and_folders() {
    // A type error, range errors (baud, crr, endpoint, bucket), a missing credentials file
    // and a folder that cannot be made: all at once, in file order (they came in three
    // rounds, each hiding the next).
    let text = "[gnss]\ndevice = \"TTY\"\nbaud = 12345\ndate = 5\n[vehicle]\ncrr = 0.5\n\
                [upload]\nendpoint = \"ftp://x\"\nbucket = \"A_B\"\nvehicle_id = \"a\"\n\
                credentials_file = \"nope.key\"\n[recorder]\ndir = \"/proc/nope\"\n\
                flush_interval_s = \"soon\"\n[coastdown]\nmin_pairz = 3\n";
    let (_dir, cfg) = folder(text, &[]);
    let (code, lines, err) = check_config(&cfg, "run");
    assert_eq!(code, 1);
    let at: Vec<(usize, &str)> = vec![
        (3, "gnss.baud: 12345 is not a standard baud rate"),
        (4, "invalid type"),
        (6, "vehicle.crr: 0.5 is out of range"),
        (8, "upload.endpoint"),
        (9, "upload.bucket"),
        (11, "upload credentials"),
        (13, "/proc/nope: cannot create it"),
        (14, "invalid type"),
        (16, "unknown field `min_pairz`"),
    ];
    assert_eq!(lines.len(), at.len(), "{err}");
    for (l, (line, what)) in lines.iter().zip(at) {
        let place = format!("{}:{line}:", cfg.display());
        assert!(l.starts_with(&place) && l.contains(what), "{l}\n{err}");
    }
    let (_, refused, _) = refused_by(common::run_command(&cfg), &cfg);
    assert_eq!(refused, lines);
    // A section whose required key has the wrong type is left out; the others are still
    // checked.
    let text = "[upload]\nendpoint = 5\nbucket = \"fleet\"\nvehicle_id = \"a\"\n\
                credentials_file = \"s3.key\"\n[recorder]\ndir = \"/proc/nope\"\n";
    let (_dir, cfg) = folder(text, &[("s3.key", KEY)]);
    let (_, lines, err) = check_config(&cfg, "run");
    assert_eq!(lines.len(), 2, "{err}");
    assert!(
        lines[0].contains(":2:") && lines[1].contains("/proc/nope"),
        "{err}"
    );
}

#[test]
fn an_upload_only_config_is_what_upload_takes_and_check_config_for_upload_agrees() {
    let recs = tempfile::tempdir().unwrap();
    let (_dir, cfg) = folder(UPLOAD, &[("s3.key", KEY)]);
    let (code, lines, err) = check_config(&cfg, "upload");
    assert_eq!((code, lines.len()), (0, 0), "{err}");
    // The daemon would take it too (it records nothing, so uploads nothing): a warning.
    let (code, _, err) = check_config(&cfg, "run");
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: [upload] without [recorder]"),
        "{err}"
    );
    let out = upload_command(&cfg, recs.path()).output().unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", common::output_text(&out));
    // Bad upload configs: refused by both with the same lines.
    let bad: &[(&str, Files, &str)] = &[
        (UPLOAD, &[], "cannot read"),
        (
            UPLOAD,
            &[("s3.key", "access_key_id = AKIA\n")],
            "secret_access_key",
        ),
        (
            "[upload]\nendpoint = \"http://127.0.0.1:99999\"\nbucket = \"fleet\"\nvehicle_id = \"a\"\ncredentials_file = \"s3.key\"\n",
            &[("s3.key", KEY)],
            "upload.endpoint",
        ),
        ("[recorder]\ndir = \"rec\"\n", &[], "no [upload] section"),
        (
            "[upload]\nendpoint = \"http://127.0.0.1:9\"\nbucket = \"fleet\"\ncredentials_file = \"s3.key\"\n",
            &[("s3.key", KEY)],
            "missing field `vehicle_id`",
        ),
    ];
    for (text, files, what) in bad {
        let (_dir, cfg) = folder(text, files);
        let (code, checked, err) = check_config(&cfg, "upload");
        assert_eq!(code, 1, "{text:?}: {err}");
        assert!(checked.iter().any(|l| l.contains(what)), "{what:?}: {err}");
        assert!(!err.contains("s3cretvalue"), "{err}");
        let (code, refused, err) = refused_by(upload_command(&cfg, recs.path()), &cfg);
        assert_ne!(code, 0, "{err}");
        assert_eq!(
            refused, checked,
            "upload and check-config differ on {text:?}"
        );
    }
}

#[test]
fn a_good_config_passes_both_and_the_daemon_starts() {
    let (dir, cfg) = folder(
        "[gnss]\ndevice = \"TTY\"\n[recorder]\ndir = \"rec\"\nflush_interval_s = 0.2\n",
        &[],
    );
    let (code, _, err) = check_config(&cfg, "run");
    assert_eq!(code, 0, "{err}");
    // check-config made nothing (its probe folder is gone).
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "{left:?}");
    let mut child = common::run_command(&cfg)
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let rec = dir.path().join("rec");
    while std::fs::read_dir(&rec).map_or(0, |d| d.count()) == 0 {
        assert!(child.try_wait().unwrap().is_none(), "run stopped");
        assert!(start.elapsed() < Duration::from_secs(60), "no recording");
        std::thread::sleep(Duration::from_millis(100));
    }
    common::stop_cleanly(&mut child);
}
