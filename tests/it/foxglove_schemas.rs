//! The core writes `foxglove.LocationFix` itself (it does not depend on the Foxglove SDK);
//! here, in the root package, which has the SDK, both are checked against the SDK's: the
//! schema describes the same files, messages, fields and enum, and the same fix gives the
//! same bytes.

use foxglove::Encode;
use prost::Message;
use prost_types::{FileDescriptorProto, FileDescriptorSet};
use roadlog::core::codec::{self, location_fix};
use roadlog::core::event::{Envelope, GnssFix, Payload};

/// A file's content without its options (the SDK's copy of `timestamp.proto` carries the
/// upstream file's Java/Go/C# options, which say nothing about the message).
fn content(f: &FileDescriptorProto) -> FileDescriptorProto {
    FileDescriptorProto {
        options: None,
        ..f.clone()
    }
}

#[test]
fn location_fix_schema_is_the_sdks() {
    let sdk = foxglove::messages::LocationFix::get_schema().expect("the SDK's schema");
    assert_eq!(sdk.name, location_fix::SCHEMA_NAME);
    assert_eq!(sdk.encoding, "protobuf");
    let theirs = FileDescriptorSet::decode(&sdk.data[..]).unwrap();
    let ours = FileDescriptorSet::decode(&location_fix::descriptor()[..]).unwrap();
    assert_eq!(ours.file.len(), theirs.file.len(), "the same files");
    for t in &theirs.file {
        let o = ours
            .file
            .iter()
            .find(|o| o.name == t.name)
            .unwrap_or_else(|| panic!("the core's schema lacks {:?}", t.name));
        assert_eq!(content(o), content(t), "{:?}", t.name);
    }
    // The channel the recorder and the live server declare carries it.
    let enc = codec::encode(&envelope(&fix()));
    let spec = enc[0].spec();
    assert_eq!(spec.schema_name, sdk.name);
    assert_eq!(spec.schema_data.as_ref(), &location_fix::descriptor()[..]);
    assert_eq!(
        spec.message_encoding,
        foxglove::messages::LocationFix::get_message_encoding()
    );
}

fn fix() -> GnssFix {
    GnssFix {
        latitude_deg: Some(12.971_234_5),
        longitude_deg: Some(77.594_321),
        height_m: Some(920.25),
        heading_deg: Some(123.4),
        horizontal_accuracy_m: Some(1.5),
        vertical_accuracy_m: Some(2.5),
        ..Default::default()
    }
}

fn envelope(f: &GnssFix) -> Envelope {
    Envelope {
        t_mono_ns: 1,
        log_time_ns: 2,
        source_time_ns: Some(1_765_800_000_123_456_789),
        payload: Payload::Gnss(Box::new(f.clone())),
    }
}

#[test]
fn a_fix_encodes_to_the_sdks_bytes() {
    for f in [
        fix(),
        GnssFix {
            heading_deg: None,
            horizontal_accuracy_m: None,
            height_m: None,
            ..fix()
        },
    ] {
        let ours = codec::encode(&envelope(&f)).remove(0);
        assert_eq!(ours.topic, codec::TOPIC_FIX);
        let h = f.horizontal_accuracy_m.unwrap_or(0.0);
        let v = f.vertical_accuracy_m.unwrap_or(0.0);
        let known = f.horizontal_accuracy_m.is_some() && f.vertical_accuracy_m.is_some();
        let cov = if known {
            vec![
                h * h / 2.0,
                0.0,
                0.0,
                0.0,
                h * h / 2.0,
                0.0,
                0.0,
                0.0,
                v * v,
            ]
        } else {
            vec![0.0; 9]
        };
        let sdk = foxglove::messages::LocationFix {
            timestamp: Some(foxglove::messages::Timestamp::new(
                1_765_800_000,
                123_456_789,
            )),
            frame_id: "gnss".into(),
            latitude: f.latitude_deg.unwrap(),
            longitude: f.longitude_deg.unwrap(),
            altitude: f.height_m.unwrap_or(0.0),
            position_covariance: cov,
            position_covariance_type: if known { 2 } else { 0 },
            heading: f.heading_deg.map(f64::to_radians),
            velocity: None,
            color: None,
            metadata: vec![],
        };
        let mut theirs = vec![];
        Encode::encode(&sdk, &mut theirs).unwrap();
        assert_eq!(ours.data, theirs, "{f:?}");
    }
}
