//! The replay check: the analysis messages recomputed from a recording against those the
//! daemon published live. Live and replay run the same code on the same stream, so on a whole
//! session they must be equal; damaged files, lost tails and partial sessions narrow what can
//! be compared, and the check says so.

use crate::core::analysis::Output;
use std::collections::BTreeMap;
use std::path::Path;

/// Comparison of the recomputed analysis messages with those recorded live.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayCheck {
    pub recorded: u64,
    pub recomputed: u64,
    pub differing: u64,
    pub first_difference: Option<String>,
    /// What was not compared, and why (the files are not a whole session, or it lost its
    /// tail): `None` when everything was compared.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
}

/// How much of the replay check the files allow.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckScope {
    /// A whole session, every file intact: every message compared.
    Whole,
    /// A whole session up to a lost tail: the recorded messages are compared, the messages
    /// recomputed past them are not (their live counterparts were lost).
    Prefix(String),
    /// Not comparable (why).
    None(String),
}

/// The scope the files' metadata allows (before reading them): one recording, splits 1..N.
pub fn session_scope(g: &super::recordings::Grouped) -> CheckScope {
    if g.recordings.len() > 1 {
        return CheckScope::None(format!(
            "the files are {} recordings; the live analyses started afresh in each",
            g.recordings.len()
        ));
    }
    // An import or an older file without a split number: nothing to say.
    let mut splits: Vec<u32> = g
        .recordings
        .iter()
        .flat_map(|r| r.splits.iter().copied())
        .filter(|&s| s > 0)
        .collect();
    splits.sort_unstable();
    if !splits.is_empty() && splits != (1..=splits.len() as u32).collect::<Vec<_>>() {
        return CheckScope::None(format!(
            "the files are splits {splits:?} of the session, not 1..{}: the live analyses' state at the first file's start is not in them",
            splits.len()
        ));
    }
    CheckScope::Whole
}

/// Compares the recomputed analysis messages with the recorded ones topic by topic, in
/// order, as they arrive: only the messages one side has and the other not yet are held (a
/// recorded message follows the input that made it by a few messages), so memory stays
/// small however long the recording.
#[derive(Default)]
pub struct Comparer {
    topics: BTreeMap<&'static str, TopicCompare>,
}

#[derive(Default)]
struct TopicCompare {
    recorded: std::collections::VecDeque<Output>,
    recomputed: std::collections::VecDeque<Output>,
    n_recorded: u64,
    n_recomputed: u64,
    differing: u64,
    first_differing: Option<u64>,
    compared: u64,
}

impl TopicCompare {
    fn settle(&mut self) {
        while !self.recorded.is_empty() && !self.recomputed.is_empty() {
            let (a, b) = (self.recorded.pop_front(), self.recomputed.pop_front());
            if a != b {
                self.differing += 1;
                self.first_differing.get_or_insert(self.compared);
            }
            self.compared += 1;
        }
    }
}

impl Comparer {
    pub fn recorded(&mut self, o: Output) {
        let t = self.topics.entry(o.topic()).or_default();
        t.n_recorded += 1;
        t.recorded.push_back(o);
        t.settle();
    }

    pub fn recomputed(&mut self, o: Output) {
        let t = self.topics.entry(o.topic()).or_default();
        t.n_recomputed += 1;
        t.recomputed.push_back(o);
        t.settle();
    }

    /// Whether the live session's final report is among the recorded messages.
    pub fn recorded_the_end(&self) -> bool {
        self.topics
            .get("/analysis/report")
            .is_some_and(|t| t.n_recorded > 0)
    }

    pub fn any_recorded(&self) -> bool {
        self.topics.values().any(|t| t.n_recorded > 0)
    }

    /// Totals over the topics; the first difference in `TOPICS` order. With a prefix scope,
    /// messages recomputed past the recorded ones are not differences.
    pub fn finish(self, scope: &CheckScope) -> ReplayCheck {
        let mut c = ReplayCheck::default();
        let mut not_compared = 0;
        for topic in crate::core::analysis::TOPICS {
            let Some(t) = self.topics.get(topic) else {
                continue;
            };
            c.recorded += t.n_recorded;
            c.recomputed += t.n_recomputed;
            let extra = t.n_recomputed.saturating_sub(t.n_recorded);
            let missing = t.n_recorded.saturating_sub(t.n_recomputed);
            let n_diff = t.differing
                + missing
                + match scope {
                    CheckScope::Prefix(_) => {
                        not_compared += extra;
                        0
                    }
                    _ => extra,
                };
            if n_diff > 0 && c.first_difference.is_none() {
                c.first_difference = Some(match t.first_differing {
                    Some(i) => format!("{topic} message {i} differs"),
                    None => format!(
                        "{topic}: {} recorded, {} recomputed",
                        t.n_recorded, t.n_recomputed
                    ),
                });
            }
            c.differing += n_diff;
        }
        if let CheckScope::Prefix(why) = scope {
            c.skipped = Some(format!(
                "{not_compared} recomputed messages past the recorded ones not compared: {why}"
            ));
        }
        c
    }
}

/// Narrow the replay check for a file that lost data: a lost tail of the last file leaves a
/// comparable prefix, anything else leaves nothing comparable.
pub fn narrow(scope: &mut CheckScope, file: &Path, tail_of_last: bool, what: &str) {
    let why = format!("{} is {what}", file.display());
    *scope = match std::mem::replace(scope, CheckScope::Whole) {
        CheckScope::None(w) => CheckScope::None(w),
        _ if !tail_of_last => {
            CheckScope::None(format!("{why}, and what it lost is not only its tail"))
        }
        CheckScope::Prefix(w) => CheckScope::Prefix(w),
        CheckScope::Whole => CheckScope::Prefix(format!("{why} (its tail was lost)")),
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::analysis::CoastState;

    fn state(s: &str) -> Output {
        Output::CoastState(CoastState {
            state: s.into(),
            since_s: None,
            v_start_kmh: None,
        })
    }

    #[test]
    fn comparer_finds_the_first_difference_in_order() {
        let mut c = Comparer::default();
        // Recorded and recomputed arrive interleaved, one side ahead of the other.
        c.recomputed(state("idle"));
        c.recomputed(state("in run"));
        c.recorded(state("idle"));
        c.recorded(state("idle"));
        c.recomputed(state("idle"));
        c.recorded(state("idle"));
        let k = c.finish(&CheckScope::Whole);
        assert_eq!((k.recorded, k.recomputed, k.differing), (3, 3, 1));
        assert_eq!(
            k.first_difference.as_deref(),
            Some("/analysis/coastdown/state message 1 differs")
        );
        let mut c = Comparer::default();
        c.recorded(state("idle"));
        c.recorded(state("idle"));
        c.recomputed(state("idle"));
        let k = c.finish(&CheckScope::Whole);
        assert_eq!(k.differing, 1);
        assert_eq!(
            k.first_difference.as_deref(),
            Some("/analysis/coastdown/state: 2 recorded, 1 recomputed")
        );
        let mut c = Comparer::default();
        c.recorded(state("idle"));
        c.recomputed(state("idle"));
        assert_eq!(c.finish(&CheckScope::Whole).differing, 0);
    }
}
