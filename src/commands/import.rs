//! `roadlog import FILE... --out X.mcap`: recordings from other tools into one MCAP file,
//! format detected from the content: Racelogic `.vbo` text, a drive cycle as
//! `time_s,speed_kmh` CSV (driven as 10 Hz fixes), or a raw VBOX 3i serial capture
//! (`$VBOX3i` binary), an NMEA 0183 log, or a candump log (`--dbc` decodes its signals). Derived values (grade, cumulative distance) are
//! added as the daemon adds them live.

use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::nmea::NmeaDecoder;
use crate::core::decode::vbo;
use crate::core::decode::vbox3i::{VboxFrame, VboxFramer, VboxOptions};
use crate::core::decode::{candump, cycle_csv};
use crate::core::derive::Derive;
use crate::core::event::{Envelope, GnssFix, Notice, Payload};
use crate::core::time::resolve_time_of_day;
use crate::sinks::mcap::{Recorder, RecorderConfig};
use anyhow::{Context, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Input files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output MCAP file.
    #[arg(long)]
    pub out: PathBuf,
    /// UTC date (YYYY-MM-DD) for inputs that carry only a time of day (raw VBOX captures).
    #[arg(long)]
    pub date: Option<String>,
    /// DBC file to decode candump logs with (signals on `/can/<Message>`).
    #[arg(long)]
    pub dbc: Option<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Candump,
    CycleCsv,
    Vbo,
    VboxBinary,
    Nmea,
}

pub fn detect(bytes: &[u8]) -> Option<Format> {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    let has = |n: &[u8]| head.windows(n.len()).any(|w| w == n);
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
    } else if has(b"$GPRMC") || has(b"$GNRMC") || has(b"$GPGGA") || has(b"$GNGGA") {
        Some(Format::Nmea)
    } else {
        None
    }
}

/// The fixes of one input file, with counts of what could not be used.
pub fn read_fixes(path: &Path, date_noon_ns: Option<u64>) -> anyhow::Result<(Vec<GnssFix>, u64)> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    match detect(&bytes) {
        Some(Format::CycleCsv) => {
            let text = String::from_utf8_lossy(&bytes);
            let (rows, bad) = cycle_csv::parse(&text).unwrap_or_default();
            if rows.is_empty() {
                bail!("{}: a time_s,speed_kmh header but no rows", path.display());
            }
            // A cycle has no date: --date (noon UTC), else 2000-01-01 00:00 UTC.
            let start = date_noon_ns.unwrap_or(946_684_800_000_000_000);
            Ok((cycle_csv::fixes(&cycle_csv::speeds_1hz(&rows), start), bad))
        }
        Some(Format::Vbo) => {
            let v = vbo::parse(&bytes);
            if v.columns.is_empty() {
                bail!("{}: .vbo without a [column names] section", path.display());
            }
            Ok((v.fixes, v.malformed_rows))
        }
        Some(Format::VboxBinary) => {
            let Some(noon) = date_noon_ns else {
                bail!(
                    "{}: a raw VBOX capture has no date; pass --date YYYY-MM-DD",
                    path.display()
                );
            };
            let mut fr = VboxFramer::new(VboxOptions::default());
            fr.push(&bytes);
            let mut fixes = vec![];
            let mut reference = noon;
            while let Some(f) = fr.next_frame() {
                if let VboxFrame::Fix(mut f) = f {
                    if let Some(tod) = f.time_of_day_s {
                        f.utc_ns = resolve_time_of_day(tod, reference);
                        reference = f.utc_ns.unwrap_or(reference);
                    }
                    fixes.push(*f);
                }
            }
            let c = &fr.counters;
            Ok((fixes, c.crc_failures + c.reserved_rejected))
        }
        Some(Format::Candump) => bail!("{}: a candump log has no GNSS fixes", path.display()),
        Some(Format::Nmea) => {
            let mut d = NmeaDecoder::default();
            d.push(&bytes);
            d.flush();
            let mut fixes = vec![];
            let mut reference = date_noon_ns;
            while let Some(mut f) = d.next_fix() {
                if f.utc_ns.is_none()
                    && let (Some(tod), Some(r)) = (f.time_of_day_s, reference)
                {
                    f.utc_ns = resolve_time_of_day(tod, r);
                }
                reference = f.utc_ns.or(reference);
                fixes.push(f);
            }
            if fixes.iter().all(|f| f.utc_ns.is_none()) {
                bail!(
                    "{}: the NMEA log has no RMC/ZDA date; pass --date YYYY-MM-DD",
                    path.display()
                );
            }
            let c = &d.counters;
            Ok((fixes, c.checksum_errors + c.parse_errors + c.truncated))
        }
        None => bail!(
            "{}: unknown format (expected a .vbo file or a raw VBOX 3i capture)",
            path.display()
        ),
    }
}

/// Everything one input file contributes, as envelopes (log_time = the file's UTC).
fn envelopes_of(
    path: &Path,
    date_noon_ns: Option<u64>,
    dbc: Option<&DbcDecoder>,
) -> anyhow::Result<(Vec<Envelope>, String)> {
    let bytes = std::fs::read(path).with_context(|| format!("{}: cannot read", path.display()))?;
    let mut out = vec![];
    let env = |t: u64, p: Payload| Envelope {
        t_mono_ns: t,
        log_time_ns: t,
        source_time_ns: Some(t),
        payload: p,
    };
    if detect(&bytes) == Some(Format::Candump) {
        let (frames, bad) = candump::parse(&bytes);
        let mut decoded = 0;
        for l in &frames {
            out.push(env(l.t_ns, Payload::CanFrame(l.frame.clone())));
            if let Some(d) = dbc
                && !l.frame.error
                && !l.frame.rtr
                && let Some(s) = d.decode(l.frame.id, l.frame.extended, &l.frame.data)
            {
                out.push(env(l.t_ns, Payload::CanSignals(s)));
                decoded += 1;
            }
        }
        let summary = format!(
            "{}: {} CAN frames ({decoded} decoded by the DBC), {bad} malformed lines skipped",
            path.display(),
            frames.len()
        );
        return Ok((out, summary));
    }
    let (mut fixes, bad) = read_fixes(path, date_noon_ns)?;
    let mut derive = Derive::default();
    let mut last = 0;
    for (i, mut f) in fixes.drain(..).enumerate() {
        derive.apply(&mut f, i as u64);
        let t = f.utc_ns.unwrap_or(last);
        last = t;
        out.push(Envelope {
            source_time_ns: f.utc_ns,
            ..env(t, Payload::Gnss(f))
        });
    }
    let summary = format!(
        "{}: {} fixes, {bad} malformed rows skipped",
        path.display(),
        out.len()
    );
    Ok((out, summary))
}

/// Write `envs` into the one MCAP file `out` (the recorder's format and channels), with
/// `mode` and `sources` in its metadata.
pub fn write_mcap(
    out: &Path,
    envs: &[Envelope],
    mode: &str,
    sources: &[PathBuf],
) -> anyhow::Result<PathBuf> {
    let sources = sources
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join("\n");
    let mut rc = RecorderConfig::new(out.parent().unwrap_or(Path::new(".")));
    rc.single_file = Some(out.to_path_buf());
    let meta = BTreeMap::from([
        (
            "software".to_string(),
            format!("roadlog {}", crate::VERSION),
        ),
        ("mode".to_string(), mode.to_string()),
        ("sources".to_string(), sources),
    ]);
    let (mut rec, _) = Recorder::start(rc, meta)?;
    for e in envs {
        rec.write(e);
    }
    let files = rec.close();
    let Some(out_file) = files.first() else {
        bail!("{}: the output could not be written", out.display());
    };
    Ok(out_file.clone())
}

pub fn run(a: ImportArgs) -> anyhow::Result<u8> {
    let noon = match a.date.as_deref() {
        Some(d) => Some(
            crate::config::parse_date_noon(d)
                .ok_or_else(|| anyhow::anyhow!("--date `{d}`: use YYYY-MM-DD"))?,
        ),
        None => None,
    };
    if a.out.exists() {
        bail!("{}: already exists; choose another --out", a.out.display());
    }
    let dbc = match &a.dbc {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read the DBC", p.display()))?;
            Some(DbcDecoder::from_text(&text).with_context(|| format!("{}", p.display()))?)
        }
        None => None,
    };
    let mut all = vec![];
    for f in &a.files {
        let (envs, summary) = envelopes_of(f, noon, dbc.as_ref())?;
        println!("{summary}");
        let last = envs.last().map_or(0, |e| e.log_time_ns);
        all.extend(envs);
        all.push(Envelope {
            t_mono_ns: last,
            log_time_ns: last,
            source_time_ns: None,
            payload: Payload::Event(Notice {
                component: "import".into(),
                kind: "imported".into(),
                detail: summary,
            }),
        });
    }
    // Several inputs become one stream in time order (stable: a file's own order is kept).
    all.sort_by_key(|e| e.log_time_ns);
    let out = write_mcap(&a.out, &all, "import", &a.files)?;
    println!("wrote {} events to {}", all.len(), out.display());
    Ok(0)
}
