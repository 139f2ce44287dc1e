//! MCAP record framing, bounds-checked: opcodes, the (opcode, u64 length) frame, a cursor
//! that never reads past a record's body, and the schema and channel bodies.

use super::{Channel, Schema};
use std::collections::BTreeMap;
use std::io::Read;

pub(super) const OP_HEADER: u8 = 0x01;
pub(super) const OP_FOOTER: u8 = 0x02;
pub(super) const OP_SCHEMA: u8 = 0x03;
pub(super) const OP_CHANNEL: u8 = 0x04;
pub(super) const OP_MESSAGE: u8 = 0x05;
pub(super) const OP_CHUNK: u8 = 0x06;
pub(super) const OP_CHUNK_INDEX: u8 = 0x08;
pub(super) const OP_METADATA: u8 = 0x0C;
pub(super) const OP_DATA_END: u8 = 0x0F;
/// Opcodes 0x01–0x0F are the specification's; 0x80 and above are user records (skipped).
pub(super) fn known_opcode(op: u8) -> bool {
    (0x01..=0x0F).contains(&op) || op >= 0x80
}

/// Footer record: opcode, length 20, summary start, summary offset start, CRC.
pub(super) const FOOTER_LEN: u64 = 1 + 8 + 20;
/// Window read at a time while scanning for the next chunk.
pub(super) const SCAN_WINDOW: usize = 1 << 20;

/// Read at most `size` bytes (one more tells that the data are larger than declared).
pub(super) fn read_bounded(r: impl Read, size: u64, compressed: usize) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity((size as usize).min(compressed.saturating_mul(16)));
    r.take(size + 1)
        .read_to_end(&mut out)
        .map_err(|e| format!("chunk data do not decompress: {e}"))?;
    Ok(out)
}

pub(super) fn le64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_le_bytes(a)
}

pub(super) fn le32(b: &[u8]) -> u32 {
    u32::from_le_bytes([b[0], b[1], b[2], b[3]])
}

/// The record framed at `p` in `buf`: (opcode, body, next offset).
pub(super) fn frame(buf: &[u8], p: usize) -> Option<(u8, &[u8], usize)> {
    let head = buf.get(p..p.checked_add(9)?)?;
    let n = usize::try_from(le64(&head[1..9])).ok()?;
    let end = (p + 9).checked_add(n)?;
    Some((head[0], buf.get(p + 9..end)?, end))
}

/// A bounds-checked cursor over a record body.
pub(super) struct Cur<'a>(pub(super) &'a [u8]);

impl<'a> Cur<'a> {
    pub(super) fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        if n > self.0.len() {
            return None;
        }
        let (a, b) = self.0.split_at(n);
        self.0 = b;
        Some(a)
    }
    pub(super) fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    pub(super) fn u32(&mut self) -> Option<u32> {
        self.take(4).map(le32)
    }
    pub(super) fn u64(&mut self) -> Option<u64> {
        self.take(8).map(le64)
    }
    pub(super) fn bytes32(&mut self) -> Option<&'a [u8]> {
        let n = self.u32()? as usize;
        self.take(n)
    }
    pub(super) fn string(&mut self) -> Option<String> {
        String::from_utf8(self.bytes32()?.to_vec()).ok()
    }
    pub(super) fn map(&mut self) -> Option<BTreeMap<String, String>> {
        let mut inner = Cur(self.bytes32()?);
        let mut m = BTreeMap::new();
        while !inner.0.is_empty() {
            let k = inner.string()?;
            let v = inner.string()?;
            m.insert(k, v);
        }
        Some(m)
    }
}

pub(super) fn parse_schema(body: &[u8]) -> Option<Schema> {
    let mut c = Cur(body);
    Some(Schema {
        id: c.u16()?,
        name: c.string()?,
        encoding: c.string()?,
        data: c.bytes32()?.to_vec(),
    })
}

/// A channel and its schema id.
pub(super) fn parse_channel(body: &[u8]) -> Option<(Channel, u16)> {
    let mut c = Cur(body);
    let id = c.u16()?;
    let sid = c.u16()?;
    Some((
        Channel {
            id,
            topic: c.string()?,
            message_encoding: c.string()?,
            metadata: c.map()?,
            schema: None,
            layout: None,
        },
        sid,
    ))
}
