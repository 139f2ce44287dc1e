//! What `roadlog inspect FILE` shows of one MCAP file: channels, schemas, message counts,
//! time range, gaps longer than twice a channel's nominal period, the recording it belongs
//! to, and whether the file is unfinished or damaged.

use crate::storage::read::McapFile;
use std::collections::BTreeMap;

mod timing;

#[derive(Debug, Default, serde::Serialize)]
pub struct ChannelInfo {
    pub topic: String,
    pub schema: String,
    pub schema_encoding: String,
    pub message_encoding: String,
    pub messages: u64,
    /// Log times, ns since the Unix epoch (above 2^53: JavaScript reads these inexactly) and
    /// the same as UTC text with all nine decimals.
    pub first_ns: u64,
    pub last_ns: u64,
    pub first_utc: String,
    pub last_utc: String,
    /// Whether the channel comes at a steady rate (most intervals within ±50 % of the
    /// median): only then are its nominal period, rate and gaps meaningful. Event channels
    /// (coast-down runs, notices) are not periodic and have no gaps.
    pub periodic: bool,
    /// Seconds per message at the channel's typical rate (1 / the median count of messages
    /// in the seconds it has any).
    pub nominal_period_s: Option<f64>,
    /// Messages per second over the channel's span (several messages may share a log time).
    pub rate_hz: Option<f64>,
    pub gaps: u64,
    pub longest_gap_s: f64,
    #[serde(skip)]
    times: timing::TimeStats,
}

#[derive(Debug, Default, serde::Serialize)]
pub struct FileInfo {
    pub file: String,
    pub finished: bool,
    pub problem: Option<String>,
    /// Regions that could not be read and were skipped, one line each.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub damaged: Vec<String>,
    pub messages: u64,
    pub start_ns: Option<u64>,
    pub end_ns: Option<u64>,
    /// `start_ns` and `end_ns` as UTC text (nine decimals).
    pub start_utc: Option<String>,
    pub end_utc: Option<String>,
    /// Which recording the file belongs to (`storage::identity`).
    pub recording: Option<RecordingInfo>,
    pub channels: Vec<ChannelInfo>,
}

/// The file's identity, and the session record's names for it.
#[derive(Debug, Default, serde::Serialize)]
pub struct RecordingInfo {
    pub id: String,
    /// 0: not recorded.
    pub split: u32,
    /// The id was derived from the file's content (the file records none, or an invalid one).
    pub from_content: bool,
    pub session: Option<String>,
    pub host: Option<String>,
    /// Why a recorded id was refused.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
}

fn recording_info(path: &std::path::Path) -> Option<RecordingInfo> {
    use crate::storage::metadata;
    let meta = crate::storage::read::read_metadata(path).unwrap_or_default();
    let (who, refused) = crate::storage::identity::of_file(path, &meta).ok()?;
    Some(RecordingInfo {
        id: who.id,
        split: who.split,
        from_content: who.from_content,
        session: meta.get(metadata::SESSION).cloned(),
        host: meta.get(metadata::HOST).cloned(),
        refused,
    })
}

pub fn inspect(path: &std::path::Path) -> anyhow::Result<FileInfo> {
    let mut reader = McapFile::open(path)?;
    let mut info = FileInfo {
        file: path.display().to_string(),
        ..Default::default()
    };
    let mut chans: BTreeMap<String, ChannelInfo> = BTreeMap::new();
    for m in reader.by_ref() {
        let c = chans
            .entry(m.channel.topic.clone())
            .or_insert_with(|| ChannelInfo {
                topic: m.channel.topic.clone(),
                schema: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.name.clone())
                    .unwrap_or_default(),
                schema_encoding: m
                    .channel
                    .schema
                    .as_ref()
                    .map(|s| s.encoding.clone())
                    .unwrap_or_default(),
                message_encoding: m.channel.message_encoding.clone(),
                first_ns: m.log_time,
                ..Default::default()
            });
        c.messages += 1;
        c.last_ns = c.last_ns.max(m.log_time);
        c.times.add(m.log_time);
        info.messages += 1;
        info.start_ns = Some(info.start_ns.map_or(m.log_time, |s| s.min(m.log_time)));
        info.end_ns = Some(info.end_ns.map_or(m.log_time, |s| s.max(m.log_time)));
    }
    info.damaged = reader.report.problems();
    info.finished = reader.report.has_footer && info.damaged.is_empty();
    if !info.damaged.is_empty() {
        info.problem = Some(format!("{} damaged region(s) skipped", info.damaged.len()));
    } else if !reader.report.has_footer {
        info.problem = Some("no footer: the writer did not finish this file".into());
    }
    for (_, mut c) in chans {
        let t = std::mem::take(&mut c.times).finish();
        (c.periodic, c.nominal_period_s, c.rate_hz) = (t.periodic, t.nominal_period_s, t.rate_hz);
        (c.gaps, c.longest_gap_s) = (t.gaps, t.longest_gap_s);
        c.first_utc = utc_ns(c.first_ns);
        c.last_utc = utc_ns(c.last_ns);
        info.channels.push(c);
    }
    info.start_utc = info.start_ns.map(utc_ns);
    info.end_utc = info.end_ns.map(utc_ns);
    info.recording = recording_info(path);
    Ok(info)
}

/// UTC text of ns since the Unix epoch, with all nine decimals.
fn utc_ns(ns: u64) -> String {
    let s = ns / 1_000_000_000;
    let (days, rem) = (s / 86_400, s % 86_400);
    let (y, m, d) = crate::core::time::civil_from_days(days as i64);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:09}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60,
        ns % 1_000_000_000
    )
}

/// UTC text of ns since the Unix epoch, to the millisecond.
pub fn fmt_time(ns: u64) -> String {
    let s = ns / 1_000_000_000;
    let (days, rem) = (s / 86_400, s % 86_400);
    let (y, m, d) = crate::core::time::civil_from_days(days as i64);
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}.{:03}Z",
        rem / 3600,
        (rem / 60) % 60,
        rem % 60,
        (ns % 1_000_000_000) / 1_000_000
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn civil_time() {
        assert_eq!(super::fmt_time(0), "1970-01-01T00:00:00.000Z");
        assert_eq!(
            super::fmt_time(1_765_000_000_123_000_000),
            "2025-12-06T05:46:40.123Z"
        );
    }
}
