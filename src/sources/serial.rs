//! Serial GNSS source: reads a serial port (or pseudo-terminal) on its own thread and sends
//! the bytes, stamped on the monotonic clock when each read returns, to the pipeline.
//!
//! A `[gnss.ublox]` set-up is sent right after each open (`sources::ublox_setup`), the bytes
//! read meanwhile going to the pipeline as usual.
//!
//! On unplug, EOF or a read error it records a gap, and reopens the port with backoff
//! (0.2 s doubling to 5 s) until the device is back — also under a `/dev/serial/by-id/`
//! path, which the kernel recreates on re-plug. A full pipeline queue drops bytes and counts
//! them (never blocks the reader, which would overflow the UART instead).

use crate::core::decode::ubx_setup::UbloxSetup;
use crate::core::event::{Notice, Status};
use crate::core::stream::{Input, SourceId};
use crate::os::clock;
use crate::sources::reopen::Reopen;
use crate::sources::ublox_setup;
use crossbeam_channel::{Sender, TrySendError};
use std::collections::BTreeMap;
use std::io::Read;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub struct SerialSource {
    pub path: PathBuf,
    pub baud: u32,
    pub source: SourceId,
    /// `[gnss.ublox]`: sent at every (re)open (see `sources::ublox_setup`).
    pub ublox: Option<UbloxSetup>,
}

#[derive(Default)]
struct Counters {
    bytes: u64,
    reads: u64,
    dropped_bytes: u64,
    opens: u64,
    gaps: u64,
    setup_acks: u64,
    setup_naks: u64,
    setup_timeouts: u64,
}

impl SerialSource {
    fn notice(&self, kind: &str, detail: String) -> Input {
        Input::Notice {
            t_mono_ns: clock::mono_ns(),
            notice: Notice {
                component: format!("gnss{}", self.source),
                kind: kind.into(),
                detail,
                uploaded: None,
            },
            reset: Some(self.source),
        }
    }

    fn status(&self, c: &Counters, open: bool) -> Input {
        Input::Status {
            t_mono_ns: clock::mono_ns(),
            status: Status {
                component: format!("serial{}", self.source),
                state: if open { "open" } else { "waiting" }.into(),
                counters: BTreeMap::from([
                    ("bytes".to_string(), c.bytes as f64),
                    ("reads".to_string(), c.reads as f64),
                    ("dropped_bytes".to_string(), c.dropped_bytes as f64),
                    ("opens".to_string(), c.opens as f64),
                    ("gaps".to_string(), c.gaps as f64),
                    ("setup_acks".to_string(), c.setup_acks as f64),
                    ("setup_naks".to_string(), c.setup_naks as f64),
                    ("setup_timeouts".to_string(), c.setup_timeouts as f64),
                ]),
                detail: self.path.display().to_string(),
            },
        }
    }

    fn open(&self, baud: u32) -> serialport::Result<serialport::TTYPort> {
        serialport::new(self.path.to_string_lossy(), baud)
            .timeout(Duration::from_millis(200))
            .open_native()
    }

    /// Bytes read from the port, to the pipeline (counted as dropped when it is full);
    /// false when the pipeline hung up.
    fn forward(&self, tx: &Sender<Input>, c: &mut Counters, data: &[u8]) -> bool {
        c.reads += 1;
        c.bytes += data.len() as u64;
        let input = Input::Bytes {
            source: self.source,
            t_mono_ns: clock::mono_ns(),
            data: data.to_vec(),
        };
        match tx.try_send(input) {
            Ok(()) => true,
            Err(TrySendError::Full(_)) => {
                c.dropped_bytes += data.len() as u64;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        }
    }

    /// The `[gnss.ublox]` exchange on a fresh port: the port to read from (reopened at the
    /// new baud rate when one was asked for), `None` when that reopen failed.
    fn set_up(
        &self,
        mut port: serialport::TTYPort,
        setup: &UbloxSetup,
        tx: &Sender<Input>,
        c: &mut Counters,
        stop: &AtomicBool,
    ) -> Option<serialport::TTYPort> {
        let mut fwd = |b: &[u8]| {
            self.forward(tx, c, b);
        };
        let first = ublox_setup::configure(&mut port, setup, self.baud, stop, &mut fwd);
        let outcome = match first.reopen_at {
            Some(b) => {
                drop(port);
                std::thread::sleep(Duration::from_millis(100));
                port = match self.open(b) {
                    Ok(p) => p,
                    Err(e) => {
                        let detail = format!("{}: cannot reopen at {b} baud: {e}", first.detail);
                        let _ = tx.send(self.notice("receiver_setup", detail));
                        return None;
                    }
                };
                ublox_setup::after_reopen(&mut port, setup, first, stop, &mut fwd)
            }
            None => first,
        };
        c.setup_acks += outcome.acks;
        c.setup_naks += outcome.naks;
        c.setup_timeouts += outcome.timeouts;
        if outcome.naks + outcome.timeouts > 0 {
            tracing::warn!("{}: {}", self.path.display(), outcome.detail);
        } else {
            tracing::info!("{}: {}", self.path.display(), outcome.detail);
        }
        let _ = tx.send(self.notice("receiver_setup", outcome.detail));
        Some(port)
    }

    /// Read until `stop` is set or the pipeline hangs up.
    pub fn run(self, tx: Sender<Input>, stop: Arc<AtomicBool>) {
        let mut c = Counters::default();
        let mut reopen = Reopen::default();
        let mut last_status = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let port = self.open(self.baud);
            let mut port = match port {
                Ok(p) => p,
                Err(e) => {
                    let first = !reopen.reported();
                    if first {
                        tracing::warn!(
                            "{}: cannot open ({e}); retrying until it appears",
                            self.path.display()
                        );
                        let _ = tx.send(
                            self.notice("open_failed", format!("{}: {e}", self.path.display())),
                        );
                        let _ = tx.send(self.status(&c, false));
                    }
                    reopen.failed(&stop);
                    continue;
                }
            };
            c.opens += 1;
            reopen.opened();
            tracing::info!("{}: open at {} baud", self.path.display(), self.baud);
            if tx
                .send(self.notice("opened", self.path.display().to_string()))
                .is_err()
            {
                return;
            }
            if let Some(setup) = &self.ublox {
                match self.set_up(port, setup, &tx, &mut c, &stop) {
                    Some(p) => port = p,
                    None => {
                        reopen.lost(&stop);
                        continue;
                    }
                }
            }
            let mut buf = vec![0u8; 4096];
            let reason = loop {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let now = clock::mono_ns();
                if now.saturating_sub(last_status) > 1_000_000_000 {
                    last_status = now;
                    if tx.send(self.status(&c, true)).is_err() {
                        return;
                    }
                }
                match port.read(&mut buf) {
                    Ok(0) => break "end of file".to_string(),
                    Ok(n) => {
                        if !self.forward(&tx, &mut c, &buf[..n]) {
                            return;
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) => break e.to_string(),
                }
            };
            c.gaps += 1;
            tracing::warn!("{}: lost ({reason}); reopening", self.path.display());
            if tx
                .send(self.notice("gap", format!("{}: {reason}", self.path.display())))
                .is_err()
            {
                return;
            }
            drop(port);
            reopen.lost(&stop);
        }
    }
}
