//! The two-host staleness policy: how old an operator command may be before the vehicle brakes,
//! from the measured delay instead of a configured one.
//!
//! `timeout = min(base + gain x one_way, cap)`, where `one_way` is the measured one-way delay of
//! the commands (the vehicle bridge's median restamped age, or half the median round trip when
//! no command arrived recently) and the cap bounds how stale a command the vehicle ever obeys.
//! With the defaults (base 250 ms, gain 1, cap 450 ms) a 300 ms round trip (150 ms one way)
//! gives a 400 ms timeout: commands arrive 150 ms old and the vehicle drives. Once the one-way
//! delay exceeds the cap, every command arrives older than the timeout and the vehicle brakes
//! (the existing stale-command path, braking at a_max).

use crate::stats::{link_flags, LinkStats};

/// The policy's parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StalenessPolicy {
    /// Timeout with no measured delay, and the part of it that covers loss and jitter, ms.
    pub base_ms: f64,
    /// Milliseconds of timeout per millisecond of measured one-way delay.
    pub gain: f64,
    /// Largest timeout, ms.
    pub cap_ms: f64,
}

impl Default for StalenessPolicy {
    fn default() -> Self {
        Self {
            base_ms: 250.0,
            gain: 1.0,
            cap_ms: 450.0,
        }
    }
}

/// The measured one-way delay from link statistics, ms: the median age of the forwarded
/// messages if any arrived in the window, else half the median round trip; `None` without a
/// clock estimate.
pub fn measured_one_way_ms(s: &LinkStats) -> Option<f64> {
    if !s.has(link_flags::ESTIMATE_VALID) {
        return None;
    }
    if s.rx_age_p50_ns > 0 {
        Some(s.rx_age_p50_ns as f64 * 1e-6)
    } else if s.rtt_p50_ns > 0 {
        Some(s.rtt_p50_ns as f64 * 0.5e-6)
    } else {
        None
    }
}

impl StalenessPolicy {
    /// The command timeout for a measured one-way delay, ms.
    pub fn timeout_ms(&self, one_way_ms: Option<f64>) -> f64 {
        match one_way_ms {
            Some(d) if d.is_finite() && d >= 0.0 => (self.base_ms + self.gain * d).min(self.cap_ms),
            _ => self.base_ms.min(self.cap_ms),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_timeout_grows_with_the_delay_up_to_the_cap() {
        let p = StalenessPolicy::default();
        assert_eq!(p.timeout_ms(None), 250.0);
        // 300 ms round trip: 150 ms one way, commands 150 ms old < 400 ms: the vehicle drives.
        assert_eq!(p.timeout_ms(Some(150.0)), 400.0);
        assert!(150.0 < p.timeout_ms(Some(150.0)));
        // Past the cap, commands are older than the timeout: the vehicle brakes.
        assert_eq!(p.timeout_ms(Some(500.0)), 450.0);
        assert!(500.0 > p.timeout_ms(Some(500.0)));
        assert_eq!(p.timeout_ms(Some(f64::NAN)), 250.0);
    }

    #[test]
    fn one_way_comes_from_ages_then_round_trips() {
        let mut s = LinkStats {
            rtt_p50_ns: 100_000_000,
            ..Default::default()
        };
        assert_eq!(measured_one_way_ms(&s), None, "no estimate yet");
        s.flags = link_flags::ESTIMATE_VALID;
        assert_eq!(measured_one_way_ms(&s), Some(50.0));
        s.rx_age_p50_ns = 60_000_000;
        assert_eq!(measured_one_way_ms(&s), Some(60.0));
    }
}
