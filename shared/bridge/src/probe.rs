//! The bare Zenoh ping-pong the benches compare the bridge with: the same session
//! configuration (QUIC stream + datagram links, mutual TLS, ACL limited to the probe keys) and
//! the same publisher QoS, a payload the size of an operator-command frame, no iceoryx2 and no
//! bridge logic. One side echoes every ping at once from the subscriber callback; the other
//! sends at a fixed rate and measures round trips on its own clock.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::sync_channel;
use std::sync::Arc;
use std::time::Duration;

use zenoh::Wait;

use crate::bridge::RunPercentiles;
use crate::config::BridgeConfig;
use crate::hsc::{mono_now_ns, sleep_until_mono_ns};
use crate::shell::zenoh::{control_publisher, open_session, ZenohError};
use crate::wire::{COMMAND_PAYLOAD_LEN, HEADER_LEN};
use crate::zconfig::AclScope;

/// Probe payload length: the size of an operator-command frame, bytes.
pub const PROBE_LEN: usize = HEADER_LEN + COMMAND_PAYLOAD_LEN;

/// Why a probe failed.
#[derive(Debug, thiserror::Error)]
pub enum ProbeError {
    /// Zenoh.
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    /// The peer never answered.
    #[error("no echo within {0:?}: is `hsc-link probe echo` running on the other side?")]
    NoPeer(Duration),
}

/// What a ping run measured.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ProbeSummary {
    /// Pings sent while measuring.
    pub sent: u64,
    /// Replies received while measuring.
    pub received: u64,
    /// Round trips, ns.
    pub rtt: RunPercentiles,
    /// Time until the first echo (link set-up), s.
    pub first_echo_s: f64,
}

/// Echoes every ping until `stop` is raised or `duration_ns` passes; returns how many.
pub fn echo(
    cfg: &BridgeConfig,
    stop: Arc<AtomicBool>,
    duration_ns: Option<u64>,
) -> Result<u64, ProbeError> {
    let session = open_session(cfg, AclScope::Probe)?;
    let keys = cfg.keys();
    let publisher = control_publisher(&session, keys.probe_out(cfg.side))?;
    let echoed = Arc::new(AtomicU64::new(0));
    let counter = echoed.clone();
    let peer_key = keys.probe_out(cfg.side.peer()).to_string();
    let _sub = session
        .declare_subscriber(peer_key.clone())
        .callback(move |sample| {
            let bytes = sample.payload().to_bytes();
            if publisher.put(&bytes[..]).wait().is_ok() {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| ZenohError::Declare {
            what: "subscriber",
            key: peer_key,
            reason: e.to_string(),
        })?;
    let end = duration_ns.map(|d| mono_now_ns() + d);
    while !stop.load(Ordering::SeqCst) && end.is_none_or(|e| mono_now_ns() < e) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let n = echoed.load(Ordering::Relaxed);
    let _ = session.close().wait();
    Ok(n)
}

/// Sends `count` pings at `rate_hz` (after a first echo within `peer_timeout`) and measures
/// their round trips.
pub fn ping(
    cfg: &BridgeConfig,
    rate_hz: f64,
    count: u64,
    peer_timeout: Duration,
) -> Result<ProbeSummary, ProbeError> {
    let session = open_session(cfg, AclScope::Probe)?;
    let keys = cfg.keys();
    let publisher = control_publisher(&session, keys.probe_out(cfg.side))?;
    let (tx, rx) = sync_channel::<(u64, u64)>(1024);
    let peer_key = keys.probe_out(cfg.side.peer()).to_string();
    let _sub = session
        .declare_subscriber(peer_key.clone())
        .callback(move |sample| {
            let at = mono_now_ns();
            let bytes = sample.payload().to_bytes();
            if bytes.len() >= 8 {
                let mut id = [0u8; 8];
                id.copy_from_slice(&bytes[..8]);
                let _ = tx.try_send((u64::from_le_bytes(id), at));
            }
        })
        .wait()
        .map_err(|e| ZenohError::Declare {
            what: "subscriber",
            key: peer_key,
            reason: e.to_string(),
        })?;
    let period_ns = (1e9 / rate_hz.max(0.1)).round() as u64;
    const RING: usize = 4096;
    let mut sent_at = vec![0u64; RING];
    let mut payload = [0u8; PROBE_LEN];
    let mut send = |id: u64, sent_at: &mut [u64]| {
        let t0 = mono_now_ns();
        payload[..8].copy_from_slice(&id.to_le_bytes());
        payload[8..16].copy_from_slice(&t0.to_le_bytes());
        sent_at[(id as usize) % RING] = t0;
        let _ = publisher.put(&payload[..]).wait();
    };
    // Link set-up: ping until the first echo.
    let start = mono_now_ns();
    let mut id = 0u64;
    loop {
        send(id, &mut sent_at);
        id += 1;
        if rx.recv_timeout(Duration::from_nanos(period_ns)).is_ok() {
            break;
        }
        if mono_now_ns() - start > peer_timeout.as_nanos() as u64 {
            let _ = session.close().wait();
            return Err(ProbeError::NoPeer(peer_timeout));
        }
    }
    let first_echo_s = (mono_now_ns() - start) as f64 * 1e-9;
    std::thread::sleep(Duration::from_millis(200));
    while rx.try_recv().is_ok() {}
    let first = id;
    let mut hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1_000, 60_000_000_000, 3)
        .expect("constant bounds are valid");
    let record = |rid: u64, at: u64, sent_at: &[u64], hist: &mut hdrhistogram::Histogram<u64>| {
        if rid >= first && rid < first + count {
            let t0 = sent_at[(rid as usize) % RING];
            let _ = hist.record(at.saturating_sub(t0).clamp(1_000, 60_000_000_000));
        }
    };
    let t_start = mono_now_ns();
    for k in 0..count {
        sleep_until_mono_ns(t_start + k * period_ns);
        while let Ok((rid, at)) = rx.try_recv() {
            record(rid, at, &sent_at, &mut hist);
        }
        send(first + k, &mut sent_at);
    }
    let drain_end = mono_now_ns() + 1_000_000_000;
    while let Ok((rid, at)) = rx.recv_timeout(Duration::from_nanos(
        drain_end.saturating_sub(mono_now_ns()).max(1),
    )) {
        record(rid, at, &sent_at, &mut hist);
        if hist.len() >= count {
            break;
        }
    }
    let _ = session.close().wait();
    Ok(ProbeSummary {
        sent: count,
        received: hist.len(),
        rtt: RunPercentiles {
            count: hist.len(),
            p50_ns: if hist.is_empty() {
                0
            } else {
                hist.value_at_quantile(0.5)
            },
            p99_ns: if hist.is_empty() {
                0
            } else {
                hist.value_at_quantile(0.99)
            },
            max_ns: hist.max(),
        },
        first_echo_s,
    })
}
