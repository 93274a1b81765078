//! Quality of service of the master <-> slave link. Both sides call [`link_qos`] with the same
//! [`LinkConfig`] and rate, so they always request identical QoS (iceoryx2 refuses to open a
//! service with incompatible settings).
//!
//! Sizing: a receiver holds samples in its [`shared::delay_line::DelayLine`] for up to the
//! largest delay the link supports, so the number of samples it may borrow is
//! `ceil(max_delay_s x rate_hz x margin) + slack`; the subscriber queue gets the same size so a
//! receiver that stalls for the same time still loses nothing. `max_delay_ms` is fixed per link
//! (not per run) so that a master started with `--delay-ms 0` and a slave started with
//! `--delay-ms 300` still agree on the service.

use serde::Serialize;
use shared::link::LinkConfig;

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
