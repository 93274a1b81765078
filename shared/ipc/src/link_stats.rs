//! The iceoryx2 side of the link statistics service ([`LINK_STATS_SERVICE`]): its QoS, which
//! every reader and the bridge open identically, and a reader for the master and slave.
//!
//! A reader opened on a host without a bridge sees nothing and changes nothing: the master and
//! slave then keep their one-host behaviour.

use shared::delay_line::DelayProfile;
use shared::link_stats::{LinkStats, LINK_STATS_SERVICE};

use crate::node::{IpcError, IpcNode, LinkReceiver};
use crate::qos::LinkQos;

/// Statistics older than this (by arrival) no longer count as present, ns. The bridge
/// publishes at 10 Hz, so a second without one means it stopped.
pub const LINK_STATS_FRESH_NS: u64 = 1_000_000_000;

/// QoS of [`LINK_STATS_SERVICE`], independent of any configuration so that every reader opens
/// it identically: the latest few samples, one in history for late joiners.
pub fn link_stats_qos() -> LinkQos {
    LinkQos {
        subscriber_max_borrowed_samples: 4,
        subscriber_max_buffer_size: 4,
        history_size: 1,
        max_publishers: 2,
        max_subscribers: 8,
        max_nodes: 16,
        publisher_max_loaned_samples: 2,
        enable_safe_overflow: true,
    }
}

/// Reads the link statistics a bridge publishes on this host.
#[derive(Debug)]
pub struct LinkStatsReader {
    rx: LinkReceiver<LinkStats>,
    last: Option<(u64, LinkStats)>,
}

impl LinkStatsReader {
    /// Subscribes through `node` (the service is created if no bridge runs yet).
    pub fn open(node: &IpcNode) -> Result<Self, IpcError> {
        let rx = node.receiver::<LinkStats>(
            LINK_STATS_SERVICE,
            &link_stats_qos(),
            DelayProfile::default(),
            0,
        )?;
        Ok(Self { rx, last: None })
    }

    /// Takes what arrived since the last call (at `now_ns`, monotonic) and returns the newest
    /// statistics that arrived in that time, if any.
    pub fn poll(&mut self, now_ns: u64) -> Result<Option<LinkStats>, IpcError> {
        self.rx.pump()?;
        let mut newest = None;
        while let Some(r) = self.rx.pop_due(u64::MAX) {
            newest = Some(*r.item.payload());
        }
        if let Some(s) = newest {
            self.last = Some((now_ns, s));
        }
        Ok(newest)
    }

    /// The newest statistics received so far, however old.
    pub fn last(&self) -> Option<&LinkStats> {
        self.last.as_ref().map(|(_, s)| s)
    }

    /// The newest statistics if they arrived within [`LINK_STATS_FRESH_NS`] of `now_ns`.
    pub fn present(&self, now_ns: u64) -> Option<&LinkStats> {
        self.last
            .as_ref()
            .filter(|(at, _)| now_ns.saturating_sub(*at) <= LINK_STATS_FRESH_NS)
            .map(|(_, s)| s)
    }
}
