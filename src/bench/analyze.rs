//! `roadlog bench analyze`: `roadlog analyze` of the whole simulated session end to end, and
//! the live analyses' cost per fix.

use super::best_of;
use crate::runtime::demo::DemoSession;
use std::path::PathBuf;

/// The simulated drive cycle and dyno sweep recorded without live analyses, then: `analyze` end to end (read,
/// decompress, decode, analyse) and the analyses alone on envelopes already in memory.
pub fn run() -> anyhow::Result<u8> {
    use crate::core::analysis::{Analyses, AnalysisSetup};
    use crate::core::event::Payload;
    let dir = std::env::temp_dir().join(format!("roadlog-bench-analyze-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    crate::runtime::demo::run(&DemoSession {
        out: dir.clone(),
        vehicle: Default::default(),
        seed: 1,
        speedup: None,
        duration_s: None,
        flush_interval_s: 1.0,
        max_file_mb: None,
        max_file_minutes: None,
        max_total_gb: None,
        live_line: false,
        // The case: the drive cycle (Table 1, 80.9 min at 100 Hz) plus dyno data.
        drive: true,
        coastdown: false,
        dyno: true,
        coast_runs: 6,
        gnss_hz: 100,
        receiver: crate::sources::sim::scenario::SimReceiver::Vbox3i,
        speed_noise_mps: None,
        wind_mps: None,
        traffic_mix: None,
        analyses: false,
        live: None,
        start_unix_s: None,
        repeat: false,
        can_hz: None,
        can_buses: 1,
        progress_every_s: None,
    })?;
    let files: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    let bytes: u64 = files
        .iter()
        .filter_map(|f| std::fs::metadata(f).ok())
        .map(|m| m.len())
        .sum();
    let envs: Vec<crate::core::event::Envelope> = crate::sources::replay::Replay::open(&files)?
        .filter_map(|r| r.envelope())
        .filter(|e| matches!(e.payload, Payload::Gnss(_) | Payload::CanSignals(_)))
        .collect();
    let fixes = envs
        .iter()
        .filter(|e| matches!(e.payload, Payload::Gnss(_)))
        .count();
    println!(
        "analyze benchmark: the simulated session, {fixes} fixes at 100 Hz ({:.1} min), {} CAN signal messages, {:.1} MB MCAP",
        fixes as f64 / 100.0 / 60.0,
        envs.len() - fixes,
        bytes as f64 / 1e6
    );
    let (_, end_to_end) = best_of(3, || {
        crate::offline::session::analyze_files(&files, None)
            .map(|r| r.report.coastdown.runs.len() as u64)
            .unwrap_or(0)
    });
    println!(
        "{:<44} {:>8.3} s  ({:.0} fixes/s; one thread)",
        "roadlog analyze (read+decode+analyses)",
        end_to_end,
        fixes as f64 / end_to_end
    );
    let setup = AnalysisSetup {
        signals: crate::sources::sim::demo_signal_map(),
        ..Default::default()
    };
    let (_, core) = best_of(3, || {
        let mut a = Analyses::new(setup.clone());
        let mut out = Vec::new();
        let mut n = 0u64;
        for e in &envs {
            a.on_envelope(e, &mut out);
            n += out.len() as u64;
            out.clear();
        }
        a.finish(&mut out);
        n + out.len() as u64
    });
    let per_fix_ns = core * 1e9 / fixes as f64;
    println!(
        "{:<44} {:>8.3} s  ({per_fix_ns:.0} ns per fix incl. CAN)",
        "analyses alone (envelopes in memory)", core
    );
    println!(
        "live cost at 100 Hz GNSS (+ dyno CAN): {:.3} % of one core",
        per_fix_ns * 100.0 / 1e9 * 100.0
    );
    let _ = std::fs::remove_dir_all(&dir);
    Ok(0)
}
