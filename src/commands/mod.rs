//! Command-line commands. Each returns an exit code: 0 ok, 1 error, 2 usage (clap),
//! 3 finished but some data could not be kept (the `mcap` CLI's convention).

pub mod analyze;
pub mod bench;
pub mod check_config;
pub mod cycle;
pub mod demo;
pub mod export;
pub mod import;
pub mod inspect;
pub mod recover;
pub mod report;
pub mod run;
pub mod soak;
pub mod watch;

use std::collections::BTreeMap;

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

/// Start the live server when a bind address is given. A failure (port in use, bad address)
/// is reported and the run goes on without it: recording matters more than the live view.
pub fn start_live(
    bind: Option<String>,
    backlog: usize,
    max_clients: usize,
) -> Option<crate::sinks::live::LiveSink> {
    let bind = bind?;
    match crate::sinks::live::LiveSink::start_with(&bind, backlog, max_clients) {
        Ok(l) => {
            // Machine-readable for tests and scripts (port 0 picks a port).
            eprintln!(
                "live view: ws://{} (Foxglove: open connection, Foxglove WebSocket)",
                l.addr
            );
            Some(l)
        }
        Err(e) => {
            tracing::warn!("no live view: {e:#}");
            None
        }
    }
}

/// The metadata record written at the start of each file.
pub fn session_metadata(
    config_toml: &str,
    setup: &crate::core::analysis::AnalysisSetup,
    live_analyses: bool,
    mode: &str,
) -> BTreeMap<String, String> {
    let mut m = crate::config::vehicle_metadata(&setup.vehicle);
    m.insert("live_analyses".into(), live_analyses.to_string());
    // What the live analyses ran with, so `roadlog analyze` can run them the same way.
    m.insert(
        "analysis_setup".into(),
        serde_json::to_string(setup).unwrap_or_default(),
    );
    m.insert("software".into(), format!("roadlog {}", crate::VERSION));
    m.insert(
        "host".into(),
        hostname::get()
            .map(|h| h.to_string_lossy().into_owned())
            .unwrap_or_else(|_| "unknown".into()),
    );
    m.insert("config".into(), config_toml.to_string());
    m.insert("mode".into(), mode.into());
    m.insert(
        "time_base".into(),
        "log_time = CLOCK_BOOTTIME + offset; offset from the system clock until GNSS is trusted; see /roadlog/clock".into(),
    );
    m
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
