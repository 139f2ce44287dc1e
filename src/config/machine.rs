//! What a config names on this machine, judged as `run` treats it: a GNSS device that can
//! never be a serial port and a network interface that is not CAN are errors (`run` would
//! never get data from them); a device or interface that is not there now is a warning
//! (`run` waits for it: a USB receiver not plugged in yet); a recording folder that cannot
//! be made or written is an error, found by making (and at once removing) a folder where
//! `run` would make its own, so `/proc/nope`, a read-only file system and a parent that is
//! a file are all caught, as root too.

use super::named_files::Finding;
use super::{CAN_LINK_TYPE, CanConfig, Config, GnssConfig, RecorderSection, unmapped_signals};
use crate::core::decode::dbc::DbcDecoder;
use std::path::Path;

/// Every problem and warning of the devices, interfaces and folder `cfg` names; `dbc` is the
/// parsed `[can] dbc` (its own problems are reported where it is read).
pub fn check(cfg: &Config, dbc: Option<&DbcDecoder>) -> Vec<Finding> {
    let mut out = vec![];
    if let Some(g) = &cfg.gnss {
        gnss(g, &mut out);
    }
    if let Some(c) = &cfg.can {
        can(c, dbc, &mut out);
    }
    if let Some(r) = &cfg.recorder {
        recorder(r, &mut out);
    }
    out
}

fn error(section: &'static str, key: &'static str, message: String) -> Finding {
    Finding {
        section,
        key,
        message,
        warning: false,
    }
}

fn warning(section: &'static str, key: &'static str, message: String) -> Finding {
    Finding {
        section,
        key,
        message,
        warning: true,
    }
}

fn gnss(g: &GnssConfig, out: &mut Vec<Finding>) {
    if let Some(why) = super::not_a_serial_device(&g.device) {
        out.push(error("gnss", "device", why));
    }
    if std::fs::symlink_metadata(&g.device).is_err() {
        out.push(warning(
            "gnss",
            "device",
            format!(
                "{} does not exist now; run waits for it (plugged in? a /dev/serial/by-id/ name survives re-plugging)",
                g.device.display()
            ),
        ));
    }
}

fn can(c: &CanConfig, dbc: Option<&DbcDecoder>, out: &mut Vec<Finding>) {
    match (&c.dbc, dbc) {
        (Some(_), Some(d)) => {
            for (key, q) in unmapped_signals(&c.signals, d) {
                let msg = format!(
                    "`{q}` is not a signal of the DBC; use Message.Signal as the DBC names them"
                );
                out.push(error("can.signals", key, msg));
            }
        }
        (Some(_), None) => {} // the DBC's own problem is already reported
        (None, _) if !c.signals.named().is_empty() => {
            let msg = "[can.signals] names signals but [can] has no dbc to find them in";
            out.push(error("can", "interface", msg.into()));
        }
        (None, _) => {}
    }
    for name in c.interface.names() {
        let sys = Path::new("/sys/class/net").join(name);
        match std::fs::read_to_string(sys.join("type")) {
            Ok(kind) if kind.trim() == CAN_LINK_TYPE => {}
            Ok(kind) => out.push(error(
                "can",
                "interface",
                format!(
                    "`{name}` is not a CAN interface (link type {}, CAN is {CAN_LINK_TYPE}); name a can0/vcan0-like interface (ip -details link show)",
                    kind.trim()
                ),
            )),
            Err(_) => out.push(warning(
                "can",
                "interface",
                format!(
                    "no network interface `{name}` on this machine now; run waits for it (ip link show; for a test bus: ip link add {name} type vcan)"
                ),
            )),
        }
    }
}

fn recorder(r: &RecorderSection, out: &mut Vec<Finding>) {
    if let Err(why) = folder_can_be_made(&r.dir) {
        out.push(error(
            "recorder",
            "dir",
            format!(
                "{}: {why}; set [recorder] dir to a writable folder (the systemd unit's StateDirectory= makes /var/lib/roadlog)",
                r.dir.display()
            ),
        ));
    }
}

/// Whether `run` could make `dir` (or write in it): a folder is made in the nearest existing
/// one and removed again. Access bits alone are not enough (root passes `access(2)` on
/// `/proc` and on a read-only mount).
pub fn folder_can_be_made(dir: &Path) -> Result<(), String> {
    let Some(existing) = dir
        .ancestors()
        .find(|p| !p.as_os_str().is_empty() && std::fs::symlink_metadata(p).is_ok())
    else {
        return Err("no part of this path exists".into());
    };
    if !existing.is_dir() {
        return Err(format!("{} is not a folder", existing.display()));
    }
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.subsec_nanos());
    let probe = existing.join(format!(".roadlog-check-{}-{nanos}", std::process::id()));
    match std::fs::create_dir(&probe) {
        Ok(()) => {
            let _ = std::fs::remove_dir(&probe);
            Ok(())
        }
        Err(e) if existing == dir => Err(format!("cannot write in it ({e})")),
        Err(e) => Err(format!(
            "cannot create it (making a folder in {} fails: {e})",
            existing.display()
        )),
    }
}
