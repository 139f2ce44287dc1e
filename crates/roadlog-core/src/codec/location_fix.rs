//! `foxglove.LocationFix` (the Foxglove Map panel's message) written once here, message and
//! schema, so that the pure core does not depend on the Foxglove SDK (which brought `mcap`,
//! `tracing`, `parking_lot`, `num_cpus`, `libc` and `arc-swap` below the core for this one
//! type). The root package's `tests/it/foxglove_schemas.rs` checks both against the SDK's:
//! the same bytes for the same fix, the same fields, numbers, types and names.
//!
//! The fields roadlog never sets (`velocity`, `color`, `metadata`) are in the schema but not
//! in the struct: a field left out is not on the wire either way.

use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::{
    DescriptorProto, EnumDescriptorProto, EnumValueDescriptorProto, FieldDescriptorProto,
    FileDescriptorProto, FileDescriptorSet, OneofDescriptorProto,
};

/// `google.protobuf.Timestamp`.
#[derive(Clone, PartialEq, prost::Message)]
pub struct Timestamp {
    #[prost(int64, tag = "1")]
    pub seconds: i64,
    #[prost(int32, tag = "2")]
    pub nanos: i32,
}

/// `foxglove.LocationFix`, the fields roadlog writes.
#[derive(Clone, PartialEq, prost::Message)]
pub struct LocationFix {
    #[prost(message, optional, tag = "6")]
    pub timestamp: Option<Timestamp>,
    #[prost(string, tag = "7")]
    pub frame_id: String,
    #[prost(double, tag = "1")]
    pub latitude: f64,
    #[prost(double, tag = "2")]
    pub longitude: f64,
    #[prost(double, tag = "3")]
    pub altitude: f64,
    /// Row-major 3×3, m² (east, north, up).
    #[prost(double, repeated, tag = "4")]
    pub position_covariance: Vec<f64>,
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    #[prost(int32, tag = "5")]
    pub position_covariance_type: i32,
    /// Radians, clockwise from north.
    #[prost(double, optional, tag = "10")]
    pub heading: Option<f64>,
}

/// The schema's name, as Foxglove and the SDK name it.
pub const SCHEMA_NAME: &str = "foxglove.LocationFix";

fn field(name: &str, json: &str, number: i32, ty: Type) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number),
        label: Some(Label::Optional as i32),
        r#type: Some(ty as i32),
        json_name: Some(json.into()),
        ..Default::default()
    }
}

fn of_type(mut f: FieldDescriptorProto, type_name: &str) -> FieldDescriptorProto {
    f.type_name = Some(type_name.into());
    f
}

fn repeated(mut f: FieldDescriptorProto) -> FieldDescriptorProto {
    f.label = Some(Label::Repeated as i32);
    f
}

/// A proto3 `optional` field: presence through a synthetic one-field oneof.
fn optional(mut f: FieldDescriptorProto, oneof: i32) -> FieldDescriptorProto {
    f.oneof_index = Some(oneof);
    f.proto3_optional = Some(true);
    f
}

fn message(name: &str, field: Vec<FieldDescriptorProto>) -> DescriptorProto {
    DescriptorProto {
        name: Some(name.into()),
        field,
        ..Default::default()
    }
}

fn file(name: &str, package: &str, deps: &[&str], m: DescriptorProto) -> FileDescriptorProto {
    FileDescriptorProto {
        name: Some(name.into()),
        package: Some(package.into()),
        dependency: deps.iter().map(|d| d.to_string()).collect(),
        message_type: vec![m],
        syntax: Some("proto3".into()),
        ..Default::default()
    }
}

fn location_fix_message() -> DescriptorProto {
    let d = Type::Double;
    let mut m = message(
        "LocationFix",
        vec![
            of_type(
                field("timestamp", "timestamp", 6, Type::Message),
                ".google.protobuf.Timestamp",
            ),
            field("frame_id", "frameId", 7, Type::String),
            field("latitude", "latitude", 1, d),
            field("longitude", "longitude", 2, d),
            field("altitude", "altitude", 3, d),
            repeated(field("position_covariance", "positionCovariance", 4, d)),
            of_type(
                field(
                    "position_covariance_type",
                    "positionCovarianceType",
                    5,
                    Type::Enum,
                ),
                ".foxglove.LocationFix.PositionCovarianceType",
            ),
            optional(field("heading", "heading", 10, d), 0),
            optional(
                of_type(
                    field("velocity", "velocity", 11, Type::Message),
                    ".foxglove.Vector3",
                ),
                1,
            ),
            optional(
                of_type(field("color", "color", 8, Type::Message), ".foxglove.Color"),
                2,
            ),
            repeated(of_type(
                field("metadata", "metadata", 9, Type::Message),
                ".foxglove.KeyValuePair",
            )),
        ],
    );
    m.oneof_decl = ["_heading", "_velocity", "_color"]
        .iter()
        .map(|n| OneofDescriptorProto {
            name: Some(n.to_string()),
            ..Default::default()
        })
        .collect();
    m.enum_type = vec![EnumDescriptorProto {
        name: Some("PositionCovarianceType".into()),
        value: ["UNKNOWN", "APPROXIMATED", "DIAGONAL_KNOWN", "KNOWN"]
            .iter()
            .zip(0..)
            .map(|(n, number)| EnumValueDescriptorProto {
                name: Some(n.to_string()),
                number: Some(number),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    }];
    m
}

/// The `FileDescriptorSet` of `foxglove.LocationFix` with the files it depends on.
pub fn descriptor() -> Vec<u8> {
    use prost::Message;
    let d = Type::Double;
    let xyz = |names: &[&str]| {
        names
            .iter()
            .zip(1..)
            .map(|(n, i)| field(n, n, i, d))
            .collect::<Vec<_>>()
    };
    let files = vec![
        file(
            "foxglove/Color.proto",
            "foxglove",
            &[],
            message("Color", xyz(&["r", "g", "b", "a"])),
        ),
        file(
            "foxglove/KeyValuePair.proto",
            "foxglove",
            &[],
            message(
                "KeyValuePair",
                vec![
                    field("key", "key", 1, Type::String),
                    field("value", "value", 2, Type::String),
                ],
            ),
        ),
        file(
            "foxglove/Vector3.proto",
            "foxglove",
            &[],
            message("Vector3", xyz(&["x", "y", "z"])),
        ),
        file(
            "google/protobuf/timestamp.proto",
            "google.protobuf",
            &[],
            message(
                "Timestamp",
                vec![
                    field("seconds", "seconds", 1, Type::Int64),
                    field("nanos", "nanos", 2, Type::Int32),
                ],
            ),
        ),
        file(
            "foxglove/LocationFix.proto",
            "foxglove",
            &[
                "foxglove/Color.proto",
                "foxglove/KeyValuePair.proto",
                "foxglove/Vector3.proto",
                "google/protobuf/timestamp.proto",
            ],
            location_fix_message(),
        ),
    ];
    FileDescriptorSet { file: files }.encode_to_vec()
}
