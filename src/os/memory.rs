//! The process's resident memory, for the status channel (component `process`).
//!
//! The binary uses mimalloc (`src/main.rs`, built without transparent huge pages) instead of
//! glibc's malloc. Measured with `roadlog bench soak` (100 Hz VBOX + 1 kHz CAN through the
//! whole daemon): with glibc the anonymous resident memory ratcheted up in steps over the
//! first hours (4.8 → 7.5 MB in 5 h of data, fragmentation across its per-thread arenas —
//! `malloc_trim` and `MALLOC_ARENA_MAX` did not stop it) while the heap in use stayed flat
//! (heaptrack: 5.7–6.0 MB); mimalloc gives freed pages back, so it goes up and down with the
//! load but does not creep, and the pipeline runs about 1.5× faster (it makes about a million
//! small allocations per second at full speed). jemalloc behaved as well but its build needs
//! `make`, which a fresh machine may not have.
//!
//! mimalloc 3 keeps freed pages for 1 s before it gives them back, and does so only when the
//! thread that freed them allocates again; a thread that then blocks (the recorder between
//! flushes, the zstd thread between chunks) keeps them. Under `bench soak` that ratcheted the
//! resident set up by 1–2 MB at a time to 28–31 MB (hour by hour, 10 h of data: 26.3, 30.8,
//! 27.4, 27.5, 29.4, 30.2, 29.0, 28.6, 28.3, 29.0 MB). [`return_freed_pages_at_once`] sets the
//! delay to 0: 23.4, 24.3, 24.9, 24.9, 25.1, 25.2, 25.4, 25.4, 24.9, 25.3 MB, for a CPU cost
//! within the run-to-run noise (21.0 against 19.6–21.2 CPU s per data hour at full speed).

use std::collections::BTreeMap;

unsafe extern "C" {
    /// mimalloc's run-time option setter (linked in with the allocator by `libmimalloc-sys`).
    fn mi_option_set(option: libc::c_int, value: libc::c_long);
}

/// `mi_option_purge_delay` in mimalloc's `mi_option_e` (the same in v2 and v3).
const MI_OPTION_PURGE_DELAY: libc::c_int = 15;

/// Have the allocator give freed pages back to the kernel at once (see the module notes).
pub fn return_freed_pages_at_once() {
    // SAFETY: mi_option_set only stores the value; the option is read on each purge.
    unsafe { mi_option_set(MI_OPTION_PURGE_DELAY, 0) };
}

/// `rss` (the resident set, from `/proc/self/statm`), in bytes; empty where there is no `/proc`.
pub fn counters() -> BTreeMap<String, f64> {
    let mut m = BTreeMap::new();
    if let Some(rss) = std::fs::read_to_string("/proc/self/statm")
        .ok()
        .and_then(|s| s.split_whitespace().nth(1)?.parse::<f64>().ok())
    {
        // SAFETY: sysconf has no preconditions.
        let page = unsafe { libc::sysconf(libc::_SC_PAGESIZE) } as f64;
        m.insert("rss".to_string(), rss * page);
    }
    m
}

/// Resident set of a running process (KiB), from `/proc/PID/status`.
pub fn process_rss_kib(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))?
        .trim()
        .trim_end_matches("kB")
        .trim()
        .parse()
        .ok()
}
