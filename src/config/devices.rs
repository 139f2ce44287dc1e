//! Checks of what a config names on this machine (used by `config::machine`): a device that
//! can never be a serial port, and `[can.signals]` entries the DBC does not have.

use crate::core::analysis::setup::SignalMap;
use crate::core::decode::dbc::DbcDecoder;
use std::path::Path;

/// `ARPHRD_CAN`: the link type of CAN interfaces in /sys/class/net/IF/type.
pub const CAN_LINK_TYPE: &str = "280";

/// Why `path`, when it exists, can never be a serial port: a folder, a regular file, a FIFO,
/// or a character device that is not a terminal (`/dev/null`: `run` retried "Not a
/// typewriter" forever). A missing path is not fatal (a USB receiver not plugged in yet).
pub fn not_a_serial_device(path: &Path) -> Option<String> {
    use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
    use std::os::unix::io::AsRawFd;
    let t = std::fs::metadata(path).ok()?.file_type();
    let kind = if t.is_dir() {
        "a folder"
    } else if t.is_file() {
        "a regular file"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() {
        "a block device"
    } else {
        // A character device: a serial port only if it is a terminal. Opened without
        // becoming the controlling terminal and without waiting for carrier.
        let f = std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
            .open(path)
            .ok()?; // busy or not permitted now: `run` retries and says why
        // SAFETY: isatty(3) on a descriptor we own.
        if unsafe { libc::isatty(f.as_raw_fd()) } == 1 {
            return None;
        }
        "a character device that is not a terminal"
    };
    Some(format!(
        "{} is {kind}, not a serial device (e.g. /dev/ttyUSB0 or a /dev/serial/by-id/ name)",
        path.display()
    ))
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
