//! Range checks of a parsed config, one function per section: every value that would break a
//! run is reported at its own key (`FILE:LINE:COLUMN: section.key: …`), all in one pass,
//! in file order.

use super::problems::{Problem, locate};
use super::{
    CanConfig, Config, GnssConfig, LiveConfig, MAX_CAN_INTERFACES, RecorderSection, UploadSection,
};
use crate::core::analysis::battery::{Battery, Efficiency};
use crate::core::analysis::motor::Motor;
use crate::core::analysis::setup::{CoastdownConfig, Vehicle};

/// Collects problems, each placed at its key in the file's text.
struct Problems<'a> {
    text: &'a str,
    out: Vec<Problem>,
}

impl Problems<'_> {
    fn bad(&mut self, section: &str, key: &str, msg: String) {
        let (line, column) = locate(self.text, section, key);
        self.out.push(Problem {
            line,
            column,
            message: format!("{section}.{key}: {msg}"),
        });
    }

    /// A whole section this build cannot act on, placed at its header.
    fn not_built(&mut self, section: &str, feature: &str) {
        let (line, column) = locate(self.text, section, "");
        self.out.push(Problem {
            line,
            column,
            message: format!(
                "{}; or remove the section",
                super::not_built(&format!("[{section}]"), feature)
            ),
        });
    }

    /// `key` must be a positive number no larger than `max` (a bound no real vehicle, motor
    /// or pack comes near: it stops a typo or a damaged recording from giving a 300-digit
    /// result).
    fn positive_to(&mut self, section: &str, key: &str, x: f64, max: f64) {
        if !(x.is_finite() && x > 0.0 && x <= max) {
            self.bad(
                section,
                key,
                format!("{x} is out of range; use 0 < value <= {max}"),
            );
        }
    }
}

/// Every problem of `cfg`, whose text is `text`, in file order.
pub(super) fn validate(cfg: &Config, text: &str) -> Vec<Problem> {
    let mut p = Problems { text, out: vec![] };
    if let Some(r) = &cfg.recorder {
        recorder(r, &mut p);
    }
    if let Some(g) = &cfg.gnss {
        gnss(g, &mut p);
    }
    if let Some(l) = &cfg.live {
        live(l, &mut p);
    }
    if let Some(c) = &cfg.can {
        can(c, &mut p);
    }
    if let Some(u) = &cfg.upload {
        upload(u, &mut p);
        if !cfg!(feature = "upload") {
            p.not_built("upload", "upload");
        }
    }
    if let Some(m) = &cfg.mqtt {
        mqtt(m, cfg.upload.as_ref(), &mut p);
        if !cfg!(feature = "mqtt") {
            p.not_built("mqtt", "mqtt");
        }
    }
    vehicle(&cfg.vehicle, &mut p);
    motor(&cfg.motor, &mut p);
    battery(&cfg.battery, &mut p);
    for (key, msg) in cfg.cycle.problems() {
        p.bad("cycle", key, msg);
    }
    coastdown(&cfg.coastdown, &mut p);
    let mut out = p.out;
    out.sort_by_key(|x| (x.line, x.column));
    out
}

/// An analysis setup read from elsewhere (a recording's `analysis_setup` metadata): the same
/// checks as a config's `[vehicle]`, `[motor]`, `[battery]` and `[coastdown]`, one message
/// per problem (no file positions: the setup is JSON).
pub fn validate_setup(s: &crate::core::analysis::setup::AnalysisSetup) -> Vec<String> {
    let mut p = Problems {
        text: "",
        out: vec![],
    };
    vehicle(&s.vehicle, &mut p);
    motor(&s.motor, &mut p);
    battery(&s.battery, &mut p);
    coastdown(&s.coastdown, &mut p);
    p.out.into_iter().map(|x| x.message).collect()
}

/// The vehicle table alone (a `--vehicle` file).
pub(super) fn validate_vehicle(v: &Vehicle, text: &str) -> Vec<Problem> {
    let mut p = Problems { text, out: vec![] };
    vehicle(v, &mut p);
    p.out.sort_by_key(|x| (x.line, x.column));
    p.out
}

fn upload(u: &UploadSection, p: &mut Problems) {
    if let Err(msg) = super::urls::check_endpoint(&u.endpoint) {
        p.bad("upload", "endpoint", msg);
    }
    if let Err(msg) = super::urls::check_region(&u.region) {
        p.bad("upload", "region", msg);
    }
    if !super::valid_bucket(&u.bucket) {
        let msg = format!(
            "{:?} is not an S3 bucket name (3–63 of a-z, 0-9, '.', '-')",
            u.bucket
        );
        p.bad("upload", "bucket", msg);
    }
    if !super::valid_segment(&u.vehicle_id) {
        let msg = format!(
            "{:?} must be a plain name (letters, digits, '-', '_', '.'; at most 64)",
            u.vehicle_id
        );
        p.bad("upload", "vehicle_id", msg);
    }
    if !u.prefix.is_empty() && !u.prefix.split('/').all(super::valid_segment) {
        let msg = format!("{:?} must be plain names separated by '/'", u.prefix);
        p.bad("upload", "prefix", msg);
    }
    if !(1..=16).contains(&u.parallel) {
        let msg = format!("{} is out of range; use 1 to 16", u.parallel);
        p.bad("upload", "parallel", msg);
    }
    if !(u.part_mb >= 5.0 && u.part_mb <= 5000.0) {
        let msg = format!("{} is out of range; S3 needs 5 <= value <= 5000", u.part_mb);
        p.bad("upload", "part_mb", msg);
    }
    if !(u.request_timeout_s >= 1.0 && u.request_timeout_s <= 3600.0) {
        let msg = format!("{} is out of range; use 1 to 3600", u.request_timeout_s);
        p.bad("upload", "request_timeout_s", msg);
    }
    if !(u.min_free_gb.is_finite() && u.min_free_gb >= 0.0) {
        let msg = format!("{} must be 0 or more", u.min_free_gb);
        p.bad("upload", "min_free_gb", msg);
    }
}

fn mqtt(m: &super::MqttSection, upload: Option<&UploadSection>, p: &mut Problems) {
    match m.address() {
        Err(msg) => p.bad("mqtt", "url", msg),
        Ok(a) if !a.tls && m.password_file.is_some() && !is_loopback(&a.host) => p.bad(
            "mqtt",
            "url",
            format!(
                "{:?} would send the password in clear text; use mqtts:// (or a broker on 127.0.0.1)",
                m.url
            ),
        ),
        Ok(_) => {}
    }
    match m.vehicle(upload) {
        None => p.bad(
            "mqtt",
            "url",
            "no vehicle id: set [mqtt] vehicle_id (or [upload] vehicle_id)".into(),
        ),
        Some(v) if !super::valid_segment(v) => p.bad(
            "mqtt",
            "vehicle_id",
            format!("{v:?} must be a plain name (letters, digits, '-', '_', '.'; at most 64)"),
        ),
        Some(_) => {}
    }
    if m.client_cert.is_some() != m.client_key.is_some() {
        let key = if m.client_cert.is_some() {
            "client_cert"
        } else {
            "client_key"
        };
        p.bad(
            "mqtt",
            key,
            "client_cert and client_key go together; set both or neither".into(),
        );
    }
    if m.client_cert.is_some() && m.ca_file.is_none() {
        let msg = "client_cert needs ca_file (the CA that signed the broker's certificate)";
        p.bad("mqtt", "client_cert", msg.into());
    }
    if !(2..=600).contains(&m.keepalive_s) {
        let msg = format!("{} is out of range; use 2 to 600", m.keepalive_s);
        p.bad("mqtt", "keepalive_s", msg);
    }
    if !(8..=100_000).contains(&m.queue) {
        let msg = format!("{} is out of range; use 8 to 100000", m.queue);
        p.bad("mqtt", "queue", msg);
    }
}

fn is_loopback(host: &str) -> bool {
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|a| a.is_loopback())
}

fn recorder(r: &RecorderSection, p: &mut Problems) {
    if !(r.flush_interval_s > 0.0 && r.flush_interval_s <= 60.0) {
        let msg = format!(
            "{} is out of range; use 0 < value <= 60",
            r.flush_interval_s
        );
        p.bad("recorder", "flush_interval_s", msg);
    }
    if let Some(m) = r.max_file_mb
        && m < 0.1
    {
        let msg = format!("{m} is too small; use at least 0.1");
        p.bad("recorder", "max_file_mb", msg);
    }
    if let Some(g) = r.max_total_gb
        && !(g.is_finite() && g > 0.0)
    {
        let msg = format!("{g} must be a positive number of GB");
        p.bad("recorder", "max_total_gb", msg);
    }
    if let (Some(g), Some(m)) = (r.max_total_gb, r.max_file_mb)
        && g.is_finite()
        && g * 1000.0 < m
    {
        let msg = format!(
            "{g} GB is smaller than one file (max_file_mb = {m}): the folder could hold only the newest file; raise max_total_gb above max_file_mb / 1000"
        );
        p.bad("recorder", "max_total_gb", msg);
    }
    if let Some(m) = r.max_file_minutes
        && m <= 0.0
    {
        p.bad(
            "recorder",
            "max_file_minutes",
            format!("{m} must be positive"),
        );
    }
    if !super::valid_prefix(&r.prefix) {
        let msg = format!(
            "`{}` is not a plain file-name prefix; use letters, digits, `-`, `_` or `.` (no `/`, not starting with `.`)",
            r.prefix
        );
        p.bad("recorder", "prefix", msg);
    }
}

/// Baud rates a serial GNSS receiver is set to.
const STANDARD_BAUDS: [u32; 9] = [
    4800, 9600, 19200, 38400, 57600, 115200, 230400, 460800, 921600,
];

fn can(c: &CanConfig, p: &mut Problems) {
    let names = c.interface.names();
    let mut seen = std::collections::BTreeSet::new();
    let msg = if names.is_empty() || names.len() > MAX_CAN_INTERFACES {
        Some(format!(
            "{} interfaces; name 1 to {MAX_CAN_INTERFACES}",
            names.len()
        ))
    } else if let Some(n) = names.iter().find(|n| n.is_empty() || n.len() > 15) {
        Some(format!(
            "`{n}` is not an interface name (1 to 15 characters, as `ip link` has them)"
        ))
    } else {
        names
            .iter()
            .find(|n| !seen.insert(**n))
            .map(|n| format!("`{n}` is named twice"))
    };
    if let Some(m) = msg {
        p.bad("can", "interface", m);
    }
}

fn gnss(g: &GnssConfig, p: &mut Problems) {
    if let Some(d) = &g.date
        && crate::core::time::parse_date_noon(d).is_none()
    {
        let msg = format!("`{d}` is not a date; use YYYY-MM-DD (e.g. 2025-02-28)");
        p.bad("gnss", "date", msg);
    }
    if !STANDARD_BAUDS.contains(&g.baud) {
        let msg = format!("{} is not a standard baud rate", g.baud);
        p.bad("gnss", "baud", msg);
    }
    if let Some(u) = &g.ublox {
        use crate::core::decode::ubx_setup::MAX_RATE_HZ;
        if let Some(hz) = u.rate_hz.filter(|hz| !(1..=MAX_RATE_HZ).contains(hz)) {
            let msg = format!("{hz} Hz: use 1 to {MAX_RATE_HZ} (u-blox receivers top out at 25)");
            p.bad("gnss.ublox", "rate_hz", msg);
        }
        if let Some(b) = u.baud.filter(|b| !STANDARD_BAUDS.contains(b)) {
            p.bad(
                "gnss.ublox",
                "baud",
                format!("{b} is not a standard baud rate"),
            );
        }
        if g.protocol == crate::core::decode::gnss::Protocol::Vbox3i {
            let msg = "a u-blox set-up with protocol = \"vbox3i\"; use \"auto\" or \"ubx\"".into();
            p.bad("gnss", "protocol", msg);
        }
    }
}

fn live(l: &LiveConfig, p: &mut Problems) {
    if l.tls_cert.is_some() != l.tls_key.is_some() {
        let key = if l.tls_cert.is_some() {
            "tls_cert"
        } else {
            "tls_key"
        };
        p.bad(
            "live",
            key,
            "tls_cert and tls_key go together; set both or neither".into(),
        );
    }
    if l.client_ca.is_some() && l.tls_cert.is_none() {
        let msg = "client certificates are checked in the TLS handshake: set tls_cert and \
                   tls_key too"
            .into();
        p.bad("live", "client_ca", msg);
    }
    match l.bind.parse::<std::net::SocketAddr>() {
        Err(_) => {
            let msg = format!("`{}` is not HOST:PORT (e.g. 127.0.0.1:8765)", l.bind);
            p.bad("live", "bind", msg);
        }
        Ok(bind) => {
            let (token, ca) = (l.token_file.is_some(), l.client_ca.is_some());
            if let Some(why) = super::live_access::open_to_anyone(bind, token, ca, l.allow_anyone) {
                p.bad("live", "bind", why);
            }
        }
    }
    if !(1..=1_000_000).contains(&l.backlog) {
        let msg = format!(
            "{} is out of range; use 1 to 1000000 messages per client (default 1024)",
            l.backlog
        );
        p.bad("live", "backlog", msg);
    }
    if l.max_clients == 0 {
        let msg = "0 would admit nobody; use at least 1 (default 16)".to_string();
        p.bad("live", "max_clients", msg);
    }
}

fn vehicle(v: &Vehicle, p: &mut Problems) {
    let bounded: [(&str, f64, f64); 7] = [
        ("mass_vehicle_kg", v.mass_vehicle_kg, 100_000.0),
        ("wheel_radius_m", v.wheel_radius_m, 5.0),
        ("g_mps2", v.g_mps2, 30.0),
        ("air_density_kgpm3", v.air_density_kgpm3, 5.0),
        ("cd", v.cd, 5.0),
        ("frontal_area_m2", v.frontal_area_m2, 50.0),
        (
            "rotational_inertia_factor",
            v.rotational_inertia_factor,
            5.0,
        ),
    ];
    for (k, x, max) in bounded {
        p.positive_to("vehicle", k, x, max);
    }
    if !(v.wind_mps.is_finite() && v.wind_mps.abs() <= 60.0) {
        let msg = format!(
            "{} is out of range; use -60 <= value <= 60 (m/s)",
            v.wind_mps
        );
        p.bad("vehicle", "wind_mps", msg);
    }
    if let Some(g) = v
        .gear_ratios
        .iter()
        .find(|g| !(g.is_finite() && **g > 0.0 && **g <= 1000.0))
    {
        let msg = format!("{g} is out of range; every ratio must be 0 < value <= 1000");
        p.bad("vehicle", "gear_ratios", msg);
    }
    if !(v.crr.is_finite() && (0.0..0.1).contains(&v.crr)) {
        let msg = format!("{} is out of range; use 0 <= crr < 0.1", v.crr);
        p.bad("vehicle", "crr", msg);
    }
    let eff = v.driveline_efficiency;
    if !(eff.is_finite() && eff > 0.0 && eff <= 1.0) {
        let msg = format!("{eff} is out of range; use 0 < value <= 1 (a fraction, e.g. 0.9)");
        p.bad("vehicle", "driveline_efficiency", msg);
    }
    if !(v.mass_payload_kg.is_finite() && (0.0..=100_000.0).contains(&v.mass_payload_kg)) {
        let msg = format!(
            "{} is out of range; use 0 <= value <= 100000",
            v.mass_payload_kg
        );
        p.bad("vehicle", "mass_payload_kg", msg);
    }
}

fn motor(m: &Motor, p: &mut Problems) {
    p.positive_to("motor", "voltage_v", m.voltage_v, 5_000.0);
    p.positive_to("motor", "rated_power_kw", m.rated_power_kw, 100_000.0);
    p.positive_to("motor", "max_torque_nm", m.max_torque_nm, 1_000_000.0);
    p.positive_to("motor", "reduction_ratio", m.reduction_ratio, 1_000.0);
}

fn battery(b: &Battery, p: &mut Problems) {
    p.positive_to("battery", "daily_km", b.daily_km, 100_000.0);
    p.positive_to("battery", "motor_ratio", b.motor_ratio, 1_000.0);
    let mut fraction = |key: &str, x: f64, zero_ok: bool| {
        if !(x.is_finite() && x <= 1.0 && (x > 0.0 || (zero_ok && x == 0.0))) {
            let range = if zero_ok {
                "0 <= value <= 1"
            } else {
                "0 < value <= 1"
            };
            p.bad(
                "battery",
                key,
                format!("{x} is out of range; use {range} (a fraction)"),
            );
        }
    };
    fraction("usable_dod", b.usable_dod, false);
    fraction("end_of_life_capacity", b.end_of_life_capacity, false);
    fraction("controller_efficiency", b.controller_efficiency, false);
    fraction("regen_share", b.regen_share, true);
    match &b.motor_efficiency {
        Efficiency::Constant(e) => fraction("motor_efficiency", *e, false),
        Efficiency::Table(t) => {
            if let Some(msg) = t.problem() {
                p.bad("battery", "motor_efficiency", msg);
            }
        }
    }
    for (key, x, max) in [
        ("voltage_v", b.voltage_v, 5_000.0),
        ("pack_kwh", b.pack_kwh, 100_000.0),
    ] {
        if let Some(x) = x {
            p.positive_to("battery", key, x, max);
        }
    }
}

fn coastdown(c: &CoastdownConfig, p: &mut Problems) {
    if !(c.min_v2_ratio.is_finite() && c.min_v2_ratio > 1.0) {
        let msg = format!("{} must exceed 1", c.min_v2_ratio);
        p.bad("coastdown", "min_v2_ratio", msg);
    }
    p.positive_to("coastdown", "min_duration_s", c.min_duration_s, 3_600.0);
    p.positive_to("coastdown", "max_precision_pct", c.max_precision_pct, 100.0);
    if !(c.torque_max_nm.is_finite() && c.torque_max_nm >= 0.0) {
        let msg = format!("{} must be a number >= 0 (N·m)", c.torque_max_nm);
        p.bad("coastdown", "torque_max_nm", msg);
    }
    let tol = c.heading_tol_deg;
    if !(tol.is_finite() && tol > 0.0 && tol <= 180.0) {
        let msg = format!("{tol} is out of range; use 0 < value <= 180");
        p.bad("coastdown", "heading_tol_deg", msg);
    }
    p.positive_to("coastdown", "gate_high_kmh", c.gate_high_kmh, 500.0);
    if !(c.gate_low_kmh.is_finite() && c.gate_low_kmh >= 5.0 && c.gate_low_kmh < c.gate_high_kmh) {
        let msg = format!(
            "{} km/h is out of range; use 5 <= value < gate_high_kmh ({} km/h)",
            c.gate_low_kmh, c.gate_high_kmh
        );
        p.bad("coastdown", "gate_low_kmh", msg);
    }
    if c.min_pairs == 0 {
        let msg = "0 pairs cannot be judged; use at least 1 (the standards ask 3)".to_string();
        p.bad("coastdown", "min_pairs", msg);
    }
}
