//! The host side of a bridge: the iceoryx2 services the master or slave use, opened with the
//! same QoS they use (so the local processes do not change), plus the link statistics service.
//! A [`LocalSource`] takes the messages this host produces and sleeps on the service's wake-up
//! event between them (every local sender notifies it after a send); a [`LocalSink`] publishes
//! the peer's messages and the statistics (their QoS and reader: `hsc_ipc::link_stats`).
//! iceoryx2 ports are not `Send`: each thread opens its own.

use hsc_ipc::link_stats::link_stats_qos;
use shared::link_stats::{LinkStats, LINK_STATS_SERVICE};

use crate::hsc::{
    link_qos, DelayProfile, IpcError, IpcNode, LinkReceiver, LinkRxStats, LinkSender, RunConfig,
    WaitOutcome, WakeListener,
};
use crate::message::LinkMessage;

/// Messages of type `M` published on this host (by the master or slave).
#[derive(Debug)]
pub struct LocalSource<M: LinkMessage> {
    _node: IpcNode,
    rx: LinkReceiver<M>,
    wake: WakeListener,
}

impl<M: LinkMessage> LocalSource<M> {
    /// Subscribes to `M`'s service and listens to its wake-up event under `prefix` (node
    /// `node_name`).
    pub fn open(prefix: &str, node_name: &str, run: &RunConfig) -> Result<Self, IpcError> {
        let node = IpcNode::new(prefix, node_name)?;
        let qos = link_qos(&run.link, M::rate_hz(run));
        let rx = node.receiver::<M>(M::SERVICE, &qos, DelayProfile::default(), 0)?;
        let wake = node.wake_listener(M::SERVICE, &qos)?;
        Ok(Self {
            _node: node,
            rx,
            wake,
        })
    }

    /// Sleeps until a local sender has sent on the service or `timeout_ns` passes (a send
    /// since the last wait returns at once).
    pub fn wait_ns(&self, timeout_ns: u64) -> Result<WaitOutcome, IpcError> {
        self.wake.wait_ns(timeout_ns)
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
