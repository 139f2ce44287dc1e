//! `roadlog check-config`: every problem of a config, each at its file:line:column.

use crate::common;

use std::process::Command;

fn check(text: &str, files: &[(&str, &str)]) -> (i32, String, String, std::path::PathBuf) {
    let text = &text.replace("\"/dev/null\"", &format!("{:?}", common::held_tty()));
    let dir = tempfile::tempdir().unwrap();
    for (name, body) in files {
        std::fs::write(dir.path().join(name), body).unwrap();
    }
    let cfg = dir.path().join("roadlog.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .arg("check-config")
        .arg(&cfg)
        .output()
        .unwrap();
    let keep = dir.keep();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        keep.join("roadlog.toml"),
    )
}

const DBC: &str = include_str!("../../config/dyno.dbc");

#[test]
fn a_good_config_is_ok() {
    // A pty stands for the serial device (this machine has no CAN interface).
    let (code, out, err, _) = check(
        "[gnss]\ndevice = \"/dev/null\"\n\n[recorder]\ndir = \"rec\"\n",
        &[],
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.ends_with(": ok\n"), "{out}");
    // `lo` exists but is not CAN: refused by check-config and by run.
    let (code, _, err, cfg) = check(
        "[gnss]\ndevice = \"/dev/null\"\n\n[can]\ninterface = \"lo\"\ndbc = \"dyno.dbc\"\n\n[can.signals]\ntorque = \"DynoTorque.EngineTorque\"\n",
        &[("dyno.dbc", DBC)],
    );
    assert_eq!(code, 1);
    assert!(err.contains(":5:13: `lo` is not a CAN interface"), "{err}");
    let run = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .args(["run", "--config"])
        .arg(&cfg)
        .output()
        .unwrap();
    let e = String::from_utf8_lossy(&run.stderr);
    assert_eq!(run.status.code(), Some(1), "{e}");
    assert!(e.contains("not a CAN interface"), "{e}");
    // A folder as the GNSS device.
    let (code, _, err, _) = check("[gnss]\ndevice = \"/tmp\"\n", &[]);
    assert_eq!(code, 1);
    assert!(err.contains(":2:10: /tmp is a folder"), "{err}");
}

#[test]
fn what_is_missing_now_is_a_warning_and_what_can_never_work_an_error() {
    // `run` waits for a device or interface that is not there yet (a USB receiver plugged in
    // later); a signal the DBC lacks and a folder under a file can never work.
    let text = "[gnss]\ndevice = \"/dev/does-not-exist\"\n\n[can]\ninterface = \"nosuchcan9\"\ndbc = \"dyno.dbc\"\n\n[can.signals]\ntorque = \"DynoTorque.Nope\"\nspeed = \"DynoTorque.EngineSpeed\"\n\n[recorder]\ndir = \"afile/rec\"\n";
    let (code, _, err, cfg) = check(text, &[("dyno.dbc", DBC), ("afile", "not a folder")]);
    assert_eq!(code, 1);
    let f = cfg.display().to_string();
    let warnings: Vec<&str> = err.lines().filter(|l| l.contains(": warning: ")).collect();
    let errors: Vec<&str> = err.lines().filter(|l| !l.contains(": warning: ")).collect();
    assert_eq!(warnings.len(), 2, "{err}");
    assert!(
        warnings[0].starts_with(&format!(
            "{f}:2:10: warning: /dev/does-not-exist does not exist now; run waits for it"
        )),
        "{err}"
    );
    assert!(
        warnings[1].starts_with(&format!(
            "{f}:5:13: warning: no network interface `nosuchcan9`"
        )),
        "{err}"
    );
    assert_eq!(errors.len(), 2, "{err}");
    assert!(
        errors[0].starts_with(&format!("{f}:9:10: `DynoTorque.Nope` is not a signal")),
        "{err}"
    );
    assert!(errors[1].starts_with(&format!("{f}:13:7: ")), "{err}");
    assert!(errors[1].contains("afile is not a folder"), "{err}");
}

#[test]
fn a_broken_dbc_and_bad_values_are_reported() {
    let (code, _, err, cfg) = check(
        "[can]\ninterface = \"nosuchcan9\"\ndbc = \"broken.dbc\"\n",
        &[("broken.dbc", "BO_ this is not a DBC")],
    );
    assert_eq!(code, 1);
    assert!(
        err.lines()
            .any(|l| l.starts_with(&format!("{}:3:7: ", cfg.display()))
                && l.contains("line 1, column 5: expected message_id in `BO_ this is not a DBC`")),
        "{err}"
    );
    let (code, _, err, cfg) = check("[recorder]\ndir = \"x\"\nflush_interval_s = -1\n", &[]);
    assert_eq!(code, 1);
    assert!(
        err.starts_with(&format!(
            "{}:3:20: recorder.flush_interval_s",
            cfg.display()
        )),
        "{err}"
    );
    let (code, _, err, _) = check("[live]\nbind = 8765\n", &[]);
    assert_eq!(code, 1);
    assert!(err.contains(":2:8: "), "type error at the value: {err}");
}

#[test]
fn a_latin1_dbc_is_read_and_parse_errors_name_the_line() {
    let mut latin1 = DBC.as_bytes().to_vec();
    // A unit with a Latin-1 degree sign, as real DBC files have.
    let at = latin1
        .windows(4)
        .position(|w| w == b"\"Nm\"")
        .expect("a unit in the DBC");
    latin1.splice(at + 1..at + 3, [0xB0, b'C']);
    let text =
        "[gnss]\ndevice = \"/dev/null\"\n[can]\ninterface = \"nosuchcan9\"\ndbc = \"x.dbc\"\n";
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("x.dbc"), &latin1).unwrap();
    let cfg = dir.path().join("roadlog.toml");
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .arg("check-config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("does not parse"), "{err}");
    // A broken DBC: one line naming where and what was expected, no parser structs.
    std::fs::write(dir.path().join("x.dbc"), "VERSION \"\"\n\nBO_ 100 Msg: 8 Vector__XXX\n SG_ x : 0|8@1+ (1,0) [0|255] \"\" Vector__XXX\nBO_ oops\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .arg("check-config")
        .arg(&cfg)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("does not parse"))
        .unwrap_or_else(|| panic!("{err}"));
    assert!(line.contains("line 5"), "{line}");
    assert!(!line.contains("Pest") && !line.contains("{"), "{line}");
}

#[test]
fn a_relative_dir_from_the_config_folder_is_checked_there() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("roadlog.toml"),
        "[recorder]\ndir = \"rec\"\n",
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_roadlog"))
        .current_dir(dir.path())
        .args(["check-config", "roadlog.toml"])
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn every_type_and_unknown_key_error_in_one_run() {
    let (code, _, err, cfg) = check(
        "[gnss]\ndevice = 3\nbaudd = 9600\n\n[recorder]\ndir = \"rec\"\nflush_interval_s = \"soon\"\n\n[coastdown]\nmin_pairz = 3\n",
        &[],
    );
    assert_eq!(code, 1);
    let f = cfg.display().to_string();
    let lines: Vec<&str> = err.lines().collect();
    assert_eq!(lines.len(), 4, "{err}");
    for (l, (pos, what)) in lines.iter().zip([
        (":2:", "invalid type"),
        (":3:1:", "unknown field `baudd`"),
        (":7:", "invalid type"),
        (":10:1:", "unknown field `min_pairz`"),
    ]) {
        assert!(
            l.starts_with(&format!("{f}{pos}")) && l.contains(what),
            "{l}\n{err}"
        );
    }
}

#[test]
fn an_unreadable_or_incomplete_credentials_file_is_reported_without_its_values() {
    let upload = "[upload]\nendpoint = \"http://127.0.0.1:8333\"\nbucket = \"fleet\"\nvehicle_id = \"a\"\ncredentials_file = \"s3.key\"\n";
    let text = format!("[gnss]\ndevice = \"/dev/null\"\n[recorder]\ndir = \"rec\"\n{upload}");
    let (code, out, err, _) = check(&text, &[]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(err.contains(":9:20: upload credentials"), "{err}");
    assert!(err.contains("cannot read"), "{err}");
    let (code, _, err, _) = check(
        &text,
        &[("s3.key", "access_key_id = AKIA\nsecret = hunter2\n")],
    );
    assert_eq!(code, 1);
    assert!(err.contains("unknown name \"secret\""), "{err}");
    assert!(!err.contains("hunter2") && !err.contains("AKIA"), "{err}");
    let key = "access_key_id = AKIA\nsecret_access_key = hunter2\n";
    let (code, out, err, _) = check(&text, &[("s3.key", key)]);
    assert_eq!(code, 0, "{out}{err}");
    // Without [recorder] the daemon uploads nothing: a warning (`run` takes it).
    let (code, _, err, _) = check(
        &format!("[gnss]\ndevice = \"/dev/null\"\n{upload}"),
        &[("s3.key", key)],
    );
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("warning: [upload] without [recorder]"),
        "{err}"
    );
}

#[test]
fn the_mqtt_password_file_and_certificates_are_checked_without_showing_the_password() {
    let mqtt = "[mqtt]\nurl = \"mqtts://127.0.0.1\"\nvehicle_id = \"r1\"\npassword_file = \"mqtt.pw\"\nca_file = \"ca.pem\"\n";
    let text = format!("[gnss]\ndevice = \"/dev/null\"\n{mqtt}");
    let (code, out, err, _) = check(&text, &[]);
    assert_eq!(code, 1, "{out}{err}");
    assert!(
        err.contains(":6:17: [mqtt] password_file: cannot read"),
        "{err}"
    );
    assert!(err.contains(":7:11: [mqtt] ca_file: cannot read"), "{err}");
    let (code, _, err, _) = check(&text, &[("mqtt.pw", "\n"), ("ca.pem", "not a cert")]);
    assert_eq!(code, 1);
    assert!(
        err.contains("empty") && err.contains("no PEM certificate"),
        "{err}"
    );
    // A PEM block that is no certificate is refused too (it was accepted).
    let fake = "-----BEGIN CERTIFICATE-----\nMIIB\n-----END CERTIFICATE-----\n";
    let (code, _, err, _) = check(&text, &[("mqtt.pw", "hunter2\n"), ("ca.pem", fake)]);
    assert_eq!(code, 1, "{err}");
    let ca_dir = tempfile::tempdir().unwrap();
    common::certs::test_ca(ca_dir.path());
    let pem = std::fs::read_to_string(ca_dir.path().join("ca.pem")).unwrap();
    let (code, out, err, _) = check(&text, &[("mqtt.pw", "hunter2\n"), ("ca.pem", &pem)]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(!out.contains("hunter2") && !err.contains("hunter2"));
}
