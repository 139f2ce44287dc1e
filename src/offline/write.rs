//! Envelopes made offline (`import`, `cycle build`) written to one new MCAP file through the
//! recorder, with a metadata record saying how they were made and from what.

use crate::core::event::Envelope;
use crate::sinks::mcap::{Recorder, RecorderConfig};
use anyhow::bail;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Write `envs` to the new file `out`; `mode` and `sources` go into its metadata.
pub fn write_mcap(
    out: &Path,
    envs: &[Envelope],
    mode: &str,
    sources: &[PathBuf],
) -> anyhow::Result<PathBuf> {
    let dir = match out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let mut rc = RecorderConfig::new(dir);
    rc.single_file = Some(out.to_path_buf());
    let meta = import_metadata(mode, sources)?;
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

/// The session record of a file made offline. Its recording id is derived from `mode` and
/// the bytes of `sources` (of a source that is not a file, such as a lake, its name): making
/// it again from the same files gives the same recording.
pub fn import_metadata(
    mode: &str,
    sources: &[PathBuf],
) -> anyhow::Result<BTreeMap<String, String>> {
    let mut hashes = vec![];
    for f in sources {
        hashes.push(if f.is_file() {
            crate::storage::identity::sha256_file(f)
                .map_err(|e| anyhow::anyhow!("{}: cannot read ({e})", f.display()))?
        } else {
            format!("not a file: {}", f.display())
        });
    }
    let mut parts: Vec<&[u8]> = vec![mode.as_bytes()];
    parts.extend(hashes.iter().map(|h| h.as_bytes()));
    let id = crate::storage::identity::derived_id(&parts);
    let sources = sources
        .iter()
        .map(|f| f.display().to_string())
        .collect::<Vec<_>>()
        .join("\n");
    Ok(BTreeMap::from([
        (crate::storage::metadata::RECORDING_ID.to_string(), id),
        (
            "software".to_string(),
            format!("roadlog {}", crate::VERSION),
        ),
        ("mode".to_string(), mode.to_string()),
        ("sources".to_string(), sources),
    ]))
}
