//! The screen of `roadlog watch`, the terminal live view: what the live messages of one
//! connection show. It shows which box and session answered, speed, grade, tractive power and RMS so far, wheel
//! torque, the dyno's CAN signals (value-table labels as text), the coast-down state and
//! last fit, the recording state and what each source is doing ("gnss0 waiting for
//! /dev/ttyUSB0", "can0 down"). Values older than a few seconds, or from a lost connection,
//! are marked stale; a new connection starts from an empty screen.

use crate::core::analysis::Output;
use crate::core::codec;
use crate::core::event::{Payload, Status};
use crate::core::numbers::count;
use crate::runtime::ws_client::{self, ServerInfo};
use crate::sinks::live::{INFO_HOST, INFO_MODE, INFO_RECORDING, INFO_SESSION};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// A periodic value older than this is marked stale.
const STALE: Duration = Duration::from_secs(3);

/// A value and when it arrived.
struct Seen<T> {
    value: T,
    at: Instant,
}

impl<T> Seen<T> {
    fn new(value: T) -> Self {
        Self {
            value,
            at: Instant::now(),
        }
    }
}

/// Where the connection stands.
pub enum Link {
    /// Never connected; the last attempt's error.
    NotYet(String),
    Connected,
    /// Connected before; why it ended.
    Lost(String),
}

struct GnssShown {
    speed_kmh: Option<f64>,
    grade: Option<f64>,
    sats: Option<u32>,
}

/// What the screen shows: everything from one connection (cleared on the next).
#[derive(Default)]
pub struct View {
    info: Option<ServerInfo>,
    gnss: Option<Seen<GnssShown>>,
    power: Option<Seen<crate::core::analysis::power::PowerSample>>,
    stats: Option<Seen<crate::core::analysis::power::PowerStats>>,
    coast_state: Option<crate::core::analysis::CoastState>,
    coast_set: Option<crate::core::analysis::coastdown::CoastSet>,
    last_run: Option<crate::core::analysis::coastdown::CoastRun>,
    /// Per CAN message: signal → shown text (its value-table label when it has one).
    can: BTreeMap<String, Seen<BTreeMap<String, String>>>,
    status: BTreeMap<String, (Instant, Status)>,
    rates: BTreeMap<String, f64>,
    messages: u64,
}

pub fn want(topic: &str) -> bool {
    topic == codec::TOPIC_GNSS_FIELDS
        || topic == codec::TOPIC_STATUS
        || (topic.starts_with("/analysis/") && topic != "/analysis/report")
        || (topic.starts_with(codec::CAN_SIGNALS_PREFIX) && topic != codec::TOPIC_CAN_RAW)
}

/// `x` with `d` decimals, or a dash.
fn num(x: Option<f64>, d: usize) -> String {
    x.map_or("—".into(), |v| format!("{v:.d$}"))
}

impl View {
    /// The screen of a new connection: nothing of the last one stays.
    pub fn connected(info: ServerInfo) -> Self {
        Self {
            info: Some(info),
            ..Self::default()
        }
    }

    pub fn update(&mut self, m: ws_client::Received) {
        self.messages += 1;
        match codec::decode_in(&m.topic, m.layout.as_ref(), &m.data) {
            Some(Payload::Gnss(f)) => {
                let grade = f.grade.or(self.gnss.as_ref().and_then(|g| g.value.grade));
                self.gnss = Some(Seen::new(GnssShown {
                    speed_kmh: f.speed_mps.map(|v| v * 3.6),
                    grade,
                    sats: f.satellites,
                }));
            }
            Some(Payload::Analysis(o)) => match o {
                Output::Power(p) => self.power = Some(Seen::new(p)),
                Output::PowerStats(s) => self.stats = Some(Seen::new(*s)),
                Output::CoastState(s) => self.coast_state = Some(s),
                Output::CoastSet(s) => self.coast_set = Some(*s),
                Output::CoastRun(r) => self.last_run = Some(*r),
                _ => {}
            },
            Some(Payload::CanSignals(s)) => {
                let mut shown = self
                    .can
                    .remove(&*s.message)
                    .map(|e| e.value)
                    .unwrap_or_default();
                for (k, v) in &s.signals {
                    let text = match s.labels.get(k) {
                        Some(label) => label.to_string(),
                        None => format!("{v:.2}"),
                    };
                    shown.insert(k.to_string(), text);
                }
                self.can.insert(s.message.to_string(), Seen::new(shown));
            }
            Some(Payload::Status(s)) => {
                let now = Instant::now();
                if let Some((t0, old)) = self.status.get(&s.component) {
                    let dt = now.duration_since(*t0).as_secs_f64();
                    if let (Some(a), Some(b)) =
                        (old.counters.get("frames"), s.counters.get("frames"))
                        && dt > 0.0
                    {
                        self.rates.insert(s.component.clone(), (b - a) / dt);
                    }
                }
                self.status.insert(s.component.clone(), (now, s));
            }
            _ => {}
        }
    }

    /// Who answered: "roadlog 0.9.0 on HOST, demo session 0003 recording to DIR".
    fn who(&self) -> String {
        let Some(i) = &self.info else {
            return "connected".into();
        };
        let m = |k: &str| i.metadata.get(k).map(String::as_str);
        let mut s = format!("connected to {}", i.name);
        if let Some(h) = m(INFO_HOST) {
            s.push_str(&format!(" on {h}"));
        }
        if let Some(mode) = m(INFO_MODE) {
            s.push_str(&format!(", {mode}"));
        }
        if let Some(n) = m(INFO_SESSION) {
            s.push_str(&format!(" session {n}"));
        }
        if let Some(d) = m(INFO_RECORDING) {
            s.push_str(&format!(" recording to {d}"));
        }
        s
    }

    /// " [stale N s]" for a periodic value not refreshed lately (or from a lost connection).
    fn stale(at: Instant, connected: bool) -> String {
        let age = at.elapsed();
        if !connected {
            format!("  [stale: disconnected, {:.0} s old]", age.as_secs_f64())
        } else if age > STALE {
            format!("  [stale {:.0} s]", age.as_secs_f64())
        } else {
            String::new()
        }
    }

    pub fn render(&self, url: &str, link: &Link) -> String {
        let connected = matches!(link, Link::Connected);
        let mut s = String::new();
        let state = match link {
            Link::NotYet(why) => {
                s.push_str(&format!(
                    "roadlog watch  {url}  not connected yet, retrying every 1 s: {why}\n"
                ));
                return s;
            }
            Link::Connected => self.who(),
            Link::Lost(why) => format!("disconnected, retrying: {why}"),
        };
        s.push_str(&format!(
            "roadlog watch  {url}  {state}  ({})\n\n",
            count(self.messages, "message")
        ));
        self.render_motion(&mut s, connected);
        self.render_coastdown(&mut s);
        self.render_health(&mut s, connected);
        s
    }

    fn render_motion(&self, s: &mut String, connected: bool) {
        let g = self.gnss.as_ref();
        s.push_str(&format!(
            "speed      {:>8} km/h    grade {:>7} %    satellites {}{}\n",
            num(g.and_then(|g| g.value.speed_kmh), 1),
            num(g.and_then(|g| g.value.grade).map(|g| g * 100.0), 2),
            g.and_then(|g| g.value.sats)
                .map_or("—".into(), |n| n.to_string()),
            g.map_or(String::new(), |g| Self::stale(g.at, connected))
        ));
        let p = self.power.as_ref();
        s.push_str(&format!(
            "power      {:>8} kW      wheel torque {:>7} N·m   accel {:>6} m/s²{}\n",
            num(p.map(|p| p.value.power_kw), 2),
            num(p.map(|p| p.value.wheel_torque_nm), 1),
            num(p.map(|p| p.value.accel_mps2), 2),
            p.map_or(String::new(), |p| Self::stale(p.at, connected))
        ));
        let st = self.stats.as_ref();
        let v = st.map(|s| &s.value);
        s.push_str(&format!(
            "so far     RMS {} kW (P≥0 {} kW), peak {} kW, traction {} Wh, over {} min{}\n",
            num(v.and_then(|s| s.rms_kw), 2),
            num(v.and_then(|s| s.rms_positive_kw), 2),
            num(v.and_then(|s| s.peak_kw), 2),
            num(v.map(|s| s.energy_traction_wh), 1),
            num(v.map(|s| s.duration_s / 60.0), 1),
            st.map_or(String::new(), |s| Self::stale(s.at, connected))
        ));
        s.push_str(&format!(
            "energy     {} Wh/km at the wheel, {} Wh/km at the battery, over {} km\n",
            num(v.and_then(|s| s.wheel_wh_per_km), 1),
            num(v.and_then(|s| s.battery_wh_per_km), 1),
            num(v.and_then(|s| s.distance_km), 2),
        ));
        for (msg, sigs) in &self.can {
            let vals: Vec<String> = sigs.value.iter().map(|(k, v)| format!("{k} {v}")).collect();
            s.push_str(&format!(
                "can        {msg}: {}{}\n",
                vals.join(", "),
                Self::stale(sigs.at, connected)
            ));
        }
    }

    fn render_coastdown(&self, s: &mut String) {
        let state = match &self.coast_state {
            Some(c) if c.state == "in run" => format!(
                "in run since {} s from {} km/h",
                num(c.since_s, 1),
                num(c.v_start_kmh, 1)
            ),
            Some(_) => "idle".into(),
            None => "no run yet this session".into(),
        };
        s.push_str(&format!("coast-down {state}\n"));
        if let Some(r) = &self.last_run {
            s.push_str(&format!(
                "           last run {:.1}→{:.1} km/h: {}\n",
                r.v_start_kmh,
                r.v_end_kmh,
                if r.valid {
                    "valid".into()
                } else {
                    r.reason.clone()
                }
            ));
        }
        if let Some(c) = &self.coast_set {
            s.push_str(&format!(
                "           fit: {}, Crr {}, Cd {}, precision {} %: {}\n",
                count(c.pairs as u64, "pair"),
                crate::core::numbers::value_ci(c.crr, c.crr_ci95, 5),
                crate::core::numbers::value_ci(c.cd, c.cd_ci95, 4),
                num(c.precision_pct, 2),
                if c.accepted {
                    "accepted"
                } else {
                    "not accepted"
                }
            ));
            if !c.accepted {
                s.push_str(&format!("           needs {}\n", c.rule));
            }
            if let Some(w) = crate::core::numbers::f1_warning(c) {
                s.push_str(&format!("           warning: {w}\n"));
            }
            if let Some(g) = &c.guidance {
                s.push_str(&format!("           {}\n", g.advice));
            }
        }
    }

    /// The recorder, then each source as the user knows it: a GNSS receiver by its device
    /// (waiting for it, or its protocol and frame rate), the CAN interface (down or up).
    fn render_health(&self, s: &mut String, connected: bool) {
        if let Some((at, r)) = self.status.get("recorder") {
            s.push_str(&format!(
                "recording  {} {}  {} MB, last flush {} s ago, {} dropped{}\n",
                r.state,
                r.detail,
                num(r.counters.get("file_bytes").map(|b| b / 1e6), 1),
                num(r.counters.get("since_flush_s").copied(), 1),
                r.counters.get("dropped").copied().unwrap_or(0.0),
                Self::stale(*at, connected)
            ));
        }
        if let Some((at, u)) = self.status.get("upload") {
            let c = |k: &str| u.counters.get(k).copied().unwrap_or(0.0);
            let why = match u.detail.as_str() {
                "" => String::new(),
                d => format!("; last error: {d}"),
            };
            s.push_str(&format!(
                "upload     {} {} file(s) queued ({} MB), {} uploaded, {} failure(s){why}{}\n",
                u.state,
                c("files_queued"),
                num(Some(c("bytes_queued") / 1e6), 1),
                c("files_uploaded"),
                c("failures"),
                Self::stale(*at, connected)
            ));
        }
        let keys = ["crc_failures", "kernel_drops", "dropped", "gaps", "clients"];
        for (name, (at, st)) in &self.status {
            let own_line = name == "recorder" || name == "upload";
            if own_line || name.starts_with("serial") || name == "can_socket" {
                continue;
            }
            let extra: Vec<String> = keys
                .iter()
                .filter_map(|k| st.counters.get(*k).map(|v| format!("{k} {v}")))
                .collect();
            let device = match name.strip_prefix("gnss") {
                Some(i) => self.status.get(&format!("serial{i}")),
                None if name == "can" => self.status.get("can_socket"),
                None => None,
            };
            let doing = match device {
                Some((_, d)) if d.state != "open" && name == "can" => {
                    format!("{} down ({})", d.detail, d.state)
                }
                Some((_, d)) if d.state != "open" => format!("waiting for {}", d.detail),
                Some((_, d)) => format!(
                    "{} on {}, {} frames/s",
                    st.state,
                    d.detail,
                    num(self.rates.get(name).copied(), 0)
                ),
                None if st.counters.contains_key("frames") => format!(
                    "{:<10} {} frames/s",
                    st.state,
                    num(self.rates.get(name).copied(), 0)
                ),
                None => format!("{:<10}", st.state),
            };
            s.push_str(&format!(
                "source     {name:<10} {doing}  {}{}\n",
                extra.join(", "),
                Self::stale(*at, connected)
            ));
        }
    }
}

#[cfg(test)]
mod tests;
