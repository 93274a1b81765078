//! The latest frame received from the peer (its epoch, its send stamp and when it arrived), written
//! by the receiving thread and read by the sending thread to fill the echo fields. A sequence lock
//! over atomics: the reader never blocks the writer and never sees a torn triple.

use std::sync::atomic::{AtomicU64, Ordering};

use crate::wire::Echo;

/// What the receiving thread last stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LastPeerFrame {
    /// The peer's epoch.
    pub epoch: u32,
    /// The peer's send stamp (peer clock), ns.
    pub peer_stamp_ns: u64,
    /// Our clock when it arrived, ns.
    pub arrival_ns: u64,
}

impl LastPeerFrame {
    /// The echo to send at our time `now_ns`.
    pub fn echo_at(&self, now_ns: u64) -> Echo {
        Echo {
            epoch: self.epoch,
            stamp_ns: self.peer_stamp_ns,
            hold_ns: now_ns.saturating_sub(self.arrival_ns),
        }
    }
}

/// The shared cell (one writer, any number of readers).
#[derive(Debug, Default)]
pub struct EchoCell {
    version: AtomicU64,
    epoch: AtomicU64,
    stamp: AtomicU64,
    arrival: AtomicU64,
}

impl EchoCell {
    /// An empty cell.
    pub fn new() -> Self {
        Self::default()
    }

    /// Stores `f` (single writer).
    pub fn store(&self, f: LastPeerFrame) {
        let v = self.version.load(Ordering::Relaxed);
        self.version.store(v.wrapping_add(1), Ordering::Relaxed); // odd: writing
        std::sync::atomic::fence(Ordering::Release);
        self.epoch.store(f.epoch as u64, Ordering::Relaxed);
        self.stamp.store(f.peer_stamp_ns, Ordering::Relaxed);
        self.arrival.store(f.arrival_ns, Ordering::Relaxed);
        self.version.store(v.wrapping_add(2), Ordering::Release); // even: stable
    }

    /// Forgets the peer (after a peer restart or a long silence).
    pub fn clear(&self) {
        self.store(LastPeerFrame {
            epoch: 0,
            peer_stamp_ns: 0,
            arrival_ns: 0,
        });
    }

    /// The stored frame, if any.
    pub fn load(&self) -> Option<LastPeerFrame> {
        loop {
            let v0 = self.version.load(Ordering::Acquire);
            if !v0.is_multiple_of(2) {
                std::hint::spin_loop();
                continue;
            }
            let epoch = self.epoch.load(Ordering::Relaxed);
            let peer_stamp_ns = self.stamp.load(Ordering::Relaxed);
            let arrival_ns = self.arrival.load(Ordering::Relaxed);
            std::sync::atomic::fence(Ordering::Acquire);
            if self.version.load(Ordering::Relaxed) == v0 {
                return (epoch != 0).then_some(LastPeerFrame {
                    epoch: epoch as u32,
                    peer_stamp_ns,
                    arrival_ns,
                });
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Arc;

    #[test]
    fn stores_loads_and_clears() {
        let c = EchoCell::new();
        assert!(c.load().is_none());
        let f = LastPeerFrame {
            epoch: 3,
            peer_stamp_ns: 100,
            arrival_ns: 1_000,
        };
        c.store(f);
        assert_eq!(c.load(), Some(f));
        assert_eq!(
            f.echo_at(1_500),
            Echo {
                epoch: 3,
                stamp_ns: 100,
                hold_ns: 500
            }
        );
        c.clear();
        assert!(c.load().is_none());
    }

    #[test]
    fn readers_never_see_a_torn_triple() {
        let c = Arc::new(EchoCell::new());
        let w = {
            let c = c.clone();
            std::thread::spawn(move || {
                for k in 1..200_000u64 {
                    c.store(LastPeerFrame {
                        epoch: 1,
                        peer_stamp_ns: k,
                        arrival_ns: 2 * k,
                    });
                }
            })
        };
        for _ in 0..200_000 {
            if let Some(f) = c.load() {
                assert_eq!(f.arrival_ns, 2 * f.peer_stamp_ns);
            }
        }
        w.join().unwrap();
    }
}
