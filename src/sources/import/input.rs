//! One input file of `roadlog import`: read once, its format told from its first bytes.

use crate::core::decode::ubx::UbxFramer;
use anyhow::{Context, bail};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Candump,
    CycleCsv,
    Vbo,
    VboxBinary,
    Ubx,
    Nmea,
}

pub fn detect(bytes: &[u8]) -> Option<Format> {
    let head = &bytes[..bytes.len().min(SNIFF_BYTES)];
    let has = |n: &[u8]| head.windows(n.len()).any(|w| w == n);
    let mut framer = UbxFramer::default();
    framer.push(head);
    while framer.next_message().is_some() {}
    let ubx = &framer.counters;
    let candump_line =
        head.first() == Some(&b'(') && head.iter().take_while(|&&b| b != b'\n').any(|&b| b == b'#');
    if candump_line {
        Some(Format::Candump)
    } else if head.starts_with(b"time_s,speed_kmh") {
        Some(Format::CycleCsv)
    } else if head.starts_with(b"File created") || (has(b"[header]") && has(b"[column names]")) {
        Some(Format::Vbo)
    } else if has(b"$VBOX3i,") {
        Some(Format::VboxBinary)
    } else if ubx.nav_pvt > 0 {
        // A u-blox that also sends NMEA is read as UBX (its NMEA counted).
        Some(Format::Ubx)
    } else if has(b"$GPRMC") || has(b"$GNRMC") || has(b"$GPGGA") || has(b"$GNGGA") {
        Some(Format::Nmea)
    } else if ubx.ubx_frames > 0 {
        Some(Format::Ubx)
    } else {
        None
    }
}

/// How much of an input is read to tell its format.
pub const SNIFF_BYTES: usize = 64 * 1024;
/// Bytes read at a time after that.
pub const BLOCK_BYTES: usize = 256 * 1024;
/// A text line longer than this is malformed (dropped up to its end).
const MAX_LINE_BYTES: usize = 64 * 1024;

/// One input, read exactly once (pipes, FIFOs and `<(...)` work): a prefix to tell the
/// format, then blocks. Memory is a block, whatever the input's size.
pub struct Input {
    pub path: PathBuf,
    reader: std::fs::File,
    /// Bytes read but not yet handed out.
    pub pending: Vec<u8>,
    pub eof: bool,
    /// Text formats: inside an over-long line being dropped.
    dropping: bool,
    pub long_lines: u64,
}

impl Input {
    pub fn open(path: &Path) -> anyhow::Result<(Self, Option<Format>)> {
        let reader = std::fs::File::open(path)
            .with_context(|| format!("{}: cannot open", path.display()))?;
        if reader.metadata().is_ok_and(|m| m.is_dir()) {
            bail!("{}: a folder, not a recording", path.display());
        }
        let mut i = Self {
            path: path.to_path_buf(),
            reader,
            pending: vec![],
            eof: false,
            dropping: false,
            long_lines: 0,
        };
        while i.pending.len() < SNIFF_BYTES && !i.eof {
            i.fill(SNIFF_BYTES - i.pending.len())?;
        }
        let format = detect(&i.pending);
        Ok((i, format))
    }

    pub fn fill(&mut self, n: usize) -> anyhow::Result<()> {
        use std::io::Read;
        let at = self.pending.len();
        self.pending.resize(at + n, 0);
        let got = loop {
            match self.reader.read(&mut self.pending[at..]) {
                Ok(g) => break g,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    self.pending.truncate(at);
                    return Err(e).with_context(|| format!("{}: cannot read", self.path.display()));
                }
            }
        };
        self.pending.truncate(at + got);
        self.eof |= got == 0;
        Ok(())
    }

    /// The next bytes (binary formats); `None` at the end.
    pub fn block(&mut self) -> anyhow::Result<Option<Vec<u8>>> {
        if self.pending.is_empty() && !self.eof {
            self.fill(BLOCK_BYTES)?;
        }
        if self.pending.is_empty() {
            return Ok(None);
        }
        Ok(Some(std::mem::take(&mut self.pending)))
    }

    /// The next block of whole lines (text formats); over-long lines are dropped and counted.
    pub fn lines(&mut self) -> anyhow::Result<Option<Vec<u8>>> {
        loop {
            if let Some(nl) = self.pending.iter().rposition(|&b| b == b'\n') {
                let rest = self.pending.split_off(nl + 1);
                let mut block = std::mem::replace(&mut self.pending, rest);
                if self.dropping {
                    let first = block.iter().position(|&b| b == b'\n').unwrap_or(0);
                    block.drain(..=first);
                    self.dropping = false;
                }
                return Ok(Some(block));
            }
            if self.pending.len() > MAX_LINE_BYTES {
                if !self.dropping {
                    self.long_lines += 1;
                }
                self.dropping = true;
                self.pending.clear();
            }
            if self.eof {
                let last = std::mem::take(&mut self.pending);
                return Ok((!last.is_empty() && !self.dropping).then_some(last));
            }
            self.fill(BLOCK_BYTES)?;
        }
    }
}
