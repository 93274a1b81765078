//! The receiving half of a bridge as a pure state machine: frames from the peer in, decisions
//! out. It decodes and checks each frame, tracks the peer (epoch, sequence, restarts, loss),
//! feeds the echoed stamps to the offset estimator, and restamps data messages onto our clock,
//! holding them back while no estimate exists. The shell does the I/O and publishes the results.

use std::marker::PhantomData;

use crate::message::LinkMessage;
use crate::restamp::{restamp, RestampPolicy};
use crate::sync::echo::LastPeerFrame;
use crate::sync::estimator::{sample_from_echo, EstimatorConfig, OffsetEstimate, OffsetEstimator};
use crate::sync::window::{Window, WindowSummary};
use crate::wire::{decode, FrameKind, MalformedReason, Payload};

/// Which key a frame arrived on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyClass {
    /// The peer's data key.
    Data,
    /// The peer's heartbeat key.
    Heartbeat,
}

/// Settings of a [`Downlink`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DownlinkConfig {
    /// Offset estimator.
    pub estimator: EstimatorConfig,
    /// Restamp policy.
    pub restamp: RestampPolicy,
    /// The peer counts as present while its last frame is younger than this, ns.
    pub peer_timeout_ns: u64,
    /// Echoes held longer than this are not used as samples, ns.
    pub max_echo_hold_ns: u64,
    /// Horizon of the round-trip, age and loss windows, ns.
    pub window_ns: u64,
}

impl Default for DownlinkConfig {
    fn default() -> Self {
        Self {
            estimator: EstimatorConfig::default(),
            restamp: RestampPolicy::default(),
            peer_timeout_ns: 500_000_000,
            max_echo_hold_ns: 1_000_000_000,
            window_ns: 5_000_000_000,
        }
    }
}

/// What became of one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome<M> {
    /// A data message restamped onto our clock: publish it.
    Forward(M),
    /// A heartbeat: clock information only.
    Consumed,
    /// A valid data message held back: no clock estimate yet.
    Held,
    /// Not a valid frame for this key.
    Malformed(MalformedReason),
    /// A frame of the peer's previous epoch (in flight across its restart).
    StaleEpoch,
}

/// The result of [`Downlink::on_frame`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Step<M> {
    /// The decision.
    pub outcome: Outcome<M>,
    /// What to echo back from now on (valid frames only).
    pub echo: Option<LastPeerFrame>,
    /// The peer restarted (new epoch) with this frame.
    pub peer_restarted: bool,
    /// The round trip this frame's echo measured, ns.
    pub rtt_ns: Option<u64>,
}

/// Counters since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct DownlinkCounters {
    /// Valid frames.
    pub frames_received: u64,
    /// Frames missing from the peer's sequence.
    pub frames_lost: u64,
    /// Frames that arrived after a later one (not forwarded twice; still forwarded once).
    pub frames_reordered: u64,
    /// Messages forwarded.
    pub forwarded: u64,
    /// Messages held back without an estimate.
    pub held_no_estimate: u64,
    /// Frames of the peer's previous epoch.
    pub stale_epoch: u64,
    /// Peer restarts.
    pub peer_restarts: u64,
    /// Round-trip samples used.
    pub rtt_samples: u64,
    /// Malformed frames per [`MalformedReason`] (index = `reason.index()`).
    pub malformed: [u64; MalformedReason::ALL.len()],
}

impl DownlinkCounters {
    /// All malformed frames.
    pub fn malformed_total(&self) -> u64 {
        self.malformed.iter().sum()
    }
}

/// The downlink's state at one instant (for the link statistics).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DownlinkSnapshot {
    /// Counters.
    pub counters: DownlinkCounters,
    /// Clock estimate, if any.
    pub estimate: Option<OffsetEstimate>,
    /// Round trips in the window, ns.
    pub rtt: WindowSummary,
    /// Ages of the forwarded messages at arrival, ns.
    pub rx_age: WindowSummary,
    /// Loss over the window, parts per million.
    pub loss_ppm: u32,
    /// Time since the last valid frame, ns (`None`: never).
    pub peer_silence_ns: Option<u64>,
    /// The peer is present (a frame within the peer timeout).
    pub peer_present: bool,
    /// The peer's epoch.
    pub peer_epoch: Option<u32>,
}

#[derive(Debug, Clone, Copy)]
struct Peer {
    epoch: u32,
    next_seq: u64,
}

const LOSS_BUCKETS: usize = 8;

/// The receiving state machine for messages of type `M` (see the module docs).
#[derive(Debug, Clone)]
pub struct Downlink<M> {
    cfg: DownlinkConfig,
    our_epoch: u32,
    estimator: OffsetEstimator,
    peer: Option<Peer>,
    retired_epoch: Option<u32>,
    last_frame_ns: Option<u64>,
    rtt: Window,
    age: Window,
    loss: [(u64, u64, u64); LOSS_BUCKETS], // (bucket index, received, lost)
    counters: DownlinkCounters,
    _m: PhantomData<M>,
}

impl<M: LinkMessage> Downlink<M> {
    /// A downlink of the bridge with epoch `our_epoch`.
    pub fn new(cfg: DownlinkConfig, our_epoch: u32) -> Self {
        Self {
            cfg,
            our_epoch,
            estimator: OffsetEstimator::new(cfg.estimator),
            peer: None,
            retired_epoch: None,
            last_frame_ns: None,
            rtt: Window::new(cfg.window_ns),
            age: Window::new(cfg.window_ns),
            loss: [(u64::MAX, 0, 0); LOSS_BUCKETS],
            counters: DownlinkCounters::default(),
            _m: PhantomData,
        }
    }

    /// Counters so far.
    pub fn counters(&self) -> &DownlinkCounters {
        &self.counters
    }

    /// Counts a frame too long to be decoded (the shell saw its length only).
    pub fn on_oversize(&mut self) {
        self.count_malformed(MalformedReason::Oversize);
    }

    fn count_malformed(&mut self, r: MalformedReason) {
        self.counters.malformed[r.index()] += 1;
    }

    fn loss_bucket(&mut self, at_ns: u64) -> &mut (u64, u64, u64) {
        let bucket_ns = (self.cfg.window_ns / (LOSS_BUCKETS as u64 - 1)).max(1);
        let index = at_ns / bucket_ns;
        let slot = &mut self.loss[(index % LOSS_BUCKETS as u64) as usize];
        if slot.0 != index {
            *slot = (index, 0, 0);
        }
        slot
    }

    /// Handles one frame that arrived on `key` at our time `arrival_ns`.
    pub fn on_frame(&mut self, key: KeyClass, bytes: &[u8], arrival_ns: u64) -> Step<M> {
        let none = |outcome| Step {
            outcome,
            echo: None,
            peer_restarted: false,
            rtt_ns: None,
        };
        let frame = match decode(bytes) {
            Ok(f) => f,
            Err(e) => {
                self.count_malformed(e.reason());
                return none(Outcome::Malformed(e.reason()));
            }
        };
        let expected = match key {
            KeyClass::Data => M::KIND,
            KeyClass::Heartbeat => FrameKind::Heartbeat,
        };
        if frame.payload.kind() != expected {
            self.count_malformed(MalformedReason::WrongKey);
            return none(Outcome::Malformed(MalformedReason::WrongKey));
        }
        let h = frame.header;
        if Some(h.epoch) == self.retired_epoch {
            self.counters.stale_epoch += 1;
            return none(Outcome::StaleEpoch);
        }
        let mut peer_restarted = false;
        let mut lost = 0;
        match &mut self.peer {
            Some(p) if p.epoch == h.epoch => {
                if h.tx_seq >= p.next_seq {
                    lost = h.tx_seq - p.next_seq;
                    p.next_seq = h.tx_seq + 1;
                } else {
                    self.counters.frames_reordered += 1;
                }
            }
            previous => {
                if let Some(old) = previous {
                    self.retired_epoch = Some(old.epoch);
                    self.counters.peer_restarts += 1;
                    peer_restarted = true;
                    self.estimator.reset();
                    self.rtt.clear();
                    self.age.clear();
                }
                *previous = Some(Peer {
                    epoch: h.epoch,
                    next_seq: h.tx_seq.wrapping_add(1),
                });
            }
        }
        self.counters.frames_lost += lost;
        self.loss_bucket(arrival_ns).2 += lost;
        self.counters.frames_received += 1;
        self.loss_bucket(arrival_ns).1 += 1;
        self.last_frame_ns = Some(arrival_ns);
        let mut rtt_ns = None;
        if let Some(e) = h.echo {
            if e.epoch == self.our_epoch && e.hold_ns <= self.cfg.max_echo_hold_ns {
                if let Some(s) = sample_from_echo(e.stamp_ns, arrival_ns, h.tx_stamp_ns, e.hold_ns)
                {
                    self.estimator.add(s);
                    self.rtt.push(arrival_ns, s.rtt_ns);
                    self.counters.rtt_samples += 1;
                    rtt_ns = Some(s.rtt_ns);
                }
            }
        }
        let echo = Some(LastPeerFrame {
            epoch: h.epoch,
            peer_stamp_ns: h.tx_stamp_ns,
            arrival_ns,
        });
        let outcome = match frame.payload {
            Payload::Heartbeat => Outcome::Consumed,
            ref p => match (M::from_payload(p), self.estimator.estimate(arrival_ns)) {
                (Some(msg), Some(est)) => {
                    let local = restamp(msg.stamp_ns(), arrival_ns, &est, &self.cfg.restamp);
                    self.age.push(arrival_ns, arrival_ns.wrapping_sub(local));
                    self.counters.forwarded += 1;
                    Outcome::Forward(msg.with_stamp(local))
                }
                (Some(_), None) => {
                    self.counters.held_no_estimate += 1;
                    Outcome::Held
                }
                (None, _) => {
                    // unreachable: the kind was checked above
                    self.count_malformed(MalformedReason::WrongKey);
                    Outcome::Malformed(MalformedReason::WrongKey)
                }
            },
        };
        Step {
            outcome,
            echo,
            peer_restarted,
            rtt_ns,
        }
    }

    /// The state at our time `now_ns`.
    pub fn snapshot(&self, now_ns: u64) -> DownlinkSnapshot {
        let silence = self.last_frame_ns.map(|t| now_ns.saturating_sub(t));
        let bucket_ns = (self.cfg.window_ns / (LOSS_BUCKETS as u64 - 1)).max(1);
        let now_index = now_ns / bucket_ns;
        let (mut rx, mut lost) = (0u64, 0u64);
        for &(index, r, l) in &self.loss {
            if index != u64::MAX && index <= now_index && index + LOSS_BUCKETS as u64 > now_index {
                rx += r;
                lost += l;
            }
        }
        let loss_ppm = if rx + lost == 0 {
            0
        } else {
            (lost as u128 * 1_000_000 / (rx + lost) as u128) as u32
        };
        DownlinkSnapshot {
            counters: self.counters,
            estimate: self.estimator.estimate(now_ns),
            rtt: self.rtt.summary(now_ns),
            rx_age: self.age.summary(now_ns),
            loss_ppm,
            peer_silence_ns: silence,
            peer_present: silence.is_some_and(|s| s <= self.cfg.peer_timeout_ns),
            peer_epoch: self.peer.map(|p| p.epoch),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hsc::OperatorCommand;
    use crate::wire::{encode, Echo, Frame, Header, MAX_FRAME_LEN};

    const MS: u64 = 1_000_000;
    const S: u64 = 1_000_000_000;
    const OURS: u32 = 11;

    fn bytes(epoch: u32, seq: u64, tx: u64, echo: Option<Echo>, payload: Payload) -> Vec<u8> {
        let mut b = [0u8; MAX_FRAME_LEN];
        let n = encode(
            &Frame {
                header: Header {
                    epoch,
                    tx_seq: seq,
                    tx_stamp_ns: tx,
                    echo,
                },
                payload,
            },
            &mut b,
        );
        b[..n].to_vec()
    }

    fn cmd(seq: u64, stamp_ns: u64) -> Payload {
        Payload::OperatorCommand(OperatorCommand {
            seq,
            stamp_ns,
            ..Default::default()
        })
    }

    /// Frames from a peer whose clock is ours + `offset`, 10 ms each way, our frames sent every
    /// 20 ms and echoed with a 2 ms hold.
    fn feed(d: &mut Downlink<OperatorCommand>, epoch: u32, offset: i64, from: u64, n: u64) -> u64 {
        let mut t = from;
        for k in 0..n {
            let ours_sent = t;
            let peer_rx = t + 10 * MS;
            let peer_tx = peer_rx + 2 * MS;
            let arrival = peer_tx + 10 * MS;
            let pc = |x: u64| x.wrapping_add(offset as u64);
            let echo = Some(Echo {
                epoch: OURS,
                stamp_ns: ours_sent,
                hold_ns: 2 * MS,
            });
            let b = bytes(epoch, k, pc(peer_tx), echo, cmd(k, pc(peer_tx - MS)));
            d.on_frame(KeyClass::Data, &b, arrival);
            t += 20 * MS;
        }
        t
    }

    #[test]
    fn holds_until_estimated_then_forwards_with_the_true_age() {
        let mut d = Downlink::<OperatorCommand>::new(DownlinkConfig::default(), OURS);
        let b = bytes(5, 0, 1_000, None, cmd(0, 900));
        let s = d.on_frame(KeyClass::Data, &b, 100 * S);
        assert_eq!(s.outcome, Outcome::Held, "no echo, no estimate");
        assert_eq!(s.echo.unwrap().peer_stamp_ns, 1_000);
        let offset = -(5 * S as i64);
        let t = feed(&mut d, 5, offset, 100 * S, 10);
        // A command stamped 1 ms before its frame left the peer, 10 ms on the way.
        let pc = |x: u64| x.wrapping_add(offset as u64);
        let b = bytes(5, 10, pc(t), None, cmd(10, pc(t - MS)));
        let s = d.on_frame(KeyClass::Data, &b, t + 10 * MS);
        let Outcome::Forward(c) = s.outcome else {
            panic!("{:?}", s.outcome)
        };
        let age = t + 10 * MS - c.stamp_ns;
        let margin = DownlinkConfig::default().restamp.margin_ns;
        assert!(
            (11 * MS..=11 * MS + margin + 100_000).contains(&age),
            "age {age}"
        );
        let snap = d.snapshot(t + 10 * MS);
        assert_eq!(snap.rtt.p50, 20 * MS);
        assert_eq!(snap.estimate.unwrap().offset_ns, offset);
        assert!(snap.counters.held_no_estimate >= 1);
        assert!(snap.peer_present);
    }

    #[test]
    fn a_new_epoch_resets_the_estimate_and_is_counted() {
        let mut d = Downlink::<OperatorCommand>::new(DownlinkConfig::default(), OURS);
        let t = feed(&mut d, 5, 0, 100 * S, 10);
        assert!(d.snapshot(t).estimate.is_some());
        let b = bytes(6, 0, t, None, Payload::Heartbeat);
        let s = d.on_frame(KeyClass::Heartbeat, &b, t);
        assert!(s.peer_restarted);
        assert_eq!(s.outcome, Outcome::Consumed);
        assert!(d.snapshot(t).estimate.is_none(), "hold still again");
        assert_eq!(d.counters().peer_restarts, 1);
        // A late frame of the old epoch does not flip back.
        let b = bytes(5, 11, t, None, Payload::Heartbeat);
        assert_eq!(
            d.on_frame(KeyClass::Heartbeat, &b, t).outcome,
            Outcome::StaleEpoch
        );
        assert_eq!(d.counters().peer_restarts, 1);
    }

    #[test]
    fn gaps_are_lost_frames_and_loss_is_windowed() {
        let mut d = Downlink::<OperatorCommand>::new(DownlinkConfig::default(), OURS);
        for seq in [0u64, 1, 2, 5, 6, 7, 8, 9] {
            let b = bytes(5, seq, 0, None, Payload::Heartbeat);
            d.on_frame(KeyClass::Heartbeat, &b, 10 * S + seq * MS);
        }
        assert_eq!(d.counters().frames_lost, 2);
        assert_eq!(d.snapshot(10 * S + 10 * MS).loss_ppm, 200_000);
        assert_eq!(d.snapshot(30 * S).loss_ppm, 0, "outside the window");
        assert!(!d.snapshot(30 * S).peer_present);
    }

    #[test]
    fn malformed_and_misrouted_frames_are_counted_by_reason() {
        let mut d = Downlink::<OperatorCommand>::new(DownlinkConfig::default(), OURS);
        let s = d.on_frame(KeyClass::Data, &[1, 2, 3], S);
        assert_eq!(s.outcome, Outcome::Malformed(MalformedReason::Truncated));
        // A vehicle state on the command key, a heartbeat on the data key.
        let b = bytes(
            5,
            0,
            0,
            None,
            Payload::VehicleState(crate::hsc::VehicleState::default()),
        );
        assert_eq!(
            d.on_frame(KeyClass::Data, &b, S).outcome,
            Outcome::Malformed(MalformedReason::WrongKey)
        );
        let b = bytes(5, 0, 0, None, Payload::Heartbeat);
        assert_eq!(
            d.on_frame(KeyClass::Data, &b, S).outcome,
            Outcome::Malformed(MalformedReason::WrongKey)
        );
        d.on_oversize();
        let c = d.counters();
        assert_eq!(c.malformed_total(), 4);
        assert_eq!(c.malformed[MalformedReason::WrongKey.index()], 2);
        assert_eq!(c.frames_received, 0, "malformed frames are not peer frames");
    }

    #[test]
    fn echoes_of_another_epoch_of_ours_are_not_samples() {
        let mut d = Downlink::<OperatorCommand>::new(DownlinkConfig::default(), OURS);
        for k in 0..10 {
            let echo = Some(Echo {
                epoch: OURS + 1,
                stamp_ns: 10 * S,
                hold_ns: 0,
            });
            let b = bytes(5, k, 10 * S, echo, Payload::Heartbeat);
            d.on_frame(KeyClass::Heartbeat, &b, 10 * S + 20 * MS);
        }
        assert_eq!(d.counters().rtt_samples, 0);
    }
}
