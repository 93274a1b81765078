//! The wake-up event next to every link service: its name, its QoS (the port limits of the
//! service it belongs to) and the [`WakeListener`] a reader sleeps on.
//!
//! Every [`crate::node::LinkSender`] of a service `S` holds an iceoryx2 notifier on the event
//! service [`wake_service_name`]`(S)` and notifies it after each send. A reader that wants to run
//! on data rather than on a poll period opens a [`WakeListener`] on the same name and waits on
//! it with a timeout; readers that poll (the master's and slave's fixed-rate loops) open none,
//! and a notify without listeners reaches nobody and is not an error.
//!
//! Cost in a hard-rate loop: with no listener, a notify reads a change counter in shared
//! memory; with a listener, it sets a bit in shared memory and, only if the listener has no
//! pending wake-up yet, sends one byte on a non-blocking unix datagram socket. No allocation,
//! no lock (the ports are single-threaded), no blocking call. Only when listeners come or go
//! does the next notify allocate and open or close their sockets (a start-up or fault
//! transition).

use std::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::prelude::*;

use crate::node::{Ipc, IpcError};
use crate::qos::LinkQos;

/// The suffix of a link service's wake-up event service.
pub const WAKE_SUFFIX: &str = "/wake";

/// The name of the wake-up event service of `service`.
pub fn wake_service_name(service: &str) -> String {
    format!("{service}{WAKE_SUFFIX}")
}

/// Opens (or creates) the wake-up event service of `service` with the port limits of its
/// `qos`: as many notifiers as publishers, listeners as subscribers, and nodes.
pub(crate) fn wake_service(
    node: &Node<Ipc>,
    service: &str,
    qos: &LinkQos,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Ipc>, IpcError> {
    let wake = wake_service_name(service);
    let name = ServiceName::new(&wake).map_err(|_| IpcError::InvalidServiceName(wake.clone()))?;
    node.service_builder(&name)
        .event()
        .max_notifiers(qos.max_publishers)
        .max_listeners(qos.max_subscribers)
        .max_nodes(qos.max_nodes)
        .open_or_create()
        .map_err(|e| IpcError::Service {
            service: wake,
            reason: format!("{e:?}"),
        })
}

/// A notifier on the wake-up event of `service`.
pub(crate) fn wake_notifier(
    node: &Node<Ipc>,
    service: &str,
    qos: &LinkQos,
) -> Result<Notifier<Ipc>, IpcError> {
    wake_service(node, service, qos)?
        .notifier_builder()
        .create()
        .map_err(|e| IpcError::Port {
            service: wake_service_name(service),
            port: "notifier",
            reason: format!("{e:?}"),
        })
}

/// Sleeps until a sender of a link service has sent (its notify) or a timeout passes.
///
/// Wake-ups do not carry data: after a wake-up (or a timeout) the reader drains its receiver as
/// usual. A send that lands between the drain and the next wait leaves its wake-up pending, so
/// the next wait returns at once: no sample waits for the timeout.
#[derive(Debug)]
pub struct WakeListener {
    listener: Listener<Ipc>,
    service: String,
}

/// Why a wait returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WaitOutcome {
    /// At least one send since the previous wait.
    Sent,
    /// The timeout passed without a send.
    TimedOut,
    /// A signal interrupted the wait (the caller checks its stop flag).
    Interrupted,
}

impl WakeListener {
    pub(crate) fn open(node: &Node<Ipc>, service: &str, qos: &LinkQos) -> Result<Self, IpcError> {
        let listener = wake_service(node, service, qos)?
            .listener_builder()
            .create()
            .map_err(|e| IpcError::Port {
                service: wake_service_name(service),
                port: "listener",
                reason: format!("{e:?}"),
            })?;
        Ok(Self {
            listener,
            service: service.to_string(),
        })
    }

    /// Waits up to `timeout_ns` for a send on the service; consumes every pending wake-up.
    /// `timeout_ns == 0` only consumes what is pending; other timeouts are rounded up to whole
    /// microseconds (the socket timeout's resolution, where zero would mean "forever").
    pub fn wait_ns(&self, timeout_ns: u64) -> Result<WaitOutcome, IpcError> {
        let got = if timeout_ns == 0 {
            self.listener.try_wait(|_| {})
        } else {
            let timeout = Duration::from_micros(timeout_ns.div_ceil(1_000));
            self.listener.timed_wait(|_| {}, timeout)
        };
        match got {
            Ok(0) => Ok(WaitOutcome::TimedOut),
            Ok(_) => Ok(WaitOutcome::Sent),
            Err(ListenerWaitError::InterruptSignal) => Ok(WaitOutcome::Interrupted),
            Err(e) => Err(IpcError::Wait {
                service: wake_service_name(&self.service),
                reason: format!("{e:?}"),
            }),
        }
    }

    /// The link service this listener wakes for.
    pub fn service(&self) -> &str {
        &self.service
    }
}
