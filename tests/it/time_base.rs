//! One time base: clock steps keep log time monotonic per channel in every file, replay
//! merges files in log-time order, and a configured date dates VBOX fixes (across a real
//! midnight, ignoring glitches).

use crate::common;

use common::pipeline::{WALL0, recording_pipeline, vbox_stream};
use common::vbox::VboxFrame;
use common::{demo, mcaps, read_messages};
use std::path::PathBuf;

/// The system clock steps +1 h and −1 h while recording (before GNSS is trusted, so the time
/// base follows it): within each file every channel's log_time still never goes backwards,
/// the steps are recorded on /roadlog/clock and /roadlog/events, and no fix is lost.
#[test]
fn clock_steps_keep_log_time_monotonic_per_channel_in_every_file() {
    use roadlog::core::time::ClockSample;
    use roadlog::runtime::pipeline::Input;

    let dir = tempfile::tempdir().unwrap();
    let wall0: u64 = WALL0;
    let hour: i64 = 3_600_000_000_000;
    let mut p = recording_pipeline(dir.path(), wall0, vbox_stream());
    let mut step: i64 = 0;
    for i in 1..=3000u64 {
        let mono = i * 10_000_000;
        if i % 100 == 0 {
            step = match i {
                1000 => hour,
                2000 => 0, // back by an hour
                _ => step,
            };
            p.handle(Input::Clock(ClockSample {
                mono_ns: mono,
                wall_ns: (wall0 as i64 + mono as i64 + step) as u64,
            }));
        }
        // No valid fix (2 satellites): GNSS time is not trusted.
        let fix = VboxFrame::at_utc_ns(wall0 + mono)
            .satellites(2)
            .position(12.97, 77.59);
        p.handle(Input::Bytes {
            source: 0,
            t_mono_ns: mono,
            data: fix.bytes(),
        });
    }
    let summary = p.finish();
    assert!(
        summary.files.len() >= 2,
        "the backward step starts a new file"
    );
    let mut fixes = 0;
    let mut steps = 0;
    for f in &summary.files {
        let mut last: std::collections::HashMap<String, u64> = Default::default();
        for m in read_messages(f) {
            let prev = last.insert(m.topic.clone(), m.log_time).unwrap_or(0);
            assert!(
                m.log_time >= prev,
                "{}: log_time went back in {}",
                m.topic,
                f.display()
            );
            fixes += (m.topic == "/gnss/fields") as u32;
            steps += (m.topic == "/roadlog/events"
                && String::from_utf8_lossy(&m.data).contains("system_clock_step"))
                as u32;
        }
    }
    assert_eq!(fixes, 3000);
    assert_eq!(steps, 2, "both steps recorded");
}

/// Replay: rotated files come back as one stream in log_time order, every fix once, with the
/// payloads the decoders produced.
#[test]
fn replay_merges_files_in_log_time_order() {
    use roadlog::core::event::Payload;
    use roadlog::sources::replay::Replay;
    let dir = tempfile::tempdir().unwrap();
    demo(
        dir.path(),
        &[
            "--speedup",
            "max",
            "--duration",
            "6m",
            "--max-file-minutes",
            "1",
        ],
    );
    let files = mcaps(dir.path());
    assert!(files.len() >= 6);
    // Give the files in reverse order: replay must still merge by time.
    let rev: Vec<PathBuf> = files.iter().rev().cloned().collect();
    let mut replay = Replay::open(&rev).unwrap();
    let mut last = 0;
    let mut fixes = 0;
    let mut max_speed: f64 = 0.0;
    for r in replay.by_ref() {
        assert!(r.log_time_ns >= last, "out of order");
        last = r.log_time_ns;
        if let Some(env) = r.envelope()
            && let Payload::Gnss(f) = env.payload
        {
            fixes += 1;
            assert!(f.utc_ns.is_some());
            assert!((f.latitude_deg.unwrap() - 12.97).abs() < 0.3);
            max_speed = max_speed.max(f.speed_mps.unwrap());
        }
    }
    assert!(replay.report.unfinished.is_empty());
    assert_eq!(fixes, 6 * 60 * 100);
    assert!(max_speed > 5.0);
}

/// `[gnss] date`: a VBOX sends only a time of day; with a configured date the fix's UTC (and
/// so `publish_time`) is on that date whatever the host clock says.
#[test]
fn configured_date_dates_vbox_fixes() {
    use roadlog::core::event::Payload;

    use roadlog::runtime::pipeline::Input;

    let dir = tempfile::tempdir().unwrap();
    let noon = roadlog::core::time::parse_date_noon("2018-10-18").unwrap();
    // The host says 2025.
    let stream = roadlog::core::stream::StreamOptions {
        gnss_date_noon_ns: Some(noon),
        ..vbox_stream()
    };
    let mut p = recording_pipeline(dir.path(), WALL0, stream);
    let fix = VboxFrame::at_time_of_day(30_000.0)
        .satellites(2)
        .position(12.97, 77.59);
    p.handle(Input::Bytes {
        source: 0,
        t_mono_ns: 1_000,
        data: fix.bytes(),
    });
    let files = p.finish().files;
    let replay = roadlog::sources::replay::Replay::open(&files).unwrap();
    let utc: Vec<u64> = replay
        .filter_map(|r| match r.envelope()?.payload {
            Payload::Gnss(f) => f.utc_ns,
            _ => None,
        })
        .collect();
    // 2018-10-18T08:20:00Z
    assert_eq!(utc, vec![1_539_850_800_000_000_000]);
}

/// `[gnss] date` pins the first fix's day; a real midnight moves later fixes to the next
/// day, and a glitch frame's wild time of day moves nothing.
#[test]
fn configured_date_follows_a_real_midnight_and_ignores_glitches() {
    use roadlog::core::event::Payload;

    use roadlog::runtime::pipeline::Input;

    let dir = tempfile::tempdir().unwrap();
    let noon = roadlog::core::time::parse_date_noon("2018-10-18").unwrap();
    let stream = roadlog::core::stream::StreamOptions {
        gnss_date_noon_ns: Some(noon),
        ..vbox_stream()
    };
    let mut p = recording_pipeline(dir.path(), WALL0, stream);
    // 23:59:59.8, 23:59:59.9, 00:00:00.0, a glitch at 12:00, then 00:00:00.1.
    for (k, tod) in [86_399.8, 86_399.9, 0.0, 43_200.0, 0.1]
        .into_iter()
        .enumerate()
    {
        let fix = VboxFrame::at_time_of_day(tod)
            .satellites(9)
            .position(12.97, 77.59);
        p.handle(Input::Bytes {
            source: 0,
            t_mono_ns: 1_000 + k as u64 * 100_000_000,
            data: fix.bytes(),
        });
    }
    let files = p.finish().files;
    let days: Vec<u64> = roadlog::sources::replay::Replay::open(&files)
        .unwrap()
        .filter_map(|r| match r.envelope()?.payload {
            Payload::Gnss(f) => f.utc_ns,
            _ => None,
        })
        .map(|u| u / 86_400_000_000_000)
        .collect();
    let d = 1_539_850_800 / 86_400; // 2018-10-18
    assert_eq!(days, vec![d, d, d + 1, d + 1, d + 1]);
}
