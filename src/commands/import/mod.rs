//! `roadlog import FILE... --out X.mcap`: recordings from other tools into one MCAP file,
//! format detected from the content: Racelogic `.vbo` text, a drive cycle as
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
use crate::sinks::mcap::{Recorder, RecorderConfig};
use crate::sources::candump;
use anyhow::bail;
use input::{BLOCK_BYTES, Input};
pub use input::{Format, SNIFF_BYTES, detect};
use std::path::{Path, PathBuf};

mod input;
mod ubx;

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Input files, each `.vbo`, a raw VBOX 3i or u-blox UBX serial capture, an NMEA log, a candump log
    /// (`candump -L`) or a `time_s,speed_kmh` cycle CSV (the format is taken from the
    /// content); several are merged in time order.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output MCAP file (a new file: an existing one is never replaced).
    #[arg(long)]
    pub out: PathBuf,
    /// UTC date (YYYY-MM-DD) for inputs that carry only a time of day (raw VBOX captures).
    #[arg(long)]
    pub date: Option<String>,
    /// DBC file to decode candump logs with (signals on `/can/<Message>`).
    #[arg(long)]
    pub dbc: Option<PathBuf>,
}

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
struct FileStream<'a> {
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

impl<'a> FileStream<'a> {
    fn open(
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
                while !input.eof
                    && (text.len() as u64) <= crate::offline::trace::MAX_CYCLE_CSV_BYTES
                {
                    input.fill(BLOCK_BYTES)?;
                    text.append(&mut input.pending);
                }
                if text.len() as u64 > crate::offline::trace::MAX_CYCLE_CSV_BYTES {
                    bail!(
                        "{}: a cycle CSV larger than {} MiB",
                        path.display(),
                        crate::offline::trace::MAX_CYCLE_CSV_BYTES >> 20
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

    fn next(&mut self) -> anyhow::Result<Option<Envelope>> {
        while self.out.pending.is_empty() && !self.done {
            if !self.refill()? {
                self.done = true;
            }
        }
        Ok(self.out.pending.pop_front())
    }

    /// Rows, sentences, lines or frames that could not be used.
    fn malformed(&self) -> u64 {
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

    fn summary(&self) -> String {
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

    fn is_empty(&self) -> bool {
        self.out.fixes == 0 && self.out.frames == 0
    }
}

/// The [`VBO_CHANNELS`](crate::storage::metadata::VBO_CHANNELS) entry: the extra channels of
/// the `.vbo` inputs, in the first one's order (another's new channels after).
fn vbo_channels_entry(streams: &[FileStream]) -> Option<(String, String)> {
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

/// Write `envs` into the one MCAP file `out` (the recorder's format and channels), with
/// `mode` and `sources` in its metadata.
pub fn run(a: ImportArgs) -> anyhow::Result<u8> {
    let noon = match a.date.as_deref() {
        Some(d) => Some(crate::core::time::parse_date_noon(d).ok_or_else(|| {
            anyhow::anyhow!("--date `{d}`: not a date; use YYYY-MM-DD (e.g. 2025-02-28)")
        })?),
        None => None,
    };
    if a.out.exists() {
        bail!("{}: already exists; choose another --out", a.out.display());
    }
    // Read as `run` reads the config's DBC: a regular file, size-limited.
    let dbc = match &a.dbc {
        Some(p) => Some(
            crate::config::named_files::dbc(p)
                .map_err(|e| anyhow::anyhow!("--dbc: {}", e.trim_start_matches("[can] dbc ")))?,
        ),
        None => None,
    };
    let mut streams = vec![];
    for f in &a.files {
        streams.push(FileStream::open(f, noon, dbc.as_ref())?);
    }
    // Several inputs become one stream in time order: a merge of each input's own order
    // (ties keep the inputs' order), so nothing is held but one envelope per input.
    let out_dir = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut rc = RecorderConfig::new(out_dir);
    rc.single_file = Some(a.out.clone());
    // Each input's first envelope before the file starts: a `.vbo` input's header has been
    // read by then, and its channels go into the metadata.
    let mut heads: Vec<Option<Envelope>> = vec![];
    for s in &mut streams {
        heads.push(s.next()?);
    }
    let mut meta = crate::offline::write::import_metadata("import", &a.files)?;
    meta.extend(crate::storage::metadata::can_units_entry(dbc.iter()));
    meta.extend(vbo_channels_entry(&streams));
    let (mut rec, _) = Recorder::start(rc, meta)?;
    let mut written = 0u64;
    let mut ended = vec![false; streams.len()];
    loop {
        let next = heads
            .iter()
            .enumerate()
            .filter_map(|(i, h)| h.as_ref().map(|e| (e.log_time_ns, i)))
            .min();
        // An input that has ended adds its summary notice at its last time.
        for (i, s) in streams.iter().enumerate() {
            if heads[i].is_none() && !ended[i] {
                ended[i] = true;
                let summary = s.summary();
                println!("{summary}");
                rec.write(&Envelope::at(
                    s.out.last_t,
                    Payload::Event(Notice {
                        component: "import".into(),
                        kind: "imported".into(),
                        detail: summary,
                    }),
                ));
                written += 1;
            }
        }
        let Some((_, i)) = next else { break };
        if let Some(e) = heads[i].take() {
            rec.write(&e);
            written += 1;
        }
        heads[i] = streams[i].next()?;
    }
    let files = rec.close();
    let Some(out) = files.first() else {
        bail!("{}: the output could not be written", a.out.display());
    };
    if streams.iter().all(|s| s.is_empty()) {
        let _ = std::fs::remove_file(out);
        let s = &streams[0];
        bail!(
            "{}: nothing usable ({} malformed rows, sentences or lines); nothing written",
            s.input.path.display(),
            s.malformed()
        );
    }
    println!("wrote {written} events to {}", out.display());
    let mut code = 0;
    for s in streams.iter().filter(|s| s.is_empty()) {
        eprintln!(
            "roadlog: warning: {}: nothing usable ({} malformed); the others were imported",
            s.input.path.display(),
            s.malformed()
        );
        code = super::EXIT_LOSSY;
    }
    Ok(code)
}
