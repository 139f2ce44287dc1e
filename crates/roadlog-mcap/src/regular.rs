//! Opening a file someone named — a recording on the command line, a file in a folder being
//! indexed, a certificate or DBC a config names — as what it must be: a regular file, read
//! with a size limit. A FIFO called `x.mcap` made `index DIR` and `inspect` hang in `open(2)`
//! (it waits for a writer), and `tls_cert = "/dev/zero"` read without end until the kernel's
//! OOM killer stopped the box. So the file is opened with `O_NONBLOCK` (a FIFO's open returns
//! at once), checked with `fstat` on the descriptor itself (no race with a rename), and
//! refused with one line naming its kind unless it is a regular file.

use std::fs::File;
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, OpenOptionsExt};
use std::path::Path;

/// What a non-regular file is, in words.
fn kind(t: std::fs::FileType) -> &'static str {
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO (named pipe)"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Why `path` cannot be read as a file, if it cannot: it does not exist, or it is a FIFO, a
/// device, a folder… (one line; nothing is opened).
pub fn not_regular(path: &Path) -> Option<String> {
    match std::fs::metadata(path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            Some(format!("{}: no such file", path.display()))
        }
        Err(e) => Some(format!("{}: {e}", path.display())),
        Ok(m) if m.is_file() => None,
        Ok(m) => Some(format!(
            "{} is {}, not a regular file",
            path.display(),
            kind(m.file_type())
        )),
    }
}

/// Open `path` for reading if it is a regular file (symbolic links followed); otherwise an
/// error of kind `InvalidInput` that says what it is.
pub fn open_regular(path: &Path) -> std::io::Result<File> {
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)?;
    let t = f.metadata()?.file_type();
    if !t.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("{} is {}, not a regular file", path.display(), kind(t)),
        ));
    }
    Ok(f)
}

/// The whole of the regular file `path`, refused when it holds more than `limit` bytes (the
/// size is checked before reading, and the read stops at `limit + 1` bytes should it grow).
pub fn read_limited(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let f = open_regular(path)?;
    let too_big = |n: u64| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "{} holds {n} bytes, more than the {limit} accepted for it",
                path.display()
            ),
        )
    };
    let len = f.metadata()?.len();
    if len > limit {
        return Err(too_big(len));
    }
    let mut out = Vec::with_capacity(len as usize);
    f.take(limit + 1).read_to_end(&mut out)?;
    if out.len() as u64 > limit {
        return Err(too_big(out.len() as u64));
    }
    Ok(out)
}

/// [`read_limited`] as UTF-8 text.
pub fn read_text_limited(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_limited(path, limit)?).map_err(|_| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("{} is not UTF-8 text", path.display()),
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fifo_a_folder_and_a_device_are_refused_at_once() {
        let dir = std::env::temp_dir().join(format!("roadlog-regular-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fifo = dir.join("x.mcap");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: mkfifo(3) on a NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        for (p, said) in [
            (fifo.as_path(), "a FIFO"),
            (dir.as_path(), "a folder"),
            (Path::new("/dev/zero"), "a character device"),
        ] {
            let e = open_regular(p).unwrap_err();
            assert_eq!(e.kind(), std::io::ErrorKind::InvalidInput, "{e}");
            assert!(e.to_string().contains(said), "{e}");
        }
        let f = dir.join("big");
        std::fs::write(&f, vec![b'x'; 100]).unwrap();
        assert!(
            read_limited(&f, 99)
                .unwrap_err()
                .to_string()
                .contains("more than the 99")
        );
        assert_eq!(read_limited(&f, 100).unwrap().len(), 100);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
