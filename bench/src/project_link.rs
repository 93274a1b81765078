//! Benches over the project's own link: `hsc_ipc::node::{IpcNode, LinkSender, LinkReceiver}` on the
//! services `shared::link::{OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE}` with the QoS both
//! processes request (`hsc_ipc::qos::link_qos`), carrying `OperatorCommand` out and
//! `VehicleState` back.
//!
//! - [`round_trip`]: master -> slave -> master with zero injected delay; the "slave" thread echoes
//!   the command's seq in `VehicleState::applied_command_seq`. Busy-poll, or event-driven: each
//!   side sleeps on its receive service's wake-up event (`hsc_ipc::wake`), which the peer's
//!   `LinkSender` notifies after each send.
//! - [`delay_accuracy`]: a 50 Hz command stream through the receiver's DelayLine, drained at
//!   the slave's receive-poll rate and at each held sample's release time; measured delay =
//!   delivery time - source stamp.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Barrier};

use hsc_ipc::node::{IpcNode, LinkReceiver, LinkSender};
use hsc_ipc::qos::link_qos;
use hsc_ipc::wake::WakeListener;
use iceoryx2::prelude::*;
use shared::clock::monotonic_ns;
use shared::config::Rates;
use shared::delay_line::DelayProfile;
use shared::link::{LinkConfig, OPERATOR_COMMAND_SERVICE, VEHICLE_STATE_SERVICE};
use shared::messages::{OperatorCommand, VehicleState};
use shared::state::FullState;

use crate::clock::sleep_until_ns;
use crate::ipc_bare::{IpcBenchError, Wake, REPLY_TIMEOUT};
use crate::stats::{Recorder, Summary};

/// The longest an event-driven side sleeps before it checks its stop flag or timeout, ns.
const WAKE_TIMEOUT_NS: u64 = 50_000_000;

/// Bytes of `OperatorCommand` (the outbound payload).
pub const COMMAND_BYTES: usize = std::mem::size_of::<OperatorCommand>();
/// Bytes of `VehicleState` (the return payload).
pub const STATE_BYTES: usize = std::mem::size_of::<VehicleState>();

/// The start of every iceoryx2 prefix this process uses.
pub fn own_prefix_start() -> String {
    format!("hscbench_{}_", std::process::id())
}

/// A fresh iceoryx2 prefix for one bench run (only `[A-Za-z0-9_.-]`), so runs never collide.
pub fn unique_prefix(what: &str) -> String {
    static N: AtomicU64 = AtomicU64::new(0);
    format!(
        "{}{}_{what}",
        own_prefix_start(),
        N.fetch_add(1, Ordering::Relaxed)
    )
}

fn map_ipc(e: hsc_ipc::node::IpcError) -> IpcBenchError {
    IpcBenchError::Iceoryx {
        what: "project link".into(),
        detail: e.to_string(),
    }
}

struct Side<
    O: std::fmt::Debug + ZeroCopySend + 'static,
    I: std::fmt::Debug + ZeroCopySend + 'static,
> {
    _node: IpcNode,
    tx: LinkSender<O>,
    rx: LinkReceiver<I>,
    wake: Option<WakeListener>,
}

fn open_side<O, I>(
    prefix: &str,
    node_name: &str,
    out_service: &str,
    in_service: &str,
    in_profile: DelayProfile,
    wake: Wake,
) -> Result<Side<O, I>, IpcBenchError>
where
    O: std::fmt::Debug + ZeroCopySend + Copy + 'static,
    I: std::fmt::Debug + ZeroCopySend + shared::messages::Stamped + 'static,
{
    let qos = link_qos(&LinkConfig::default(), Rates::default().master_hz);
    let node = IpcNode::new(prefix, node_name).map_err(map_ipc)?;
    let tx = node.sender::<O>(out_service, &qos).map_err(map_ipc)?;
    let rx = node
        .receiver::<I>(in_service, &qos, in_profile, 1)
        .map_err(map_ipc)?;
    let wake = match wake {
        Wake::BusyPoll => None,
        Wake::Event => Some(node.wake_listener(in_service, &qos).map_err(map_ipc)?),
    };
    Ok(Side {
        _node: node,
        tx,
        rx,
        wake,
    })
}

/// Round trips master -> slave -> master through the project's link with zero injected delay.
pub fn round_trip(round_trips: u64, warmup: u64, wake: Wake) -> Result<Summary, IpcBenchError> {
    let prefix = unique_prefix(&format!("rt_{}", wake.id()));
    let ready = Arc::new(Barrier::new(2));
    let stop = Arc::new(AtomicBool::new(false));
    let slave = {
        let (prefix, ready, stop) = (prefix.clone(), ready.clone(), stop.clone());
        std::thread::spawn(move || -> Result<(), IpcBenchError> {
            let side = open_side::<VehicleState, OperatorCommand>(
                &prefix,
                "bench_slave",
                VEHICLE_STATE_SERVICE,
                OPERATOR_COMMAND_SERVICE,
                DelayProfile::default(),
                wake,
            );
            ready.wait();
            let mut side = side?;
            let mut seq = 0u64;
            while !stop.load(Ordering::Relaxed) {
                side.rx.pump().map_err(map_ipc)?;
                let mut echoed = false;
                while let Some(r) = side.rx.pop_due(monotonic_ns()) {
                    let cmd: OperatorCommand = *r.item.payload();
                    seq += 1;
                    side.tx
                        .send(VehicleState {
                            seq,
                            stamp_ns: monotonic_ns(),
                            applied_command_seq: cmd.seq,
                            state: FullState {
                                v_mps: cmd.speed_ref_mps,
                                ..Default::default()
                            },
                            ..VehicleState::default()
                        })
                        .map_err(map_ipc)?;
                    echoed = true;
                }
                if !echoed {
                    match &side.wake {
                        Some(w) => {
                            w.wait_ns(WAKE_TIMEOUT_NS).map_err(map_ipc)?;
                        }
                        None => std::hint::spin_loop(),
                    }
                }
            }
            Ok(())
        })
    };
    let result = (|| -> Result<Option<Summary>, IpcBenchError> {
        let side = open_side::<OperatorCommand, VehicleState>(
            &prefix,
            "bench_master",
            OPERATOR_COMMAND_SERVICE,
            VEHICLE_STATE_SERVICE,
            DelayProfile::default(),
            wake,
        );
        ready.wait();
        let mut side = side?;
        let mut rec = Recorder::new();
        let timeout_ns = REPLY_TIMEOUT.as_nanos() as u64;
        for seq in 1..=warmup + round_trips {
            let t0 = monotonic_ns();
            side.tx
                .send(OperatorCommand {
                    seq,
                    stamp_ns: t0,
                    f1_n: 1.0,
                    speed_ref_mps: 0.5,
                    ..OperatorCommand::default()
                })
                .map_err(map_ipc)?;
            'wait: loop {
                side.rx.pump().map_err(map_ipc)?;
                while let Some(r) = side.rx.pop_due(monotonic_ns()) {
                    if r.item.payload().applied_command_seq == seq {
                        break 'wait;
                    }
                }
                if monotonic_ns() > t0 + timeout_ns {
                    return Err(IpcBenchError::Timeout {
                        seq,
                        timeout_ms: REPLY_TIMEOUT.as_millis() as u64,
                        what: format!("project round trip {}", wake.label()),
                    });
                }
                match &side.wake {
                    Some(w) => {
                        w.wait_ns(WAKE_TIMEOUT_NS).map_err(map_ipc)?;
                    }
                    None => std::hint::spin_loop(),
                }
            }
            let t1 = monotonic_ns();
            if seq > warmup {
                rec.record_ns(t1 - t0);
            }
        }
        Ok(rec.summary())
    })();
    stop.store(true, Ordering::SeqCst);
    let joined = slave
        .join()
        .map_err(|_| IpcBenchError::Responder("slave thread panicked".into()));
    crate::procs::remove_own_iceoryx2_segments(&prefix);
    let joined = joined?;
    let summary = result?;
    joined?;
    summary.ok_or(IpcBenchError::Responder("no round trips recorded".into()))
}

/// Result of one DelayLine accuracy run.
#[derive(Debug, Clone)]
pub struct DelayRun {
    /// Measured delay (release - source stamp) per delivered command.
    pub measured: Option<Summary>,
    /// Commands sent.
    pub sent: u64,
    /// Commands delivered.
    pub delivered: u64,
    /// Commands the receiver counted lost (should be 0).
    pub lost: u64,
    /// Receive-poll period used, ns.
    pub poll_period_ns: u64,
}

/// Streams commands at 50 Hz for `duration_s` (plus the delay to drain) through a receiver whose
/// DelayLine injects `delay_ms`, drained as the slave does: every
/// `Rates::default().receive_poll_period_ns()` on an absolute schedule and at the release time
/// of the next held sample.
pub fn delay_accuracy(delay_ms: f64, duration_s: f64) -> Result<DelayRun, IpcBenchError> {
    let rates = Rates::default();
    let prefix = unique_prefix(&format!("delay{}", delay_ms as u64));
    let period_ns = rates.master_period_ns();
    let n = ((duration_s.max(0.0) * 1e9) / period_ns as f64).ceil() as u64;
    let ready = Arc::new(Barrier::new(2));
    let done = Arc::new(AtomicBool::new(false));
    let sender = {
        let (prefix, ready, done) = (prefix.clone(), ready.clone(), done.clone());
        std::thread::spawn(move || -> Result<u64, IpcBenchError> {
            let qos = link_qos(&LinkConfig::default(), rates.master_hz);
            let setup = IpcNode::new(&prefix, "bench_master").and_then(|node| {
                let tx = node.sender::<OperatorCommand>(OPERATOR_COMMAND_SERVICE, &qos)?;
                Ok((node, tx))
            });
            ready.wait();
            let (_node, mut tx) = setup.map_err(map_ipc)?;
            let mut deadline = monotonic_ns() + period_ns;
            for seq in 1..=n {
                sleep_until_ns(deadline);
                deadline += period_ns;
                tx.send(OperatorCommand {
                    seq,
                    stamp_ns: monotonic_ns(),
                    ..OperatorCommand::default()
                })
                .map_err(map_ipc)?;
            }
            done.store(true, Ordering::SeqCst);
            Ok(n)
        })
    };
    let result = (|| -> Result<DelayRun, IpcBenchError> {
        let qos = link_qos(&LinkConfig::default(), rates.master_hz);
        let profile = DelayProfile {
            delay_ms,
            ..DelayProfile::default()
        };
        let setup = IpcNode::new(&prefix, "bench_slave").and_then(|node| {
            let rx =
                node.receiver::<OperatorCommand>(OPERATOR_COMMAND_SERVICE, &qos, profile, 7)?;
            Ok((node, rx))
        });
        ready.wait();
        let (_node, mut rx) = setup.map_err(map_ipc)?;
        let poll_ns = rates.receive_poll_period_ns();
        let mut rec = Recorder::new();
        let mut delivered = 0u64;
        let mut deadline = monotonic_ns();
        let mut drain_until: Option<u64> = None;
        let limit = monotonic_ns() + (duration_s * 1e9) as u64 + ms(delay_ms) + 5_000_000_000;
        loop {
            // as the slave: wake at the receive-poll rate and at the next held release time
            let wake = rx.next_release_ns().map_or(deadline, |r| r.min(deadline));
            sleep_until_ns(wake);
            if wake == deadline {
                deadline += poll_ns;
            }
            rx.pump().map_err(map_ipc)?;
            let now = monotonic_ns();
            while let Some(r) = rx.pop_due(now) {
                rec.record_ns(now.saturating_sub(r.stamp_ns));
                delivered += 1;
            }
            if drain_until.is_none() && done.load(Ordering::SeqCst) {
                drain_until = Some(now + ms(delay_ms) + 100_000_000);
            }
            if drain_until.is_some_and(|t| now > t) || now > limit {
                break;
            }
        }
        Ok(DelayRun {
            measured: rec.summary(),
            sent: 0,
            delivered,
            lost: rx.stats().lost(),
            poll_period_ns: poll_ns,
        })
    })();
    let sent = sender
        .join()
        .map_err(|_| IpcBenchError::Responder("sender thread panicked".into()));
    crate::procs::remove_own_iceoryx2_segments(&prefix);
    let sent = sent?;
    let mut run = result?;
    run.sent = sent?;
    Ok(run)
}

fn ms(v: f64) -> u64 {
    (v.max(0.0) * 1e6) as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_round_trip_records_every_round_trip() {
        let s = round_trip(30, 3, Wake::BusyPoll).expect("busy");
        assert_eq!(s.count, 30);
        let s = round_trip(30, 3, Wake::Event).expect("event");
        assert_eq!(s.count, 30);
    }

    #[test]
    fn delay_line_holds_commands_at_least_the_injected_delay() {
        let run = delay_accuracy(40.0, 0.3).expect("runs");
        assert_eq!(run.delivered, run.sent, "{run:?}");
        assert_eq!(run.lost, 0);
        let m = run.measured.expect("measured");
        // never released early; a late release is bounded by scheduling, not asserted here
        assert!(m.p50_ns >= 40_000_000 * 999 / 1000, "{m:?}");
    }

    #[test]
    fn payload_sizes_are_whole_words() {
        assert_eq!(COMMAND_BYTES % 8, 0);
        assert_eq!(STATE_BYTES % 8, 0);
    }
}
