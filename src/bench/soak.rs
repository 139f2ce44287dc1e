//! `roadlog bench soak`: the whole daemon for many hours of simulated vehicle data at full
//! speed — 100 Hz `$VBOX3i` frames and dyno CAN at 1 kHz through the decoders, time base,
//! analyses, recorder (with its folder quota) and live server — run as a child process and
//! watched from outside through `/proc`: resident memory per segment of data time (the
//! curve), CPU seconds per data hour (what it would cost at real-time rates), and counts
//! that show nothing was lost. The simulator's own CPU is measured alone on the same data, so
//! the daemon's share can be told apart.
//!
//! A warm-up (default 2 h of data: the simulated session — drive cycle, coast-downs, dyno
//! sweep — takes 1.54 h) runs first and is printed but not judged: the first hour of a cold
//! daemon has seen no dyno sweep, file rotation or quota yet, so it is not a baseline for
//! "flat". Flat means the max RSS of the last hour is within 5 % of the first hour after it.

use serde::Serialize;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// Frames per second of the simulated dyno CAN bus.
pub const CAN_HZ: u32 = 1000;
/// Fixes per second of the simulated VBOX.
pub const GNSS_HZ: u64 = 100;

#[derive(Debug, Clone, Serialize)]
pub struct Segment {
    /// Data time at the end of the segment (s).
    pub data_end_s: f64,
    pub max_rss_kib: u64,
    /// Child CPU (user + system) spent while in this segment (s).
    pub cpu_s: f64,
    pub wall_s: f64,
    /// Part of the warm-up (not judged).
    pub warmup: bool,
}

#[derive(Debug, Clone, Serialize)]
pub struct SoakReport {
    pub hours: f64,
    pub warmup_hours: f64,
    pub segment_s: f64,
    pub segments: Vec<Segment>,
    pub wall_s: f64,
    pub cpu_s: f64,
    pub max_rss_kib: u64,
    pub expected_fixes: u64,
    pub expected_can_frames: u64,
    /// What the simulator sent, and what the pipeline decoded of it.
    pub sent_vbox_frames: u64,
    pub sent_can_frames: u64,
    pub fixes: u64,
    pub can_frames: u64,
    pub recorder_written: u64,
    pub recorder_dropped: u64,
    pub files_deleted_for_quota: u64,
    /// The live server's queue (no client connected): what it dropped when full. At full
    /// speed it falls behind by design (it never slows the recorder); at real time it drops
    /// nothing.
    pub live_queued: u64,
    pub live_dropped: u64,
    /// Messages in the files still on disk (their summary statistics).
    pub messages_in_kept_files: u64,
    /// The simulator alone generating one hour of the same data (s of CPU).
    pub sim_cpu_s_per_hour: f64,
    /// max RSS of the last segment / of the first after the warm-up (the target: within 5 %).
    pub rss_last_over_first: f64,
    /// max RSS of the last segment / of the very first, cold one (for the record).
    pub rss_last_over_cold_start: f64,
    pub cpu_s_per_data_hour: f64,
    /// Share of one core at real-time rates estimated from the full-speed CPU per data hour,
    /// daemon + simulator, and daemon alone. At full speed threads spin on each other and
    /// wake-ups are few, so this is only an estimate; see `measured_real_time_core_share`.
    pub core_share_real_time: f64,
    pub core_share_real_time_without_sim: f64,
    /// Measured: the same daemon (+ simulator) run at real time for `real_time_s`, its CPU
    /// over that time. `None` when not run (`--realtime-s 0`).
    pub real_time_s: f64,
    pub measured_real_time_core_share: Option<f64>,
}

/// CPU seconds of the simulator alone generating `seconds` of the soak's data (its frames
/// built and handed to a channel whose reader drops them).
fn sim_alone_cpu_s(seconds: f64) -> anyhow::Result<f64> {
    use crate::core::decode::dbc::DbcDecoder;
    use crate::sources::sim::SimSource;
    use crate::sources::sim::scenario::SimParams;
    let (tx, rx) = crossbeam_channel::bounded(8192);
    let sink = std::thread::spawn(move || for _ in rx {});
    let sim = SimSource {
        params: SimParams::new(crate::core::analysis::setup::Vehicle::default()),
        start: crate::os::clock::sample(),
        speedup: None,
        duration_s: Some(seconds),
        dbc: DbcDecoder::from_text(crate::config::BUILTIN_DYNO_DBC)?,
        repeat: true,
        can_hz: Some(CAN_HZ),
        can_buses: 1,
        progress_every_s: None,
        watched: None,
    };
    let cpu = std::thread::spawn(move || {
        let t0 = crate::os::cpu::thread_cpu_s();
        sim.run(tx);
        crate::os::cpu::thread_cpu_s() - t0
    })
    .join()
    .map_err(|_| anyhow::anyhow!("simulator thread failed"))?;
    let _ = sink.join();
    Ok(cpu)
}

/// Messages in the MCAP files of `dir` (from each file's statistics record).
fn messages_in(dir: &Path) -> anyhow::Result<u64> {
    let mut n = 0;
    for e in std::fs::read_dir(dir)? {
        let p = e?.path();
        if p.extension().is_some_and(|x| x == "mcap") {
            let bytes = std::fs::read(&p)?;
            let s = mcap::Summary::read(&bytes)?
                .ok_or_else(|| anyhow::anyhow!("{}: no summary", p.display()))?;
            n += s.stats.map_or(0, |s| s.message_count);
        }
    }
    Ok(n)
}

fn number_after(line: &str, key: &str) -> Option<u64> {
    let i = line.find(key)?;
    line[..i].split_whitespace().last()?.parse().ok()
}

/// Run the soak: `hours` of data, memory and CPU per `segment_s` of data time.
/// The daemon with the simulated vehicle at real time for `seconds`: its share of one core.
fn real_time_core_share(seconds: f64) -> anyhow::Result<f64> {
    let dir = std::env::temp_dir().join(format!("roadlog-soak-rt-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let cpu0 = crate::os::cpu::children_cpu_s();
    let status = Command::new(std::env::current_exe()?)
        .args([
            "demo",
            "--quiet",
            "--realtime",
            "--repeat",
            "--live",
            "127.0.0.1:0",
        ])
        .arg("--can-hz")
        .arg(CAN_HZ.to_string())
        .arg("--duration")
        .arg(format!("{seconds}s"))
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()?;
    let _ = std::fs::remove_dir_all(&dir);
    if !status.success() {
        anyhow::bail!("the real-time run failed ({status})");
    }
    Ok((crate::os::cpu::children_cpu_s() - cpu0) / seconds)
}

pub fn soak(
    hours: f64,
    warmup_hours: f64,
    segment_s: f64,
    max_total_gb: f64,
    real_time_s: f64,
) -> anyhow::Result<SoakReport> {
    let dir = std::env::temp_dir().join(format!("roadlog-soak-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let warmup_s = warmup_hours * 3600.0;
    let duration_s = (hours + warmup_hours) * 3600.0;
    let exe = std::env::current_exe()?;
    let wall0 = Instant::now();
    let mut child = Command::new(exe)
        .args([
            "demo",
            "--quiet",
            "--speedup",
            "max",
            "--repeat",
            "--live",
            "127.0.0.1:0",
        ])
        .arg("--can-hz")
        .arg(CAN_HZ.to_string())
        .arg("--duration")
        .arg(format!("{duration_s}s"))
        .arg("--progress-every-s")
        .arg((segment_s / 10.0).to_string())
        .args(["--max-file-mb", "200"])
        .arg("--max-total-gb")
        .arg(max_total_gb.to_string())
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    let pid = child.id();
    // Data time reached, in ms, as the simulator reports it.
    let data_ms = Arc::new(AtomicU64::new(0));
    let stderr = child
        .stderr
        .take()
        .ok_or_else(|| anyhow::anyhow!("no stderr"))?;
    let reader = {
        let data_ms = data_ms.clone();
        std::thread::spawn(move || {
            let mut other = vec![];
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                match line
                    .strip_prefix("sim progress t_s=")
                    .and_then(|r| r.split_whitespace().next()?.parse::<f64>().ok())
                {
                    Some(t) => data_ms.store((t * 1000.0) as u64, Ordering::Relaxed),
                    None => other.push(line),
                }
            }
            other
        })
    };
    let mut segments: Vec<Segment> = vec![];
    let (mut seg_rss, mut seg_cpu0, mut seg_wall0) = (0u64, 0.0, Instant::now());
    let mut last_cpu = 0.0;
    let status = loop {
        if let Some(st) = child.try_wait()? {
            break st;
        }
        let t = data_ms.load(Ordering::Relaxed) as f64 / 1000.0;
        let (rss, cpu) = (
            crate::os::memory::process_rss_kib(pid),
            crate::os::cpu::process_cpu_s(pid),
        );
        if let Some(c) = cpu {
            last_cpu = c;
        }
        let seg_end = (segments.len() + 1) as f64 * segment_s;
        if t >= seg_end - 1e-6 {
            segments.push(Segment {
                data_end_s: seg_end,
                max_rss_kib: seg_rss,
                cpu_s: last_cpu - seg_cpu0,
                wall_s: seg_wall0.elapsed().as_secs_f64(),
                warmup: seg_end <= warmup_s + 1e-6,
            });
            (seg_rss, seg_cpu0, seg_wall0) = (0, last_cpu, Instant::now());
        }
        seg_rss = seg_rss.max(rss.unwrap_or(0));
        std::thread::sleep(Duration::from_millis(20));
    };
    let wall_s = wall0.elapsed().as_secs_f64();
    let log = reader.join().unwrap_or_default();
    let mut out = String::new();
    if let Some(mut o) = child.stdout.take() {
        std::io::Read::read_to_string(&mut o, &mut out)?;
    }
    if !status.success() {
        let _ = std::fs::remove_dir_all(&dir);
        anyhow::bail!("the daemon failed ({status}): {}", log.join("\n"));
    }
    // The last partial segment (the run ends at the whole duration).
    if segments
        .last()
        .is_none_or(|s| s.data_end_s < duration_s - 1e-6)
        && seg_rss > 0
    {
        segments.push(Segment {
            data_end_s: duration_s,
            max_rss_kib: seg_rss,
            cpu_s: last_cpu - seg_cpu0,
            wall_s: seg_wall0.elapsed().as_secs_f64(),
            warmup: false,
        });
    }
    let line = |key: &str| out.lines().find(|l| l.contains(key)).unwrap_or("");
    let sim_line = line("GNSS fixes");
    let rec_line = line("messages written");
    let sent_line = line("simulator: sent");
    let sent_vbox_frames = number_after(sent_line, "VBOX frames").unwrap_or(0);
    let sent_can_frames = number_after(sent_line, "CAN frames").unwrap_or(0);
    let fixes = number_after(sim_line, "GNSS fixes").unwrap_or(0);
    let can_frames = number_after(sim_line, "CAN frames").unwrap_or(0);
    let recorder_written = number_after(rec_line, "messages written").unwrap_or(0);
    let recorder_dropped = number_after(rec_line, "dropped").unwrap_or(u64::MAX);
    let files_deleted_for_quota = number_after(rec_line, "old file(s)").unwrap_or(0);
    let live_line = line("queued for the live view");
    let live_queued = number_after(live_line, "envelopes queued").unwrap_or(0);
    let live_dropped = number_after(live_line, "dropped").unwrap_or(0);
    let messages_in_kept_files = messages_in(&dir)?;
    let _ = std::fs::remove_dir_all(&dir);
    // The whole child's CPU, from the kernel's accounting of waited-for children.
    let cpu_s = crate::os::cpu::children_cpu_s();
    let measured_real_time_core_share = if real_time_s > 0.0 {
        Some(real_time_core_share(real_time_s)?)
    } else {
        None
    };
    let sim_cpu_s_per_hour =
        sim_alone_cpu_s(3600.0_f64.min(duration_s))? * 3600.0 / 3600.0_f64.min(duration_s);
    let cpu_s_per_data_hour = cpu_s / (hours + warmup_hours);
    let cold = segments.first().map_or(0, |s| s.max_rss_kib);
    let first = segments
        .iter()
        .find(|s| !s.warmup)
        .map_or(0, |s| s.max_rss_kib);
    let last = segments.last().map_or(0, |s| s.max_rss_kib);
    let ratio = |a: u64, b: u64| if b > 0 { a as f64 / b as f64 } else { f64::NAN };
    Ok(SoakReport {
        hours,
        warmup_hours,
        segment_s,
        max_rss_kib: segments.iter().map(|s| s.max_rss_kib).max().unwrap_or(0),
        wall_s,
        cpu_s,
        expected_fixes: (duration_s as u64) * GNSS_HZ,
        expected_can_frames: (duration_s as u64) * CAN_HZ as u64,
        sent_vbox_frames,
        sent_can_frames,
        fixes,
        can_frames,
        recorder_written,
        recorder_dropped,
        files_deleted_for_quota,
        live_queued,
        live_dropped,
        messages_in_kept_files,
        sim_cpu_s_per_hour,
        rss_last_over_first: ratio(last, first),
        rss_last_over_cold_start: ratio(last, cold),
        cpu_s_per_data_hour,
        core_share_real_time: cpu_s_per_data_hour / 3600.0,
        core_share_real_time_without_sim: (cpu_s_per_data_hour - sim_cpu_s_per_hour) / 3600.0,
        real_time_s,
        measured_real_time_core_share,
        segments,
    })
}

/// Print the report; exit code 1 when a target is missed.
pub fn print(r: &SoakReport, json: bool) -> anyhow::Result<u8> {
    // Expected counts are printed for orientation (the simulator's last sample may fall a hair
    // either side of the duration); loss is what was sent and not decoded or not recorded.
    let lost = r.fixes != r.sent_vbox_frames
        || r.can_frames != r.sent_can_frames
        || r.recorder_dropped != 0;
    let flat = (r.rss_last_over_first - 1.0).abs() <= 0.05;
    let small = r.max_rss_kib < 30 * 1024;
    let cheap = r
        .measured_real_time_core_share
        .unwrap_or(r.core_share_real_time)
        < 0.02;
    if json {
        println!("{}", serde_json::to_string_pretty(r)?);
    } else {
        println!(
            "soak: {:.1} h of data after {:.1} h of warm-up (100 Hz VBOX 3i + {CAN_HZ} Hz dyno CAN, analyses, recorder, live server) in {:.0} s",
            r.hours, r.warmup_hours, r.wall_s
        );
        println!("  data time   max RSS    CPU     wall");
        for s in &r.segments {
            println!(
                "  {:>7.2} h  {:>6.1} MB  {:>5.1} s  {:>5.1} s{}",
                s.data_end_s / 3600.0,
                s.max_rss_kib as f64 / 1024.0,
                s.cpu_s,
                s.wall_s,
                if s.warmup { "  (warm-up)" } else { "" }
            );
        }
        println!(
            "  counts: {} fixes of {} sent ({} expected), {} CAN frames of {} sent ({}); recorder wrote {} messages, dropped {}; \
             {} old files deleted for the quota, {} messages in the files kept; \
             live queue {} queued, {} dropped",
            r.fixes,
            r.sent_vbox_frames,
            r.expected_fixes,
            r.can_frames,
            r.sent_can_frames,
            r.expected_can_frames,
            r.recorder_written,
            r.recorder_dropped,
            r.files_deleted_for_quota,
            r.messages_in_kept_files,
            r.live_queued,
            r.live_dropped
        );
        println!(
            "  CPU per data hour at full speed: {:.1} s, i.e. {:.2} % of one core if it scaled to real time \
             (the simulator alone: {:.1} s per hour; without it {:.2} %)",
            r.cpu_s_per_data_hour,
            r.core_share_real_time * 100.0,
            r.sim_cpu_s_per_hour,
            r.core_share_real_time_without_sim * 100.0
        );
        if let Some(m) = r.measured_real_time_core_share {
            println!(
                "  measured at real time for {:.0} s (daemon + simulator + live server, no client): {:.2} % of one core",
                r.real_time_s,
                m * 100.0
            );
        }
        let mark = |ok: bool| if ok { "ok" } else { "MISSED" };
        println!(
            "  targets: nothing lost {}; RSS flat: last hour / first hour after warm-up {:.3} {} \
             (last / cold first hour {:.3}); max RSS {:.1} MB < 30 MB {}; < 2 % of a core {}",
            mark(!lost),
            r.rss_last_over_first,
            mark(flat),
            r.rss_last_over_cold_start,
            r.max_rss_kib as f64 / 1024.0,
            mark(small),
            mark(cheap)
        );
    }
    Ok(if !lost && flat && small && cheap {
        0
    } else {
        1
    })
}
