//! The benchmark workloads behind `roadlog bench`: each measures roadlog beside its peer on
//! the same input in the same run (pynmea2, pyubx2, cantools, the `mcap` writer alone, …) and
//! prints figures; nothing here asserts (timings are not tests).

pub mod analyze;
pub mod can;
pub mod daemon_cpu;
pub mod gnss;
pub mod gnss_ubx;
pub mod live;
pub mod soak;

use std::time::Instant;

pub(crate) fn report(name: &str, bytes: usize, items: u64, secs: f64) {
    println!(
        "{name:<28} {:>9.1} MB/s {:>12.0} fixes/s   ({items} fixes, {:.1} MB, {:.3} s)",
        bytes as f64 / 1e6 / secs,
        items as f64 / secs,
        bytes as f64 / 1e6,
        secs
    );
}

/// Best of several runs (the least disturbed by the rest of the machine).
pub(crate) fn best_of<F: FnMut() -> u64>(runs: usize, mut f: F) -> (u64, f64) {
    let mut best = f64::INFINITY;
    let mut items = 0;
    for _ in 0..runs {
        let t = Instant::now();
        items = f();
        best = best.min(t.elapsed().as_secs_f64());
    }
    (items, best)
}

/// Run a Python peer `script` on `bytes` (written to a temporary file, its path the
/// script's argument); the script prints `COUNT SECONDS`.
pub(crate) fn python_peer(script: &str, bytes: &[u8], ext: &str) -> Result<(u64, f64), String> {
    let tmp = std::env::temp_dir().join(format!("roadlog-bench-{}.{ext}", std::process::id()));
    std::fs::write(&tmp, bytes).map_err(|e| format!("cannot write {}: {e}", tmp.display()))?;
    let out = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&tmp)
        .output();
    let _ = std::fs::remove_file(&tmp);
    match out {
        Ok(o) if o.status.success() => {
            let out = String::from_utf8_lossy(&o.stdout);
            let mut it = out.split_whitespace();
            let ok: u64 = it.next().and_then(|x| x.parse().ok()).unwrap_or(0);
            let secs: f64 = it.next().and_then(|x| x.parse().ok()).unwrap_or(f64::NAN);
            Ok((ok, secs))
        }
        Ok(o) => Err(String::from_utf8_lossy(&o.stderr)
            .lines()
            .last()
            .unwrap_or("")
            .to_string()),
        Err(e) => Err(format!("python3: {e}")),
    }
}
