//! SocketCAN source: raw CAN frames with the kernel's receive timestamp, read on their own
//! thread and sent to the pipeline.
//!
//! * Kernel filters are built from the DBC's messages (unless `record_all`); error frames are
//!   always delivered (error filter: all classes) and decoded into notices: bus-off,
//!   error-passive/warning (controller problems), restarted.
//! * A 4 MiB receive buffer (`SO_RCVBUFFORCE`, else `SO_RCVBUF` as far as `rmem_max` allows):
//!   the default buffer loses a burst (measured: 278 of 1000 frames kept).
//! * Frames are read with our own `recvmmsg` (up to 64 a call), because `socketcan` 4 reads
//!   one frame per system call and keeps only the timestamp control messages, dropping
//!   `SO_RXQ_OVFL`, the kernel's count of frames it discarded for this socket; that count is
//!   published and every increase is a notice. Each call's frames go to the pipeline as one
//!   batch, and a busy bus is read every 2 ms (see `read`).
//! * The kernel stamps frames on the realtime clock (`SO_TIMESTAMPNS`); they are moved onto the
//!   monotonic base as `mono = kernel_rt − (rt_now − mono_now)`, sampled right after the read.
//! * The interface going down, bus-off or the interface disappearing never stops the daemon: a
//!   gap is recorded and the socket reopened with backoff (0.2 s doubling to 5 s).

use crate::core::event::{CanFrame, Notice, Status};
use crate::core::stream::Input;
use crate::os::clock;
use crate::sources::reopen::Reopen;
use crossbeam_channel::{Sender, TrySendError};
use socketcan::{CanErrorFrame, CanFilter, CanSocket, Socket, SocketOptions};
use std::collections::BTreeMap;
use std::os::fd::AsRawFd;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

pub const RCVBUF_BYTES: i32 = 4 * 1024 * 1024;
const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;
const CAN_EFF_MASK: u32 = 0x1fff_ffff;
const CAN_SFF_MASK: u32 = 0x7ff;

pub struct CanSource {
    pub interface: String,
    /// Kernel filters: only these (id, extended) are delivered. `None`: everything.
    pub filters: Option<Vec<(u32, bool)>>,
    /// Whether the live view has a client (`None`: never; see [`super::Watched`]).
    pub watched: Option<super::Watched>,
}

#[derive(Default)]
struct Counters {
    frames: u64,
    error_frames: u64,
    kernel_drops: u64,
    queue_drops: u64,
    opens: u64,
    gaps: u64,
}

/// One received frame, its kernel timestamp and the socket's cumulative drop count.
struct Received {
    frame: libc::can_frame,
    kernel_ns: Option<u64>,
    dropped_total: Option<u32>,
}

fn setsockopt_int(fd: i32, opt: i32, v: i32) -> std::io::Result<()> {
    // SAFETY: a plain integer socket option on a socket we own.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            opt,
            &v as *const i32 as *const libc::c_void,
            std::mem::size_of::<i32>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Frames one `recvmmsg` may return (a full 1 Mbit/s bus brings ~80 in
/// [`LINGER_UNWATCHED`]; more are read at once into the same hand-over).
const BATCH: usize = 128;

/// Control-message space per frame: a timestamp and the drop counter, with headroom.
const CMSG_WORDS: usize = 16;

/// Receive buffers for one `recvmmsg` call, reused for every call.
struct Batch {
    frames: Vec<libc::can_frame>,
    iovs: Vec<libc::iovec>,
    cmsgs: Vec<[u64; CMSG_WORDS]>,
    hdrs: Vec<libc::mmsghdr>,
}

impl Batch {
    fn new() -> Box<Self> {
        // SAFETY: can_frame, iovec and mmsghdr are plain C structs for which all-zero is a
        // valid value; the pointers are set in `recv` before the kernel sees them.
        unsafe {
            Box::new(Self {
                frames: vec![std::mem::zeroed(); BATCH],
                iovs: vec![std::mem::zeroed(); BATCH],
                cmsgs: vec![[0u64; CMSG_WORDS]; BATCH],
                hdrs: vec![std::mem::zeroed(); BATCH],
            })
        }
    }

    /// Up to [`BATCH`] frames in one system call: blocks (up to the socket's read timeout)
    /// for the first, then takes what is already queued (`MSG_WAITFORONE`).
    fn recv(&mut self, fd: i32) -> std::io::Result<Vec<Received>> {
        // SAFETY: every pointer handed to the kernel points into this struct's vectors,
        // which are not resized while the call runs; control messages are walked with the
        // libc CMSG macros within each header's `msg_controllen`.
        unsafe {
            for i in 0..BATCH {
                self.iovs[i] = libc::iovec {
                    iov_base: &mut self.frames[i] as *mut _ as *mut libc::c_void,
                    iov_len: std::mem::size_of::<libc::can_frame>(),
                };
                let h = &mut self.hdrs[i].msg_hdr;
                h.msg_iov = &mut self.iovs[i];
                h.msg_iovlen = 1;
                h.msg_control = self.cmsgs[i].as_mut_ptr() as *mut libc::c_void;
                h.msg_controllen = std::mem::size_of::<[u64; CMSG_WORDS]>() as _;
                h.msg_flags = 0;
                self.hdrs[i].msg_len = 0;
            }
            let n = libc::recvmmsg(
                fd,
                self.hdrs.as_mut_ptr(),
                BATCH as _,
                libc::MSG_WAITFORONE,
                std::ptr::null_mut(),
            );
            if n < 0 {
                return Err(std::io::Error::last_os_error());
            }
            let mut out = Vec::with_capacity(n as usize);
            for i in 0..n as usize {
                if (self.hdrs[i].msg_len as usize) < std::mem::size_of::<libc::can_frame>() {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::InvalidData,
                        "short CAN frame",
                    ));
                }
                let msg = &self.hdrs[i].msg_hdr;
                let mut r = Received {
                    frame: self.frames[i],
                    kernel_ns: None,
                    dropped_total: None,
                };
                let mut c = libc::CMSG_FIRSTHDR(msg);
                while !c.is_null() {
                    let data = libc::CMSG_DATA(c);
                    if (*c).cmsg_level == libc::SOL_SOCKET {
                        if (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                            let ts = std::ptr::read_unaligned(data as *const libc::timespec);
                            r.kernel_ns =
                                Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
                        } else if (*c).cmsg_type == libc::SO_RXQ_OVFL {
                            r.dropped_total = Some(std::ptr::read_unaligned(data as *const u32));
                        }
                    }
                    c = libc::CMSG_NXTHDR(msg, c);
                }
                out.push(r);
            }
            Ok(out)
        }
    }
}

fn error_notices(frame: &libc::can_frame) -> Vec<(&'static str, String)> {
    let id = frame.can_id & CAN_EFF_MASK;
    let Ok(e) = CanErrorFrame::new_error(id, &frame.data[..(frame.can_dlc as usize).min(8)]) else {
        return vec![];
    };
    let err = e.into_error();
    let mut out = vec![];
    for c in err.causes() {
        use socketcan::errors::ErrorCause::*;
        let kind = match c {
            BusOff => "bus_off",
            Restarted => "restarted",
            Controller(_) => "controller_problem",
            NoAck => "no_ack",
            BusError => "bus_error",
            Protocol { .. } => "protocol_violation",
            TransmitTimeout => "transmit_timeout",
            LostArbitration(_) => "lost_arbitration",
            Transceiver { .. } => "transceiver",
            Counters { .. } => continue,
            _ => "unknown_error",
        };
        out.push((kind, format!("{c:?}")));
    }
    out
}

impl CanSource {
    fn notice(&self, kind: &str, detail: String) -> Input {
        Input::Notice {
            t_mono_ns: clock::mono_ns(),
            notice: Notice {
                component: "can".into(),
                kind: kind.into(),
                detail,
                uploaded: None,
            },
            reset: None,
        }
    }

    fn status(&self, c: &Counters, state: &str) -> Input {
        Input::Status {
            t_mono_ns: clock::mono_ns(),
            status: Status {
                component: "can_socket".into(),
                state: state.into(),
                counters: BTreeMap::from([
                    ("frames".to_string(), c.frames as f64),
                    ("error_frames".to_string(), c.error_frames as f64),
                    ("kernel_drops".to_string(), c.kernel_drops as f64),
                    ("queue_drops".to_string(), c.queue_drops as f64),
                    ("opens".to_string(), c.opens as f64),
                    ("gaps".to_string(), c.gaps as f64),
                    ("cpu_s".to_string(), crate::os::cpu::thread_cpu_s()),
                ]),
                detail: self.interface.clone(),
            },
        }
    }

    fn open(&self) -> std::io::Result<CanSocket> {
        let s = CanSocket::open(&self.interface)?;
        s.set_read_timeout(Duration::from_millis(200))?;
        let fd = s.as_raw_fd();
        setsockopt_int(fd, libc::SO_TIMESTAMPNS, 1)?;
        setsockopt_int(fd, libc::SO_RXQ_OVFL, 1)?;
        if setsockopt_int(fd, libc::SO_RCVBUFFORCE, RCVBUF_BYTES).is_err() {
            // Without CAP_NET_ADMIN: as much as net.core.rmem_max allows.
            setsockopt_int(fd, libc::SO_RCVBUF, RCVBUF_BYTES)?;
        }
        if let Some(list) = &self.filters {
            let f: Vec<CanFilter> = list
                .iter()
                .map(|&(id, ext)| {
                    if ext {
                        CanFilter::new(id | CAN_EFF_FLAG, CAN_EFF_MASK | CAN_EFF_FLAG)
                    } else {
                        CanFilter::new(id, CAN_SFF_MASK | CAN_EFF_FLAG)
                    }
                })
                .collect();
            s.set_filters(&f)?;
        }
        s.set_error_filter_accept_all()?;
        Ok(s)
    }

    pub fn run(self, tx: Sender<Input>, stop: Arc<AtomicBool>) {
        let mut reopen = Reopen::default();
        let mut c = Counters::default();
        let mut last_status = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let sock = match self.open() {
                Ok(s) => s,
                Err(e) => {
                    if !reopen.reported() {
                        tracing::warn!("{}: cannot open ({e}); retrying", self.interface);
                        let _ =
                            tx.send(self.notice("open_failed", format!("{}: {e}", self.interface)));
                        let _ = tx.send(self.status(&c, "waiting"));
                    }
                    reopen.failed(&stop);
                    continue;
                }
            };
            c.opens += 1;
            reopen.opened();
            tracing::info!("{}: open", self.interface);
            if tx
                .send(self.notice("opened", self.interface.clone()))
                .is_err()
            {
                return;
            }
            let Some(reason) = self.read(&sock, &tx, &stop, &mut c, &mut last_status) else {
                return; // stopped, or the pipeline hung up
            };
            c.gaps += 1;
            tracing::warn!("{}: lost ({reason}); reopening", self.interface);
            let _ = tx.send(self.notice("gap", format!("{}: {reason}", self.interface)));
            let _ = tx.send(self.status(&c, "reopening"));
            drop(sock);
            reopen.lost(&stop);
        }
    }

    /// Read frames until the socket fails (`Some(why)`) or `stop` is set or the pipeline hangs
    /// up (`None`); a status goes out every second.
    ///
    /// Frames go to the pipeline as one batch per hand-over (the `recvmmsg` calls until one
    /// comes back less than full). On a busy bus (more than [`LINGER_ABOVE_FPS`] in the last
    /// second) the thread waits between reads — [`LINGER`] while the live view has a client,
    /// [`LINGER_UNWATCHED`] otherwise — so that it and the pipeline wake a hundred or a few
    /// hundred times a second instead of once per frame:
    /// measured with the simulator at 8 000 frames/s, a wake-up costs this machine's daemon
    /// thread 8–22 µs (batches every 1 ms: 5.1 % of a core, every 2 ms: 4.0 %, every 10 ms:
    /// 2.5 %, before the per-frame cuts of issue 18). The kernel keeps the frames meanwhile
    /// (4 MiB buffer, ~60 000 frames) with their own receive timestamps, so timing is
    /// unchanged; the live view sees a frame up to [`LINGER`] later (`bench live` hands its
    /// frames over the same way, and its p99 stays under 5 ms). Unwatched, a 10 ms linger
    /// instead of 3 ms took the daemon's threads from 1.85–2.15 % to 1.50–1.65 % of a core
    /// at 8 000 frames/s (`bench daemon-cpu`, 2 runs each, alternating, issue 18).
    fn read(
        &self,
        sock: &CanSocket,
        tx: &Sender<Input>,
        stop: &AtomicBool,
        c: &mut Counters,
        last_status: &mut u64,
    ) -> Option<String> {
        let (fd, name) = (
            sock.as_raw_fd(),
            std::sync::Arc::from(self.interface.as_str()),
        );
        let mut batch = Batch::new();
        let mut dropped_seen: Option<u32> = None;
        let mut offset_at = 0u64;
        let mut rt_minus_mono: i128 = 0;
        let (mut frames_at_status, mut busy) = (c.frames, false);
        let mut inputs = Vec::new();
        loop {
            if stop.load(Ordering::Relaxed) {
                hand_over(tx, &mut inputs, c)?;
                return None;
            }
            let now = clock::mono_ns();
            if now.saturating_sub(*last_status) > 1_000_000_000 {
                offset_at = 0; // and re-read the clocks at least once a second
                busy = c.frames - frames_at_status > LINGER_ABOVE_FPS;
                frames_at_status = c.frames;
                *last_status = now;
                tx.send(self.status(c, "open")).ok()?;
            }
            let received = match batch.recv(fd) {
                Ok(r) => r,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    // What full reads gathered goes now (exactly a full read, then a pause).
                    hand_over(tx, &mut inputs, c)?;
                    continue;
                }
                Err(e) => return Some(e.to_string()),
            };
            // rt − mono changes only when the clock is stepped or slewed: refresh it every
            // 100 ms rather than reading both clocks for every frame.
            let mono = clock::mono_ns();
            if mono.saturating_sub(offset_at) > 100_000_000 {
                offset_at = mono;
                rt_minus_mono = clock::wall_ns() as i128 - mono as i128;
            }
            let wall = (mono as i128 + rt_minus_mono).max(0) as u64;
            let full = received.len() == BATCH;
            for r in received {
                if let Some(total) = r.dropped_total {
                    let prev = dropped_seen.unwrap_or(0);
                    if total > prev {
                        c.kernel_drops += (total - prev) as u64;
                        let detail = format!(
                            "{} frames dropped by the kernel (socket buffer full)",
                            total - prev
                        );
                        inputs.push(self.notice("kernel_drops", detail));
                    }
                    dropped_seen = Some(total);
                }
                let k = r.kernel_ns.unwrap_or(wall);
                let t_mono = (mono as i128 - (wall as i128 - k as i128)).max(0) as u64;
                let frame = frame_of(&name, &r.frame);
                if frame.error {
                    c.error_frames += 1;
                    for (kind, detail) in error_notices(&r.frame) {
                        tracing::warn!("{}: {kind}: {detail}", self.interface);
                        inputs.push(self.notice(kind, format!("{}: {detail}", self.interface)));
                    }
                } else {
                    c.frames += 1;
                }
                inputs.push(Input::Can {
                    t_mono_ns: t_mono,
                    kernel_ns: Some(k),
                    frame,
                });
            }
            if full && inputs.len() < 8 * BATCH {
                continue; // more are waiting: read them into the same hand-over
            }
            hand_over(tx, &mut inputs, c)?;
            if busy {
                std::thread::sleep(linger(self.watched.as_ref()));
            }
        }
    }
}

/// Send what was read as one batch (nothing when empty); `None` when the pipeline hung up. A
/// full queue drops the batch and counts its frames.
fn hand_over(tx: &Sender<Input>, inputs: &mut Vec<Input>, c: &mut Counters) -> Option<()> {
    if inputs.is_empty() {
        return Some(());
    }
    let n = inputs.len() as u64;
    match tx.try_send(Input::Batch(std::mem::take(inputs))) {
        Ok(()) => Some(()),
        Err(TrySendError::Full(_)) => {
            c.queue_drops += n;
            Some(())
        }
        Err(TrySendError::Disconnected(_)) => None,
    }
}

/// Above this many frames in the last second the reader waits between reads.
const LINGER_ABOVE_FPS: u64 = 1_000;
/// The wait between reads of a busy bus while the live view has a client.
pub const LINGER: Duration = Duration::from_millis(3);
/// The wait between reads of a busy bus when nobody watches: the GNSS's 100 Hz period, so
/// the pipeline, which wakes for every fix anyway, wakes for CAN at most as often.
pub const LINGER_UNWATCHED: Duration = Duration::from_millis(10);

/// The wait between reads of a busy bus.
pub fn linger(watched: Option<&super::Watched>) -> Duration {
    match watched {
        Some(w) if w() => LINGER,
        _ => LINGER_UNWATCHED,
    }
}

/// The frame the kernel gave, as the event model's CAN frame (ID, flags, data).
fn frame_of(interface: &std::sync::Arc<str>, f: &libc::can_frame) -> CanFrame {
    let id_word = f.can_id;
    let ext = id_word & CAN_EFF_FLAG != 0;
    let is_err = id_word & CAN_ERR_FLAG != 0;
    let rtr = id_word & CAN_RTR_FLAG != 0;
    let dlc = (f.can_dlc as usize).min(8);
    let id = if ext || is_err {
        id_word & CAN_EFF_MASK
    } else {
        id_word & CAN_SFF_MASK
    };
    let data = if rtr { &[][..] } else { &f.data[..dlc] };
    let mut frame = CanFrame::on(interface.clone(), id, ext, data);
    frame.rtr = rtr;
    if rtr {
        frame.dlc = Some(f.can_dlc as u32);
    }
    frame.error = is_err;
    frame
}
