//! The recordings among the files a command is given. Files are grouped by their identity
//! (`storage::identity`), never by name, path or session number: two different recordings
//! that share a file name stay two, a file given twice (the same identity and split, or the
//! same bytes) is read once with a note. Each recording's files are in recording order (by
//! their first message, then split), and the recordings in the order they began.

use crate::storage::identity::{self, Identity};
use crate::storage::metadata;
use crate::storage::read::{McapFile, Opener, read_metadata_with};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The files of one recording, in recording order.
#[derive(Debug, Clone)]
pub struct RecordingFiles {
    pub id: String,
    /// The vehicle the files name (`vehicle_id` of the recorded config, else the host).
    pub vehicle: Option<String>,
    pub files: Vec<PathBuf>,
    /// Each file's split number (0: not recorded), as `files`.
    pub splits: Vec<u32>,
    /// The recorded analysis setup's text, if any (to see recordings made differently).
    setup_text: Option<String>,
}

/// The recordings of some files, and a note for each file left out as a repeat or each id
/// that was refused.
#[derive(Debug, Default)]
pub struct Grouped {
    pub recordings: Vec<RecordingFiles>,
    pub notes: Vec<String>,
}

impl Grouped {
    /// Every file, recording after recording.
    pub fn files(&self) -> Vec<PathBuf> {
        self.recordings
            .iter()
            .flat_map(|r| r.files.iter().cloned())
            .collect()
    }

    /// A note when the recordings were recorded with different analysis setups (the first
    /// one's is used for all).
    pub fn setup_note(&self) -> Option<String> {
        let texts: BTreeSet<&str> = self
            .recordings
            .iter()
            .filter_map(|r| r.setup_text.as_deref())
            .collect();
        (texts.len() > 1).then(|| {
            format!(
                "the {} recordings were made with {} different analysis setups; the first one's is used for all (give --config or --vehicle to choose)",
                self.recordings.len(),
                texts.len()
            )
        })
    }
}

/// The vehicle a session record names: the recorded config's `[upload]` or `[mqtt]`
/// `vehicle_id`, else the host name.
pub fn vehicle_named(m: &BTreeMap<String, String>) -> Option<String> {
    m.get(metadata::CONFIG)
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| {
            ["upload", "mqtt"]
                .iter()
                .find_map(|s| t.get(*s)?.get("vehicle_id")?.as_str().map(str::to_string))
        })
        .or_else(|| m.get(metadata::HOST).cloned())
}

/// The identity of one file. A remote object without an id, whose bytes are not hashed
/// here, is named by its URL, which is unique where it lives; a local file that cannot be
/// read is an error.
fn identity_of(
    f: &Path,
    m: &BTreeMap<String, String>,
) -> anyhow::Result<(Identity, Option<String>)> {
    if !crate::storage::read::source::is_remote(f) {
        return identity::of_file(f, m)
            .map_err(|e| anyhow::anyhow!("{}: cannot read ({e})", f.display()));
    }
    Ok(match identity::recorded(m) {
        Ok(who) => (who, None),
        Err(refused) => {
            let url = f.display().to_string();
            let who = Identity {
                id: format!("path-{}", identity::derived_id(&[url.as_bytes()])),
                split: identity::split_of(m),
                from_content: true,
            };
            (who, refused)
        }
    })
}

/// What one file is: its identity, its first message's time and what its session record
/// names.
#[derive(Debug, Clone)]
pub struct FileKey {
    pub path: PathBuf,
    pub who: Identity,
    first_log: u64,
    vehicle: Option<String>,
    setup_text: Option<String>,
}

/// The [`FileKey`] of `f` (its session record and first message are read), and a note when
/// its recorded id was refused.
pub fn key_of(f: &Path, opener: &Opener) -> anyhow::Result<(FileKey, Option<String>)> {
    let m = read_metadata_with(f, opener).unwrap_or_default();
    let (who, refused) = identity_of(f, &m)?;
    let first_log = McapFile::open_with(f, opener)?
        .next_message()
        .map_or(u64::MAX, |m| m.log_time);
    let key = FileKey {
        path: f.to_path_buf(),
        who,
        first_log,
        vehicle: vehicle_named(&m),
        setup_text: m.get(metadata::ANALYSIS_SETUP).cloned(),
    };
    Ok((key, refused.map(|why| format!("{}: {why}", f.display()))))
}

/// Group `files` into recordings.
pub fn group(files: &[PathBuf]) -> anyhow::Result<Grouped> {
    group_with(files, &Opener::local())
}

/// [`group`] of paths `opener` opens (local files or objects).
pub fn group_with(files: &[PathBuf], opener: &Opener) -> anyhow::Result<Grouped> {
    let mut keys = vec![];
    for f in files {
        keys.push(key_of(f, opener)?);
    }
    Ok(group_keys(keys))
}

/// Group files already read ([`key_of`], in the order given) into recordings.
pub fn group_keys(keys: Vec<(FileKey, Option<String>)>) -> Grouped {
    let mut notes = vec![];
    let mut seen = BTreeSet::new();
    let mut kept = vec![];
    for (k, refused) in keys {
        notes.extend(refused);
        // A file given twice has the same identity and split: for an older file the
        // identity is its content, so the same bytes under two names are one file too.
        if !seen.insert((k.who.id.clone(), k.who.split)) {
            notes.push(format!(
                "{}: the same recording given twice; read once",
                k.path.display()
            ));
            continue;
        }
        kept.push(k);
    }
    kept.sort_by(|a, b| {
        (a.first_log, a.who.split, &a.path).cmp(&(b.first_log, b.who.split, &b.path))
    });
    let mut recordings: Vec<RecordingFiles> = vec![];
    let mut by_id: BTreeMap<String, usize> = BTreeMap::new();
    for k in kept {
        match by_id.get(&k.who.id) {
            Some(&i) => {
                recordings[i].files.push(k.path);
                recordings[i].splits.push(k.who.split);
            }
            None => {
                by_id.insert(k.who.id.clone(), recordings.len());
                recordings.push(RecordingFiles {
                    id: k.who.id,
                    vehicle: k.vehicle,
                    files: vec![k.path],
                    splits: vec![k.who.split],
                    setup_text: k.setup_text,
                });
            }
        }
    }
    Grouped { recordings, notes }
}

/// The `.mcap` entries of `dir`, sorted, and of its sub-folders when `recursive`. An entry's
/// own type is used: a symbolic link to a folder is not followed (no loops), and a FIFO or
/// device named `.mcap` is kept, to be refused with one line of its own by the reader.
pub fn mcap_files_in(dir: &Path, recursive: bool) -> std::io::Result<Vec<PathBuf>> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)?
        .flatten()
        .map(|e| (e.path(), e.file_type().is_ok_and(|t| t.is_dir())))
        .collect();
    entries.sort();
    let mut out = vec![];
    for (p, is_dir) in entries {
        if is_dir {
            if recursive {
                out.extend(mcap_files_in(&p, true)?);
            }
        } else if p.extension().is_some_and(|e| e == "mcap") {
            out.push(p);
        }
    }
    Ok(out)
}

/// The files given, with every folder among them replaced by the `.mcap` files in it (not
/// recursively, sorted by name). A folder without any is an error that says so.
pub fn expand_folders(given: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = vec![];
    for g in given {
        if !g.is_dir() {
            out.push(g.clone());
            continue;
        }
        let found = mcap_files_in(g, false)
            .map_err(|e| anyhow::anyhow!("{}: cannot list the folder ({e})", g.display()))?;
        if found.is_empty() {
            anyhow::bail!(
                "{}: the folder holds no .mcap file (give recordings or a folder of them)",
                g.display()
            );
        }
        out.extend(found);
    }
    Ok(out)
}

/// A note for each two recordings of one vehicle whose messages overlap in time (two boxes
/// on one vehicle, or a clock set wrong): they are analysed as two recordings, not merged.
pub fn overlaps(
    recordings: &[super::spans::RecordingSpan],
    spans: &[super::spans::FileSpan],
) -> Vec<String> {
    let range = |r: &super::spans::RecordingSpan| {
        let s = &spans[r.files.clone()];
        let first = s.iter().filter_map(|f| f.first_log_ns).min()?;
        let last = s.iter().filter_map(|f| f.last_log_ns).max()?;
        Some((first, last))
    };
    let mut notes = vec![];
    for (i, a) in recordings.iter().enumerate() {
        for b in &recordings[i + 1..] {
            let (Some(va), Some(vb)) = (&a.vehicle, &b.vehicle) else {
                continue;
            };
            if va != vb {
                continue;
            }
            let (Some((a0, a1)), Some((b0, b1))) = (range(a), range(b)) else {
                continue;
            };
            let overlap = a1.min(b1).saturating_sub(a0.max(b0));
            if a0.max(b0) <= a1.min(b1) {
                let name = |r: &super::spans::RecordingSpan| {
                    spans[r.files.start].path.display().to_string()
                };
                notes.push(format!(
                    "recordings {} ({}) and {} ({}) of vehicle {:?} overlap in time by {:.1} min: analysed as two recordings, not merged",
                    a.id,
                    name(a),
                    b.id,
                    name(b),
                    va.chars().take(64).collect::<String>(),
                    overlap as f64 / 60e9
                ));
            }
        }
    }
    notes
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(path: &str, id: &str, split: u32, first_log: u64) -> (FileKey, Option<String>) {
        let who = Identity {
            id: id.into(),
            split,
            from_content: false,
        };
        let k = FileKey {
            path: path.into(),
            who,
            first_log,
            vehicle: None,
            setup_text: None,
        };
        (k, None)
    }

    #[test]
    fn files_are_grouped_by_identity_never_by_name() {
        let g = group_keys(vec![
            key("dayB/demo-s0001-001.mcap", "b", 1, 200),
            key("dayA/demo-s0001-002.mcap", "a", 2, 150),
            key("dayA/demo-s0001-001.mcap", "a", 1, 100),
            key("copy/demo-s0001-001.mcap", "a", 1, 100),
            key("wiped/demo-s0001-001.mcap", "c", 1, 120),
        ]);
        let ids: Vec<&str> = g.recordings.iter().map(|r| r.id.as_str()).collect();
        assert_eq!(ids, ["a", "c", "b"], "in the order they began");
        assert_eq!(
            g.recordings[0].files,
            [
                PathBuf::from("dayA/demo-s0001-001.mcap"),
                PathBuf::from("dayA/demo-s0001-002.mcap")
            ]
        );
        assert_eq!(g.notes.len(), 1, "{:?}", g.notes);
        assert!(g.notes[0].starts_with("copy/"), "{:?}", g.notes);
    }
}
