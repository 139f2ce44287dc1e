//! Reading recordings that may be damaged, and recovering them: the damage-tolerant MCAP
//! reader ([`read`]) under every command and the replay, and [`recover`], which rewrites what
//! it keeps as a valid file. Re-exported by the root package as `roadlog::storage::{read,
//! recover}`; a crate of its own so the fuzz targets build it without the daemon.

pub mod read;
pub mod recover;
pub mod regular;

/// Name of the metadata record roadlog writes at the start of each file.
pub const SESSION_RECORD: &str = "roadlog";

/// fsync a directory so a rename in it is durable.
pub fn sync_dir(dir: &std::path::Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}
