//! Keeps `log_time` non-decreasing per channel, for every sink that hands messages on (the
//! MCAP recorder, the live server).
//!
//! The time base moves `log_time` when it changes its anchor (the first GNSS anchor moves it
//! back by the receiver's latency, typically 10–50 ms; a wrong system clock at boot moves it
//! by minutes). A reader that sorts or plots by `log_time` must never see a channel step back:
//! small backward steps are clamped to the channel's last time and counted; after a large one
//! ([`MAX_CLAMP_NS`]) the sink starts afresh ([`LogOrder::restart`]: the recorder opens a new
//! file, the live server a new epoch) rather than freezing a channel's time for minutes.

use std::collections::HashMap;
use std::hash::Hash;

/// A backward step of the time base larger than this restarts the order instead of clamping.
pub const MAX_CLAMP_NS: i64 = 1_000_000_000;

/// The last `log_time` handed on per channel.
#[derive(Debug)]
pub struct LogOrder<K> {
    /// foldhash, not SipHash: this lookup runs for every message recorded or served, and
    /// SipHash's was 3.4 % of the daemon thread at 8 000 CAN frames/s (perf, issue 18). The
    /// keys are our own channel ids, not input an attacker chooses.
    last: HashMap<K, u64, foldhash::fast::FixedState>,
    clamped: u64,
}

impl<K: Hash + Eq> Default for LogOrder<K> {
    fn default() -> Self {
        Self {
            last: HashMap::default(),
            clamped: 0,
        }
    }
}

impl<K: Hash + Eq> LogOrder<K> {
    /// The `log_time` to hand on for a message of `channel` stamped `log_time_ns`: never
    /// before the channel's previous one.
    pub fn stamp(&mut self, channel: K, log_time_ns: u64) -> u64 {
        let last = self.last.entry(channel).or_insert(0);
        if log_time_ns < *last {
            self.clamped += 1;
        } else {
            *last = log_time_ns;
        }
        *last
    }

    /// Forget every channel's last time (after a large backward step of the time base).
    pub fn restart(&mut self) {
        self.last.clear();
    }

    /// Messages whose `log_time` was moved forward so far.
    pub fn clamped(&self) -> u64 {
        self.clamped
    }
}

/// Whether a change of the time base by `offset_change_ns` is too large to clamp.
pub fn is_large_step_back(offset_change_ns: i64) -> bool {
    offset_change_ns < -MAX_CLAMP_NS
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_channel_is_kept_in_order_on_its_own() {
        let mut o = LogOrder::default();
        assert_eq!(o.stamp("a", 100), 100);
        assert_eq!(o.stamp("b", 50), 50, "another channel has its own order");
        assert_eq!(o.stamp("a", 90), 100, "clamped");
        assert_eq!(o.stamp("a", 120), 120);
        assert_eq!(o.clamped(), 1);
        o.restart();
        assert_eq!(o.stamp("a", 10), 10, "a restart forgets the old times");
        assert!(is_large_step_back(-MAX_CLAMP_NS - 1));
        assert!(!is_large_step_back(-MAX_CLAMP_NS));
    }
}
