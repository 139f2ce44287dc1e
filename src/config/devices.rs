//! Checks of what a config names on this machine, shared by `run` and `check-config`: a
//! device that can never work (fatal at once, not retried), and `[can.signals]` entries the
//! DBC does not have.

use super::Config;
use crate::core::analysis::setup::SignalMap;
use crate::core::decode::dbc::DbcDecoder;
use std::path::Path;

/// `ARPHRD_CAN`: the link type of CAN interfaces in /sys/class/net/IF/type.
pub const CAN_LINK_TYPE: &str = "280";

/// Why a config cannot run at all (not merely "not plugged in yet"): a CAN interface that is
/// not CAN (`lo`), a GNSS device that is a folder. `run` refuses these at once instead of
/// retrying forever.
pub fn fatal_problem(cfg: &Config) -> Option<String> {
    if let Some(g) = &cfg.gnss
        && g.device.is_dir()
    {
        return Some(format!(
            "[gnss] device {} is a folder, not a serial device",
            g.device.display()
        ));
    }
    for name in cfg.can.iter().flat_map(|c| c.interface.names()) {
        let t = std::fs::read_to_string(Path::new("/sys/class/net").join(name).join("type"));
        if let Ok(t) = t
            && t.trim() != CAN_LINK_TYPE
        {
            return Some(format!(
                "[can] interface `{name}` is not a CAN interface (link type {}); name a CAN interface such as can0",
                t.trim()
            ));
        }
    }
    None
}

/// The `[can.signals]` entries (config key, `Message.Signal`) that `dbc` does not have.
pub fn unmapped_signals<'a>(
    signals: &'a SignalMap,
    dbc: &DbcDecoder,
) -> Vec<(&'static str, &'a str)> {
    signals
        .named()
        .into_iter()
        .filter(|(_, q)| !dbc.has_signal(q))
        .collect()
}
