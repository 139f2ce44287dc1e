//! The pure stream assembly (`roadlog_core::stream`) against the daemon's pipeline: the same
//! raw capture fed through the core alone (no threads, no sinks) gives exactly the envelopes
//! the pipeline records for it, byte for byte, with the same log and source times.

use roadlog::config::BUILTIN_DYNO_DBC;
use roadlog::core::analysis::AnalysisSetup;
use roadlog::core::codec;
use roadlog::core::decode::dbc::DbcDecoder;
use roadlog::core::decode::gnss::Protocol;
use roadlog::core::event::{Envelope, Payload};
use roadlog::core::stream::{Input, Stream, StreamOptions};
use roadlog::core::time::ClockSample;
use roadlog::runtime::pipeline::{Pipeline, PipelineOptions};
use roadlog::sinks::mcap::{Recorder, RecorderConfig};
use roadlog::sources::sim::SimSource;
use roadlog::sources::sim::scenario::SimParams;

/// (topic, log time, publish time, bytes) of one recorded message.
type Row = (String, u64, u64, Vec<u8>);

const START: ClockSample = ClockSample {
    mono_ns: 5_000_000_000,
    wall_ns: 1_765_800_000_000_000_000,
};

/// A raw capture: what the simulated VBOX (serial bytes), dyno (CAN frames) and clock sent
/// during a coast-down and dyno session, in arrival order.
fn capture() -> Vec<Input> {
    let mut params = SimParams::new(Default::default());
    params.drive_cycle = false;
    params.coast_runs = 2;
    let (tx, rx) = crossbeam_channel::unbounded();
    SimSource {
        params,
        start: START,
        speedup: None,
        duration_s: None,
        dbc: DbcDecoder::from_text(BUILTIN_DYNO_DBC).unwrap(),
        repeat: false,
        can_hz: None,
        can_buses: 1,
        progress_every_s: None,
        watched: None,
    }
    .run(tx);
    rx.try_iter().collect()
}

fn options() -> StreamOptions {
    StreamOptions {
        gnss_protocol: Protocol::Vbox3i,
        dbc: Some(DbcDecoder::from_text(BUILTIN_DYNO_DBC).unwrap()),
        analyses: Some(AnalysisSetup {
            signals: roadlog::sources::sim::demo_signal_map(),
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// What the shell adds to the stream: its sinks' and process's status, the recorder's notices.
fn from_the_shell(p: &Payload) -> bool {
    let shell = |c: &str| matches!(c, "recorder" | "live" | "process");
    match p {
        Payload::Status(s) => shell(&s.component),
        Payload::Event(n) => shell(&n.component),
        _ => false,
    }
}

fn rows_of(envs: &[Envelope]) -> Vec<Row> {
    let mut rows = vec![];
    for env in envs {
        for e in codec::encode(env) {
            let publish = env.source_time_ns.unwrap_or(env.log_time_ns);
            rows.push((e.topic.to_string(), env.log_time_ns, publish, e.data));
        }
    }
    rows
}

/// The recorder's rule: within a file a channel's log_time never goes back (a small backward
/// step of the time base, e.g. when it anchors to GNSS, is clamped to the channel's last).
fn clamped_per_channel(mut rows: Vec<Row>) -> Vec<Row> {
    let mut last: std::collections::HashMap<String, u64> = Default::default();
    for r in &mut rows {
        let l = last.entry(r.0.clone()).or_insert(0);
        r.1 = r.1.max(*l);
        *l = r.1;
    }
    rows
}

fn recorded_rows(files: &[std::path::PathBuf]) -> Vec<Row> {
    let mut rows = vec![];
    for f in files {
        let bytes = std::fs::read(f).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            let topic = m.channel.topic.clone();
            let payload = codec::decode(&topic, &m.data);
            if payload.as_ref().is_some_and(from_the_shell) {
                continue;
            }
            rows.push((topic, m.log_time, m.publish_time, m.data.into_owned()));
        }
    }
    rows
}

#[test]
fn the_core_stream_alone_gives_exactly_the_envelopes_the_daemon_records() {
    let inputs = capture();
    assert!(
        inputs.iter().any(|i| match i {
            Input::Batch(b) => b.iter().any(|i| matches!(i, Input::Can { .. })),
            _ => false,
        }),
        "the capture has dyno CAN frames, in batches as a CAN reader hands them over"
    );

    // The core alone: push, pull.
    let mut stream = Stream::new(START, options());
    let mut envs = vec![];
    for i in inputs.clone() {
        stream.push(i);
        envs.extend(std::iter::from_fn(|| stream.pop()));
    }
    stream.finish(stream.last_t_mono());
    envs.extend(std::iter::from_fn(|| stream.pop()));
    let kinds = |f: fn(&Payload) -> bool| envs.iter().filter(|e| f(&e.payload)).count();
    let fixes = kinds(|p| matches!(p, Payload::Gnss(_)));
    assert!(fixes > 30_000, "{fixes} fixes of {} envelopes", envs.len());
    assert!(kinds(|p| matches!(p, Payload::CanSignals(_))) > 1_000);
    assert!(kinds(|p| matches!(p, Payload::Analysis(_))) > 1_000);

    // The daemon's pipeline with its recorder, on the same capture.
    let dir = tempfile::tempdir().unwrap();
    let (rec, _) = Recorder::start(RecorderConfig::new(dir.path()), Default::default()).unwrap();
    let mut p = Pipeline::new(
        START,
        PipelineOptions {
            stream: options(),
            ..Default::default()
        },
        Some(rec),
    );
    for i in inputs {
        p.handle(i);
    }
    let summary = p.finish();
    assert_eq!(summary.files.len(), 1, "{:?}", summary.files);

    let want = clamped_per_channel(rows_of(&envs));
    let got = recorded_rows(&summary.files);
    assert_eq!(
        got.len(),
        want.len(),
        "recorded vs core-alone message count"
    );
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            g == w,
            "message {k} differs: recorded {} @ {} vs core {} @ {}",
            g.0,
            g.1,
            w.0,
            w.1
        );
    }
}
