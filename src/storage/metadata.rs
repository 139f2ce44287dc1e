//! The metadata record at the start of every recording (MCAP metadata named
//! [`SESSION_RECORD`]): which session and split the file is, what recorded it, with what
//! vehicle and analysis setup. Offline commands read these keys back to order files, to tell
//! sessions apart and to run the analyses the way the live daemon did.

use crate::core::analysis::AnalysisSetup;
use crate::core::analysis::setup::Vehicle;
use std::collections::BTreeMap;

/// Name of the metadata record roadlog writes at the start of each file.
pub use roadlog_mcap::SESSION_RECORD;
/// Session number (one more than any in the folder when the recorder started).
pub const SESSION: &str = "session";
/// Split number within the session (1, 2, … as files rotate).
pub const SPLIT: &str = "split";
/// The recording's identity, the same in every file of one session
/// (`storage::identity`): a UUID, unique by construction.
pub const RECORDING_ID: &str = "recording_id";
/// Host name of the recording box.
pub const HOST: &str = "host";
/// `roadlog VERSION`.
pub const SOFTWARE: &str = "software";
/// `run`, `demo` or `import`.
pub const MODE: &str = "mode";
/// The config file's text (secrets are never in it: they are read from files).
pub const CONFIG: &str = "config";
/// The `[vehicle]` table as TOML.
pub const VEHICLE: &str = "vehicle";
/// The analyses' setup as JSON: `analyze` runs them the same way.
pub const ANALYSIS_SETUP: &str = "analysis_setup";
/// Whether the analyses ran live (their `/analysis/*` channels are in the file).
pub const LIVE_ANALYSES: &str = "live_analyses";
/// How `log_time` was made.
pub const TIME_BASE: &str = "time_base";
/// The units of the DBC's signals as JSON (`{"Message.Signal": "unit"}`), for exports.
pub const CAN_SIGNAL_UNITS: &str = "can_signal_units";
/// An imported `.vbo` file's extra channels as JSON (`[{column, title, unit}]`, in its
/// column order), so an export writes them back as they were.
pub const VBO_CHANNELS: &str = "vbo_channels";

/// The [`CAN_SIGNAL_UNITS`] entry of the DBCs a session decodes with.
pub fn can_units_entry<'a>(
    dbcs: impl IntoIterator<Item = &'a crate::core::decode::dbc::DbcDecoder>,
) -> Option<(String, String)> {
    let units: BTreeMap<String, String> = dbcs.into_iter().flat_map(|d| d.signal_units()).collect();
    (!units.is_empty()).then(|| {
        (
            CAN_SIGNAL_UNITS.to_string(),
            serde_json::to_string(&units).unwrap_or_default(),
        )
    })
}

/// Vehicle parameters as metadata entries.
pub fn vehicle_metadata(v: &Vehicle) -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert(VEHICLE.into(), toml::to_string(v).unwrap_or_default());
    m
}

/// The session record of a live recording (`run`, `demo`) of the recording `recording_id`;
/// the recorder adds [`SESSION`] and [`SPLIT`] to each file's copy.
pub fn session_metadata(
    config_toml: &str,
    setup: &AnalysisSetup,
    live_analyses: bool,
    mode: &str,
    recording_id: String,
) -> BTreeMap<String, String> {
    let mut m = vehicle_metadata(&setup.vehicle);
    m.insert(RECORDING_ID.into(), recording_id);
    m.insert(LIVE_ANALYSES.into(), live_analyses.to_string());
    m.insert(
        ANALYSIS_SETUP.into(),
        serde_json::to_string(setup).unwrap_or_default(),
    );
    m.insert(SOFTWARE.into(), format!("roadlog {}", crate::VERSION));
    m.insert(HOST.into(), crate::os::host_name());
    m.insert(CONFIG.into(), config_toml.to_string());
    m.insert(MODE.into(), mode.into());
    m.insert(
        TIME_BASE.into(),
        "log_time = CLOCK_BOOTTIME + offset; offset from the system clock until GNSS is trusted; see /roadlog/clock".into(),
    );
    m
}
