//! `roadlog bench daemon-cpu`: the daemon's own CPU at real time, per thread, with the
//! simulator's thread left out (issue 18's measure).
//!
//! Runs `roadlog demo --realtime --repeat --can-hz N --no-live` as a child (one classic CAN
//! bus at N frames/s beside the 100 Hz VBOX), reads every thread's CPU from
//! `/proc/PID/task/*/stat` after a warm-up and again `seconds` later, and prints each
//! thread's share of one core over that window, the total without the `sim` thread (the
//! simulator stands in for the hardware, so its cost is not the daemon's), and the resident
//! memory. The ticks of `/proc` are 10 ms: over 30 s that is ±0.03 % of a core per thread.

use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The simulator's thread (`runtime::demo` names it).
const SIM_THREAD: &str = "sim";

/// One measured run.
pub struct DaemonCpu {
    pub can_hz: u32,
    pub buses: u32,
    pub seconds: f64,
    /// Thread name → share of one core (%) over the window (threads of one name added).
    pub per_thread_pct: BTreeMap<String, f64>,
    pub daemon_pct: f64,
    pub rss_mb: Option<f64>,
}

fn rss_mb(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    let kb: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// Run the daemon at real time with `can_hz` CAN frames/s and measure `seconds` after
/// `warmup_s`.
pub fn measure(can_hz: u32, buses: u32, warmup_s: f64, seconds: f64) -> anyhow::Result<DaemonCpu> {
    let dir = std::env::temp_dir().join(format!("roadlog-daemon-cpu-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let mut child = Command::new(std::env::current_exe()?)
        .args(["demo", "--quiet", "--no-live", "--realtime", "--repeat"])
        .arg("--can-hz")
        .arg(can_hz.to_string())
        .arg("--can-buses")
        .arg(buses.to_string())
        .arg("--duration")
        .arg(format!("{}s", warmup_s + seconds + 5.0))
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()?;
    let pid = child.id();
    let t0 = Instant::now();
    std::thread::sleep(Duration::from_secs_f64(warmup_s));
    let before = crate::os::cpu::threads_cpu_s(pid);
    let start = t0.elapsed().as_secs_f64();
    std::thread::sleep(Duration::from_secs_f64(seconds));
    let after = crate::os::cpu::threads_cpu_s(pid);
    let window = t0.elapsed().as_secs_f64() - start;
    let rss = rss_mb(pid);
    let status = child.wait()?;
    let _ = std::fs::remove_dir_all(&dir);
    if !status.success() || after.is_empty() {
        anyhow::bail!("the real-time demo failed ({status})");
    }
    let mut per_thread_pct: BTreeMap<String, f64> = BTreeMap::new();
    for (tid, name, cpu) in &after {
        let was = before
            .iter()
            .find(|(t, _, _)| t == tid)
            .map_or(0.0, |b| b.2);
        *per_thread_pct.entry(name.clone()).or_default() += (cpu - was) / window * 100.0;
    }
    let daemon_pct = per_thread_pct
        .iter()
        .filter(|(n, _)| n.as_str() != SIM_THREAD)
        .map(|(_, p)| p)
        .sum();
    Ok(DaemonCpu {
        can_hz,
        buses,
        seconds: window,
        per_thread_pct,
        daemon_pct,
        rss_mb: rss,
    })
}

pub fn run(can_hz: &[u32], buses: &[u32], seconds: f64) -> anyhow::Result<u8> {
    println!(
        "daemon CPU at real time: 100 Hz VBOX + CAN buses (handed over every 10 ms, the pipeline waking every 100 ms: nobody watches live), {seconds:.0} s after a 5 s warm-up, the simulator's thread left out"
    );
    let runs = can_hz
        .iter()
        .flat_map(|&hz| buses.iter().map(move |&b| (hz, b)))
        .filter(|&(hz, b)| hz > 0 || b == 1);
    for (hz, b) in runs {
        let r = measure(hz, b, 5.0, seconds)?;
        let threads: Vec<String> = r
            .per_thread_pct
            .iter()
            .map(|(n, p)| format!("{n} {p:.2}"))
            .collect();
        println!(
            "  {} × {:>5} CAN frames/s: daemon {:.2} % of one core over {:.1} s, RSS {} MB (threads, %: {})",
            r.buses,
            r.can_hz,
            r.daemon_pct,
            r.seconds,
            r.rss_mb.map_or("?".into(), |m| format!("{m:.1}")),
            threads.join(", ")
        );
    }
    Ok(0)
}
