//! What a damage-tolerant read met: the damaged regions it skipped (each one line for the
//! user), whether the file was finished, and counts.

/// A region of the file that could not be read and was skipped.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// First byte of the region.
    pub offset: u64,
    /// One past its last byte.
    pub end: u64,
    /// The chunks (1-based, in file order) lost in the region, when known (the region is
    /// one chunk, or the summary's chunk index names those it covers).
    pub chunks: Option<(u64, u64)>,
    /// Chunks before the region.
    pub after_chunk: u64,
    pub reason: String,
}

impl std::fmt::Display for Damage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let at = match self.chunks {
            Some((a, b)) if a == b => format!("chunk {a}"),
            Some((a, b)) => format!("chunks {a}-{b}"),
            None => format!("after chunk {}", self.after_chunk),
        };
        write!(
            f,
            "damaged from byte {} ({at}): {}; skipped {} bytes",
            self.offset,
            self.reason,
            self.end - self.offset
        )
    }
}

/// Records that contradict each other (see `read::conflict`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Conflict {
    /// Where the conflicting record is (its chunk's start, when inside a chunk).
    pub at: u64,
    pub what: String,
    pub schema: Option<u16>,
    pub channel: Option<u16>,
    /// Messages on the channel after the conflict, skipped.
    pub skipped: u64,
}

impl std::fmt::Display for Conflict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "conflicting records at byte {}: {}", self.at, self.what)?;
        if self.channel.is_some() {
            write!(
                f,
                "; its {} later message(s) skipped (the first definition is kept, no message is relabelled)",
                self.skipped
            )?;
        }
        Ok(())
    }
}

/// What a read met: damage, completeness and counts.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    pub damage: Vec<Damage>,
    /// Footer and closing magic present (the writer finished the file).
    pub has_footer: bool,
    /// The data section ended with its Data End record.
    pub data_end: bool,
    pub chunks_read: u64,
    pub messages: u64,
    /// Messages whose channel was defined only in a lost chunk (and not in the summary).
    pub orphan_messages: u64,
    /// Channels taken from the summary because the chunk defining them was lost.
    pub channels_from_summary: u64,
    /// Where a chunk still carrying the `mcap` writer's placeholder length (`u64::MAX`)
    /// starts: the chunk that was being written when the file was cut (a crash, a full disk).
    pub unfinished_chunk_at: Option<u64>,
    /// Why the summary section was not used (the file was then read linearly).
    pub summary_problem: Option<String>,
    /// Channel or schema ids defined twice with different content.
    pub conflicts: Vec<Conflict>,
    /// Of `orphan_messages`, those met while no chunk had been lost: their channel is
    /// defined nowhere in the file.
    pub undefined_messages: u64,
    /// The first of those: (channel id, byte offset of its record or chunk).
    pub first_undefined: Option<(u16, u64)>,
}

impl ReadReport {
    /// Whether anything that was in the file could not be read.
    pub fn lossy(&self) -> bool {
        !self.damage.is_empty()
            || self.orphan_messages > 0
            || self.summary_problem.is_some()
            || !self.conflicts.is_empty()
    }

    /// One line per problem, for warnings.
    pub fn problems(&self) -> Vec<String> {
        let mut v: Vec<String> = vec![];
        if let Some(why) = &self.summary_problem {
            v.push(format!(
                "summary not used: {why}; the file was read linearly"
            ));
        }
        v.extend(self.damage.iter().map(|d| d.to_string()));
        v.extend(self.conflicts.iter().map(|c| c.to_string()));
        if let Some((cid, at)) = self.first_undefined {
            v.push(format!(
                "{} messages skipped: their channel is defined nowhere in the file (channel {cid}, first at byte {at})",
                self.undefined_messages
            ));
        }
        let lost = self.orphan_messages - self.undefined_messages;
        if lost > 0 {
            v.push(format!(
                "{lost} messages skipped: their channel was defined in a lost chunk"
            ));
        }
        v
    }
}

impl ReadReport {
    /// Whether all that was lost is the chunk the writer had in progress when the file was
    /// cut: its compressed stream was never finished, so no reader can use those bytes.
    pub fn only_the_unfinished_chunk(&self) -> bool {
        self.orphan_messages == 0
            && self.conflicts.is_empty()
            && self.summary_problem.is_none()
            && matches!(self.damage.as_slice(), [d] if Some(d.offset) == self.unfinished_chunk_at)
    }

    /// Whether every damaged region runs to the end of the data (a cut tail, as a crash
    /// leaves): what was kept is then a complete prefix of the recording.
    pub fn damage_only_at_tail(&self, data_end: u64) -> bool {
        self.orphan_messages == 0
            && self.conflicts.is_empty()
            && match self.damage.as_slice() {
                [] => true,
                [d] => d.end >= data_end,
                _ => false,
            }
    }
}
