//! Run-time CAN signal decoding from a DBC file (parsed by `can-dbc`).
//!
//! `can-dbc` parses DBC text but does not decode frames, so the bit extraction lives here:
//! Intel (little-endian) and Motorola (big-endian, DBC "sawtooth" start bit) byte order,
//! signed and unsigned integers, IEEE float/double signals (`SIG_VALTYPE_`), factor and
//! offset, value tables as text, standard and extended IDs, and simple multiplexing.

use crate::can_schema::{CanLayout, SignalSpec};
use crate::event::{CanSignals, Named};
use can_dbc::{ByteOrder, Dbc, MessageId, MultiplexIndicator, SignalExtendedValueType, ValueType};
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

#[derive(Debug, Clone)]
enum Kind {
    Int { signed: bool },
    F32,
    F64,
}

#[derive(Debug, Clone)]
pub struct SignalDef {
    /// Shared so a decoded frame names its signals without allocating.
    pub name: Arc<str>,
    pub start_bit: u32,
    pub size: u32,
    pub little_endian: bool,
    kind: Kind,
    pub factor: f64,
    pub offset: f64,
    pub unit: String,
    /// `Some(v)`: only present when the message's multiplexor equals `v`.
    pub mux_value: Option<u64>,
    pub is_multiplexor: bool,
    /// Value table, sorted by raw value (binary search per frame, no hashing).
    pub labels: Vec<(i64, Arc<str>)>,
}

#[derive(Debug, Clone)]
pub struct MessageDef {
    pub name: Arc<str>,
    pub id: u32,
    pub extended: bool,
    pub size: usize,
    pub signals: Vec<SignalDef>,
    /// The protobuf form of its decoded signals (`None`: JSON; see `crate::can_schema`).
    pub layout: Option<Arc<CanLayout>>,
    /// Indexes of `signals` in name order: decoded in this order, a frame's signals are
    /// appended to their sorted map without searching.
    by_name: Vec<usize>,
    /// The multiplexor signal's index, found once (not per frame).
    multiplexor: Option<usize>,
    /// How many signals have a value table: a frame's labels are allocated once, at size.
    labeled: usize,
}

impl MessageDef {
    fn with_layout(mut self) -> Self {
        self.by_name = (0..self.signals.len()).collect();
        self.by_name
            .sort_by(|&a, &b| self.signals[a].name.cmp(&self.signals[b].name));
        self.multiplexor = self.signals.iter().position(|s| s.is_multiplexor);
        self.labeled = self.signals.iter().filter(|s| !s.labels.is_empty()).count();
        let specs: Vec<SignalSpec> = self
            .signals
            .iter()
            .map(|s| {
                let labels: Vec<(i64, &Arc<str>)> = s.labels.iter().map(|(r, t)| (*r, t)).collect();
                SignalSpec {
                    name: &s.name,
                    integer: matches!(s.kind, Kind::Int { .. })
                        && s.factor == 1.0
                        && s.offset == 0.0
                        && s.size < 64,
                    labels,
                }
            })
            .collect();
        let layout = CanLayout::new(&self.name, self.id, &specs).map(Arc::new);
        self.layout = layout;
        self
    }
}

/// A compiled DBC, ready to decode frames.
#[derive(Debug, Clone, Default)]
pub struct DbcDecoder {
    /// Looked up once per frame: a fixed-seed fast hash (SipHash took about 20 ns a frame).
    messages: HashMap<(u32, bool), MessageDef, foldhash::fast::FixedState>,
}

#[derive(Debug, thiserror::Error)]
pub enum DbcLoadError {
    #[error("the DBC does not parse: {0}")]
    Parse(String),
    #[error(
        "the DBC's message {0} is {1} bytes long; a CAN frame carries at most 64: fix its `BO_` line"
    )]
    TooLong(String, u64),
}

/// A parse error in one line: where, what was expected, and the line itself (the parser's
/// own message spans several lines with a caret drawing).
fn describe_parse_error(e: &can_dbc::DbcError) -> String {
    let full = e.to_string();
    let mut at = None;
    let mut expected = None;
    let mut text = None;
    for l in full.lines() {
        let t = l.trim();
        if let Some(pos) = t.strip_prefix("--> ") {
            at = Some(pos.to_string());
        } else if let Some(x) = t.strip_prefix("= ") {
            expected = Some(x.to_string());
        } else if let Some((num, rest)) = t.split_once(" | ")
            && num.trim().parse::<u32>().is_ok()
        {
            text = Some(rest.trim().to_string());
        }
    }
    match (at, expected) {
        (Some(at), Some(x)) => {
            let (line, col) = at.split_once(':').unwrap_or((&at, "?"));
            format!(
                "line {line}, column {col}: {x}{}",
                text.map_or(String::new(), |t| format!(" in `{t}`"))
            )
        }
        _ => full.lines().next().unwrap_or_default().to_string(),
    }
}

impl DbcDecoder {
    /// Compile a DBC file's bytes: UTF-8, or Latin-1 when not (real DBC files often carry a
    /// `°` or `µ` in Latin-1).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DbcLoadError> {
        match std::str::from_utf8(bytes) {
            Ok(t) => Self::from_text(t),
            Err(_) => Self::from_text(&crate::decode::vbo::decode_text(bytes)),
        }
    }

    /// Compile DBC text.
    pub fn from_text(text: &str) -> Result<Self, DbcLoadError> {
        let dbc = Dbc::try_from(text).map_err(|e| DbcLoadError::Parse(describe_parse_error(&e)))?;
        let mut messages = HashMap::default();
        for m in &dbc.messages {
            if m.size > crate::can_payload::MAX_CAN_PAYLOAD as u64 {
                return Err(DbcLoadError::TooLong(m.name.clone(), m.size));
            }
            let (id, extended) = match m.id {
                MessageId::Standard(i) => (i as u32, false),
                MessageId::Extended(i) => (i, true),
            };
            let signals = m
                .signals
                .iter()
                .map(|s| {
                    let kind = match dbc.extended_value_type_for_signal(m.id, &s.name) {
                        Some(SignalExtendedValueType::IEEEfloat32Bit) => Kind::F32,
                        Some(SignalExtendedValueType::IEEEdouble64bit) => Kind::F64,
                        _ => Kind::Int {
                            signed: s.value_type == ValueType::Signed,
                        },
                    };
                    let mut labels: Vec<(i64, Arc<str>)> = dbc
                        .value_descriptions_for_signal(m.id, &s.name)
                        .map(|v| {
                            v.iter()
                                .map(|d| (d.id, Arc::from(d.description.as_str())))
                                .collect()
                        })
                        .unwrap_or_default();
                    labels.sort_by_key(|(r, _)| *r);
                    labels.dedup_by_key(|(r, _)| *r);
                    let (mux_value, is_multiplexor) = match s.multiplexer_indicator {
                        MultiplexIndicator::Multiplexor => (None, true),
                        MultiplexIndicator::MultiplexedSignal(v) => (Some(v), false),
                        MultiplexIndicator::MultiplexorAndMultiplexedSignal(v) => (Some(v), true),
                        MultiplexIndicator::Plain => (None, false),
                    };
                    SignalDef {
                        name: Arc::from(s.name.as_str()),
                        start_bit: s.start_bit as u32,
                        size: s.size as u32,
                        little_endian: s.byte_order == ByteOrder::LittleEndian,
                        kind,
                        factor: s.factor,
                        offset: s.offset,
                        unit: s.unit.clone(),
                        mux_value,
                        is_multiplexor,
                        labels,
                    }
                })
                .collect();
            messages.insert(
                (id, extended),
                MessageDef {
                    name: Arc::from(m.name.as_str()),
                    id,
                    extended,
                    size: m.size as usize,
                    signals,
                    layout: None,
                    by_name: vec![],
                    multiplexor: None,
                    labeled: 0,
                }
                .with_layout(),
            );
        }
        Ok(Self { messages })
    }

    pub fn message(&self, id: u32, extended: bool) -> Option<&MessageDef> {
        self.messages.get(&(id, extended))
    }

    /// Whether `Message.Signal` names a signal of this DBC.
    pub fn has_signal(&self, qualified: &str) -> bool {
        let Some((m, sig)) = qualified.split_once('.') else {
            return false;
        };
        self.messages
            .values()
            .any(|d| &*d.name == m && d.signals.iter().any(|s| &*s.name == sig))
    }

    /// `(Message.Signal, unit)` of every signal with a unit, in name order (recorded so a
    /// `.vbo` export can name its CAN channels' units).
    pub fn signal_units(&self) -> Vec<(String, String)> {
        let mut v: Vec<(String, String)> = self
            .messages
            .values()
            .flat_map(|m| {
                m.signals
                    .iter()
                    .filter(|s| !s.unit.trim().is_empty())
                    .map(|s| (format!("{}.{}", m.name, s.name), s.unit.clone()))
            })
            .collect();
        v.sort();
        v.dedup();
        v
    }

    /// (id, extended) of every message, for kernel receive filters.
    pub fn message_ids(&self) -> Vec<(u32, bool)> {
        let mut v: Vec<_> = self.messages.keys().copied().collect();
        v.sort_unstable();
        v
    }

    /// Decode a frame; `None` when the ID is not in the DBC.
    pub fn decode(&self, id: u32, extended: bool, data: &[u8]) -> Option<CanSignals> {
        self.decode_into(id, extended, data, &mut SpareSignals::default())
    }

    /// Decode a frame into vectors from `spare` (decoded frames' vectors handed back with
    /// [`SpareSignals::give_back`]): once warm, no allocation per frame.
    pub fn decode_into(
        &self,
        id: u32,
        extended: bool,
        data: &[u8],
        spare: &mut SpareSignals,
    ) -> Option<CanSignals> {
        let m = self.messages.get(&(id, extended))?;
        let mux = m.multiplexor.and_then(|i| raw_bits(&m.signals[i], data));
        let mut out = CanSignals {
            message: m.name.clone(),
            id,
            signals: spare.values.pop().unwrap_or_default(),
            labels: if m.labeled == 0 {
                Named::default()
            } else {
                spare.labels.pop().unwrap_or_default()
            },
            layout: m.layout.clone(),
        };
        out.signals.reserve_total(m.signals.len());
        out.labels.reserve_total(m.labeled);
        for s in m.by_name.iter().map(|&k| &m.signals[k]) {
            if let Some(v) = s.mux_value
                && mux != Some(v)
            {
                continue;
            }
            let Some(raw) = raw_bits(s, data) else {
                continue;
            };
            let value = match s.kind {
                Kind::Int { signed } => {
                    let r = if signed && s.size < 64 && s.size > 0 {
                        let sh = 64 - s.size;
                        ((raw << sh) as i64 >> sh) as f64
                    } else if signed {
                        raw as i64 as f64
                    } else {
                        raw as f64
                    };
                    if let Ok(i) = s.labels.binary_search_by_key(&(r as i64), |(k, _)| *k) {
                        out.labels
                            .push_in_order(s.name.clone(), s.labels[i].1.clone());
                    }
                    r * s.factor + s.offset
                }
                Kind::F32 => f32::from_bits(raw as u32) as f64 * s.factor + s.offset,
                Kind::F64 => f64::from_bits(raw) * s.factor + s.offset,
            };
            out.signals.push_in_order(s.name.clone(), value);
        }
        Some(out)
    }
}

/// Emptied vectors of decoded frames, for the next frames to fill (the pipeline hands each
/// decoded frame's back once its sinks are done with it). Holds at most
/// [`SpareSignals::KEEP`] of each.
#[derive(Debug, Default)]
pub struct SpareSignals {
    values: Vec<Named<f64>>,
    labels: Vec<Named<Arc<str>>>,
}

impl SpareSignals {
    /// Enough for the frames decoded between two hand-backs (one per envelope).
    pub const KEEP: usize = 16;

    /// Keep `s`'s vectors, emptied.
    pub fn give_back(&mut self, s: CanSignals) {
        let CanSignals {
            mut signals,
            mut labels,
            ..
        } = s;
        if self.values.len() < Self::KEEP && signals.capacity() > 0 {
            signals.clear();
            self.values.push(signals);
        }
        if self.labels.len() < Self::KEEP && labels.capacity() > 0 {
            labels.clear();
            self.labels.push(labels);
        }
    }
}

/// The signal's raw bits; `None` when the frame is too short to hold them.
///
/// The bytes the signal spans (at most 9) are loaded as one integer and shifted, instead of
/// walking bit by bit (this is on the CAN hot path). Motorola signals are counted in
/// MSB-first order: bit `7 - b % 8` of byte `b / 8` is the start (most significant) bit.
fn raw_bits(s: &SignalDef, data: &[u8]) -> Option<u64> {
    if s.size == 0 || s.size > 64 {
        return None;
    }
    let mask = if s.size == 64 {
        u64::MAX
    } else {
        (1u64 << s.size) - 1
    };
    if s.little_endian {
        let first = (s.start_bit / 8) as usize;
        let last = ((s.start_bit + s.size - 1) / 8) as usize;
        let bytes = data.get(first..=last)?;
        let mut acc: u128 = 0;
        for (i, b) in bytes.iter().enumerate() {
            acc |= (*b as u128) << (8 * i);
        }
        Some((acc >> (s.start_bit % 8)) as u64 & mask)
    } else {
        let msb = (s.start_bit / 8) * 8 + (7 - s.start_bit % 8);
        let end = msb + s.size; // one past the least significant bit, MSB-first
        let first = (msb / 8) as usize;
        let last = ((end - 1) / 8) as usize;
        let bytes = data.get(first..=last)?;
        let mut acc: u128 = 0;
        for b in bytes {
            acc = (acc << 8) | *b as u128;
        }
        let trailing = (last as u32 + 1) * 8 - end;
        Some((acc >> trailing) as u64 & mask)
    }
}

/// Encode physical values into a frame by a message definition (the simulator's sender).
/// Values are rounded to the signal's resolution and saturated to its bit width.
pub fn encode(m: &MessageDef, values: &BTreeMap<&str, f64>) -> Vec<u8> {
    let mut data = vec![0u8; m.size];
    for s in &m.signals {
        let Some(&phys) = values.get(&*s.name) else {
            continue;
        };
        let raw = match s.kind {
            Kind::F32 => ((phys - s.offset) / s.factor) as f32 as f64,
            Kind::F64 => (phys - s.offset) / s.factor,
            Kind::Int { .. } => ((phys - s.offset) / s.factor).round(),
        };
        let bits: u64 = match s.kind {
            Kind::F32 => (raw as f32).to_bits() as u64,
            Kind::F64 => raw.to_bits(),
            Kind::Int { signed } => {
                let size = s.size.min(64);
                if signed {
                    let lim = (1i64 << (size - 1)) as f64;
                    (raw.clamp(-lim, lim - 1.0) as i64) as u64
                } else {
                    let lim = if size == 64 {
                        u64::MAX as f64
                    } else {
                        ((1u64 << size) - 1) as f64
                    };
                    raw.clamp(0.0, lim) as u64
                }
            }
        };
        put_bits(s, &mut data, bits);
    }
    data
}

fn put_bits(s: &SignalDef, data: &mut [u8], v: u64) {
    if s.little_endian {
        for i in 0..s.size {
            let b = s.start_bit + i;
            if let Some(byte) = data.get_mut((b / 8) as usize)
                && (v >> i) & 1 == 1
            {
                *byte |= 1 << (b % 8);
            }
        }
    } else {
        let mut b = s.start_bit;
        for i in (0..s.size).rev() {
            if let Some(byte) = data.get_mut((b / 8) as usize)
                && (v >> i) & 1 == 1
            {
                *byte |= 1 << (b % 8);
            }
            b = if b.is_multiple_of(8) { b + 15 } else { b - 1 };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DBC: &str = r#"VERSION ""

NS_ :

BS_:

BU_: DYNO

BO_ 256 Intel: 8 DYNO
 SG_ Torque : 0|16@1- (0.01,0) [-327.68|327.67] "Nm" Vector__XXX
 SG_ Speed : 16|16@1+ (0.1,0) [0|6553.5] "rpm" Vector__XXX
 SG_ Gear : 32|4@1+ (1,0) [0|15] "" Vector__XXX

BO_ 2147484433 Moto: 8 DYNO
 SG_ Big : 7|16@0- (1,0) [-32768|32767] "" Vector__XXX
 SG_ Odd : 20|5@0+ (1,0) [0|31] "" Vector__XXX

BO_ 512 Muxed: 8 DYNO
 SG_ Mux M : 0|8@1+ (1,0) [0|255] "" Vector__XXX
 SG_ A m0 : 8|16@1+ (1,0) [0|65535] "" Vector__XXX
 SG_ B m1 : 8|16@1+ (2,0) [0|65535] "" Vector__XXX

VAL_ 256 Gear 0 "neutral" 1 "first" 2 "second" ;
"#;

    #[test]
    fn intel_signed_with_value_table() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        // torque -12.34 Nm = -1234 = 0xfb2e, speed 4500.0 = 45000 = 0xafc8, gear 2
        let data = [0x2e, 0xfb, 0xc8, 0xaf, 0x02, 0, 0, 0];
        let s = d.decode(256, false, &data).unwrap();
        assert!((s.signals["Torque"] + 12.34).abs() < 1e-9);
        assert!((s.signals["Speed"] - 4500.0).abs() < 1e-9);
        assert_eq!(&*s.labels["Gear"], "second");
        assert!(d.decode(256, true, &data).is_none(), "extended differs");
    }

    #[test]
    fn a_message_longer_than_64_bytes_is_refused_by_name() {
        assert!(DbcDecoder::from_text(&DBC.replace("Muxed: 8", "Muxed: 64")).is_ok());
        let e = DbcDecoder::from_text(&DBC.replace("Muxed: 8", "Muxed: 65"))
            .err()
            .map(|e| e.to_string());
        assert!(
            e.as_deref()
                .is_some_and(|e| e.contains("Muxed") && e.contains("65"))
        );
    }

    #[test]
    fn motorola_and_extended_id() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        // Big: start bit 7, 16 bits => bytes 0..2 big endian
        let data = [0xff, 0x38, 0b0001_0110, 0, 0, 0, 0, 0];
        let s = d.decode(0x311, true, &data).unwrap();
        assert_eq!(s.signals["Big"], -200.0);
        // Odd: start bit 20 (byte 2 bit 4), 5 bits: bits 20..16 => 0b10110 = 22
        assert_eq!(s.signals["Odd"], 22.0);
    }

    #[test]
    fn multiplexed_signals_follow_the_switch() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        let s = d.decode(512, false, &[1, 10, 0, 0, 0, 0, 0, 0]).unwrap();
        assert_eq!(s.signals.get("B"), Some(&20.0));
        assert!(!s.signals.contains_key("A"));
    }

    #[test]
    fn encode_decode_round_trip() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        for (id, ext) in [(256, false), (0x311, true)] {
            let m = d.message(id, ext).unwrap();
            let vals: BTreeMap<&str, f64> = match id {
                256 => [("Torque", -3.21), ("Speed", 1234.5), ("Gear", 3.0)].into(),
                _ => [("Big", -1234.0), ("Odd", 17.0)].into(),
            };
            let f = encode(m, &vals);
            let s = d.decode(id, ext, &f).unwrap();
            for (k, v) in vals {
                assert!((s.signals[k] - v).abs() < 1e-9, "{k}");
            }
        }
    }

    #[test]
    fn qualified_signal_names() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        assert!(d.has_signal("Intel.Torque"));
        assert!(!d.has_signal("Intel.Nope"));
        assert!(!d.has_signal("Torque"));
    }

    #[test]
    fn short_frame_skips_signals_without_panic() {
        let d = DbcDecoder::from_text(DBC).unwrap();
        let s = d.decode(256, false, &[1]).unwrap();
        assert!(s.signals.is_empty());
    }
}
