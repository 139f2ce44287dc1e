//! Stream assembly: inputs from every source → decoders → time base → derive → fix watch →
//! analyses → one ordered queue of envelopes.
//!
//! Push an [`Input`] with its monotonic time ([`Stream::push`]), pull the envelopes it gave
//! ([`Stream::pop`]). No threads, clocks or I/O: the daemon's pipeline
//! (`roadlog::runtime::pipeline`) pulls the same envelopes and hands them to its sinks, so a
//! capture fed through a `Stream` alone gives exactly the envelopes the daemon records for it
//! (tested in the root package). Payloads the shell adds (its sinks' status, recorder
//! notices) are stamped on the same time base with [`Stream::stamp`].

use crate::analysis::{Analyses, AnalysisSetup};
use crate::decode::dbc::{DbcDecoder, SpareSignals};
use crate::decode::frame::GnssFrame;
use crate::decode::gnss::{GnssStream, Protocol};
use crate::decode::vbox_can::{VBOX_CAN_DBC, VboxCanAssembler};
use crate::decode::vbox3i::VboxOptions;
use crate::derive::Derive;
use crate::event::*;
use crate::fix_watch::{FixChange, FixWatch};
use crate::time::{ClockSample, TimeBase, resolve_following, resolve_time_of_day};
use std::collections::{BTreeMap, VecDeque};

/// Index of a byte-stream source (GNSS receiver).
pub type SourceId = usize;

/// What sources send to the stream.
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
    /// Inputs of one source read together (a CAN socket's `recvmmsg`, the simulator's
    /// millisecond of frames), in order: one channel message and one wake-up for all.
    Batch(Vec<Input>),
}

/// How the stream decodes and what it runs.
#[derive(Debug, Clone)]
pub struct StreamOptions {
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
    /// Run the analyses and queue their results (`None`: off).
    pub analyses: Option<AnalysisSetup>,
}

impl Default for StreamOptions {
    /// One GNSS source of autodetected protocol, no DBC, unknown CAN IDs recorded, no analyses.
    fn default() -> Self {
        Self {
            gnss_sources: 1,
            gnss_protocol: Protocol::default(),
            gnss_date_noon_ns: None,
            vbox: VboxOptions::default(),
            dbc: None,
            vbox_can: false,
            record_unknown_can: true,
            analyses: None,
        }
    }
}

/// What the stream has seen so far.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct StreamCounts {
    /// Envelopes queued (the shell's stamped payloads included).
    pub envelopes: u64,
    pub gnss_fixes: u64,
    pub can_frames: u64,
    /// CAN frames no DBC knows.
    pub can_unknown: u64,
    pub first_mono_ns: Option<u64>,
    pub last_mono_ns: u64,
    pub max_speed_mps: f64,
    pub last_distance_m: f64,
}

/// One GNSS source's state and counters.
struct GnssSource {
    decoder: GnssStream,
    derive: Derive,
    /// Fixes dropped as implausible.
    malformed_fixes: u64,
    /// The last fix's UTC (a pinned date follows it across midnight).
    last_utc: Option<u64>,
    fix_watch: FixWatch,
}

impl GnssSource {
    fn new(protocol: Protocol, vbox: VboxOptions) -> Self {
        Self {
            decoder: GnssStream::new(protocol, vbox),
            derive: Derive::default(),
            malformed_fixes: 0,
            last_utc: None,
            fix_watch: FixWatch::default(),
        }
    }
}

/// The pure sequence from inputs to envelopes (see the module doc).
pub struct Stream {
    tb: TimeBase,
    /// The serial GNSS sources, then one for a VBOX on CAN.
    sources: Vec<GnssSource>,
    gnss_date_noon_ns: Option<u64>,
    dbc: Option<DbcDecoder>,
    /// Decoded frames' vectors handed back by the shell ([`Stream::give_back`]).
    spare: SpareSignals,
    vbox_can: Option<(DbcDecoder, VboxCanAssembler)>,
    record_unknown_can: bool,
    analyses: Option<Analyses>,
    counts: StreamCounts,
    last_t_mono: u64,
    queue: VecDeque<Envelope>,
    /// The device sources' latest statuses (`serial0`, `can_socket`: open, waiting, …) and
    /// when each was last queued: re-queued with the clock when a source has not said
    /// anything for a second (a source waiting for its device says so once), so a client
    /// that connects later still learns what the source waits for.
    device_statuses: BTreeMap<String, (u64, Status)>,
}

impl Stream {
    /// A stream whose time base starts from `first`; its anchor is the first envelope queued.
    pub fn new(first: ClockSample, opts: StreamOptions) -> Self {
        let (tb, anchor) = TimeBase::new(first);
        let serial = opts.gnss_sources.max(1);
        let mut s = Self {
            tb,
            sources: (0..serial + 1)
                .map(|_| GnssSource::new(opts.gnss_protocol, opts.vbox))
                .collect(),
            gnss_date_noon_ns: opts.gnss_date_noon_ns,
            dbc: opts.dbc,
            spare: SpareSignals::default(),
            vbox_can: opts
                .vbox_can
                .then(|| DbcDecoder::from_text(VBOX_CAN_DBC).ok())
                .flatten()
                .map(|d| (d, VboxCanAssembler::default())),
            record_unknown_can: opts.record_unknown_can,
            analyses: opts.analyses.map(|s| Analyses::new(s).without_trace()),
            counts: StreamCounts::default(),
            last_t_mono: first.mono_ns,
            queue: VecDeque::new(),
            device_statuses: BTreeMap::new(),
        };
        s.stamp(first.mono_ns, None, Payload::Clock(anchor));
        s
    }

    /// The next envelope, in stream order.
    pub fn pop(&mut self) -> Option<Envelope> {
        self.queue.pop_front()
    }

    /// Hand back an envelope its sinks are done with: a decoded CAN frame's vectors are
    /// refilled by the next frames (no allocation per frame on the daemon's hot path).
    pub fn give_back(&mut self, env: Envelope) {
        if let Payload::CanSignals(s) = env.payload {
            self.spare.give_back(s);
        }
    }

    pub fn counts(&self) -> &StreamCounts {
        &self.counts
    }

    /// The latest monotonic time seen (what the shell stamps its own notices with).
    pub fn last_t_mono(&self) -> u64 {
        self.last_t_mono
    }

    /// Queue a payload at `t_mono_ns` on the stream's time base; GNSS fixes and CAN signals
    /// also go to the analyses, whose results are queued right after.
    pub fn stamp(&mut self, t_mono_ns: u64, source_time_ns: Option<u64>, payload: Payload) {
        let env = Envelope {
            t_mono_ns,
            log_time_ns: self.tb.to_utc(t_mono_ns),
            source_time_ns,
            payload,
        };
        let c = &mut self.counts;
        c.envelopes += 1;
        c.first_mono_ns.get_or_insert(t_mono_ns);
        c.last_mono_ns = c.last_mono_ns.max(t_mono_ns);
        self.last_t_mono = self.last_t_mono.max(t_mono_ns);
        let analysed = matches!(env.payload, Payload::Gnss(_) | Payload::CanSignals(_));
        let mut out = vec![];
        if analysed && let Some(a) = self.analyses.as_mut() {
            a.on_envelope(&env, &mut out);
        }
        self.queue.push_back(env);
        for o in out {
            self.stamp(t_mono_ns, None, Payload::Analysis(o));
        }
    }

    fn notice(&mut self, t: u64, component: String, kind: &str, detail: String) {
        let n = Notice {
            component,
            kind: kind.into(),
            detail,
            uploaded: None,
        };
        self.stamp(t, None, Payload::Event(n));
    }

    fn fix_change(&mut self, source: SourceId, t: u64, c: FixChange) {
        self.notice(t, format!("gnss{source}"), c.kind(), c.detail());
    }

    /// Take one input; its envelopes are queued.
    pub fn push(&mut self, input: Input) {
        match input {
            Input::Bytes {
                source,
                t_mono_ns,
                data,
            } => {
                if source + 1 >= self.sources.len() {
                    return; // not a serial source (the last one is the VBOX on CAN)
                }
                self.sources[source].decoder.push(&data);
                while let Some(frame) = self.sources[source].decoder.next_frame() {
                    self.on_gnss_frame(source, t_mono_ns, frame);
                }
            }
            Input::Can {
                t_mono_ns,
                kernel_ns,
                frame,
            } => self.on_can(t_mono_ns, kernel_ns, frame),
            Input::Clock(s) => self.on_clock(s),
            Input::Notice {
                t_mono_ns,
                notice,
                reset,
            } => {
                if let Some(g) = reset.and_then(|i| self.sources.get_mut(i)) {
                    g.decoder.reset();
                }
                self.stamp(t_mono_ns, None, Payload::Event(notice));
            }
            Input::Status { t_mono_ns, status } => {
                self.device_statuses
                    .insert(status.component.clone(), (t_mono_ns, status.clone()));
                self.stamp(t_mono_ns, None, Payload::Status(status))
            }
            Input::Batch(inputs) => {
                for i in inputs {
                    self.push(i);
                }
            }
        }
    }

    fn on_clock(&mut self, s: ClockSample) {
        let a = self.tb.on_system_sample(s);
        let step = a.system_step_ns;
        self.stamp(s.mono_ns, Some(a.wall_ns), Payload::Clock(a));
        for i in 0..self.sources.len() {
            let g = &mut self.sources[i];
            let skipped = g.decoder.skipped_bytes();
            if let Some(c) = g.fix_watch.on_time(s.mono_ns, skipped) {
                self.fix_change(i, s.mono_ns, c);
            }
        }
        if step != 0 {
            let detail = format!("system clock stepped by {:.3} s", step as f64 / 1e9);
            self.notice(s.mono_ns, "clock".into(), "system_clock_step", detail);
        }
        self.queue_statuses(s.mono_ns);
    }

    /// A fix's UTC: NMEA with a date already carries it; a time of day alone gets the date
    /// from the time base, or from `[gnss] date` for the first fix and then from the previous
    /// fix, moving only across a real midnight.
    fn fix_utc(&self, source: SourceId, t: u64, fix: &GnssFix) -> Option<u64> {
        let previous = self.sources[source].last_utc;
        fix.utc_ns.or_else(|| {
            let tod = fix.time_of_day_s?;
            match (self.gnss_date_noon_ns, previous) {
                (Some(_), Some(prev)) => resolve_following(tod, prev),
                (Some(noon), None) => resolve_time_of_day(tod, noon),
                (None, _) => resolve_time_of_day(tod, self.tb.to_utc(t)),
            }
        })
    }

    fn on_gnss_frame(&mut self, source: SourceId, t: u64, frame: GnssFrame) {
        match frame {
            GnssFrame::Fix(fix) if let Some(why) = fix.implausible() => {
                // Counted on the source's status, never recorded or analysed.
                self.sources[source].malformed_fixes += 1;
                if self.sources[source].malformed_fixes == 1 {
                    let detail =
                        format!("a fix with {why} was dropped (counted as malformed_fixes)");
                    self.notice(t, format!("gnss{source}"), "malformed_fix", detail);
                }
            }
            GnssFrame::Fix(fix) => self.on_fix(source, t, *fix),
            GnssFrame::NewCan { values, .. } => {
                let signals: crate::event::Named<f64> = values
                    .into_iter()
                    .map(|(b, v)| (format!("ch{b:02}").into(), v as f64))
                    .collect();
                let s = CanSignals {
                    message: "VBOX_NEWCAN".into(),
                    id: 0,
                    signals,
                    labels: Default::default(),
                    layout: None,
                };
                self.stamp(t, None, Payload::CanSignals(s));
            }
        }
    }

    fn on_fix(&mut self, source: SourceId, t: u64, mut fix: GnssFix) {
        let utc = self.fix_utc(source, t, &fix);
        if let Some(utc) = utc {
            self.sources[source].last_utc = Some(utc);
            fix.utc_ns = Some(utc);
            if let Some(a) = self.tb.on_gnss(t, utc, fix.has_position()) {
                let change = a.offset_change_ns;
                self.stamp(t, Some(utc), Payload::Clock(a));
                let detail = format!("log_time moved by {:.3} s", change as f64 / 1e9);
                self.notice(t, "clock".into(), "anchored_to_gnss", detail);
            }
        }
        let g = &mut self.sources[source];
        g.derive.apply(&mut fix, t);
        let skipped = g.decoder.skipped_bytes();
        let change = g.fix_watch.on_frame(t, fix.has_position(), skipped);
        self.counts.gnss_fixes += 1;
        if let Some(v) = fix.speed_mps {
            self.counts.max_speed_mps = self.counts.max_speed_mps.max(v);
        }
        // The receiver's own distance (the VBOX's), else the one integrated from the speed.
        if let Some(d) = fix.distance_m.or(fix.cumulative_distance_m) {
            self.counts.last_distance_m = d;
        }
        self.stamp(t, utc, Payload::Gnss(Box::new(fix)));
        if let Some(c) = change {
            self.fix_change(source, t, c);
        }
    }

    fn on_can(&mut self, t: u64, kernel_ns: Option<u64>, frame: CanFrame) {
        self.counts.can_frames += 1;
        let bytes = Some(&frame.data[..]).filter(|_| !frame.error && !frame.rtr);
        let mut decoded = match (&self.dbc, &bytes) {
            (Some(d), Some(b)) => d.decode_into(frame.id, frame.extended, b, &mut self.spare),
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
            self.counts.can_unknown += 1;
        }
        if decoded.is_some() || self.record_unknown_can {
            self.stamp(t, kernel_ns, Payload::CanFrame(frame));
        }
        if let Some(s) = decoded {
            self.stamp(t, kernel_ns, Payload::CanSignals(s));
        }
        if let Some(fix) = vbox_fix {
            let can_source = self.sources.len() - 1;
            self.on_gnss_frame(can_source, t, GnssFrame::Fix(Box::new(fix)));
        }
    }

    /// Queue the status of every GNSS source and of the CAN decoding (on every clock sample
    /// and at the end; the shell adds its sinks' after them).
    fn queue_statuses(&mut self, t: u64) {
        for s in self.statuses() {
            self.stamp(t, None, Payload::Status(s));
        }
        let quiet: Vec<Status> = self
            .device_statuses
            .values_mut()
            .filter(|(at, _)| t.saturating_sub(*at) >= 1_000_000_000)
            .map(|(at, s)| {
                *at = t;
                s.clone()
            })
            .collect();
        for s in quiet {
            self.stamp(t, None, Payload::Status(s));
        }
    }

    /// The components (from their own status inputs) whose last state is `failed`: a
    /// background thread that stopped (the uploader), for systemd's `STATUS=`.
    pub fn failed_components(&self) -> Vec<&str> {
        self.device_statuses
            .iter()
            .filter(|(_, (_, s))| s.state == "failed")
            .map(|(c, _)| c.as_str())
            .collect()
    }

    /// The status of every GNSS source (serial ones; the VBOX on CAN is counted with CAN)
    /// and of the CAN decoding.
    pub fn statuses(&self) -> Vec<Status> {
        let serial = &self.sources[..self.sources.len() - 1];
        let gnss = serial.iter().enumerate().map(|(i, g)| {
            let mut counters = g.decoder.counters();
            counters.insert("malformed_fixes".into(), g.malformed_fixes as f64);
            counters.insert("fix_losses".into(), g.fix_watch.losses as f64);
            counters.insert("no_fix_s".into(), g.fix_watch.no_fix_ns as f64 / 1e9);
            Status {
                component: format!("gnss{i}"),
                state: match g.decoder.protocol() {
                    Protocol::Auto => "detecting",
                    Protocol::Vbox3i => "vbox3i",
                    Protocol::Nmea => "nmea",
                    Protocol::Ubx => "ubx",
                }
                .into(),
                counters,
                detail: if g.fix_watch.is_lost() { "no fix" } else { "" }.into(),
            }
        });
        let can = Status {
            component: "can".into(),
            state: "ok".into(),
            counters: BTreeMap::from([
                ("frames".to_string(), self.counts.can_frames as f64),
                ("unknown_id".to_string(), self.counts.can_unknown as f64),
            ]),
            detail: String::new(),
        };
        gnss.chain(std::iter::once(can)).collect()
    }

    /// End of input at `t`: the NMEA epochs and the VBOX-on-CAN epoch in progress end, the
    /// analyses close their runs and queue the report, the last statuses are queued.
    pub fn finish(&mut self, t: u64) {
        for i in 0..self.sources.len() {
            self.sources[i].decoder.flush();
            while let Some(frame) = self.sources[i].decoder.next_frame() {
                self.on_gnss_frame(i, t, frame);
            }
        }
        if let Some(fix) = self.vbox_can.as_mut().and_then(|(_, a)| a.finish()) {
            let can_source = self.sources.len() - 1;
            self.on_gnss_frame(can_source, t, GnssFrame::Fix(Box::new(fix)));
        }
        if let Some(mut a) = self.analyses.take() {
            let mut out = vec![];
            a.finish(&mut out);
            for o in out {
                self.stamp(t, None, Payload::Analysis(o));
            }
        }
        self.queue_statuses(t);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_component_whose_last_state_is_failed_is_named() {
        let first = crate::time::ClockSample {
            mono_ns: 1_000,
            wall_ns: 1_700_000_000_000_000_000,
        };
        let mut s = Stream::new(first, StreamOptions::default());
        let status = |state: &str| Input::Status {
            t_mono_ns: 2_000,
            status: Status {
                component: "upload".into(),
                state: state.into(),
                counters: Default::default(),
                detail: String::new(),
            },
        };
        s.push(status("uploading"));
        assert!(s.failed_components().is_empty());
        s.push(status("failed"));
        assert_eq!(s.failed_components(), ["upload"]);
    }
}
