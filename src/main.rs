//! The `roadlog` command line.

use clap::{Parser, Subcommand};
use roadlog::commands;
#[cfg(not(all(feature = "report", feature = "upload", feature = "lake")))]
use std::ffi::OsString;
use std::io::IsTerminal;
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "roadlog",
    version = roadlog::LONG_VERSION,
    about = "Vehicle data logger for electric-powertrain retrofit studies"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// Parsed once per process: the size of its largest variant costs nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// Run the daemon (sources from the config file, recorder, live line).
    #[command(
        after_help = "Reference: docs/commands.md#run (in the source tree and on the project page)"
    )]
    Run(commands::run::RunArgs),
    /// Drive the built-in simulated auto rickshaw through the whole pipeline.
    #[command(
        after_help = "Reference: docs/commands.md#demo (in the source tree and on the project page)"
    )]
    Demo(commands::demo::DemoArgs),
    /// Show channels, counts, time range, gaps and completeness of an MCAP file.
    #[command(
        after_help = "Reference: docs/commands.md#inspect (in the source tree and on the project page)"
    )]
    Inspect(commands::inspect::InspectArgs),
    /// Import recordings (.vbo, raw VBOX 3i serial captures, NMEA logs, candump logs, cycle
    /// CSVs) into one MCAP file.
    #[command(
        after_help = "Reference: docs/commands.md#import (in the source tree and on the project page)"
    )]
    Import(commands::import::ImportArgs),
    /// Export recordings to other tools' formats (.vbo, candump, a cycle CSV for a dyno,
    /// FASTSim's cycle CSV).
    #[command(
        after_help = "Reference: docs/commands.md#export (in the source tree and on the project page)"
    )]
    Export(commands::export::ExportArgs),
    /// The study's figures and tables from recordings: DIR/index.html, SVG/PNG figures, CSV.
    #[cfg(feature = "report")]
    #[command(
        after_help = "Reference: docs/commands.md#report (in the source tree and on the project page)"
    )]
    Report(commands::report::ReportArgs),
    /// Drive cycles: `cycle build` (a representative cycle from recordings' micro-trips),
    /// `cycle stats` (the statistics of a cycle CSV or a recording).
    #[command(
        after_help = "Reference: docs/commands.md#cycle (in the source tree and on the project page)"
    )]
    Cycle(commands::cycle::CycleArgs),
    /// Print benchmark figures (decode throughput beside the peer tools).
    #[command(
        after_help = "Reference: docs/commands.md#bench (in the source tree and on the project page)"
    )]
    Bench(commands::bench::BenchArgs),
    /// Check a config file: types, ranges, and the files, devices and folders it names.
    #[command(
        after_help = "Reference: docs/commands.md#check-config (in the source tree and on the project page)"
    )]
    CheckConfig(commands::check_config::CheckConfigArgs),
    /// Terminal live view of a running daemon (over its Foxglove WebSocket server).
    #[command(
        after_help = "Reference: docs/commands.md#watch (in the source tree and on the project page)"
    )]
    Watch(commands::watch::WatchArgs),
    /// Run the analyses (drive cycle, power, coast-down, dyno, motor) over recordings.
    #[command(
        after_help = "Reference: docs/commands.md#analyze (in the source tree and on the project page)"
    )]
    Analyze(commands::analyze::AnalyzeArgs),
    /// Rebuild a valid MCAP from an unfinished one (exit code 3 if something was lost).
    #[command(
        after_help = "Reference: docs/commands.md#recover (in the source tree and on the project page)"
    )]
    Recover(commands::recover::RecoverArgs),
    /// Upload closed recordings to the `[upload]` bucket, each once, verified (exit code 3
    /// if a file could not be uploaded).
    #[cfg(feature = "upload")]
    #[command(
        after_help = "Reference: docs/commands.md#upload (in the source tree and on the project page)"
    )]
    Upload(commands::upload::UploadArgs),
    /// The lake's derived Parquet tables of recordings (a folder or s3://BUCKET/PREFIX).
    #[cfg(feature = "lake")]
    #[command(
        after_help = "Reference: docs/commands.md#index and docs/fleet-lake.md (in the source tree and on the project page)"
    )]
    Index(commands::index::IndexArgs),
    /// Fleet figures from a lake's derived tables.
    #[cfg(feature = "lake")]
    #[command(
        after_help = "Reference: docs/commands.md#fleet and docs/fleet-lake.md (in the source tree and on the project page)"
    )]
    Fleet(commands::fleet::FleetArgs),
    /// The lake's upkeep: `lake compact` (each day's parts in a few large files),
    /// `lake spark-job` (the same job for Spark).
    #[cfg(feature = "lake")]
    #[command(
        after_help = "Reference: docs/commands.md#lake and docs/fleet-lake.md (in the source tree and on the project page)"
    )]
    Lake(commands::lake::LakeArgs),
    /// A command of the whole tool that this build leaves out (built without its feature).
    #[cfg(not(all(feature = "report", feature = "upload", feature = "lake")))]
    #[command(external_subcommand)]
    NotBuilt(Vec<OsString>),
}

fn init_logging(quiet: bool) {
    use tracing_subscriber::filter::{LevelFilter, Targets};
    use tracing_subscriber::layer::SubscriberExt;
    use tracing_subscriber::util::SubscriberInitExt;
    let tty = std::io::stderr().is_terminal();
    // The Foxglove SDK's own info lines ("Started server on 127.0.0.1:33707", its internal
    // port behind the live gate; "Shutting down") are not for users: warnings only.
    let default = if quiet { "warn" } else { "info,foxglove=warn" };
    // RUST_LOG as `LEVEL,TARGET=LEVEL,…` (`Targets`: the env-filter's regular expressions
    // cost a clean build two crates and the binary 0.8 MB, for span filters nobody sets).
    let parse = |s: &str| s.parse::<Targets>().ok();
    let filter = std::env::var("RUST_LOG")
        .ok()
        .and_then(|s| parse(&s))
        .or_else(|| parse(default))
        .unwrap_or_else(|| Targets::new().with_default(LevelFilter::INFO));
    let layer = tracing_subscriber::fmt::layer()
        .with_writer(roadlog::runtime::live_print::LogWriter)
        .with_ansi(tty)
        .with_target(false);
    let registry = tracing_subscriber::registry().with(filter);
    if tty {
        registry.with(layer).init();
    } else {
        // journald stamps lines itself
        registry.with(layer.without_time()).init();
    }
}

/// Whether the command keeps Rust's SIGPIPE disposition (ignored): the daemon, the demo, the
/// live view and the network commands.
fn keeps_ignoring_sigpipe(c: &Command) -> bool {
    match c {
        Command::Run(_) | Command::Demo(_) | Command::Watch(_) => true,
        #[cfg(feature = "upload")]
        Command::Upload(_) => true,
        #[cfg(feature = "lake")]
        Command::Index(_) | Command::Fleet(_) | Command::Lake(_) => true,
        _ => false,
    }
}

/// mimalloc instead of glibc malloc: see os::memory.
#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn main() -> ExitCode {
    roadlog::os::memory::return_freed_pages_at_once();
    let cli = Cli::parse();
    if !keeps_ignoring_sigpipe(&cli.command) {
        // Offline commands end quietly when their reader goes away (`| head`), like other
        // Unix tools: Rust ignores SIGPIPE, and `println!` then panics on EPIPE. The daemon,
        // the demo and the live view keep ignoring it (a closed pipe must not stop recording),
        // and so does the uploader: a link cut mid-request is an EPIPE on its socket, which
        // must be an error to retry, not a death by SIGPIPE.
        // SAFETY: restoring a signal's default disposition before any thread starts.
        unsafe { libc::signal(libc::SIGPIPE, libc::SIG_DFL) };
    }
    let quiet = matches!(&cli.command, Command::Demo(a) if a.quiet)
        || matches!(&cli.command, Command::Run(a) if a.quiet);
    init_logging(quiet);
    let r = match cli.command {
        Command::Run(a) => commands::run::run(a),
        Command::Demo(a) => commands::demo::run(a),
        Command::Inspect(a) => commands::inspect::run(a),
        Command::Recover(a) => commands::recover::run(a),
        Command::Import(a) => commands::import::run(a),
        Command::Export(a) => commands::export::run(a),
        #[cfg(feature = "report")]
        Command::Report(a) => commands::report::run(a),
        Command::Cycle(a) => commands::cycle::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Analyze(a) => commands::analyze::run(a),
        Command::Watch(a) => commands::watch::run(a),
        Command::CheckConfig(a) => commands::check_config::run(a),
        #[cfg(feature = "upload")]
        Command::Upload(a) => commands::upload::run(a),
        #[cfg(feature = "lake")]
        Command::Index(a) => commands::index::run(a),
        #[cfg(feature = "lake")]
        Command::Fleet(a) => commands::fleet::run(a),
        #[cfg(feature = "lake")]
        Command::Lake(a) => commands::lake::run(a),
        #[cfg(not(all(feature = "report", feature = "upload", feature = "lake")))]
        Command::NotBuilt(words) => Ok(commands::not_built(&words)),
    };
    if std::env::var_os("ROADLOG_PRINT_PEAK_RSS").is_some() {
        // For tests and benchmarks: this process's own peak, which a parent's wait4(2)
        // cannot give (it counts the pages shared before exec).
        let hwm = std::fs::read_to_string("/proc/self/status")
            .ok()
            .and_then(|s| {
                s.lines()
                    .find_map(|l| l.strip_prefix("VmHWM:"))
                    .map(|v| v.trim().trim_end_matches("kB").trim().to_string())
            })
            .unwrap_or_default();
        eprintln!("peak_rss_kib {hwm}");
    }
    match r {
        Ok(code) => ExitCode::from(code),
        Err(e) => {
            eprintln!("roadlog: error: {e:#}");
            ExitCode::from(1)
        }
    }
}

#[cfg(test)]
mod tests {
    use clap::CommandFactory;

    /// Two arguments of one command must not share an id: clap then hands one's value to
    /// the other, and release builds do not check it (`--s3-config` once fed `--config`).
    fn ids_are_unique(c: &clap::Command, path: &str) {
        let mut seen = std::collections::BTreeSet::new();
        for a in c.get_arguments() {
            let id = a.get_id().as_str();
            assert!(seen.insert(id), "{path}: two arguments share the id {id:?}");
        }
        for s in c.get_subcommands() {
            ids_are_unique(s, &format!("{path} {}", s.get_name()));
        }
    }

    #[test]
    fn every_command_line_is_well_formed() {
        ids_are_unique(&super::Cli::command(), "roadlog");
        super::Cli::command().debug_assert();
    }
}
