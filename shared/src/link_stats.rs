//! The link statistics a two-host bridge (`hsc-link`) publishes on its host
//! ([`LINK_STATS_SERVICE`]), and the two-host staleness policy built on them. Pure: the message is
//! a fixed-size `#[repr(C)]` payload with a stable type name, like the link messages; `hsc-ipc`
//! reads it, `hsc-link` writes it.
//!
//! Both sides read the statistics when a bridge runs on their host (absent: nothing changes):
//! the slave takes its command timeout from [`StalenessPolicy`] and the measured round trip from
//! [`LinkStats::measured_rtt_ns`]; master and slave record them (`/link/stats`).

use iceoryx2_bb_derive_macros::ZeroCopySend;
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::messages::Stamped;

/// Service carrying [`LinkStats`] on each host.
pub const LINK_STATS_SERVICE: &str = "hsc/link_stats";

/// Bits of [`LinkStats::flags`].
pub mod link_flags {
    /// A frame from the peer arrived within the peer timeout.
    pub const PEER_PRESENT: u32 = 1 << 0;
    /// The clock offset is estimated: arrivals are restamped and forwarded.
    pub const ESTIMATE_VALID: u32 = 1 << 1;
    /// The drift comes from a fit over enough time (otherwise 0).
    pub const DRIFT_FITTED: u32 = 1 << 2;
    /// Zenoh reports a transport to an authenticated, allowed peer.
    pub const TRANSPORT_UP: u32 = 1 << 3;
}

/// One bridge's view of the link, published periodically (default 10 Hz).
///
/// Round trips are measured on the bridge's clock only; the offset is the peer's clock minus
/// ours (within +- `offset_bound_ns` of the truth whatever the path asymmetry). Windowed values
/// cover the last few seconds; counters run since the bridge started.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, Serialize, Deserialize)]
#[type_name("hsc::LinkStats.v1")]
pub struct LinkStats {
    /// Sequence number, +1 per publication.
    pub seq: u64,
    /// Monotonic time of publication, ns.
    pub stamp_ns: u64,
    /// Smallest round trip in the window, ns (0: none).
    pub rtt_min_ns: u64,
    /// Median round trip in the window, ns.
    pub rtt_p50_ns: u64,
    /// 90th-percentile round trip in the window, ns.
    pub rtt_p90_ns: u64,
    /// Peer clock - our clock, ns (valid with [`link_flags::ESTIMATE_VALID`]).
    pub offset_ns: i64,
    /// The offset is within +- this of the truth (half the minimum round trip), ns.
    pub offset_bound_ns: u64,
    /// Rate of the peer's clock relative to ours, parts per billion.
    pub drift_ppb: i64,
    /// Median age of the forwarded messages when they arrived (restamped), ns: the measured
    /// one-way delay of the data, sender to this host.
    pub rx_age_p50_ns: u64,
    /// Largest such age in the window, ns.
    pub rx_age_max_ns: u64,
    /// Time since the last frame from the peer, ns (`u64::MAX`: never).
    pub peer_silence_ns: u64,
    /// Frames received from the peer (valid ones).
    pub frames_received: u64,
    /// Frames missing from the peer's sequence (lost on the way).
    pub frames_lost: u64,
    /// Messages forwarded to the local service.
    pub forwarded: u64,
    /// Messages held back (not forwarded) because no clock estimate existed yet.
    pub held_no_estimate: u64,
    /// Malformed frames from the peer (all reasons).
    pub malformed: u64,
    /// Frames or messages dropped inside the bridge (full queue, failed publish).
    pub dropped: u64,
    /// Frames sent to the peer.
    pub frames_sent: u64,
    /// Loss over the window, parts per million.
    pub loss_ppm: u32,
    /// Peer restarts seen (epoch changes).
    pub peer_restarts: u32,
    /// [`link_flags`] bits.
    pub flags: u32,
    /// This bridge's side (0 station, 1 vehicle).
    pub side: u32,
    /// The peer's current epoch (0: none).
    pub peer_epoch: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

impl LinkStats {
    /// Whether `flag` ([`link_flags`]) is set.
    pub fn has(&self, flag: u32) -> bool {
        self.flags & flag != 0
    }

    /// The measured one-way delay of the data arriving on this host, ms: the median restamped
    /// age of the forwarded messages if any arrived in the window, else half the median round
    /// trip; `None` without a clock estimate.
    pub fn measured_one_way_ms(&self) -> Option<f64> {
        if !self.has(link_flags::ESTIMATE_VALID) {
            return None;
        }
        if self.rx_age_p50_ns > 0 {
            Some(self.rx_age_p50_ns as f64 * 1e-6)
        } else if self.rtt_p50_ns > 0 {
            Some(self.rtt_p50_ns as f64 * 0.5e-6)
        } else {
            None
        }
    }

    /// The measured round trip (median of the window), ns; `None` before the first one.
    pub fn measured_rtt_ns(&self) -> Option<u64> {
        (self.rtt_p50_ns > 0).then_some(self.rtt_p50_ns)
    }
}

impl Stamped for LinkStats {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

/// The two-host staleness policy: how old an operator command may be before the vehicle
/// brakes, from the measured delay instead of a configured one (`[timeouts.link]` of the run
/// configuration; used only while a bridge publishes [`LinkStats`] on the vehicle's host).
///
/// `timeout = min(base + gain x one_way, cap)`, where `one_way` is
/// [`LinkStats::measured_one_way_ms`] and the cap bounds how stale a command the vehicle ever
/// obeys. With the defaults (base 250 ms, gain 1, cap 450 ms) a 300 ms round trip (150 ms one
/// way) gives a 400 ms timeout: commands arrive 150 ms old and the vehicle drives. Once the
/// one-way delay passes the cap, every command arrives older than the timeout and the vehicle
/// brakes (the existing stale-command path, braking at a_max).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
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

impl StalenessPolicy {
    /// The command timeout for a measured one-way delay, ms (`base` without a measurement).
    pub fn timeout_ms(&self, one_way_ms: Option<f64>) -> f64 {
        match one_way_ms {
            Some(d) if d.is_finite() && d >= 0.0 => (self.base_ms + self.gain * d).min(self.cap_ms),
            _ => self.base_ms.min(self.cap_ms),
        }
    }

    /// The command timeout while `stats` are the newest link statistics, ns.
    pub fn timeout_ns(&self, stats: &LinkStats) -> u64 {
        (self.timeout_ms(stats.measured_one_way_ms()) * 1e6).round() as u64
    }

    /// Checks the parameters: `Err((field, reason))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if !(self.base_ms.is_finite() && self.base_ms > 0.0) {
            return Err(("base_ms", format!("must be > 0 (got {})", self.base_ms)));
        }
        if !(self.gain.is_finite() && self.gain >= 0.0) {
            return Err(("gain", format!("must be >= 0 (got {})", self.gain)));
        }
        if !(self.cap_ms.is_finite() && self.cap_ms >= self.base_ms) {
            return Err((
                "cap_ms",
                format!(
                    "must be >= base_ms = {} (got {})",
                    self.base_ms, self.cap_ms
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_has_no_implicit_padding_and_a_stable_name() {
        assert_eq!(core::mem::size_of::<LinkStats>(), 18 * 8 + 6 * 4);
        assert_eq!(core::mem::align_of::<LinkStats>(), 8);
        // SAFETY: `type_name` is only unsafe to implement, not to call.
        unsafe {
            assert_eq!(
                <LinkStats as ZeroCopySend>::type_name(),
                "hsc::LinkStats.v1"
            );
        }
    }

    #[test]
    fn the_timeout_grows_with_the_delay_up_to_the_cap() {
        let p = StalenessPolicy::default();
        assert_eq!(p.timeout_ms(None), 250.0);
        // 300 ms round trip: 150 ms one way, commands 150 ms old < 400 ms: the vehicle drives.
        assert_eq!(p.timeout_ms(Some(150.0)), 400.0);
        // Past the cap, commands are older than the timeout: the vehicle brakes.
        assert_eq!(p.timeout_ms(Some(500.0)), 450.0);
        assert!(500.0 > p.timeout_ms(Some(500.0)));
        assert_eq!(p.timeout_ms(Some(f64::NAN)), 250.0);
        assert_eq!(p.timeout_ms(Some(-1.0)), 250.0);
    }

    #[test]
    fn one_way_comes_from_ages_then_round_trips() {
        let mut s = LinkStats {
            rtt_p50_ns: 100_000_000,
            ..Default::default()
        };
        assert_eq!(s.measured_one_way_ms(), None, "no estimate yet");
        assert_eq!(s.measured_rtt_ns(), Some(100_000_000));
        s.flags = link_flags::ESTIMATE_VALID;
        assert_eq!(s.measured_one_way_ms(), Some(50.0));
        s.rx_age_p50_ns = 60_000_000;
        assert_eq!(s.measured_one_way_ms(), Some(60.0));
        assert_eq!(StalenessPolicy::default().timeout_ns(&s), 310_000_000);
        assert_eq!(LinkStats::default().measured_rtt_ns(), None);
    }

    #[test]
    fn bad_parameters_are_refused() {
        assert!(StalenessPolicy::default().validate().is_ok());
        let p = StalenessPolicy {
            cap_ms: 100.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().0, "cap_ms");
        let p = StalenessPolicy {
            gain: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().0, "gain");
        let p = StalenessPolicy {
            base_ms: 0.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().0, "base_ms");
    }
}
