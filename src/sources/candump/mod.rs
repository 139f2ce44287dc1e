//! candump log files (`candump -L` format, `(sec.usec) iface ID#DATA`): read with the
//! `socketcan` crate's parser (standard and extended IDs, RTR, CAN FD `##`, error frames) —
//! after a by-hand fast path for the plain data frame, see [`fast_line`] — and written with
//! its `Display`, which is the format `canplayer` reads.

mod fast_line;

use crate::core::event::CanFrame;
use socketcan::dump::{CanDumpRecord, Reader};
use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanDataFrame, CanErrorFrame, CanFdFrame, CanRemoteFrame, EmbeddedFrame,
    ExtendedId, Frame, Id, StandardId,
};

/// One logged frame with its (realtime) timestamp.
#[derive(Debug, Clone, PartialEq)]
pub struct Logged {
    pub t_ns: u64,
    pub frame: CanFrame,
}

/// Parse a whole log; lines that do not parse are counted, not fatal. Each line is read on
/// its own, so a damaged one (bad UTF-8 included) costs only itself.
pub fn parse(bytes: &[u8]) -> (Vec<Logged>, u64) {
    // A line is a frame: sized once, the vector is not grown and copied (~20 times for a
    // million frames: a fifth of `bench can`'s parse time) while it fills. A candump line
    // is 20 bytes or more, so a file of empty lines cannot reserve more than that allows.
    let lines_in = bytes.iter().filter(|&&b| b == b'\n').count() + 1;
    let mut out = Vec::with_capacity(lines_in.min(bytes.len() / 20 + 1));
    let (mut bad, mut names) = (0, Names::default());
    let mut lines = bytes.split(|&b| b == b'\n').peekable();
    while let Some(line) = lines.next() {
        if line.is_empty() && lines.peek().is_none() {
            break; // after the last newline
        }
        match fast_line::data_frame(line, &mut names).or_else(|| with_crate(line)) {
            Some(l) => out.push(l),
            None => bad += 1,
        }
    }
    (out, bad)
}

/// The interface names a log has used so far, shared by their frames: a log names a handful
/// of buses, and a name a frame was an allocation a frame. Bounded: past [`Names::MAX`]
/// distinct names, each frame gets its own.
#[derive(Default)]
pub(super) struct Names(Vec<std::sync::Arc<str>>);

impl Names {
    const MAX: usize = 16;

    pub(super) fn get(&mut self, name: &str) -> std::sync::Arc<str> {
        if let Some(n) = self.0.iter().find(|n| ***n == *name) {
            return n.clone();
        }
        let n: std::sync::Arc<str> = name.into();
        if self.0.len() < Self::MAX {
            self.0.push(n.clone());
        }
        n
    }
}

/// One line through the `socketcan` crate's parser.
fn with_crate(line: &[u8]) -> Option<Logged> {
    match Reader::from_reader(line).next_record() {
        Ok(Some(rec)) => Some(Logged {
            t_ns: rec.t_us * 1000,
            frame: from_any(&rec.device, &rec.frame),
        }),
        _ => None,
    }
}

fn from_any(iface: &str, f: &CanAnyFrame) -> CanFrame {
    let id_bits = |raw: u32, ext: bool| if ext { raw & 0x1fff_ffff } else { raw & 0x7ff };
    match f {
        CanAnyFrame::Normal(d) => CanFrame::new(
            iface,
            id_bits(d.raw_id(), d.is_extended()),
            d.is_extended(),
            d.data(),
        ),
        CanAnyFrame::Remote(r) => {
            let mut c = CanFrame::new(
                iface,
                id_bits(r.raw_id(), r.is_extended()),
                r.is_extended(),
                &[],
            );
            c.rtr = true;
            c.dlc = Some(r.dlc() as u32);
            c
        }
        CanAnyFrame::Error(e) => {
            let mut c = CanFrame::new(iface, e.error_bits(), true, e.data());
            c.error = true;
            c
        }
        CanAnyFrame::Fd(d) => {
            let mut c = CanFrame::new(
                iface,
                id_bits(d.raw_id(), d.is_extended()),
                d.is_extended(),
                d.data(),
            );
            c.fd = true;
            c.fd_flags = Some(d.flags().bits() as u32);
            c
        }
    }
}

fn to_any(f: &CanFrame) -> Option<CanAnyFrame> {
    let data = &f.data;
    let id: Id = if f.extended {
        ExtendedId::new(f.id)?.into()
    } else {
        StandardId::new(u16::try_from(f.id).ok()?)?.into()
    };
    Some(if f.error {
        CanAnyFrame::Error(CanErrorFrame::new_error(f.id, data).ok()?)
    } else if f.rtr {
        CanAnyFrame::Remote(CanRemoteFrame::new_remote(id, f.dlc.unwrap_or(0) as usize)?)
    } else if f.fd {
        let flags = FdFlags::from_bits_truncate(f.fd_flags.unwrap_or(0) as u8);
        CanAnyFrame::Fd(CanFdFrame::with_flags(id, data, flags)?)
    } else {
        CanAnyFrame::Normal(CanDataFrame::new(id, data)?)
    })
}

/// One candump line (without the newline); `None` for a frame that cannot be expressed
/// (an ID out of range, too much data).
pub fn format_line(t_ns: u64, f: &CanFrame) -> Option<String> {
    let rec = CanDumpRecord {
        t_us: t_ns / 1000,
        device: if f.interface.is_empty() {
            "can0".into()
        } else {
            f.interface.to_string()
        },
        frame: to_any(f)?,
        direction: None,
    };
    Some(rec.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "(1735270496.916858) can0 110#00112233\n\
(1735270588.936508) can0 120##500112233445566778899AABB\n\
(1735279041.257318) can1 104#R\n\
(1735279048.349278) can1 110#R4\n\
(1469439874.299654) can1 104#\n\
(1785099856.242430) can1 20000004#000C000000000000\n\
(1785099856.242431) can1 1ABCDEF0#DEADBEEF\n\
this is not a frame\n\
(1785099856.242432) can1 7FF#0102\n";

    /// The whole log through the crate's reader alone, as `parse` read it before the fast
    /// path.
    fn parse_with_crate(bytes: &[u8]) -> (Vec<Logged>, u64) {
        let mut r = Reader::from_reader(bytes);
        let (mut out, mut bad) = (vec![], 0);
        loop {
            match r.next_record() {
                Ok(Some(rec)) => out.push(Logged {
                    t_ns: rec.t_us * 1000,
                    frame: from_any(&rec.device, &rec.frame),
                }),
                Ok(None) => break,
                Err(socketcan::dump::ParseError::Io(_)) => {
                    bad += 1;
                    break;
                }
                Err(_) => bad += 1,
            }
        }
        (out, bad)
    }

    /// Lines near the fast path's edges: random frames, then bytes changed, inserted or cut.
    fn edge_lines(n: usize) -> Vec<String> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        let alphabet = b"0123456789abcdefABCDEF#().R xX-+\t\r";
        (0..n)
            .map(|_| {
                let ext = rng.random_bool(0.5);
                let id: u32 = if ext {
                    rng.random_range(0..0x4000_0000)
                } else {
                    rng.random_range(0..0x1000)
                };
                let len = rng.random_range(0..=9usize);
                let data: String = (0..len)
                    .map(|_| format!("{:02X}", rng.random::<u8>()))
                    .collect();
                let id = if ext {
                    format!("{id:08X}")
                } else {
                    format!("{id:03x}")
                };
                let secs = rng.random_range(0..20_000_000_000u64);
                let mut l: Vec<u8> = format!(
                    "({secs}.{:06}) can{} {id}#{data}",
                    rng.random_range(0..1_000_000),
                    len % 3
                )
                .into_bytes();
                for _ in 0..rng.random_range(0..3) {
                    let at = rng.random_range(0..=l.len());
                    let c = alphabet[rng.random_range(0..alphabet.len())];
                    match rng.random_range(0..3) {
                        0 if at < l.len() => l[at] = c,
                        1 => l.insert(at, c),
                        _ => l.truncate(at),
                    }
                }
                String::from_utf8_lossy(&l).into_owned()
            })
            .collect()
    }

    #[test]
    fn the_fast_path_reads_every_line_it_takes_as_the_crate_does() {
        let lines = edge_lines(50_000);
        let mut taken = 0;
        for l in &lines {
            if let Some(fast) = fast_line::data_frame(l.as_bytes(), &mut Names::default()) {
                taken += 1;
                assert_eq!(Some(fast), with_crate(l.as_bytes()), "line {l:?}");
            }
        }
        // Both sides of the edge were tried.
        assert!(taken > 5_000 && taken < 45_000, "{taken} of 50 000 taken");
        let log = lines.join("\n") + "\n" + LOG;
        assert_eq!(parse(log.as_bytes()), parse_with_crate(log.as_bytes()));
    }

    #[test]
    fn a_line_that_is_not_utf8_costs_only_itself() {
        let mut log = b"(1.000001) can0 110#00\n(2.000002) can0 \xff#00\n".to_vec();
        log.extend_from_slice(b"(3.000003) can0 111#01\n");
        let (recs, bad) = parse(&log);
        assert_eq!((recs.len(), bad), (2, 1));
        assert_eq!(recs[1].frame.id, 0x111);
        // The crate's reader alone stopped at the bad line.
        assert_eq!(parse_with_crate(&log).0.len(), 1);
    }

    #[test]
    fn every_kind_parses_and_writes_back_identically() {
        let (recs, bad) = parse(LOG.as_bytes());
        assert_eq!(bad, 1);
        assert_eq!(recs.len(), 8);
        assert!(recs[1].frame.fd && recs[1].frame.fd_flags == Some(5));
        assert!(recs[2].frame.rtr && recs[3].frame.dlc == Some(4));
        assert!(recs[5].frame.error);
        assert!(recs[6].frame.extended && recs[6].frame.id == 0x1ABCDEF0);
        let back: Vec<String> = recs
            .iter()
            .map(|r| format_line(r.t_ns, &r.frame).unwrap())
            .collect();
        let want: Vec<&str> = LOG.lines().filter(|l| l.starts_with('(')).collect();
        assert_eq!(back, want);
    }
}
