//! Decoded CAN signals as protobuf: one message type per DBC message, built at run time.
//!
//! Each DBC message `M` becomes the proto2 message `roadlog.can.M` on channel `/can/M`:
//! field 1 `_id` (the CAN identifier), then for the signal at DBC position `k` a `double`
//! field numbered `2 + 2k` named as the signal (so Foxglove plots `/can/M.Signal`), and for a
//! signal with a value table an enum field `Signal_label` numbered `3 + 2k` whose enum
//! `Signal_Values` names each table entry (`Signal_<text>`, the exact DBC text kept as the
//! value's comment in the descriptor's source info, which replay reads back). Fields are
//! optional with presence: a multiplexed signal that is not in a frame is not written.
//!
//! Against the JSON form this replaces, a frame of the dyno message is ~30 bytes instead of
//! ~150 and is written without formatting a number (the profile of issue 18: JSON and the
//! compression of its text were about a third of the daemon thread at 8 000 frames/s).
//! A message whose names cannot be protobuf identifiers keeps the JSON form; files recorded
//! with JSON keep replaying (the codec reads both).

use prost::Message as _;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::source_code_info::Location;
use prost_types::{
    DescriptorProto, EnumDescriptorProto, EnumValueDescriptorProto, FieldDescriptorProto,
    FileDescriptorProto, FileDescriptorSet, SourceCodeInfo,
};
use std::collections::{BTreeMap, HashSet};
use std::sync::Arc;

/// The package of every decoded-signals message type.
pub const PACKAGE: &str = "roadlog.can";
const ID_FIELD: &str = "_id";

/// One signal's place in the message type.
#[derive(Debug, Clone)]
pub(crate) struct SignalField {
    pub(crate) name: Arc<str>,
    pub(crate) number: u32,
    /// Whole numbers (an integer signal with factor 1 and offset 0) travel as `sint64`, a
    /// varint of one to three bytes; every other value as `double`.
    pub(crate) integer: bool,
    /// `(raw value, text)` of the value table, and the label field's number.
    pub(crate) labels: Vec<(i32, Arc<str>)>,
    pub(crate) label_number: Option<u32>,
}

/// The protobuf layout of one DBC message: field numbers, the schema bytes and the topic.
/// Built once per DBC message (or once per recorded channel on replay) and shared by every
/// decoded frame of it.
#[derive(Clone)]
pub struct CanLayout {
    pub message: Arc<str>,
    pub id: u32,
    /// `/can/<message>`.
    pub topic: Arc<str>,
    /// `roadlog.can.<message>`.
    pub schema_name: String,
    /// The `FileDescriptorSet` (the MCAP schema data and the live channel's schema).
    pub descriptor: Arc<[u8]>,
    /// In name order (their field numbers follow the DBC's order), so the encoder walks them
    /// beside a frame's decoded signals, which are in name order too.
    pub(crate) signals: Vec<SignalField>,
}

/// Two layouts are the same when their schemas are: the descriptor defines the encoding.
impl PartialEq for CanLayout {
    fn eq(&self, other: &Self) -> bool {
        self.descriptor == other.descriptor
    }
}

impl Eq for CanLayout {}

impl std::fmt::Debug for CanLayout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "CanLayout({})", self.schema_name)
    }
}

/// A signal as the DBC defines it, for [`CanLayout::new`].
pub struct SignalSpec<'a> {
    pub name: &'a Arc<str>,
    /// Every value is a whole number that fits an `i64` exactly.
    pub integer: bool,
    pub labels: Vec<(i64, &'a Arc<str>)>,
}

fn is_identifier(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

/// `Signal_<text>` with every character that cannot be in an identifier as `_`.
fn enum_value_name(signal: &str, text: &str, raw: i32) -> String {
    let body: String = text
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if body.trim_matches('_').is_empty() {
        format!("{signal}_{}", raw_suffix(raw))
    } else {
        format!("{signal}_{body}")
    }
}

fn raw_suffix(raw: i32) -> String {
    if raw < 0 {
        format!("m{}", raw.unsigned_abs())
    } else {
        raw.to_string()
    }
}

fn field(name: &str, number: u32, ty: Type) -> FieldDescriptorProto {
    FieldDescriptorProto {
        name: Some(name.into()),
        number: Some(number as i32),
        label: Some(Label::Optional as i32),
        r#type: Some(ty as i32),
        json_name: Some(name.into()),
        ..Default::default()
    }
}

/// The first field number protobuf reserves for itself.
const RESERVED_FROM: u32 = 19_000;

impl CanLayout {
    /// The layout of a DBC message; `None` when a name cannot be a protobuf identifier or two
    /// names would collide (the message then keeps the JSON form).
    pub fn new(message: &Arc<str>, id: u32, signals: &[SignalSpec]) -> Option<Self> {
        if !is_identifier(message) || 3 + 2 * signals.len() as u64 >= RESERVED_FROM as u64 {
            return None;
        }
        let mut names: HashSet<String> = HashSet::from([ID_FIELD.to_string()]);
        let mut claim = |n: &str| names.insert(n.to_string());
        let mut fields = vec![field(ID_FIELD, 1, Type::Uint32)];
        let mut enums = vec![];
        let mut comments = vec![];
        let mut out = Vec::with_capacity(signals.len());
        for (k, s) in signals.iter().enumerate() {
            let number = 2 + 2 * k as u32;
            if !is_identifier(s.name) || !claim(s.name) {
                return None;
            }
            let ty = if s.integer {
                Type::Sint64
            } else {
                Type::Double
            };
            fields.push(field(s.name, number, ty));
            let mut sf = SignalField {
                name: s.name.clone(),
                number,
                integer: s.integer,
                labels: vec![],
                label_number: None,
            };
            // Enum values are 32-bit; a table entry beyond that has no label in protobuf.
            let table: Vec<(i32, &Arc<str>)> = s
                .labels
                .iter()
                .filter_map(|(raw, t)| Some((i32::try_from(*raw).ok()?, *t)))
                .collect();
            if !table.is_empty() {
                let label_field = format!("{}_label", s.name);
                let enum_name = format!("{}_Values", s.name);
                if !claim(&label_field) || !claim(&enum_name) {
                    return None;
                }
                let mut values = vec![];
                for (raw, text) in &table {
                    let mut v = enum_value_name(s.name, text, *raw);
                    if !claim(&v) {
                        v = format!("{v}_{}", raw_suffix(*raw));
                        if !claim(&v) {
                            return None;
                        }
                    }
                    // Source info path: message 0 (4, 0), its enum (4, e), value (2, i).
                    let path = vec![4, 0, 4, enums.len() as i32, 2, values.len() as i32];
                    comments.push(Location {
                        path,
                        leading_comments: Some(text.to_string()),
                        ..Default::default()
                    });
                    values.push(EnumValueDescriptorProto {
                        name: Some(v),
                        number: Some(*raw),
                        options: None,
                    });
                    sf.labels.push((*raw, (*text).clone()));
                }
                let mut f = field(&label_field, number + 1, Type::Enum);
                f.type_name = Some(format!(".{PACKAGE}.{message}.{enum_name}"));
                fields.push(f);
                enums.push(EnumDescriptorProto {
                    name: Some(enum_name),
                    value: values,
                    ..Default::default()
                });
                sf.label_number = Some(number + 1);
            }
            out.push(sf);
        }
        let file = FileDescriptorProto {
            name: Some(format!("roadlog/can/{message}.proto")),
            package: Some(PACKAGE.into()),
            syntax: Some("proto2".into()),
            message_type: vec![DescriptorProto {
                name: Some(message.to_string()),
                field: fields,
                enum_type: enums,
                ..Default::default()
            }],
            source_code_info: (!comments.is_empty())
                .then_some(SourceCodeInfo { location: comments }),
            ..Default::default()
        };
        let descriptor = FileDescriptorSet { file: vec![file] }.encode_to_vec();
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Some(Self {
            message: message.clone(),
            id,
            topic: format!("/can/{message}").into(),
            schema_name: format!("{PACKAGE}.{message}"),
            descriptor: descriptor.into(),
            signals: out,
        })
    }

    /// The layout a recorded channel's schema describes (replay); `None` when the schema is
    /// not one of ours.
    pub fn from_descriptor(schema_name: &str, data: &[u8]) -> Option<Self> {
        let set = FileDescriptorSet::decode(data).ok()?;
        let file = set.file.first()?;
        let message = schema_name.strip_prefix(&format!("{PACKAGE}."))?;
        let (mi, m) = file
            .message_type
            .iter()
            .enumerate()
            .find(|(_, m)| m.name() == message)?;
        // The exact DBC texts, by (enum index, value index).
        let mut texts: BTreeMap<(i32, i32), &str> = BTreeMap::new();
        for l in file.source_code_info.iter().flat_map(|s| &s.location) {
            if let [4, m, 4, e, 2, v] = l.path[..]
                && m == mi as i32
            {
                texts.insert((e, v), l.leading_comments());
            }
        }
        let mut signals: Vec<SignalField> = vec![];
        for f in &m.field {
            let number = u32::try_from(f.number()).ok()?;
            match f.r#type() {
                Type::Uint32 if f.name() == ID_FIELD => {}
                Type::Double | Type::Sint64 => signals.push(SignalField {
                    name: f.name().into(),
                    number,
                    integer: f.r#type() == Type::Sint64,
                    labels: vec![],
                    label_number: None,
                }),
                Type::Enum => {
                    let enum_name = f.type_name().rsplit('.').next()?;
                    let (ei, e) = m
                        .enum_type
                        .iter()
                        .enumerate()
                        .find(|(_, e)| e.name() == enum_name)?;
                    let signal = signals.iter_mut().find(|s| s.number + 1 == number)?;
                    signal.label_number = Some(number);
                    for (vi, v) in e.value.iter().enumerate() {
                        let text =
                            texts
                                .get(&(ei as i32, vi as i32))
                                .copied()
                                .unwrap_or_else(|| {
                                    let n = v.name();
                                    n.strip_prefix(&format!("{}_", signal.name)).unwrap_or(n)
                                });
                        signal.labels.push((v.number(), text.into()));
                    }
                }
                _ => return None,
            }
        }
        Some(Self {
            message: message.into(),
            // Each message carries it (field 1); the schema does not.
            id: 0,
            topic: format!("/can/{message}").into(),
            schema_name: schema_name.to_string(),
            descriptor: data.into(),
            signals: {
                signals.sort_by(|a, b| a.name.cmp(&b.name));
                signals
            },
        })
    }
}
