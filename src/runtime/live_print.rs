//! The terminal's live line: latest speed, distance, dyno torque and recorder state, or what
//! the sources wait for ("gnss0 waiting for /dev/ttyUSB0", "can0 down") when they have no
//! data. Redraws in place on a TTY; prints a plain line every 10 s otherwise (journald).
//! Log lines go through [`LogWriter`], which clears a drawn live line first so the two never
//! share a line.

use crate::core::analysis::mapped::MappedSignal;
use crate::core::analysis::setup::SignalMap;
use crate::core::event::{Envelope, Payload, Status};
use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};
use std::sync::atomic::{AtomicBool, Ordering};

/// Set while a live line is drawn on the terminal without its newline.
static LINE_DRAWN: AtomicBool = AtomicBool::new(false);

/// No fix for this long: the GNSS values on the line are stale and not shown.
const FIX_STALE_NS: u64 = 2_000_000_000;

/// stderr for the log (`tracing_subscriber`'s writer): before a log line, the drawn live line
/// is cleared (carriage return, erase line), so a log line never continues the live line.
/// The live line is drawn again at its next tick.
pub struct LogWriter;

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for LogWriter {
    type Writer = ClearingStderr;
    fn make_writer(&'a self) -> Self::Writer {
        ClearingStderr
    }
}

/// One log event's writer (see [`LogWriter`]).
pub struct ClearingStderr;

impl Write for ClearingStderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let mut e = std::io::stderr().lock();
        if LINE_DRAWN.swap(false, Ordering::AcqRel) {
            e.write_all(b"\r\x1b[2K")?;
        }
        e.write(buf)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

pub struct LivePrinter {
    enabled: bool,
    tty: bool,
    last_print_ns: u64,
    first_log_ns: Option<u64>,
    log_ns: u64,
    /// A fix arrived since the last print; `fix_seen_ns` is the print time it was noticed.
    fix_since_print: bool,
    fix_seen_ns: Option<u64>,
    speed_kmh: f64,
    distance_km: f64,
    sats: u8,
    torque_nm: Option<f64>,
    rpm: Option<f64>,
    /// The `[can.signals]` torque and speed (`Message.Signal`); without a mapping, any
    /// message's `EngineTorque` and `EngineSpeed` (the built-in dyno DBC's names).
    torque_signal: Option<MappedSignal>,
    speed_signal: Option<MappedSignal>,
    rec_messages: f64,
    rec_bytes: f64,
    since_flush_s: f64,
    rec_state: String,
    /// The device sources' latest statuses (`serial0`, `can_socket`).
    devices: BTreeMap<String, Status>,
    printed: bool,
}

impl LivePrinter {
    pub fn new(enabled: bool) -> Self {
        Self {
            enabled,
            tty: std::io::stderr().is_terminal(),
            last_print_ns: 0,
            first_log_ns: None,
            log_ns: 0,
            fix_since_print: false,
            fix_seen_ns: None,
            speed_kmh: 0.0,
            distance_km: 0.0,
            sats: 0,
            torque_nm: None,
            rpm: None,
            torque_signal: None,
            speed_signal: None,
            rec_messages: 0.0,
            rec_bytes: 0.0,
            since_flush_s: 0.0,
            rec_state: "-".into(),
            devices: BTreeMap::new(),
            printed: false,
        }
    }

    /// Show the dyno's torque and speed from these mapped signals.
    pub fn with_signals(mut self, map: Option<&SignalMap>) -> Self {
        self.torque_signal = map.and_then(|m| MappedSignal::parse(&m.torque));
        self.speed_signal = map.and_then(|m| MappedSignal::parse(&m.speed));
        self
    }

    pub fn update(&mut self, env: &Envelope) {
        if !self.enabled {
            return;
        }
        match &env.payload {
            Payload::Gnss(f) => {
                self.first_log_ns.get_or_insert(env.log_time_ns);
                self.log_ns = env.log_time_ns;
                self.fix_since_print = true;
                self.speed_kmh = f.speed_mps.unwrap_or(0.0) * 3.6;
                self.distance_km = f.distance_m.unwrap_or(0.0) / 1000.0;
                self.sats = f.satellites.unwrap_or(0).min(255) as u8;
            }
            Payload::CanSignals(s) => {
                let value = |m: &mut Option<MappedSignal>, name: &str| match m {
                    Some(m) => m.value(s),
                    None => s.signals.get(name).copied(),
                };
                if let Some(t) = value(&mut self.torque_signal, "EngineTorque") {
                    self.torque_nm = Some(t);
                }
                if let Some(r) = value(&mut self.speed_signal, "EngineSpeed") {
                    self.rpm = Some(r);
                }
            }
            Payload::Status(s) => self.update_status(s),
            _ => {}
        }
    }

    pub fn update_status(&mut self, s: &Status) {
        if s.component == "recorder" {
            let g = |k: &str| s.counters.get(k).copied().unwrap_or(0.0);
            self.rec_messages = g("messages");
            self.rec_bytes = g("file_bytes");
            self.since_flush_s = g("since_flush_s");
            self.rec_state = s.state.clone();
        } else if s.component.starts_with("serial") || s.component == "can_socket" {
            self.devices.insert(s.component.clone(), s.clone());
        }
    }

    /// The line at `now_ns` (monotonic): GNSS values only while fixes arrive, otherwise
    /// what the GNSS source waits for; the dyno's values, or that its interface is down.
    fn line(&self, now_ns: u64) -> String {
        let el = self
            .first_log_ns
            .map_or(0, |f| self.log_ns.saturating_sub(f) / 1_000_000_000);
        let fresh = self
            .fix_seen_ns
            .is_some_and(|t| now_ns.saturating_sub(t) < FIX_STALE_NS.max(self.every_ns()));
        let gnss = if fresh {
            format!(
                "{:5.1} km/h  {:6.2} km  sats {:2}",
                self.speed_kmh, self.distance_km, self.sats
            )
        } else {
            let waiting = self
                .devices
                .iter()
                .filter(|(k, s)| k.starts_with("serial") && s.state != "open")
                .map(|(k, s)| {
                    let name = k.replacen("serial", "gnss", 1);
                    format!("{name} waiting for {}", s.detail)
                })
                .collect::<Vec<_>>();
            if !waiting.is_empty() {
                waiting.join(", ")
            } else if let Some(t) = self.fix_seen_ns {
                format!(
                    "no GNSS data for {:.0} s",
                    now_ns.saturating_sub(t) as f64 / 1e9
                )
            } else {
                "no GNSS data yet".into()
            }
        };
        let dyno = match (
            self.devices.get("can_socket").filter(|s| s.state != "open"),
            self.torque_nm,
            self.rpm,
        ) {
            (Some(s), _, _) => format!(" | {} down ({})", s.detail, s.state),
            (None, Some(t), Some(r)) => format!(" | dyno {t:5.1} N·m @ {r:4.0} rpm"),
            _ => String::new(),
        };
        format!(
            "t+{:02}:{:02}:{:02}  {gnss}{dyno} | rec {} {:.0} msgs {:.1} MB flushed {:.1}s ago",
            el / 3600,
            (el / 60) % 60,
            el % 60,
            self.rec_state,
            self.rec_messages,
            self.rec_bytes / 1e6,
            self.since_flush_s
        )
    }

    fn every_ns(&self) -> u64 {
        if self.tty {
            250_000_000
        } else {
            10_000_000_000
        }
    }

    pub fn maybe_print(&mut self, now_ns: u64) {
        if !self.enabled {
            return;
        }
        if now_ns.saturating_sub(self.last_print_ns) < self.every_ns() {
            return;
        }
        self.last_print_ns = now_ns;
        if std::mem::take(&mut self.fix_since_print) {
            self.fix_seen_ns = Some(now_ns);
        }
        let line = self.line(now_ns);
        let mut e = std::io::stderr().lock();
        if self.tty {
            let _ = write!(e, "\r\x1b[2K{line}");
            LINE_DRAWN.store(true, Ordering::Release);
        } else {
            let _ = writeln!(e, "{line}");
        }
        let _ = e.flush();
        self.printed = true;
    }

    pub fn finish(&mut self) {
        if self.enabled && self.tty && self.printed && LINE_DRAWN.swap(false, Ordering::AcqRel) {
            let _ = writeln!(std::io::stderr());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn status(component: &str, state: &str, detail: &str) -> Envelope {
        Envelope::at(
            0,
            Payload::Status(Status {
                component: component.into(),
                state: state.into(),
                counters: BTreeMap::new(),
                detail: detail.into(),
            }),
        )
    }

    #[test]
    fn the_dyno_values_come_from_the_mapped_signals() {
        use crate::core::event::{CanSignals, Named};
        let map = SignalMap {
            torque: Some("Brake.Tq".into()),
            speed: Some("Brake.Rpm".into()),
            ..Default::default()
        };
        let mut p = LivePrinter::new(true).with_signals(Some(&map));
        p.tty = false;
        let frame = |message: &str, names: [&str; 3], values: [f64; 3]| {
            let mut signals = Named::default();
            for (n, v) in names.iter().zip(values) {
                signals.insert((*n).into(), v);
            }
            Envelope::at(
                1,
                Payload::CanSignals(CanSignals {
                    message: message.into(),
                    id: 1,
                    signals,
                    labels: Named::default(),
                    layout: None,
                }),
            )
        };
        // Another message with the built-in DBC's names is not what the map names.
        p.update(&frame(
            "Other",
            ["EngineSpeed", "EngineTorque", "X"],
            [1.0, 2.0, 3.0],
        ));
        assert!(!p.line(1_000_000_000).contains("N·m"));
        p.update(&frame("Brake", ["Rpm", "Tq", "X"], [3000.0, 12.5, 0.0]));
        let l = p.line(1_000_000_000);
        assert!(l.contains("dyno  12.5 N·m @ 3000 rpm"), "{l}");
    }

    #[test]
    fn missing_devices_are_named_instead_of_zero_values() {
        let mut p = LivePrinter::new(true);
        p.tty = false;
        p.update(&status("serial0", "waiting", "/dev/ttyUSB0"));
        p.update(&status("can_socket", "waiting", "can0"));
        let l = p.line(5_000_000_000);
        assert!(l.contains("gnss0 waiting for /dev/ttyUSB0"), "{l}");
        assert!(l.contains("can0 down (waiting)"), "{l}");
        assert!(!l.contains("km/h"), "{l}");
        // The device comes: fixes flow, values are shown; they stop: stale, not shown.
        p.update(&status("serial0", "open", "/dev/ttyUSB0"));
        p.update(&Envelope::at(1, Payload::Gnss(Default::default())));
        p.maybe_print(20_000_000_000);
        assert!(p.line(20_000_000_000).contains("km/h"));
        let l = p.line(60_000_000_000);
        assert!(l.contains("no GNSS data for 40 s"), "{l}");
    }
}
