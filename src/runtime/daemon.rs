//! What `roadlog run` starts from a checked config: the recorder, the MQTT publisher, the
//! live view's settings, the pipeline's options and one thread per source plus the clock
//! thread. The command only joins them (and the uploader) and reports how the run ended.

use crate::config::Config;
use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::vbox3i::VboxOptions;
use crate::core::stream::StreamOptions;
use crate::os::clock;
use crate::os::shutdown::Signals;
use crate::runtime::pipeline::{Input, PipelineOptions};
use crate::sinks::live::{LiveSettings, LiveSink};
use crate::sinks::mcap::{Recorder, RecorderConfig};
use crate::sources::can::CanSource;
use crate::sources::serial::SerialSource;
use crate::storage::metadata::session_metadata;
use crossbeam_channel::Sender;
use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::thread::JoinHandle;

/// The MQTT publisher `[mqtt]` asks for (none without the section).
#[cfg(feature = "mqtt")]
pub fn start_mqtt(
    cfg: &Config,
    session: Option<u32>,
    files: &crate::config::named_files::MqttFiles,
) -> anyhow::Result<Option<Box<dyn crate::sinks::forward::Forward>>> {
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
    Ok(Some(Box::new(crate::mqtt::MqttSink::start(
        m, vehicle, birth, files,
    )?)))
}

/// Without the `mqtt` feature, `[mqtt]` is refused (the config check says so first).
#[cfg(not(feature = "mqtt"))]
pub fn start_mqtt(
    cfg: &Config,
    _session: Option<u32>,
    _files: &crate::config::named_files::MqttFiles,
) -> anyhow::Result<Option<Box<dyn crate::sinks::forward::Forward>>> {
    anyhow::ensure!(
        cfg.mqtt.is_none(),
        "{}",
        crate::config::not_built("[mqtt]", "mqtt")
    );
    Ok(None)
}

/// The recorder `[recorder]` asks for (none without the section).
pub fn start_recorder(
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
pub fn pipeline_options(
    cfg: &Config,
    live_print: bool,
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
        live_print,
        live: LiveSink::start_or_warn(live, info),
        forward: None,
        systemd_notify: true,
        gather_unwatched: Some(crate::runtime::pipeline::GATHER_UNWATCHED),
    }
}

/// The live view `run` serves: `cli_live` (`--live`) over `[live] bind` (none without either), with the
/// TLS set-up and token the config's files hold. An error when it would let anyone who can
/// reach a non-loopback address watch and `[live] allow_anyone` does not say so.
pub fn live_settings(
    cfg: &Config,
    cli_live: Option<&str>,
    tls: Option<crate::sinks::live::LiveTls>,
    token: Option<crate::config::live_access::LiveToken>,
) -> anyhow::Result<Option<LiveSettings>> {
    let l = cfg.live.as_ref();
    let Some(bind) = cli_live
        .map(str::to_string)
        .or_else(|| l.map(|l| l.bind.clone()))
    else {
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
        let flag = if cli_live.is_some() { " (--live)" } else { "" };
        anyhow::bail!("{why}{flag}");
    }
    Ok(Some(s))
}

/// One thread per source (serial GNSS, SocketCAN) and the clock thread, all feeding `tx`.
pub fn start_sources(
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
