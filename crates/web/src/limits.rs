//! Per-connection limits: token buckets for each kind of message, and the server's caps.

use std::time::Instant;

use serde::Serialize;

/// The limits a server holds every connection to (sent in `welcome`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Limits {
    /// Commands and calibration messages per second (sustained; the burst is the same number).
    pub commands_per_s: f64,
    /// Head poses per second (headsets render at up to 120 Hz).
    pub head_per_s: f64,
    /// Other messages (hello, ping) per second.
    pub other_per_s: f64,
    /// Largest message (bytes).
    pub max_message_bytes: usize,
    /// Connections served at once (more are answered 503).
    pub max_connections: usize,
    /// State snapshots per second sent to each page.
    pub state_hz: f64,
    /// A connection that has not said `hello` within this time (s) is closed.
    pub hello_timeout_s: f64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            commands_per_s: 10.0,
            head_per_s: 150.0,
            other_per_s: 20.0,
            max_message_bytes: crate::protocol::MAX_MESSAGE_BYTES,
            max_connections: 32,
            state_hz: 30.0,
            hello_timeout_s: 5.0,
        }
    }
}

/// A token bucket: `rate` tokens per second up to `burst`; each allowed event takes one.
#[derive(Debug, Clone)]
pub struct TokenBucket {
    rate: f64,
    burst: f64,
    tokens: f64,
    last: Instant,
}

impl TokenBucket {
    /// A full bucket.
    pub fn new(rate: f64, burst: f64, now: Instant) -> TokenBucket {
        TokenBucket { rate, burst, tokens: burst, last: now }
    }

    /// Whether an event at `now` is within the limit (and takes a token if so).
    pub fn allow(&mut self, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.last = self.last.max(now);
        self.tokens = (self.tokens + dt * self.rate).min(self.burst);
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use std::time::Duration;

    use super::*;

    #[test]
    fn bucket_allows_the_burst_then_the_rate() {
        let t0 = Instant::now();
        let mut b = TokenBucket::new(10.0, 5.0, t0);
        assert_eq!((0..20).filter(|_| b.allow(t0)).count(), 5);
        // One second later: ten more tokens, capped at the burst of five.
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!((0..20).filter(|_| b.allow(t1)).count(), 5);
        // Events spread at the rate all pass: 10 Hz for 3 s.
        let mut allowed = 0;
        for k in 1..=30 {
            allowed += b.allow(t1 + Duration::from_millis(100 * k)) as usize;
        }
        assert_eq!(allowed, 30);
        // A clock that goes backwards adds nothing.
        let mut c = TokenBucket::new(10.0, 1.0, t1);
        assert!(c.allow(t1));
        assert!(!c.allow(t0));
    }
}
