//! The pipeline: inputs from every source → decoders → time base → one ordered stream of
//! envelopes → sinks (recorder, live view).
//!
//! It runs on one thread and owns all decoder and time-base state, so the order in which it
//! takes inputs is the stream's order. Sources run on their own threads and feed it through a
//! bounded crossbeam channel: real devices `try_send` and count what they drop, the simulator
//! and replay block (they can wait).

use crate::core::analysis::Analyses;
use crate::core::decode::dbc::DbcDecoder;
use crate::core::decode::gnss::{GnssStream, Protocol};
use crate::core::decode::vbox_can::{VBOX_CAN_DBC, VboxCanAssembler};
use crate::core::decode::vbox3i::{VboxFrame, VboxOptions};
use crate::core::derive::Derive;
use crate::core::event::*;
use crate::core::fix_watch::{FixChange, FixWatch};
use crate::core::time::{ClockSample, TimeBase, resolve_following, resolve_time_of_day};
use crate::runtime::clock;
use crate::runtime::live_print::LivePrinter;
use crate::runtime::shutdown::Signals;
use crate::sinks::mcap::Recorder;
use crossbeam_channel::{Receiver, RecvTimeoutError};
use std::collections::BTreeMap;
use std::time::Duration;

/// Index of a byte-stream source (GNSS receiver).
pub type SourceId = usize;

/// What sources send to the pipeline.
#[derive(Debug, Clone)]
pub enum Input {
    /// Bytes read from a serial GNSS source, stamped when the read returned.
    Bytes {
        source: SourceId,
        t_mono_ns: u64,
        data: Vec<u8>,
    },
    /// A CAN frame with its receive time on the monotonic base and, when known, the kernel's
    /// own (realtime) timestamp.
    Can {
        t_mono_ns: u64,
        kernel_ns: Option<u64>,
        frame: CanFrame,
    },
    /// A clock sample (the runtime's clock thread, or the simulator's virtual clock).
    Clock(ClockSample),
    /// A source-level occurrence (gap, reopen, ...); `reset` drops that source's partial frame.
    Notice {
        t_mono_ns: u64,
        notice: Notice,
        reset: Option<SourceId>,
    },
    /// A source's own counters, published on the status channel.
    Status { t_mono_ns: u64, status: Status },
}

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

pub struct PipelineOptions {
    pub gnss_sources: usize,
    pub gnss_protocol: Protocol,
    /// A UTC date (ns at noon) for receivers that send only a time of day; `None`: the
    /// time base's estimate (host clock, then GNSS).
    pub gnss_date_noon_ns: Option<u64>,
    pub vbox: VboxOptions,
    pub dbc: Option<DbcDecoder>,
    /// Decode VBOX 3i CAN output (0x301–0x309, 0x32B) into GNSS fixes.
    pub vbox_can: bool,
    pub record_unknown_can: bool,
    pub live_print: bool,
    /// Run the analyses live and publish their results (`None`: off).
    pub analyses: Option<crate::core::analysis::AnalysisSetup>,
    /// The live WebSocket server (`None`: off).
    pub live: Option<crate::sinks::live::LiveSink>,
    /// Tell systemd (`sd_notify`): READY when running, STATUS every 5 s, WATCHDOG pings from
    /// the pipeline loop itself (a stuck pipeline stops them), STOPPING at the end. No-op
    /// outside systemd (no NOTIFY_SOCKET).
    pub systemd_notify: bool,
}

impl Default for PipelineOptions {
    /// One GNSS source of autodetected protocol, no DBC, unknown CAN IDs recorded, nothing
    /// else on (no analyses, live server, live line or systemd notification).
    fn default() -> Self {
        Self {
            gnss_sources: 1,
            gnss_protocol: Protocol::default(),
            gnss_date_noon_ns: None,
            vbox: VboxOptions::default(),
            dbc: None,
            vbox_can: false,
            record_unknown_can: true,
            live_print: false,
            analyses: None,
            live: None,
            systemd_notify: false,
        }
    }
}

/// sd_notify state of the pipeline.
struct Notifier {
    watchdog_ns: Option<u64>,
    last_ping_ns: u64,
    last_status_ns: u64,
}

pub struct Pipeline {
    tb: TimeBase,
    gnss: Vec<GnssStream>,
    derive: Vec<Derive>,
    /// Per GNSS source (and the VBOX on CAN, last): fixes dropped as implausible.
    malformed_fixes: Vec<u64>,
    /// Per GNSS source: the last fix's UTC (a pinned date follows it across midnight).
    last_utc: Vec<Option<u64>>,
    /// Fix acquired/lost/regained per GNSS source (same index as `derive`).
    fix_watch: Vec<FixWatch>,
    gnss_date_noon_ns: Option<u64>,
    dbc: Option<DbcDecoder>,
    vbox_can: Option<(DbcDecoder, VboxCanAssembler)>,
    record_unknown_can: bool,
    recorder: Option<Recorder>,
    live: LivePrinter,
    summary: RunSummary,
    last_t_mono: u64,
    last_tick_ns: u64,
    can_unknown: u64,
    analyses: Option<Analyses>,
    live_sink: Option<crate::sinks::live::LiveSink>,
    notifier: Option<Notifier>,
}

const TICK_NS: u64 = 50_000_000;

impl Pipeline {
    pub fn new(first: ClockSample, opts: PipelineOptions, recorder: Option<Recorder>) -> Self {
        let (tb, anchor) = TimeBase::new(first);
        let mut p = Self {
            tb,
            gnss: (0..opts.gnss_sources.max(1))
                .map(|_| GnssStream::new(opts.gnss_protocol, opts.vbox))
                .collect(),
            // one more for a VBOX on CAN
            derive: vec![Derive::default(); opts.gnss_sources.max(1) + 1],
            malformed_fixes: vec![0; opts.gnss_sources.max(1) + 1],
            last_utc: vec![None; opts.gnss_sources.max(1) + 1],
            fix_watch: vec![FixWatch::default(); opts.gnss_sources.max(1) + 1],
            gnss_date_noon_ns: opts.gnss_date_noon_ns,
            dbc: opts.dbc,
            vbox_can: opts
                .vbox_can
                .then(|| DbcDecoder::from_text(VBOX_CAN_DBC).ok())
                .flatten()
                .map(|d| (d, VboxCanAssembler::default())),
            record_unknown_can: opts.record_unknown_can,
            recorder,
            live: LivePrinter::new(opts.live_print),
            summary: RunSummary::default(),
            last_t_mono: first.mono_ns,
            last_tick_ns: 0,
            can_unknown: 0,
            analyses: opts.analyses.map(|s| Analyses::new(s).without_trace()),
            live_sink: opts.live,
            notifier: opts.systemd_notify.then(|| Notifier {
                watchdog_ns: sd_notify::watchdog_enabled().map(|d| d.as_nanos() as u64),
                last_ping_ns: 0,
                last_status_ns: 0,
            }),
        };
        p.emit(first.mono_ns, None, Payload::Clock(anchor));
        p
    }

    fn emit(&mut self, t_mono_ns: u64, source_time_ns: Option<u64>, payload: Payload) {
        let env = Envelope {
            t_mono_ns,
            log_time_ns: self.tb.to_utc(t_mono_ns),
            source_time_ns,
            payload,
        };
        self.summary.envelopes += 1;
        self.summary.first_mono_ns.get_or_insert(t_mono_ns);
        self.summary.last_mono_ns = self.summary.last_mono_ns.max(t_mono_ns);
        self.last_t_mono = self.last_t_mono.max(t_mono_ns);
        self.live.update(&env);
        if let Some(r) = self.recorder.as_mut() {
            r.write(&env);
        }
        if let Some(l) = &self.live_sink {
            l.send(&env);
        }
        if matches!(env.payload, Payload::Gnss(_) | Payload::CanSignals(_))
            && let Some(a) = self.analyses.as_mut()
        {
            let mut out = vec![];
            a.on_envelope(&env, &mut out);
            for o in out {
                self.emit(t_mono_ns, None, Payload::Analysis(o));
            }
        }
    }

    fn emit_notice(&mut self, t: u64, n: Notice) {
        tracing::info!("{}: {}: {}", n.component, n.kind, n.detail);
        self.emit(t, None, Payload::Event(n));
    }

    fn emit_fix_change(&mut self, source: SourceId, t: u64, c: FixChange) {
        if matches!(c, FixChange::Lost { .. }) {
            tracing::warn!("gnss{source}: fix lost: {}", c.detail());
        }
        self.emit_notice(
            t,
            Notice {
                component: format!("gnss{source}"),
                kind: c.kind().into(),
                detail: c.detail(),
            },
        );
    }

    fn drain_recorder_notices(&mut self) {
        for _ in 0..8 {
            let Some(r) = self.recorder.as_mut() else {
                return;
            };
            let ns = r.take_notices();
            if ns.is_empty() {
                return;
            }
            let t = self.last_t_mono;
            for n in ns {
                self.emit(t, None, Payload::Event(n));
            }
        }
    }

    fn on_time_change(&mut self, delta: i64) {
        if delta != 0
            && let Some(r) = self.recorder.as_mut()
        {
            r.on_time_base_change(delta);
        }
    }

    /// Handle one input.
    pub fn handle(&mut self, input: Input) {
        match input {
            Input::Bytes {
                source,
                t_mono_ns,
                data,
            } => {
                let Some(g) = self.gnss.get_mut(source) else {
                    return;
                };
                g.push(&data);
                while let Some(frame) = self.gnss[source].next_frame() {
                    self.on_gnss_frame(source, t_mono_ns, frame);
                }
            }
            Input::Can {
                t_mono_ns,
                kernel_ns,
                frame,
            } => self.on_can(t_mono_ns, kernel_ns, frame),
            Input::Clock(s) => {
                let a = self.tb.on_system_sample(s);
                let (step, change) = (a.system_step_ns, a.offset_change_ns);
                self.on_time_change(change);
                self.emit(s.mono_ns, Some(a.wall_ns), Payload::Clock(a));
                for i in 0..self.fix_watch.len() {
                    let skipped = self.gnss.get(i).map_or(0, |g| g.skipped_bytes());
                    if let Some(c) = self.fix_watch[i].on_time(s.mono_ns, skipped) {
                        self.emit_fix_change(i, s.mono_ns, c);
                    }
                }
                if step != 0 {
                    self.emit_notice(
                        s.mono_ns,
                        Notice {
                            component: "clock".into(),
                            kind: "system_clock_step".into(),
                            detail: format!("system clock stepped by {:.3} s", step as f64 / 1e9),
                        },
                    );
                }
                self.publish_status(s.mono_ns);
            }
            Input::Notice {
                t_mono_ns,
                notice,
                reset,
            } => {
                if let Some(i) = reset
                    && let Some(g) = self.gnss.get_mut(i)
                {
                    g.reset();
                }
                self.emit_notice(t_mono_ns, notice);
            }
            Input::Status { t_mono_ns, status } => {
                self.emit(t_mono_ns, None, Payload::Status(status))
            }
        }
        self.drain_recorder_notices();
    }

    fn on_gnss_frame(&mut self, source: SourceId, t: u64, frame: VboxFrame) {
        match frame {
            VboxFrame::Fix(fix) if let Some(why) = fix.implausible() => {
                // Counted on the source's status, never recorded or analysed.
                if let Some(n) = self.malformed_fixes.get_mut(source) {
                    *n += 1;
                }
                if self.malformed_fixes.get(source) == Some(&1) {
                    self.emit_notice(
                        t,
                        Notice {
                            component: format!("gnss{source}"),
                            kind: "malformed_fix".into(),
                            detail: format!(
                                "a fix with {why} was dropped (counted as malformed_fixes)"
                            ),
                        },
                    );
                }
            }
            VboxFrame::Fix(mut fix) => {
                let mut source_time = None;
                // NMEA with a date already carries its UTC; a time of day alone gets the date
                // from the time base, or from `[gnss] date` for the first fix and then from
                // the previous fix, moving only across a real midnight.
                let previous = self.last_utc.get(source).copied().flatten();
                let utc = fix.utc_ns.or_else(|| {
                    let tod = fix.time_of_day_s?;
                    match (self.gnss_date_noon_ns, previous) {
                        (Some(_), Some(prev)) => resolve_following(tod, prev),
                        (Some(noon), None) => resolve_time_of_day(tod, noon),
                        (None, _) => resolve_time_of_day(tod, self.tb.to_utc(t)),
                    }
                });
                if let (Some(u), Some(slot)) = (utc, self.last_utc.get_mut(source)) {
                    *slot = Some(u);
                }
                if let Some(utc) = utc {
                    fix.utc_ns = Some(utc);
                    source_time = Some(utc);
                    if let Some(a) = self.tb.on_gnss(t, utc, fix.has_position()) {
                        let change = a.offset_change_ns;
                        self.on_time_change(change);
                        self.emit(t, Some(utc), Payload::Clock(a));
                        self.emit_notice(
                            t,
                            Notice {
                                component: "clock".into(),
                                kind: "anchored_to_gnss".into(),
                                detail: format!("log_time moved by {:.3} s", change as f64 / 1e9),
                            },
                        );
                    }
                }
                if let Some(d) = self.derive.get_mut(source) {
                    d.apply(&mut fix, t);
                }
                self.summary.gnss_fixes += 1;
                if let Some(v) = fix.speed_mps {
                    self.summary.max_speed_mps = self.summary.max_speed_mps.max(v);
                }
                if let Some(d) = fix.distance_m {
                    self.summary.last_distance_m = d;
                }
                let skipped = self.gnss.get(source).map_or(0, |g| g.skipped_bytes());
                let change = self
                    .fix_watch
                    .get_mut(source)
                    .and_then(|w| w.on_frame(t, fix.has_position(), skipped));
                self.emit(t, source_time, Payload::Gnss(*fix));
                if let Some(c) = change {
                    self.emit_fix_change(source, t, c);
                }
            }
            VboxFrame::NewCan { values, .. } => {
                let signals: BTreeMap<std::sync::Arc<str>, f64> = values
                    .into_iter()
                    .map(|(b, v)| (format!("ch{b:02}").into(), v as f64))
                    .collect();
                self.emit(
                    t,
                    None,
                    Payload::CanSignals(CanSignals {
                        message: "VBOX_NEWCAN".into(),
                        id: 0,
                        signals,
                        labels: BTreeMap::new(),
                    }),
                );
            }
        }
    }

    fn on_can(&mut self, t: u64, kernel_ns: Option<u64>, frame: CanFrame) {
        self.summary.can_frames += 1;
        let bytes = Some(&frame.data[..]).filter(|_| !frame.error && !frame.rtr);
        let mut decoded = match (&self.dbc, &bytes) {
            (Some(d), Some(b)) => d.decode(frame.id, frame.extended, b),
            _ => None,
        };
        let mut vbox_fix = None;
        if decoded.is_none()
            && let (Some((d, asm)), Some(b)) = (self.vbox_can.as_mut(), &bytes)
            && let Some(s) = d.decode(frame.id, frame.extended, b)
        {
            vbox_fix = asm.push(&s);
            decoded = Some(s);
        }
        if decoded.is_none() {
            self.can_unknown += 1;
        }
        if decoded.is_some() || self.record_unknown_can {
            self.emit(t, kernel_ns, Payload::CanFrame(frame));
        }
        if let Some(s) = decoded {
            self.emit(t, kernel_ns, Payload::CanSignals(s));
        }
        if let Some(fix) = vbox_fix {
            let can_source = self.derive.len() - 1;
            self.on_gnss_frame(can_source, t, VboxFrame::Fix(Box::new(fix)));
        }
    }

    fn publish_status(&mut self, t: u64) {
        let statuses: Vec<Status> = self
            .gnss
            .iter()
            .enumerate()
            .map(|(i, g)| {
                let mut counters = g.counters();
                counters.insert(
                    "malformed_fixes".into(),
                    self.malformed_fixes.get(i).copied().unwrap_or(0) as f64,
                );
                let w = &self.fix_watch[i];
                counters.insert("fix_losses".into(), w.losses as f64);
                counters.insert("no_fix_s".into(), w.no_fix_ns as f64 / 1e9);
                Status {
                    component: format!("gnss{i}"),
                    state: match g.protocol() {
                        Protocol::Auto => "detecting",
                        Protocol::Vbox3i => "vbox3i",
                        Protocol::Nmea => "nmea",
                    }
                    .into(),
                    counters,
                    detail: if w.is_lost() { "no fix" } else { "" }.into(),
                }
            })
            .chain(std::iter::once(Status {
                component: "can".into(),
                state: "ok".into(),
                counters: BTreeMap::from([
                    ("frames".to_string(), self.summary.can_frames as f64),
                    ("unknown_id".to_string(), self.can_unknown as f64),
                ]),
                detail: String::new(),
            }))
            .chain(self.recorder.as_ref().map(|r| r.status(clock::mono_ns())))
            .chain(self.live_sink.as_ref().map(|l| l.status()))
            .chain(std::iter::once(Status {
                component: "process".into(),
                state: "running".into(),
                counters: crate::runtime::memory::counters(),
                detail: String::new(),
            }))
            .collect();
        for s in statuses {
            self.live.update_status(&s);
            self.emit(t, None, Payload::Status(s));
        }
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
            let status = format!(
                "{} fixes, {} CAN frames; {file}",
                self.summary.gnss_fixes, self.summary.can_frames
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
        }
        self.finish()
    }

    /// Close the recorder and return the totals.
    pub fn finish(mut self) -> RunSummary {
        if self.notifier.is_some() {
            let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
        }
        let t = self.last_t_mono;
        // The epoch in progress of an NMEA stream ends only when the next begins: end it now.
        for i in 0..self.gnss.len() {
            self.gnss[i].flush();
            while let Some(frame) = self.gnss[i].next_frame() {
                self.on_gnss_frame(i, t, frame);
            }
        }
        if let Some(fix) = self.vbox_can.as_mut().and_then(|(_, a)| a.finish()) {
            let can_source = self.derive.len() - 1;
            self.on_gnss_frame(can_source, t, VboxFrame::Fix(Box::new(fix)));
        }
        if let Some(mut a) = self.analyses.take() {
            let mut out = vec![];
            a.finish(&mut out);
            for o in out {
                self.emit(t, None, Payload::Analysis(o));
            }
        }
        self.publish_status(t);
        self.live.finish();
        if let Some(r) = self.recorder.take() {
            let c = r.status(clock::mono_ns()).counters;
            let get = |k: &str| c.get(k).copied().unwrap_or(0.0) as u64;
            self.summary.recorder_written = get("messages");
            self.summary.recorder_dropped = get("dropped");
            self.summary.recorder_deleted = get("deleted_for_quota");
            self.summary.recorder_files_lost = get("files_lost");
            self.summary.files = r.close();
        }
        if let Some(mut l) = self.live_sink.take() {
            l.stop();
            let c = l.status().counters;
            self.summary.live_queued = c.get("queued").copied().unwrap_or(0.0) as u64;
            self.summary.live_dropped = c.get("dropped").copied().unwrap_or(0.0) as u64;
        }
        self.summary
    }
}
