//! The link statistics each bridge publishes on its host's iceoryx2 prefix
//! ([`LINK_STATS_SERVICE`]), for the master and slave to read (staleness policy, eq. 18's delay)
//! and to record. A fixed-size `#[repr(C)]` payload with a stable type name, like the link
//! messages.

use iceoryx2::prelude::ZeroCopySend;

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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend, serde::Serialize)]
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
}
