//! roadlog: a vehicle data-acquisition daemon and toolkit for electric-powertrain retrofit
//! studies. See ARCHITECTURE.md for the rooms and the data flow; `core` (the `roadlog-core`
//! crate) is the pure part, the rest is the I/O shell.

pub mod bench;
pub mod commands;
pub mod config;
#[cfg(feature = "lake")]
pub mod lake;
#[cfg(feature = "mqtt")]
pub mod mqtt;
pub mod offline;
pub mod os;
#[cfg(feature = "report")]
pub mod report;
pub use roadlog_core as core;
pub mod runtime;
pub mod sinks;
pub mod sources;
pub mod storage;
#[cfg(feature = "upload")]
pub mod upload;

/// Software version written into every recording.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// The git commit this binary was built from (`unknown` outside a git checkout).
pub const GIT_COMMIT: &str = env!("ROADLOG_GIT_COMMIT");

/// `roadlog --version`: the version, the commit and the features built in.
pub const LONG_VERSION: &str = concat!(
    env!("CARGO_PKG_VERSION"),
    " (git ",
    env!("ROADLOG_GIT_COMMIT"),
    "; features: ",
    env!("ROADLOG_FEATURES"),
    ")"
);
