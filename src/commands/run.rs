//! `roadlog run --config FILE`: the daemon.

use crate::config::Config;
use crate::config::checked::Purpose;
use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::vbox3i::VboxOptions;
use crate::core::stream::StreamOptions;
use crate::os::clock;
use crate::os::shutdown::Signals;
use crate::runtime::pipeline::{Input, Pipeline, PipelineOptions};
use crate::sinks::live::{LiveSettings, LiveSink, session_info};
use crate::sinks::mcap::{Recorder, RecorderConfig};
use crate::sources::can::CanSource;
use crate::sources::serial::SerialSource;
use crate::storage::metadata::session_metadata;
use crate::upload::daemon::DaemonUploader;
use anyhow::Context;
use crossbeam_channel::Sender;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;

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
    let live = live_settings(&cfg, &a, live_tls, live_token)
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
    let mut opts = pipeline_options(&cfg, &a, dbc, info, live);
    opts.mqtt = start_mqtt(&cfg, recorder.as_ref().map(|r| r.session()), &mqtt)?;
    let pipeline = Pipeline::new(clock::sample(), opts, recorder);
    let (tx, rx) = crossbeam_channel::bounded::<Input>(16_384);
    let threads = start_sources(&cfg, dbc_ids, &tx, &signals, pipeline.watched())?;
    let uploader = match (&cfg.upload, &cfg.recorder) {
        (Some(u), Some(r)) => Some(DaemonUploader::spawn(
            u,
            upload_credentials.context("the upload key pair was not read")?,
            r.dir.clone(),
            tx.clone(),
            crate::lake::index::lake_hook_for(u),
        )?),
        (Some(_), None) => None, // the config check warned
        _ => None,
    };
    drop(tx);
    let summary = pipeline.run(rx, &signals);
    signals.stop.store(true, Ordering::Relaxed);
    for t in threads {
        let _ = t.join();
    }
    // The files are closed: the uploader takes the last ones before the box powers off.
    let upload_failed = uploader.is_some_and(|u| !u.finish());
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

/// The MQTT publisher `[mqtt]` asks for (none without the section).
fn start_mqtt(
    cfg: &Config,
    session: Option<u32>,
    files: &crate::config::named_files::MqttFiles,
) -> anyhow::Result<Option<crate::mqtt::MqttSink>> {
    let Some(m) = &cfg.mqtt else {
        return Ok(None);
    };
    let vehicle = m
        .vehicle(cfg.upload.as_ref())
        .ok_or_else(|| anyhow::anyhow!("[mqtt] needs vehicle_id"))?;
    let birth = crate::mqtt::Birth {
        session,
        mode: "run".into(),
    };
    Ok(Some(crate::mqtt::MqttSink::start(
        m, vehicle, birth, files,
    )?))
}

/// The DBC `[can] dbc` names (read by `config::named_files`), with every `[can.signals]`
/// entry in it.
/// The recorder `[recorder]` asks for (none without the section).
fn start_recorder(
    cfg: &Config,
    config_text: &str,
    can_units: Option<(String, String)>,
) -> anyhow::Result<Option<Recorder>> {
    let Some(r) = &cfg.recorder else {
        tracing::warn!("no [recorder] section: nothing will be recorded");
        return Ok(None);
    };
    let mut rc = RecorderConfig::new(&r.dir);
    rc.prefix = r.prefix.clone();
    rc.flush_interval_ns = (r.flush_interval_s * 1e9) as u64;
    rc.max_file_bytes = r.max_file_mb.map(|m| (m * 1e6) as u64);
    rc.max_total_bytes = r.max_total_gb.map(|g| (g * 1e9) as u64);
    rc.max_file_duration_ns = r.max_file_minutes.map(|m| (m * 60e9) as u64);
    rc.uploading = cfg.upload.is_some();
    let mut meta = session_metadata(
        config_text,
        &cfg.analysis_setup(),
        true,
        "run",
        crate::os::new_recording_id(),
    );
    meta.extend(can_units);
    Ok(Some(Recorder::start(rc, meta)?.0))
}

/// Decoding, analyses, live line, live server and systemd notification as configured.
fn pipeline_options(
    cfg: &Config,
    a: &RunArgs,
    dbc: Option<DbcDecoder>,
    info: BTreeMap<String, String>,
    live: Option<LiveSettings>,
) -> PipelineOptions {
    let gnss = cfg.gnss.as_ref();
    let vbox = VboxOptions {
        accel_0x100_longitudinal: gnss
            .is_none_or(|g| g.accel_0x100 == crate::config::AccelOrder::Longitudinal),
    };
    PipelineOptions {
        stream: StreamOptions {
            gnss_sources: 1,
            gnss_protocol: gnss.map(|g| g.protocol).unwrap_or_default(),
            gnss_date_noon_ns: gnss
                .and_then(|g| g.date.as_deref())
                .and_then(crate::core::time::parse_date_noon),
            vbox,
            dbc,
            vbox_can: cfg.can.as_ref().is_some_and(|c| c.vbox),
            record_unknown_can: cfg.can.as_ref().is_none_or(|c| c.record_all),
            analyses: Some(cfg.analysis_setup()),
        },
        live_print: !a.quiet,
        live: LiveSink::start_or_warn(live, info),
        mqtt: None,
        systemd_notify: true,
        gather_unwatched: Some(crate::runtime::pipeline::GATHER_UNWATCHED),
    }
}

/// The live view `run` serves: `--live` over `[live] bind` (none without either), with the
/// TLS set-up and token the config's files hold. An error when it would let anyone who can
/// reach a non-loopback address watch and `[live] allow_anyone` does not say so.
fn live_settings(
    cfg: &Config,
    a: &RunArgs,
    tls: Option<crate::sinks::live::LiveTls>,
    token: Option<crate::config::live_access::LiveToken>,
) -> anyhow::Result<Option<LiveSettings>> {
    let l = cfg.live.as_ref();
    let Some(bind) = a.live.clone().or_else(|| l.map(|l| l.bind.clone())) else {
        return Ok(None);
    };
    let mut s = LiveSettings::plain(&bind);
    if let Some(l) = l {
        s.backlog = l.backlog;
        s.max_clients = l.max_clients;
        s.client_certs = l.client_ca.is_some();
        s.allow_anyone = l.allow_anyone;
    }
    s.tls = tls;
    s.token = token;
    if let Ok(addr) = bind.parse()
        && let Some(why) = crate::config::live_access::open_to_anyone(
            addr,
            s.token.is_some(),
            s.client_certs,
            s.allow_anyone,
        )
    {
        let flag = if a.live.is_some() { " (--live)" } else { "" };
        anyhow::bail!("{why}{flag}");
    }
    Ok(Some(s))
}

/// One thread per source (serial GNSS, SocketCAN) and the clock thread, all feeding `tx`.
fn start_sources(
    cfg: &Config,
    dbc_ids: Option<Vec<(u32, bool)>>,
    tx: &Sender<Input>,
    signals: &Signals,
    watched: Option<crate::sources::Watched>,
) -> anyhow::Result<Vec<JoinHandle<()>>> {
    let mut threads = vec![];
    let spawn = |name: &str, f: Box<dyn FnOnce() + Send>| {
        std::thread::Builder::new().name(name.into()).spawn(f)
    };
    if let Some(g) = cfg.gnss.clone() {
        let src = SerialSource {
            path: g.device,
            baud: g.baud,
            source: 0,
            ublox: g.ublox,
        };
        let (tx, stop) = (tx.clone(), signals.stop.clone());
        threads.push(spawn("serial", Box::new(move || src.run(tx, stop)))?);
    }
    if let Some(c) = cfg.can.clone() {
        for name in c.interface.names() {
            let src = CanSource {
                interface: name.to_string(),
                filters: match (&dbc_ids, c.record_all) {
                    (Some(ids), false) => Some(ids.clone()),
                    _ => None,
                },
                watched: watched.clone(),
            };
            let (tx, stop) = (tx.clone(), signals.stop.clone());
            threads.push(spawn("can", Box::new(move || src.run(tx, stop)))?);
        }
    }
    let (tx, stop) = (tx.clone(), signals.stop.clone());
    let clock_thread = move || {
        while !stop.load(Ordering::Relaxed) {
            clock::sleep_unless(std::time::Duration::from_secs(1), &stop);
            if tx.send(Input::Clock(clock::sample())).is_err() {
                return;
            }
        }
    };
    threads.push(spawn("clock", Box::new(clock_thread))?);
    Ok(threads)
}
