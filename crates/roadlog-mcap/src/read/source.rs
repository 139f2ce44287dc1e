//! Where a reader's bytes come from: a local file, or — for a path like `s3://BUCKET/KEY` —
//! ranged reads of an object, through an opener a higher room registers (the lake, which
//! knows object stores and credentials; this room knows neither). Registered once per
//! process by the commands that take `s3://` recordings.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::OnceLock;

/// Bytes that can be read and sought: what a remote opener returns.
pub trait RemoteBytes: Read + Seek + Send {}
impl<T: Read + Seek + Send> RemoteBytes for T {}

/// A reader's input.
pub enum Source {
    File(File),
    Remote(Box<dyn RemoteBytes>),
}

impl Read for Source {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            Source::File(f) => f.read(buf),
            Source::Remote(r) => r.read(buf),
        }
    }
}

impl Seek for Source {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        match self {
            Source::File(f) => f.seek(pos),
            Source::Remote(r) => r.seek(pos),
        }
    }
}

/// Opens `s3://…` (the whole path as given): the bytes and their length.
pub type Opener = dyn Fn(&str) -> anyhow::Result<(Box<dyn RemoteBytes>, u64)> + Send + Sync;

static REMOTE: OnceLock<Box<Opener>> = OnceLock::new();

/// Register the opener of remote paths (the first registration stays).
pub fn set_remote_opener(f: Box<Opener>) {
    let _ = REMOTE.set(f);
}

/// Whether `path` names an object rather than a local file.
pub fn is_remote(path: &Path) -> bool {
    path.to_str().is_some_and(|s| s.starts_with("s3://"))
}

/// Open a remote path through the registered opener.
pub fn open_remote(path: &Path) -> anyhow::Result<(Box<dyn RemoteBytes>, u64)> {
    let s = path.to_string_lossy();
    match REMOTE.get() {
        Some(open) => open(&s),
        None => anyhow::bail!("{s}: this command reads local files only"),
    }
}
