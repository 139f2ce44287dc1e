//! Runs inside the test VM (tests/vm/run.sh boots it): a real kernel's vcan, roadlog's CAN
//! source, pipeline and recorder. Sends 100 000 frames in bursts, takes the interface down and
//! up, injects a bus-off error frame, unplugs and replugs a serial VBOX (a pseudo-terminal
//! closed and reopened behind the same name) while CAN frames keep coming, then reads the
//! recording back and prints one line `VMRESULT {json}` for the host-side test
//! (tests/it/can_vm.rs) to check.

#[path = "../tests/it/common/vbox.rs"]
mod vbox;

use roadlog::core::decode::gnss::Protocol;
use roadlog::core::event::Payload;
use roadlog::core::stream::StreamOptions;
use roadlog::os::clock;
use roadlog::os::shutdown::Signals;
use roadlog::runtime::pipeline::{Pipeline, PipelineOptions};
use roadlog::sinks::mcap::{Recorder, RecorderConfig};
use roadlog::sources::can::CanSource;
use roadlog::sources::replay::Replay;
use roadlog::sources::serial::SerialSource;
use socketcan::{CanDataFrame, CanInterface, CanSocket, EmbeddedFrame, Socket, StandardId};
use std::os::fd::AsRawFd;
use std::time::Duration;

const FRAMES: u32 = 100_000;
const BURST: u32 = 1_000;

fn send_all(sock: &CanSocket, from: u32, to: u32) -> u64 {
    let mut retries = 0;
    for i in from..to {
        let id = StandardId::new(0x100 + (i % 16) as u16).expect("id");
        let mut data = i.to_le_bytes().to_vec();
        data.extend_from_slice(&[0xa5, 0x5a, (i >> 8) as u8, i as u8]);
        let f = CanDataFrame::new(id, &data).expect("frame");
        while sock.write_frame(&f).is_err() {
            retries += 1;
            std::thread::sleep(Duration::from_micros(200));
        }
        if (i + 1) % BURST == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    retries
}

/// Send `rate` frames/s for `secs` seconds (sequence numbers from `from`), paced per ms.
fn pace(sock: &CanSocket, from: u32, rate: u32, secs: u32) -> u32 {
    let start = std::time::Instant::now();
    let n = rate * secs;
    for k in 0..n {
        let due = Duration::from_secs_f64(k as f64 / rate as f64);
        if let Some(w) = due.checked_sub(start.elapsed()) {
            std::thread::sleep(w);
        }
        let i = from + k;
        let id = StandardId::new(0x100 + (i % 16) as u16).expect("id");
        let mut data = i.to_le_bytes().to_vec();
        data.extend_from_slice(&[0xa5, 0x5a, (i >> 8) as u8, i as u8]);
        let f = CanDataFrame::new(id, &data).expect("frame");
        while sock.write_frame(&f).is_err() {
            std::thread::sleep(Duration::from_micros(200));
        }
    }
    n
}

/// A VBOX 3i frame with the fix time `t` (UTC ns).
fn vbox_frame(t: u64) -> Vec<u8> {
    vbox::VboxFrame::at_utc_ns(t)
        .position(12.97, 77.59)
        .speed(5.0)
        .bytes()
}

/// A pseudo-terminal behind the name `link` (as udev's `/dev/serial/by-id/` link).
fn plug(link: &std::path::Path) -> (serialport::TTYPort, serialport::TTYPort) {
    let (master, slave) = serialport::TTYPort::pair().expect("pty pair");
    let name = serialport::SerialPort::name(&slave).expect("pty name");
    let _ = std::fs::remove_file(link);
    std::os::unix::fs::symlink(&name, link).expect("symlink");
    (master, slave)
}

/// The serial VBOX: `n` frames at 100 Hz into the plugged pty, then unplugged (both ends
/// closed), 0.5 s later plugged back (a new pty behind the same name) and `n` more frames.
/// Returns the frames sent.
fn serial_unplug_replug(
    link: &std::path::Path,
    first: (serialport::TTYPort, serialport::TTYPort),
    n: u64,
) -> u64 {
    use std::io::Write;
    let mut k = 0;
    let mut pair = Some(first);
    for round in 0..2 {
        let (mut master, slave) = match pair.take() {
            Some(p) => p,
            None => plug(link),
        };
        if round == 1 {
            std::thread::sleep(Duration::from_millis(1500)); // the source's backoff reopens it
        }
        for _ in 0..n {
            // The fix time is now, on the 10 ms grid, as a receiver's would be.
            let now = clock::sample().wall_ns;
            let _ = master.write_all(&vbox_frame(now - now % 10_000_000));
            k += 1;
            std::thread::sleep(Duration::from_millis(10));
        }
        std::thread::sleep(Duration::from_millis(300)); // read before the unplug
        drop(master);
        drop(slave);
        std::thread::sleep(Duration::from_millis(500));
    }
    k
}

/// A bus-off error frame, written raw (socketcan's frame types do not send error frames).
fn inject_bus_off(sock: &CanSocket) -> bool {
    // SAFETY: writing one can_frame struct to a raw CAN socket.
    unsafe {
        let mut f: libc::can_frame = std::mem::zeroed();
        f.can_id = 0x2000_0000 | 0x0000_0040; // CAN_ERR_FLAG | CAN_ERR_BUSOFF
        f.can_dlc = 8;
        let n = libc::write(
            sock.as_raw_fd(),
            &f as *const _ as *const libc::c_void,
            std::mem::size_of::<libc::can_frame>(),
        );
        n == std::mem::size_of::<libc::can_frame>() as isize
    }
}

/// Frames per second on each of the four buses of the four-interface run, and its length.
const FOUR_RATE: u32 = 2_000;
const FOUR_SECS: u32 = 5;

/// Four vcan interfaces, a CAN source each (as `[can] interface = [four names]` runs them),
/// one pipeline and recorder: every bus paced at [`FOUR_RATE`] frames/s at once. Returns
/// the part of the result about it: per interface frames sent and recorded, in order, and
/// the sources' drops and CPU.
fn four_interfaces() -> serde_json::Value {
    let names = ["vcan0", "vcan1", "vcan2", "vcan3"];
    for n in &names[1..] {
        match CanInterface::create_vcan(n, None) {
            Ok(i) => i.bring_up().expect("vcan up"),
            Err(e) => return serde_json::json!({"error": format!("create_vcan {n}: {e:?}")}),
        }
    }
    let dir = std::path::PathBuf::from("/tmp/rec4");
    let (rec, _) =
        Recorder::start(RecorderConfig::new(&dir), Default::default()).expect("recorder");
    let pipeline = Pipeline::new(clock::sample(), PipelineOptions::default(), Some(rec));
    let signals = Signals::default();
    let (tx, rx) = crossbeam_channel::bounded(16_384);
    let sources: Vec<_> = names
        .iter()
        .map(|n| {
            let (tx, stop, n) = (tx.clone(), signals.stop.clone(), n.to_string());
            std::thread::spawn(move || {
                CanSource {
                    interface: n,
                    filters: None,
                    watched: None,
                }
                .run(tx, stop)
            })
        })
        .collect();
    let sig = signals.clone();
    let pipe = std::thread::spawn(move || pipeline.run(rx, &sig));
    std::thread::sleep(Duration::from_millis(800)); // the sources open their sockets
    let senders: Vec<_> = names
        .iter()
        .map(|n| {
            let n = n.to_string();
            std::thread::spawn(move || {
                let sock = CanSocket::open(&n).expect("sender socket");
                pace(&sock, 0, FOUR_RATE, FOUR_SECS)
            })
        })
        .collect();
    let sent: Vec<u32> = senders
        .into_iter()
        .map(|h| h.join().expect("sender"))
        .collect();
    std::thread::sleep(Duration::from_millis(1500));
    signals
        .stop
        .store(true, std::sync::atomic::Ordering::Relaxed);
    drop(tx);
    let summary = pipe.join().expect("pipeline");
    for s in sources {
        let _ = s.join();
    }
    let mut seq: std::collections::BTreeMap<String, Vec<u32>> = Default::default();
    let mut status: std::collections::BTreeMap<String, serde_json::Value> = Default::default();
    for r in Replay::open(&summary.files).expect("replay") {
        match r.envelope().map(|e| e.payload) {
            Some(Payload::CanFrame(f)) if !f.error && f.data.len() == 8 => {
                let b = &f.data;
                seq.entry(f.interface.to_string())
                    .or_default()
                    .push(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
            }
            Some(Payload::Status(s)) if s.component == "can_socket" => {
                status.insert(
                    s.detail.clone(),
                    serde_json::to_value(&s.counters).unwrap_or_default(),
                );
            }
            _ => {}
        }
    }
    let per: Vec<serde_json::Value> = names
        .iter()
        .zip(&sent)
        .map(|(n, sent)| {
            let s = seq.get(*n).cloned().unwrap_or_default();
            serde_json::json!({
                "interface": n,
                "sent": sent,
                "recorded": s.len(),
                "in_order": s.windows(2).all(|w| w[1] == w[0] + 1) && s.first() == Some(&0),
                "socket_status": status.get(*n),
            })
        })
        .collect();
    serde_json::json!({"rate_fps_each": FOUR_RATE, "seconds": FOUR_SECS, "interfaces": per})
}

fn main() {
    let iface = match CanInterface::create_vcan("vcan0", None) {
        Ok(i) => i,
        Err(e) => {
            println!("VMRESULT {{\"error\":\"create_vcan: {e:?}\"}}");
            return;
        }
    };
    iface.bring_up().expect("vcan0 up");
    let dir = std::path::PathBuf::from("/tmp/rec");
    let (rec, _) =
        Recorder::start(RecorderConfig::new(&dir), Default::default()).expect("recorder");
    let pipeline = Pipeline::new(
        clock::sample(),
        PipelineOptions {
            stream: StreamOptions {
                gnss_protocol: Protocol::Vbox3i,
                dbc: None,
                ..Default::default()
            },
            ..Default::default()
        },
        Some(rec),
    );
    let signals = Signals::default();
    let (tx, rx) = crossbeam_channel::bounded(16_384);
    let stop = signals.stop.clone();
    let can_tx = tx.clone();
    let source = std::thread::spawn(move || {
        let tx = can_tx;
        CanSource {
            interface: "vcan0".into(),
            filters: None,
            watched: None,
        }
        .run(tx, stop)
    });
    let link = std::path::PathBuf::from("/tmp/vbox");
    let first_pty = plug(&link);
    let serial = {
        let (tx, stop, link) = (tx.clone(), signals.stop.clone(), link.clone());
        std::thread::spawn(move || {
            SerialSource {
                path: link,
                baud: 115_200,
                source: 0,
                ublox: None,
            }
            .run(tx, stop)
        })
    };
    let sig = signals.clone();
    let pipe = std::thread::spawn(move || pipeline.run(rx, &sig));
    std::thread::sleep(Duration::from_millis(500)); // the source opens its socket
    let sender = CanSocket::open("vcan0").expect("sender socket");
    let mut retries = send_all(&sender, 0, FRAMES / 2);
    std::thread::sleep(Duration::from_millis(300));
    let injected = inject_bus_off(&sender);
    std::thread::sleep(Duration::from_millis(300));
    // Interface down and up: the source sees an error, records a gap and reopens.
    iface.bring_down().expect("down");
    std::thread::sleep(Duration::from_millis(500));
    iface.bring_up().expect("up");
    std::thread::sleep(Duration::from_millis(2000));
    let sender = CanSocket::open("vcan0").expect("sender socket after up");
    retries += send_all(&sender, FRAMES / 2, FRAMES);
    std::thread::sleep(Duration::from_millis(1500));
    // The serial VBOX unplugged and plugged back while 1 000 CAN frames/s keep coming: the
    // CAN recording must not notice (no CAN event, every frame in order).
    let serial_t0 = clock::sample().wall_ns;
    let gnss_writer = {
        let link = link.clone();
        std::thread::spawn(move || serial_unplug_replug(&link, first_pty, 150))
    };
    let serial_can = pace(&sender, FRAMES, 1_000, 5);
    let gnss_sent = gnss_writer.join().expect("serial writer");
    let serial_t1 = clock::sample().wall_ns;
    std::thread::sleep(Duration::from_millis(500));
    // A full 1 Mbit/s bus: 8 000 frames/s for 5 s, paced; the source's own CPU time (on its
    // status channel, once a second) over that time is its load. Under TCG it is inflated.
    let load_frames = pace(&sender, FRAMES + serial_can, 8_000, 5);
    std::thread::sleep(Duration::from_millis(1500));
    signals
        .stop
        .store(true, std::sync::atomic::Ordering::Relaxed);
    drop(tx);
    let summary = pipe.join().expect("pipeline");
    let _ = source.join();
    let _ = serial.join();

    let mut seq = vec![];
    let mut kernel_ts = vec![];
    let mut kinds = std::collections::BTreeMap::<String, u32>::new();
    let mut last_socket_status = serde_json::Value::Null;
    let mut serial_kinds = std::collections::BTreeMap::<String, u32>::new();
    let mut can_events_during_serial_unplug = 0u32;
    let mut gnss_recorded = 0u64;
    let mut other_events: Vec<String> = vec![];
    // (log_time s, cpu_s) of every can_socket status, to find the load phase's CPU use.
    let mut cpu_samples: Vec<(f64, f64)> = vec![];
    for r in Replay::open(&summary.files).expect("replay") {
        // publish_time is the kernel timestamp (it equals log_time when the clocks agree,
        // so read it from the record, not from the envelope's optional source time).
        let ts = r.publish_time_ns;
        match r.envelope().map(|e| e.payload) {
            Some(Payload::CanFrame(f)) if !f.error => {
                let b = &f.data;
                if b.len() == 8 {
                    seq.push(u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
                    kernel_ts.push(ts);
                }
            }
            Some(Payload::Event(n)) if n.component == "can" => {
                if (serial_t0..serial_t1).contains(&r.log_time_ns) {
                    can_events_during_serial_unplug += 1;
                }
                *kinds.entry(n.kind).or_insert(0) += 1;
            }
            Some(Payload::Event(n)) if n.component == "gnss0" => {
                *serial_kinds.entry(n.kind).or_insert(0) += 1;
            }
            Some(Payload::Gnss(_)) => gnss_recorded += 1,
            Some(Payload::Event(n)) if n.component == "clock" || n.component == "recorder" => {
                other_events.push(format!("{} {}: {}", n.component, n.kind, n.detail));
            }
            Some(Payload::Status(s)) if s.component == "can_socket" => {
                if let Some(c) = s.counters.get("cpu_s") {
                    cpu_samples.push((r.log_time_ns as f64 / 1e9, *c));
                }
                last_socket_status = serde_json::to_value(&s.counters).unwrap_or_default();
            }
            _ => {}
        }
    }
    let in_order = seq.windows(2).all(|w| w[1] == w[0] + 1);
    // The load phase is the last 5 s of frames: take the status samples inside it.
    let load_start_t = kernel_ts
        .get(seq.len().saturating_sub(load_frames as usize))
        .map_or(0.0, |&t| t as f64 / 1e9);
    let inside: Vec<&(f64, f64)> = cpu_samples
        .iter()
        .filter(|(t, _)| *t >= load_start_t && *t <= load_start_t + 5.0)
        .collect();
    let load_cpu_fraction = match (inside.first(), inside.last()) {
        (Some(a), Some(b)) if b.0 > a.0 => Some((b.1 - a.1) / (b.0 - a.0)),
        _ => None,
    };
    let ts_monotonic = kernel_ts.windows(2).all(|w| w[1] >= w[0]);
    let four = four_interfaces();
    let uname = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
    let out = serde_json::json!({
        "kernel": uname.trim(),
        "sent": FRAMES + serial_can + load_frames,
        "load_rate_fps": 8000,
        "load_cpu_fraction_of_one_core": load_cpu_fraction,
        "send_retries": retries,
        "recorded": seq.len(),
        "first": seq.first(),
        "last": seq.last(),
        "in_order": in_order,
        "kernel_ts_monotonic": ts_monotonic,
        "kernel_ts_present": kernel_ts.iter().all(|&t| t > 0),
        "bus_off_injected": injected,
        "events": kinds,
        "socket_status": last_socket_status,
        "files": summary.files.len(),
        "four_interfaces": four,
        "clock_and_recorder_events": other_events,
        "serial": {
            "sent": gnss_sent,
            "recorded": gnss_recorded,
            "events": serial_kinds,
            "can_frames_meanwhile": serial_can,
            "can_events_meanwhile": can_events_during_serial_unplug,
        },
    });
    println!("VMRESULT {out}");
}
