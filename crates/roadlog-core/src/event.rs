//! The one event type that flows from sources to analyses and sinks.
//!
//! Every [`Envelope`] carries the host receive time on the monotonic clock (`t_mono_ns`), the
//! UTC-anchored time the pipeline assigns from it (`log_time_ns`, becomes MCAP `log_time`), and,
//! when the source has its own clock, the source's time (`source_time_ns`, becomes MCAP
//! `publish_time`: GNSS UTC or the CAN kernel timestamp).

pub use crate::can_payload::CanPayload;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;

/// A timestamped event.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    /// Host receive time, monotonic clock, ns.
    pub t_mono_ns: u64,
    /// UTC-anchored time in ns since the Unix epoch; assigned by the time base.
    pub log_time_ns: u64,
    /// The source's own time (GNSS UTC, CAN kernel receive time), ns since the Unix epoch.
    pub source_time_ns: Option<u64>,
    pub payload: Payload,
}

impl Envelope {
    /// An envelope of a payload with one time `t_ns` (monotonic = log time, no source time):
    /// what imports, replays and benches make of a timestamped payload. Live envelopes are
    /// stamped by [`crate::stream::Stream`] instead, whose time base maps monotonic to UTC.
    pub fn at(t_ns: u64, payload: Payload) -> Self {
        Self {
            t_mono_ns: t_ns,
            log_time_ns: t_ns,
            source_time_ns: None,
            payload,
        }
    }

    /// The same envelope with the source's own time.
    pub fn with_source_time(mut self, source_time_ns: Option<u64>) -> Self {
        self.source_time_ns = source_time_ns;
        self
    }
}

/// What an event says.
#[derive(Debug, Clone, PartialEq)]
pub enum Payload {
    /// Boxed, as the large results are (see `results::Output`): envelopes stay small to move.
    Gnss(Box<GnssFix>),
    CanFrame(CanFrame),
    CanSignals(CanSignals),
    Clock(ClockAnchor),
    Status(Status),
    Event(Notice),
    /// A result of the analyses (`crate::analysis`, types in `crate::results`), on its
    /// `/analysis/*` channel.
    Analysis(crate::results::Output),
}

/// One GNSS epoch with every field the receiver sent. Units are SI; positions are degrees
/// with East and North positive (the VBOX's West-positive longitude is converted on decode).
/// It is also the protobuf message `roadlog.GnssFix` of `/gnss/fields` (prost derive; the
/// schema is `codec::gnss_fix_descriptor`).
#[derive(Clone, PartialEq, Serialize, Deserialize, prost::Message)]
#[serde(deny_unknown_fields)]
pub struct GnssFix {
    /// Which receiver protocol produced it ("vbox3i", "nmea", "ubx", "vbo", "sim").
    #[prost(string, tag = "1")]
    pub protocol: String,
    /// Time of day, seconds since UTC midnight, as sent (the VBOX sends no date).
    #[prost(double, optional, tag = "2")]
    pub time_of_day_s: Option<f64>,
    /// Full UTC time (date resolved), ns since the Unix epoch.
    #[prost(uint64, optional, tag = "3")]
    pub utc_ns: Option<u64>,
    #[prost(uint32, optional, tag = "4")]
    pub satellites: Option<u32>,
    #[prost(bool, optional, tag = "5")]
    pub dgps: Option<bool>,
    /// VBOX brake-trigger input active.
    #[prost(bool, optional, tag = "6")]
    pub brake_trigger: Option<bool>,
    #[prost(bool, optional, tag = "7")]
    pub dual_antenna: Option<bool>,
    #[prost(double, optional, tag = "8")]
    pub latitude_deg: Option<f64>,
    #[prost(double, optional, tag = "9")]
    pub longitude_deg: Option<f64>,
    #[prost(double, optional, tag = "10")]
    pub height_m: Option<f64>,
    #[prost(double, optional, tag = "11")]
    pub speed_mps: Option<f64>,
    #[prost(double, optional, tag = "12")]
    pub heading_deg: Option<f64>,
    #[prost(double, optional, tag = "13")]
    pub vertical_velocity_mps: Option<f64>,
    #[prost(double, optional, tag = "14")]
    pub longitudinal_accel_g: Option<f64>,
    #[prost(double, optional, tag = "15")]
    pub lateral_accel_g: Option<f64>,
    #[prost(double, optional, tag = "16")]
    pub distance_m: Option<f64>,
    /// The receiver's own verdict on the fix (NMEA RMC status / GGA quality), when it gives one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(bool, optional, tag = "17")]
    pub fix_valid: Option<bool>,
    /// Derived: road grade (rise/run) from vertical over horizontal speed, smoothed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "18")]
    pub grade: Option<f64>,
    /// Derived: distance travelled since the source started, m (integrated speed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "19")]
    pub cumulative_distance_m: Option<f64>,
    /// Receiver fix type (u-blox NAV-PVT `fixType`: 0 none, 1 dead reckoning, 2 2D, 3 3D,
    /// 4 GNSS + dead reckoning, 5 time only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(uint32, optional, tag = "21")]
    pub fix_type: Option<u32>,
    /// The receiver's horizontal position accuracy estimate, m (UBX `hAcc`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "22")]
    pub horizontal_accuracy_m: Option<f64>,
    /// The receiver's vertical position accuracy estimate, m (UBX `vAcc`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "23")]
    pub vertical_accuracy_m: Option<f64>,
    /// The receiver's speed accuracy estimate, m/s (UBX `sAcc`): the speed's noise for the
    /// coast-down and power analyses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "24")]
    pub speed_accuracy_mps: Option<f64>,
    /// The receiver's heading accuracy estimate, degrees (UBX `headAcc`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "25")]
    pub heading_accuracy_deg: Option<f64>,
    /// Position dilution of precision (UBX `pDOP`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[prost(double, optional, tag = "26")]
    pub pdop: Option<f64>,
    /// Any other decoded field, by name (analogue inputs, Kalman status, ...).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    #[prost(btree_map = "string, double", tag = "20")]
    pub extra: BTreeMap<String, f64>,
}

/// Limits of a fix that can be true on the ground (a VBOX 3i measures up to 1 000 mph; no
/// receiver tracks more than 64 satellites at once, the VBOX byte carries flags above that).
pub const MAX_SPEED_MPS: f64 = 500.0;
pub const MAX_SATELLITES: u32 = 64;

impl GnssFix {
    /// Why this fix cannot be true, if it cannot: a value that is not finite or out of its
    /// physical range, or a frame with neither a time nor a position. Such fixes are counted
    /// as malformed by every source and never recorded or fed to the analyses.
    pub fn implausible(&self) -> Option<String> {
        let range = |name: &str, v: Option<f64>, lo: f64, hi: f64| match v {
            Some(x) if !(x.is_finite() && (lo..=hi).contains(&x)) => {
                Some(format!("{name} {x} outside {lo}..{hi}"))
            }
            _ => None,
        };
        range("latitude", self.latitude_deg, -90.0, 90.0)
            .or_else(|| range("longitude", self.longitude_deg, -180.0, 180.0))
            .or_else(|| range("speed", self.speed_mps, 0.0, MAX_SPEED_MPS))
            .or_else(|| range("heading", self.heading_deg, 0.0, 360.0))
            .or_else(|| range("height", self.height_m, -2_000.0, 100_000.0))
            .or_else(|| {
                range(
                    "vertical velocity",
                    self.vertical_velocity_mps,
                    -500.0,
                    500.0,
                )
            })
            .or_else(|| {
                range(
                    "longitudinal acceleration",
                    self.longitudinal_accel_g,
                    -50.0,
                    50.0,
                )
            })
            .or_else(|| range("lateral acceleration", self.lateral_accel_g, -50.0, 50.0))
            .or_else(|| range("time of day", self.time_of_day_s, 0.0, 86_401.0))
            .or_else(|| range("distance", self.distance_m, 0.0, 1e12))
            .or_else(|| {
                [
                    ("horizontal accuracy", self.horizontal_accuracy_m),
                    ("vertical accuracy", self.vertical_accuracy_m),
                    ("speed accuracy", self.speed_accuracy_mps),
                    ("heading accuracy", self.heading_accuracy_deg),
                    ("pDOP", self.pdop),
                ]
                .into_iter()
                .find_map(|(name, v)| range(name, v, 0.0, f64::MAX))
            })
            .or_else(|| {
                self.satellites
                    .filter(|&n| n > MAX_SATELLITES)
                    .map(|n| format!("{n} satellites (more than {MAX_SATELLITES})"))
            })
            .or_else(|| {
                self.extra
                    .iter()
                    .find(|(_, v)| !v.is_finite())
                    .map(|(k, v)| format!("{k} {v}"))
            })
            .or_else(|| {
                (self.time_of_day_s.is_none()
                    && self.utc_ns.is_none()
                    && self.latitude_deg.is_none()
                    && self.speed_mps.is_none())
                .then(|| "neither a time nor a position nor a speed".to_string())
            })
    }

    /// A fix is usable for position/time when it has coordinates and at least 4 satellites
    /// (when the satellite count is known).
    pub fn has_position(&self) -> bool {
        self.latitude_deg.is_some() && self.longitude_deg.is_some() && self.has_solution()
    }

    /// The receiver reports a navigation solution: not flagged invalid and, when it says how
    /// many satellites it uses, at least 4. Speed and position of a frame without one (a VBOX
    /// in a tunnel sends zeros) are not measurements.
    pub fn has_solution(&self) -> bool {
        self.fix_valid != Some(false) && self.satellites.is_none_or(|s| s >= 4)
    }
}

/// A raw CAN frame as received. It is also the protobuf message `roadlog.CanFrame` of the
/// compact `/can/raw` channel (a hand-written `prost::Message` in `codec::can_frame`, whose
/// bytes a test compares with prost's derive; field numbers are the schema's, see
/// `codec::can_frame_descriptor`), and serialises to JSON with the payload as hex.
#[derive(Debug, Default, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanFrame {
    /// Shared: a source names every frame of its bus with one allocation (a `String` a
    /// frame was made on the reader thread and freed on the pipeline's, issue 18).
    pub interface: Arc<str>,
    /// Identifier without flag bits.
    pub id: u32,
    pub extended: bool,
    #[serde(default)]
    pub rtr: bool,
    #[serde(default)]
    pub error: bool,
    #[serde(default)]
    pub fd: bool,
    /// Payload bytes, inline (JSON: lowercase hex).
    #[serde(with = "hex_bytes")]
    pub data: CanPayload,
    /// Data length code of a remote (RTR) frame, which carries no data.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dlc: Option<u32>,
    /// CAN FD flags (BRS 0x1, ESI 0x2, FDF 0x4) of an FD frame.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fd_flags: Option<u32>,
}

impl CanFrame {
    pub fn new(interface: &str, id: u32, extended: bool, data: &[u8]) -> Self {
        Self::on(Arc::from(interface), id, extended, data)
    }

    /// A frame of a bus whose shared name the caller holds (no allocation for the name, nor
    /// for the payload). `data` is a kernel's or the CAN crate's payload, at most 64 bytes.
    pub fn on(interface: Arc<str>, id: u32, extended: bool, data: &[u8]) -> Self {
        Self {
            interface,
            id,
            extended,
            rtr: false,
            error: false,
            fd: false,
            data: CanPayload::from_prefix(data),
            dlc: None,
            fd_flags: None,
        }
    }
}

/// Payload bytes as a lowercase hex string in JSON.
mod hex_bytes {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};
    pub fn serialize<S: Serializer>(v: &[u8], s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&super::hex_encode(v))
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<super::CanPayload, D::Error> {
        let s = String::deserialize(d)?;
        super::CanPayload::from_hex(&s).ok_or_else(|| {
            D::Error::custom("CAN data is not an even-length hex string of at most 64 bytes")
        })
    }
}

/// Signals decoded from one CAN message by a DBC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanSignals {
    /// DBC message name; the channel is `/can/<message>`.
    pub message: Arc<str>,
    pub id: u32,
    /// Names are shared with the DBC definition (no allocation per frame).
    pub signals: Named<f64>,
    /// Value-table text of signals that have one.
    #[serde(default, skip_serializing_if = "Named::is_empty")]
    pub labels: Named<Arc<str>>,
    /// The message's protobuf layout (from the DBC, or from a recorded channel's schema);
    /// `None` writes the JSON form.
    #[serde(skip)]
    pub layout: Option<Arc<crate::can_schema::CanLayout>>,
}

/// Values by name, kept sorted by name: a map for a handful of entries (a DBC message's
/// signals) in one vector. It replaced a `BTreeMap`, whose node allocations and string
/// comparisons were ~10 % of the daemon thread at 32 000 CAN frames/s (perf, issue 18).
/// Serialises as a JSON object, as the map did.
#[derive(Debug, Clone, PartialEq)]
pub struct Named<V>(Vec<(Arc<str>, V)>);

impl<V> Default for Named<V> {
    fn default() -> Self {
        Self(Vec::new())
    }
}

impl<V> Named<V> {
    pub fn with_capacity(n: usize) -> Self {
        Self(Vec::with_capacity(n))
    }

    /// Empty, keeping the room (a decoder refills it without allocating).
    pub fn clear(&mut self) {
        self.0.clear();
    }

    /// How many entries fit without allocating.
    pub fn capacity(&self) -> usize {
        self.0.capacity()
    }

    /// Room for `n` entries in all.
    pub fn reserve_total(&mut self, n: usize) {
        self.0.reserve(n.saturating_sub(self.0.len()));
    }

    fn find(&self, name: &str) -> Result<usize, usize> {
        self.0.binary_search_by(|(k, _)| (**k).cmp(name))
    }

    pub fn get(&self, name: &str) -> Option<&V> {
        self.find(name).ok().map(|i| &self.0[i].1)
    }

    /// Append `name`, which the caller knows to come after every name already here (the DBC
    /// decoder walks its signals in name order): no comparison at all.
    pub(crate) fn push_in_order(&mut self, name: Arc<str>, v: V) {
        debug_assert!(self.0.last().is_none_or(|(k, _)| **k < *name));
        self.0.push((name, v));
    }

    /// Set `name` to `v` (replacing an earlier value).
    pub fn insert(&mut self, name: Arc<str>, v: V) {
        // Names given in order (the DBC decoder's) are appended after one comparison.
        if self.0.last().is_none_or(|(k, _)| **k < *name) {
            self.0.push((name, v));
            return;
        }
        match self.find(&name) {
            Ok(i) => self.0[i].1 = v,
            Err(i) => self.0.insert(i, (name, v)),
        }
    }

    /// The entry at place `i` (in name order).
    pub fn entry_at(&self, i: usize) -> Option<(&Arc<str>, &V)> {
        self.0.get(i).map(|(k, v)| (k, v))
    }

    /// The place of `name` and the name as stored.
    pub fn position(&self, name: &str) -> Option<(usize, Arc<str>)> {
        let i = self.find(name).ok()?;
        Some((i, self.0[i].0.clone()))
    }

    pub fn contains_key(&self, name: &str) -> bool {
        self.find(name).is_ok()
    }

    pub fn len(&self) -> usize {
        self.0.len()
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }

    /// Entries in name order.
    pub fn iter(&self) -> impl Iterator<Item = (&Arc<str>, &V)> {
        self.0.iter().map(|(k, v)| (k, v))
    }
}

/// `named["x"]`: the value of `x`; panics when there is none (as a map's index does).
impl<V> std::ops::Index<&str> for Named<V> {
    type Output = V;
    fn index(&self, name: &str) -> &V {
        match self.get(name) {
            Some(v) => v,
            None => panic!("no value named {name}"),
        }
    }
}

impl<'a, V> IntoIterator for &'a Named<V> {
    type Item = (&'a Arc<str>, &'a V);
    type IntoIter = std::iter::Map<
        std::slice::Iter<'a, (Arc<str>, V)>,
        fn(&'a (Arc<str>, V)) -> (&'a Arc<str>, &'a V),
    >;
    fn into_iter(self) -> Self::IntoIter {
        self.0.iter().map(|(k, v)| (k, v))
    }
}

impl<V> FromIterator<(Arc<str>, V)> for Named<V> {
    fn from_iter<I: IntoIterator<Item = (Arc<str>, V)>>(it: I) -> Self {
        let mut n = Self::default();
        for (k, v) in it {
            n.insert(k, v);
        }
        n
    }
}

impl<V, const N: usize> From<[(Arc<str>, V); N]> for Named<V> {
    fn from(a: [(Arc<str>, V); N]) -> Self {
        a.into_iter().collect()
    }
}

impl<V: Serialize> Serialize for Named<V> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_map(self.0.iter().map(|(k, v)| (&**k, v)))
    }
}

impl<'de, V: Deserialize<'de>> Deserialize<'de> for Named<V> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let m = BTreeMap::<String, V>::deserialize(d)?;
        Ok(m.into_iter().map(|(k, v)| (Arc::from(k), v)).collect())
    }
}

/// Which clock the UTC anchor currently comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AnchorSource {
    System,
    Gnss,
}

/// A clock anchor pair: one sample of the monotonic and the wall clock (and the GNSS time when
/// known), with the offset the time base uses to map monotonic to UTC.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockAnchor {
    pub mono_ns: u64,
    pub wall_ns: u64,
    pub gnss_utc_ns: Option<u64>,
    /// `log_time = mono + offset`.
    pub offset_ns: i64,
    pub source: AnchorSource,
    /// Non-zero when this sample saw the system clock step, by this much.
    #[serde(default)]
    pub system_step_ns: i64,
    /// Non-zero when the mapping itself changed, by this much.
    #[serde(default)]
    pub offset_change_ns: i64,
}

/// Periodic health of one component: counters and a state word.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Status {
    pub component: String,
    pub state: String,
    pub counters: BTreeMap<String, f64>,
    #[serde(default)]
    pub detail: String,
}

/// A notable occurrence (gap, clock step, rotation, write error, ...).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Notice {
    pub component: String,
    pub kind: String,
    pub detail: String,
    /// A `file_uploaded` notice's facts as fields (its detail says them in words): what
    /// MQTT's event carries, never parsed back from the text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uploaded: Option<Uploaded>,
}

impl Notice {
    /// A notice without typed facts.
    pub fn new(component: &str, kind: &str, detail: impl Into<String>) -> Self {
        Self {
            component: component.into(),
            kind: kind.into(),
            detail: detail.into(),
            uploaded: None,
        }
    }
}

/// An uploaded file: its object key, size and SHA-256 (hex), as verified after the upload.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Uploaded {
    pub key: String,
    pub bytes: u64,
    pub sha256: String,
}

pub fn hex_encode(data: &[u8]) -> String {
    const HEX: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(data.len() * 2);
    for b in data {
        s.push(HEX[(b >> 4) as usize] as char);
        s.push(HEX[(b & 15) as usize] as char);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hex_round_trip() {
        let d = [0u8, 1, 0xab, 0xff];
        assert_eq!(hex_encode(&d), "0001abff");
        assert_eq!(CanPayload::from_hex("0001abff").as_deref(), Some(&d[..]));
        assert_eq!(CanPayload::from_hex("abc"), None);
        assert_eq!(CanPayload::from_hex("zz"), None);
    }
}
