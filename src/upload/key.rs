//! Object keys: `PREFIX/raw/vehicle=ID/date=YYYY-MM-DD/FILE.mcap`, made only from the file
//! itself (its name and the UTC day of its first message), so a retry after a lost reply,
//! a restart or a backfill from a laptop lands on the same key. A different file already at
//! that key (a box whose folder was wiped restarts its session numbers) keeps its object:
//! the new one goes to `FILE.<first 12 hex of its SHA-256>.mcap`, also deterministic.

use crate::storage::read::McapFile;
use std::path::Path;

/// The key of `file_name` recorded on `date` by `vehicle` under `prefix` (`""`: none).
pub fn object_key(prefix: &str, vehicle: &str, date: &str, file_name: &str) -> String {
    let p = prefix.trim_matches('/');
    let head = if p.is_empty() {
        String::new()
    } else {
        format!("{p}/")
    };
    format!("{head}raw/vehicle={vehicle}/date={date}/{file_name}")
}

/// The key for a second, different file that wants `key`: its SHA-256 in the name.
pub fn content_key(key: &str, sha256_hex: &str) -> String {
    let short = &sha256_hex[..sha256_hex.len().min(12)];
    match key.strip_suffix(".mcap") {
        Some(stem) => format!("{stem}.{short}.mcap"),
        None => format!("{key}.{short}"),
    }
}

/// The UTC day (`YYYY-MM-DD`) a recording belongs to: its first message's `log_time`, or,
/// for a file without messages, its modification time.
pub fn recording_date(path: &Path) -> String {
    let first = McapFile::open(path)
        .ok()
        .and_then(|mut f| f.next_message())
        .map(|m| m.log_time);
    let ns = first.or_else(|| {
        let m = std::fs::metadata(path).ok()?.modified().ok()?;
        let d = m.duration_since(std::time::UNIX_EPOCH).ok()?;
        Some(d.as_nanos() as u64)
    });
    utc_day(ns.unwrap_or(0))
}

/// `YYYY-MM-DD` of a time in ns since the Unix epoch.
pub fn utc_day(ns: u64) -> String {
    let secs = (ns / 1_000_000_000) as i64;
    chrono::DateTime::from_timestamp(secs, 0)
        .map(|d| d.format("%Y-%m-%d").to_string())
        .unwrap_or_else(|| "1970-01-01".into())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_made_from_the_file_alone() {
        assert_eq!(
            object_key("fleet/", "rick-07", "2026-12-16", "roadlog-s0003-001.mcap"),
            "fleet/raw/vehicle=rick-07/date=2026-12-16/roadlog-s0003-001.mcap"
        );
        assert_eq!(
            object_key("", "a", "2026-01-02", "x.mcap"),
            "raw/vehicle=a/date=2026-01-02/x.mcap"
        );
        assert_eq!(
            content_key("raw/vehicle=a/date=d/x.mcap", &"0123456789abcdef".repeat(4)),
            "raw/vehicle=a/date=d/x.0123456789ab.mcap"
        );
        // 2026-12-16T23:59:59Z and the next second.
        assert_eq!(utc_day(1_797_465_599_000_000_000), "2026-12-16");
        assert_eq!(utc_day(1_797_465_600_000_000_000), "2026-12-17");
    }
}
