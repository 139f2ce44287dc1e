//! Records that contradict each other: a channel or schema id defined twice with different
//! content (the specification makes ids unique in a file), or a channel whose definition in
//! the data differs from the summary's. Such a file is damaged: the first definition stays,
//! the conflict is reported with its byte offset, and the messages that follow on that
//! channel id are skipped and counted — never given another definition's topic.

use super::{Channel, McapFile, report::Conflict};
use std::io::{Read, Seek};

/// Which id conflicted.
pub(super) enum Conflicted {
    Schema(u16),
    Channel(u16),
}

/// Whether two definitions of a channel say the same thing.
fn same(a: &Channel, a_schema: u16, b: &Channel, b_schema: u16) -> bool {
    a.topic == b.topic
        && a.message_encoding == b.message_encoding
        && a.metadata == b.metadata
        && a_schema == b_schema
}

impl<R: Read + Seek> McapFile<R> {
    /// Why the channel record `c` (schema id `sid`) conflicts with what is known, if it does.
    pub(super) fn channel_conflict(&self, c: &Channel, sid: u16) -> Option<String> {
        if self.conflicted_channels.contains_key(&c.id) {
            return None; // already reported; its messages are skipped
        }
        if sid != 0 && self.report.conflicts.iter().any(|k| k.schema == Some(sid)) {
            return Some(format!(
                "channel {} (`{}`) uses schema {sid}, which was redefined differently",
                c.id, c.topic
            ));
        }
        let known = self
            .channels
            .get(&c.id)
            .map(|k| (&**k, self.channel_sids.get(&c.id).copied().unwrap_or(0)));
        let summary = self
            .summary_channels
            .get(&c.id)
            .map(|k| (k, self.summary_schema_ids.get(&c.id).copied().unwrap_or(0)));
        for (k, ksid) in known.into_iter().chain(summary) {
            if !same(k, ksid, c, sid) {
                return Some(format!(
                    "channel {} redefined differently (`{}` → `{}`)",
                    c.id, k.topic, c.topic
                ));
            }
        }
        None
    }

    /// Record a conflict at the current record.
    pub(super) fn conflict(&mut self, id: Conflicted, what: String) {
        let (schema, channel) = match id {
            Conflicted::Schema(s) => (Some(s), None),
            Conflicted::Channel(c) => (None, Some(c)),
        };
        tracing::debug!("{}: {what} at byte {}", self.path.display(), self.record_at);
        if let Some(c) = channel {
            self.conflicted_channels
                .insert(c, self.report.conflicts.len());
        }
        self.report.conflicts.push(Conflict {
            at: self.record_at,
            what,
            schema,
            channel,
            skipped: 0,
        });
    }
}
