//! `roadlog check-config`: every problem of a config, each at its file:line:column.

use std::process::Command;

fn check(text: &str, files: &[(&str, &str)]) -> (i32, String, String, std::path::PathBuf) {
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

const DBC: &str = include_str!("../config/dyno.dbc");

#[test]
fn a_good_config_is_ok() {
    // /dev/null stands for the serial device and `lo` for the CAN interface: both exist.
    let (code, out, err, _) = check(
        "[gnss]\ndevice = \"/dev/null\"\n\n[can]\ninterface = \"lo\"\ndbc = \"dyno.dbc\"\n\n[can.signals]\ntorque = \"DynoTorque.EngineTorque\"\n\n[recorder]\ndir = \"rec\"\n",
        &[("dyno.dbc", DBC)],
    );
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.ends_with(": ok\n"), "{out}");
}

#[test]
fn every_named_thing_that_is_missing_is_reported_at_its_line() {
    let text = "[gnss]\ndevice = \"/dev/does-not-exist\"\n\n[can]\ninterface = \"nosuchcan9\"\ndbc = \"dyno.dbc\"\n\n[can.signals]\ntorque = \"DynoTorque.Nope\"\nspeed = \"DynoTorque.EngineSpeed\"\n\n[recorder]\ndir = \"afile/rec\"\n";
    let (code, _, err, cfg) = check(text, &[("dyno.dbc", DBC), ("afile", "not a folder")]);
    assert_eq!(code, 1);
    let lines: Vec<&str> = err.lines().collect();
    let f = cfg.display().to_string();
    assert_eq!(lines.len(), 4, "{err}");
    assert!(
        lines[0].starts_with(&format!("{f}:2:10: /dev/does-not-exist does not exist")),
        "{err}"
    );
    assert!(
        lines[1].starts_with(&format!("{f}:5:13: no network interface `nosuchcan9`")),
        "{err}"
    );
    assert!(
        lines[2].starts_with(&format!("{f}:9:10: `DynoTorque.Nope` is not a signal")),
        "{err}"
    );
    assert!(lines[3].starts_with(&format!("{f}:13:7: ")), "{err}");
    assert!(lines[3].contains("afile is not a folder"), "{err}");
}

#[test]
fn a_broken_dbc_and_bad_values_are_reported() {
    let (code, _, err, cfg) = check(
        "[can]\ninterface = \"lo\"\ndbc = \"broken.dbc\"\n",
        &[("broken.dbc", "BO_ this is not a DBC")],
    );
    assert_eq!(code, 1);
    assert!(
        err.starts_with(&format!("{}:3:7: ", cfg.display())),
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
