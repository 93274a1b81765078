//! Service names and quality of service of the master <-> slave link. Both sides call
//! [`link_qos`] with the same [`LinkConfig`] and rate, so they always request identical QoS
//! (iceoryx2 refuses to open a service with incompatible settings).
//!
//! Sizing: a receiver holds samples in its [`crate::delay_line::DelayLine`] for up to the largest
//! delay the link supports, so the number of samples it may borrow is
//! `ceil(max_delay_s x rate_hz x margin) + slack`; the subscriber queue gets the same size so a
//! receiver that stalls for the same time still loses nothing. `max_delay_ms` is fixed per link
//! (not per run) so that a master started with `--delay-ms 0` and a slave started with
//! `--delay-ms 300` still agree on the service.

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

/// The QoS of one link service (identical on both sides).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct LinkQos {
    /// Samples a subscriber may hold at once (the receiver's delay-line capacity + 1 in flight).
    pub subscriber_max_borrowed_samples: usize,
    /// Subscriber queue length.
    pub subscriber_max_buffer_size: usize,
    /// Samples delivered to late joiners (0: a restarted peer never sees stale history).
    pub history_size: usize,
    /// Publishers (a restarted peer can connect before the dead one is cleaned up).
    pub max_publishers: usize,
    /// Subscribers (the peer, a restarted peer, monitors such as recorders and test probes).
    pub max_subscribers: usize,
    /// Nodes (live peers, monitors, dead nodes awaiting cleanup).
    pub max_nodes: usize,
    /// Samples a publisher may loan at once.
    pub publisher_max_loaned_samples: usize,
    /// When a subscriber queue is full, the oldest queued sample is overwritten (the receiver
    /// sees a sequence gap and counts it as lost) instead of blocking the sender.
    pub enable_safe_overflow: bool,
}

impl LinkQos {
    /// Capacity of the receiver's delay line: borrowed samples minus the one being received.
    pub fn delay_line_capacity(&self) -> usize {
        self.subscriber_max_borrowed_samples
            .saturating_sub(1)
            .max(1)
    }
}

/// The QoS for a service whose publisher sends at `rate_hz`.
pub fn link_qos(link: &LinkConfig, rate_hz: f64) -> LinkQos {
    let held =
        (link.max_delay_ms.max(0.0) / 1_000.0 * rate_hz.max(0.0) * link.buffer_margin.max(1.0))
            .ceil() as usize
            + link.buffer_slack;
    let held = held.max(2);
    LinkQos {
        subscriber_max_borrowed_samples: held + 1,
        subscriber_max_buffer_size: held,
        history_size: 0,
        max_publishers: 4,
        max_subscribers: 4,
        max_nodes: 8,
        publisher_max_loaned_samples: 2,
        enable_safe_overflow: true,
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
    fn buffers_are_sized_from_delay_times_rate_with_margin() {
        let q = link_qos(&LinkConfig::default(), 50.0);
        // ceil(1.0 s x 50 Hz x 1.5) + 4 = 79 held, +1 in flight.
        assert_eq!(q.subscriber_max_buffer_size, 79);
        assert_eq!(q.subscriber_max_borrowed_samples, 80);
        assert_eq!(q.delay_line_capacity(), 79);
        let small = link_qos(
            &LinkConfig {
                max_delay_ms: 100.0,
                buffer_margin: 1.0,
                buffer_slack: 0,
            },
            50.0,
        );
        assert_eq!(small.subscriber_max_buffer_size, 5);
    }

    #[test]
    fn both_sides_get_identical_qos() {
        let c = LinkConfig::default();
        assert_eq!(link_qos(&c, 50.0), link_qos(&c, 50.0));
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
