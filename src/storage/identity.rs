//! A recording's identity. Every file of one session carries the session's `recording_id`
//! and its `split` in the session record: `run` draws the id at random at session start
//! (`os::new_recording_id`, a UUIDv7), `demo` derives it from its seed and start (two demos
//! with the same `--seed` and `--start-unix-s` stay identical), `import` and `cycle build`
//! from the bytes of what they read. A file written before roadlog recorded ids has none: its
//! identity is derived from its content (`sha256-` and 128 bits of its SHA-256), so it still
//! works and is never conflated with another recording. Offline commands, the lake and the
//! fleet tell recordings apart by this identity, never by a file's name, path or session
//! number (which restart when a box's folder is wiped).

use crate::storage::metadata;
use std::collections::BTreeMap;
use std::path::Path;

/// Longest id accepted from a file (a UUID is 36 characters).
const MAX_ID_LEN: usize = 64;

/// Who a file belongs to, and where in its recording it is.
#[derive(Debug, Clone, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Identity {
    /// The recording's id (as recorded, or derived from the file's content).
    pub id: String,
    /// The file's split number within the recording (0: not recorded).
    pub split: u32,
    /// The id was derived from the file's content (an older file, or a damaged id).
    pub from_content: bool,
}

/// An id derived from `parts` (hashed in order, each with its length): a UUIDv8 with 122 bits
/// of their SHA-256.
pub fn derived_id(parts: &[&[u8]]) -> String {
    use sha2::Digest;
    let mut h = sha2::Sha256::new();
    for p in parts {
        h.update((p.len() as u64).to_le_bytes());
        h.update(p);
    }
    let d = h.finalize();
    let mut b = [0u8; 16];
    b.copy_from_slice(&d[..16]);
    uuid::Uuid::new_v8(b).to_string()
}

/// Whether `s` is an id roadlog accepts from a file: 1 to 64 of `0-9 a-z A-Z -`, so that it
/// is safe in an object key, a hive path and a file name.
pub fn is_valid_id(s: &str) -> bool {
    !s.is_empty()
        && s.len() <= MAX_ID_LEN
        && s.bytes().all(|c| c.is_ascii_alphanumeric() || c == b'-')
}

/// The SHA-256 of a regular file's bytes, as lowercase hex.
pub fn sha256_file(path: &Path) -> std::io::Result<String> {
    use sha2::Digest;
    use std::io::Read;
    let mut f = crate::storage::regular::open_regular(path)?;
    let mut h = sha2::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(crate::core::event::hex_encode(&h.finalize()))
}

/// The file's split number as its session record gives it (0: not recorded).
pub fn split_of(meta: &BTreeMap<String, String>) -> u32 {
    meta.get(metadata::SPLIT)
        .and_then(|s| s.parse::<u32>().ok())
        .unwrap_or(0)
}

/// The identity a session record gives, checked; `Err` when it gives none, with why when
/// it gives one that is refused.
pub fn recorded(meta: &BTreeMap<String, String>) -> Result<Identity, Option<String>> {
    match meta.get(metadata::RECORDING_ID) {
        Some(id) if is_valid_id(id) => Ok(Identity {
            id: id.clone(),
            split: split_of(meta),
            from_content: false,
        }),
        Some(id) => Err(Some(format!(
            "its recording_id {:?} is not an id (1 to {MAX_ID_LEN} letters, digits or '-'); the file is its own recording",
            id.chars().take(80).collect::<String>()
        ))),
        None => Err(None),
    }
}

/// The identity of the file at `path` whose session record is `meta` (empty: none). A
/// missing or invalid id is replaced by one derived from the file's content; the second value
/// says why when a recorded id was refused.
pub fn of_file(
    path: &Path,
    meta: &BTreeMap<String, String>,
) -> std::io::Result<(Identity, Option<String>)> {
    let refused = match recorded(meta) {
        Ok(who) => return Ok((who, None)),
        Err(refused) => refused,
    };
    let sha = sha256_file(path)?;
    Ok((of_content(&sha, split_of(meta)), refused))
}

/// The identity of a file without a valid recorded id, from the SHA-256 (hex) of its bytes.
pub fn of_content(sha256: &str, split: u32) -> Identity {
    Identity {
        id: format!("sha256-{}", sha256.get(..32).unwrap_or(sha256)),
        split,
        from_content: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn derived_ids_differ_with_their_parts_and_repeat_with_them() {
        let a = derived_id(&[b"demo", b"5", b"1795000000"]);
        assert_eq!(a, derived_id(&[b"demo", b"5", b"1795000000"]));
        assert_ne!(a, derived_id(&[b"demo", b"6", b"1795000000"]));
        // Lengths are hashed: moving a byte between parts is another id.
        assert_ne!(derived_id(&[b"ab", b"c"]), derived_id(&[b"a", b"bc"]));
        assert!(is_valid_id(&a), "{a}");
    }

    #[test]
    fn ids_are_checked() {
        assert!(is_valid_id("0193f5e2-7c1a-7d3e-9b1f-2a3b4c5d6e7f"));
        for bad in ["", "a/b", "../x", "a b", "x=y", &"a".repeat(65), "é"] {
            assert!(!is_valid_id(bad), "{bad:?}");
        }
    }
}
