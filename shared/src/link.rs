//! Service names, capacity settings and sequence tracking of the master <-> slave link. The
//! iceoryx2 quality of service both sides derive from [`LinkConfig`] is `hsc_ipc::qos`.

use serde::{Deserialize, Serialize};

/// Service carrying [`crate::messages::OperatorCommand`] (master -> slave).
pub const OPERATOR_COMMAND_SERVICE: &str = "hsc/operator_command";
/// Service carrying [`crate::messages::VehicleState`] (slave -> master).
pub const VEHICLE_STATE_SERVICE: &str = "hsc/vehicle_state";

/// Link capacity settings shared by both sides.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkConfig {
    /// Largest one-way delay (delay + jitter spread) the link supports, ms.
    pub max_delay_ms: f64,
    /// Multiplicative margin on delay x rate (>= 1).
    pub buffer_margin: f64,
    /// Additive slack, samples.
    pub buffer_slack: usize,
}

impl Default for LinkConfig {
    fn default() -> Self {
        Self {
            max_delay_ms: 1_000.0,
            buffer_margin: 1.5,
            buffer_slack: 4,
        }
    }
}

impl LinkConfig {
    /// Checks ranges; on failure returns `(field, message)` relative to `[link]`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !self.max_delay_ms.is_finite() || self.max_delay_ms < 0.0 || self.max_delay_ms > 60_000.0
        {
            return Err((
                "max_delay_ms",
                format!("must be in [0, 60000], got {}", self.max_delay_ms),
            ));
        }
        if !self.buffer_margin.is_finite() || !(1.0..=10.0).contains(&self.buffer_margin) {
            return Err((
                "buffer_margin",
                format!("must be in [1, 10], got {}", self.buffer_margin),
            ));
        }
        if self.buffer_slack > 10_000 {
            return Err((
                "buffer_slack",
                format!("must be <= 10000, got {}", self.buffer_slack),
            ));
        }
        Ok(())
    }
}

/// Tracks the sequence numbers of one sender: counts gaps (missing numbers) and restarts
/// (the sequence going back, as when a crashed peer is restarted and counts from 0 again).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SeqTracker {
    next: Option<u64>,
    gaps: u64,
    restarts: u64,
}

impl SeqTracker {
    /// Records an arriving sequence number.
    pub fn observe(&mut self, seq: u64) {
        match self.next {
            Some(next) if seq >= next => self.gaps += seq - next,
            Some(_) => self.restarts += 1,
            None => {}
        }
        self.next = Some(seq.saturating_add(1));
    }

    /// Missing sequence numbers so far.
    pub fn gaps(&self) -> u64 {
        self.gaps
    }

    /// Sequence restarts so far.
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seq_tracker_counts_gaps_and_restarts() {
        let mut t = SeqTracker::default();
        for s in [5, 6, 7, 9, 12] {
            t.observe(s);
        }
        assert_eq!(
            t.gaps(),
            1 + 2,
            "8, 10 and 11 are missing; a late start is not a gap"
        );
        t.observe(0);
        t.observe(1);
        assert_eq!(t.restarts(), 1);
        assert_eq!(t.gaps(), 3);
    }

    #[test]
    fn validate_names_the_field() {
        let c = LinkConfig {
            buffer_margin: 0.5,
            ..LinkConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().0, "buffer_margin");
        let c = LinkConfig {
            max_delay_ms: f64::NAN,
            ..LinkConfig::default()
        };
        assert_eq!(c.validate().unwrap_err().0, "max_delay_ms");
    }
}
