//! roadlog: a vehicle data-acquisition daemon and toolkit for electric-powertrain retrofit
//! studies. See ARCHITECTURE.md for the rooms and the data flow; `core` (the `roadlog-core`
//! crate) is the pure part, the rest is the I/O shell.

pub mod bench;
pub mod commands;
pub mod config;
pub mod lake;
pub mod mqtt;
pub mod offline;
pub mod os;
pub mod report;
pub use roadlog_core as core;
pub mod runtime;
pub mod sinks;
pub mod sources;
pub mod storage;
pub mod upload;

/// Software version written into every recording.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
