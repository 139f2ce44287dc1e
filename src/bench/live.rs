//! `roadlog bench live`: live-view latency from source read to a WebSocket client, with 1
//! and 10 clients.

use crate::core::decode::vbox3i::encode_frame;
use crate::core::event::GnssFix;
use crate::sources::sim::SIM_MASK;

/// Latency percentiles of one run: (p50, p99, max) in ms and the message count.
fn percentiles(mut v: Vec<f64>) -> (f64, f64, f64, usize) {
    v.sort_by(f64::total_cmp);
    let at = |q: f64| {
        v.get(((v.len() as f64 - 1.0) * q).round() as usize)
            .copied()
    };
    (
        at(0.5).unwrap_or(f64::NAN),
        at(0.99).unwrap_or(f64::NAN),
        v.last().copied().unwrap_or(f64::NAN),
        v.len(),
    )
}

/// Real-time load (100 Hz VBOX 3i frames + 8 000 CAN frames/s, each stamped when "read")
/// through the whole daemon pipeline — decoders, time base, analyses, MCAP recorder, live
/// server — to `clients` WebSocket clients on loopback. Latency = client receive time − the
/// message's log time (the read instant on the time base, which here follows the system
/// clock).
fn bench_live_once(clients: usize, seconds: f64) -> anyhow::Result<Vec<f64>> {
    use crate::config::BUILTIN_DYNO_DBC;
    use crate::core::decode::dbc::{DbcDecoder, encode};
    use crate::core::event::CanFrame;
    use crate::os::clock;
    use crate::runtime::pipeline::{Input, Pipeline, PipelineOptions};
    use crate::runtime::ws_client::{self, Flow};
    use std::sync::{Arc, Mutex};
    let dir = std::env::temp_dir().join(format!(
        "roadlog-bench-live-{}-{clients}",
        std::process::id()
    ));
    let _ = std::fs::remove_dir_all(&dir);
    let dbc = DbcDecoder::from_text(BUILTIN_DYNO_DBC)?;
    let mut rc = crate::sinks::mcap::RecorderConfig::new(&dir);
    rc.prefix = "bench".into();
    let (recorder, _) = crate::sinks::mcap::Recorder::start(rc, Default::default())?;
    let live = crate::sinks::live::LiveSink::start("127.0.0.1:0", 1024)?;
    let url = format!("ws://{}", live.addr);
    let pipeline = Pipeline::new(
        clock::sample(),
        PipelineOptions {
            stream: crate::core::stream::StreamOptions {
                gnss_protocol: crate::core::decode::gnss::Protocol::Vbox3i,
                dbc: Some(dbc.clone()),
                analyses: Some(crate::core::analysis::AnalysisSetup {
                    signals: crate::sources::sim::demo_signal_map(),
                    ..Default::default()
                }),
                ..Default::default()
            },
            live: Some(live),
            // As the daemon runs: the pauses stop while a client watches.
            gather_unwatched: Some(crate::runtime::pipeline::GATHER_UNWATCHED),
            ..Default::default()
        },
        Some(recorder),
    );
    let lat: Arc<Mutex<Vec<f64>>> = Arc::new(Mutex::new(vec![]));
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?;
    let mut tasks = vec![];
    for _ in 0..clients {
        let (url, lat) = (url.clone(), lat.clone());
        tasks.push(rt.spawn(async move {
            let _ = ws_client::run(
                &url,
                |t| t == "/can/raw" || t == "/gnss/fix",
                |m| {
                    let now = clock::wall_ns();
                    if let Ok(mut v) = lat.lock() {
                        v.push(now.saturating_sub(m.log_time_ns) as f64 / 1e6);
                    }
                    Flow::Continue
                },
            )
            .await;
        }));
    }
    let (tx, rx) = crossbeam_channel::bounded(65_536);
    let signals = crate::os::shutdown::Signals::install()?;
    let pipe = std::thread::spawn(move || pipeline.run(rx, &signals));
    // Let the clients connect and subscribe.
    std::thread::sleep(std::time::Duration::from_millis(800));
    let torque = dbc.message(0x120, false).cloned();
    let roller = dbc.message(0x121, false).cloned();
    let t0 = clock::mono_ns();
    let mut tick: u64 = 0;
    // The CAN frames go over as the SocketCAN source hands them over on a busy bus: one batch
    // per linger, each frame stamped when it arrived, so the latency includes the wait.
    let linger_ticks = crate::sources::can::LINGER.as_millis().max(1) as u64;
    let mut pending: Vec<Input> = vec![];
    while (clock::mono_ns() - t0) as f64 / 1e9 < seconds {
        // One tick per millisecond: 8 CAN frames; every 10th tick a VBOX frame.
        let due = t0 + tick * 1_000_000;
        let now = clock::mono_ns();
        if due > now {
            clock::sleep_ns(due - now);
        }
        for k in 0..8u64 {
            let m = if k % 2 == 0 { &torque } else { &roller };
            let Some(m) = m else { continue };
            let vals: std::collections::BTreeMap<&str, f64> = m
                .signals
                .iter()
                .map(|s| (&*s.name, (tick % 100) as f64))
                .collect();
            let f = CanFrame::new("can0", m.id, false, &encode(m, &vals));
            pending.push(Input::Can {
                t_mono_ns: clock::mono_ns(),
                kernel_ns: None,
                frame: f,
            });
        }
        if (tick + 1).is_multiple_of(linger_ticks) {
            let _ = tx.try_send(Input::Batch(std::mem::take(&mut pending)));
        }
        if tick.is_multiple_of(10) {
            let wall = clock::wall_ns();
            let fix = GnssFix {
                time_of_day_s: Some((wall % 86_400_000_000_000) as f64 / 1e9),
                // Three satellites: decoded, recorded and analysed, but not trusted to anchor
                // the time base (that needs four), so log time stays on the system clock and
                // latency is measured against the same clock (a VBOX time of day has 10 ms
                // resolution, which would otherwise shift the anchor by up to 10 ms).
                satellites: Some(3),
                latitude_deg: Some(12.97),
                longitude_deg: Some(77.59),
                speed_mps: Some(10.0),
                heading_deg: Some(90.0),
                height_m: Some(900.0),
                ..Default::default()
            };
            let _ = tx.try_send(Input::Bytes {
                source: 0,
                t_mono_ns: clock::mono_ns(),
                data: encode_frame(SIM_MASK, &fix),
            });
        }
        if tick.is_multiple_of(1000) {
            let _ = tx.try_send(Input::Clock(clock::sample()));
        }
        tick += 1;
    }
    drop(tx);
    let summary = pipe
        .join()
        .map_err(|_| anyhow::anyhow!("pipeline thread failed"))?;
    for t in tasks {
        t.abort();
    }
    drop(rt);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = summary;
    let v = lat.lock().map(|v| v.clone()).unwrap_or_default();
    Ok(v)
}

/// Latency percentiles with 1 and 10 clients.
pub fn run() -> anyhow::Result<u8> {
    println!(
        "live-view latency: 100 Hz VBOX 3i + 8 000 CAN frames/s (handed over every {} ms, as the CAN source does) for 10 s, pipeline + analyses + recorder + WebSocket server, loopback",
        crate::sources::can::LINGER.as_millis()
    );
    println!(
        "{:>8} {:>10} {:>9} {:>9} {:>9}",
        "clients", "messages", "p50 ms", "p99 ms", "max ms"
    );
    for clients in [1usize, 10] {
        let v = bench_live_once(clients, 10.0)?;
        let (p50, p99, max, n) = percentiles(v);
        println!("{clients:>8} {n:>10} {p50:>9.3} {p99:>9.3} {max:>9.3}");
    }
    Ok(0)
}
