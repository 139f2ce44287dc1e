//! MCAP files at rest: the damage-tolerant reader every command and the replay use, recovery
//! of damaged or unfinished files, fsynced file writes, the recording folder (its lock, its
//! leftovers, `damaged/`) and what the uploader has done to it (`.upload/`). The recorder
//! (`sinks::mcap`) writes through it; nothing here knows about the live stream.

pub mod file;
pub mod folder;
pub mod identity;
pub mod metadata;
/// The damage-tolerant reader and recovery live in the `roadlog-mcap` crate (built and fuzzed
/// without the daemon); here under their old names.
pub use roadlog_mcap::{read, recover, regular};
pub mod upload_ledger;
