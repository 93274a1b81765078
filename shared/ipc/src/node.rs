//! The imperative shell of the link: an iceoryx2 node with a run-specific prefix, a zero-copy
//! [`LinkSender`] and a [`LinkReceiver`] that moves every received iceoryx2 sample (not a copy)
//! into a [`DelayLine`] and hands it out when due, tracking sequence gaps and peer restarts.
//!
//! Every sender also notifies the service's wake-up event after each send
//! ([`crate::wake`]); a reader that runs on data opens a [`WakeListener`] with
//! [`IpcNode::wake_listener`], readers that poll open none.
//!
//! Both sides open the services with [`crate::qos::link_qos`]. Crashed peers leave stale
//! resources; [`IpcNode::cleanup_dead_nodes`] removes them (iceoryx2 dead-node cleanup), and a
//! new node also cleans up dead ones when it is created.
//!
//! [`start_node`] is the binaries' common shell set-up: the SIGINT/SIGTERM stop flag, the node,
//! and the first dead-node cleanup.

use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

use iceoryx2::node::NodeState;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use shared::delay_line::{
    Admission, DelayLine, DelayLineError, DelayLineStats, DelayProfile, Released,
};
use shared::link::SeqTracker;
use shared::messages::Stamped;

use crate::qos::LinkQos;
use crate::wake::{wake_notifier, WakeListener};

/// The iceoryx2 service type used between the processes (inter-process, single-threaded ports).
pub type Ipc = iceoryx2::service::ipc::Service;

/// A received sample of payload `T`.
pub type RxSample<T> = Sample<Ipc, T, ()>;

/// Why an IPC operation failed. Each variant names the service or node involved.
#[derive(Debug, thiserror::Error)]
pub enum IpcError {
    /// The prefix cannot be used as an iceoryx2 file-name prefix.
    #[error("invalid iceoryx2 prefix {prefix:?}: {reason}")]
    InvalidPrefix {
        /// The prefix.
        prefix: String,
        /// Why.
        reason: String,
    },
    /// The node name is not valid.
    #[error("invalid iceoryx2 node name {0:?}")]
    InvalidNodeName(String),
    /// The node could not be created.
    #[error("cannot create iceoryx2 node {name:?} with prefix {prefix:?}: {reason}")]
    NodeCreation {
        /// Node name.
        name: String,
        /// Prefix.
        prefix: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// The service name is not valid.
    #[error("invalid iceoryx2 service name {0:?}")]
    InvalidServiceName(String),
    /// The service could not be opened or created (e.g. incompatible QoS or payload type).
    #[error("cannot open or create service {service:?}: {reason}")]
    Service {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// A port could not be created.
    #[error("cannot create the {port} of service {service:?}: {reason}")]
    Port {
        /// Service name.
        service: String,
        /// `publisher`, `subscriber`, `notifier` or `listener`.
        port: &'static str,
        /// iceoryx2's error.
        reason: String,
    },
    /// Loaning or sending a sample failed.
    #[error("cannot send on service {service:?}: {reason}")]
    Send {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// Receiving failed.
    #[error("cannot receive on service {service:?}: {reason}")]
    Receive {
        /// Service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// Waiting on a wake-up event failed.
    #[error("cannot wait on event service {service:?}: {reason}")]
    Wait {
        /// Event service name.
        service: String,
        /// iceoryx2's error.
        reason: String,
    },
    /// The receiver's delay line could not be built.
    #[error("delay line of service {service:?}: {source}")]
    DelayLine {
        /// Service name.
        service: String,
        /// Cause.
        source: DelayLineError,
    },
    /// The SIGINT/SIGTERM handler could not be installed (e.g. another handler owns it).
    #[error("cannot install the SIGINT/SIGTERM handler: {reason}")]
    SignalHandler {
        /// ctrlc's error.
        reason: String,
    },
}

/// Checks that `prefix` is usable as an iceoryx2 prefix: 1..=64 of `[A-Za-z0-9_.-]`.
pub fn validate_prefix(prefix: &str) -> Result<(), IpcError> {
    let err = |reason: &str| IpcError::InvalidPrefix {
        prefix: prefix.to_string(),
        reason: reason.to_string(),
    };
    if prefix.is_empty() || prefix.len() > 64 {
        return Err(err("must have 1 to 64 characters"));
    }
    if !prefix
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.')
    {
        return Err(err("only letters, digits, '_', '-' and '.' are allowed"));
    }
    Ok(())
}

/// The iceoryx2 configuration for a run prefix (all files of the run start with it).
pub fn iox_config(prefix: &str) -> Result<Config, IpcError> {
    validate_prefix(prefix)?;
    let mut config = Config::default();
    config.global.prefix =
        FileName::new(prefix.as_bytes()).map_err(|e| IpcError::InvalidPrefix {
            prefix: prefix.to_string(),
            reason: format!("{e:?}"),
        })?;
    Ok(config)
}

/// Result of a dead-node cleanup pass.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CleanupReport {
    /// Dead nodes whose resources were removed.
    pub cleaned: u64,
    /// Dead nodes that could not be cleaned (permissions, another cleaner).
    pub failed: u64,
}

/// A binary's started node: the node, the stop flag raised by SIGINT/SIGTERM, and how many
/// dead nodes of earlier runs the start cleaned up.
#[derive(Debug)]
pub struct StartedNode {
    /// The node.
    pub node: IpcNode,
    /// Set (SeqCst) when the process receives SIGINT or SIGTERM; loops poll it.
    pub stop: Arc<AtomicBool>,
    /// Dead nodes under the prefix whose resources the start removed.
    pub dead_nodes_cleaned: u64,
}

/// The process-wide stop flag (or why its handler could not be installed); initialised once.
static STOP_FLAG: OnceLock<Result<Arc<AtomicBool>, String>> = OnceLock::new();

/// The process's SIGINT/SIGTERM stop flag, installing the handler on the first call (later calls
/// return the same flag, so several nodes in one process share it; concurrent first calls wait
/// for the one that installs it).
pub fn stop_flag() -> Result<Arc<AtomicBool>, IpcError> {
    STOP_FLAG
        .get_or_init(|| {
            let flag = Arc::new(AtomicBool::new(false));
            let handler_flag = flag.clone();
            ctrlc::set_handler(move || handler_flag.store(true, Ordering::SeqCst))
                .map(|()| flag)
                .map_err(|e| e.to_string())
        })
        .clone()
        .map_err(|reason| IpcError::SignalHandler { reason })
}

/// The shell set-up of the `master` and `slave` binaries: installs the SIGINT/SIGTERM stop flag
/// ([`stop_flag`]), creates the node `name` under `prefix` and cleans up the dead nodes earlier
/// runs left under it.
pub fn start_node(prefix: &str, name: &str) -> Result<StartedNode, IpcError> {
    let stop = stop_flag()?;
    let node = IpcNode::new(prefix, name)?;
    let dead_nodes_cleaned = node.cleanup_dead_nodes().cleaned;
    Ok(StartedNode {
        node,
        stop,
        dead_nodes_cleaned,
    })
}

/// An iceoryx2 node of this process. Signals are left to the binary (ctrlc), not to iceoryx2.
#[derive(Debug)]
pub struct IpcNode {
    node: Node<Ipc>,
    prefix: String,
}

impl IpcNode {
    /// Creates the node `name` under `prefix` (dead nodes of earlier runs are cleaned first).
    pub fn new(prefix: &str, name: &str) -> Result<Self, IpcError> {
        let config = iox_config(prefix)?;
        let node_name =
            NodeName::new(name).map_err(|_| IpcError::InvalidNodeName(name.to_string()))?;
        let node = NodeBuilder::new()
            .name(&node_name)
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<Ipc>()
            .map_err(|e| IpcError::NodeCreation {
                name: name.to_string(),
                prefix: prefix.to_string(),
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            node,
            prefix: prefix.to_string(),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// Removes the stale resources of every dead node under this prefix. Touches the file
    /// system: call it on fault transitions or at a low rate, not every cycle.
    pub fn cleanup_dead_nodes(&self) -> CleanupReport {
        let s = self.node.try_cleanup_dead_nodes();
        CleanupReport {
            cleaned: s.cleanups,
            failed: s.failed_cleanups,
        }
    }

    /// Number of dead nodes currently registered under this prefix.
    pub fn count_dead_nodes(&self) -> usize {
        let mut dead = 0;
        let _ = Node::<Ipc>::list(self.node.config(), |state| {
            if matches!(state, NodeState::Dead(_)) {
                dead += 1;
            }
            CallbackProgression::Continue
        });
        dead
    }

    fn service<T: Debug + ZeroCopySend + 'static>(
        &self,
        service: &str,
        qos: &LinkQos,
    ) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Ipc, T, ()>, IpcError>
    {
        let name = ServiceName::new(service)
            .map_err(|_| IpcError::InvalidServiceName(service.to_string()))?;
        self.node
            .service_builder(&name)
            .publish_subscribe::<T>()
            .subscriber_max_borrowed_samples(qos.subscriber_max_borrowed_samples)
            .subscriber_max_buffer_size(qos.subscriber_max_buffer_size)
            .history_size(qos.history_size)
            .max_publishers(qos.max_publishers)
            .max_subscribers(qos.max_subscribers)
            .max_nodes(qos.max_nodes)
            .enable_safe_overflow(qos.enable_safe_overflow)
            .open_or_create()
            .map_err(|e| IpcError::Service {
                service: service.to_string(),
                reason: format!("{e:?}"),
            })
    }

    /// A zero-copy sender on `service`; it notifies the service's wake-up event after each
    /// send.
    pub fn sender<T: Debug + ZeroCopySend + Copy + 'static>(
        &self,
        service: &str,
        qos: &LinkQos,
    ) -> Result<LinkSender<T>, IpcError> {
        let factory = self.service::<T>(service, qos)?;
        let publisher = factory
            .publisher_builder()
            .max_loaned_samples(qos.publisher_max_loaned_samples)
            .create()
            .map_err(|e| IpcError::Port {
                service: service.to_string(),
                port: "publisher",
                reason: format!("{e:?}"),
            })?;
        let notifier = wake_notifier(&self.node, service, qos)?;
        Ok(LinkSender {
            publisher,
            notifier,
            service: service.to_string(),
            sent: 0,
            woken: 0,
            wake_failed: 0,
        })
    }

    /// A listener woken by every send on `service` (opened with the service's `qos`).
    pub fn wake_listener(&self, service: &str, qos: &LinkQos) -> Result<WakeListener, IpcError> {
        WakeListener::open(&self.node, service, qos)
    }

    /// A receiver on `service` whose samples pass through a delay line with `profile`.
    pub fn receiver<T: Debug + ZeroCopySend + Stamped + 'static>(
        &self,
        service: &str,
        qos: &LinkQos,
        profile: DelayProfile,
        seed: u64,
    ) -> Result<LinkReceiver<T>, IpcError> {
        let line = DelayLine::new(profile, qos.delay_line_capacity(), seed).map_err(|source| {
            IpcError::DelayLine {
                service: service.to_string(),
                source,
            }
        })?;
        let factory = self.service::<T>(service, qos)?;
        let subscriber = factory
            .subscriber_builder()
            .buffer_size(qos.subscriber_max_buffer_size)
            .create()
            .map_err(|e| IpcError::Port {
                service: service.to_string(),
                port: "subscriber",
                reason: format!("{e:?}"),
            })?;
        Ok(LinkReceiver {
            subscriber,
            service: service.to_string(),
            line,
            seq: SeqTracker::default(),
            received: 0,
        })
    }
}

/// Publishes `T` in place (`loan_uninit` + `write_payload`): no copy through the socket layer.
/// After each send it notifies the service's wake-up event (non-blocking; see [`crate::wake`]).
#[derive(Debug)]
pub struct LinkSender<T: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<Ipc, T, ()>,
    notifier: Notifier<Ipc>,
    service: String,
    sent: u64,
    woken: u64,
    wake_failed: u64,
}

impl<T: Debug + ZeroCopySend + Copy + 'static> LinkSender<T> {
    /// Writes `value` into a loaned shared-memory sample, sends it and notifies the wake-up
    /// event; returns the number of subscribers it reached. The sample is delivered whether or
    /// not the notify succeeds: a failed notify is counted ([`LinkSender::wake_failed`]), not
    /// returned, and a notify that reaches no listener is not a failure.
    pub fn send(&mut self, value: T) -> Result<usize, IpcError> {
        let err = |e: &dyn Debug| IpcError::Send {
            service: self.service.clone(),
            reason: format!("{e:?}"),
        };
        let sample = self.publisher.loan_uninit().map_err(|e| err(&e))?;
        let sample = sample.write_payload(value);
        let reached = sample.send().map_err(|e| err(&e))?;
        self.sent += 1;
        match self.notifier.notify() {
            Ok(n) => self.woken += n as u64,
            Err(_) => self.wake_failed += 1,
        }
        Ok(reached)
    }

    /// Samples sent.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Wake-ups delivered: the sum over sends of the listeners each notify reached.
    pub fn woken(&self) -> u64 {
        self.woken
    }

    /// Sends whose wake-up notify failed (the sample itself was delivered).
    pub fn wake_failed(&self) -> u64 {
        self.wake_failed
    }
}

/// Counters of a [`LinkReceiver`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkRxStats {
    /// Samples taken from the subscriber (before the injected loss).
    pub received: u64,
    /// Samples missing from the sequence (lost by the transport or overwritten in the queue).
    pub seq_gaps: u64,
    /// Times the peer's sequence restarted (peer restart).
    pub peer_restarts: u64,
    /// Delay-line counters (injected loss, overflow drops, releases).
    pub delay_line: DelayLineStats,
}

impl LinkRxStats {
    /// Everything that was sent but not delivered: injected loss + sequence gaps + overflow.
    pub fn lost(&self) -> u64 {
        self.delay_line.lost + self.seq_gaps + self.delay_line.overflow_dropped
    }
}

/// Receives samples of `T` and holds them in a [`DelayLine`] until they are due.
#[derive(Debug)]
pub struct LinkReceiver<T: Debug + ZeroCopySend + 'static> {
    subscriber: Subscriber<Ipc, T, ()>,
    service: String,
    line: DelayLine<RxSample<T>>,
    seq: SeqTracker,
    received: u64,
}

impl<T: Debug + ZeroCopySend + Stamped + 'static> LinkReceiver<T> {
    /// Moves every queued sample into the delay line; returns how many were taken.
    pub fn pump(&mut self) -> Result<usize, IpcError> {
        let mut n = 0;
        loop {
            let sample = self.subscriber.receive().map_err(|e| IpcError::Receive {
                service: self.service.clone(),
                reason: format!("{e:?}"),
            })?;
            let Some(sample) = sample else { break };
            n += 1;
            self.received += 1;
            let (seq, stamp_ns) = (sample.payload().seq(), sample.payload().stamp_ns());
            self.seq.observe(seq);
            if let Admission::Lost = self.line.push(sample, stamp_ns) {
                // The sample is dropped here; its shared-memory slot goes back to the sender.
            }
        }
        Ok(n)
    }

    /// The next due sample, if any.
    pub fn pop_due(&mut self, now_ns: u64) -> Option<Released<RxSample<T>>> {
        self.line.pop_due(now_ns)
    }

    /// Release time of the next held sample.
    pub fn next_release_ns(&self) -> Option<u64> {
        self.line.next_release_ns()
    }

    /// Counters.
    pub fn stats(&self) -> LinkRxStats {
        LinkRxStats {
            received: self.received,
            seq_gaps: self.seq.gaps(),
            peer_restarts: self.seq.restarts(),
            delay_line: self.line.stats(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qos::link_qos;
    use shared::clock::{Clock, MonotonicClock, NS_PER_S};
    use shared::link::LinkConfig;
    use shared::messages::OperatorCommand;

    fn prefix(name: &str) -> String {
        format!("hsct_unit_{name}_{}_", std::process::id())
    }

    fn remove_files(prefix: &str) {
        if let Ok(entries) = std::fs::read_dir("/dev/shm") {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(prefix) {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
    }

    #[test]
    fn receiver_holds_real_samples_up_to_capacity_and_counts_overflow() {
        let p = prefix("hold");
        {
            let node = IpcNode::new(&p, "unit").unwrap();
            let qos = link_qos(&LinkConfig::default(), 50.0);
            let profile = DelayProfile {
                delay_ms: 1_000.0,
                ..DelayProfile::default()
            };
            let mut rx = node
                .receiver::<OperatorCommand>("unit/cmd", &qos, profile, 1)
                .unwrap();
            let mut tx = node.sender::<OperatorCommand>("unit/cmd", &qos).unwrap();
            let now = MonotonicClock.now_ns();
            let cap = qos.delay_line_capacity() as u64;
            let n = cap + 21;
            for seq in 0..n {
                let reached = tx
                    .send(OperatorCommand {
                        seq,
                        stamp_ns: now,
                        ..Default::default()
                    })
                    .unwrap();
                assert_eq!(reached, 1);
                // Holding `cap` samples never exceeds the subscriber's borrow limit.
                rx.pump().unwrap();
            }
            let st = rx.stats();
            assert_eq!(st.received, n);
            assert_eq!(st.delay_line.overflow_dropped, 21);
            assert_eq!(st.lost(), 21);
            assert!(
                rx.pop_due(now + NS_PER_S - 1).is_none(),
                "held until stamp + delay"
            );
            let seqs: Vec<u64> =
                std::iter::from_fn(|| rx.pop_due(now + NS_PER_S).map(|r| r.item.payload().seq))
                    .collect();
            assert_eq!(
                seqs,
                (21..n).collect::<Vec<_>>(),
                "the oldest were dropped, order kept"
            );
            assert_eq!(node.count_dead_nodes(), 0);
        }
        remove_files(&p);
    }

    #[test]
    fn start_node_shares_one_stop_flag_that_sigterm_raises() {
        let p = prefix("start");
        {
            let a = start_node(&p, "unit_a").unwrap();
            let b = start_node(&p, "unit_b").unwrap();
            assert!(Arc::ptr_eq(&a.stop, &b.stop), "one handler, one flag");
            assert_eq!(a.dead_nodes_cleaned, 0);
            assert_eq!(a.node.prefix(), p);
            assert!(!a.stop.load(Ordering::SeqCst));
            // SAFETY: raise(3) on this process; the ctrlc handler is installed above.
            unsafe {
                libc::raise(libc::SIGTERM);
            }
            let t0 = std::time::Instant::now();
            while !b.stop.load(Ordering::SeqCst) && t0.elapsed().as_secs() < 5 {
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            assert!(b.stop.load(Ordering::SeqCst), "SIGTERM sets the stop flag");
            // A bad prefix is still an error after the handler exists.
            assert!(matches!(
                start_node("bad/prefix", "x"),
                Err(IpcError::InvalidPrefix { .. })
            ));
        }
        remove_files(&p);
    }

    #[test]
    fn incompatible_qos_and_bad_names_are_errors_naming_the_service() {
        let p = prefix("qos");
        {
            let node = IpcNode::new(&p, "unit").unwrap();
            let qos = link_qos(&LinkConfig::default(), 50.0);
            let _tx = node.sender::<OperatorCommand>("unit/qos", &qos).unwrap();
            let bigger = link_qos(
                &LinkConfig {
                    max_delay_ms: 5_000.0,
                    ..LinkConfig::default()
                },
                50.0,
            );
            let e = node
                .sender::<OperatorCommand>("unit/qos", &bigger)
                .unwrap_err();
            assert!(matches!(e, IpcError::Service { .. }), "{e:?}");
            assert!(e.to_string().contains("unit/qos"), "{e}");
        }
        assert!(matches!(
            IpcNode::new("bad/prefix", "x"),
            Err(IpcError::InvalidPrefix { .. })
        ));
        assert!(matches!(
            IpcNode::new("", "x"),
            Err(IpcError::InvalidPrefix { .. })
        ));
        remove_files(&p);
    }
}
