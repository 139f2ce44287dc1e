//! Recordings of other tools read as one stream of envelopes (what `roadlog import` writes
//! to MCAP), the format detected from the content: Racelogic `.vbo` text, a drive cycle as
//! `time_s,speed_kmh` CSV (driven as 10 Hz fixes), a raw VBOX 3i serial capture
//! (`$VBOX3i` binary), a raw u-blox capture (UBX NAV-PVT, with NMEA/RTCM3 counted), an NMEA
//! 0183 log, or a candump log (`--dbc` decodes its signals). Derived values (grade, cumulative distance) are
//! added as the daemon adds them live.

use crate::core::decode::cycle_csv;
use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::frame::GnssFrame;
use crate::core::decode::nmea::NmeaDecoder;
use crate::core::decode::vbo;
use crate::core::decode::vbox3i::{VboxFramer, VboxOptions};
use crate::core::derive::Derive;
use crate::core::event::{Envelope, GnssFix, Notice, Payload};
use crate::core::time::{resolve_following, resolve_time_of_day};
use crate::sources::candump;
use anyhow::bail;
use input::{BLOCK_BYTES, Input};
pub use input::{Format, SNIFF_BYTES, detect};
use std::path::Path;

mod input;
mod ubx;

/// The decoder of one input's format, with its state.
enum Decoder {
    Vbo(Box<vbo::VboParser>),
    Vbox {
        framer: Box<VboxFramer>,
        /// The pinned day's noon until the first fix, then the previous fix.
        reference: u64,
        started: bool,
    },
    Nmea {
        decoder: Box<NmeaDecoder>,
        reference: Option<u64>,
    },
    Ubx(Box<ubx::UbxImport>),
    Candump,
    Cycle(cycle_csv::CycleFixes),
}

/// One input's envelopes in its own order, decoded as the bytes are read.
pub struct ImportedFile<'a> {
    input: Input,
    decoder: Decoder,
    out: Out<'a>,
    done: bool,
}

/// Where one input's decoded fixes and frames go, with their counts.
struct Out<'a> {
    dbc: Option<&'a DbcDecoder>,
    derive: Derive,
    pending: std::collections::VecDeque<Envelope>,
    fixes: u64,
    frames: u64,
    decoded: u64,
    malformed: u64,
    last_t: u64,
}

impl Out<'_> {
    /// A fix, unless it is impossible (then counted as malformed).
    fn fix(&mut self, f: GnssFix) {
        let t = f.utc_ns.unwrap_or(self.last_t);
        self.fix_at(f, t);
    }

    /// A fix logged at `t`.
    fn fix_at(&mut self, mut f: GnssFix, t: u64) {
        if f.implausible().is_some() {
            self.malformed += 1;
            return;
        }
        self.derive.apply(&mut f, self.fixes);
        self.fixes += 1;
        self.last_t = t;
        let utc = f.utc_ns;
        self.pending
            .push_back(Envelope::at(t, Payload::Gnss(Box::new(f))).with_source_time(utc));
    }

    /// A candump line's frame, and its signals when the DBC knows it.
    fn frame(&mut self, l: candump::Logged) {
        self.frames += 1;
        let signals = self.dbc.and_then(|d| {
            (!l.frame.error && !l.frame.rtr)
                .then(|| d.decode(l.frame.id, l.frame.extended, &l.frame.data))?
        });
        self.pending
            .push_back(envelope(l.t_ns, Payload::CanFrame(l.frame)));
        if let Some(s) = signals {
            self.decoded += 1;
            self.pending
                .push_back(envelope(l.t_ns, Payload::CanSignals(s)));
        }
        self.last_t = l.t_ns;
    }
}

/// An imported record: its own time is its source time.
fn envelope(t: u64, p: Payload) -> Envelope {
    Envelope::at(t, p).with_source_time(Some(t))
}

impl<'a> ImportedFile<'a> {
    pub fn open(
        path: &Path,
        date_noon_ns: Option<u64>,
        dbc: Option<&'a DbcDecoder>,
    ) -> anyhow::Result<Self> {
        let (mut input, format) = Input::open(path)?;
        let mut malformed = 0;
        let decoder = match format {
            Some(Format::Candump) => Decoder::Candump,
            Some(Format::Vbo) => Decoder::Vbo(Box::default()),
            Some(Format::CycleCsv) => {
                // Small by nature (a week at 1 Hz is 10 MiB): read whole, bounded.
                let mut text = std::mem::take(&mut input.pending);
                while !input.eof && (text.len() as u64) <= cycle_csv::MAX_BYTES {
                    input.fill(BLOCK_BYTES)?;
                    text.append(&mut input.pending);
                }
                if text.len() as u64 > cycle_csv::MAX_BYTES {
                    bail!(
                        "{}: a cycle CSV larger than {} MiB",
                        path.display(),
                        cycle_csv::MAX_BYTES >> 20
                    );
                }
                let (rows, bad) =
                    cycle_csv::parse(&String::from_utf8_lossy(&text)).unwrap_or_default();
                if rows.is_empty() {
                    bail!(
                        "{}: a time_s,speed_kmh header but no usable rows ({bad} malformed)",
                        path.display()
                    );
                }
                malformed = bad;
                // A cycle has no date: --date (noon UTC), else 2000-01-01 00:00 UTC.
                let start = date_noon_ns.unwrap_or(946_684_800_000_000_000);
                Decoder::Cycle(cycle_csv::CycleFixes::new(
                    cycle_csv::speeds_1hz(&rows),
                    start,
                ))
            }
            Some(Format::VboxBinary) => {
                let Some(noon) = date_noon_ns else {
                    bail!(
                        "{}: a raw VBOX capture has no date; pass --date YYYY-MM-DD",
                        path.display()
                    );
                };
                Decoder::Vbox {
                    framer: Box::new(VboxFramer::new(VboxOptions::default())),
                    reference: noon,
                    started: false,
                }
            }
            Some(Format::Ubx) => Decoder::Ubx(Box::default()),
            Some(Format::Nmea) => Decoder::Nmea {
                decoder: Box::default(),
                reference: date_noon_ns,
            },
            None => bail!(
                "{}: unknown format (expected a .vbo file, a raw VBOX 3i or u-blox UBX capture, an NMEA log, a candump log or a time_s,speed_kmh CSV)",
                path.display()
            ),
        };
        Ok(Self {
            input,
            decoder,
            out: Out {
                dbc,
                derive: Derive::default(),
                pending: Default::default(),
                fixes: 0,
                frames: 0,
                decoded: 0,
                malformed,
                last_t: 0,
            },
            done: false,
        })
    }

    /// Decode the next block into `out`; false at the end of the input.
    fn refill(&mut self) -> anyhow::Result<bool> {
        let (input, out) = (&mut self.input, &mut self.out);
        match &mut self.decoder {
            Decoder::Cycle(it) => match it.next() {
                Some(f) => out.fix(f),
                None => return Ok(false),
            },
            Decoder::Vbo(p) => {
                let Some(block) = input.lines()? else {
                    return Ok(false);
                };
                for line in block.split(|&b| b == b'\n') {
                    if let Some(f) = p.line_bytes(line) {
                        out.fix(f);
                    }
                }
            }
            Decoder::Candump => {
                let Some(block) = input.lines()? else {
                    return Ok(false);
                };
                let (frames, bad) = candump::parse(&block);
                out.malformed += bad;
                for l in frames {
                    out.frame(l);
                }
            }
            Decoder::Vbox {
                framer,
                reference,
                started,
            } => {
                let Some(block) = input.block()? else {
                    return Ok(false);
                };
                framer.push(&block);
                while let Some(f) = framer.next_frame() {
                    let GnssFrame::Fix(mut f) = f else { continue };
                    if let Some(tod) = f.time_of_day_s {
                        // --date pins the first fix's day; later fixes move to the next day
                        // only across a real midnight.
                        f.utc_ns = if *started {
                            resolve_following(tod, *reference)
                        } else {
                            resolve_time_of_day(tod, *reference)
                        };
                        if let Some(u) = f.utc_ns {
                            *reference = u;
                            *started = true;
                        }
                    }
                    out.fix(*f);
                }
            }
            Decoder::Ubx(d) => {
                let block = input.block()?;
                match &block {
                    Some(b) => d.framer.push(b),
                    None => d.framer.flush(),
                }
                while let Some((f, t)) = d.next_fix() {
                    out.fix_at(f, t);
                }
                if block.is_none() {
                    return Ok(!out.pending.is_empty());
                }
            }
            Decoder::Nmea { decoder, reference } => {
                let block = input.block()?;
                match &block {
                    Some(b) => decoder.push(b),
                    None => decoder.flush(),
                }
                while let Some(mut f) = decoder.next_fix() {
                    if f.utc_ns.is_none()
                        && let (Some(tod), Some(r)) = (f.time_of_day_s, *reference)
                    {
                        f.utc_ns = resolve_following(tod, r);
                    }
                    *reference = f.utc_ns.or(*reference);
                    if f.utc_ns.is_none() {
                        // No date yet, and none given: it cannot be placed in time.
                        out.malformed += 1;
                        continue;
                    }
                    out.fix(f);
                }
                if block.is_none() {
                    return Ok(!out.pending.is_empty());
                }
            }
        }
        Ok(true)
    }

    pub fn next_envelope(&mut self) -> anyhow::Result<Option<Envelope>> {
        while self.out.pending.is_empty() && !self.done {
            if !self.refill()? {
                self.done = true;
            }
        }
        Ok(self.out.pending.pop_front())
    }

    /// Rows, sentences, lines or frames that could not be used.
    pub fn malformed(&self) -> u64 {
        let decoder = match &self.decoder {
            Decoder::Vbo(p) => p.file.malformed_rows,
            Decoder::Vbox { framer, .. } => {
                framer.counters.crc_failures + framer.counters.reserved_rejected
            }
            Decoder::Nmea { decoder, .. } => {
                let c = &decoder.counters;
                c.checksum_errors + c.parse_errors + c.truncated
            }
            Decoder::Ubx(d) => d.malformed(),
            Decoder::Candump | Decoder::Cycle(_) => 0,
        };
        self.out.malformed + decoder + self.input.long_lines
    }

    pub fn summary(&self) -> String {
        let p = self.input.path.display();
        match &self.decoder {
            Decoder::Candump => format!(
                "{p}: {} CAN frames ({} decoded by the DBC), {} malformed lines skipped",
                self.out.frames,
                self.out.decoded,
                self.malformed()
            ),
            Decoder::Ubx(d) => format!(
                "{p}: {} fixes, {} malformed skipped; {}",
                self.out.fixes,
                self.malformed(),
                d.summary()
            ),
            _ => format!(
                "{p}: {} fixes, {} malformed rows skipped",
                self.out.fixes,
                self.malformed()
            ),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.out.fixes == 0 && self.out.frames == 0
    }
}

/// The [`VBO_CHANNELS`](crate::storage::metadata::VBO_CHANNELS) entry: the extra channels of
/// the `.vbo` inputs, in the first one's order (another's new channels after).
pub fn vbo_channels_entry(streams: &[ImportedFile]) -> Option<(String, String)> {
    let mut all: Vec<vbo::VboChannel> = vec![];
    for s in streams {
        if let Decoder::Vbo(p) = &s.decoder {
            for c in vbo::extra_channels(&p.file) {
                if !all.iter().any(|a| a.column == c.column) {
                    all.push(c);
                }
            }
        }
    }
    (!all.is_empty()).then(|| {
        (
            crate::storage::metadata::VBO_CHANNELS.to_string(),
            serde_json::to_string(&all).unwrap_or_default(),
        )
    })
}

impl ImportedFile<'_> {
    /// The file read.
    pub fn path(&self) -> &Path {
        &self.input.path
    }
}

/// What [`Merge::next`] gives: an envelope, or an input's end with its summary line (and
/// the `imported` notice that records it, at the input's last time).
pub enum Merged {
    Envelope(Envelope),
    Ended { summary: String, notice: Envelope },
}

/// Several inputs as one stream in time order: a merge of each input's own order (ties keep
/// the inputs' order), so nothing is held but one envelope per input.
pub struct Merge<'a> {
    pub inputs: Vec<ImportedFile<'a>>,
    heads: Vec<Option<Envelope>>,
    ended: Vec<bool>,
}

impl<'a> Merge<'a> {
    /// Reads each input's first envelope: a `.vbo` input's header has been read by then, so
    /// [`vbo_channels_entry`] has its channels.
    pub fn start(mut inputs: Vec<ImportedFile<'a>>) -> anyhow::Result<Self> {
        let mut heads = vec![];
        for s in &mut inputs {
            heads.push(s.next_envelope()?);
        }
        let ended = vec![false; inputs.len()];
        Ok(Self {
            inputs,
            heads,
            ended,
        })
    }

    pub fn next_merged(&mut self) -> anyhow::Result<Option<Merged>> {
        // An input that has ended adds its summary notice at its last time.
        for (i, s) in self.inputs.iter().enumerate() {
            if self.heads[i].is_none() && !self.ended[i] {
                self.ended[i] = true;
                let summary = s.summary();
                let notice = Envelope::at(
                    s.out.last_t,
                    Payload::Event(Notice {
                        component: "import".into(),
                        kind: "imported".into(),
                        detail: summary.clone(),
                        uploaded: None,
                    }),
                );
                return Ok(Some(Merged::Ended { summary, notice }));
            }
        }
        let next = self
            .heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|e| (e.log_time_ns, i)))
            .min();
        let Some((_, i)) = next else { return Ok(None) };
        let e = self.heads[i].take();
        self.heads[i] = self.inputs[i].next_envelope()?;
        Ok(e.map(Merged::Envelope))
    }
}
