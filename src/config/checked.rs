//! The one config check. Every command that reads a config file — `run`, `upload`,
//! `check-config`, and the analyses' `--config`/`--s3-config` — goes through [`check`], so
//! `check-config` says exactly what the command would refuse, and every problem of a file
//! comes in one run: TOML types and unknown keys, ranges (checked on what could be read even
//! when some keys have the wrong type), the files the config names, the devices and the
//! recording folder. The command then takes the checked values (the parsed DBC, the TLS
//! set-up, the token digest, the S3 key pair, the MQTT files), never reading them again.

use super::named_files::{self, Finding, NamedFiles};
use super::problems::{ConfigError, Problem, locate};
use super::{Config, read_config_text};
use std::path::{Path, PathBuf};

pub use super::reading::Purpose;

/// A config that passed: its values, the files it names read and parsed, its text (recorded
/// into every file) and its warnings (`FILE:LINE:COLUMN: warning: …`).
pub struct Checked {
    pub cfg: Config,
    pub named: NamedFiles,
    pub text: String,
    pub warnings: Vec<String>,
}

/// Everything found in a config file: the checked config when there is no problem.
pub struct Report {
    pub result: Result<Checked, ConfigError>,
    pub warnings: Vec<String>,
}

/// Read `file` and check it for `purpose`.
pub fn check(file: &Path, purpose: Purpose) -> Report {
    let text = match read_config_text(file) {
        Ok(t) => t,
        Err(e) => {
            return Report {
                result: Err(e),
                warnings: vec![],
            };
        }
    };
    let (cfg, mut problems) = Config::parse_checked(&text, file);
    let mut warnings = vec![];
    let mut named = NamedFiles::default();
    if let Some(cfg) = &cfg {
        let (files, findings) = named_files::load(cfg, purpose);
        let mut findings = findings;
        if purpose == Purpose::Run {
            findings.extend(super::machine::check(cfg, files.dbc.as_ref()));
        }
        findings.extend(purpose_findings(cfg, purpose));
        named = files;
        for f in findings {
            let (line, column) = locate(&text, f.section, f.key);
            if f.warning {
                let shown = file.display();
                warnings.push(format!("{shown}:{line}:{column}: warning: {}", f.message));
            } else {
                problems.push(Problem {
                    line,
                    column,
                    message: f.message,
                });
            }
        }
    }
    problems.sort_by_key(|p| (p.line, p.column));
    problems.dedup();
    let result = match cfg {
        Some(cfg) if problems.is_empty() => Ok(Checked {
            cfg,
            named,
            text,
            warnings: warnings.clone(),
        }),
        _ => Err(ConfigError {
            file: PathBuf::from(file),
            problems,
        }),
    };
    Report { result, warnings }
}

/// Read and check `file` for `purpose`, its warnings logged when it is taken.
pub fn load(file: &Path, purpose: Purpose) -> Result<Checked, ConfigError> {
    let r = check(file, purpose);
    // Warnings of a config that is taken; a refused one is its error lines alone (the run
    // does not start: `check-config` shows the warnings beside them).
    if r.result.is_ok() {
        for w in &r.warnings {
            tracing::warn!("{w}");
        }
    }
    r.result
}

/// What one purpose needs beyond the values: `upload` needs an `[upload]` section; the daemon
/// uploads only what it records.
fn purpose_findings(cfg: &Config, purpose: Purpose) -> Vec<Finding> {
    let mut out = vec![];
    match purpose {
        Purpose::Upload if cfg.upload.is_none() => out.push(Finding {
            section: "",
            key: "",
            message: "no [upload] section; add endpoint, bucket, vehicle_id and credentials_file"
                .into(),
            warning: false,
        }),
        Purpose::Run if cfg.upload.is_some() && cfg.recorder.is_none() => out.push(Finding {
            section: "upload",
            key: "endpoint",
            message: "[upload] without [recorder]: run records nothing, so uploads nothing \
                      (this config is for `roadlog upload`: check it with --for upload)"
                .into(),
            warning: true,
        }),
        _ => {}
    }
    out
}
