//! `roadlog run --config FILE`: the daemon (`runtime::daemon` starts its parts from the
//! checked config; this joins them, with the uploader, and says how the run ended).

use crate::config::checked::Purpose;
use crate::core::decode::dbc::DbcDecoder;
use crate::os::clock;
use crate::os::shutdown::Signals;
use crate::runtime::daemon::{
    live_settings, pipeline_options, start_mqtt, start_recorder, start_sources,
};
use crate::runtime::pipeline::{Input, Pipeline};
use crate::sinks::live::session_info;
use anyhow::Context;
use std::path::PathBuf;
use std::sync::atomic::Ordering;

#[derive(Debug, clap::Args)]
pub struct RunArgs {
    /// The daemon's configuration file.
    #[arg(long, short)]
    pub config: PathBuf,
    /// Do not print the live line.
    #[arg(long)]
    pub quiet: bool,
    /// Serve the live view on HOST:PORT (overrides `[live] bind`; port 0 picks one).
    #[arg(long, value_name = "HOST:PORT")]
    pub live: Option<String>,
}

pub fn run(a: RunArgs) -> anyhow::Result<u8> {
    // The one config check (`check-config` makes the same): every problem at once.
    let checked = crate::config::checked::load(&a.config, Purpose::Run)?;
    let crate::config::checked::Checked {
        cfg, named, text, ..
    } = checked;
    let crate::config::named_files::NamedFiles {
        dbc,
        live_tls,
        live_token,
        mqtt,
        upload_credentials,
    } = named;
    let live = live_settings(&cfg, a.live.as_deref(), live_tls, live_token)
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.config.display()))?;
    let mut dbc_ids = dbc.as_ref().map(|d| d.message_ids());
    if cfg.can.as_ref().is_some_and(|c| c.vbox)
        && let Ok(v) = DbcDecoder::from_text(crate::core::decode::vbox_can::VBOX_CAN_DBC)
    {
        dbc_ids.get_or_insert_with(Vec::new).extend(v.message_ids());
    }
    let signals = Signals::install().context("cannot install signal handlers")?;
    let vbox_dbc = cfg
        .can
        .as_ref()
        .filter(|c| c.vbox)
        .and_then(|_| DbcDecoder::from_text(crate::core::decode::vbox_can::VBOX_CAN_DBC).ok());
    let units = crate::storage::metadata::can_units_entry(dbc.iter().chain(vbox_dbc.iter()));
    let recorder = start_recorder(&cfg, &text, units)?;
    let info = session_info(
        "run",
        recorder.as_ref().map(|r| r.session()),
        cfg.recorder.as_ref().map(|r| r.dir.as_path()),
    );
    let mut opts = pipeline_options(&cfg, !a.quiet, dbc, info, live);
    opts.forward = start_mqtt(&cfg, recorder.as_ref().map(|r| r.session()), &mqtt)?;
    let pipeline = Pipeline::new(clock::sample(), opts, recorder);
    let (tx, rx) = crossbeam_channel::bounded::<Input>(16_384);
    let threads = start_sources(&cfg, dbc_ids, &tx, &signals, pipeline.watched())?;
    let uploader = start_uploader(&cfg, upload_credentials, &tx)?;
    drop(tx);
    let summary = pipeline.run(rx, &signals);
    signals.stop.store(true, Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    // The files are closed: the uploader takes the last ones before the box powers off.
    #[cfg(feature = "upload")]
    let upload_failed = uploader.is_some_and(|u| !u.finish());
    #[cfg(not(feature = "upload"))]
    let upload_failed = uploader.is_some_and(|never| match never {});
    tracing::info!(
        "stopped: {} events, {} file(s) closed",
        summary.envelopes,
        summary.files.len()
    );
    if summary.recorder_files_lost > 0 || summary.recorder_dropped > 0 {
        eprintln!(
            "roadlog: {} message(s) could not be recorded, {} file(s) were deleted while recording (see /roadlog/events)",
            summary.recorder_dropped, summary.recorder_files_lost
        );
        return Ok(super::EXIT_LOSSY);
    }
    if upload_failed {
        eprintln!("roadlog: the upload thread failed (see /roadlog/events); restart the daemon");
        return Ok(1);
    }
    Ok(0)
}

/// The upload thread `[upload]` asks for (with a `[recorder]` to take files from; the config
/// check warned without one).
#[cfg(feature = "upload")]
fn start_uploader(
    cfg: &crate::config::Config,
    credentials: Option<crate::config::credentials::Credentials>,
    tx: &crossbeam_channel::Sender<Input>,
) -> anyhow::Result<Option<crate::upload::daemon::DaemonUploader>> {
    let (Some(u), Some(r)) = (&cfg.upload, &cfg.recorder) else {
        return Ok(None);
    };
    #[cfg(feature = "lake")]
    let hook = crate::lake::index::lake_hook_for(u);
    #[cfg(not(feature = "lake"))]
    let hook = None;
    Ok(Some(crate::upload::daemon::DaemonUploader::spawn(
        u,
        credentials.context("the upload key pair was not read")?,
        r.dir.clone(),
        tx.clone(),
        hook,
    )?))
}

/// Without the `upload` feature, `[upload]` is refused (the config check says so first).
#[cfg(not(feature = "upload"))]
fn start_uploader(
    cfg: &crate::config::Config,
    _credentials: Option<crate::config::credentials::Credentials>,
    _tx: &crossbeam_channel::Sender<Input>,
) -> anyhow::Result<Option<std::convert::Infallible>> {
    anyhow::ensure!(
        cfg.upload.is_none(),
        "{}",
        crate::config::not_built("[upload]", "upload")
    );
    Ok(None)
}
