//! The sending half of a bridge as a pure state machine: local messages and heartbeat ticks in,
//! frames out (epoch, frame sequence, send stamp, echo of the peer's latest frame).

use crate::message::LinkMessage;
use crate::sync::echo::LastPeerFrame;
use crate::wire::{Frame, Header, Payload};

/// The sending state machine.
#[derive(Debug, Clone)]
pub struct Uplink {
    epoch: u32,
    next_seq: u64,
    last_sent_ns: Option<u64>,
    heartbeat_period_ns: u64,
    max_echo_hold_ns: u64,
}

impl Uplink {
    /// An uplink for a bridge with `epoch` (non-zero) that sends a heartbeat when nothing else
    /// was sent for `heartbeat_period_ns`; echoes held longer than `max_echo_hold_ns` are left
    /// out.
    pub fn new(epoch: u32, heartbeat_period_ns: u64, max_echo_hold_ns: u64) -> Self {
        Self {
            epoch: epoch.max(1),
            next_seq: 0,
            last_sent_ns: None,
            heartbeat_period_ns,
            max_echo_hold_ns,
        }
    }

    /// Frames made so far.
    pub fn frames(&self) -> u64 {
        self.next_seq
    }

    /// Whether a heartbeat is due at `now_ns`.
    pub fn heartbeat_due(&self, now_ns: u64) -> bool {
        self.last_sent_ns
            .is_none_or(|t| now_ns.saturating_sub(t) >= self.heartbeat_period_ns)
    }

    /// When the next heartbeat is due, ns.
    pub fn next_heartbeat_ns(&self) -> u64 {
        self.last_sent_ns
            .map_or(0, |t| t.saturating_add(self.heartbeat_period_ns))
    }

    fn frame(&mut self, now_ns: u64, peer: Option<LastPeerFrame>, payload: Payload) -> Frame {
        let echo = peer
            .map(|p| p.echo_at(now_ns))
            .filter(|e| e.hold_ns <= self.max_echo_hold_ns);
        let header = Header {
            epoch: self.epoch,
            tx_seq: self.next_seq,
            tx_stamp_ns: now_ns,
            echo,
        };
        self.next_seq += 1;
        self.last_sent_ns = Some(now_ns);
        Frame { header, payload }
    }

    /// The frame for `msg` (its stamp already on the wire clock), sent at `now_ns`.
    pub fn data<M: LinkMessage>(
        &mut self,
        msg: M,
        now_ns: u64,
        peer: Option<LastPeerFrame>,
    ) -> Frame {
        self.frame(now_ns, peer, msg.into_payload())
    }

    /// A heartbeat frame sent at `now_ns`.
    pub fn heartbeat(&mut self, now_ns: u64, peer: Option<LastPeerFrame>) -> Frame {
        self.frame(now_ns, peer, Payload::Heartbeat)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hsc::VehicleState;

    #[test]
    fn frames_count_up_echo_and_heartbeats_fill_silence() {
        let mut u = Uplink::new(9, 50, 1_000);
        assert!(u.heartbeat_due(0));
        let peer = LastPeerFrame {
            epoch: 4,
            peer_stamp_ns: 77,
            arrival_ns: 100,
        };
        let f = u.data(VehicleState::default(), 130, Some(peer));
        assert_eq!(f.header.tx_seq, 0);
        assert_eq!(f.header.epoch, 9);
        let e = f.header.echo.unwrap();
        assert_eq!((e.epoch, e.stamp_ns, e.hold_ns), (4, 77, 30));
        assert!(!u.heartbeat_due(170));
        assert!(u.heartbeat_due(180));
        let h = u.heartbeat(180, Some(peer));
        assert_eq!(h.header.tx_seq, 1);
        assert_eq!(h.payload, Payload::Heartbeat);
        // An echo held longer than the limit is left out.
        assert!(u.heartbeat(2_000, Some(peer)).header.echo.is_none());
        assert_eq!(u.frames(), 3);
    }
}
