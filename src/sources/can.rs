//! SocketCAN source: reads raw CAN frames with the kernel's receive timestamp on its own
//! thread and sends them to the pipeline.
//!
//! The kernel stamps frames on the realtime clock (`SO_TIMESTAMP`); they are moved onto the
//! monotonic base as `mono = kernel_rt − (rt_now − mono_now)`, sampled right after the read,
//! so queueing in the socket does not distort the receive instant. The interface going down
//! or disappearing records a gap and the socket is reopened with backoff.

use crate::core::event::{CanFrame, Notice};
use crate::runtime::clock;
use crate::runtime::pipeline::Input;
use crossbeam_channel::{Sender, TrySendError};
use socketcan::{CanSocket, EmbeddedFrame, Frame, Socket, SocketOptions};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, UNIX_EPOCH};

pub struct CanSource {
    pub interface: String,
}

impl CanSource {
    fn notice(&self, kind: &str, detail: String) -> Input {
        Input::Notice {
            t_mono_ns: clock::mono_ns(),
            notice: Notice {
                component: "can".into(),
                kind: kind.into(),
                detail,
            },
            reset: None,
        }
    }

    pub fn run(self, tx: Sender<Input>, stop: Arc<AtomicBool>) {
        let mut backoff = Duration::from_millis(200);
        let mut reported = false;
        let mut dropped = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let sock = CanSocket::open(&self.interface).and_then(|s| {
                s.set_read_timeout(Duration::from_millis(200))?;
                s.set_recv_timestamp(true)?;
                s.set_error_filter_accept_all()?;
                Ok(s)
            });
            let sock = match sock {
                Ok(s) => s,
                Err(e) => {
                    if !reported {
                        tracing::warn!("{}: cannot open ({e}); retrying", self.interface);
                        let _ =
                            tx.send(self.notice("open_failed", format!("{}: {e}", self.interface)));
                        reported = true;
                    }
                    std::thread::sleep(backoff);
                    backoff = (backoff * 2).min(Duration::from_secs(5));
                    continue;
                }
            };
            reported = false;
            backoff = Duration::from_millis(200);
            let _ = tx.send(self.notice("opened", self.interface.clone()));
            let reason = loop {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                match sock.read_frame_with_timestamp() {
                    Ok((f, ts)) => {
                        let wall = clock::wall_ns();
                        let mono = clock::mono_ns();
                        let k = ts
                            .duration_since(UNIX_EPOCH)
                            .map(|d| d.as_nanos() as u64)
                            .unwrap_or(wall);
                        let t_mono = (mono as i128 - (wall as i128 - k as i128)).max(0) as u64;
                        let mut frame = CanFrame::new(
                            &self.interface,
                            f.raw_id() & 0x1fff_ffff,
                            f.is_extended(),
                            f.data(),
                        );
                        frame.rtr = f.is_remote_frame();
                        frame.error = f.is_error_frame();
                        let input = Input::Can {
                            t_mono_ns: t_mono,
                            kernel_ns: Some(k),
                            frame,
                        };
                        match tx.try_send(input) {
                            Ok(()) => {}
                            Err(TrySendError::Full(_)) => dropped += 1,
                            Err(TrySendError::Disconnected(_)) => return,
                        }
                    }
                    Err(e)
                        if matches!(
                            e.kind(),
                            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                        ) => {}
                    Err(e) => break e.to_string(),
                }
            };
            let _ = tx.send(self.notice(
                "gap",
                format!(
                    "{}: {reason} (queue drops so far: {dropped})",
                    self.interface
                ),
            ));
            std::thread::sleep(backoff);
        }
    }
}
