//! The host side of a bridge: the iceoryx2 services the master or slave use, opened with the
//! same QoS they use (so the local processes do not change), plus the link statistics service.
//! A [`LocalSource`] takes the messages this host produces; a [`LocalSink`] publishes the
//! peer's messages and the statistics. iceoryx2 ports are not `Send`: each thread opens its own.

use crate::hsc::{
    link_qos, DelayProfile, IpcError, IpcNode, LinkQos, LinkReceiver, LinkRxStats, LinkSender,
    RunConfig,
};
use crate::message::LinkMessage;
use crate::stats::{LinkStats, LINK_STATS_SERVICE};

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

/// Messages of type `M` published on this host (by the master or slave).
#[derive(Debug)]
pub struct LocalSource<M: LinkMessage> {
    _node: IpcNode,
    rx: LinkReceiver<M>,
}

impl<M: LinkMessage> LocalSource<M> {
    /// Subscribes to `M`'s service under `prefix` (node `node_name`).
    pub fn open(prefix: &str, node_name: &str, run: &RunConfig) -> Result<Self, IpcError> {
        let node = IpcNode::new(prefix, node_name)?;
        let rx = node.receiver::<M>(
            M::SERVICE,
            &link_qos(&run.link, M::rate_hz(run)),
            DelayProfile::default(),
            0,
        )?;
        Ok(Self { _node: node, rx })
    }

    /// Calls `f` with every message received since the last call, in order.
    pub fn drain(&mut self, mut f: impl FnMut(M)) -> Result<usize, IpcError> {
        self.rx.pump()?;
        let mut n = 0;
        while let Some(r) = self.rx.pop_due(u64::MAX) {
            f(*r.item.payload());
            n += 1;
        }
        Ok(n)
    }

    /// Receive counters (sequence gaps of the local producer, its restarts).
    pub fn stats(&self) -> LinkRxStats {
        self.rx.stats()
    }
}

/// Publishes the peer's messages of type `M` and the link statistics on this host.
#[derive(Debug)]
pub struct LocalSink<M: LinkMessage> {
    _node: IpcNode,
    tx: LinkSender<M>,
    stats: LinkSender<LinkStats>,
}

impl<M: LinkMessage> LocalSink<M> {
    /// Opens `M`'s service and the statistics service under `prefix` (node `node_name`).
    pub fn open(prefix: &str, node_name: &str, run: &RunConfig) -> Result<Self, IpcError> {
        let node = IpcNode::new(prefix, node_name)?;
        let tx = node.sender::<M>(M::SERVICE, &link_qos(&run.link, M::rate_hz(run)))?;
        let stats = node.sender::<LinkStats>(LINK_STATS_SERVICE, &link_stats_qos())?;
        Ok(Self {
            _node: node,
            tx,
            stats,
        })
    }

    /// Publishes a message.
    pub fn publish(&mut self, msg: M) -> Result<usize, IpcError> {
        self.tx.send(msg)
    }

    /// Publishes the statistics.
    pub fn publish_stats(&mut self, s: LinkStats) -> Result<usize, IpcError> {
        self.stats.send(s)
    }
}

/// Reads the link statistics published under a prefix (tests, monitors; the master and slave
/// will read them the same way).
#[derive(Debug)]
pub struct LinkStatsReader {
    _node: IpcNode,
    rx: LinkReceiver<LinkStats>,
    last: Option<LinkStats>,
}

impl crate::hsc::Stamped for LinkStats {
    fn seq(&self) -> u64 {
        self.seq
    }
    fn stamp_ns(&self) -> u64 {
        self.stamp_ns
    }
}

impl LinkStatsReader {
    /// Subscribes under `prefix`.
    pub fn open(prefix: &str, node_name: &str) -> Result<Self, IpcError> {
        let node = IpcNode::new(prefix, node_name)?;
        let rx = node.receiver::<LinkStats>(
            LINK_STATS_SERVICE,
            &link_stats_qos(),
            DelayProfile::default(),
            0,
        )?;
        Ok(Self {
            _node: node,
            rx,
            last: None,
        })
    }

    /// The newest statistics received so far.
    pub fn latest(&mut self) -> Result<Option<LinkStats>, IpcError> {
        self.rx.pump()?;
        while let Some(r) = self.rx.pop_due(u64::MAX) {
            self.last = Some(*r.item.payload());
        }
        Ok(self.last)
    }
}
