//! The pipeline: inputs from every source → decoders → time base → one ordered stream of
//! envelopes → sinks (recorder, live view).
//!
//! It runs on one thread and owns all decoder and time-base state, so the order in which it
//! takes inputs is the stream's order. Sources run on their own threads and feed it through a
//! bounded crossbeam channel: real devices `try_send` and count what they drop, the simulator
//! and replay block (they can wait). While nobody watches live, the daemon's pipeline wakes
//! every [`GATHER_UNWATCHED`] and takes what has gathered (a wake-up per GNSS fix and CAN
//! hand-over cost more than their work, issue 18); a live client brings back a wake-up per
//! input.

use crate::core::event::{Payload, Status};
use crate::core::stream::{Stream, StreamOptions};
use crate::core::time::ClockSample;
use crate::os::clock;
use crate::os::shutdown::Signals;
use crate::runtime::live_print::LivePrinter;
use crate::sinks::mcap::Recorder;
use crossbeam_channel::{Receiver, RecvTimeoutError};
use std::time::Duration;

pub use crate::core::stream::{Input, SourceId};

/// Totals reported at the end of a run.
#[derive(Debug, Default, Clone)]
pub struct RunSummary {
    pub envelopes: u64,
    pub gnss_fixes: u64,
    pub can_frames: u64,
    pub first_mono_ns: Option<u64>,
    pub last_mono_ns: u64,
    pub max_speed_mps: f64,
    pub last_distance_m: f64,
    pub files: Vec<std::path::PathBuf>,
    /// The recorder's own counts at the end: messages written, dropped (no file open),
    /// finished files deleted for the folder quota.
    pub recorder_written: u64,
    pub recorder_dropped: u64,
    pub recorder_deleted: u64,
    /// Files deleted by someone else while being recorded.
    pub recorder_files_lost: u64,
    /// The live server's queue at the end: envelopes queued, dropped because it was full.
    pub live_queued: u64,
    pub live_dropped: u64,
}

/// What the pipeline runs: the stream (decoders, analyses) and the sinks around it.
#[derive(Default)]
pub struct PipelineOptions {
    /// Decoding, time base and analyses (the pure part).
    pub stream: StreamOptions,
    pub live_print: bool,
    /// The live WebSocket server (`None`: off).
    pub live: Option<crate::sinks::live::LiveSink>,
    /// A sink forwarding the stream elsewhere, e.g. summaries, status and events to an MQTT
    /// broker (`None`: off).
    pub forward: Option<Box<dyn crate::sinks::forward::Forward>>,
    /// Tell systemd (`sd_notify`): READY when running, STATUS every 5 s, WATCHDOG pings from
    /// the pipeline loop itself (a stuck pipeline stops them), STOPPING at the end. No-op
    /// outside systemd (no NOTIFY_SOCKET).
    pub systemd_notify: bool,
    /// While no live client watches, let the inputs gather this long between wake-ups
    /// (`None`: wake for each input). Only for sources that pace themselves (real devices, a
    /// paced simulator): a producer that blocks on a full queue would wait out each pause.
    pub gather_unwatched: Option<Duration>,
}

/// sd_notify state of the pipeline.
struct Notifier {
    watchdog_ns: Option<u64>,
    last_ping_ns: u64,
    last_status_ns: u64,
}

pub struct Pipeline {
    stream: Stream,
    recorder: Option<Recorder>,
    live: LivePrinter,
    last_tick_ns: u64,
    live_sink: Option<crate::sinks::live::LiveSink>,
    forward: Option<Box<dyn crate::sinks::forward::Forward>>,
    notifier: Option<Notifier>,
    /// Files the recorder has closed (a summary needs them after the recorder is gone).
    files: Vec<std::path::PathBuf>,
    gather_unwatched: Option<Duration>,
    /// Whether a live client is connected (`None`: no live server, so nobody ever watches).
    watched: Option<crate::sources::Watched>,
}

const TICK_NS: u64 = 50_000_000;

/// The pause between wake-ups while nobody watches live (`PipelineOptions::gather_unwatched`):
/// the housekeeping tick's period, a tenth of the recorder's flush interval, and 400 CAN
/// frames of one full bus in the queue (16 384 inputs deep in `run`).
pub const GATHER_UNWATCHED: Duration = Duration::from_millis(100);

impl Pipeline {
    /// Whether the live view has a client (`None` without a live server): the sources hand
    /// over less often when nobody watches.
    pub fn watched(&self) -> Option<crate::sources::Watched> {
        self.live_sink.as_ref().map(|l| l.watched())
    }

    pub fn new(first: ClockSample, opts: PipelineOptions, recorder: Option<Recorder>) -> Self {
        let signals = opts.stream.analyses.as_ref().map(|a| a.signals.clone());
        let watched = opts.live.as_ref().map(|l| l.watched());
        let mut p = Self {
            stream: Stream::new(first, opts.stream),
            recorder,
            live: LivePrinter::new(opts.live_print).with_signals(signals.as_ref()),
            last_tick_ns: 0,
            live_sink: opts.live,
            forward: opts.forward,
            notifier: opts.systemd_notify.then(|| Notifier {
                watchdog_ns: sd_notify::watchdog_enabled().map(|d| d.as_nanos() as u64),
                last_ping_ns: 0,
                last_status_ns: 0,
            }),
            files: vec![],
            gather_unwatched: opts.gather_unwatched,
            watched,
        };
        p.forward(true);
        p
    }

    /// Hand every envelope the stream has queued to the sinks, in order; `log_events` also
    /// writes the stream's notices to the log (the recorder's own are logged where made).
    fn forward(&mut self, log_events: bool) {
        while let Some(env) = self.stream.pop() {
            if log_events && let Payload::Event(n) = &env.payload {
                if n.kind == "fix_lost" {
                    tracing::warn!("{}: fix lost: {}", n.component, n.detail);
                }
                tracing::info!("{}: {}: {}", n.component, n.kind, n.detail);
            }
            self.live.update(&env);
            if let Some(r) = self.recorder.as_mut() {
                r.write(&env);
            }
            if let Some(l) = &self.live_sink {
                l.send(&env);
            }
            if let Some(m) = self.forward.as_mut() {
                m.send(&env);
            }
            self.stream.give_back(env);
        }
    }

    /// Record what the recorder has to say about itself (rotation, errors, quota).
    fn drain_recorder_notices(&mut self) {
        for _ in 0..8 {
            let Some(r) = self.recorder.as_mut() else {
                return;
            };
            let ns = r.take_notices();
            if ns.is_empty() {
                return;
            }
            let t = self.stream.last_t_mono();
            for n in ns {
                self.stream.stamp(t, None, Payload::Event(n));
            }
            self.forward(false);
        }
    }

    /// Handle one input.
    pub fn handle(&mut self, input: Input) {
        if let Input::Batch(inputs) = input {
            for i in inputs {
                self.handle(i);
            }
            return;
        }
        let clock = match &input {
            Input::Clock(s) => Some(s.mono_ns),
            _ => None,
        };
        self.stream.push(input);
        self.forward(true);
        if let Some(t) = clock {
            self.publish_status(t);
        }
        self.drain_recorder_notices();
    }

    /// The sinks' and the process's status, after the stream's own (queued with each clock
    /// sample and at the end).
    fn publish_status(&mut self, t: u64) {
        let statuses: Vec<Status> = self
            .recorder
            .as_ref()
            .map(|r| r.status(clock::mono_ns()))
            .into_iter()
            .chain(self.live_sink.as_ref().map(|l| l.status()))
            .chain(self.forward.as_ref().map(|m| m.status()))
            .chain(std::iter::once(Status {
                component: "process".into(),
                state: "running".into(),
                counters: crate::os::memory::counters(),
                detail: String::new(),
            }))
            .collect();
        for s in statuses {
            self.stream.stamp(t, None, Payload::Status(s));
        }
        self.forward(true);
    }

    /// Real-time housekeeping: flush timer, live print.
    pub fn tick(&mut self) {
        let now = clock::mono_ns();
        if now.saturating_sub(self.last_tick_ns) < TICK_NS {
            return;
        }
        self.last_tick_ns = now;
        if let Some(r) = self.recorder.as_mut() {
            r.tick(now);
        }
        self.drain_recorder_notices();
        self.live.maybe_print(now);
        self.notify_systemd(now);
    }

    fn notify_systemd(&mut self, now: u64) {
        let Some(n) = self.notifier.as_mut() else {
            return;
        };
        // Ping at half the watchdog period: only this loop pings, so a pipeline that stops
        // making progress (stuck write, deadlock) lets systemd restart it.
        if let Some(w) = n.watchdog_ns
            && now.saturating_sub(n.last_ping_ns) >= w / 2
        {
            n.last_ping_ns = now;
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
        }
        if now.saturating_sub(n.last_status_ns) >= 5_000_000_000 {
            n.last_status_ns = now;
            let file = self
                .recorder
                .as_ref()
                .map(|r| r.status(now).detail)
                .unwrap_or_else(|| "not recording".into());
            let c = self.stream.counts();
            let failed = self.stream.failed_components();
            let failed = if failed.is_empty() {
                String::new()
            } else {
                format!("FAILED: {} (see /roadlog/events); ", failed.join(", "))
            };
            let status = format!(
                "{failed}{} fixes, {} CAN frames; {file}",
                c.gnss_fixes, c.can_frames
            );
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&status)]);
        }
    }

    /// Start a new file (SIGHUP).
    pub fn rotate(&mut self, reason: &str) {
        if let Some(r) = self.recorder.as_mut() {
            r.rotate(reason);
        }
        self.drain_recorder_notices();
    }

    /// Run until every source has hung up or a stop is requested; then close the files.
    pub fn run(mut self, rx: Receiver<Input>, signals: &Signals) -> RunSummary {
        if self.notifier.is_some() {
            let _ = sd_notify::notify(&[
                sd_notify::NotifyState::Ready,
                sd_notify::NotifyState::Status("running"),
            ]);
        }
        loop {
            if signals.stop_requested() {
                tracing::info!("stop requested; closing files");
                // What the sources already queued is data: record it before closing.
                for i in rx.try_iter() {
                    self.handle(i);
                }
                break;
            }
            if signals.take_hup() {
                self.rotate("SIGHUP");
            }
            let woke = std::time::Instant::now();
            match rx.recv_timeout(Duration::from_millis(20)) {
                Ok(i) => {
                    self.handle(i);
                    // Take whatever is already queued before housekeeping.
                    for i in rx.try_iter().take(256) {
                        self.handle(i);
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            self.tick();
            if let Some(pause) = self.pause(rx.is_empty()) {
                std::thread::sleep(pause.saturating_sub(woke.elapsed()));
            }
        }
        self.finish()
    }

    /// How long to let the inputs gather before the next wake-up, once the queue is empty:
    /// only while nobody watches live. A sleeping receiver costs the senders nothing (a send
    /// wakes only a receiver blocked in `recv`), and the 100 ms pauses turn 100–500 wake-ups
    /// a second (one per GNSS fix and CAN hand-over) into ~13 (measured at 8 000 frames/s).
    fn pause(&self, queue_empty: bool) -> Option<Duration> {
        let watched = self.watched.as_ref().is_some_and(|w| w());
        self.gather_unwatched.filter(|_| queue_empty && !watched)
    }

    /// Close the recorder and return the totals.
    pub fn finish(mut self) -> RunSummary {
        if self.notifier.is_some() {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        }
        let t = self.stream.last_t_mono();
        self.stream.finish(t);
        self.forward(true);
        self.publish_status(t);
        self.live.finish();
        let c = self.stream.counts().clone();
        let mut summary = RunSummary {
            envelopes: c.envelopes,
            gnss_fixes: c.gnss_fixes,
            can_frames: c.can_frames,
            first_mono_ns: c.first_mono_ns,
            last_mono_ns: c.last_mono_ns,
            max_speed_mps: c.max_speed_mps,
            last_distance_m: c.last_distance_m,
            ..Default::default()
        };
        if let Some(r) = self.recorder.take() {
            let rc = r.counts();
            summary.recorder_written = rc.messages;
            summary.recorder_dropped = rc.dropped;
            summary.recorder_deleted = rc.deleted_for_quota;
            summary.recorder_files_lost = rc.files_lost;
            self.files = r.close();
        }
        summary.files = std::mem::take(&mut self.files);
        if let Some(mut m) = self.forward.take() {
            m.stop();
        }
        if let Some(mut l) = self.live_sink.take() {
            l.stop();
            let lc = l.counts();
            summary.live_queued = lc.queued;
            summary.live_dropped = lc.dropped;
        }
        summary
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pipeline(gather: Option<Duration>) -> Pipeline {
        let first = ClockSample {
            mono_ns: 1,
            wall_ns: 1_765_800_000_000_000_000,
        };
        let opts = PipelineOptions {
            gather_unwatched: gather,
            ..Default::default()
        };
        Pipeline::new(first, opts, None)
    }

    #[test]
    fn it_pauses_only_unwatched_with_an_empty_queue_when_asked_to() {
        let mut p = pipeline(Some(GATHER_UNWATCHED));
        assert_eq!(p.pause(true), Some(GATHER_UNWATCHED), "no live server");
        assert_eq!(p.pause(false), None, "inputs still queued");
        let client = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let c = client.clone();
        p.watched = Some(std::sync::Arc::new(move || {
            c.load(std::sync::atomic::Ordering::Relaxed)
        }));
        assert_eq!(p.pause(true), Some(GATHER_UNWATCHED), "a server, no client");
        client.store(true, std::sync::atomic::Ordering::Relaxed);
        assert_eq!(p.pause(true), None, "a client watches: a wake-up per input");
        assert_eq!(
            pipeline(None).pause(true),
            None,
            "a producer that does not pace itself"
        );
    }
}
