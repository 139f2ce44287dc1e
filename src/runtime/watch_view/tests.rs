//! `watch`'s unit tests: what the screen shows for each status and value.

use super::*;

/// A dyno frame decoded by the DBC, as the live view sends it (protobuf with its layout).
fn can_message(gear: f64, label: Option<&str>) -> ws_client::Received {
    let dbc =
        crate::core::decode::dbc::DbcDecoder::from_text(include_str!("../../../config/dyno.dbc"))
            .unwrap();
    // EngineTorque 12.50 N·m (1250 in 0.01 steps), Gear in bits 32..36.
    let s = dbc
        .decode(288, false, &[0xe2, 0x04, 0, 0, gear as u8, 0, 0, 0])
        .unwrap();
    assert_eq!(s.labels.get("Gear").map(|l| &**l), label);
    let env = crate::core::event::Envelope::at(0, Payload::CanSignals(s));
    let e = codec::encode(&env).remove(0);
    let spec = e.spec();
    ws_client::Received {
        topic: e.topic.to_string(),
        log_time_ns: 0,
        layout: codec::channel_layout(
            &e.topic,
            &spec.message_encoding,
            &spec.schema_name,
            &spec.schema_data,
        ),
        data: e.data,
    }
}

#[test]
fn value_tables_show_their_labels() {
    let mut v = View::default();
    v.update(can_message(0.0, Some("neutral")));
    let text = v.render("ws://x:1", &Link::Connected);
    assert!(text.contains("Gear neutral"), "{text}");
    assert!(text.contains("EngineTorque 12.50"), "{text}");
    assert!(!text.contains("Gear 0.00"), "{text}");
}

#[test]
fn before_connecting_no_values_are_shown() {
    let text = View::default().render("ws://x:1", &Link::NotYet("refused".into()));
    assert!(text.contains("not connected yet"), "{text}");
    assert!(!text.contains("coast-down"), "{text}");
    assert!(!text.contains("speed"), "{text}");
}

#[test]
fn values_of_a_lost_connection_are_marked_stale() {
    let mut v = View::default();
    v.update(can_message(1.0, Some("first")));
    let text = v.render("ws://x:1", &Link::Lost("closed".into()));
    let line = text.lines().find(|l| l.starts_with("can")).unwrap();
    assert!(line.contains("[stale: disconnected"), "{text}");
    let text = v.render("ws://x:1", &Link::Connected);
    assert!(!text.contains("stale"), "{text}");
}

#[test]
fn the_fit_line_says_whether_the_fit_is_accepted() {
    let set = |pairs: usize, accepted: bool| crate::core::analysis::coastdown::CoastSet {
        candidates: 2 * pairs,
        candidate_reasons: Default::default(),
        grade: "paired".into(),
        wind_mps: None,
        wind_ci95_mps: None,
        wind_heading_deg: None,
        pair_fits: vec![],
        valid_runs: 2 * pairs,
        pairs,
        paired: true,
        f0_n: Some(80.0),
        f1_n_per_mps: None,
        f2_n_per_mps2: Some(0.5),
        crr: Some(0.0113),
        cd: Some(0.48),
        precision_pct: Some(4.0),
        crr_ci95: Some(0.0004),
        cd_ci95: Some(0.02),
        f1_ci95_n_per_mps: None,
        f1_significant: None,
        time_in_band_crr: None,
        time_in_band_cd: None,
        accepted,
        rule: "at least 3 opposite-direction pairs".into(),
        guidance: Some(crate::core::results::CoastGuidance {
            next_heading_deg: Some(240.0),
            pairs_with_run: Some(3),
            pairs_needed: Some(4),
            pairs_more: Some(3),
            advice: "next: heading 240° to pair run 3; about 3 more pairs to reach 2 %".into(),
        }),
    };
    let mut v = View {
        coast_set: Some(set(1, false)),
        ..View::default()
    };
    let text = v.render("ws://x:1", &Link::Connected);
    assert!(text.contains("fit: 1 pair, "), "{text}");
    assert!(text.contains(": not accepted"), "{text}");
    assert!(
        text.contains("needs at least 3 opposite-direction pairs"),
        "{text}"
    );
    assert!(
        text.contains("next: heading 240° to pair run 3; about 3 more pairs"),
        "{text}"
    );
    v.coast_set = Some(set(3, true));
    let text = v.render("ws://x:1", &Link::Connected);
    assert!(text.contains("fit: 3 pairs, "), "{text}");
    assert!(
        text.contains("Crr 0.01130 ± 0.00040, Cd 0.480 ± 0.020"),
        "{text}"
    );
    assert!(text.contains(": accepted"), "{text}");
    assert!(!text.contains("needs"), "{text}");
}

#[test]
fn energy_per_km_so_far_is_shown_at_the_wheel_and_at_the_battery() {
    let stats: crate::core::analysis::power::PowerStats =
        serde_json::from_value(serde_json::json!({
            "duration_s": 600.0, "samples": 60000, "rms_kw": 2.0, "rms_positive_kw": 1.8,
            "peak_kw": 9.0, "mean_positive_kw": 1.5, "energy_traction_wh": 287.0,
            "energy_braking_wh": 50.0, "peak_wheel_torque_nm": 300.0,
            "hist_edges_kw": [], "hist_seconds": [], "distance_km": 5.0,
            "wheel_wh_per_km": 57.4, "battery_wh_per_km": 79.0
        }))
        .unwrap();
    let v = View {
        stats: Some(Seen::new(stats)),
        ..View::default()
    };
    let text = v.render("ws://x:1", &Link::Connected);
    assert!(
        text.contains(
            "energy     57.4 Wh/km at the wheel, 79.0 Wh/km at the battery, over 5.00 km"
        ),
        "{text}"
    );
}

#[test]
fn the_uploader_has_its_own_line_not_a_source_line() {
    let mut counters = std::collections::BTreeMap::new();
    counters.insert("files_queued".to_string(), 2.0);
    counters.insert("bytes_queued".to_string(), 7.5e6);
    counters.insert("files_uploaded".to_string(), 5.0);
    counters.insert("failures".to_string(), 1.0);
    let status = crate::core::event::Status {
        component: "upload".into(),
        state: "retrying".into(),
        counters,
        detail: "HEAD k: connection refused".into(),
    };
    let env = crate::core::event::Envelope::at(0, Payload::Status(status));
    let e = codec::encode(&env).remove(0);
    let mut v = View::default();
    v.update(ws_client::Received {
        topic: e.topic.to_string(),
        log_time_ns: 0,
        layout: None,
        data: e.data.to_vec(),
    });
    let text = v.render("ws://x:1", &Link::Connected);
    let line = text
        .lines()
        .find(|l| l.starts_with("upload"))
        .unwrap_or_default();
    assert!(
        line.contains("retrying 2 file(s) queued (7.5 MB), 5 uploaded, 1 failure(s)"),
        "{text}"
    );
    assert!(
        line.contains("last error: HEAD k: connection refused"),
        "{text}"
    );
    assert!(!text.contains("source     upload"), "{text}");
}
