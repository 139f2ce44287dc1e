//! The codec's round trips and forms.

use super::*;

fn env(p: Payload) -> Envelope {
    Envelope {
        t_mono_ns: 1,
        log_time_ns: 2,
        source_time_ns: None,
        payload: p,
    }
}

#[test]
fn every_payload_round_trips_through_its_channel() {
    let payloads = vec![
        Payload::Gnss(Box::new(GnssFix {
            protocol: "sim".into(),
            latitude_deg: Some(12.9),
            longitude_deg: Some(77.6),
            satellites: Some(9),
            extra: [("kalman_status".to_string(), 317.0)].into(),
            ..Default::default()
        })),
        Payload::CanFrame(CanFrame::new("can0", 0x123, false, &[1, 2, 3])),
        Payload::CanSignals(CanSignals {
            message: "DynoTorque".into(),
            id: 0x120,
            signals: [("Torque".into(), 12.5)].into(),
            labels: [("Gear".into(), "first".into())].into(),
            layout: None,
        }),
        Payload::CanSignals(
            crate::decode::dbc::DbcDecoder::from_text(include_str!("../../../../config/dyno.dbc"))
                .unwrap()
                .decode(288, false, &[0x10, 0xff, 0xb8, 0x0b, 0x12, 0, 0, 0])
                .unwrap(),
        ),
        Payload::Status(Status {
            component: "x".into(),
            state: "ok".into(),
            counters: [("a".to_string(), 1.0)].into(),
            detail: String::new(),
        }),
        Payload::Event(Notice {
            component: "x".into(),
            kind: "gap".into(),
            detail: "d".into(),
            uploaded: None,
        }),
    ];
    for p in payloads {
        let enc = encode(&env(p.clone()));
        let last = enc.last().unwrap();
        let spec = last.spec();
        assert!(!spec.schema_data.is_empty());
        if spec.schema_encoding == "jsonschema" {
            serde_json::from_slice::<serde_json::Value>(&spec.schema_data).unwrap();
        } else {
            assert_eq!(spec.schema_encoding, "protobuf");
            <prost_types::FileDescriptorSet as prost::Message>::decode(&spec.schema_data[..])
                .unwrap();
        }
        let layout = channel_layout(
            &last.topic,
            &spec.message_encoding,
            &spec.schema_name,
            &spec.schema_data,
        );
        assert_eq!(decode_in(&last.topic, layout.as_ref(), &last.data), Some(p));
    }
}

#[test]
fn the_direct_form_writes_the_bytes_and_schema_encode_gives() {
    let dbc =
        crate::decode::dbc::DbcDecoder::from_text(include_str!("../../../../config/dyno.dbc"))
            .unwrap();
    let signals = dbc
        .decode(288, false, &[0x10, 0xff, 0xb8, 0x0b, 0x12, 0, 0, 0])
        .unwrap();
    let mut frame = CanFrame::new("can3", 0x1abcdef, true, &[1, 2, 3]);
    frame.fd_flags = Some(1);
    let mut json_signals = signals.clone();
    json_signals.layout = None;
    for (p, direct_form) in [
        (Payload::CanFrame(frame), true),
        (Payload::CanSignals(signals), true),
        (Payload::CanSignals(json_signals), false),
    ] {
        let e = env(p);
        let enc = encode(&e);
        match direct(&e) {
            Some(d) => {
                assert!(direct_form);
                let mut buf = b"before".to_vec();
                d.encode_into(&mut buf);
                assert_eq!(&buf[6..], &enc[0].data[..]);
                assert_eq!(d.topic, &*enc[0].topic);
                assert_eq!(d.spec(), enc[0].spec());
            }
            None => assert!(!direct_form, "the JSON form goes through encode"),
        }
    }
}

#[test]
fn decoded_signals_are_protobuf_and_older_json_still_reads() {
    let dbc =
        crate::decode::dbc::DbcDecoder::from_text(include_str!("../../../../config/dyno.dbc"))
            .unwrap();
    let s = dbc
        .decode(288, false, &[0x10, 0xff, 0xb8, 0x0b, 0x12, 0, 0, 0])
        .unwrap();
    assert_eq!(s.labels.get("Gear").map(|l| &**l), Some("second"));
    let enc = encode(&env(Payload::CanSignals(s.clone())));
    assert_eq!(enc[0].topic, "/can/DynoTorque");
    assert_eq!(enc[0].spec().schema_name, "roadlog.can.DynoTorque");
    let json = can_signals::encode_json(&s);
    assert!(
        enc[0].data.len() * 3 < json.len(),
        "{} protobuf bytes against {} of JSON",
        enc[0].data.len(),
        json.len()
    );
    let mut old = s.clone();
    old.layout = None;
    assert_eq!(
        decode("/can/DynoTorque", &json),
        Some(Payload::CanSignals(old)),
        "a file recorded with JSON"
    );
    assert_eq!(
        decode("/can/DynoTorque", &enc[0].data),
        None,
        "protobuf needs its schema"
    );
}

#[test]
fn hand_written_can_json_equals_a_sorted_map() {
    let s = CanSignals {
        message: "M".into(),
        id: 291,
        signals: [("b".into(), 1.5), ("A".into(), -2.0), ("z_".into(), 1e-7)].into(),
        labels: [("A".into(), "x\"y".into())].into(),
        layout: None,
    };
    // A sorted map (serde_json's own Map keeps insertion order with `preserve_order`).
    let mut m = std::collections::BTreeMap::new();
    for (k, v) in &s.signals {
        m.insert(k.to_string(), serde_json::json!(v));
    }
    m.insert("_id".into(), serde_json::json!(s.id));
    m.insert("_labels".into(), serde_json::json!(s.labels));
    assert_eq!(
        can_signals::encode_json(&s),
        serde_json::to_vec(&m).unwrap()
    );
}

#[test]
fn raw_frames_are_compact_protobuf_and_older_json_still_reads() {
    let mut f = CanFrame::new("can0", 0x1abcdef, true, &[0xde, 0xad, 0xbe, 0xef]);
    f.fd = true;
    f.fd_flags = Some(5);
    let enc = encode(&env(Payload::CanFrame(f.clone())));
    assert!(enc[0].data.len() < 24, "{} bytes", enc[0].data.len());
    assert_eq!(
        decode(TOPIC_CAN_RAW, &enc[0].data),
        Some(Payload::CanFrame(f.clone()))
    );
    let legacy = serde_json::to_vec(&f).unwrap();
    assert_eq!(decode(TOPIC_CAN_RAW, &legacy), Some(Payload::CanFrame(f)));
    assert_eq!(
        decode(TOPIC_CAN_RAW, b"\xff\xff"),
        None,
        "garbage is not a frame"
    );
}

#[test]
fn fields_are_protobuf_and_older_json_still_reads() {
    let f = GnssFix {
        protocol: "vbox3i".into(),
        utc_ns: Some(1_765_000_000_123_000_000),
        satellites: Some(0),
        speed_mps: Some(0.0),
        latitude_deg: Some(12.97),
        extra: [("kalman".to_string(), 3.0)].into(),
        ..Default::default()
    };
    let enc = encode(&env(Payload::Gnss(Box::new(f.clone()))));
    let fields = enc.iter().find(|e| e.topic == TOPIC_GNSS_FIELDS).unwrap();
    assert_ne!(fields.data.first(), Some(&b'{'));
    let back = decode(TOPIC_GNSS_FIELDS, &fields.data);
    assert_eq!(
        back,
        Some(Payload::Gnss(Box::new(f.clone()))),
        "zeros keep their presence"
    );
    let legacy = serde_json::to_vec(&f).unwrap();
    assert_eq!(
        decode(TOPIC_GNSS_FIELDS, &legacy),
        Some(Payload::Gnss(Box::new(f)))
    );
    let spec = fields.spec();
    assert_eq!(spec.schema_name, "roadlog.GnssFix");
    <prost_types::FileDescriptorSet as prost::Message>::decode(&spec.schema_data[..]).unwrap();
}

#[test]
fn fix_has_location_fix_channel() {
    let enc = encode(&env(Payload::Gnss(Box::new(GnssFix {
        latitude_deg: Some(12.9),
        longitude_deg: Some(77.6),
        ..Default::default()
    }))));
    assert_eq!(enc[0].topic, TOPIC_FIX);
    assert_eq!(enc[0].spec().schema_name, "foxglove.LocationFix");
}
