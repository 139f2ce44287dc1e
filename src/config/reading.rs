//! What a config is read for, and how much of a small file it names is read: the two facts
//! the config's check and the readers of the files it names share.

/// What a config is read for: which of the things it names must work.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Purpose {
    /// The daemon: every file, device and folder it names.
    Run,
    /// `roadlog upload`: an `[upload]` section with a readable key pair.
    Upload,
    /// Offline analyses (`--config`): the values alone.
    Analysis,
}

/// The largest certificate, key, password or credentials file read (a PEM chain of a few
/// certificates is a few KiB).
pub const SMALL_FILE_LIMIT: u64 = 1 << 20;
