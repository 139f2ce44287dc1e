//! A CAN frame's payload held inline: up to 64 bytes (CAN FD's largest) and a length, so a
//! frame moves from a reader thread to the pipeline's without an allocation on one side and
//! a free on the other (issue 36: a `Vec` per frame cost both, and the glibc arenas of the
//! two threads grew the daemon's RSS from 13.3 to 18.9–20.8 MB at 8 000 frames/s).
//!
//! It reads as a byte slice (`Deref<Target = [u8]>`). Bytes from outside (a recording's
//! protobuf, a JSON line) go through [`CanPayload::try_from`], which refuses more than 64.

use std::fmt;
use std::ops::Deref;

/// The most bytes a CAN frame carries (CAN FD).
pub const MAX_CAN_PAYLOAD: usize = 64;

/// Up to [`MAX_CAN_PAYLOAD`] bytes, inline.
#[derive(Clone, Copy)]
pub struct CanPayload {
    len: u8,
    bytes: [u8; MAX_CAN_PAYLOAD],
}

/// More bytes than any CAN frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooLong(pub usize);

impl fmt::Display for TooLong {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "a CAN payload of {} bytes (a CAN frame carries at most {MAX_CAN_PAYLOAD})",
            self.0
        )
    }
}

impl std::error::Error for TooLong {}

impl CanPayload {
    /// The first [`MAX_CAN_PAYLOAD`] bytes of `data`: for the kernel's and the CAN crate's
    /// frames, whose arrays are no longer. Bytes read from outside use `try_from`.
    pub fn from_prefix(data: &[u8]) -> Self {
        let n = data.len().min(MAX_CAN_PAYLOAD);
        let mut bytes = [0u8; MAX_CAN_PAYLOAD];
        bytes[..n].copy_from_slice(&data[..n]);
        Self {
            len: n as u8,
            bytes,
        }
    }

    /// The bytes of a lowercase or uppercase hex string; `None` for odd length, a non-hex
    /// digit or more than 64 bytes.
    pub fn from_hex(s: &str) -> Option<Self> {
        let s = s.as_bytes();
        if !s.len().is_multiple_of(2) || s.len() > 2 * MAX_CAN_PAYLOAD {
            return None;
        }
        let digit = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
        let mut out = Self::default();
        for (i, pair) in s.chunks_exact(2).enumerate() {
            out.bytes[i] = digit(pair[0])? << 4 | digit(pair[1])?;
        }
        out.len = (s.len() / 2) as u8;
        Some(out)
    }
}

impl TryFrom<&[u8]> for CanPayload {
    type Error = TooLong;
    fn try_from(data: &[u8]) -> Result<Self, TooLong> {
        if data.len() > MAX_CAN_PAYLOAD {
            return Err(TooLong(data.len()));
        }
        Ok(Self::from_prefix(data))
    }
}

impl Default for CanPayload {
    fn default() -> Self {
        Self {
            len: 0,
            bytes: [0; MAX_CAN_PAYLOAD],
        }
    }
}

impl Deref for CanPayload {
    type Target = [u8];
    fn deref(&self) -> &[u8] {
        &self.bytes[..usize::from(self.len)]
    }
}

impl AsRef<[u8]> for CanPayload {
    fn as_ref(&self) -> &[u8] {
        self
    }
}

impl PartialEq for CanPayload {
    fn eq(&self, other: &Self) -> bool {
        **self == **other
    }
}

impl Eq for CanPayload {}

impl fmt::Debug for CanPayload {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Debug::fmt(&**self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn holds_up_to_64_bytes_and_refuses_more() {
        let data: Vec<u8> = (0..=64).collect();
        for n in [0, 1, 8, 12, 64] {
            let p = CanPayload::try_from(&data[..n]).unwrap();
            assert_eq!(&*p, &data[..n]);
        }
        assert_eq!(CanPayload::try_from(&data[..]), Err(TooLong(65)));
        assert_eq!(&*CanPayload::from_prefix(&data), &data[..64]);
    }

    #[test]
    fn equality_is_the_bytes_not_the_spare_room() {
        let mut a = CanPayload::from_prefix(&[1, 2, 3]);
        let b = CanPayload::from_prefix(&[1, 2, 3]);
        a.bytes[10] = 9;
        assert_eq!(a, b);
        assert_ne!(a, CanPayload::from_prefix(&[1, 2]));
    }

    #[test]
    fn hex_reads_both_cases_and_refuses_damage() {
        assert_eq!(
            &*CanPayload::from_hex("00aBff").unwrap(),
            &[0x00, 0xab, 0xff]
        );
        assert_eq!(&*CanPayload::from_hex("").unwrap(), &[] as &[u8]);
        for bad in ["0", "0g", "+1", "é1"] {
            assert_eq!(CanPayload::from_hex(bad), None, "{bad}");
        }
        assert!(CanPayload::from_hex(&"00".repeat(64)).is_some());
        assert_eq!(CanPayload::from_hex(&"00".repeat(65)), None);
    }
}
