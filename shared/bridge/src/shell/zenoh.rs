//! The Zenoh side of a bridge: opens the session from [`crate::zconfig`], declares the
//! publishers (best effort, congestion control Drop, real-time priority, express) and the
//! subscribers, and watches the links to log each authenticated peer identity (and to log and
//! count identities the access control list refuses). Received frames are copied into fixed
//! buffers and handed to the publishing thread through a bounded queue; a full queue drops the
//! frame and counts it.

use std::sync::atomic::{AtomicI64, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::sync::Arc;

use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::qos::{CongestionControl, Priority, Reliability};
use zenoh::sample::SampleKind;
use zenoh::session::LinkEvent;
use zenoh::{Session, Wait};

use crate::clock::WireClock;
use crate::config::BridgeConfig;
use crate::downlink::KeyClass;
use crate::side::Side;
use crate::wire::MAX_FRAME_LEN;
use crate::zconfig::{session_config, AclScope};

/// Why the Zenoh side failed.
#[derive(Debug, thiserror::Error)]
pub enum ZenohError {
    /// The generated configuration was refused (a bug, or an endpoint Zenoh cannot parse).
    #[error("zenoh configuration: {0}")]
    Config(String),
    /// The session could not be opened (e.g. the listen address is in use).
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
    /// A publisher, subscriber or listener could not be declared.
    #[error("cannot declare {what} on {key}: {reason}")]
    Declare {
        /// publisher, subscriber, link listener.
        what: &'static str,
        /// Key expression.
        key: String,
        /// Zenoh's error.
        reason: String,
    },
    /// A put failed.
    #[error("put on {key}: {reason}")]
    Put {
        /// Key expression.
        key: String,
        /// Zenoh's error.
        reason: String,
    },
}

/// A frame as received, in a fixed buffer.
#[derive(Debug, Clone, Copy)]
pub struct RawFrame {
    /// The key it arrived on.
    pub key: KeyClass,
    /// Its length (may exceed the buffer: then only the length is meaningful).
    pub len: usize,
    /// The bytes (first `min(len, MAX_FRAME_LEN)`).
    pub bytes: [u8; MAX_FRAME_LEN],
    /// Our wire clock when the callback ran, ns.
    pub arrival_ns: u64,
}

impl RawFrame {
    /// The frame's bytes, or `None` when it was longer than any valid frame.
    pub fn payload(&self) -> Option<&[u8]> {
        (self.len <= MAX_FRAME_LEN).then(|| &self.bytes[..self.len])
    }
}

/// Counters the Zenoh callbacks update.
#[derive(Debug, Default)]
pub struct ZenohCounters {
    /// Frames dropped because the queue to the publishing thread was full.
    pub rx_queue_full: AtomicU64,
    /// Links opened to allowed identities.
    pub links_up: AtomicU64,
    /// Links closed.
    pub links_down: AtomicU64,
    /// Links from identities the ACL refuses (wrong role, unknown device, no certificate).
    pub refused_identities: AtomicU64,
    /// Allowed links open now.
    pub allowed_links_open: AtomicI64,
}

/// Why an identity is refused, for the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Refusal {
    /// The link has no certificate identity.
    NoCertificate,
    /// The CN is not an identity of the peer's role.
    WrongRole(String),
    /// The CN has the right role but is not listed in `peer.common_names`.
    NotListed,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::NoCertificate => f.write_str("the link carries no certificate identity"),
            Refusal::WrongRole(e) => write!(f, "wrong role: {e}"),
            Refusal::NotListed => f.write_str("not listed in peer.common_names"),
        }
    }
}

/// Classifies the identity of a new link.
pub fn classify_identity(
    cn: Option<&str>,
    peer_role: Side,
    allowed: &[String],
) -> Result<(), Refusal> {
    let cn = cn.ok_or(Refusal::NoCertificate)?;
    crate::tls::check_role(cn, peer_role).map_err(|e| Refusal::WrongRole(e.to_string()))?;
    if !allowed.iter().any(|a| a == cn) {
        return Err(Refusal::NotListed);
    }
    Ok(())
}

/// The opened Zenoh side.
pub struct ZenohLink {
    session: Session,
    data: Publisher<'static>,
    heartbeat: Publisher<'static>,
    data_key: String,
    heartbeat_key: String,
    _subscribers: Vec<Subscriber<()>>,
    _links: zenoh::session::LinkEventsListener<()>,
    counters: Arc<ZenohCounters>,
}

impl std::fmt::Debug for ZenohLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ZenohLink")
            .field("data_key", &self.data_key)
            .finish_non_exhaustive()
    }
}

/// Declares a publisher with the control-data QoS.
pub fn control_publisher(session: &Session, key: &str) -> Result<Publisher<'static>, ZenohError> {
    session
        .declare_publisher(key.to_string())
        .congestion_control(CongestionControl::Drop)
        .priority(Priority::RealTime)
        .express(true)
        .reliability(Reliability::BestEffort)
        .wait()
        .map_err(|e| ZenohError::Declare {
            what: "publisher",
            key: key.to_string(),
            reason: e.to_string(),
        })
}

/// Opens a session with the configuration of `cfg` and `scope`.
pub fn open_session(cfg: &BridgeConfig, scope: AclScope) -> Result<Session, ZenohError> {
    let json = session_config(cfg, scope).to_string();
    let zcfg = zenoh::Config::from_json5(&json).map_err(|e| ZenohError::Config(e.to_string()))?;
    zenoh::open(zcfg)
        .wait()
        .map_err(|e| ZenohError::Open(e.to_string()))
}

/// Watches links: logs allowed identities, logs and counts refused ones.
pub fn watch_links(
    session: &Session,
    peer_role: Side,
    allowed: Vec<String>,
    counters: Arc<ZenohCounters>,
) -> Result<zenoh::session::LinkEventsListener<()>, ZenohError> {
    session
        .info()
        .link_events_listener()
        .history(true)
        .callback(move |ev: LinkEvent| {
            let link = ev.link();
            let cn = link.auth_identifier();
            let verdict = classify_identity(cn, peer_role, &allowed);
            let rel = match link.reliability() {
                Some(Reliability::BestEffort) => "datagram",
                Some(Reliability::Reliable) => "stream",
                None => "?",
            };
            match (ev.kind(), verdict) {
                (SampleKind::Put, Ok(())) => {
                    counters.links_up.fetch_add(1, Ordering::Relaxed);
                    counters.allowed_links_open.fetch_add(1, Ordering::Relaxed);
                    tracing::info!(
                        "link up: peer {} ({rel}) {} -> {}, zid {}",
                        cn.unwrap_or("-"),
                        link.src(),
                        link.dst(),
                        link.zid()
                    );
                }
                (SampleKind::Put, Err(reason)) => {
                    counters.refused_identities.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(
                        "refused peer identity {:?} on {} -> {} (zid {}): {reason}; the access control list denies all its traffic",
                        cn.unwrap_or("-"),
                        link.src(),
                        link.dst(),
                        link.zid()
                    );
                }
                (SampleKind::Delete, verdict) => {
                    counters.links_down.fetch_add(1, Ordering::Relaxed);
                    if verdict.is_ok() {
                        counters.allowed_links_open.fetch_sub(1, Ordering::Relaxed);
                    }
                    tracing::info!("link down: peer {} ({rel})", cn.unwrap_or("-"));
                }
            }
        })
        .wait()
        .map_err(|e| ZenohError::Declare {
            what: "link listener",
            key: "-".into(),
            reason: e.to_string(),
        })
}

fn subscribe(
    session: &Session,
    key: &str,
    class: KeyClass,
    clock: WireClock,
    tx: SyncSender<RawFrame>,
    counters: Arc<ZenohCounters>,
) -> Result<Subscriber<()>, ZenohError> {
    session
        .declare_subscriber(key.to_string())
        .callback(move |sample| {
            let arrival_ns = clock.now_ns();
            let bytes = sample.payload().to_bytes();
            let mut raw = RawFrame {
                key: class,
                len: bytes.len(),
                bytes: [0u8; MAX_FRAME_LEN],
                arrival_ns,
            };
            let n = bytes.len().min(MAX_FRAME_LEN);
            raw.bytes[..n].copy_from_slice(&bytes[..n]);
            if let Err(TrySendError::Full(_)) = tx.try_send(raw) {
                counters.rx_queue_full.fetch_add(1, Ordering::Relaxed);
            }
        })
        .wait()
        .map_err(|e| ZenohError::Declare {
            what: "subscriber",
            key: key.to_string(),
            reason: e.to_string(),
        })
}

impl ZenohLink {
    /// Opens the bridge's Zenoh side; received frames go to `tx`, stamped with `clock`.
    pub fn open(
        cfg: &BridgeConfig,
        clock: WireClock,
        tx: SyncSender<RawFrame>,
    ) -> Result<Self, ZenohError> {
        let session = open_session(cfg, AclScope::Bridge)?;
        let keys = cfg.keys();
        let side = cfg.side;
        let counters = Arc::new(ZenohCounters::default());
        let links = watch_links(
            &session,
            side.peer(),
            cfg.peer.common_names.clone(),
            counters.clone(),
        )?;
        let data_key = keys.data_out(side).to_string();
        let heartbeat_key = keys.heartbeat_out(side).to_string();
        let data = control_publisher(&session, &data_key)?;
        let heartbeat = control_publisher(&session, &heartbeat_key)?;
        let subs = vec![
            subscribe(
                &session,
                keys.data_out(side.peer()),
                KeyClass::Data,
                clock,
                tx.clone(),
                counters.clone(),
            )?,
            subscribe(
                &session,
                keys.heartbeat_out(side.peer()),
                KeyClass::Heartbeat,
                clock,
                tx,
                counters.clone(),
            )?,
        ];
        Ok(Self {
            session,
            data,
            heartbeat,
            data_key,
            heartbeat_key,
            _subscribers: subs,
            _links: links,
            counters,
        })
    }

    /// Counters updated by the callbacks.
    pub fn counters(&self) -> &Arc<ZenohCounters> {
        &self.counters
    }

    /// Puts a data frame.
    pub fn put_data(&self, frame: &[u8]) -> Result<(), ZenohError> {
        self.data.put(frame).wait().map_err(|e| ZenohError::Put {
            key: self.data_key.clone(),
            reason: e.to_string(),
        })
    }

    /// Puts a heartbeat frame.
    pub fn put_heartbeat(&self, frame: &[u8]) -> Result<(), ZenohError> {
        self.heartbeat
            .put(frame)
            .wait()
            .map_err(|e| ZenohError::Put {
                key: self.heartbeat_key.clone(),
                reason: e.to_string(),
            })
    }

    /// Closes the session.
    pub fn close(self) {
        let _ = self.session.close().wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identities_are_classified_with_a_reason() {
        let allowed = vec!["vehicle.car".to_string()];
        assert!(classify_identity(Some("vehicle.car"), Side::Vehicle, &allowed).is_ok());
        assert_eq!(
            classify_identity(None, Side::Vehicle, &allowed),
            Err(Refusal::NoCertificate)
        );
        assert!(matches!(
            classify_identity(Some("station.car"), Side::Vehicle, &allowed),
            Err(Refusal::WrongRole(_))
        ));
        assert_eq!(
            classify_identity(Some("vehicle.other"), Side::Vehicle, &allowed),
            Err(Refusal::NotListed)
        );
    }
}
