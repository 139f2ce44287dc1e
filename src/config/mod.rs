//! Configuration: TOML files read with serde, unknown keys rejected, every error reported as
//! `FILE:LINE:COLUMN: what is wrong`.
//!
//! Sections: `[gnss]`, `[can]`, `[recorder]`, `[live]`, `[upload]`, `[vehicle]`, …. A missing section means
//! that part is off (except `[vehicle]`, which defaults to the study's Table 2).

use crate::core::analysis::setup::{AnalysisSetup, CoastdownConfig, SignalMap, Vehicle};
use crate::core::decode::gnss::Protocol;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub mod checked;
pub mod credentials;
mod devices;
pub mod live_access;
mod machine;
mod mqtt;
pub mod named_files;
mod problems;
pub mod reading;
pub mod urls;
mod validate;
pub use validate::validate_setup;

pub use devices::{CAN_LINK_TYPE, not_a_serial_device, unmapped_signals};
pub use mqtt::{BrokerAddress, MqttSection};
pub use problems::{ConfigError, Problem, locate};
use problems::{parse_problems, toml_problem};

/// The built-in vehicle: the study's Bajaj RE (config/vehicle-bajaj-re.toml).
pub const BUILTIN_VEHICLE: &str = include_str!("../../config/vehicle-bajaj-re.toml");
/// The built-in dyno DBC (config/dyno.dbc), used by the simulator.
pub const BUILTIN_DYNO_DBC: &str = include_str!("../../config/dyno.dbc");

#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub gnss: Option<GnssConfig>,
    pub can: Option<CanConfig>,
    pub recorder: Option<RecorderSection>,
    pub live: Option<LiveConfig>,
    /// Finished recordings to S3-compatible storage (`None`: off).
    pub upload: Option<UploadSection>,
    /// Live summaries, status and events to an MQTT broker (`None`: off).
    pub mqtt: Option<MqttSection>,
    #[serde(default)]
    pub vehicle: Vehicle,
    #[serde(default)]
    pub coastdown: CoastdownConfig,
    /// The candidate motor for the motor check (default: the study's VOL-BL400C48).
    #[serde(default)]
    pub motor: crate::core::analysis::motor::Motor,
    /// Battery and range sizing: daily distance, depth of discharge, efficiencies.
    #[serde(default)]
    pub battery: crate::core::analysis::battery::Battery,
    /// `roadlog cycle build`: traffic classes, criterion weights, search size.
    #[serde(default)]
    pub cycle: crate::core::analysis::cycle_build::CycleConfig,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum AccelOrder {
    #[default]
    Longitudinal,
    Lateral,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssConfig {
    pub device: PathBuf,
    #[serde(default = "default_baud")]
    pub baud: u32,
    #[serde(default)]
    pub protocol: Protocol,
    /// How mask bit 0x100 is read.
    #[serde(default)]
    pub accel_0x100: AccelOrder,
    /// UTC date `YYYY-MM-DD` for a receiver that sends only a time of day (the VBOX), when the
    /// host clock cannot be trusted. Default: the host clock, then GNSS.
    pub date: Option<String>,
    /// `[gnss.ublox]`: the set-up sent to a u-blox receiver at every (re)open; none: the
    /// receiver is used as it is.
    pub ublox: Option<crate::core::decode::ubx_setup::UbloxSetup>,
}

fn default_baud() -> u32 {
    115_200
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CanConfig {
    /// One interface (`"can0"`) or up to [`MAX_CAN_INTERFACES`] (`["can0", "can1"]`): a
    /// reader thread each, one DBC for all (the raw frames name their interface).
    pub interface: Interfaces,
    pub dbc: Option<PathBuf>,
    #[serde(default = "yes")]
    pub record_all: bool,
    /// A VBOX 3i is on this bus: decode its CAN output (0x301–0x309, 0x32B) into GNSS fixes.
    #[serde(default)]
    pub vbox: bool,
    #[serde(default)]
    pub signals: SignalMap,
}

fn yes() -> bool {
    true
}

/// The most CAN buses one box reads (issue 18 measures four at a full 1 Mbit/s load).
pub const MAX_CAN_INTERFACES: usize = 4;

/// `[can] interface`: one name or a list of names.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Interfaces {
    One(String),
    Many(Vec<String>),
}

impl Interfaces {
    pub fn names(&self) -> Vec<&str> {
        match self {
            Interfaces::One(n) => vec![n.as_str()],
            Interfaces::Many(v) => v.iter().map(String::as_str).collect(),
        }
    }
}

/// A name or a list of names, with an error that says which two forms are meant.
impl<'de> Deserialize<'de> for Interfaces {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct Form;
        impl<'de> serde::de::Visitor<'de> for Form {
            type Value = Interfaces;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str(
                    "an interface name (\"can0\") or a list of names ([\"can0\", \"can1\"])",
                )
            }
            fn visit_str<E: serde::de::Error>(self, x: &str) -> Result<Interfaces, E> {
                Ok(Interfaces::One(x.to_string()))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Interfaces, A::Error> {
                let mut v = vec![];
                while let Some(n) = seq.next_element::<String>()? {
                    v.push(n);
                }
                Ok(Interfaces::Many(v))
            }
        }
        d.deserialize_any(Form)
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecorderSection {
    pub dir: PathBuf,
    #[serde(default = "default_prefix")]
    pub prefix: String,
    #[serde(default = "default_flush")]
    pub flush_interval_s: f64,
    pub max_file_mb: Option<f64>,
    pub max_file_minutes: Option<f64>,
    /// Keep the folder's recordings under this size: the oldest finished files go first.
    pub max_total_gb: Option<f64>,
}

fn default_prefix() -> String {
    "roadlog".into()
}
fn default_flush() -> f64 {
    1.0
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LiveConfig {
    #[serde(default = "default_bind")]
    pub bind: String,
    /// Messages queued per client before its oldest are dropped.
    #[serde(default = "default_backlog")]
    pub backlog: usize,
    /// Connections admitted at once (handshaking or connected); more are closed at once.
    #[serde(default = "default_max_clients")]
    pub max_clients: usize,
    /// A PEM certificate chain and its PEM private key: clients then connect with `wss://`
    /// and plain `ws://` is refused. Relative paths: `$CREDENTIALS_DIRECTORY` first, then
    /// beside the config.
    #[serde(default)]
    pub tls_cert: Option<PathBuf>,
    #[serde(default)]
    pub tls_key: Option<PathBuf>,
    /// A file holding the token every client must present (`?token=…` in the URL or
    /// `Authorization: Bearer …`). Relative paths: `$CREDENTIALS_DIRECTORY` first, then
    /// beside the config.
    #[serde(default)]
    pub token_file: Option<PathBuf>,
    /// With `tls_cert`: only clients whose certificate chains to this CA (PEM) get in.
    #[serde(default)]
    pub client_ca: Option<PathBuf>,
    /// Serve a non-loopback `bind` with neither a token nor client certificates: anyone who
    /// can reach the port watches. Off unless set on purpose.
    #[serde(default)]
    pub allow_anyone: bool,
}

/// Live connections admitted at once by default (`[live] max_clients`).
pub const DEFAULT_MAX_CLIENTS: usize = 16;

fn default_max_clients() -> usize {
    DEFAULT_MAX_CLIENTS
}

fn default_backlog() -> usize {
    1024
}

fn default_bind() -> String {
    "127.0.0.1:8765".into()
}

/// `[upload]`: where finished recordings go. Credentials are never here (this text is
/// recorded into every file): `credentials_file` names a file with them.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UploadSection {
    /// `http(s)://host:port` of the S3-compatible server (`https://s3.REGION.amazonaws.com`).
    pub endpoint: String,
    pub bucket: String,
    /// Key prefix in the bucket (`""`: none).
    #[serde(default)]
    pub prefix: String,
    #[serde(default = "default_region")]
    pub region: String,
    /// This box's name in the keys (`vehicle=ID`).
    pub vehicle_id: String,
    /// A file with `access_key_id = …` and `secret_access_key = …` lines (the AWS
    /// credentials-file form). A relative path is looked up in systemd's
    /// `$CREDENTIALS_DIRECTORY` first (`LoadCredential=`), then beside the config.
    pub credentials_file: PathBuf,
    /// Average upload rate limit in kbit/s (`0`: none).
    #[serde(default)]
    pub max_kbps: u32,
    /// Files uploaded at once.
    #[serde(default = "default_parallel")]
    pub parallel: usize,
    /// Delete a local file once a HEAD of its object shows the same size and SHA-256.
    #[serde(default)]
    pub delete_after_upload: bool,
    /// Also put the recording's derived lake tables (`derived/<table>/vehicle=…/date=…/`,
    /// as `roadlog index` writes them) once the file is verified in the bucket.
    #[serde(default = "default_true")]
    pub derived_tables: bool,
    /// Keep this much disk free by deleting uploaded files, oldest first (`0`: off).
    #[serde(default)]
    pub min_free_gb: f64,
    /// Files larger than this go by multipart upload in parts of this size (≥ 5).
    #[serde(default = "default_part_mb")]
    pub part_mb: f64,
    /// Timeout of one request (a 5 MiB part at 1 Mbit/s takes about 42 s).
    #[serde(default = "default_request_timeout")]
    pub request_timeout_s: f64,
}

fn default_region() -> String {
    "us-east-1".into()
}
fn default_true() -> bool {
    true
}

fn default_parallel() -> usize {
    2
}
fn default_part_mb() -> f64 {
    8.0
}
fn default_request_timeout() -> f64 {
    120.0
}

impl Config {
    /// Parse and validate config text; relative paths are resolved against `file`'s folder.
    pub fn from_str_at(text: &str, file: &Path) -> Result<Self, ConfigError> {
        match Self::parse_checked(text, file) {
            (Some(cfg), problems) if problems.is_empty() => Ok(cfg),
            (_, problems) => Err(ConfigError {
                file: file.to_path_buf(),
                problems,
            }),
        }
    }

    /// Every type, unknown-key and range problem of config text in one pass, and the part
    /// of the config that could be read (all of it when there is no type error; without the
    /// sections whose required keys are wrong otherwise), its paths resolved, for the
    /// checks of what it names. `None` when the TOML does not parse.
    pub(crate) fn parse_checked(text: &str, file: &Path) -> (Option<Self>, Vec<Problem>) {
        let (cfg, mut problems) = match toml::from_str::<Config>(text) {
            Ok(c) => (Some(c), vec![]),
            Err(_) => {
                let p = parse_problems(text);
                (problems::usable_part(text, &p), p)
            }
        };
        let Some(mut cfg) = cfg else {
            return (None, problems);
        };
        let base = match file.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        cfg.resolve_paths(base);
        problems.extend(validate::validate(&cfg, text));
        problems.sort_by_key(|x| (x.line, x.column));
        problems.dedup();
        (Some(cfg), problems)
    }

    /// Relative paths: the DBC and the recording folder beside the config; credentials
    /// (`$CREDENTIALS_DIRECTORY` first) as [`resolve_credentials`] finds them.
    fn resolve_paths(&mut self, base: &Path) {
        if let Some(can) = self.can.as_mut()
            && let Some(d) = can.dbc.as_mut()
            && d.is_relative()
        {
            *d = base.join(&*d);
        }
        if let Some(r) = self.recorder.as_mut()
            && r.dir.is_relative()
        {
            r.dir = base.join(&r.dir);
        }
        if let Some(u) = self.upload.as_mut() {
            u.credentials_file = resolve_credentials(&u.credentials_file, base);
        }
        if let Some(m) = self.mqtt.as_mut() {
            m.resolve_paths(base);
        }
        if let Some(l) = self.live.as_mut() {
            let files = [
                &mut l.tls_cert,
                &mut l.tls_key,
                &mut l.token_file,
                &mut l.client_ca,
            ];
            for p in files.into_iter().flatten() {
                *p = resolve_credentials(p, base);
            }
        }
    }

    /// What the analyses run with: `[vehicle]`, `[can.signals]`, `[coastdown]`, `[motor]`,
    /// `[battery]`.
    pub fn analysis_setup(&self) -> AnalysisSetup {
        AnalysisSetup {
            vehicle: self.vehicle.clone(),
            signals: self
                .can
                .as_ref()
                .map(|c| c.signals.clone())
                .unwrap_or_default(),
            coastdown: self.coastdown.clone(),
            motor: self.motor.clone(),
            battery: self.battery.clone(),
        }
    }

    /// Read a config file for an offline analysis (`config::checked` with
    /// [`checked::Purpose::Analysis`]: its values, not the files and devices it names).
    pub fn load(file: &Path) -> Result<Self, ConfigError> {
        checked::load(file, checked::Purpose::Analysis).map(|c| c.cfg)
    }
}

/// The largest config or vehicle file read.
pub const CONFIG_LIMIT: u64 = 1 << 20;

/// A config file's text: a regular file of at most [`CONFIG_LIMIT`] bytes of UTF-8.
pub fn read_config_text(file: &Path) -> Result<String, ConfigError> {
    crate::storage::regular::read_text_limited(file, CONFIG_LIMIT).map_err(|e| ConfigError {
        file: file.to_path_buf(),
        problems: vec![Problem {
            line: 1,
            column: 1,
            message: format!("cannot read the file: {e}"),
        }],
    })
}

/// Where a credentials file named in the config is: absolute as given; relative in systemd's
/// `$CREDENTIALS_DIRECTORY` when it is there, else beside the config.
pub(crate) fn resolve_credentials(p: &Path, base: &Path) -> PathBuf {
    if p.is_absolute() {
        return p.to_path_buf();
    }
    if let Some(d) = std::env::var_os("CREDENTIALS_DIRECTORY") {
        let c = Path::new(&d).join(p);
        if c.exists() {
            return c;
        }
    }
    base.join(p)
}

/// A recording prefix is a plain name: it cannot climb out of the folder or into another.
pub fn valid_prefix(p: &str) -> bool {
    !p.is_empty()
        && p.len() <= 64
        && !p.starts_with('.')
        && p.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// A name that is one segment of an object key (`vehicle=ID`, a prefix part): plain ASCII,
/// nothing that climbs or splits.
pub fn valid_segment(s: &str) -> bool {
    valid_prefix(s)
}

/// What a config section (or a command's input) this build leaves out gets: the feature to
/// build with, or the full package.
pub fn not_built(what: &str, feature: &str) -> String {
    format!(
        "{what} is not in this build (built without the `{feature}` feature): install the full package, or build with `cargo build --release --features {feature}`"
    )
}

/// An S3 bucket name: 3–63 of lowercase letters, digits, `.` and `-`, starting and ending
/// with a letter or digit.
pub fn valid_bucket(b: &str) -> bool {
    let ok_end = |c: Option<char>| c.is_some_and(|c| c.is_ascii_lowercase() || c.is_ascii_digit());
    (3..=63).contains(&b.len())
        && b.chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '.' || c == '-')
        && ok_end(b.chars().next())
        && ok_end(b.chars().last())
}

/// Read a vehicle file (a TOML file with a `[vehicle]` table).
pub fn load_vehicle(file: &Path) -> Result<Vehicle, ConfigError> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct W {
        vehicle: Vehicle,
    }
    let text = read_config_text(file)?;
    let w: W = toml::from_str(&text).map_err(|e| ConfigError {
        file: file.to_path_buf(),
        problems: match parse_problems(&text) {
            p if p.is_empty() => vec![toml_problem(&text, &e)],
            p => p,
        },
    })?;
    let problems = validate::validate_vehicle(&w.vehicle, &text);
    if problems.is_empty() {
        Ok(w.vehicle)
    } else {
        Err(ConfigError {
            file: file.to_path_buf(),
            problems,
        })
    }
}

#[cfg(test)]
mod tests;
