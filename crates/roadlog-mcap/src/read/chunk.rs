//! One chunk's records: the chunk header checked against the bytes that exist, its data
//! decompressed (zstd, lz4 or none) to at most the size it declares, its CRC checked.

use super::McapFile;
use super::records::*;
use std::io::{Read, Seek};

impl<R: Read + Seek> McapFile<R> {
    /// Decompress and check one chunk record's body.
    pub(super) fn open_chunk(&self, body: &[u8]) -> Result<Vec<u8>, String> {
        let mut c = Cur(body);
        let (_start, _end) = (c.u64().ok_or("short chunk header")?, c.u64());
        let size = c.u64().ok_or("short chunk header")?;
        let crc = c.u32().ok_or("short chunk header")?;
        let compression = c
            .string()
            .ok_or("bad compression name in the chunk header")?;
        let n = c.u64().ok_or("short chunk header")?;
        if n > c.0.len() as u64 {
            return Err(format!(
                "chunk data claims {n} bytes, the record holds {}",
                c.0.len()
            ));
        }
        let data = &c.0[..n as usize];
        if size > self.max_chunk {
            return Err(format!(
                "chunk claims {size} bytes decompressed, more than the {} accepted for a file of this size",
                self.max_chunk
            ));
        }
        let out = match compression.as_str() {
            "" => data.to_vec(),
            "zstd" => {
                let d = zstd::stream::read::Decoder::with_buffer(data)
                    .map_err(|e| format!("zstd: {e}"))?;
                read_bounded(d, size, data.len())?
            }
            "lz4" => {
                let d = lz4::Decoder::new(data).map_err(|e| format!("lz4: {e}"))?;
                read_bounded(d, size, data.len())?
            }
            other => return Err(format!("unknown chunk compression `{other}`")),
        };
        if out.len() as u64 != size {
            return Err(format!(
                "chunk decompresses to {} bytes, its header says {size}",
                out.len()
            ));
        }
        if crc != 0 {
            let got = crc32fast::hash(&out);
            if got != crc {
                return Err(format!(
                    "chunk CRC mismatch (stored {crc:08x}, computed {got:08x})"
                ));
            }
        }
        Ok(out)
    }
}
