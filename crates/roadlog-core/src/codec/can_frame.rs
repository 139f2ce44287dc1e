//! The `/can/raw` message (`roadlog.CanFrame`) by hand: written straight into a writer's
//! buffer, without prost's length pass and its call per field (prost's `encode` with its
//! `encoded_len` and string copy was ~5 % of the pipeline thread at 8 000 frames/s, issue
//! 18), and its `prost::Message` impl, which prost's derive cannot give a shared
//! (`Arc<str>`) interface name. Tests compare both with a derived twin of the message, on
//! random frames, both ways.

use crate::can_payload::{CanPayload, MAX_CAN_PAYLOAD};
use crate::event::CanFrame;
use prost::DecodeError;
use prost::bytes::{Buf, BufMut};
use prost::encoding::{self, DecodeContext, WireType};
use std::sync::Arc;

/// Append `f` as prost encodes it: fields in tag order, proto3 defaults (empty, 0, false)
/// left out, the two optional fields written whenever set.
pub(super) fn encode_into(f: &CanFrame, out: &mut impl BufMut) {
    fn field(out: &mut impl BufMut, key: u8, bytes: &[u8]) {
        if !bytes.is_empty() {
            out.put_u8(key);
            encoding::encode_varint(bytes.len() as u64, out);
            out.put_slice(bytes);
        }
    }
    field(out, 0x0a, f.interface.as_bytes());
    if f.id != 0 {
        out.put_u8(0x10);
        encoding::encode_varint(u64::from(f.id), out);
    }
    for (key, set) in [
        (0x18, f.extended),
        (0x20, f.rtr),
        (0x28, f.error),
        (0x30, f.fd),
    ] {
        if set {
            out.put_slice(&[key, 1]);
        }
    }
    field(out, 0x3a, &f.data);
    for (key, v) in [(0x40, f.dlc), (0x48, f.fd_flags)] {
        if let Some(v) = v {
            out.put_u8(key);
            encoding::encode_varint(u64::from(v), out);
        }
    }
}

impl prost::Message for CanFrame {
    fn encode_raw(&self, buf: &mut impl BufMut) {
        encode_into(self, buf);
    }

    fn merge_field(
        &mut self,
        tag: u32,
        wire_type: WireType,
        buf: &mut impl Buf,
        ctx: DecodeContext,
    ) -> Result<(), DecodeError> {
        let optional = |slot: &mut Option<u32>, buf: &mut _| {
            let mut v = slot.unwrap_or(0);
            encoding::uint32::merge(wire_type, &mut v, buf, ctx.clone())?;
            *slot = Some(v);
            Ok(())
        };
        match tag {
            1 => {
                let mut name = String::new();
                encoding::string::merge(wire_type, &mut name, buf, ctx)?;
                self.interface = Arc::from(name);
                Ok(())
            }
            2 => encoding::uint32::merge(wire_type, &mut self.id, buf, ctx),
            3 => encoding::bool::merge(wire_type, &mut self.extended, buf, ctx),
            4 => encoding::bool::merge(wire_type, &mut self.rtr, buf, ctx),
            5 => encoding::bool::merge(wire_type, &mut self.error, buf, ctx),
            6 => encoding::bool::merge(wire_type, &mut self.fd, buf, ctx),
            7 => merge_payload(wire_type, &mut self.data, buf),
            8 => optional(&mut self.dlc, buf),
            9 => optional(&mut self.fd_flags, buf),
            _ => encoding::skip_field(wire_type, tag, buf, ctx),
        }
    }

    fn encoded_len(&self) -> usize {
        // A field of `len` bytes (0: left out), a varint field, a true flag.
        let bytes = |len: usize| match len {
            0 => 0,
            n => 1 + encoding::encoded_len_varint(n as u64) + n,
        };
        let varint = |v: u32| 1 + encoding::encoded_len_varint(u64::from(v));
        let flags = [self.extended, self.rtr, self.error, self.fd];
        bytes(self.interface.len())
            + if self.id == 0 { 0 } else { varint(self.id) }
            + 2 * flags.iter().filter(|&&f| f).count()
            + bytes(self.data.len())
            + [self.dlc, self.fd_flags]
                .into_iter()
                .flatten()
                .map(varint)
                .sum::<usize>()
    }

    fn clear(&mut self) {
        *self = Self::default();
    }
}

/// Field 7 straight into the inline payload (a later value wins, as prost's `bytes`): more
/// than 64 bytes is not a CAN frame and fails the message.
fn merge_payload(
    wire_type: WireType,
    slot: &mut CanPayload,
    buf: &mut impl Buf,
) -> Result<(), DecodeError> {
    encoding::check_wire_type(WireType::LengthDelimited, wire_type)?;
    let len = encoding::decode_varint(buf)?;
    let fits = usize::try_from(len)
        .ok()
        .filter(|&n| n <= MAX_CAN_PAYLOAD && n <= buf.remaining());
    let Some(n) = fits else {
        // prost marks `DecodeError::new` for removal and offers no other way for a
        // hand-written message to refuse a field.
        #[allow(deprecated)]
        return Err(DecodeError::new(
            "CAN payload longer than 64 bytes or past the message's end",
        ));
    };
    let mut bytes = [0u8; MAX_CAN_PAYLOAD];
    buf.copy_to_slice(&mut bytes[..n]);
    *slot = CanPayload::from_prefix(&bytes[..n]);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;
    use rand::{Rng, SeedableRng};

    /// The message as prost's derive gives it (the reference: `interface` as a `String`).
    #[derive(Clone, PartialEq, prost::Message)]
    struct Derived {
        #[prost(string, tag = "1")]
        interface: String,
        #[prost(uint32, tag = "2")]
        id: u32,
        #[prost(bool, tag = "3")]
        extended: bool,
        #[prost(bool, tag = "4")]
        rtr: bool,
        #[prost(bool, tag = "5")]
        error: bool,
        #[prost(bool, tag = "6")]
        fd: bool,
        #[prost(bytes = "vec", tag = "7")]
        data: Vec<u8>,
        #[prost(uint32, optional, tag = "8")]
        dlc: Option<u32>,
        #[prost(uint32, optional, tag = "9")]
        fd_flags: Option<u32>,
    }

    fn derived(f: &CanFrame) -> Derived {
        Derived {
            interface: f.interface.to_string(),
            id: f.id,
            extended: f.extended,
            rtr: f.rtr,
            error: f.error,
            fd: f.fd,
            data: f.data.to_vec(),
            dlc: f.dlc,
            fd_flags: f.fd_flags,
        }
    }

    fn random_frame(rng: &mut impl Rng) -> CanFrame {
        let iface = [
            "",
            "can0",
            "vcan3",
            "a-much-longer-interface-name-0123456789",
        ][rng.random_range(0..4)];
        let len = [0, 1, 8, 12, 63, 64][rng.random_range(0..6)];
        let data: Vec<u8> = (0..len).map(|_| rng.random()).collect();
        let id = [0, 1, 0x7f, 0x80, 0x7ff, 0x1fff_ffff, u32::MAX][rng.random_range(0..7)];
        let mut f = CanFrame::new(iface, id, rng.random(), &data);
        (f.rtr, f.error, f.fd) = (rng.random(), rng.random(), rng.random());
        f.dlc = rng.random_bool(0.3).then(|| rng.random_range(0..300));
        f.fd_flags = rng.random_bool(0.3).then(|| rng.random());
        f
    }

    #[test]
    fn our_message_and_prosts_derive_agree_both_ways() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(180);
        for _ in 0..20_000 {
            let f = random_frame(&mut rng);
            let theirs = derived(&f).encode_to_vec();
            assert_eq!(f.encode_to_vec(), theirs, "{f:?}");
            assert_eq!(f.encoded_len(), theirs.len(), "{f:?}");
            assert_eq!(CanFrame::decode(&theirs[..]).unwrap(), f);
        }
        // Unknown fields are skipped, a later value wins, damaged bytes are an error.
        let mut with_extra = derived(&CanFrame::new("can1", 5, false, &[1])).encode_to_vec();
        with_extra.extend_from_slice(&[0x50, 0x07, 0x10, 0x06]);
        let back = CanFrame::decode(&with_extra[..]).unwrap();
        assert_eq!(
            (&*back.interface, back.id, &back.data[..]),
            ("can1", 6, &[1u8][..])
        );
        assert!(CanFrame::decode(&[0x0a, 0x05, b'c'][..]).is_err());
    }

    #[test]
    fn a_payload_past_64_bytes_or_the_message_end_fails_the_message() {
        let mut long = derived(&CanFrame::new("can0", 1, false, &[]));
        for n in [65, 200, 100_000] {
            long.data = vec![7; n];
            assert!(CanFrame::decode(&long.encode_to_vec()[..]).is_err(), "{n}");
        }
        long.data = vec![7; 64];
        let bytes = long.encode_to_vec();
        assert_eq!(CanFrame::decode(&bytes[..]).unwrap().data.len(), 64);
        assert!(CanFrame::decode(&bytes[..bytes.len() - 1]).is_err());
        // The payload as a varint, and a second payload: the wire type is checked, the
        // later value wins.
        assert!(CanFrame::decode(&[0x38, 0x01][..]).is_err());
        let two = [0x3a, 0x02, 1, 2, 0x3a, 0x01, 9];
        assert_eq!(&CanFrame::decode(&two[..]).unwrap().data[..], &[9]);
    }

    #[test]
    fn the_bytes_written_straight_into_a_buffer_are_prosts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        for _ in 0..20_000 {
            let f = random_frame(&mut rng);
            let mut ours = vec![0xee];
            encode_into(&f, &mut ours);
            let mut theirs = vec![0xee];
            derived(&f).encode(&mut theirs).unwrap();
            assert_eq!(ours, theirs, "{f:?}");
        }
    }
}
