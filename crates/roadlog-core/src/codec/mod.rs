//! Envelope ⇄ MCAP channel payloads, shared by the recorder (encode) and replay (decode).
//!
//! Topics and encodings:
//! * `/gnss/fix` — `foxglove.LocationFix` (protobuf), for the Foxglove Map panel;
//! * `/gnss/fields` — every decoded field of each fix (protobuf `roadlog.GnssFix`);
//!   replay reads this channel, not `/gnss/fix`;
//! * `/can/raw` — raw frames (protobuf `roadlog.CanFrame`: compact, and readable by Foxglove);
//! * `/can/<Message>` — one channel per DBC message, one numeric property per signal, plus
//!   `_id` and `_labels` (value-table text), so each signal plots by name;
//! * `/roadlog/clock` — clock anchor pairs (`roadlog.ClockAnchor`);
//! * `/roadlog/status` — periodic counters per component (`roadlog.Status`);
//! * `/roadlog/events` — notable occurrences (`roadlog.Notice`);
//! * `/analysis/...` — analysis results (JSON, tagged by `kind`; see `core::analysis::Output`).

mod can_frame;
mod can_signals;
mod descriptors;
pub mod location_fix;

pub use descriptors::{can_frame_descriptor, gnss_fix_descriptor};

use crate::can_schema::CanLayout;
use crate::event::*;
use std::borrow::Cow;
use std::sync::Arc;

pub const TOPIC_FIX: &str = "/gnss/fix";
pub const TOPIC_GNSS_FIELDS: &str = "/gnss/fields";
pub const TOPIC_CAN_RAW: &str = "/can/raw";
pub const TOPIC_CLOCK: &str = "/roadlog/clock";
pub const TOPIC_STATUS: &str = "/roadlog/status";
pub const TOPIC_EVENTS: &str = "/roadlog/events";
pub const CAN_SIGNALS_PREFIX: &str = "/can/";

/// Schema and encodings of a channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelSpec {
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema_data: Cow<'static, [u8]>,
    pub message_encoding: String,
}

/// One MCAP message produced from an envelope.
#[derive(Debug, Clone)]
pub struct Encoded {
    pub topic: Topic,
    pub data: Vec<u8>,
    /// Gives the channel's schema the first time the topic is seen in a file.
    pub spec: Spec,
}

/// A channel's topic: a constant, or shared with a decoded message's layout (no allocation
/// per message either way).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Topic {
    Static(&'static str),
    Shared(Arc<str>),
}

impl std::ops::Deref for Topic {
    type Target = str;
    fn deref(&self) -> &str {
        match self {
            Topic::Static(s) => s,
            Topic::Shared(s) => s,
        }
    }
}

impl AsRef<str> for Topic {
    fn as_ref(&self) -> &str {
        self
    }
}

impl std::fmt::Display for Topic {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self)
    }
}

impl PartialEq<&str> for Topic {
    fn eq(&self, other: &&str) -> bool {
        &**self == *other
    }
}

impl PartialEq<String> for Topic {
    fn eq(&self, other: &String) -> bool {
        **self == **other
    }
}

/// The schema of a decoded-signals channel with a protobuf layout.
fn layout_spec(l: &CanLayout) -> ChannelSpec {
    ChannelSpec {
        schema_name: l.schema_name.clone(),
        schema_encoding: "protobuf".into(),
        schema_data: Cow::Owned(l.descriptor.to_vec()),
        message_encoding: "protobuf".into(),
    }
}

/// Where a channel's schema comes from.
#[derive(Debug, Clone)]
pub enum Spec {
    /// Built from the first message (or constant).
    Of(fn(&Encoded) -> ChannelSpec),
    /// A DBC message's protobuf layout.
    Can(Arc<CanLayout>),
}

impl Encoded {
    /// The channel's schema and encodings.
    pub fn spec(&self) -> ChannelSpec {
        match &self.spec {
            Spec::Of(f) => f(self),
            Spec::Can(l) => layout_spec(l),
        }
    }
}

fn json_spec(name: &str, schema: &'static str) -> ChannelSpec {
    ChannelSpec {
        schema_name: name.into(),
        schema_encoding: "jsonschema".into(),
        schema_data: Cow::Borrowed(schema.as_bytes()),
        message_encoding: "json".into(),
    }
}

macro_rules! obj_schema {
    ($title:expr, { $($k:literal : $v:expr),* $(,)? }) => {
        concat!(r#"{"title":""#, $title, r#"","type":"object","properties":{"#,
            $( "\"", $k, "\":", $v, "," ,)* r#""_":{}}}"#)
    };
}

const CLOCK_SCHEMA: &str = obj_schema!("roadlog.ClockAnchor", {
    "mono_ns": r#"{"type":"integer"}"#,
    "wall_ns": r#"{"type":"integer"}"#,
    "gnss_utc_ns": r#"{"type":["integer","null"]}"#,
    "offset_ns": r#"{"type":"integer","description":"log_time = mono + offset"}"#,
    "source": r#"{"type":"string","enum":["system","gnss"]}"#,
    "system_step_ns": r#"{"type":"integer"}"#,
    "offset_change_ns": r#"{"type":"integer"}"#,
});
const STATUS_SCHEMA: &str = obj_schema!("roadlog.Status", {
    "component": r#"{"type":"string"}"#,
    "state": r#"{"type":"string"}"#,
    "counters": r#"{"type":"object","additionalProperties":{"type":"number"}}"#,
    "detail": r#"{"type":"string"}"#,
});
const NOTICE_SCHEMA: &str = obj_schema!("roadlog.Notice", {
    "component": r#"{"type":"string"}"#,
    "kind": r#"{"type":"string"}"#,
    "detail": r#"{"type":"string"}"#,
    "uploaded": r#"{"type":"object","description":"file_uploaded only","properties":{"key":{"type":"string"},"bytes":{"type":"integer"},"sha256":{"type":"string"}}}"#,
});

fn fix_spec(_: &Encoded) -> ChannelSpec {
    ChannelSpec {
        schema_name: location_fix::SCHEMA_NAME.into(),
        schema_encoding: "protobuf".into(),
        schema_data: Cow::Owned(location_fix::descriptor()),
        message_encoding: "protobuf".into(),
    }
}
fn can_frame_spec(_: &Encoded) -> ChannelSpec {
    can_frame_spec_of()
}

fn can_frame_spec_of() -> ChannelSpec {
    ChannelSpec {
        schema_name: "roadlog.CanFrame".into(),
        schema_encoding: "protobuf".into(),
        schema_data: Cow::Owned(can_frame_descriptor()),
        message_encoding: "protobuf".into(),
    }
}

fn gnss_spec(_: &Encoded) -> ChannelSpec {
    ChannelSpec {
        schema_name: "roadlog.GnssFix".into(),
        schema_encoding: "protobuf".into(),
        schema_data: Cow::Owned(gnss_fix_descriptor()),
        message_encoding: "protobuf".into(),
    }
}

fn clock_spec(_: &Encoded) -> ChannelSpec {
    json_spec("roadlog.ClockAnchor", CLOCK_SCHEMA)
}
fn status_spec(_: &Encoded) -> ChannelSpec {
    json_spec("roadlog.Status", STATUS_SCHEMA)
}
fn notice_spec(_: &Encoded) -> ChannelSpec {
    json_spec("roadlog.Notice", NOTICE_SCHEMA)
}

/// The schema of an analysis channel: the first message's top-level fields and their JSON
/// types (numbers plot by name in Foxglove). Every field may also be null: many are optional
/// (`since_s` of an idle coast-down state, `rms_kw` before any power), and the first message
/// cannot tell which.
fn analysis_spec(e: &Encoded) -> ChannelSpec {
    let name = format!(
        "roadlog.analysis.{}",
        e.topic.trim_start_matches("/analysis/").replace('/', ".")
    );
    let mut props = serde_json::Map::new();
    if let Ok(serde_json::Value::Object(m)) = serde_json::from_slice(&e.data) {
        for (k, v) in m {
            let ty = match v {
                serde_json::Value::Number(_) => "number",
                serde_json::Value::String(_) => "string",
                serde_json::Value::Bool(_) => "boolean",
                serde_json::Value::Array(_) => "array",
                serde_json::Value::Object(_) => "object",
                serde_json::Value::Null => continue,
            };
            props.insert(k, serde_json::json!({ "type": [ty, "null"] }));
        }
    }
    let schema = serde_json::json!({"title": name, "type": "object", "properties": props});
    ChannelSpec {
        schema_name: name,
        schema_encoding: "jsonschema".into(),
        schema_data: Cow::Owned(schema.to_string().into_bytes()),
        message_encoding: "json".into(),
    }
}

fn json<T: serde::Serialize>(v: &T) -> Vec<u8> {
    // Serialising our own plain structs to JSON cannot fail (no maps with non-string keys).
    serde_json::to_vec(v).unwrap_or_default()
}

/// ENU position covariance, m², from the receiver's accuracy estimates: hAcc is the 2-D
/// figure, so east and north each get (hAcc/√2)²; zeros without them.
fn covariance(f: &GnssFix) -> Vec<f64> {
    let mut c = vec![0.0; 9];
    if let (Some(h), Some(v)) = (f.horizontal_accuracy_m, f.vertical_accuracy_m) {
        (c[0], c[4], c[8]) = (h * h / 2.0, h * h / 2.0, v * v);
    }
    c
}

fn location_fix(env: &Envelope, f: &GnssFix) -> Option<Vec<u8>> {
    let (lat, lon) = (f.latitude_deg?, f.longitude_deg?);
    let t = env.source_time_ns.unwrap_or(env.log_time_ns);
    let msg = location_fix::LocationFix {
        timestamp: Some(location_fix::Timestamp {
            seconds: (t / 1_000_000_000).min(u32::MAX as u64) as i64,
            nanos: (t % 1_000_000_000) as i32,
        }),
        frame_id: "gnss".into(),
        latitude: lat,
        longitude: lon,
        altitude: f.height_m.unwrap_or(0.0),
        position_covariance: covariance(f),
        // DIAGONAL_KNOWN with the receiver's accuracies (UBX), else UNKNOWN.
        position_covariance_type: match (f.horizontal_accuracy_m, f.vertical_accuracy_m) {
            (Some(_), Some(_)) => 2,
            _ => 0,
        },
        heading: f.heading_deg.map(f64::to_radians),
    };
    Some(prost::Message::encode_to_vec(&msg))
}

/// The MCAP messages for one envelope (a GNSS fix gives two: Map view and full fields).
pub fn encode(env: &Envelope) -> Vec<Encoded> {
    let one = |topic: &'static str, data: Vec<u8>, spec: fn(&Encoded) -> ChannelSpec| {
        vec![Encoded {
            topic: Topic::Static(topic),
            data,
            spec: Spec::Of(spec),
        }]
    };
    match &env.payload {
        Payload::Gnss(f) => {
            let mut v = Vec::with_capacity(2);
            if f.has_position()
                && let Some(d) = location_fix(env, f)
            {
                v.push(Encoded {
                    topic: Topic::Static(TOPIC_FIX),
                    data: d,
                    spec: Spec::Of(fix_spec),
                });
            }
            v.push(Encoded {
                topic: Topic::Static(TOPIC_GNSS_FIELDS),
                data: prost::Message::encode_to_vec(f),
                spec: Spec::Of(gnss_spec),
            });
            v
        }
        Payload::CanFrame(f) => {
            let mut data = Vec::new();
            can_frame::encode_into(f, &mut data);
            one(TOPIC_CAN_RAW, data, can_frame_spec)
        }
        Payload::CanSignals(s) => vec![match &s.layout {
            Some(l) => Encoded {
                topic: Topic::Shared(l.topic.clone()),
                data: can_signals::encode_proto(l, s),
                spec: Spec::Can(l.clone()),
            },
            None => Encoded {
                topic: Topic::Shared(format!("{CAN_SIGNALS_PREFIX}{}", s.message).into()),
                data: can_signals::encode_json(s),
                spec: Spec::Of(|e| can_signals::json_spec(&e.topic, &e.data)),
            },
        }],
        Payload::Clock(a) => one(TOPIC_CLOCK, json(a), clock_spec),
        Payload::Status(s) => one(TOPIC_STATUS, json(s), status_spec),
        Payload::Event(n) => one(TOPIC_EVENTS, json(n), notice_spec),
        Payload::Analysis(o) => vec![Encoded {
            topic: Topic::Static(o.topic()),
            data: json(o),
            spec: Spec::Of(analysis_spec),
        }],
    }
}

/// A message of the CAN hot path, written straight into a writer's buffer: no topic string,
/// no data vector, no layout reference counted per message (the allocations and frees of
/// [`encode`]'s results were ~8 % of the daemon thread at 32 000 frames/s, issue 18).
pub struct Direct<'a> {
    pub topic: &'a str,
    payload: &'a Payload,
}

/// The direct form of a raw CAN frame or of protobuf decoded signals; `None` for the others
/// (use [`encode`]).
pub fn direct(env: &Envelope) -> Option<Direct<'_>> {
    let topic = match &env.payload {
        Payload::CanFrame(_) => TOPIC_CAN_RAW,
        Payload::CanSignals(CanSignals {
            layout: Some(l), ..
        }) => &l.topic,
        _ => return None,
    };
    Some(Direct {
        topic,
        payload: &env.payload,
    })
}

impl Direct<'_> {
    /// Append the message's bytes to `out` (the same bytes [`encode`] gives).
    pub fn encode_into(&self, out: &mut Vec<u8>) {
        match self.payload {
            Payload::CanFrame(f) => can_frame::encode_into(f, out),
            Payload::CanSignals(s) => {
                if let Some(l) = &s.layout {
                    can_signals::encode_proto_into(l, s, out);
                }
            }
            _ => {}
        }
    }

    /// The channel's schema (the first time the topic is seen in a file).
    pub fn spec(&self) -> ChannelSpec {
        match self.payload {
            Payload::CanSignals(CanSignals {
                layout: Some(l), ..
            }) => layout_spec(l),
            _ => can_frame_spec_of(),
        }
    }
}

/// Rebuild the payload of a recorded message of a channel without a protobuf CAN layout;
/// `None` for derived or unknown channels.
pub fn decode(topic: &str, data: &[u8]) -> Option<Payload> {
    decode_in(topic, None, data)
}

/// The protobuf layout a recorded channel's schema gives its decoded CAN signals, if any
/// (compute it once per channel and pass it to [`decode_in`]).
pub fn channel_layout(
    topic: &str,
    message_encoding: &str,
    schema_name: &str,
    schema_data: &[u8],
) -> Option<Arc<CanLayout>> {
    (topic.starts_with(CAN_SIGNALS_PREFIX)
        && topic != TOPIC_CAN_RAW
        && message_encoding == "protobuf")
        .then(|| CanLayout::from_descriptor(schema_name, schema_data))
        .flatten()
        .map(Arc::new)
}

/// Rebuild the payload of a recorded message, with its channel's CAN layout when it has one.
pub fn decode_in(topic: &str, layout: Option<&Arc<CanLayout>>, data: &[u8]) -> Option<Payload> {
    match topic {
        TOPIC_FIX => None,
        // Files from before the protobuf channel hold JSON (a GnssFix never starts with `{`,
        // which would be field 15 with the group wire type).
        TOPIC_GNSS_FIELDS if data.first() == Some(&b'{') => {
            serde_json::from_slice(data).ok().map(Payload::Gnss)
        }
        TOPIC_GNSS_FIELDS => <GnssFix as prost::Message>::decode(data)
            .ok()
            .map(|f| Payload::Gnss(Box::new(f))),
        // Files from roadlog 0.1 before the protobuf channel hold JSON; a protobuf CanFrame
        // never starts with `{` (that would be field 15, which it does not have).
        TOPIC_CAN_RAW if data.first() == Some(&b'{') => {
            serde_json::from_slice(data).ok().map(Payload::CanFrame)
        }
        TOPIC_CAN_RAW => <CanFrame as prost::Message>::decode(data)
            .ok()
            .map(Payload::CanFrame),
        TOPIC_CLOCK => serde_json::from_slice(data).ok().map(Payload::Clock),
        TOPIC_STATUS => serde_json::from_slice(data).ok().map(Payload::Status),
        TOPIC_EVENTS => serde_json::from_slice(data).ok().map(Payload::Event),
        t if t.starts_with("/analysis/") => {
            serde_json::from_slice(data).ok().map(Payload::Analysis)
        }
        t if t.starts_with(CAN_SIGNALS_PREFIX) => match layout {
            Some(l) => can_signals::decode_proto(l, data).map(Payload::CanSignals),
            None => can_signals::decode_json(&t[CAN_SIGNALS_PREFIX.len()..], data)
                .map(Payload::CanSignals),
        },
        _ => None,
    }
}

#[cfg(test)]
mod tests;
