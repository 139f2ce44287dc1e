//! `roadlog recover FILE.mcap.active`: write the valid `FILE.mcap` beside it.

use crate::storage::recover::{describe, output_path_for, recover_file};
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct RecoverArgs {
    /// The unfinished file (usually NAME.mcap.active).
    pub file: PathBuf,
    /// Where to write (default: NAME.mcap beside it).
    #[arg(long, short)]
    pub output: Option<PathBuf>,
}

pub fn run(a: RecoverArgs) -> anyhow::Result<u8> {
    if let Some(why) = crate::storage::regular::not_regular(&a.file) {
        anyhow::bail!("{why}");
    }
    let out = a.output.unwrap_or_else(|| output_path_for(&a.file));
    if out.exists() {
        anyhow::bail!(
            "{}: already exists; move it away or pass --output",
            out.display()
        );
    }
    let r = recover_file(&a.file, &out)?;
    println!("{}", describe(&r));
    Ok(if r.lossy { super::EXIT_LOSSY } else { 0 })
}
