//! The protobuf schemas (`FileDescriptorSet`s) of roadlog's own messages, matching the prost
//! tags on the event types.

use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{DescriptorProto, FieldDescriptorProto, FileDescriptorProto, FileDescriptorSet};

fn pb_field(name: &str, number: i32, ty: Type) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(Label::Optional as i32),
        r#type: Some(ty as i32),
        json_name: Some(name.into()),
        ..Default::default()
    }
}

/// A one-message `FileDescriptorSet` in package `roadlog`. Declared proto2 so optional
/// fields keep their presence; a field prost leaves out (a proto3 default) reads as that
/// default.
fn pb_file(message: DescriptorProto) -> Vec<u8> {
    use prost::Message;
    let name = message.name.clone().unwrap_or_default();
    let file = FileDescriptorProto {
        name: Some(format!("roadlog/{name}.proto")),
        package: Some("roadlog".into()),
        syntax: Some("proto2".into()),
        message_type: vec![message],
        ..Default::default()
    };
    FileDescriptorSet { file: vec![file] }.encode_to_vec()
}

/// The schema of `roadlog.CanFrame`, matching the prost tags on [`CanFrame`].
pub fn can_frame_descriptor() -> Vec<u8> {
    pb_file(DescriptorProto {
        name: Some("CanFrame".into()),
        field: vec![
            pb_field("interface", 1, Type::String),
            pb_field("id", 2, Type::Uint32),
            pb_field("extended", 3, Type::Bool),
            pb_field("rtr", 4, Type::Bool),
            pb_field("error", 5, Type::Bool),
            pb_field("fd", 6, Type::Bool),
            pb_field("data", 7, Type::Bytes),
            pb_field("dlc", 8, Type::Uint32),
            pb_field("fd_flags", 9, Type::Uint32),
        ],
        ..Default::default()
    })
}

/// The schema of `roadlog.GnssFix`, matching the prost tags on [`GnssFix`].
pub fn gnss_fix_descriptor() -> Vec<u8> {
    let d = Type::Double;
    let b = Type::Bool;
    let mut field = vec![
        pb_field("protocol", 1, Type::String),
        pb_field("time_of_day_s", 2, d),
        pb_field("utc_ns", 3, Type::Uint64),
        pb_field("satellites", 4, Type::Uint32),
        pb_field("dgps", 5, b),
        pb_field("brake_trigger", 6, b),
        pb_field("dual_antenna", 7, b),
        pb_field("latitude_deg", 8, d),
        pb_field("longitude_deg", 9, d),
        pb_field("height_m", 10, d),
        pb_field("speed_mps", 11, d),
        pb_field("heading_deg", 12, d),
        pb_field("vertical_velocity_mps", 13, d),
        pb_field("longitudinal_accel_g", 14, d),
        pb_field("lateral_accel_g", 15, d),
        pb_field("distance_m", 16, d),
        pb_field("fix_valid", 17, b),
        pb_field("grade", 18, d),
        pb_field("cumulative_distance_m", 19, d),
        pb_field("fix_type", 21, Type::Uint32),
        pb_field("horizontal_accuracy_m", 22, d),
        pb_field("vertical_accuracy_m", 23, d),
        pb_field("speed_accuracy_mps", 24, d),
        pb_field("heading_accuracy_deg", 25, d),
        pb_field("pdop", 26, d),
    ];
    let mut extra = pb_field("extra", 20, Type::Message);
    extra.label = Some(Label::Repeated as i32);
    extra.type_name = Some(".roadlog.GnssFix.ExtraEntry".into());
    field.push(extra);
    let entry = DescriptorProto {
        name: Some("ExtraEntry".into()),
        field: vec![pb_field("key", 1, Type::String), pb_field("value", 2, d)],
        options: Some(prost_types::MessageOptions {
            map_entry: Some(true),
            ..Default::default()
        }),
        ..Default::default()
    };
    pb_file(DescriptorProto {
        name: Some("GnssFix".into()),
        field,
        nested_type: vec![entry],
        ..Default::default()
    })
}
