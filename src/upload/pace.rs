//! The upload rate limit (`[upload] max_kbps`), shared by every transfer of one uploader.
//! object_store sends a request's body at once, so the limit is kept on average, request by
//! request: a request of `n` bytes starts no earlier than `n / rate` after the previous one
//! was allowed to start. With parts of a few MiB this keeps a slow LTE link usable for the
//! MQTT summaries.

use std::sync::Mutex;
use std::time::{Duration, Instant};

pub struct Pace {
    bytes_per_s: Option<f64>,
    next_free: Mutex<Option<Instant>>,
}

impl Pace {
    /// A limit of `kbps` kbit/s (`0`: none).
    pub fn new(kbps: u32) -> Self {
        Self {
            bytes_per_s: (kbps > 0).then(|| kbps as f64 * 1000.0 / 8.0),
            next_free: Mutex::new(None),
        }
    }

    /// How long a request of `bytes` must wait before it starts, counted from `now`; books
    /// its share of the link.
    pub fn book(&self, bytes: u64, now: Instant) -> Duration {
        let Some(rate) = self.bytes_per_s else {
            return Duration::ZERO;
        };
        let mut next = self.next_free.lock().unwrap_or_else(|p| p.into_inner());
        let start = match *next {
            Some(t) if t > now => t,
            _ => now,
        };
        *next = Some(start + Duration::from_secs_f64(bytes as f64 / rate));
        start - now
    }

    /// Wait for a request of `bytes`.
    pub async fn wait(&self, bytes: u64) {
        let d = self.book(bytes, Instant::now());
        if !d.is_zero() {
            tokio::time::sleep(d).await;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_spaced_by_their_size_over_the_rate() {
        let p = Pace::new(1000); // 125 000 bytes/s
        let t0 = Instant::now();
        assert_eq!(p.book(125_000, t0), Duration::ZERO);
        assert_eq!(p.book(125_000, t0), Duration::from_secs(1));
        assert_eq!(p.book(62_500, t0), Duration::from_secs(2));
        // An idle link does not bank credit.
        let later = t0 + Duration::from_secs(10);
        assert_eq!(p.book(1, later), Duration::ZERO);
        assert_eq!(Pace::new(0).book(u64::MAX, t0), Duration::ZERO);
    }
}
