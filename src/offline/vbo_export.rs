//! `export --format vbo`: one recording as a Racelogic `.vbo` file — its fixes, their extra
//! channels (an imported `.vbo`'s, with the titles and units its metadata names) and its
//! decoded CAN signals held onto the fixes (each fix gets every signal's latest value at or
//! before its log time, with the DBC's unit when the recording names it). Nothing the
//! recording does not have is written (`core::decode::vbo_write`).
//!
//! The metadata is read from outside: entries that are not what roadlog writes (not JSON,
//! names that would split a column, units with line breaks, more than [`MAX_CHANNELS`]) are
//! not used, and the export says so.

use crate::core::decode::vbo::{self, NO_UNIT, VboChannel, VboColumn, VboWrite};
use crate::core::event::{CanSignals, GnssFix};
use crate::storage::metadata::{CAN_SIGNAL_UNITS, VBO_CHANNELS};
use std::collections::{BTreeMap, HashMap};

/// The most channels taken from a recording's metadata.
pub const MAX_CHANNELS: usize = 4096;
/// The longest title or unit taken from it.
const MAX_TEXT: usize = 128;

/// Fixes and the CAN signals held onto them, gathered in log-time order.
#[derive(Default)]
pub struct VboCollector {
    pub fixes: Vec<GnssFix>,
    /// (message, signal) → index into `latest` and `columns`.
    index: HashMap<(String, String), usize>,
    keys: Vec<(String, String)>,
    latest: Vec<Option<f64>>,
    /// Per signal, its held value at each fix.
    columns: Vec<Vec<Option<f64>>>,
}

impl VboCollector {
    pub fn fix(&mut self, f: GnssFix) {
        self.fixes.push(f);
        for (col, v) in self.columns.iter_mut().zip(&self.latest) {
            col.push(*v);
        }
    }

    pub fn signals(&mut self, s: &CanSignals) {
        for (name, v) in s.signals.iter() {
            let key = (s.message.to_string(), name.to_string());
            let i = match self.index.get(&key) {
                Some(i) => *i,
                None => {
                    let i = self.keys.len();
                    self.index.insert(key.clone(), i);
                    self.keys.push(key);
                    self.latest.push(None);
                    self.columns.push(vec![None; self.fixes.len()]);
                    i
                }
            };
            self.latest[i] = Some(*v);
        }
    }

    /// The file's text, with the channels and units `metadata` names; the warnings about
    /// metadata that could not be used.
    pub fn write(
        self,
        created_utc_ns: u64,
        metadata: &BTreeMap<String, String>,
    ) -> (String, Vec<String>) {
        let mut warnings = vec![];
        let extras = match metadata.get(VBO_CHANNELS).map(|t| checked_channels(t)) {
            Some(Ok(c)) => c,
            Some(Err(why)) => {
                warnings.push(format!(
                    "metadata {VBO_CHANNELS}: {why}; channels titled by name"
                ));
                vec![]
            }
            None => vec![],
        };
        let units = match metadata.get(CAN_SIGNAL_UNITS).map(|t| checked_units(t)) {
            Some(Ok(u)) => u,
            Some(Err(why)) => {
                warnings.push(format!(
                    "metadata {CAN_SIGNAL_UNITS}: {why}; CAN units left out"
                ));
                BTreeMap::new()
            }
            None => BTreeMap::new(),
        };
        let taken: Vec<String> = self
            .fixes
            .iter()
            .flat_map(|f| f.extra.keys().cloned())
            .chain(
                [
                    "sats", "time", "lat", "long", "velocity", "heading", "height",
                ]
                .map(String::from),
            )
            .chain(["vert-vel", "Longacc", "Latacc", "distance"].map(String::from))
            .collect();
        let names = column_names(&self.keys, &taken);
        let more = self
            .keys
            .iter()
            .zip(names)
            .zip(self.columns)
            .map(|(((m, s), column), values)| VboColumn {
                channel: VboChannel {
                    title: column.clone(),
                    column,
                    unit: units
                        .get(&format!("{m}.{s}"))
                        .cloned()
                        .unwrap_or_else(|| NO_UNIT.to_string()),
                },
                values,
            })
            .collect();
        let text = vbo::write_file(&VboWrite {
            fixes: &self.fixes,
            created_utc_ns,
            extras,
            more,
        });
        (text, warnings)
    }
}

/// A name one `.vbo` column can have: no white space or control characters.
fn token(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_whitespace() || c.is_control() {
                '_'
            } else {
                c
            }
        })
        .collect()
}

/// The CAN channels' column names: the signal's own name when no other signal or column
/// has it, else `Message_Signal`.
fn column_names(keys: &[(String, String)], taken: &[String]) -> Vec<String> {
    let clash = |n: &str| taken.iter().any(|t| t.eq_ignore_ascii_case(n));
    keys.iter()
        .map(|(m, s)| {
            let shared = keys.iter().filter(|(_, o)| o == s).count() > 1;
            if shared || clash(s) {
                token(&format!("{m}_{s}"))
            } else {
                token(s)
            }
        })
        .collect()
}

fn plain_text(s: &str) -> bool {
    s.len() <= MAX_TEXT && !s.chars().any(char::is_control)
}

/// The `vbo_channels` entry, if it is what roadlog writes.
fn checked_channels(text: &str) -> Result<Vec<VboChannel>, String> {
    let v: Vec<VboChannel> = serde_json::from_str(text).map_err(|e| format!("not JSON ({e})"))?;
    if v.len() > MAX_CHANNELS {
        return Err(format!("{} channels, more than {MAX_CHANNELS}", v.len()));
    }
    for c in &v {
        if c.column.is_empty() || c.column.len() > 64 || token(&c.column) != c.column {
            return Err(format!(
                "column name {:?} is not one word",
                c.column.chars().take(64).collect::<String>()
            ));
        }
        if !plain_text(&c.title) || !plain_text(&c.unit) || c.title.trim().is_empty() {
            return Err(format!(
                "the title or unit of {} is not one short line",
                c.column
            ));
        }
    }
    Ok(v)
}

/// The `can_signal_units` entry, if it is what roadlog writes.
fn checked_units(text: &str) -> Result<BTreeMap<String, String>, String> {
    let v: BTreeMap<String, String> =
        serde_json::from_str(text).map_err(|e| format!("not JSON ({e})"))?;
    if v.len() > MAX_CHANNELS * 16 {
        return Err(format!(
            "{} units, more than {}",
            v.len(),
            MAX_CHANNELS * 16
        ));
    }
    if let Some((k, _)) = v
        .iter()
        .find(|(k, u)| !plain_text(k) || !plain_text(u) || u.is_empty())
    {
        return Err(format!(
            "the unit of {:?} is not one short line",
            k.chars().take(64).collect::<String>()
        ));
    }
    Ok(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn signals_are_named_alone_unless_two_share_a_name() {
        let keys = [
            ("Dyno".to_string(), "Torque".to_string()),
            ("Engine".to_string(), "Torque".to_string()),
            ("Engine".to_string(), "Speed rpm".to_string()),
            ("Engine".to_string(), "heading".to_string()),
        ];
        let names = column_names(&keys, &["heading".to_string()]);
        assert_eq!(
            names,
            [
                "Dyno_Torque",
                "Engine_Torque",
                "Speed_rpm",
                "Engine_heading"
            ]
        );
    }

    #[test]
    fn metadata_that_is_not_roadlogs_is_refused() {
        assert!(checked_channels("[{\"column\":\"a b\",\"title\":\"t\",\"unit\":\"u\"}]").is_err());
        assert!(
            checked_channels("[{\"column\":\"a\",\"title\":\"t\\r\\n[data]\",\"unit\":\"u\"}]")
                .is_err()
        );
        assert!(checked_channels("{").is_err());
        let ok = checked_channels("[{\"column\":\"Gear\",\"title\":\"Gear\",\"unit\":\"(null)\"}]")
            .unwrap();
        assert_eq!(ok[0].column, "Gear");
        assert!(checked_units("{\"A.b\":\"N\\nm\"}").is_err());
        assert_eq!(checked_units("{\"A.b\":\"Nm\"}").unwrap()["A.b"], "Nm");
    }
}
