//! `roadlog import FILE... --out X.mcap`: recordings from other tools into one MCAP file,
//! format detected from the content: Racelogic `.vbo` text, or a raw VBOX 3i serial capture
//! (`$VBOX3i` binary), or an NMEA 0183 log. Derived values (grade, cumulative distance) are
//! added as the daemon adds them live.

use crate::core::decode::nmea::NmeaDecoder;
use crate::core::decode::vbo;
use crate::core::decode::vbox3i::{VboxFrame, VboxFramer, VboxOptions};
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
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Vbo,
    VboxBinary,
    Nmea,
}

pub fn detect(bytes: &[u8]) -> Option<Format> {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    let has = |n: &[u8]| head.windows(n.len()).any(|w| w == n);
    if head.starts_with(b"File created") || (has(b"[header]") && has(b"[column names]")) {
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
    let mut all = vec![];
    for f in &a.files {
        let (mut fixes, bad) = read_fixes(f, noon)?;
        let mut derive = Derive::default();
        for (i, x) in fixes.iter_mut().enumerate() {
            derive.apply(x, i as u64);
        }
        println!(
            "{}: {} fixes, {} malformed rows skipped",
            f.display(),
            fixes.len(),
            bad
        );
        all.push((f.clone(), fixes, bad));
    }
    let mut rc = RecorderConfig::new(a.out.parent().unwrap_or(Path::new(".")));
    rc.single_file = Some(a.out.clone());
    let meta = BTreeMap::from([
        (
            "software".to_string(),
            format!("roadlog {}", crate::VERSION),
        ),
        ("mode".to_string(), "import".to_string()),
        (
            "sources".to_string(),
            a.files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join("\n"),
        ),
    ]);
    let (mut rec, _) = Recorder::start(rc, meta)?;
    let mut n = 0;
    for (path, fixes, bad) in all {
        let mut last = 0;
        for f in fixes {
            let t = f.utc_ns.unwrap_or(last);
            last = t;
            rec.write(&Envelope {
                t_mono_ns: t,
                log_time_ns: t,
                source_time_ns: f.utc_ns,
                payload: Payload::Gnss(f),
            });
            n += 1;
        }
        rec.write(&Envelope {
            t_mono_ns: last,
            log_time_ns: last,
            source_time_ns: None,
            payload: Payload::Event(Notice {
                component: "import".into(),
                kind: "imported".into(),
                detail: format!("{}: {bad} malformed rows skipped", path.display()),
            }),
        });
    }
    let files = rec.close();
    let Some(out) = files.first() else {
        bail!("{}: the output could not be written", a.out.display());
    };
    println!("wrote {n} fixes to {}", out.display());
    Ok(0)
}
