//! MCAP files at rest: the damage-tolerant reader every command and the replay use, recovery
//! of damaged or unfinished files, fsynced file writes, the recording folder (its lock, its
//! leftovers, `damaged/`) and what the uploader has done to it (`.upload/`). The recorder
//! (`sinks::mcap`) writes through it; nothing here knows about the live stream.

pub mod file;
pub mod folder;
pub mod metadata;
pub mod read;
pub mod recover;
pub mod upload_ledger;
