//! `roadlog export FILE.mcap... --format vbo --out F.vbo`: the recorded GNSS fixes as a
//! Racelogic `.vbo` file that VBOX tools open.

use crate::core::decode::vbo;
use crate::core::event::Payload;
use crate::sources::replay::Replay;
use anyhow::{Context, bail};
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ExportFormat {
    Vbo,
}

#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    #[arg(long, value_enum)]
    pub format: ExportFormat,
    #[arg(long)]
    pub out: PathBuf,
}

pub fn run(a: ExportArgs) -> anyhow::Result<u8> {
    let mut replay = Replay::open(&a.files)?;
    let mut fixes = vec![];
    let mut first = None;
    for r in replay.by_ref() {
        if let Some(env) = r.envelope()
            && let Payload::Gnss(f) = env.payload
        {
            first.get_or_insert(env.log_time_ns);
            fixes.push(f);
        }
    }
    for (f, why) in &replay.report.unfinished {
        eprintln!(
            "roadlog: warning: {}: {why}; exported what could be read",
            f.display()
        );
    }
    if fixes.is_empty() {
        bail!("no GNSS fixes (/gnss/fields) in the input");
    }
    match a.format {
        ExportFormat::Vbo => {
            let text = vbo::write(&fixes, first.unwrap_or(0));
            std::fs::write(&a.out, text)
                .with_context(|| format!("{}: cannot write", a.out.display()))?;
        }
    }
    println!("wrote {} fixes to {}", fixes.len(), a.out.display());
    Ok(0)
}
