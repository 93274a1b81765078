//! The bare iceoryx2 ping-pong baseline: two threads, each with its own `ipc` node (the
//! inter-process service type, shared memory), bouncing a fixed-size payload of the same size as
//! the project's messages. Wake-up either by busy-polling the subscriber or event-driven
//! (publisher + iceoryx2 event notifier; the receiver sleeps in a `WaitSet`).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Barrier};
use std::time::Duration;

use iceoryx2::prelude::*;

use crate::stats::{Recorder, Summary};
use shared::clock::monotonic_ns;

/// How the receiving side learns that a sample arrived.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wake {
    /// Spin on `Subscriber::receive` (lowest latency, burns a core).
    BusyPoll,
    /// Sleep in an iceoryx2 `WaitSet` on an event listener; the sender notifies after sending.
    Event,
}

impl Wake {
    /// Short name for row ids and labels.
    pub fn label(self) -> &'static str {
        match self {
            Wake::BusyPoll => "busy-poll",
            Wake::Event => "event/WaitSet",
        }
    }

    /// Id fragment.
    pub fn id(self) -> &'static str {
        match self {
            Wake::BusyPoll => "busy",
            Wake::Event => "event",
        }
    }
}

/// Failures of an IPC bench.
#[derive(Debug, thiserror::Error)]
pub enum IpcBenchError {
    /// An iceoryx2 call failed; `what` names the call and the service.
    #[error("iceoryx2 {what}: {detail}")]
    Iceoryx {
        /// Which call on which service.
        what: String,
        /// The iceoryx2 error text.
        detail: String,
    },
    /// No reply within the timeout.
    #[error("no reply to round trip {seq} within {timeout_ms} ms ({what})")]
    Timeout {
        /// The round trip that got no reply.
        seq: u64,
        /// The timeout.
        timeout_ms: u64,
        /// The bench.
        what: String,
    },
    /// The responder thread failed.
    #[error("responder thread: {0}")]
    Responder(String),
}

/// Maps any displayable iceoryx2 error into [`IpcBenchError::Iceoryx`].
pub fn iox<E: std::fmt::Debug>(what: impl Into<String>) -> impl FnOnce(E) -> IpcBenchError {
    let what = what.into();
    move |e| IpcBenchError::Iceoryx {
        what,
        detail: format!("{e:?}"),
    }
}

/// How long a round trip may take before the bench gives up.
pub const REPLY_TIMEOUT: Duration = Duration::from_secs(2);

/// A unique service-name stem for this process and bench, so parallel runs never collide.
pub fn unique_stem(bench: &str) -> String {
    static COUNTER: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("bench/{}/{n}/{bench}", std::process::id())
}

fn node() -> Result<Node<ipc::Service>, IpcBenchError> {
    NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(iox("node create"))
}

fn service_name(s: &str) -> Result<ServiceName, IpcBenchError> {
    ServiceName::new(s).map_err(iox(format!("service name {s}")))
}

/// Runs `warmup + round_trips` ping-pongs, a `[u64; A]` payload (8 A bytes) out and a
/// `[u64; B]` payload back, and returns the round-trip distribution of the last `round_trips`.
pub fn ping_pong<const A: usize, const B: usize>(
    round_trips: u64,
    warmup: u64,
    wake: Wake,
) -> Result<Summary, IpcBenchError> {
    let stem = unique_stem(&format!("bare{}x{}-{}", 8 * A, 8 * B, wake.id()));
    let ping_name = format!("{stem}/ping");
    let pong_name = format!("{stem}/pong");
    let ready = Arc::new(Barrier::new(2));
    let stop = Arc::new(AtomicBool::new(false));

    let responder = {
        let (ready, stop) = (ready.clone(), stop.clone());
        let (ping_name, pong_name) = (ping_name.clone(), pong_name.clone());
        std::thread::spawn(move || -> Result<(), IpcBenchError> {
            let res = respond::<A, B>(&ping_name, &pong_name, wake, &ready, &stop);
            if res.is_err() {
                // unblock the initiator if we failed before the barrier
                stop.store(true, Ordering::SeqCst);
            }
            res
        })
    };

    let result = initiate::<A, B>(
        &ping_name,
        &pong_name,
        wake,
        round_trips,
        warmup,
        &ready,
        &stop,
    );
    stop.store(true, Ordering::SeqCst);
    let joined = responder
        .join()
        .map_err(|_| IpcBenchError::Responder("panicked".into()))?;
    let summary = result?;
    joined?;
    summary.ok_or(IpcBenchError::Responder("no round trips recorded".into()))
}

struct Ports<const O: usize, const I: usize> {
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u64; O], ()>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u64; I], ()>,
    notifier: Option<iceoryx2::port::notifier::Notifier<ipc::Service>>,
    listener: Option<iceoryx2::port::listener::Listener<ipc::Service>>,
}

fn open_ports<const O: usize, const I: usize>(
    node: &Node<ipc::Service>,
    out_name: &str,
    in_name: &str,
    wake: Wake,
) -> Result<Ports<O, I>, IpcBenchError> {
    let out = node
        .service_builder(&service_name(out_name)?)
        .publish_subscribe::<[u64; O]>()
        .open_or_create()
        .map_err(iox(format!("pubsub {out_name}")))?;
    let inp = node
        .service_builder(&service_name(in_name)?)
        .publish_subscribe::<[u64; I]>()
        .open_or_create()
        .map_err(iox(format!("pubsub {in_name}")))?;
    let publisher = out
        .publisher_builder()
        .create()
        .map_err(iox(format!("publisher {out_name}")))?;
    let subscriber = inp
        .subscriber_builder()
        .create()
        .map_err(iox(format!("subscriber {in_name}")))?;
    let (notifier, listener) = match wake {
        Wake::BusyPoll => (None, None),
        Wake::Event => {
            let out_ev_name = format!("{out_name}/ev");
            let in_ev_name = format!("{in_name}/ev");
            let out_ev = node
                .service_builder(&service_name(&out_ev_name)?)
                .event()
                .open_or_create()
                .map_err(iox(format!("event {out_ev_name}")))?;
            let in_ev = node
                .service_builder(&service_name(&in_ev_name)?)
                .event()
                .open_or_create()
                .map_err(iox(format!("event {in_ev_name}")))?;
            (
                Some(
                    out_ev
                        .notifier_builder()
                        .create()
                        .map_err(iox(format!("notifier {out_ev_name}")))?,
                ),
                Some(
                    in_ev
                        .listener_builder()
                        .create()
                        .map_err(iox(format!("listener {in_ev_name}")))?,
                ),
            )
        }
    };
    Ok(Ports {
        publisher,
        subscriber,
        notifier,
        listener,
    })
}

fn send<const O: usize, const I: usize>(
    ports: &Ports<O, I>,
    payload: [u64; O],
) -> Result<(), IpcBenchError> {
    let sample = ports
        .publisher
        .loan_uninit()
        .map_err(iox("publisher loan"))?;
    sample
        .write_payload(payload)
        .send()
        .map_err(iox("publisher send"))?;
    if let Some(n) = &ports.notifier {
        n.notify().map_err(iox("notify"))?;
    }
    Ok(())
}

/// Waits until `pred` accepts a received payload, or `deadline_ns` passes (returns `None`).
fn receive_until<const O: usize, const I: usize>(
    ports: &Ports<O, I>,
    waitset: Option<&WaitSet<ipc::Service>>,
    deadline_ns: u64,
    stop: &AtomicBool,
    mut pred: impl FnMut(&[u64; I]) -> bool,
) -> Result<Option<[u64; I]>, IpcBenchError> {
    loop {
        while let Some(sample) = ports.subscriber.receive().map_err(iox("receive"))? {
            if pred(&sample) {
                return Ok(Some(*sample));
            }
        }
        if stop.load(Ordering::Relaxed) || monotonic_ns() > deadline_ns {
            return Ok(None);
        }
        match (waitset, &ports.listener) {
            (Some(ws), Some(listener)) => {
                ws.wait_and_process_once_with_timeout(
                    |_| {
                        // drain the notification so the fd stops being readable
                        let _ = listener.try_wait(|_| {});
                        CallbackProgression::Continue
                    },
                    Duration::from_millis(50),
                )
                .map_err(iox("waitset wait"))?;
            }
            _ => std::hint::spin_loop(),
        }
    }
}

fn make_waitset(wake: Wake) -> Result<Option<WaitSet<ipc::Service>>, IpcBenchError> {
    match wake {
        Wake::BusyPoll => Ok(None),
        Wake::Event => Ok(Some(
            WaitSetBuilder::new()
                .signal_handling_mode(SignalHandlingMode::Disabled)
                .create::<ipc::Service>()
                .map_err(iox("waitset create"))?,
        )),
    }
}

fn respond<const A: usize, const B: usize>(
    ping_name: &str,
    pong_name: &str,
    wake: Wake,
    ready: &Barrier,
    stop: &AtomicBool,
) -> Result<(), IpcBenchError> {
    let setup = node().and_then(|n| Ok((open_ports::<B, A>(&n, pong_name, ping_name, wake)?, n)));
    ready.wait();
    let (ports, _node) = setup?;
    let waitset = make_waitset(wake)?;
    let _guard = match (&waitset, &ports.listener) {
        (Some(ws), Some(l)) => Some(ws.attach_notification(l).map_err(iox("attach"))?),
        _ => None,
    };
    while !stop.load(Ordering::Relaxed) {
        let deadline = monotonic_ns() + 100_000_000;
        if let Some(p) = receive_until(&ports, waitset.as_ref(), deadline, stop, |_| true)? {
            let mut reply = [0u64; B];
            let n = A.min(B);
            reply[..n].copy_from_slice(&p[..n]);
            send(&ports, reply)?;
        }
    }
    Ok(())
}

fn initiate<const A: usize, const B: usize>(
    ping_name: &str,
    pong_name: &str,
    wake: Wake,
    round_trips: u64,
    warmup: u64,
    ready: &Barrier,
    stop: &AtomicBool,
) -> Result<Option<Summary>, IpcBenchError> {
    let setup = node().and_then(|n| Ok((open_ports::<A, B>(&n, ping_name, pong_name, wake)?, n)));
    ready.wait();
    let (ports, _node) = setup?;
    let waitset = make_waitset(wake)?;
    let _guard = match (&waitset, &ports.listener) {
        (Some(ws), Some(l)) => Some(ws.attach_notification(l).map_err(iox("attach"))?),
        _ => None,
    };
    let mut rec = Recorder::new();
    let timeout_ns = REPLY_TIMEOUT.as_nanos() as u64;
    let never = AtomicBool::new(false);
    for seq in 0..warmup + round_trips {
        let mut payload = [0u64; A];
        let t0 = monotonic_ns();
        payload[0] = seq;
        if A > 1 && B > 1 {
            payload[1] = t0;
        }
        send(&ports, payload)?;
        let got = receive_until(&ports, waitset.as_ref(), t0 + timeout_ns, &never, |p| {
            p[0] == seq
        })?;
        let t1 = monotonic_ns();
        if got.is_none() || stop.load(Ordering::Relaxed) {
            return Err(IpcBenchError::Timeout {
                seq,
                timeout_ms: REPLY_TIMEOUT.as_millis() as u64,
                what: format!("bare ping-pong {}/{} B {}", 8 * A, 8 * B, wake.label()),
            });
        }
        if seq >= warmup {
            rec.record_ns(t1 - t0);
        }
    }
    Ok(rec.summary())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn busy_poll_round_trips_are_all_recorded() {
        let s = ping_pong::<4, 6>(50, 5, Wake::BusyPoll).expect("ping-pong");
        assert_eq!(s.count, 50);
        assert!(s.p50_ns > 0 && s.p50_ns <= s.max_ns);
    }

    #[test]
    fn event_driven_round_trips_are_all_recorded() {
        let s = ping_pong::<6, 4>(50, 5, Wake::Event).expect("ping-pong");
        assert_eq!(s.count, 50);
    }

    #[test]
    fn unique_stems_differ() {
        assert_ne!(unique_stem("x"), unique_stem("x"));
    }
}
