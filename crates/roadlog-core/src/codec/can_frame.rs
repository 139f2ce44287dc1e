//! The `/can/raw` message (`roadlog.CanFrame`) written by hand into a writer's buffer: the
//! same bytes as prost's derive (a test compares them on random frames), without its length
//! pass and its call per field. Every frame of a busy bus comes through here: prost's
//! `encode` with its `encoded_len` and string copy was ~5 % of the pipeline thread at 8 000
//! frames/s (perf, issue 18).

use crate::event::CanFrame;

/// Append `v` as a protobuf varint.
fn varint(out: &mut Vec<u8>, mut v: u64) {
    while v >= 0x80 {
        out.push(v as u8 | 0x80);
        v >>= 7;
    }
    out.push(v as u8);
}

/// Append `f` as prost encodes it: fields in tag order, proto3 defaults (empty, 0, false)
/// left out, the two optional fields written whenever set.
pub(super) fn encode_into(f: &CanFrame, out: &mut Vec<u8>) {
    out.reserve(f.interface.len() + f.data.len() + 32);
    if !f.interface.is_empty() {
        out.push(0x0a);
        varint(out, f.interface.len() as u64);
        out.extend_from_slice(f.interface.as_bytes());
    }
    if f.id != 0 {
        out.push(0x10);
        varint(out, f.id as u64);
    }
    for (tag, set) in [
        (0x18, f.extended),
        (0x20, f.rtr),
        (0x28, f.error),
        (0x30, f.fd),
    ] {
        if set {
            out.extend_from_slice(&[tag, 1]);
        }
    }
    if !f.data.is_empty() {
        out.push(0x3a);
        varint(out, f.data.len() as u64);
        out.extend_from_slice(&f.data);
    }
    if let Some(d) = f.dlc {
        out.push(0x40);
        varint(out, d as u64);
    }
    if let Some(x) = f.fd_flags {
        out.push(0x48);
        varint(out, x as u64);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn the_bytes_are_prosts_on_random_frames() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        for _ in 0..20_000 {
            let iface = [
                "",
                "can0",
                "vcan3",
                "a-much-longer-interface-name-0123456789",
            ][rng.random_range(0..4)];
            let len = [0, 1, 8, 12, 64, 200][rng.random_range(0..6)];
            let data: Vec<u8> = (0..len).map(|_| rng.random()).collect();
            let id = [0, 1, 0x7f, 0x80, 0x7ff, 0x1fff_ffff, u32::MAX][rng.random_range(0..7)];
            let mut f = CanFrame::new(iface, id, rng.random(), &data);
            (f.rtr, f.error, f.fd) = (rng.random(), rng.random(), rng.random());
            f.dlc = rng.random_bool(0.3).then(|| rng.random_range(0..300));
            f.fd_flags = rng.random_bool(0.3).then(|| rng.random());
            let mut ours = vec![0xee];
            encode_into(&f, &mut ours);
            let mut theirs = vec![0xee];
            prost::Message::encode(&f, &mut theirs).unwrap();
            assert_eq!(ours, theirs, "{f:?}");
        }
    }
}
