//! What the box says over MQTT, built from the event stream: the latest values for the
//! `summary` topic, and the events worth a message of their own. Pure: no clock, no I/O; the
//! publisher thread asks it for a message when the cadence says so.
//!
//! The JSON forms are documented in docs/fleet.md ("MQTT messages"); `schema` names the form
//! and changes when a field changes meaning.

use crate::core::analysis::Output;
use crate::core::event::{Envelope, Notice, Payload, Status};
use serde_json::{Value, json};

/// The `summary` message form.
pub const SUMMARY_SCHEMA: &str = "roadlog.summary/1";
/// The `event` message form.
pub const EVENT_SCHEMA: &str = "roadlog.event/1";
/// The `status` message form (birth, last will, stop).
pub const STATUS_SCHEMA: &str = "roadlog.status/1";

/// Above this speed the vehicle is moving: summaries at 1 Hz, else every 10 s.
pub const MOVING_MPS: f64 = 0.5;

/// The notices that are also MQTT events (component, kind).
const EVENT_KINDS: [&str; 10] = [
    "fix_lost",
    "fix_regained",
    "write_error",
    "quota_too_small",
    "file_uploaded",
    "upload_failed",
    "deleted_for_free_space",
    "low_disk_space",
    "deleted_not_uploaded",
    "open_failed",
];

/// Whether the pipeline should hand `p` to the MQTT thread at all (cheap: CAN frames and
/// decoded signals, the bulk of the stream, are not needed).
pub fn wanted(p: &Payload) -> bool {
    match p {
        Payload::Gnss(_) | Payload::Status(_) => true,
        Payload::Event(n) => EVENT_KINDS.contains(&n.kind.as_str()),
        Payload::Analysis(o) => matches!(
            o,
            Output::Power(_) | Output::PowerStats(_) | Output::CoastSet(_) | Output::CoastState(_)
        ),
        _ => false,
    }
}

/// Whether a high-rate envelope (fixes, instantaneous power) may be skipped: the summary
/// needs at most a few a second.
pub fn decimated(p: &Payload) -> bool {
    matches!(p, Payload::Gnss(_) | Payload::Analysis(Output::Power(_)))
}

#[derive(Debug, Default, Clone)]
pub struct Summary {
    gnss_utc_ns: Option<u64>,
    latitude_deg: Option<f64>,
    longitude_deg: Option<f64>,
    speed_mps: Option<f64>,
    satellites: Option<u32>,
    power_kw: Option<f64>,
    rms_kw: Option<f64>,
    rms_positive_kw: Option<f64>,
    peak_kw: Option<f64>,
    distance_km: Option<f64>,
    coast_state: Option<String>,
    coast_set: Option<Value>,
    accepted_sets: u64,
    recorder: Option<Status>,
    upload: Option<Status>,
}

fn num(s: &Option<Status>, key: &str) -> Option<f64> {
    s.as_ref()?.counters.get(key).copied()
}

/// RFC 3339 UTC of ns since the Unix epoch, to the millisecond.
pub fn utc_text(ns: u64) -> String {
    chrono::DateTime::from_timestamp_nanos(ns as i64)
        .to_rfc3339_opts(chrono::SecondsFormat::Millis, true)
}

impl Summary {
    /// Take one envelope in; returns the event it makes, if any.
    pub fn update(&mut self, env: &Envelope) -> Option<Value> {
        match &env.payload {
            Payload::Gnss(f) => {
                self.gnss_utc_ns = f.utc_ns.or(self.gnss_utc_ns);
                if f.latitude_deg.is_some() && f.longitude_deg.is_some() {
                    (self.latitude_deg, self.longitude_deg) = (f.latitude_deg, f.longitude_deg);
                }
                self.speed_mps = f.speed_mps.or(self.speed_mps);
                self.satellites = f.satellites.or(self.satellites);
            }
            Payload::Analysis(Output::Power(p)) => self.power_kw = Some(p.power_kw),
            Payload::Analysis(Output::PowerStats(s)) => {
                self.rms_kw = s.rms_kw;
                self.rms_positive_kw = s.rms_positive_kw;
                self.peak_kw = s.peak_kw;
                self.distance_km = s.distance_km;
            }
            Payload::Analysis(Output::CoastState(s)) => self.coast_state = Some(s.state.clone()),
            Payload::Analysis(Output::CoastSet(s)) => {
                let fit = json!({
                    "candidates": s.candidates,
                    "valid_runs": s.valid_runs,
                    "pairs": s.pairs,
                    "accepted": s.accepted,
                    "f0_n": s.f0_n,
                    "f1_n_per_mps": s.f1_n_per_mps,
                    "f2_n_per_mps2": s.f2_n_per_mps2,
                    "crr": s.crr,
                    "cd": s.cd,
                    "crr_ci95": s.crr_ci95,
                    "cd_ci95": s.cd_ci95,
                });
                let was = self
                    .coast_set
                    .as_ref()
                    .is_some_and(|v| v["accepted"] == true);
                self.coast_set = Some(fit.clone());
                if s.accepted && !was {
                    self.accepted_sets += 1;
                    return Some(self.event(
                        env.log_time_ns,
                        "analysis",
                        "coastdown_accepted",
                        &s.rule,
                        json!({ "fit": fit }),
                    ));
                }
            }
            Payload::Status(s) if s.component == "recorder" => self.recorder = Some(s.clone()),
            Payload::Status(s) if s.component == "upload" => self.upload = Some(s.clone()),
            Payload::Event(n) if EVENT_KINDS.contains(&n.kind.as_str()) => {
                return Some(self.notice_event(env.log_time_ns, n));
            }
            _ => {}
        }
        None
    }

    fn notice_event(&self, t_ns: u64, n: &Notice) -> Value {
        let extra = match &n.uploaded {
            Some(u) => json!({ "key": u.key, "bytes": u.bytes, "sha256": u.sha256 }),
            None => json!({}),
        };
        self.event(t_ns, &n.component, &n.kind, &n.detail, extra)
    }

    fn event(&self, t_ns: u64, component: &str, kind: &str, detail: &str, extra: Value) -> Value {
        let mut v = json!({
            "schema": EVENT_SCHEMA,
            "time": utc_text(t_ns),
            "component": component,
            "kind": kind,
            "detail": detail,
        });
        if let (Some(m), Value::Object(e)) = (v.as_object_mut(), extra) {
            m.extend(e);
        }
        v
    }

    /// Moving (summaries at 1 Hz) or at rest (every 10 s).
    pub fn moving(&self) -> bool {
        self.speed_mps.is_some_and(|v| v > MOVING_MPS)
    }

    /// The `summary` message now; `queue_dropped` is the MQTT queue's own count.
    pub fn message(&self, queue_dropped: u64) -> Value {
        let rec = &self.recorder;
        let up = &self.upload;
        json!({
            "schema": SUMMARY_SCHEMA,
            "gnss_time": self.gnss_utc_ns.map(utc_text),
            "latitude_deg": self.latitude_deg,
            "longitude_deg": self.longitude_deg,
            "speed_kmh": self.speed_mps.map(|v| v * 3.6),
            "satellites": self.satellites,
            "moving": self.moving(),
            "power_kw": self.power_kw,
            "rms_kw": self.rms_kw,
            "rms_positive_kw": self.rms_positive_kw,
            "peak_kw": self.peak_kw,
            "distance_km": self.distance_km,
            "coastdown": {
                "state": self.coast_state,
                "set": self.coast_set,
                "accepted_sets": self.accepted_sets,
            },
            "recording": {
                "state": rec.as_ref().map(|s| s.state.clone()),
                "file": rec.as_ref().map(|s| s.detail.clone()),
                "messages": num(rec, "messages"),
                "dropped": num(rec, "dropped"),
                "write_errors": num(rec, "write_errors"),
            },
            "disk_free_bytes": num(rec, "free_bytes"),
            "upload": {
                "state": up.as_ref().map(|s| s.state.clone()),
                "files_queued": num(up, "files_queued"),
                "bytes_queued": num(up, "bytes_queued"),
                "files_uploaded": num(up, "files_uploaded"),
                "failures": num(up, "failures"),
            },
            "mqtt_dropped": queue_dropped,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::event::GnssFix;

    fn fix(speed: f64) -> Envelope {
        Envelope::at(
            1_700_000_000_000_000_000,
            Payload::Gnss(Box::new(GnssFix {
                utc_ns: Some(1_700_000_000_000_000_000),
                latitude_deg: Some(18.5),
                longitude_deg: Some(73.8),
                speed_mps: Some(speed),
                ..Default::default()
            })),
        )
    }

    #[test]
    fn a_summary_carries_the_latest_fix_and_the_cadence_follows_the_speed() {
        let mut s = Summary::default();
        assert!(!s.moving());
        assert_eq!(s.update(&fix(10.0)), None);
        assert!(s.moving());
        let m = s.message(3);
        assert_eq!(m["schema"], SUMMARY_SCHEMA);
        assert_eq!(m["gnss_time"], "2023-11-14T22:13:20.000Z");
        assert!((m["speed_kmh"].as_f64().unwrap() - 36.0).abs() < 1e-9);
        assert_eq!(m["latitude_deg"], 18.5);
        assert_eq!(m["mqtt_dropped"], 3);
        s.update(&fix(0.1));
        assert!(!s.moving());
    }

    #[test]
    fn uploaded_files_and_lost_fixes_are_events_and_can_frames_are_not_wanted() {
        let mut s = Summary::default();
        let detail = format!(
            "/rec/a.mcap → raw/vehicle=r1/date=2026-12-16/a.mcap (1234 bytes, SHA-256 {}, verified 1.0 s after the file closed)",
            "ab".repeat(32)
        );
        // The text alone carries no fields: nothing is parsed back from it.
        let mut n = Notice::new("upload", "file_uploaded", detail);
        let text_only = Envelope::at(0, Payload::Event(n.clone()));
        let v = s.update(&text_only).unwrap();
        assert!(v.get("key").is_none() && v.get("sha256").is_none(), "{v}");
        n.uploaded = Some(crate::core::event::Uploaded {
            key: "raw/vehicle=r1/date=2026-12-16/a.mcap".into(),
            bytes: 1234,
            sha256: "ab".repeat(32),
        });
        let e = Envelope::at(0, Payload::Event(n));
        assert!(wanted(&e.payload));
        let v = s.update(&e).unwrap();
        assert_eq!(v["key"], "raw/vehicle=r1/date=2026-12-16/a.mcap");
        assert_eq!(v["bytes"], 1234);
        assert_eq!(v["sha256"], "ab".repeat(32));
        assert_eq!(v["schema"], EVENT_SCHEMA);
        let other = Payload::Event(Notice {
            component: "recorder".into(),
            kind: "opened".into(),
            detail: String::new(),
            uploaded: None,
        });
        assert!(!wanted(&other));
        let can = Payload::CanFrame(Default::default());
        assert!(!wanted(&can));
    }

    #[test]
    fn an_accepted_coast_down_set_is_one_event_with_its_fit() {
        let set = |accepted: bool| {
            let s: crate::core::results::CoastSet = serde_json::from_value(json!({
                "candidates": 4, "valid_runs": 4, "pairs": 2, "paired": true,
                "f0_n": 60.0, "f2_n_per_mps2": 0.4, "crr": 0.015, "cd": 0.9,
                "accepted": accepted, "rule": "precision 1.8 % <= 2 %"
            }))
            .unwrap();
            Envelope::at(0, Payload::Analysis(Output::CoastSet(Box::new(s))))
        };
        let mut s = Summary::default();
        assert_eq!(s.update(&set(false)), None);
        let ev = s
            .update(&set(true))
            .expect("an event when the set is accepted");
        assert_eq!(ev["kind"], "coastdown_accepted");
        assert_eq!(ev["fit"]["crr"], 0.015);
        assert_eq!(s.update(&set(true)), None, "one event per accepted set");
        let m = s.message(0);
        assert_eq!(m["coastdown"]["accepted_sets"], 1);
        assert_eq!(m["coastdown"]["set"]["cd"], 0.9);
    }
}
