//! The `[gnss.ublox]` exchange on a freshly opened serial port (at start and after every
//! replug): ask MON-VER which interface the receiver has (unless the config says), send each
//! set-up message and wait up to [`ANSWER_WAIT`] for its ACK-ACK or ACK-NAK. The bytes read
//! meanwhile are the receiver's output like any other and go to the pipeline through
//! `forward`: nothing is lost by configuring. A refusal or silence is reported, never fatal:
//! the receiver is then read as it is.

use crate::core::decode::ubx::UbxFramer;
use crate::core::decode::ubx_messages::UbxMessage;
use crate::core::decode::ubx_setup::{
    SetupInterface, SetupMessage, UbloxSetup, VALSET_FROM_X100, mon_ver_poll,
};
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// How long an answer (ACK/NAK, MON-VER) is waited for.
pub const ANSWER_WAIT: Duration = Duration::from_millis(1000);

/// What the exchange gave.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct SetupOutcome {
    pub acks: u64,
    pub naks: u64,
    pub timeouts: u64,
    /// MON-VER's protocol version ×100, when the receiver answered.
    pub protocol_x100: Option<u32>,
    /// One line for the event log: what was sent and what the receiver said.
    pub detail: String,
    /// The baud rate to reopen the port at (the receiver was asked to change to it).
    pub reopen_at: Option<u32>,
    /// The interface used (true: CFG-VALSET).
    pub valset: bool,
}

enum Answer {
    Ack,
    Nak,
    Silence,
}

/// One exchange on `port`: the first at `baud` (which may ask for a new baud and stop
/// there: reopen at [`SetupOutcome::reopen_at`] and call [`after_reopen`]).
pub fn configure<P: Read + Write>(
    port: &mut P,
    setup: &UbloxSetup,
    baud: u32,
    stop: &AtomicBool,
    forward: &mut dyn FnMut(&[u8]),
) -> SetupOutcome {
    let mut x = Exchange::new(port, stop, forward, SetupOutcome::default(), vec![]);
    x.out.valset = match setup.interface {
        SetupInterface::Valset => true,
        SetupInterface::Legacy => false,
        SetupInterface::Auto => {
            x.out.protocol_x100 = x.ask_version();
            x.out.protocol_x100.is_none_or(|v| v >= VALSET_FROM_X100)
        }
    };
    if let Some(m) = setup
        .baud_message(x.out.valset)
        .filter(|_| setup.baud != Some(baud))
    {
        x.send(&m);
        x.out.reopen_at = setup.baud;
        return x.finish();
    }
    x.send_all(setup);
    x.finish()
}

/// The rest of the exchange after the port was reopened at the new baud rate.
pub fn after_reopen<P: Read + Write>(
    port: &mut P,
    setup: &UbloxSetup,
    first: SetupOutcome,
    stop: &AtomicBool,
    forward: &mut dyn FnMut(&[u8]),
) -> SetupOutcome {
    let out = SetupOutcome {
        reopen_at: None,
        ..first.clone()
    };
    let mut x = Exchange::new(port, stop, forward, out, vec![first.detail]);
    x.send_all(setup);
    x.finish()
}

struct Exchange<'a, P> {
    port: &'a mut P,
    framer: UbxFramer,
    stop: &'a AtomicBool,
    forward: &'a mut dyn FnMut(&[u8]),
    out: SetupOutcome,
    lines: Vec<String>,
}

impl<'a, P: Read + Write> Exchange<'a, P> {
    fn new(
        port: &'a mut P,
        stop: &'a AtomicBool,
        forward: &'a mut dyn FnMut(&[u8]),
        out: SetupOutcome,
        lines: Vec<String>,
    ) -> Self {
        Self {
            port,
            framer: UbxFramer::default(),
            stop,
            forward,
            out,
            lines,
        }
    }

    fn send_all(&mut self, setup: &UbloxSetup) {
        let auto = setup.interface == SetupInterface::Auto && self.out.protocol_x100.is_none();
        let before = (self.out.acks, self.out.naks);
        for m in setup.messages(self.out.valset) {
            self.send(&m);
        }
        // A receiver that did not say its version and did not take CFG-VALSET: an M8.
        if auto && self.out.valset && self.out.acks == before.0 && setup.sets_anything() {
            self.out.valset = false;
            self.lines.push("trying CFG-RATE/CFG-MSG (M8)".into());
            for m in setup.messages(false) {
                self.send(&m);
            }
        }
    }

    fn finish(mut self) -> SetupOutcome {
        let version = match self.out.protocol_x100 {
            Some(v) => format!("protocol {}.{:02}", v / 100, v % 100),
            None => "protocol not reported".into(),
        };
        self.lines.insert(0, format!("u-blox set-up ({version})"));
        self.out.detail = self.lines.join("; ");
        self.out
    }

    fn send(&mut self, m: &SetupMessage) {
        if self
            .port
            .write_all(&m.frame)
            .and_then(|_| self.port.flush())
            .is_err()
        {
            self.out.timeouts += 1;
            self.lines.push(format!("{}: could not be written", m.what));
            return;
        }
        let (class, id) = (m.class, m.id);
        let answer = self.wait(|msg| match msg {
            UbxMessage::Ack { class: c, id: i } if (*c, *i) == (class, id) => Some(Answer::Ack),
            UbxMessage::Nak { class: c, id: i } if (*c, *i) == (class, id) => Some(Answer::Nak),
            _ => None,
        });
        let said = match answer.unwrap_or(Answer::Silence) {
            Answer::Ack => {
                self.out.acks += 1;
                "acknowledged"
            }
            Answer::Nak => {
                self.out.naks += 1;
                "refused (ACK-NAK)"
            }
            Answer::Silence => {
                self.out.timeouts += 1;
                "no answer"
            }
        };
        self.lines.push(format!("{}: {said}", m.what));
    }

    fn ask_version(&mut self) -> Option<u32> {
        if self.port.write_all(&mon_ver_poll()).is_err() {
            return None;
        }
        self.wait(|m| match m {
            UbxMessage::Version { protocol_x100 } => Some(*protocol_x100),
            _ => None,
        })
        .flatten()
    }

    /// Read (forwarding every byte) until `pick` takes a message or the wait is over.
    fn wait<T>(&mut self, mut pick: impl FnMut(&UbxMessage) -> Option<T>) -> Option<T> {
        let deadline = Instant::now() + ANSWER_WAIT;
        let mut buf = [0u8; 1024];
        while Instant::now() < deadline && !self.stop.load(Ordering::Relaxed) {
            match self.port.read(&mut buf) {
                Ok(0) => return None,
                Ok(n) => {
                    (self.forward)(&buf[..n]);
                    self.framer.push(&buf[..n]);
                    while let Some(m) = self.framer.next_message() {
                        if let Some(t) = pick(&m) {
                            return Some(t);
                        }
                    }
                }
                Err(e) if e.kind() == std::io::ErrorKind::TimedOut => {}
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(_) => return None,
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::decode::ubx::frame;
    use crate::core::decode::ubx_setup::DynamicModel;

    /// A receiver in memory: answers each UBX frame written with ACK-ACK (or ACK-NAK), a
    /// MON-VER poll with its version.
    struct FakeReceiver {
        protver: &'static str,
        ack: bool,
        written: Vec<(u8, u8)>,
        out: std::collections::VecDeque<u8>,
    }

    impl FakeReceiver {
        fn new(protver: &'static str, ack: bool) -> Self {
            Self {
                protver,
                ack,
                written: vec![],
                out: Default::default(),
            }
        }
    }

    impl Write for FakeReceiver {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            let (class, id) = (b[2], b[3]);
            self.written.push((class, id));
            let reply = if (class, id) == (0x0A, 0x04) {
                let mut p = vec![0u8; 70];
                let ext = format!("PROTVER={}", self.protver);
                p[40..40 + ext.len()].copy_from_slice(ext.as_bytes());
                frame(0x0A, 0x04, &p)
            } else {
                frame(0x05, self.ack as u8, &[class, id])
            };
            self.out.extend(reply);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    impl Read for FakeReceiver {
        fn read(&mut self, b: &mut [u8]) -> std::io::Result<usize> {
            if self.out.is_empty() {
                return Err(std::io::ErrorKind::TimedOut.into());
            }
            let n = b.len().min(self.out.len());
            for x in b.iter_mut().take(n) {
                *x = self.out.pop_front().unwrap_or_default();
            }
            Ok(n)
        }
    }

    fn setup() -> UbloxSetup {
        UbloxSetup {
            rate_hz: Some(25),
            dynamic_model: Some(DynamicModel::Automotive),
            nav_pvt: Some(true),
            nmea: Some(false),
            baud: Some(460_800),
            ..Default::default()
        }
    }

    #[test]
    fn the_baud_rate_goes_first_then_the_rest_after_the_reopen() {
        let stop = AtomicBool::new(false);
        let mut rx = FakeReceiver::new("27.11", true);
        let seen = std::cell::Cell::new(0);
        let mut fwd = |b: &[u8]| seen.set(seen.get() + b.len());
        let first = configure(&mut rx, &setup(), 38_400, &stop, &mut fwd);
        assert_eq!(first.reopen_at, Some(460_800));
        assert_eq!((first.acks, first.protocol_x100), (1, Some(2711)));
        assert_eq!(rx.written, [(0x0A, 0x04), (0x06, 0x8A)]);
        let rest = after_reopen(&mut rx, &setup(), first, &stop, &mut fwd);
        assert_eq!((rest.acks, rest.naks, rest.reopen_at), (2, 0, None));
        assert!(
            rest.detail.contains("baud 460800: acknowledged"),
            "{}",
            rest.detail
        );
        assert!(
            rest.detail.contains("NMEA off): acknowledged"),
            "{}",
            rest.detail
        );
        assert!(seen.get() > 0, "the answers went to the pipeline too");
        // Already at the asked rate: no baud message.
        let again = configure(&mut rx, &setup(), 460_800, &stop, &mut fwd);
        assert_eq!(again.reopen_at, None);
    }

    #[test]
    fn an_m8_gets_its_own_messages_and_a_refusal_is_counted() {
        let stop = AtomicBool::new(false);
        let mut rx = FakeReceiver::new("18.00", false);
        let s = UbloxSetup {
            baud: None,
            ..setup()
        };
        let out = configure(&mut rx, &s, 9600, &stop, &mut |_| {});
        assert!(!out.valset);
        // CFG-RATE, CFG-NAV5, CFG-MSG NAV-PVT and six NMEA sentences.
        assert_eq!(out.naks, 9, "{}", out.detail);
        assert!(rx.written.iter().all(|&(c, i)| (c, i) != (0x06, 0x8A)));
        assert!(out.detail.contains("refused (ACK-NAK)"));
    }
}
