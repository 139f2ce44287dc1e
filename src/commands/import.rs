//! `roadlog import FILE... --out X.mcap`: recordings from other tools into one MCAP file
//! (`sources::import` reads and merges them; this writes them with the recorder's format
//! and channels and prints each input's summary).

use crate::core::event::Envelope;
use crate::sinks::mcap::{Recorder, RecorderConfig};
use crate::sources::import::{ImportedFile, Merge, Merged, vbo_channels_entry};
use anyhow::bail;
use std::path::PathBuf;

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
    let mut inputs = vec![];
    for f in &a.files {
        inputs.push(ImportedFile::open(f, noon, dbc.as_ref())?);
    }
    let out_dir = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut rc = RecorderConfig::new(out_dir);
    rc.single_file = Some(a.out.clone());
    let mut merge = Merge::start(inputs)?;
    let mut meta = crate::offline::write::import_metadata("import", &a.files)?;
    meta.extend(crate::storage::metadata::can_units_entry(dbc.iter()));
    meta.extend(vbo_channels_entry(&merge.inputs));
    let (mut rec, _) = Recorder::start(rc, meta)?;
    let mut written = 0u64;
    while let Some(m) = merge.next_merged()? {
        let e: Envelope = match m {
            Merged::Envelope(e) => e,
            Merged::Ended { summary, notice } => {
                println!("{summary}");
                notice
            }
        };
        rec.write(&e);
        written += 1;
    }
    let files = rec.close();
    let Some(out) = files.first() else {
        bail!("{}: the output could not be written", a.out.display());
    };
    let inputs = &merge.inputs;
    if inputs.iter().all(|s| s.is_empty()) {
        let _ = std::fs::remove_file(out);
        bail!(
            "{}: nothing usable ({} malformed rows, sentences or lines); nothing written",
            inputs[0].path().display(),
            inputs[0].malformed()
        );
    }
    println!("wrote {written} events to {}", out.display());
    let mut code = 0;
    for s in inputs.iter().filter(|s| s.is_empty()) {
        eprintln!(
            "roadlog: warning: {}: nothing usable ({} malformed); the others were imported",
            s.path().display(),
            s.malformed()
        );
        code = super::EXIT_LOSSY;
    }
    Ok(code)
}
