//! Fault injection of the joystick emulator, seeded and deterministic: garbage bytes at a rate,
//! dropped frames, frames with a corrupted CRC, transmit stalls, and a disconnect with a
//! reconnect after N seconds.

use rand::{Rng, RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// What to inject.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FaultPlan {
    /// Random garbage bytes per second, written between frames.
    pub garbage_bytes_per_s: f64,
    /// Probability a frame is not sent at all.
    pub drop_prob: f64,
    /// Probability a frame is sent with a corrupted CRC.
    pub corrupt_crc_prob: f64,
    /// Transmitter silent in `[at_s, at_s + for_s)`.
    pub stall: Option<(f64, f64)>,
    /// Device unplugged at `at_s` (pty closed), plugged in again `after_s` seconds later.
    pub disconnect: Option<(f64, f64)>,
    /// RNG seed.
    pub seed: u64,
}

/// Fate of one outgoing frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFate {
    /// Send as built.
    Send,
    /// Do not send.
    Drop,
    /// Send with the CRC corrupted.
    CorruptCrc,
}

/// Link state the plan asks for at a time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkPhase {
    /// Plugged in and transmitting.
    Up,
    /// Plugged in, transmitter silent.
    Stalled,
    /// Unplugged.
    Unplugged,
}

/// Counts of injected faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct InjectedFaults {
    /// Garbage bytes written.
    pub garbage_bytes: u64,
    /// Frames dropped.
    pub dropped_frames: u64,
    /// Frames sent with a bad CRC.
    pub corrupted_frames: u64,
    /// Frames not sent because of a stall.
    pub stalled_frames: u64,
    /// Disconnects performed.
    pub disconnects: u64,
    /// Reconnects performed.
    pub reconnects: u64,
}

/// The seeded injector for a [`FaultPlan`].
#[derive(Debug, Clone)]
pub struct FaultInjector {
    plan: FaultPlan,
    rng: ChaCha8Rng,
    garbage_credit: f64,
    /// Counts so far.
    pub injected: InjectedFaults,
}

impl FaultInjector {
    /// An injector for `plan`.
    pub fn new(plan: FaultPlan) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(plan.seed);
        Self {
            plan,
            rng,
            garbage_credit: 0.0,
            injected: InjectedFaults::default(),
        }
    }

    /// The plan.
    pub fn plan(&self) -> &FaultPlan {
        &self.plan
    }

    /// Link phase at `t_s`.
    pub fn phase(&self, t_s: f64) -> LinkPhase {
        if let Some((at, after)) = self.plan.disconnect {
            if t_s >= at && t_s < at + after {
                return LinkPhase::Unplugged;
            }
        }
        if let Some((at, dur)) = self.plan.stall {
            if t_s >= at && t_s < at + dur {
                return LinkPhase::Stalled;
            }
        }
        LinkPhase::Up
    }

    /// Decides the fate of the next frame.
    pub fn frame_fate(&mut self) -> FrameFate {
        let x: f64 = self.rng.random();
        if x < self.plan.drop_prob {
            self.injected.dropped_frames += 1;
            FrameFate::Drop
        } else if x < self.plan.drop_prob + self.plan.corrupt_crc_prob {
            self.injected.corrupted_frames += 1;
            FrameFate::CorruptCrc
        } else {
            FrameFate::Send
        }
    }

    /// Appends the garbage due after `dt_s` seconds to `out` (random bytes, zeros included).
    pub fn garbage(&mut self, dt_s: f64, out: &mut Vec<u8>) {
        let rate_ok =
            self.plan.garbage_bytes_per_s.is_finite() && self.plan.garbage_bytes_per_s > 0.0;
        if !rate_ok || dt_s.is_nan() || dt_s <= 0.0 {
            return;
        }
        self.garbage_credit += self.plan.garbage_bytes_per_s * dt_s;
        let n = self.garbage_credit.floor();
        self.garbage_credit -= n;
        let start = out.len();
        out.resize(start + n as usize, 0);
        self.rng.fill_bytes(&mut out[start..]);
        self.injected.garbage_bytes += n as u64;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_faults() {
        let plan = FaultPlan {
            garbage_bytes_per_s: 500.0,
            drop_prob: 0.1,
            corrupt_crc_prob: 0.1,
            seed: 7,
            ..FaultPlan::default()
        };
        let run = |plan: &FaultPlan| {
            let mut f = FaultInjector::new(plan.clone());
            let fates: Vec<FrameFate> = (0..100).map(|_| f.frame_fate()).collect();
            let mut g = Vec::new();
            f.garbage(1.0, &mut g);
            (fates, g)
        };
        let (a, ga) = run(&plan);
        let (b, gb) = run(&plan);
        assert_eq!(a, b);
        assert_eq!(ga, gb);
        assert_eq!(ga.len(), 500);
        let drops = a.iter().filter(|f| **f == FrameFate::Drop).count();
        assert!((3..=25).contains(&drops), "drops {drops}");
    }

    #[test]
    fn phases_follow_the_plan() {
        let f = FaultInjector::new(FaultPlan {
            stall: Some((1.0, 0.5)),
            disconnect: Some((3.0, 2.0)),
            ..FaultPlan::default()
        });
        assert_eq!(f.phase(0.5), LinkPhase::Up);
        assert_eq!(f.phase(1.2), LinkPhase::Stalled);
        assert_eq!(f.phase(2.0), LinkPhase::Up);
        assert_eq!(f.phase(4.9), LinkPhase::Unplugged);
        assert_eq!(f.phase(5.0), LinkPhase::Up);
    }

    #[test]
    fn no_plan_no_faults() {
        let mut f = FaultInjector::new(FaultPlan::default());
        assert!((0..1000).all(|_| f.frame_fate() == FrameFate::Send));
        let mut g = Vec::new();
        f.garbage(10.0, &mut g);
        assert!(g.is_empty());
    }
}
