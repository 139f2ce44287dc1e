//! `roadlog check-config FILE`: everything `run` would refuse or trip over, found before the
//! vehicle leaves: TOML types and ranges (as `run` checks them), then the things the config
//! names — the DBC file (readable, parses, has the mapped signals), the GNSS device, the CAN
//! interface, the recording folder (exists or can be made, writable), the upload credentials
//! file (reads, has both keys), the MQTT password file and certificates (read, PEM). Every problem is printed
//! as `FILE:LINE:COLUMN: message`; exit code 1 when there is any.

use crate::config::{
    CAN_LINK_TYPE, CanConfig, Config, ConfigError, GnssConfig, Problem, RecorderSection,
    UploadSection, locate, unmapped_signals,
};
use crate::core::decode::dbc::DbcDecoder;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
}

/// Every problem of a config file (empty: it is fine).
pub fn check(file: &Path) -> Vec<String> {
    let cfg = match Config::load(file) {
        Ok(c) => c,
        Err(e) => return e.to_string().lines().map(str::to_string).collect(),
    };
    let text = std::fs::read_to_string(file).unwrap_or_default();
    let mut p = Found {
        text: &text,
        problems: vec![],
    };
    if let Some(can) = &cfg.can {
        check_can(can, &mut p);
    }
    if let Some(g) = &cfg.gnss {
        check_gnss(g, &mut p);
    }
    if let Some(r) = &cfg.recorder {
        check_recorder(r, &mut p);
    }
    if let Some(u) = &cfg.upload {
        check_upload(u, cfg.recorder.is_some(), &mut p);
    }
    if let Some(m) = &cfg.mqtt {
        check_mqtt(m, &mut p);
    }
    let mut problems = p.problems;
    problems.sort_by_key(|p| (p.line, p.column));
    let e = ConfigError {
        file: file.to_path_buf(),
        problems,
    };
    if e.problems.is_empty() {
        vec![]
    } else {
        e.to_string().lines().map(str::to_string).collect()
    }
}

/// Problems found so far, each placed at its key in the file's text.
struct Found<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

impl Found<'_> {
    fn bad(&mut self, section: &str, key: &str, message: String) {
        let (line, column) = locate(self.text, section, key);
        self.problems.push(Problem {
            line,
            column,
            message,
        });
    }
}

/// The DBC (readable, parses, has the mapped signals) and the interface (exists, is CAN).
fn check_can(can: &CanConfig, p: &mut Found) {
    let mut bad = |section: &str, key: &str, message: String| p.bad(section, key, message);
    match &can.dbc {
        Some(p) => match std::fs::read(p) {
            Err(e) => bad(
                "can",
                "dbc",
                format!("{}: cannot read the DBC: {e}", p.display()),
            ),
            Ok(t) => match DbcDecoder::from_bytes(&t) {
                Err(e) => bad("can", "dbc", format!("{}: {e}", p.display())),
                Ok(d) => {
                    for (key, q) in unmapped_signals(&can.signals, &d) {
                        let msg = format!(
                            "`{q}` is not a signal of the DBC; use Message.Signal as the DBC names them"
                        );
                        bad("can.signals", key, msg);
                    }
                }
            },
        },
        None => {
            if !can.signals.named().is_empty() {
                bad(
                    "can",
                    "interface",
                    "[can.signals] names signals but [can] has no dbc to find them in".into(),
                );
            }
        }
    }
    for name in can.interface.names() {
        let sys = Path::new("/sys/class/net").join(name);
        let kind = std::fs::read_to_string(sys.join("type")).ok();
        if sys.exists() && kind.as_deref().map(str::trim) != Some(CAN_LINK_TYPE) {
            bad(
                "can",
                "interface",
                format!(
                    "`{name}` is not a CAN interface (link type {}, CAN is {CAN_LINK_TYPE}); name a can0/vcan0-like interface (ip -details link show)",
                    kind.as_deref().map_or("unknown", str::trim)
                ),
            );
        }
        if !sys.exists() {
            bad(
                "can",
                "interface",
                format!(
                    "no network interface `{name}` on this machine now (ip link show; for a test bus: ip link add {name} type vcan)"
                ),
            );
        }
    }
}

/// The GNSS device: not a folder, present now.
fn check_gnss(g: &GnssConfig, p: &mut Found) {
    let mut bad = |section: &str, key: &str, message: String| p.bad(section, key, message);
    if g.device.is_dir() {
        bad(
            "gnss",
            "device",
            format!(
                "{} is a folder, not a serial device (e.g. /dev/ttyUSB0 or a /dev/serial/by-id/ name)",
                g.device.display()
            ),
        );
    }
    if !g.device.exists() {
        bad(
            "gnss",
            "device",
            format!(
                "{} does not exist now (plugged in? a /dev/serial/by-id/ name survives re-plugging)",
                g.device.display()
            ),
        );
    }
}

/// The recording folder, or the nearest existing parent `run` would create it in, must be
/// writable (checked with access(2): nothing is created).
fn check_recorder(r: &RecorderSection, p: &mut Found) {
    let mut bad = |section: &str, key: &str, message: String| p.bad(section, key, message);
    // The folder, or the nearest existing parent `run` would create it in, must be
    // writable (checked with access(2): nothing is created).
    let existing = r.dir.ancestors().find(|p| p.exists());
    let writable = existing.is_some_and(|p| p.is_dir())
        && existing.is_some_and(|p| {
            use std::os::unix::ffi::OsStrExt;
            let c = std::ffi::CString::new(p.as_os_str().as_bytes()).unwrap_or_default();
            // SAFETY: access(2) on a NUL-terminated path.
            unsafe { libc::access(c.as_ptr(), libc::W_OK) == 0 }
        });
    if !writable {
        bad(
            "recorder",
            "dir",
            format!(
                "{}: not writable by this user ({}); the systemd unit's StateDirectory= makes /var/lib/roadlog",
                r.dir.display(),
                existing.map_or("no existing parent".into(), |p| if p.is_dir() {
                    format!("{} is not writable", p.display())
                } else {
                    format!("{} is not a folder", p.display())
                })
            ),
        );
    }
}

/// The credentials file reads (its values are never printed) and there is something to
/// upload. The bucket itself is not contacted: a box may be configured before it has a link.
fn check_upload(u: &UploadSection, recording: bool, p: &mut Found) {
    if let Err(e) = crate::upload::credentials::read(&u.credentials_file) {
        p.bad("upload", "credentials_file", format!("{e:#}"));
    }
    if !recording {
        let msg = "[upload] needs a [recorder] section: there is nothing to upload".to_string();
        p.bad("upload", "endpoint", msg);
    }
}

/// The MQTT password file reads (never printed) and the certificates are PEM files. The
/// broker is not contacted.
fn check_mqtt(m: &crate::config::MqttSection, p: &mut Found) {
    if let Some(f) = &m.password_file
        && let Err(e) = crate::mqtt::connect::read_password(f)
    {
        p.bad("mqtt", "password_file", format!("{e:#}"));
    }
    for (key, file) in [
        ("ca_file", &m.ca_file),
        ("client_cert", &m.client_cert),
        ("client_key", &m.client_key),
    ] {
        let Some(f) = file else { continue };
        match std::fs::read(f) {
            Err(e) => p.bad(
                "mqtt",
                key,
                format!("[mqtt] {key}: cannot read {}: {e}", f.display()),
            ),
            Ok(b) if !b.windows(11).any(|w| w == b"-----BEGIN ") => p.bad(
                "mqtt",
                key,
                format!(
                    "[mqtt] {key}: {} is not a PEM file (no -----BEGIN line)",
                    f.display()
                ),
            ),
            Ok(_) => {}
        }
    }
}

pub fn run(a: CheckConfigArgs) -> anyhow::Result<u8> {
    let problems = check(&a.file);
    if problems.is_empty() {
        println!("{}: ok", a.file.display());
        return Ok(0);
    }
    for p in &problems {
        eprintln!("{p}");
    }
    Ok(1)
}
