//! `roadlog analyze FILE.mcap...`: run the analyses over recordings and print the result
//! (readable, or one JSON object with `--json`).
//!
//! The analyses are configured as the recording was: the `analysis_setup` the daemon wrote
//! into each file's metadata, else the built-in vehicle with the demo's signal names.
//! `--vehicle` and `--config` override it. When the files hold the analysis channels the
//! daemon published live and the setup is unchanged, every recomputed message is compared
//! with the recorded one (`replay_check`): live and replay run the same code on the same
//! stream, so they must be equal.

use super::SetupArgs;
use crate::offline::session::warn_skipped;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct AnalyzeArgs {
    /// Recorded MCAP files or folders of them (any recordings, any order: each recording is
    /// analysed as a stream of its own and the results combine), or objects
    /// `s3://BUCKET/KEY.mcap` (read by ranged requests, the summary first, never downloaded
    /// whole).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[command(flatten)]
    pub setup: SetupArgs,
    /// Print one JSON object (keys documented in docs/analyses.md).
    #[arg(long)]
    pub json: bool,
    /// The S3 server of `s3://` recordings.
    #[cfg(feature = "lake")]
    #[command(flatten)]
    pub s3: crate::lake::store::S3Args,
}

pub fn run(mut a: AnalyzeArgs) -> anyhow::Result<u8> {
    a.files = crate::offline::recordings::expand_folders(&a.files)?;
    super::remote_needs_lake(&a.files)?;
    #[cfg(feature = "lake")]
    let opener = if a
        .files
        .iter()
        .any(|f| crate::storage::read::source::is_remote(f))
    {
        crate::lake::ranged::opener(&a.s3)?
    } else {
        crate::storage::read::Opener::local()
    };
    #[cfg(not(feature = "lake"))]
    let opener = crate::storage::read::Opener::local();
    for f in &a.files {
        if !crate::storage::read::source::is_remote(f) && !Path::new(f).is_file() {
            anyhow::bail!(
                "{}",
                crate::storage::regular::not_regular(f)
                    .unwrap_or_else(|| format!("{}: no such file", f.display()))
            );
        }
    }
    let (setup, _) = a.setup.resolve_with(&a.files, &opener)?;
    let r = crate::offline::progress::analyze_with_bar(&a.files, setup, opener)?;
    if a.json {
        let mut v = serde_json::to_value(&r.report)?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert("replay_check".into(), serde_json::to_value(&r.check)?);
            m.insert("vehicle".into(), serde_json::to_value(&r.setup.vehicle)?);
        }
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        print!("{}", crate::offline::analysis_text::text(&r, &a.files));
    }
    warn_skipped(&r.unfinished, "analysed what could be read");
    for n in &r.notes {
        eprintln!("roadlog: warning: {n}");
    }
    Ok(match &r.check {
        _ if !r.unfinished.is_empty() => super::EXIT_LOSSY,
        Some(c) if c.differing > 0 => 4,
        _ => 0,
    })
}
