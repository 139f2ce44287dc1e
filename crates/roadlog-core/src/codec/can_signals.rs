//! Decoded CAN signals on their `/can/<Message>` channel: protobuf by the message's
//! [`CanLayout`] (see `crate::can_schema`), or the JSON form for a message without one and
//! for files recorded before the protobuf form.

use crate::can_schema::CanLayout;
use crate::event::CanSignals;
use prost::encoding::{WireType, decode_varint, encode_varint};
use std::collections::BTreeMap;
use std::sync::Arc;

/// The protobuf bytes of decoded signals of this message.
pub(crate) fn encode_proto(layout: &CanLayout, s: &CanSignals) -> Vec<u8> {
    let mut out = Vec::with_capacity(4 + 10 * layout.signals.len());
    encode_proto_into(layout, s, &mut out);
    out
}

/// [`encode_proto`] appending to `out`.
pub(crate) fn encode_proto_into(layout: &CanLayout, s: &CanSignals, out: &mut Vec<u8>) {
    encode_varint(u64::from(1u32 << 3), out);
    encode_varint(u64::from(s.id), out);
    // Both in name order: one pass, and the names are the DBC's own (same pointer).
    let mut values = s.signals.iter().peekable();
    let mut labels = s.labels.iter().peekable();
    for f in &layout.signals {
        match value_of(&mut values, &f.name).copied() {
            // Only a value that is exactly a whole number goes as one (anything else a
            // caller put there falls back to the double's wire type, which decode reads).
            Some(v) if f.integer && v.fract() == 0.0 && v.abs() < 9.0e15 => {
                encode_varint(u64::from(f.number << 3), out);
                let i = v as i64;
                encode_varint(((i << 1) ^ (i >> 63)) as u64, out);
            }
            Some(v) => {
                let key = f.number << 3 | WireType::SixtyFourBit as u32;
                encode_varint(u64::from(key), out);
                out.extend_from_slice(&v.to_le_bytes());
            }
            None => {}
        }
        if let Some(n) = f.label_number
            && let Some(text) = value_of(&mut labels, &f.name)
            && let Some((raw, _)) = f
                .labels
                .iter()
                .find(|(_, t)| Arc::ptr_eq(t, text) || t == text)
        {
            encode_varint(u64::from(n << 3), out);
            // Enums are int32 on the wire: negative values as 10-byte varints.
            encode_varint(i64::from(*raw) as u64, out);
        }
    }
}

/// The value named `name` among `values` (in name order, advanced past it), if any.
fn value_of<'a, V: Copy + 'a>(
    values: &mut std::iter::Peekable<impl Iterator<Item = (&'a Arc<str>, V)>>,
    name: &Arc<str>,
) -> Option<V> {
    while let Some(&(k, v)) = values.peek() {
        if Arc::ptr_eq(k, name) || **k == **name {
            values.next();
            return Some(v);
        }
        if **k > **name {
            return None;
        }
        values.next();
    }
    None
}

/// Decoded signals back from their protobuf bytes; `None` when the bytes are not a
/// message of this layout.
pub(crate) fn decode_proto(layout: &Arc<CanLayout>, mut data: &[u8]) -> Option<CanSignals> {
    let mut out = CanSignals {
        message: layout.message.clone(),
        id: layout.id,
        signals: Default::default(),
        labels: Default::default(),
        layout: Some(layout.clone()),
    };
    while !data.is_empty() {
        let key = decode_varint(&mut data).ok()?;
        let (number, wire) = ((key >> 3) as u32, key & 7);
        match wire {
            0 => {
                let v = decode_varint(&mut data).ok()?;
                if number == 1 {
                    out.id = u32::try_from(v).ok()?;
                } else if let Some(f) = layout.signals.iter().find(|f| f.number == number) {
                    let i = ((v >> 1) as i64) ^ -((v & 1) as i64);
                    out.signals.insert(f.name.clone(), i as f64);
                } else if let Some(f) = layout
                    .signals
                    .iter()
                    .find(|f| f.label_number == Some(number))
                    && let Some((_, t)) = f.labels.iter().find(|(r, _)| *r == v as i64 as i32)
                {
                    out.labels.insert(f.name.clone(), t.clone());
                }
            }
            1 => {
                let (bytes, rest) = data.split_first_chunk::<8>()?;
                data = rest;
                let f = layout.signals.iter().find(|f| f.number == number)?;
                out.signals
                    .insert(f.name.clone(), f64::from_le_bytes(*bytes));
            }
            _ => return None,
        }
    }
    Some(out)
}

/// The JSON schema of a DBC message channel without a protobuf layout, built from the signal
/// names in its first message.
pub(crate) fn json_spec(topic: &str, first: &[u8]) -> super::ChannelSpec {
    let name = topic.trim_start_matches(super::CAN_SIGNALS_PREFIX);
    let keys: Vec<String> = serde_json::from_slice::<BTreeMap<String, serde_json::Value>>(first)
        .map(|m| m.into_keys().filter(|k| !k.starts_with('_')).collect())
        .unwrap_or_default();
    let mut props = serde_json::Map::new();
    for k in keys {
        props.insert(k, serde_json::json!({"type": "number"}));
    }
    props.insert("_id".into(), serde_json::json!({"type": "integer"}));
    props.insert(
        "_labels".into(),
        serde_json::json!({"type":"object","additionalProperties":{"type":"string"}}),
    );
    let schema = serde_json::json!({
        "title": format!("roadlog.can.{name}"),
        "type": "object",
        "properties": props,
        "additionalProperties": {"type": "number"},
    });
    super::ChannelSpec {
        schema_name: format!("roadlog.can.{name}"),
        schema_encoding: "jsonschema".into(),
        schema_data: std::borrow::Cow::Owned(schema.to_string().into_bytes()),
        message_encoding: "json".into(),
    }
}

/// `{"Signal":value,...,"_id":id,"_labels":{...}}` with keys in sorted order — the bytes a
/// sorted `serde_json::Map` gives, written without building one.
pub(crate) fn encode_json(s: &CanSignals) -> Vec<u8> {
    enum Item {
        Signal(f64),
        Id,
        Labels,
    }
    let mut items: Vec<(&str, Item)> = s
        .signals
        .iter()
        .map(|(k, v)| (&**k, Item::Signal(*v)))
        .collect();
    items.push(("_id", Item::Id));
    if !s.labels.is_empty() {
        items.push(("_labels", Item::Labels));
    }
    items.sort_by(|a, b| a.0.cmp(b.0));
    let mut out = Vec::with_capacity(24 * items.len());
    out.push(b'{');
    for (i, (k, item)) in items.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        // Writing into a Vec cannot fail.
        let _ = serde_json::to_writer(&mut out, k);
        out.push(b':');
        let _ = match item {
            Item::Signal(v) => serde_json::to_writer(&mut out, v),
            Item::Id => serde_json::to_writer(&mut out, &s.id),
            Item::Labels => serde_json::to_writer(&mut out, &s.labels),
        };
    }
    out.push(b'}');
    out
}

/// Decoded signals of message `message` from their JSON form (messages without a layout,
/// and every file recorded before the protobuf form).
pub(crate) fn decode_json(message: &str, data: &[u8]) -> Option<CanSignals> {
    let m: BTreeMap<String, serde_json::Value> = serde_json::from_slice(data).ok()?;
    let mut s = CanSignals {
        message: message.into(),
        id: 0,
        signals: Default::default(),
        labels: Default::default(),
        layout: None,
    };
    for (k, v) in m {
        match k.as_str() {
            "_id" => s.id = v.as_u64()? as u32,
            "_labels" => s.labels = serde_json::from_value(v).ok()?,
            _ => {
                s.signals.insert(k.into(), v.as_f64()?);
            }
        }
    }
    Some(s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::can_schema::SignalSpec;

    fn layout() -> CanLayout {
        let gear: Arc<str> = "Gear".into();
        let torque: Arc<str> = "EngineTorque".into();
        let (first, odd, neg): (Arc<str>, Arc<str>, Arc<str>) =
            ("first gear".into(), "**".into(), "reverse".into());
        CanLayout::new(
            &"DynoTorque".into(),
            0x120,
            &[
                SignalSpec {
                    name: &torque,
                    integer: false,
                    labels: vec![],
                },
                SignalSpec {
                    name: &gear,
                    integer: true,
                    labels: vec![(1, &first), (2, &odd), (-1, &neg)],
                },
            ],
        )
        .unwrap()
    }

    #[test]
    fn signals_round_trip_with_their_exact_labels() {
        let l = Arc::new(layout());
        let s = CanSignals {
            message: l.message.clone(),
            id: 0x120,
            signals: [("EngineTorque".into(), -12.5), ("Gear".into(), -1.0)].into(),
            labels: [("Gear".into(), "reverse".into())].into(),
            layout: Some(l.clone()),
        };
        let bytes = encode_proto(&l, &s);
        assert!(bytes.len() < 40, "{} bytes", bytes.len());
        assert_eq!(decode_proto(&l, &bytes), Some(s.clone()));
        // What a file holds is enough to read it back: the schema alone.
        let back = Arc::new(CanLayout::from_descriptor(&l.schema_name, &l.descriptor).unwrap());
        assert_eq!(decode_proto(&back, &bytes), Some(s));
        assert_eq!(back.signals[1].labels[0].1.as_ref(), "first gear");
    }

    #[test]
    fn names_that_cannot_be_identifiers_keep_json() {
        let bad: Arc<str> = "1st".into();
        let sig = [SignalSpec {
            name: &bad,
            integer: false,
            labels: vec![],
        }];
        assert!(CanLayout::new(&"M".into(), 1, &sig).is_none());
        let dup: Arc<str> = "_id".into();
        let sig = [SignalSpec {
            name: &dup,
            integer: false,
            labels: vec![],
        }];
        assert!(CanLayout::new(&"M".into(), 1, &sig).is_none());
    }

    #[test]
    fn garbage_is_not_a_message() {
        let l = Arc::new(layout());
        assert_eq!(decode_proto(&l, &[0x11]), None, "a double cut short");
        assert_eq!(
            decode_proto(&l, &[0x7a, 0x00]),
            None,
            "a length-delimited field"
        );
        assert_eq!(
            decode_proto(&l, &[0x81, 0x01, 0, 0, 0, 0, 0, 0, 0, 0]),
            None,
            "an unknown field"
        );
    }
}
