//! Where a reader's bytes come from: a local file, or — for a path like `s3://BUCKET/KEY` —
//! ranged reads of an object, through the remote opener the caller passes in an [`Opener`]
//! (the lake's, which knows object stores and credentials; this room knows neither).

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;

/// Bytes that can be read and sought: what a remote opener returns.
pub trait RemoteBytes: Read + Seek + Send {
    /// The SHA-256 (lowercase hex) of the whole object, for sources that hash what is read
    /// front to back on the way (an object is then read once for both its messages and its
    /// hash: `roadlog index s3://…`); what was skipped is read now. `None`: this source
    /// does not hash.
    fn sha256_of_all(&mut self) -> Option<std::io::Result<String>> {
        None
    }
}

impl RemoteBytes for std::io::Cursor<Vec<u8>> {}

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

impl Source {
    /// See [`RemoteBytes::sha256_of_all`]; a local file is hashed by whoever needs it.
    pub fn sha256_of_all(&mut self) -> Option<std::io::Result<String>> {
        match self {
            Source::File(_) => None,
            Source::Remote(r) => r.sha256_of_all(),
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
pub type RemoteOpen = dyn Fn(&str) -> anyhow::Result<(Box<dyn RemoteBytes>, u64)> + Send + Sync;

/// How a command's paths are opened: local files always, `s3://…` objects only through the
/// remote opener it was given (the lake's ranged reads, which know the server and its
/// credentials). Passed to each reader by the caller; nothing is registered process-wide.
#[derive(Clone, Default)]
pub struct Opener {
    remote: Option<Arc<RemoteOpen>>,
}

impl Opener {
    /// Local files only: an `s3://` path is an error that says so.
    pub fn local() -> Self {
        Self::default()
    }

    /// Local files, and `s3://` paths through `remote`.
    pub fn with_remote(remote: Arc<RemoteOpen>) -> Self {
        Self {
            remote: Some(remote),
        }
    }

    /// Open a remote path.
    pub fn open_remote(&self, path: &Path) -> anyhow::Result<(Box<dyn RemoteBytes>, u64)> {
        let s = path.to_string_lossy();
        match &self.remote {
            Some(open) => open(&s),
            None => anyhow::bail!("{s}: this command reads local files only"),
        }
    }
}

/// Whether `path` names an object rather than a local file.
pub fn is_remote(path: &Path) -> bool {
    path.to_str().is_some_and(|s| s.starts_with("s3://"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Cursor;

    #[test]
    fn an_object_opens_only_through_the_opener_it_is_given() {
        let path = Path::new("s3://bucket/raw/a.mcap");
        let local = Opener::local()
            .open_remote(path)
            .err()
            .map(|e| e.to_string());
        assert_eq!(
            local.as_deref(),
            Some("s3://bucket/raw/a.mcap: this command reads local files only")
        );
        let remote = Opener::with_remote(Arc::new(|url: &str| {
            let bytes = url.as_bytes().to_vec();
            let len = bytes.len() as u64;
            Ok((Box::new(Cursor::new(bytes)) as Box<dyn RemoteBytes>, len))
        }));
        let (mut r, len) = remote.open_remote(path).unwrap();
        let mut s = String::new();
        r.read_to_string(&mut s).unwrap();
        assert_eq!((s.as_str(), len), ("s3://bucket/raw/a.mcap", 22));
        // A clone opens alike: the opener travels with the caller, not the process.
        assert!(remote.clone().open_remote(path).is_ok());
    }
}
