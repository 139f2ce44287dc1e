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

/// Every problem of a config file (empty: it is fine), and its warnings.
pub fn check(file: &Path) -> (Vec<String>, Vec<String>) {
    let cfg = match Config::load(file) {
        Ok(c) => c,
        Err(e) => return (e.to_string().lines().map(str::to_string).collect(), vec![]),
    };
    let text = crate::storage::regular::read_text_limited(file, crate::config::CONFIG_LIMIT)
        .unwrap_or_default();
    let mut p = Found {
        text: &text,
        problems: vec![],
    };
    // The files the config names, read and checked exactly as `run` does.
    let (named, findings) = crate::config::named_files::load(&cfg);
    let mut warnings = vec![];
    for f in findings {
        if f.warning {
            let (line, column) = locate(&text, f.section, f.key);
            warnings.push(format!(
                "{}:{line}:{column}: warning: {}",
                file.display(),
                f.message
            ));
        } else {
            p.bad(f.section, f.key, f.message);
        }
    }
    if let Some(can) = &cfg.can {
        check_can(can, named.dbc.as_ref(), &mut p);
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
    let mut problems = p.problems;
    problems.sort_by_key(|p| (p.line, p.column));
    problems.dedup();
    let e = ConfigError {
        file: file.to_path_buf(),
        problems,
    };
    let errors = if e.problems.is_empty() {
        vec![]
    } else {
        e.to_string().lines().map(str::to_string).collect()
    };
    (errors, warnings)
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

/// The DBC's mapped signals (the file itself is read by `config::named_files`) and the
/// interface (exists, is CAN).
fn check_can(can: &CanConfig, dbc: Option<&DbcDecoder>, p: &mut Found) {
    let mut bad = |section: &str, key: &str, message: String| p.bad(section, key, message);
    match (&can.dbc, dbc) {
        (Some(_), Some(d)) => {
            for (key, q) in unmapped_signals(&can.signals, d) {
                let msg = format!(
                    "`{q}` is not a signal of the DBC; use Message.Signal as the DBC names them"
                );
                bad("can.signals", key, msg);
            }
        }
        (Some(_), None) => {} // its problem is already reported
        (None, _) => {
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

/// The GNSS device: present now, and a serial device (the check `run` refuses by).
fn check_gnss(g: &GnssConfig, p: &mut Found) {
    if let Some(why) = crate::config::not_a_serial_device(&g.device) {
        p.bad("gnss", "device", why);
    }
    if !g.device.exists() {
        p.bad(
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

/// There is something to upload (the credentials file is read by `config::named_files`; the
/// bucket itself is not contacted: a box may be configured before it has a link).
fn check_upload(_u: &UploadSection, recording: bool, p: &mut Found) {
    if !recording {
        let msg = "[upload] needs a [recorder] section: there is nothing to upload".to_string();
        p.bad("upload", "endpoint", msg);
    }
}

pub fn run(a: CheckConfigArgs) -> anyhow::Result<u8> {
    let (problems, warnings) = check(&a.file);
    for w in &warnings {
        eprintln!("{w}");
    }
    if problems.is_empty() {
        println!("{}: ok", a.file.display());
        return Ok(0);
    }
    for p in &problems {
        eprintln!("{p}");
    }
    Ok(1)
}
