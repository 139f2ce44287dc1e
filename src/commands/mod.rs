//! Command-line commands. Each returns an exit code: 0 ok, 1 error, 2 usage (clap),
//! 3 finished but some data could not be kept (the `mcap` CLI's convention).

pub mod analyze;
pub mod bench;
pub mod check_config;
pub mod cycle;
pub mod demo;
pub mod export;
#[cfg(feature = "lake")]
pub mod fleet;
pub mod import;
#[cfg(feature = "lake")]
pub mod index;
pub mod inspect;
#[cfg(feature = "lake")]
pub mod lake;
pub mod recover;
#[cfg(feature = "report")]
pub mod report;
pub mod run;
#[cfg(feature = "upload")]
pub mod upload;
pub mod watch;

use std::path::PathBuf;

/// How the analyses are configured when not as recorded.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct SetupArgs {
    /// Vehicle parameters (a TOML file with a [vehicle] table) instead of the recorded ones.
    #[arg(long)]
    pub vehicle: Option<PathBuf>,
    /// A roadlog config file: its [vehicle], [can.signals], [coastdown], [motor] and [battery] are used.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

impl SetupArgs {
    /// The setup these arguments ask for (`None`: as recorded in `files`) and its origin.
    pub fn resolve(
        &self,
        files: &[PathBuf],
    ) -> anyhow::Result<(Option<crate::core::analysis::AnalysisSetup>, String)> {
        self.resolve_with(files, &crate::storage::read::Opener::local())
    }

    /// [`SetupArgs::resolve`] of paths `opener` opens (local files or objects).
    pub fn resolve_with(
        &self,
        files: &[PathBuf],
        opener: &crate::storage::read::Opener,
    ) -> anyhow::Result<(Option<crate::core::analysis::AnalysisSetup>, String)> {
        crate::offline::session::setup_for(
            self.config.as_deref(),
            self.vehicle.as_deref(),
            files,
            opener,
        )
    }
}

/// The feature each command of the whole tool needs, when this build leaves it out.
const LEFT_OUT: &[(&str, &str, bool)] = &[
    ("report", "report", cfg!(feature = "report")),
    ("upload", "upload", cfg!(feature = "upload")),
    ("index", "lake", cfg!(feature = "lake")),
    ("fleet", "lake", cfg!(feature = "lake")),
];

/// A command clap did not know: one of the whole tool's that this build leaves out (exit 2,
/// with the feature to build it with), or a mistyped one.
pub fn not_built(words: &[std::ffi::OsString]) -> u8 {
    let name = words
        .first()
        .map(|w| w.to_string_lossy().into_owned())
        .unwrap_or_default();
    match LEFT_OUT.iter().find(|(c, _, built)| *c == name && !built) {
        Some((_, feature, _)) => eprintln!(
            "roadlog: error: {}",
            crate::config::not_built(&format!("`roadlog {name}`"), feature)
        ),
        None => eprintln!("roadlog: error: unknown command `{name}`; see `roadlog --help`"),
    }
    2
}

/// The feature a remote (`s3://`) input needs when this build leaves it out.
pub fn remote_needs_lake(files: &[PathBuf]) -> anyhow::Result<()> {
    if !cfg!(feature = "lake")
        && let Some(f) = files
            .iter()
            .find(|f| crate::storage::read::source::is_remote(f))
    {
        anyhow::bail!(
            "{}",
            crate::config::not_built(&format!("{}: reading s3:// objects", f.display()), "lake")
        );
    }
    Ok(())
}

/// Exit code: finished, but data was lost.
pub const EXIT_LOSSY: u8 = 3;

/// Parse a duration like `90`, `90s`, `10m`, `1.5h`.
pub fn parse_duration_s(s: &str) -> Result<f64, String> {
    let s = s.trim();
    let (num, mult) = match s.char_indices().last() {
        Some((i, 's')) => (&s[..i], 1.0),
        Some((i, 'm')) => (&s[..i], 60.0),
        Some((i, 'h')) => (&s[..i], 3600.0),
        _ => (s, 1.0),
    };
    match num.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v * mult),
        _ => Err(format!(
            "`{s}` is not a duration; use e.g. 90s, 10m or 1.5h"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations() {
        assert_eq!(parse_duration_s("90"), Ok(90.0));
        assert_eq!(parse_duration_s("10m"), Ok(600.0));
        assert_eq!(parse_duration_s("1.5h"), Ok(5400.0));
        assert!(parse_duration_s("x").is_err());
        assert!(parse_duration_s("-1s").is_err());
    }
}
