//! The short soak (CI's version of `roadlog bench soak --hours 24`): two hours of simulated
//! vehicle data (100 Hz VBOX 3i + 1 kHz dyno CAN) after the 2 h warm-up, through the whole daemon — analyses,
//! recorder with rotation and quota, live server — at full speed, watched through `/proc`.
//! Memory is asserted (flat, bounded); CPU is printed, never asserted.

use crate::common;

#[test]
fn two_hours_after_warm_up_lose_nothing_and_memory_stays_flat() {
    let out = common::bin()
        .args([
            "bench",
            "soak",
            "--hours",
            "2",
            "--warmup-hours",
            "2",
            "--realtime-s",
            "0",
            "--segment-min",
            "60",
            "--json",
        ])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    // Exit 1 means a target was missed; the CPU target is a timing and is not judged here.
    assert!(
        matches!(out.status.code(), Some(0 | 1)),
        "bench soak failed: {stderr}"
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stdout)));
    eprintln!("{}", serde_json::to_string_pretty(&r).unwrap());
    let n = |k: &str| r[k].as_u64().unwrap_or_else(|| panic!("{k}: {r}"));
    assert!(n("fixes").abs_diff(n("expected_fixes")) <= 1, "{r}");
    assert!(
        n("can_frames").abs_diff(n("expected_can_frames")) <= 10,
        "{r}"
    );
    assert_eq!(
        n("fixes"),
        n("sent_vbox_frames"),
        "every frame sent was decoded"
    );
    assert_eq!(n("can_frames"), n("sent_can_frames"));
    assert_eq!(n("recorder_dropped"), 0);
    assert_eq!(
        n("recorder_written"),
        n("messages_in_kept_files"),
        "every message the recorder wrote is in the files (no quota deletion at 4 h)"
    );
    let segs = r["segments"].as_array().unwrap();
    assert_eq!(
        segs.len(),
        4,
        "one memory figure per data hour, warm-up included"
    );
    assert_eq!(segs[1]["warmup"], true);
    assert_eq!(segs[2]["warmup"], false);
    let rss: Vec<u64> = segs
        .iter()
        .map(|s| s["max_rss_kib"].as_u64().unwrap())
        .collect();
    assert!(rss.iter().all(|k| *k < 30 * 1024), "{rss:?} KiB");
    // The last hour against the first after the warm-up (which saw the drive cycle, the
    // coast-downs, the dyno sweep and the first rotation): no creep.
    let ratio = rss[3] as f64 / rss[2] as f64;
    assert!(
        (ratio - 1.0).abs() <= 0.05,
        "max RSS of hour 4 / hour 3 = {ratio:.3} ({rss:?} KiB)"
    );
    assert_eq!(r["rss_last_over_first"].as_f64().unwrap(), ratio);
}
