//! `roadlog check-config FILE [--for run|upload|analysis]`: what the command would refuse,
//! found before the vehicle leaves, by the very check the command makes
//! (`config::checked`): TOML types, unknown keys and ranges, then what the config names —
//! the DBC (reads, parses, has the mapped signals), the live view's certificate, key, CA and
//! token, the upload key pair, the MQTT password and certificates, the GNSS device, the CAN
//! interfaces and the recording folder (can be made and written). Every problem is printed
//! as `FILE:LINE:COLUMN: message`, warnings (what `run` waits for) as `…: warning: …`; exit
//! code 1 when there is any problem.

use crate::config::checked::{self, Purpose};
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct CheckConfigArgs {
    /// The configuration file to check.
    pub file: PathBuf,
    /// The command the config is for: `run` (the daemon, every file and device it names),
    /// `upload` (an [upload] section and its key pair) or `analysis` (the values alone).
    #[arg(
        long = "for",
        value_enum,
        default_value = "run",
        value_name = "COMMAND"
    )]
    pub purpose: Purpose,
}

/// Every problem of a config file for `purpose` (empty: it is fine), and its warnings.
pub fn check(file: &Path, purpose: Purpose) -> (Vec<String>, Vec<String>) {
    let report = checked::check(file, purpose);
    let errors = match report.result {
        Ok(_) => vec![],
        Err(e) => e.to_string().lines().map(str::to_string).collect(),
    };
    (errors, report.warnings)
}

pub fn run(a: CheckConfigArgs) -> anyhow::Result<u8> {
    let (problems, warnings) = check(&a.file, a.purpose);
    for w in &warnings {
        eprintln!("{w}");
    }
    if problems.is_empty() {
        println!("{}: ok", a.file.display());
        return Ok(0);
    }
    for p in &problems {
        eprintln!("{p}");
    }
    Ok(1)
}
