//! The binary's allocator gives freed memory back to the kernel even when the thread that
//! freed it then blocks (the recorder between flushes, the zstd thread between chunks). With
//! mimalloc's default 1 s purge delay it kept it, and the full-speed soak's resident set
//! ratcheted up past its 30 MB limit (`os::memory`).

#[global_allocator]
static ALLOC: mimalloc::MiMalloc = mimalloc::MiMalloc;

fn rss_kib() -> u64 {
    roadlog::os::memory::process_rss_kib(std::process::id()).expect("/proc/self/status")
}

/// Resident growth (KiB) left after a thread allocates `mb` MB in small blocks, frees them and
/// blocks.
fn left_after_a_thread_frees_and_blocks(mb: usize) -> i64 {
    let before = rss_kib() as i64;
    let (freed_tx, freed) = std::sync::mpsc::channel();
    let (stop_tx, stop) = std::sync::mpsc::channel::<()>();
    let t = std::thread::spawn(move || {
        let blocks: Vec<Vec<u8>> = (0..mb * 1024).map(|i| vec![i as u8; 1000]).collect();
        drop(blocks);
        freed_tx.send(()).unwrap();
        let _ = stop.recv();
    });
    freed.recv().unwrap();
    std::thread::sleep(std::time::Duration::from_millis(100));
    let left = rss_kib() as i64 - before;
    stop_tx.send(()).unwrap();
    t.join().unwrap();
    left
}

#[test]
fn freed_memory_goes_back_while_the_thread_that_freed_it_blocks() {
    roadlog::os::memory::return_freed_pages_at_once();
    let left = left_after_a_thread_frees_and_blocks(32);
    assert!(
        left < 4 * 1024,
        "{left} KiB of 32 MB freed still resident while its thread blocks"
    );
}
