//! The binary's allocator gives freed memory back to the kernel even when the thread that
//! freed it then blocks (the recorder between flushes, the zstd thread between chunks). With
//! mimalloc's default 1 s purge delay it kept it, and the full-speed soak's resident set
//! ratcheted up past its 30 MB limit (`os::memory`).
//!
//! It also counts allocations per CAN frame on the daemon's hot path (issue 36): a frame made
//! as a reader makes it (shared bus name, payload inline) and the pipeline thread's work on
//! it (DBC decode, the analyses, the recorder) allocate nothing per frame once warm; a few
//! allocations per recorder chunk remain. The binary's allocator, mimalloc, is wrapped by a
//! counter of the calls each thread makes.

use roadlog::config::BUILTIN_DYNO_DBC;
use roadlog::core::decode::dbc::{DbcDecoder, encode};
use roadlog::core::event::CanFrame;
use roadlog::core::stream::{Input, StreamOptions};
use roadlog::core::time::ClockSample;
use roadlog::runtime::pipeline::{Pipeline, PipelineOptions};
use roadlog::sinks::mcap::{Recorder, RecorderConfig};
use std::alloc::{GlobalAlloc, Layout};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::sync::Arc;

/// mimalloc, as the binary, counting the calls this thread makes.
struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { mimalloc::MiMalloc.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { mimalloc::MiMalloc.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        unsafe { mimalloc::MiMalloc.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOC: Counting = Counting;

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

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

/// The dyno's two messages, encoded, alternating.
fn dyno_payloads(dbc: &DbcDecoder) -> Vec<(u32, Vec<u8>)> {
    dbc.message_ids()
        .iter()
        .map(|&(id, extended)| {
            let m = dbc.message(id, extended).expect("id from the DBC");
            let values: BTreeMap<&str, f64> = m.signals.iter().map(|s| (&*s.name, 12.5)).collect();
            (id, encode(m, &values))
        })
        .collect()
}

#[test]
fn a_frame_made_as_a_reader_makes_it_allocates_nothing() {
    let bus: Arc<str> = Arc::from("can0");
    let data = [1u8, 2, 3, 4, 5, 6, 7, 8];
    let before = allocations();
    let mut kept = 0usize;
    for i in 0..10_000u32 {
        let f = CanFrame::on(bus.clone(), i & 0x7ff, false, &data);
        kept += f.data.len();
        std::hint::black_box(&f);
    }
    assert_eq!(allocations() - before, 0, "allocations for 10 000 frames");
    assert_eq!(kept, 80_000);
}

#[test]
fn the_pipeline_allocates_nothing_per_decoded_frame_once_warm() {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let dbc = DbcDecoder::from_text(BUILTIN_DYNO_DBC).expect("the built-in DBC");
    let payloads = dyno_payloads(&dbc);
    let (rec, _) = Recorder::start(RecorderConfig::new(dir.path()), Default::default())
        .expect("a recorder in a temporary folder");
    let setup = roadlog::core::analysis::setup::AnalysisSetup {
        signals: roadlog::sources::sim::demo_signal_map(),
        ..Default::default()
    };
    let mut p = Pipeline::new(
        ClockSample {
            mono_ns: 0,
            wall_ns: 1_765_000_000_000_000_000,
        },
        PipelineOptions {
            stream: StreamOptions {
                dbc: Some(dbc.clone()),
                analyses: Some(setup),
                ..Default::default()
            },
            ..Default::default()
        },
        Some(rec),
    );
    let bus: Arc<str> = Arc::from("can0");
    // 8 000 frames a second; the pipeline ticks every 10 ms, as the daemon's loop does.
    let feed = |p: &mut Pipeline, from: u64, n: u64| {
        for k in from..from + n {
            let (id, data) = &payloads[(k % payloads.len() as u64) as usize];
            p.handle(Input::Can {
                t_mono_ns: 1_000_000 + k * 125_000,
                kernel_ns: None,
                frame: CanFrame::on(bus.clone(), *id, false, data),
            });
            if k % 80 == 79 {
                p.tick();
            }
        }
    };
    feed(&mut p, 0, 40_000);
    let before = allocations();
    feed(&mut p, 40_000, 80_000);
    let per_frame = (allocations() - before) as f64 / 80_000.0;
    p.finish();
    eprintln!("{per_frame:.4} allocations per frame on the pipeline thread");
    assert!(
        per_frame < 0.02,
        "{per_frame:.3} allocations per frame on the pipeline thread"
    );
}
