//! Recovering from damage: each skipped region is recorded once (and reported as one line),
//! and reading resumes at the next chunk — named by the summary's chunk index, or found by a
//! bounded forward scan for bytes that parse as a chunk header.

use super::McapFile;
use super::records::*;
use super::report::Damage;
use std::io::{Read, Seek};

impl<R: Read + Seek> McapFile<R> {
    /// Record a damaged region; one adjacent to the previous one extends it.
    pub(super) fn damage(&mut self, offset: u64, end: u64, whole_chunk: bool, reason: String) {
        tracing::debug!("{}: damaged at {offset}: {reason}", self.path.display());
        let known = if whole_chunk {
            Some((self.chunks_seen, self.chunks_seen))
        } else {
            self.chunk_starts.as_ref().and_then(|starts| {
                let first = starts.iter().position(|&s| s >= offset && s < end)?;
                let last = starts.iter().rposition(|&s| s >= offset && s < end)?;
                Some((first as u64 + 1, last as u64 + 1))
            })
        };
        if let Some(prev) = self.report.damage.last_mut()
            && prev.end == offset
            && !whole_chunk
        {
            prev.end = end;
            prev.chunks = match (prev.chunks, known) {
                (Some((a, _)), Some((_, b))) => Some((a, b)),
                (a, b) => a.or(b),
            };
            return;
        }
        let after_chunk = known.map_or(self.chunks_seen, |(a, _)| a - 1);
        self.report.damage.push(Damage {
            offset,
            end,
            chunks: known,
            after_chunk,
            reason,
        });
    }

    /// Skip a damaged region starting at `from` to the next chunk: from the summary's chunk
    /// index when there is one, else by scanning for a plausible chunk header.
    pub(super) fn resync(&mut self, from: u64, reason: String) {
        let next = match &self.chunk_starts {
            Some(starts) => starts.iter().copied().find(|&s| s > from),
            None => self.scan(from + 1),
        };
        match next {
            Some(n) => {
                self.damage(from, n, false, reason);
                self.pos = n;
                if let Some(i) = self
                    .chunk_starts
                    .as_ref()
                    .and_then(|s| s.binary_search(&n).ok())
                {
                    self.chunks_seen = i as u64;
                }
            }
            None => {
                self.damage(from, self.data_limit.max(from), false, reason);
                self.done = true;
            }
        }
    }

    /// The first offset at or after `from` where a chunk (or the Data End record) plausibly
    /// starts.
    pub(super) fn scan(&mut self, mut from: u64) -> Option<u64> {
        const HEAD: usize = 9 + 8 + 8 + 8 + 4 + 4 + 8 + 8;
        while from < self.data_limit {
            let buf = self.read_at(from, SCAN_WINDOW + HEAD).ok()?;
            if buf.is_empty() {
                return None;
            }
            let last = buf.len().min(SCAN_WINDOW);
            for i in 0..last {
                let op = buf[i];
                if op != OP_CHUNK && op != OP_DATA_END {
                    continue;
                }
                let at = from + i as u64;
                let cand = if i + HEAD <= buf.len() {
                    buf[i..i + HEAD].to_vec()
                } else {
                    match self.read_at(at, HEAD) {
                        Ok(b) => b,
                        Err(_) => continue,
                    }
                };
                if self.plausible(at, &cand) {
                    return Some(at);
                }
            }
            from += last as u64;
        }
        None
    }

    pub(super) fn plausible(&self, at: u64, h: &[u8]) -> bool {
        if h.len() < 9 {
            return false;
        }
        let rlen = le64(&h[1..9]);
        if rlen > self.len.saturating_sub(at + 9) {
            return false;
        }
        if h[0] == OP_DATA_END {
            return rlen == 4;
        }
        if h.len() < 9 + 8 + 8 + 8 + 4 + 4 {
            return false;
        }
        let (start, end, size) = (le64(&h[9..17]), le64(&h[17..25]), le64(&h[25..33]));
        let clen = le32(&h[37..41]) as usize;
        if start > end || size > self.max_chunk || clen > 8 || h.len() < 41 + clen + 8 {
            return false;
        }
        let name = &h[41..41 + clen];
        if !matches!(name, b"" | b"zstd" | b"lz4") {
            return false;
        }
        let n = le64(&h[41 + clen..49 + clen]);
        (8 + 8 + 8 + 4 + 4 + clen as u64).checked_add(8 + n) == Some(rlen)
    }
}
